"""The character: skeleton and body-segment parameters, musculotendon units, the
Appendix C activation filter, the MuJoCo model and synergy-driven simulation."""
