"""Bounded Levenberg-Marquardt on batched rollouts, with a progress-based stop.

:func:`least_squares` wraps ``mujoco.minimize.least_squares`` (MuJoCo's own
bounded Levenberg-Marquardt, made for rollout residuals with under about 100
parameters). The residual function is called with a batch of points, so all
finite-difference perturbations of one Jacobian run in one ``mujoco.rollout``
call, in MuJoCo's C threads.

It stops on whichever comes first:

* progress: the cost fell by less than ``ftol`` (relative) or ``atol`` per
  iteration over the last ``window`` iterations, or MuJoCo's step or
  gradient tolerance -> CONVERGED;
* no step lowers the cost any more (MuJoCo's "insufficient reduction" or a
  failed factorisation) -> STALLED;
* ``max_evaluations`` simulations or ``max_iterations`` iterations -> BUDGET;
* the start itself blew up -> DIVERGED.

The best point evaluated is returned (never a worse one than the start).

Public API: :func:`least_squares(residual, x0, lower, upper, ...) -> Outcome`.
"""

from __future__ import annotations

import io
import logging
import time
from collections.abc import Callable

import numpy as np

from ..logs import get_logger
from ..progress import CancelToken
from .objectives import poll
from .status import IterationLog, Outcome, Status

log = get_logger(__name__)


class _Stop(Exception):
    def __init__(self, status: Status, message: str) -> None:
        super().__init__(message)
        self.status, self.message = status, message


class _Tracker:
    """Counts simulations, keeps the best single point, guards FD columns that blew up."""

    def __init__(self, residual, max_evaluations: int, cancel) -> None:
        self.residual, self.max_evaluations, self.cancel = residual, max_evaluations, cancel
        self.count, self.best_x, self.best_cost, self.last, self.last_x = 0, None, np.inf, None, None
        self.failures: list[str] = []

    def __call__(self, x: np.ndarray) -> np.ndarray:
        poll(self.cancel)
        x = np.asarray(x, dtype=float).reshape(x.shape[0], -1)
        if x.shape[1] == 1 and self.last is not None and np.array_equal(x[:, 0], self.last_x):
            return self.last.copy()  # MuJoCo re-evaluates the start we already simulated
        if self.count + x.shape[1] > self.max_evaluations and self.best_x is not None:
            raise _Stop(Status.BUDGET, f"reached its budget of {self.max_evaluations} simulations")
        r, ok, failure = self.residual(x)
        self.count += x.shape[1]
        if x.shape[1] == 1:
            if not ok[0]:
                self.failures.append(failure[0])
                return np.full_like(r, np.nan)  # MuJoCo rejects a non-finite trial and damps more
            cost = float(r[:, 0] @ r[:, 0])
            if cost < self.best_cost:
                self.best_x, self.best_cost = x[:, 0].copy(), cost
            self.last, self.last_x = r.copy(), x[:, 0].copy()
        elif self.last is not None and not ok.all():
            # A perturbation that blew up says nothing about the slope: treat it as flat.
            r[:, ~ok] = self.last
        return r


class _Iterations:
    """MuJoCo's iteration callback: one :class:`IterationLog` each (and a DEBUG record), the
    progress, and the stop when the cost fell too little over the last ``window`` iterations
    (``t0``: when the optimiser started, ``time.perf_counter()``)."""

    def __init__(self, track: _Tracker, t0: float, budget: tuple[int, int], tolerances: tuple[float, float, int],
                 progress: Callable[[float], None] | None) -> None:  # fmt: skip
        self.track, self.t0, self.progress = track, t0, progress
        (self.max_iterations, self.max_evaluations), (self.ftol, self.atol, self.window) = budget, tolerances
        self.log: list[IterationLog] = []
        self.debug = log.isEnabledFor(logging.DEBUG)

    def __call__(self, trace) -> None:
        entry, iterations, count = trace[-1], self.log, self.track.count
        iterations.append(IterationLog(len(iterations), float(entry.objective) * 2.0, count,
                                       float(entry.regularizer), time.perf_counter() - self.t0))  # fmt: skip
        if self.debug:
            step = float(np.linalg.norm(entry.step)) if entry.step is not None else float("nan")
            log.debug("iteration %d: cost %.6g, step %.3g, damping %.3g, %d simulations, %.2f s",
                      len(iterations), iterations[-1].cost, step, entry.regularizer, count,
                      iterations[-1].seconds)  # fmt: skip
        if self.progress is not None:
            self.progress(min(1.0, max(len(iterations) / self.max_iterations, count / self.max_evaluations)))
        window = self.window
        if len(iterations) > window:
            before, now = iterations[-1 - window].cost, iterations[-1].cost
            if before - now <= max(self.ftol * before, self.atol * window):
                raise _Stop(
                    Status.CONVERGED,
                    f"converged: the cost fell by {before - now:.2g} over the last {window} iterations "
                    f"(less than {100 * self.ftol:g} % or {self.atol:g} per iteration)",
                )


