"""Stage 2's Levenberg-Marquardt runs: from the literature values and a Sobol design, then restarts.

:func:`fit_parameters` runs :func:`.solver.least_squares` on the tracking
residuals of all calibration throws (their finite differences in one batched
rollout per Jacobian) from each start, the budget shared: the literature
values and the best ``starts - 1`` points of an unscrambled Sobol design (the
same for every seed), evaluated once in one batch and shared by the starts
and the restarts. While some DoF's r^2 stays below ``RESTART_BELOW_R2``, up to
``restarts`` more runs start from the next best design points, each with the
full budget. The best run is kept.

Public API: :func:`fit_parameters(trials, W, Cs, space, ...) -> Outcome`, :data:`RESTART_BELOW_R2`.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ..character.muscles import MuscleSet
from ..logs import get_logger
from .objectives import Trial, costs, tracking_residuals
from .solver import least_squares
from .status import Outcome, Status

if TYPE_CHECKING:
    from .parameters import ParameterSpace

# Restarts: while the worst DoF's r^2 on the calibration throws stays below this, up to
# ``restarts`` more runs start from the best points of the Sobol design.
RESTART_BELOW_R2 = 0.95
log = get_logger(__name__)


def _residual_function(space: ParameterSpace, trials: list[Trial], activations: list[np.ndarray]):
    """``X (n, B) -> (R (m, B), ok (B,), failures)`` over all trials (mean of their costs)."""
    weight = 1.0 / np.sqrt(len(trials))

    def residual(x: np.ndarray):
        sets = [space.decode(col) for col in x.T]
        parts, ok, failures = [], np.ones(x.shape[1], dtype=bool), [""] * x.shape[1]
        for trial, a in zip(trials, activations):
            res = trial.sim.run_batch(a, muscle_sets=sets, rate_hz=trial.rate_hz)
            parts.append(tracking_residuals(trial, res.q, res.stable) * weight)
            for k in np.flatnonzero(~res.stable):
                if ok[k]:
                    failures[k] = f"throw '{trial.label}': {res.failure[k]}"
            ok &= res.stable
        return np.concatenate(parts, axis=1).T, ok, failures

    return residual


class _Design:
    """The stable points of the unscrambled Sobol design, best first: evaluated in one batched
    call when first asked for, then shared by the starts and the restarts."""

    def __init__(self, space: ParameterSpace, residual, n_points: int) -> None:
        self.space, self.residual, self.n_points = space, residual, n_points
        self._ranked: list[np.ndarray] | None = None

    @property
    def evaluations(self) -> int:
        return self.n_points if self._ranked is not None else 0

    def best(self, skip: int, count: int) -> list[np.ndarray]:
        if count <= 0 or self.n_points <= 0:
            return []
        if self._ranked is None:
            points = self.space.design(self.n_points)
            r, ok, _ = self.residual(points.T)
            cost = np.where(ok, np.sum(r**2, axis=0), np.inf)
            self._ranked = [points[k] for k in np.argsort(cost) if np.isfinite(cost[k])]
            if log.isEnabledFor(logging.DEBUG):
                log.debug("Sobol design: %d points, %d stable; best costs %s", self.n_points,
                          len(self._ranked), ", ".join(f"{v:.4g}" for v in np.sort(cost)[:5]))  # fmt: skip
        return self._ranked[skip : skip + count]


def _starts(x0: np.ndarray, starts: int, design: _Design, *, x0_stable: bool = True) -> list[np.ndarray]:
    """``x0`` and the best ``starts - 1`` stable points of the design.

    When ``x0`` itself blows up, the best stable design points replace it (at least one).
    """
    wanted = starts - 1 if x0_stable else max(starts, 1)
    return ([x0] if x0_stable else []) + design.best(0, wanted)


def _worst_r2(trials: list[Trial], w, cs, muscles: MuscleSet) -> float:
    """The lowest r^2 over the DoF, each DoF's mean over the throws (-inf where one blew up)."""
    total = 0.0
    for trial, c in zip(trials, cs):
        res = trial.sim.run_batch((w @ c)[None], muscle_sets=[muscles], rate_hz=trial.rate_hz)
        if not res.stable[0]:
            return -np.inf
        total = total + costs(res.q, trial.target, per_dof=True)[0]
    return float(1.0 - np.max(total / len(trials)))


