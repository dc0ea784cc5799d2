"""The parts of a solve, called in turn by :func:`synergy_addon.pipeline.run_pipeline`.

* :mod:`.inputs`: the character the config names, the EMG, the motion and the checked trial windows;
* :mod:`.stages`: the synergy extraction and the paper's three stages, with their options from ``[solve]``;
* :mod:`.throws`: one simulator per simulated window (replayed, calibration and validation throws);
* :mod:`.validation`: r^2 on the validation throws, and the other numbers of synergies (``compare_n``);
* :mod:`.result`: :class:`~.result.PipelineResult`, gathered from all of the above, and the paper's tables;
* :mod:`.steps`: the progress bar's share of each step, cancellation and timings.
"""
