"""Stage 3, C(t) optimisation and the activation filter (paper eq. 8, Appendix C), W fixed.

* ``method="horizon"`` (default): the whole throw at once with the filter
  inside the objective. The unfiltered coefficients are the excitation the
  recorded C(t) implies (the filter inverted, clipped at 0) times smooth
  positive gains ``exp(B theta)`` (cubic B-splines, one knot every
  ``knot_spacing_s``, at most ``max_knots`` per synergy); the filtered result
  is what is simulated. ``theta = 0`` reproduces the recorded C(t); a
  penalty keeps the gains near 1 (their variation in time weighs four times
  their mean level, which only scales a synergy and leaves its correlation
  with the recording unchanged), so triggering times and shape survive.
  Solved by MuJoCo's bounded Levenberg-Marquardt (:func:`.solver.least_squares`)
  with its finite differences in one batched rollout per Jacobian, on a 2 ms
  step (``search_timestep_s``), the result at the simulator's own.
* ``method="greedy"``: the paper's eq. 8, at each control sample the
  ``C(t_h) >= 0`` (L-BFGS-B) minimising the error over a short look-ahead,
  then the Appendix C filter. Kept for comparison; it ignores the filter
  while optimising and often degrades the fit.

A result worse than the recorded C(t) is not returned: the recorded C(t) is
kept (with a :class:`SynergyWarning`).

Public API:

* :func:`optimise_coefficients(sim, W, C, rate_hz, *, method="horizon", ...) -> StageResult`
* :func:`inverse_activation_filter(c, dt, tau_act, tau_ne)`
"""

from __future__ import annotations

import time
import warnings
from dataclasses import replace

import numpy as np
from scipy.interpolate import BSpline
from scipy.optimize import minimize
from scipy.signal import lfilter

from ..character.filters import TAU_ACT, TAU_NE, activation_filter, filter_coefficients
from ..character.simulate import Simulator
from ..errors import InputError, SolverError, SynergyWarning
from ..logs import get_logger
from ..metrics import cross_correlation
from ..progress import CancelToken, ProgressCallback, no_progress
from .objectives import UNSTABLE_COST, Trial, check_inputs, costs, poll, r2_of, tracking_residuals
from .results import StageResult, log_result, simulated_stage
from .solver import least_squares
from .status import Outcome, Status

# Penalty on the log-gains: their variation in time (which changes C(t)'s
# shape) weighs more than their mean level per synergy (a scale, which leaves
# the correlation with the recorded C(t) unchanged).
SHAPE_PENALTY = 2.0
LEVEL_PENALTY = 0.5
GAIN_BOUND = 3.0  # |theta| <= 3: each gain within e^-3 to e^3 of the recorded C(t)
log = get_logger(__name__)


def inverse_activation_filter(
    c: np.ndarray, dt: float, tau_act: float = TAU_ACT, tau_ne: float = TAU_NE
) -> np.ndarray:
    """The unfiltered coefficients whose Appendix C filtering gives ``c``, clipped at 0.

    Eq. 17 gives ``b1 x[m] + b0 x[m-1] = y[m+1] + a1 y[m] + a0 y[m-1]``; the
    zero ``-b0/b1`` lies inside the unit circle, so this recursion is stable.
    The series starts in steady state and the last sample is held.
    """
    b, a = filter_coefficients(dt, tau_act, tau_ne)
    y = np.asarray(c, dtype=float)
    ahead = np.concatenate([y[..., 1:], y[..., -1:]], axis=-1)
    pad = 30  # the recursion's pole (-b0/b1, about -0.1) forgets the zero start within a few samples
    padded = np.concatenate([np.repeat(y[..., :1], pad, axis=-1), ahead], axis=-1)
    x = lfilter(a, b[1:], padded, axis=-1)[..., pad:]
    return np.maximum(x, 0.0)


def bspline_basis(n: int, rate_hz: float, knot_spacing_s: float) -> np.ndarray:
    """Cubic B-spline basis ``(n, K)`` on n samples at ``rate_hz``, interior knots every ``knot_spacing_s``."""
    duration = (n - 1) / rate_hz
    k = max(1, int(round(duration / knot_spacing_s)))
    knots = np.concatenate([[0.0] * 3, np.linspace(0, duration, k + 1), [duration] * 3])
    t = np.arange(n) / rate_hz
    n_basis = len(knots) - 4
    basis = np.empty((n, n_basis))
    for i in range(n_basis):
        coef = np.zeros(n_basis)
        coef[i] = 1.0
        basis[:, i] = BSpline(knots, coef, 3, extrapolate=False)(t)
    return np.nan_to_num(basis)


