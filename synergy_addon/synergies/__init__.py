"""Muscle synergies from EMG: Appendix A processing (:mod:`.emg`) and NMF (:mod:`.nmf`)."""
