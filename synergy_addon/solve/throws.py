"""One simulator per trial window that a solve simulates, built on first use (recording time)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..config import SolveConfig
from .inputs import Inputs


class Throws:
    """One simulator per window that is simulated, built on first use (recording time)."""

    def __init__(self, config: SolveConfig, inputs: Inputs, trials, C_all: np.ndarray) -> None:
        from ..character.simulate import Character

        self.config, self.inputs, self.trials, self.C_all = config, inputs, trials, C_all
        self.character = Character(inputs.skeleton, inputs.muscles)
        self.muscles = None  # stage 2's result once there is one
        # (window, id(C)) -> (C, Trial): the entry holds C, so its id is never reused while cached
        self._cache: dict[tuple[int, int], tuple[np.ndarray, Any]] = {}

    def label(self, i: int) -> str:
        labels = self.trials.labels
        return labels[i] if i < len(labels) and labels[i] else f"window {i}"

    def trial(self, i: int, C_all: np.ndarray | None = None, W: np.ndarray | None = None):
        """The :class:`~synergy_addon.adaptation.objectives.Trial` of window ``i`` (C from ``C_all``, default the chosen N's)."""
        from ..adaptation.objectives import Trial
        from ..character.rollouts import fit_length
        from ..character.simulate import Simulator
        from ..io.limits import check_simulation_budget  # refused up front, with the step count

        C = self.C_all if C_all is None else C_all
        key = (i, id(C))
        if key not in self._cache:
            a, b = self.inputs.windows[i]
            off, motion = self.config.trials.motion_offset_s, self.inputs.motion
            start, stop = max(a + off, motion.time_s[0]), min(b + off, motion.time_s[-1])
            # The motion is shifted so its time equals the EMG's; the simulator then
            # works in recording time and the coefficients line up sample for sample.
            shifted = replace(motion, start_time_s=motion.start_time_s - off)
            check_simulation_budget(stop - start, self.config.solve.timestep_s, path=self.config.source)
            sim = Simulator(self.character, shifted, timestep=self.config.solve.timestep_s,
                            start_s=start - off, stop_s=stop - off,
                            activation_dynamics=self.config.solve.activation_dynamics)  # fmt: skip
            n_ctrl = len(sim.control_time_s(self.trials.rate_hz))
            c = fit_length(self.trials.coefficients_of_trial(C, i), n_ctrl)
            if self.muscles is not None and C_all is None:
                sim.set_muscles(self.muscles)
            self._cache[key] = (C, Trial(sim, c, self.trials.rate_hz, self.label(i)))
        return self._cache[key][1]

    def set_muscles(self, muscles) -> None:
        """Use stage 2's muscles on every simulator of the chosen N's throws, now and later."""
        self.muscles = muscles
        for C, trial in self._cache.values():
            if C is self.C_all:
                trial.sim.set_muscles(muscles)
