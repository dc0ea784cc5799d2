"""The synergy extraction and the paper's three stages, as a solve runs them.

* :func:`extraction`: envelopes, trials and synergies (the one extraction of ``synergies.extraction``);
* :func:`run_stages`: stage 1 (``raw``, Fig. 7), stage 2 (``parameters``, eq. 7 and Fig. 8) on the
  calibration throws and stage 3 (``coefficients``, eq. 8 and Appendix C, Figs 9 and 10) on the
  replayed throw, those of ``[solve] stages``, each timed;
* :func:`stage_options(solver_config)`: the stage functions' keyword arguments from ``[solve]``.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import replace
from typing import Any

import numpy as np

from ..adaptation.results import PerDof, StageResult
from ..config import SolveConfig, SolverConfig, calibration_windows, processing_settings
from ..errors import ConfigError, SolverError, SynergyWarning
from ..logs import get_logger
from ..progress import ProgressCallback
from ..recording import Recording
from .inputs import Inputs
from .steps import Steps, timed
from .throws import Throws

log = get_logger(__name__)

STAGE_TITLES = {
    "raw": "raw synergies, literature parameters",
    "parameters": "muscle-parameter optimisation",
    "coefficients": "C(t) optimisation and filter",
}

# Keyword of optimise_parameters / optimise_coefficients -> its field of ``[solve]`` (SolverConfig).
PARAMETER_OPTIONS = {
    "mode": "parameter_mode",
    "max_evaluations": "parameter_evaluations",
    "max_iterations": "parameter_iterations",
    "starts": "parameter_starts",
    "restarts": "parameter_restarts",
    "design": "parameter_design",
    "passive": "passive_joints",
    "ftol": "parameter_ftol",
    "search_timestep_s": "search_timestep_s",
    "max_torque_ratio": "max_torque_ratio",
}
COEFFICIENT_OPTIONS = {
    "method": "coefficient_method",
    "knot_spacing_s": "knot_spacing_s",
    "regularisation": "regularisation",
    "max_iterations": "coefficient_iterations",
    "ftol": "coefficient_ftol",
    "lookahead_s": "lookahead_s",
    "tau_act": "tau_act_s",
    "tau_ne": "tau_ne_s",
    "search_timestep_s": "search_timestep_s",
}


def stage_options(v: SolverConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """Keyword arguments of :func:`optimise_parameters` and :func:`optimise_coefficients` from ``[solve]``."""
    parameters = {key: getattr(v, field) for key, field in PARAMETER_OPTIONS.items()}
    coefficients = {key: getattr(v, field) for key, field in COEFFICIENT_OPTIONS.items()}
    return parameters, coefficients


# ------------------------------------------------------------------------------ extraction


def extraction(config: SolveConfig, inputs: Inputs, steps: Steps) -> dict:
    """Envelopes, trials and synergies (:func:`_extract`) at the motion's rate by default."""
    settings = processing_settings(config.processing)
    if settings.target_rate_hz is None:
        settings = replace(settings, target_rate_hz=inputs.motion.rate_hz)
    if config.synergies.n > len(config.emg.muscles):
        raise ConfigError(
            f"{config.synergies.n} synergies for {len(config.emg.muscles)} muscles",
            path=config.source,
            field="synergies.n",
        )
    ex = _extract(inputs.emg, settings, inputs.windows, config, steps.part("extract"), steps.cancel)
    if config.trials.names:
        ex["trials"] = replace(ex["trials"], labels=list(config.trials.names))
    log.info("synergies: N = %d (suggested %d), VAF %.1f %% over %d trial(s) of %d muscles", ex["chosen"].n,
             ex["suggested"], 100 * ex["chosen"].vaf, ex["trials"].n_trials, len(config.emg.muscles))  # fmt: skip
    return ex


def _extract(
    emg: Recording, settings, windows, config: SolveConfig, progress: ProgressCallback, cancel
) -> dict:
    """The synergies of the trials by the one extraction of the CLI and the panel (synergies.extraction)."""
    from ..synergies.extraction import NmfOptions, extract

    syn = config.synergies
    options = NmfOptions(restarts=syn.restarts, seed=config.solve.seed, max_iter=syn.max_iterations)
    ex = extract(emg, settings, n=syn.n or None, threshold=syn.threshold, options=options,
                 windows=windows, progress=progress, cancel=cancel)  # fmt: skip
    return {"trials": ex.trials, "chosen": ex.chosen, "curve": ex.vafs, "suggested": ex.suggested_n,
            "notes": ex.notes, "envelopes": ex.envelopes}  # fmt: skip