def _status_from_text(text: str) -> tuple[Status, str]:
    from mujoco import minimize

    for status, message in minimize._STATUS_MESSAGE.items():
        if message in text:
            if status in (minimize.Status.DX_TOL, minimize.Status.G_TOL):
                return Status.CONVERGED, f"converged ({message.rstrip('.')})"
            if status is minimize.Status.MAX_ITER:
                return Status.BUDGET, "reached its iteration limit"
            return Status.STALLED, f"stalled ({message.rstrip('.')})"
    return Status.BUDGET, "stopped"


def least_squares(
    residual: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, list[str]]],
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    max_iterations: int = 50,
    max_evaluations: int = 2000,
    ftol: float = 1e-3,
    atol: float = 1e-4,
    window: int = 2,
    eps: float = 1e-4,
    x_scale: np.ndarray | float | None = None,
    cancel: CancelToken | None = None,
    progress: Callable[[float], None] | None = None,
) -> Outcome:
    """Minimise ``|residual(x)|^2`` within ``lower <= x <= upper``.

    Args:
        residual: ``X (n, B) -> (R (m, B), ok (B,), failures (B,))``: one
            column per point; ``ok`` False where the rollout blew up (with a
            sentence naming the throw, time and DoF in ``failures``).
        x0: start ``(n,)`` (clipped into the bounds).
        max_iterations, max_evaluations: the budget (iterations, simulations).
        ftol, atol, window: converged when, over the last ``window``
            iterations, the cost fell by less than ``ftol`` times itself or
            less than ``atol`` per iteration (the cost is a sum of 1 - r^2:
            1e-4 is far below what a figure or a table shows).
        eps: finite-difference step (relative to ``max(1, |x|)``).
        x_scale: typical size of each variable (MuJoCo's ``x_scale``).
    """
    from mujoco import minimize

    t0 = time.perf_counter()
    track = _Tracker(residual, max_evaluations, cancel)
    x0 = np.clip(np.asarray(x0, dtype=float), lower, upper)
    r0 = track(x0[:, None])
    start_cost = float(np.sum(r0**2)) if np.all(np.isfinite(r0)) else np.inf
    if not np.isfinite(start_cost):
        problem = track.failures[-1] if track.failures else "the start is not finite"
        return Outcome(x0, np.inf, Status.DIVERGED, f"diverged at the start: {problem}", track.count)
    log.debug("Levenberg-Marquardt on %d variables: start cost %.6g, budget %d simulations, %d iterations",
              x0.size, start_cost, max_evaluations, max_iterations)  # fmt: skip
    callback = _Iterations(track, t0, (max_iterations, max_evaluations), (ftol, atol, window), progress)
    out = io.StringIO()
    try:
        minimize.least_squares(
            x0, track, bounds=(lower, upper), eps=eps, max_iter=max_iterations, mu_min=1e-4,
            mu_factor=2.0, verbose=minimize.Verbosity.FINAL, output=out, iter_callback=callback,
            x_scale=x_scale, xtol=1e-6, gtol=1e-6,
        )  # fmt: skip
        status, message = _status_from_text(out.getvalue())
    except _Stop as stop:
        status, message = stop.status, stop.message
    if track.failures:
        message += (
            f"; {len(track.failures)} trial step(s) blew up and were rejected (first: {track.failures[0]})"
        )
    log.debug("Levenberg-Marquardt stopped: %s; cost %.6g -> %.6g after %d simulations",
              message, start_cost, track.best_cost, track.count)  # fmt: skip
    return Outcome(
        track.best_x, track.best_cost, status, message, track.count, callback.log, start_cost=start_cost
    )