class _Gains:
    """theta (n_syn * K) <-> filtered C(t) on one throw."""

    def __init__(self, c: np.ndarray, rate_hz: float, spacing_s: float, max_knots: int, tau_act, tau_ne):
        self.dt, self.tau = 1.0 / rate_hz, (tau_act, tau_ne)
        self.n_syn, n = c.shape
        duration = (n - 1) / rate_hz
        self.excitation = inverse_activation_filter(c, self.dt, tau_act, tau_ne)
        self.basis = bspline_basis(n, rate_hz, max(spacing_s, duration / max(1, max_knots)))
        self.k = self.basis.shape[1]
        self.n = self.n_syn * self.k

    def raw(self, theta: np.ndarray) -> np.ndarray:
        """Unfiltered C ``(B, N, n)`` for theta ``(B, n_syn * K)``."""
        gains = np.exp(np.einsum("bnk,tk->bnt", theta.reshape(-1, self.n_syn, self.k), self.basis))
        return self.excitation[None] * gains

    def filtered(self, theta: np.ndarray) -> np.ndarray:
        return activation_filter(self.raw(theta), self.dt, *self.tau)

    def penalty(self, theta: np.ndarray) -> np.ndarray:
        parts = theta.reshape(len(theta), -1, self.k)
        mean = parts.mean(axis=-1, keepdims=True)
        return (SHAPE_PENALTY * (parts - mean) + LEVEL_PENALTY * mean).reshape(len(theta), -1)