# ------------------------------------------------------------------------------ the three stages


def run_stages(
    config: SolveConfig, throws: Throws, replay, W: np.ndarray, steps: Steps, notes: list[str]
) -> dict[str, StageResult]:
    """The stages of ``[solve] stages`` in order, each timed under its name."""
    stages: dict[str, StageResult] = {}
    wanted = config.solve.stages
    if "raw" in wanted:
        raw = _logged(steps, "raw", lambda: _raw_stage(config, replay, W, steps, notes))
        stages.update({"raw": raw} if raw is not None else {})
    if "parameters" in wanted:
        stages["parameters"] = _logged(
            steps, "parameters", lambda: _parameter_stage(config, throws, replay, W, steps)
        )
    if "coefficients" in wanted:
        stages["coefficients"] = _logged(
            steps, "coefficients", lambda: _coefficient_stage(config, replay, W, steps)
        )
    return stages


def _logged(steps: Steps, name: str, work):
    """:func:`timed` ``work``, its start and its end (seconds, r^2 per DoF) logged at INFO."""
    number = list(STAGE_TITLES).index(name) + 1
    log.info("stage %d (%s) started", number, STAGE_TITLES[name])
    result = timed(steps, name, work)
    if result is None:
        return None
    if name == "raw":  # stages 2 and 3 log their own r2, before and after (adaptation/)
        log.info("stage %d finished in %.1f s: r2 per DoF %s", number, steps.timings[name], PerDof(result.r2))
    else:
        log.info("stage %d finished in %.1f s", number, steps.timings[name])
    return result


def _raw_stage(config: SolveConfig, replay, W: np.ndarray, steps: Steps, notes: list[str]):
    """Stage 1, or None when the literature parameters blow up and stage 2 follows (noted)."""
    from ..adaptation.results import simulated_stage

    bar = steps.part("raw", "stage 1: " + STAGE_TITLES["raw"])
    bar(0.0, "")
    t = time.perf_counter()
    try:
        res = simulated_stage("raw", replay, W, replay.coefficients, t)
    except SolverError as exc:
        if "parameters" not in config.solve.stages:
            raise
        # The literature parameters may throw the arm out of reach; stage 2 starts from them anyway.
        msg = f"stage 1 (raw synergies) was stopped: {exc}"
        warnings.warn(msg, SynergyWarning, stacklevel=3)
        notes.append(msg)
        res = None
    bar(1.0, "")
    return res


def _parameter_stage(config: SolveConfig, throws: Throws, replay, W: np.ndarray, steps: Steps):
    """Stage 2 on the calibration throws; every later simulation uses its muscles."""
    from ..adaptation.parameters import optimise_parameters

    calibrate, _ = calibration_windows(config.trials)
    options, _ = stage_options(config.solve)
    fitted = optimise_parameters(
        replay.sim, W, replay.coefficients, replay.rate_hz,
        calibration=[throws.trial(i) for i in calibrate], label=replay.label,
        progress=steps.part("parameters", "stage 2: " + STAGE_TITLES["parameters"]),
        cancel=steps.cancel, **options,
    )  # fmt: skip
    fitted.notes = stage_notes(fitted) + fitted.notes
    throws.set_muscles(fitted.muscles)
    return fitted


def _coefficient_stage(config: SolveConfig, replay, W: np.ndarray, steps: Steps):
    """Stage 3 on the replayed throw."""
    from ..adaptation.coefficients import optimise_coefficients

    _, options = stage_options(config.solve)
    fitted = optimise_coefficients(
        replay.sim, W, replay.coefficients, replay.rate_hz, label=replay.label,
        progress=steps.part("coefficients", "stage 3: " + STAGE_TITLES["coefficients"]),
        cancel=steps.cancel, **options,
    )  # fmt: skip
    fitted.notes = stage_notes(fitted) + fitted.notes
    return fitted


def stage_notes(fit) -> list[str]:
    """Sentences about an optimiser's outcome (status, simulations, cost)."""
    status = fit.status.value if fit.status is not None else "done"
    return [
        f"{status}: {fit.message}",
        f"{fit.n_evaluations} simulations, cost {fit.cost_before:.4g} -> {fit.cost:.4g}",
    ]