def _restarts(trials, w, cs, space: ParameterSpace, residual, best: Outcome, used: int, *, restarts: int,
              design: _Design, max_evaluations: int, max_iterations: int, ftol: float, cancel,
              skip: int = 0) -> tuple[Outcome, int]:  # fmt: skip
    """Further Levenberg-Marquardt runs, each with the full budget, from the best points of the
    Sobol design (after the ``skip`` already used), while some DoF stays below ``RESTART_BELOW_R2``
    (a local minimum: several starts where the landscape needs them); the best is kept."""
    worst = _worst_r2(trials, w, cs, space.decode(best.x))
    if restarts <= 0 or worst >= RESTART_BELOW_R2:
        log.info("no restart: the worst DoF's r2 is %.3f (restarts below %g, %d allowed)", worst,
                 RESTART_BELOW_R2, restarts)  # fmt: skip
        return best, used
    before = design.evaluations
    points = design.best(skip, restarts)
    used += design.evaluations - before
    if not points:
        log.info("no restart: the design has no stable point left (the worst DoF's r2 is %.3f)", worst)
    for k, x_start in enumerate(points, 1):
        log.info("restart %d of %d from the design: the worst DoF's r2 %.3f is below %g", k, len(points), worst,
                 RESTART_BELOW_R2)  # fmt: skip
        out = least_squares(residual, x_start, space.lower, space.upper, max_iterations=max_iterations,
                            max_evaluations=max_evaluations, ftol=ftol, x_scale=space.scale,
                            cancel=cancel)  # fmt: skip
        used += out.evaluations
        log.info("restart %d: cost %.4g -> %.4g, %s (%d simulations); %s", k, out.start_cost, out.cost,
                 out.message, out.evaluations, "the best so far" if out.cost < best.cost else "not better")  # fmt: skip
        if out.cost < best.cost:
            best = replace(out, start_cost=best.start_cost, log=best.log + out.log,
                           message=f"{out.message} (restart {k} of {len(points)} from the design: the worst "
                                   f"DoF was below r2 {RESTART_BELOW_R2:g})")  # fmt: skip
            worst = _worst_r2(trials, w, cs, space.decode(best.x))
        if worst >= RESTART_BELOW_R2:
            break
    return best, used


def fit_parameters(trials: list[Trial], w, cs, space: ParameterSpace, *, starts: int, design: int,
                   max_evaluations: int, max_iterations: int, ftol: float, cancel, progress,
                   restarts: int = 0) -> Outcome:  # fmt: skip
    """Levenberg-Marquardt from each start (the budget shared), the best kept.

    A literature start that blows up is replaced by the best stable points of the design.
    """
    residual = _residual_function(space, trials, [w @ c for c in cs])
    x0 = space.encode(space.muscles)
    _, ok0, failure0 = residual(x0[:, None])
    sobol = _Design(space, residual, design)
    candidates = _starts(x0, starts, sobol, x0_stable=bool(ok0[0]))
    used = 1 + sobol.evaluations
    best: Outcome | None = None
    for i, x_start in enumerate(candidates):
        share = (max_evaluations - used) // (len(candidates) - i)
        out = least_squares(residual, x_start, space.lower, space.upper, max_iterations=max_iterations,
                            max_evaluations=max(share, 2), ftol=ftol, x_scale=space.scale, cancel=cancel,
                            progress=lambda f, i=i: progress((i + f) / len(candidates)))  # fmt: skip
        used += out.evaluations
        log.info("run %d of %d (from %s): cost %.4g -> %.4g, %s (%d simulations)", i + 1, len(candidates),
                 "the literature values" if i == 0 and ok0[0] else "the design", out.start_cost, out.cost,
                 out.message, out.evaluations)  # fmt: skip
        if best is None or out.cost < best.cost:
            best = replace(out, start_cost=best.start_cost if best is not None else out.start_cost)
    if best is None:
        return Outcome(x0, np.inf, Status.DIVERGED, f"diverged: the start and every design point blew up "
                       f"(first: {failure0[0]})", used)  # fmt: skip
    best, used = _restarts(trials, w, cs, space, residual, best, used, restarts=restarts, design=sobol,
                           max_evaluations=max_evaluations, max_iterations=max_iterations, ftol=ftol,
                           cancel=cancel, skip=len(candidates) - int(ok0[0]))  # fmt: skip
    if not ok0[0]:
        best.message += f" (the literature start blew up: {failure0[0]}; started from the design instead)"
    best.evaluations = used
    return best
