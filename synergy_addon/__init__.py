"""Synergy-driven control of a muscle-actuated character.

The solver package of the extension. It implements the pipeline of Cruz Ruiz,
Pontonnier, Levy and Dumont, "A Synergy-Based Control Solution for
Overactuated Characters: Application to Throwing" (CAVW 2016):

    file -> Recording -> envelopes -> synergies (W, C) -> character (MuJoCo)
         -> parameter optimisation -> C(t) optimisation and filter -> result

Nothing in this package imports ``bpy``: it runs from the command line
(``python -m synergy_addon ...``) and is called by the Blender operators.
Units are SI everywhere: seconds, radians, metres, newtons, volts.
"""

__version__ = "0.2.0"
