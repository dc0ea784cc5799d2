"""After the stages: r^2 on the throws not calibrated, and the other numbers of synergies.

* :func:`validate`: every ``[trials] validate`` throw with the calibrated parameters, with its
  recorded C(t) (after stage 2) and with its C(t) re-optimised (after stage 3);
* :func:`compare_models`: stages 2 and 3 again for each N of ``[synergies] compare_n`` (the paper's
  5-synergy model beside the 2), with the cross-correlation of recorded and optimised C(t).
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np

from ..adaptation.results import PerDof
from ..config import SolveConfig, calibration_windows
from ..errors import SolverError, SynergyWarning
from ..logs import get_logger
from ..metrics import cross_correlation_document
from ..progress import subrange
from .stages import stage_options
from .steps import Steps, named
from .throws import Throws

log = get_logger(__name__)


def validate(
    config: SolveConfig, throws: Throws, W: np.ndarray, stages: dict, steps: Steps, notes: list[str]
):
    """r^2 per stage, DoF and validation throw (recorded C(t) after stage 2, re-optimised after stage 3)."""
    from ..adaptation.coefficients import optimise_coefficients
    from ..adaptation.objectives import r2_of

    _, held_out = calibration_windows(config.trials)
    wanted = [s for s in config.trials.validate_stages if s in stages]
    out: dict[str, dict[str, list[float]]] = {s: {d: [] for d in throws.inputs.muscles.dofs} for s in wanted}
    _, options = stage_options(config.solve)
    for k, i in enumerate(held_out if wanted else []):
        steps.check()
        bar = subrange(steps.part("validation"), k / len(held_out), (k + 1) / len(held_out))
        bar(0.0, f"validation: {throws.label(i)}")
        trial = throws.trial(i)
        r2 = {}
        if "parameters" in wanted:
            try:
                r2["parameters"] = r2_of(trial, trial.sim.run(synergies=W, coefficients=trial.coefficients,
                                                              rate_hz=trial.rate_hz).muscle_q)  # fmt: skip
            except SolverError as exc:
                notes.append(f"validation throw '{trial.label}' after stage 2: {exc}")
                r2["parameters"] = r2_of(trial, None)
        if "coefficients" in wanted:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", SynergyWarning)  # one per throw would drown the others
                fit = optimise_coefficients(trial.sim, W, trial.coefficients, trial.rate_hz, label=trial.label,
                                            cancel=steps.cancel, **options)  # fmt: skip
            r2["coefficients"] = fit.r2
        for stage, values in r2.items():
            log.info("validation throw %s, %s: r2 per DoF %s", throws.label(i), stage, PerDof(values))
            for d, v in values.items():
                out[stage][d].append(float(v))
    return out, [throws.label(i) for i in held_out] if wanted else []


def compare_models(config: SolveConfig, throws: Throws, trials, steps: Steps) -> dict[int, dict[str, Any]]:
    """Stages 2 and 3 for each other number of synergies in ``compare_n``."""
    out = {}
    for k, n_other in enumerate(config.synergies.compare_n):
        steps.check()
        bar = subrange(steps.part("metrics"), k / len(config.synergies.compare_n),
                       (k + 1) / len(config.synergies.compare_n))  # fmt: skip
        t = time.perf_counter()
        out[n_other] = _compare(
            n_other, config, throws, trials, named(bar, f"{n_other}-synergy model"), steps.cancel
        )
        steps.timings[f"compare_{n_other}"] = time.perf_counter() - t
        log.info("%d-synergy model: VAF %.1f %%, %.1f s", n_other, 100 * out[n_other]["vaf"],
                 steps.timings[f"compare_{n_other}"])  # fmt: skip
    return out


def _compare(n: int, config: SolveConfig, throws: Throws, trials, progress, cancel) -> dict[str, Any]:
    """Stages 2 and 3 for another number of synergies (the paper's 5-synergy model beside the 2)."""
    from ..adaptation.coefficients import optimise_coefficients
    from ..adaptation.parameters import optimise_parameters
    from ..synergies.nmf import extract_synergies

    syn, v = config.synergies, config.solve
    s = extract_synergies(trials.data, n, muscles=trials.channels, restarts=syn.restarts, seed=v.seed,
                          max_iter=syn.max_iterations, rate_hz=trials.rate_hz)  # fmt: skip
    trial = throws.trial(config.trials.replay, C_all=s.C)
    out: dict[str, Any] = {"vaf": float(s.vaf), "W": s.W.tolist(), "r2": {}}
    par, coef = stage_options(v)
    if "parameters" in v.stages:
        progress(0.0, "parameters")
        fit = optimise_parameters(trial.sim, s.W, trial.coefficients, trial.rate_hz,
                                  progress=subrange(progress, 0.0, 0.5), cancel=cancel, **par)  # fmt: skip
        out["r2"]["parameters"] = dict(fit.r2)
        out["parameters"] = fit.muscles.parameter_table()
        trial.sim.set_muscles(fit.muscles)
    if "coefficients" in v.stages:
        progress(0.5, "coefficients")
        fit_c = optimise_coefficients(trial.sim, s.W, trial.coefficients, trial.rate_hz,
                                      progress=subrange(progress, 0.5, 1.0), cancel=cancel, **coef)  # fmt: skip
        out["r2"]["coefficients"] = dict(fit_c.r2)
        out["cross_correlation"] = cross_correlation_document(
            trial.coefficients, fit_c.coefficients, trial.rate_hz
        )
    progress(1.0, "done")
    return out