def _horizon(trial: Trial, w, c, options: dict, cancel, progress) -> tuple[np.ndarray, np.ndarray, Outcome]:
    """Levenberg-Marquardt over the log-gains; returns (raw C, filtered C, outcome).

    Then one balancing pass: with fewer synergies than DoF the sum of 1 - r^2
    can leave one DoF with most of the error, so each DoF is weighted by its
    share of it and the fit refined from there; the pass is kept only when
    the worst DoF gains and the total stays within 25 % of the first fit's.
    """
    gains = _Gains(c, trial.rate_hz, options["knot_spacing_s"], options["max_knots"],
                   options["tau_act"], options["tau_ne"])  # fmt: skip
    lam = np.sqrt(options["regularisation"])
    weight = np.ones(len(trial.sim.muscle_dofs))
    log.info("stage 3, coefficients (horizon): %d gains (%d synergies x %d knots), at most %d iterations, step %g s",
             gains.n, gains.n_syn, gains.k, options["max_iterations"], trial.sim.timestep)  # fmt: skip

    def rollout(theta: np.ndarray):
        return trial.sim.run_batch(np.einsum("mn,bnt->bmt", w, gains.filtered(theta)), rate_hz=trial.rate_hz)

    def residual(x: np.ndarray):
        res = rollout(x.T)
        r = tracking_residuals(trial, res.q, res.stable, dof_weight=weight)
        failures = [f"throw '{trial.label}': {f}" if f else "" for f in res.failure]
        return np.concatenate([r, lam * gains.penalty(x.T)], axis=1).T, res.stable, failures

    def dof_errors(x: np.ndarray) -> np.ndarray:
        res = rollout(x[None])
        return costs(res.q, trial.target, res.stable, per_dof=True)[0]

    bound = np.full(gains.n, GAIN_BOUND)

    def fit(x0: np.ndarray, iterations: int, lo: float, hi: float) -> Outcome:
        return least_squares(residual, x0, -bound, bound, max_iterations=iterations,
                             max_evaluations=iterations * (gains.n + 4), ftol=options["ftol"], x_scale=0.3,
                             cancel=cancel, progress=lambda f: progress(lo + (hi - lo) * f))  # fmt: skip

    out = fit(np.zeros(gains.n), options["max_iterations"], 0.0, 0.75)
    if out.status is not Status.DIVERGED:
        first = dof_errors(out.x)
        weight = np.sqrt(first / max(first.mean(), 1e-12))
        balanced = fit(out.x, max(2, options["max_iterations"] // 3), 0.75, 1.0)
        weight = np.ones_like(weight)
        again = dof_errors(balanced.x)
        kept = again.max() < first.max() and again.sum() <= 1.25 * first.sum()
        log.info("balancing pass %s: worst DoF cost %.4g -> %.4g, total %.4g -> %.4g", "kept" if kept else "not kept",
                 first.max(), again.max(), first.sum(), again.sum())  # fmt: skip
        if kept:
            out = replace(balanced, log=out.log + balanced.log, evaluations=out.evaluations + balanced.evaluations,
                          start_cost=out.start_cost, message=balanced.message + " (after a balancing pass)")  # fmt: skip
        else:
            out.evaluations += balanced.evaluations
    theta = out.x[None]
    return gains.raw(theta)[0], gains.filtered(theta)[0], out


def _greedy(
    sim: Simulator, w, c, rate_hz: float, lookahead_s: float, cancel, progress
) -> tuple[np.ndarray, Outcome]:
    """The paper's eq. 8: per control sample, C(t_h) >= 0 minimising the error ahead."""
    period = int(round(1.0 / (rate_hz * sim.timestep)))
    if period < 1:
        raise InputError(f"control rate {rate_hz:g} Hz is faster than the simulation step", field="rate_hz")
    look = max(period, int(round(lookahead_s / sim.timestep)))
    n_syn, n = c.shape
    target = sim.target
    sst = np.maximum(np.sum((target - target.mean(axis=-1, keepdims=True)) ** 2, axis=-1), 1e-12)
    rows = [sim.dof_names.index(d) for d in sim.muscle_dofs]
    state, raw = sim.initial_state, np.zeros_like(c)
    cmax, n_eval, all_ok, fd_step = max(1.0, 2.0 * float(c.max())), 0, True, 1e-4
    n_ctrl = min(n, (sim.n_steps - 1) // period)
    log.info("stage 3, coefficients (greedy): %d control samples, %d synergies, look-ahead %d steps",
             n_ctrl, n_syn, look)  # fmt: skip
    for j in range(n_ctrl):
        poll(cancel)
        start = j * period
        horizon = min(look, sim.n_steps - 1 - start)
        tgt = target[:, start + 1 : start + 1 + horizon]

        def fg(x: np.ndarray, start=start, horizon=horizon, tgt=tgt, state=state) -> tuple[float, np.ndarray]:
            pts = np.vstack([x, x[None] + fd_step * np.eye(n_syn)])
            a = np.clip(pts @ w.T, 0, 1)[:, :, None] * np.ones(horizon)
            q = np.swapaxes(sim.qpos_of(sim.states_from(state, start, a))[:, :, rows], 1, 2)
            err = np.sum(np.sum((q - tgt[None]) ** 2, axis=-1) / sst[None], axis=1)
            f = np.where(np.isfinite(err), err, UNSTABLE_COST)
            return float(f[0]), (f[1:] - f[0]) / fd_step

        x0 = raw[:, j - 1] if j > 0 else c[:, 0]
        sol = minimize(
            fg, x0, jac=True, method="L-BFGS-B", bounds=[(0.0, cmax)] * n_syn, options={"maxiter": 20}
        )
        n_eval += sol.nfev * (n_syn + 1)
        all_ok = all_ok and sol.success
        raw[:, j] = sol.x
        a = np.clip(w @ sol.x, 0, 1)[None, :, None] * np.ones(period)
        state = sim.states_from(state, start, a)[0, -1]
        if j % 10 == 0:
            progress(j / n_ctrl)
    raw[:, n_ctrl:] = raw[:, n_ctrl - 1 : n_ctrl] if n_ctrl > 0 else c[:, n_ctrl:]
    status = Status.CONVERGED if all_ok else Status.BUDGET
    message = "every step converged" if all_ok else "some steps stopped on their 20 L-BFGS-B iterations"
    return raw, Outcome(raw, np.nan, status, message, n_eval)


def _coarse(trial: Trial, timestep_s: float | None) -> Trial:
    if timestep_s is None or timestep_s <= trial.sim.timestep * (1 + 1e-9):
        return trial
    return replace(trial, sim=trial.sim.with_muscles(trial.sim.muscles, timestep=float(timestep_s)))


def _cost(trial: Trial, w, c) -> tuple[float, str, dict[str, float]]:
    """Cost, failure ('' if none) and r^2 per DoF of ``W c`` on the trial."""
    res = trial.sim.run_batch((w @ c)[None], rate_hz=trial.rate_hz)
    r2 = r2_of(trial, res.q[0] if res.stable[0] else None)
    return float(costs(res.q, trial.target, res.stable)[0]), res.failure[0], r2


def optimise_coefficients(
    sim: Simulator,
    synergies: np.ndarray,
    coefficients: np.ndarray,
    rate_hz: float,
    *,
    method: str = "horizon",
    knot_spacing_s: float = 0.1,
    regularisation: float = 1e-4,
    max_iterations: int = 30,
    ftol: float = 1e-3,
    lookahead_s: float = 0.03,
    tau_act: float = TAU_ACT,
    tau_ne: float = TAU_NE,
    max_knots: int = 32,
    search_timestep_s: float | None = 0.002,
    label: str = "replayed throw",
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> StageResult:
    """Stage 3: adapt C(t) with W fixed (see the module docstring).

    Args:
        sim: simulator with the (stage 2) muscles.
        synergies, coefficients: W and the recorded C (N, n_ctrl) at ``rate_hz``
            (the filter's T_e is ``1 / rate_hz``).
        method: ``"horizon"`` or ``"greedy"``.
        knot_spacing_s, regularisation, max_iterations, ftol: the horizon fit's
            gain resolution (s), penalty on log-gains, iteration budget and
            relative cost decrease below which it has converged.
        lookahead_s: the greedy fit's look-ahead window, seconds.
        tau_act, tau_ne: the Appendix C filter's time constants, seconds.
        max_knots: at most this many gain intervals per synergy.
        search_timestep_s: step of the horizon search (None: ``sim``'s own).
    """
    if method not in ("horizon", "greedy"):
        raise InputError(
            f"method must be 'horizon' or 'greedy', not {method!r}", field="solve.coefficient_method"
        )
    w, c = check_inputs(sim, synergies, coefficients)
    t0 = time.perf_counter()
    stage = f"coefficients ({method})"
    progress(0.0, stage)
    trial = Trial(sim, c, rate_hz, label)
    cost0, _, r2_before = _cost(trial, w, c)
    report = lambda f: progress(0.95 * f, stage)  # noqa: E731
    if method == "horizon":
        options = dict(knot_spacing_s=knot_spacing_s, regularisation=regularisation, max_iterations=max_iterations,
                       ftol=ftol, max_knots=max_knots, tau_act=tau_act, tau_ne=tau_ne)  # fmt: skip
        raw, final, outcome = _horizon(_coarse(trial, search_timestep_s), w, c, options, cancel, report)
    else:
        raw, outcome = _greedy(sim, w, c, rate_hz, lookahead_s, cancel, report)
        final = activation_filter(raw, 1.0 / rate_hz, tau_act, tau_ne)
    final, raw, cost, status, message, notes = _judge(stage, trial, w, c, (final, raw), cost0, outcome)
    fields = dict(n_evaluations=outcome.evaluations, log=outcome.log, method=method, r2_before=r2_before,
                  cost_before=cost0, notes=notes)  # fmt: skip
    try:
        result = simulated_stage("coefficients", trial, w, final, t0, raw_coefficients=raw, status=status,
                                 message=message, cost=cost,
                                 correlation=cross_correlation(c, final, rate_hz, max_lag_s=0.5), **fields)  # fmt: skip
    except SolverError as exc:
        # the optimised C(t) blew up at the simulator's own step: the recorded C(t) is kept
        message = f"diverged on throw '{label}' with the optimised C(t) ({exc}); the recorded C(t) is kept"
        warnings.warn(f"{stage}: {message}", SynergyWarning, stacklevel=2)
        result = simulated_stage("coefficients", trial, w, c, t0, raw_coefficients=c.copy(), status=Status.DIVERGED,
                                 message=message, cost=cost0,
                                 correlation=cross_correlation(c, c, rate_hz, max_lag_s=0.5), **fields)  # fmt: skip
    log_result(3, stage, result)
    progress(1.0, stage)
    return result


def _judge(stage: str, trial: Trial, w, c, fit: tuple, cost0: float, outcome: Outcome):
    """The fit ``(filtered, raw)`` at the simulator's own step: kept only if better than the
    recorded C(t) ``c``; returns (filtered, raw, cost, status, message, notes)."""
    final, raw = fit
    cost, failure, _ = _cost(trial, w, final)
    status, message, notes = outcome.status, outcome.message, []
    if failure:
        status, message = Status.DIVERGED, f"the optimised C(t) blew up at the simulator's step ({failure})"
    if not cost < cost0:
        notes.append(
            f"made the fit worse (cost {cost:.4g} vs {cost0:.4g}); the recorded coefficients are kept"
        )
        warnings.warn(f"{stage} {notes[-1]}", SynergyWarning, stacklevel=3)
        final, raw, cost = c.copy(), c.copy(), cost0
    if not status.ok:
        warnings.warn(f"{stage}: {message}", SynergyWarning, stacklevel=3)
    return final, raw, cost, status, message, notes
