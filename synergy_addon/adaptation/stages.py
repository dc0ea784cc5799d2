"""The adaptation stages of the pipeline (paper: "Muscle parameter optimization",
"C(t) optimization and filtering").

Stage 1, :func:`raw_stage`: the raw synergies ``A = W C`` with the initial
(literature) parameters.

Stage 2, :func:`optimise_parameters`: equation 7, parameters ``F_o`` (> 0),
``l_mr`` (0.8 to 1.2 l_o), ``r`` (sign fixed by the muscle's action) per
muscle and ``qr`` (within +-180 degrees) per DoF. ``mode="per_dof"`` is the
paper's: one DoF at a time with only its muscles, the other DoF driven by the
recording. ``mode="joint"`` (default) fits every muscle DoF at once (the
limitation the paper names): a space-filling design (64 unscrambled Sobol
points, the same for every seed) picks, per DoF block, the start of a CMA-ES
global search with all muscle DoF free (one search distribution per DoF
block, ranked by that DoF's cost, all sampled in the same rollouts; two
independent runs share the budget and the better is kept), then a
Gauss-Newton polish (``scipy.optimize.least_squares``, Jacobian by batched
finite differences). The design and the global search simulate at a 2 ms step
(about 2.5 times faster; r^2 within about 0.002 of the 1 ms result on the
throwing sample), the polish and the result at the simulator's own step.

The search variables are the identifiable combinations, not the paper's
four parameters as such: per muscle the peak isometric torque ``|r| F_o``
(F_o and r trade against each other almost exactly in eq. 5), the moment arm
(the fibre excursion per radian, eq. 12) and ``l_mr``, and per DoF ``qr``.
The cost is ``sum_k SSE_k / SST_k`` (= sum of 1 - r^2): the paper's squared
error with each DoF normalised by its recorded variance so that the wrist's
small range is not drowned by the shoulder's. Practical search bounds on top
of the paper's (F_o > 0, moment-arm sign, 0.8 <= l_mr/l_o <= 1.2, |qr| <= 180
degrees): |r| within 0.25 to 4 times and the peak torque within 0.02 to ``max_torque_ratio`` (default 4)
times the initial values. The upper torque bound matters: with it at 40
times, the search on the throwing sample often settled on a stiff,
co-contracted elbow (F_o of the biceps 20 times Holzbaur's, elbow r^2 about
0.1), a basin the weak-muscle solution (elbow r^2 about 0.95) is far from.
The paper's per-DoF mode found that basin too: with the shoulder forced onto
the recording, the elbow's best parameters differ from those of the coupled
arm, so the per-DoF result is a poor start for the joint search (it is no
longer used as one). The real arm-lifting recording needs stronger
muscles: its config sets ``max_torque_ratio = 10`` (shoulder r^2 after C(t)
0.97 instead of 0.24 with 4).

Stage 3, :func:`optimise_coefficients` with W fixed:

* ``method="greedy"``: the paper's eq. 8, at each control sample choose
  ``C(t_h) >= 0`` (L-BFGS-B) minimising the error over a short look-ahead,
  then the Appendix C filter. Kept for comparison; it ignores the filter
  while optimising and often degrades the fit.
* ``method="horizon"`` (default): the whole trajectory at once, with the
  filter inside the objective (Gauss-Newton; its finite-difference Jacobian
  simulated at a 2 ms step, the residuals at the simulator's). The unfiltered coefficients are the
  excitation implied by the recorded C(t) (the filter inverted, clipped at
  0) times smooth positive gains ``exp(B theta)`` (cubic B-splines, one
  knot every ``knot_spacing_s``, at most ``max_knots`` per synergy); the
  filtered result is what is simulated.
  ``theta = 0`` reproduces the recorded C(t); a penalty keeps the gains near
  1 (in the residual, their variation in time weighs four times their mean
  level, which only scales a synergy and leaves its correlation with the
  recording unchanged), so triggering times and shape survive (see the cross-correlation).
  With fewer synergies than DoF the sum of 1 - r^2 can leave one DoF with
  most of the error. Coarse to fine: after the fit on ``knot_spacing_s``
  knots, ``refine_iterations`` (default 10) Gauss-Newton iterations per round
  refit on knots twice as dense, started from the coarse gains, in three
  rounds that weight each DoF by its accumulated share of the error
  (iteratively re-weighted towards the best worst DoF); a round is kept only
  when the worst DoF gains and the total cost stays within 125 % of the
  coarse fit's. On the throwing sample (seeds 0/1/2) this lifts the worst
  DoF's r^2 from 0.954/0.958/0.954 to 0.958/0.959/0.957 and the zero-lag
  correlations from 0.65-0.90 to 0.68-0.95; the DoF are then nearly
  balanced, so what is left is the trade-off between DoF that two synergies
  impose (with variation and level penalised alike the same passes reach
  about 0.965 on every DoF, but the correlation drops to 0.59-0.62).
  ``refine_iterations=0`` gives the single-pass fit with up to two
  re-weighted refits on the coarse knots instead.

No stage is reported as better unless it is: each result carries r^2 before
and after, and a stage whose result is worse than its start returns its start
(with a :class:`SynergyWarning`). An optimiser that stops on its budget says so
(:class:`SynergyWarning`) and keeps the best point found. All stages take
``progress`` and ``cancel`` and are deterministic for a given ``seed``.

Public API:

* :func:`raw_stage(sim, W, C, rate_hz) -> StageResult`
* :func:`optimise_parameters(sim, W, C, rate_hz, *, mode="joint", seed=0, max_evaluations=2000,
  polish_iterations=8, design=64, restarts=2, search_timestep_s=0.002, progress, cancel) -> ParameterResult`
* :func:`optimise_coefficients(sim, W, C, rate_hz, *, method="horizon", ...) -> CoefficientResult`
* :func:`cma_es(...)`: a small bounded CMA-ES (numpy)
* :func:`identifiable(muscles)`: the parameter combinations a fit can recover
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BSpline
from scipy.optimize import least_squares, minimize
from scipy.signal import lfilter

from ..character.filters import TAU_ACT, TAU_NE, activation_filter, filter_coefficients
from ..character.muscles import MuscleSet
from ..character.simulate import Simulator
from ..errors import Cancelled, InputError, SynergyWarning
from ..metrics import CrossCorrelation, cross_correlation, r_squared
from ..progress import CancelToken, ProgressCallback, no_progress, subrange

UNSTABLE_COST = 1e3
# Stage 3's penalty on the log-gains: their variation in time (which changes
# C(t)'s shape) weighs more than their mean level per synergy (a scale, which
# leaves the correlation with the recorded C(t) unchanged).
SHAPE_PENALTY = 2.0
LEVEL_PENALTY = 0.5
# Re-weighted rounds of the fine (coarse-to-fine) pass of stage 3.
REFINE_ROUNDS = 3
# Lower search bound of the peak isometric torque |r| F_o relative to its
# initial value; the upper one is ``max_torque_ratio`` of optimise_parameters.
MIN_TORQUE_RATIO = 0.02


@dataclass
class StageResult:
    """A simulated stage: r^2 per muscle DoF and the simulated muscle-DoF angles."""

    r2: dict[str, float]
    q: np.ndarray
    time_s: float = 0.0


@dataclass
class ParameterResult:
    """Stage 2: the optimised muscles, r^2 before and after, cost history."""

    muscles: MuscleSet
    initial_muscles: MuscleSet
    r2_before: dict[str, float]
    r2_after: dict[str, float]
    cost_before: float
    cost: float
    n_evaluations: int
    converged: bool
    improved: bool
    mode: str
    time_s: float
    history: list[float] = field(default_factory=list)
    q: np.ndarray | None = None


@dataclass
class CoefficientResult:
    """Stage 3: the final (filtered) coefficients C (N, n_ctrl), the unfiltered ones,
    r^2 before and after, and the cross-correlation with the recorded C(t)."""

    coefficients: np.ndarray
    raw: np.ndarray
    r2_before: dict[str, float]
    r2_after: dict[str, float]
    cost_before: float
    cost: float
    improved: bool
    method: str
    correlation: CrossCorrelation
    n_evaluations: int
    converged: bool
    time_s: float
    q: np.ndarray | None = None


# ---- helpers --------------------------------------------------------------------------------


def _check_inputs(sim: Simulator, w: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w, c = np.asarray(w, dtype=float), np.asarray(c, dtype=float)
    nm = len(sim.muscles.muscles)
    if w.ndim != 2 or w.shape[0] != nm:
        raise InputError(
            f"W has shape {w.shape}; expected ({nm}, N) for muscles {', '.join(sim.muscles.names)}",
            field="synergies",
        )
    if c.ndim != 2 or c.shape[0] != w.shape[1]:
        raise InputError(f"C has shape {c.shape}; expected ({w.shape[1]}, n_samples)", field="coefficients")
    if np.any(w < 0) or np.any(c < 0) or not (np.all(np.isfinite(w)) and np.all(np.isfinite(c))):
        raise InputError("W and C must be finite and non-negative", field="synergies")
    return w, c


def _costs(
    q: np.ndarray, target: np.ndarray, stable: np.ndarray | None = None, per_dof: bool = False
) -> np.ndarray:
    """sum_k SSE_k/SST_k for each rollout of q (B, n_dofs, T); ``(B, n_dofs)`` terms with ``per_dof``."""
    sst = np.maximum(np.sum((target - target.mean(axis=-1, keepdims=True)) ** 2, axis=-1), 1e-12)
    with np.errstate(invalid="ignore"):
        cost = np.sum((q - target[None]) ** 2, axis=-1) / sst[None]
    cost = np.where(np.isfinite(cost), cost, UNSTABLE_COST)
    if stable is not None:
        cost = np.where(stable[:, None], cost, UNSTABLE_COST)
    return cost if per_dof else cost.sum(axis=-1)


def _poll(cancel: CancelToken | None) -> None:
    if cancel is not None:
        cancel.check()


def raw_stage(sim: Simulator, w: np.ndarray, c: np.ndarray, rate_hz: float) -> StageResult:
    """Stage 1: simulate the raw synergies with the simulator's current muscles."""
    w, c = _check_inputs(sim, w, c)
    t0 = time.perf_counter()
    res = sim.run(synergies=w, coefficients=c, rate_hz=rate_hz)
    return StageResult(
        r_squared(res.muscle_q, sim.target, sim.muscle_dofs), res.muscle_q, time.perf_counter() - t0
    )


# ---- CMA-ES ---------------------------------------------------------------------------------


class _CmaState:
    """One (mu/mu_w, lambda)-CMA-ES search distribution (Hansen 2016)."""

    def __init__(self, mean: np.ndarray, sigma: float, lam: int) -> None:
        n = mean.size
        self.n, self.lam, self.mu = n, lam, lam // 2
        w = np.log(self.mu + 0.5) - np.log(np.arange(1, self.mu + 1))
        self.weights = w / w.sum()
        self.mueff = 1.0 / np.sum(self.weights**2)
        self.cc = (4 + self.mueff / n) / (n + 4 + 2 * self.mueff / n)
        self.cs = (self.mueff + 2) / (n + self.mueff + 5)
        self.c1 = 2 / ((n + 1.3) ** 2 + self.mueff)
        self.cmu = min(1 - self.c1, 2 * (self.mueff - 2 + 1 / self.mueff) / ((n + 2) ** 2 + self.mueff))
        self.damps = 1 + 2 * max(0.0, np.sqrt((self.mueff - 1) / (n + 1)) - 1) + self.cs
        self.chin = np.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n * n))
        self.mean, self.sigma = mean.astype(float).copy(), float(sigma)
        self.cov, self.pc, self.ps, self.gen = np.eye(n), np.zeros(n), np.zeros(n), 0

    def ask(self, rng: np.random.Generator) -> np.ndarray:
        vals, vecs = np.linalg.eigh(self.cov)
        self._vals, self._vecs = np.maximum(vals, 1e-20), vecs
        self._y = rng.standard_normal((self.lam, self.n)) @ (vecs * np.sqrt(self._vals)).T
        return self.mean + self.sigma * self._y

    def tell(self, f: np.ndarray) -> None:
        self.gen += 1
        order = np.argsort(f)
        ysel = self._y[order[: self.mu]]
        step = self.weights @ ysel
        self.mean = self.mean + self.sigma * step
        inv_sqrt = self._vecs @ np.diag(1 / np.sqrt(self._vals)) @ self._vecs.T
        self.ps = (1 - self.cs) * self.ps + np.sqrt(self.cs * (2 - self.cs) * self.mueff) * inv_sqrt @ step
        hsig = np.linalg.norm(self.ps) / np.sqrt(
            1 - (1 - self.cs) ** (2 * self.gen)
        ) / self.chin < 1.4 + 2 / (self.n + 1)
        self.pc = (1 - self.cc) * self.pc + hsig * np.sqrt(self.cc * (2 - self.cc) * self.mueff) * step
        self.cov = (
            (1 - self.c1 - self.cmu) * self.cov
            + self.c1 * (np.outer(self.pc, self.pc) + (1 - hsig) * self.cc * (2 - self.cc) * self.cov)
            + self.cmu * (ysel.T * self.weights) @ ysel
        )
        self.sigma *= np.exp((self.cs / self.damps) * (np.linalg.norm(self.ps) / self.chin - 1))

    @property
    def spread(self) -> float:
        return self.sigma * float(np.sqrt(np.max(np.linalg.eigvalsh(self.cov))))


def cma_es(
    cost: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    sigma0: float,
    *,
    max_evaluations: int,
    population: int | None = None,
    blocks: list[np.ndarray] | None = None,
    seed: int = 0,
    tol: float = 1e-4,
    progress: Callable[[float], None] | None = None,
    cancel: CancelToken | None = None,
) -> tuple[np.ndarray, float, int, bool, list[float]]:
    """Minimise over the unit box [0, 1]^n with CMA-ES.

    Args:
        cost: batch function ``(B, n) -> (B,)``, or ``(B, n_blocks)`` with ``blocks``.
        blocks: index arrays partitioning the variables; each block has its own
            search distribution ranked by its own column of the cost (the sum is
            the objective). For a cost that is a sum of nearly separate terms,
            such as one per DoF, this converges far faster than one large search.

    Candidates outside the box are evaluated at their projection plus a
    quadratic penalty. Returns (best x, best total cost, evaluations,
    converged, best cost per generation).
    """
    rng = np.random.default_rng(seed)
    x0 = np.clip(np.asarray(x0, dtype=float), 0, 1)
    n = x0.size
    blocks = blocks or [np.arange(n)]
    lam = population or max(8, 4 + int(3 * np.log(n)))
    states = [_CmaState(x0[b], sigma0, lam) for b in blocks]

    def split(f: np.ndarray) -> np.ndarray:
        f = np.asarray(f, dtype=float)
        return f[:, None] if f.ndim == 1 else f

    f0 = split(cost(x0[None]))
    best_x, best_f = x0.copy(), float(f0.sum())
    evals, history, converged = 1, [best_f], False
    while evals + lam <= max_evaluations:
        _poll(cancel)
        x = np.empty((lam, n))
        for st, b in zip(states, blocks):
            x[:, b] = st.ask(rng)
        xc = np.clip(x, 0, 1)
        fb = split(cost(xc))
        evals += lam
        total = fb.sum(axis=1) + 1e2 * np.sum((x - xc) ** 2, axis=1)
        k = int(np.argmin(total))
        if total[k] < best_f:
            best_f, best_x = float(total[k]), xc[k].copy()
        history.append(best_f)
        for j, (st, b) in enumerate(zip(states, blocks)):
            col = fb[:, j] if fb.shape[1] == len(blocks) else fb.sum(axis=1)
            st.tell(col + 1e2 * np.sum((x[:, b] - xc[:, b]) ** 2, axis=1))
        if progress is not None:
            progress(evals / max_evaluations)
        if max(st.spread for st in states) < tol:
            converged = True
            break
    return best_x, best_f, evals, converged, history


# ---- stage 2 --------------------------------------------------------------------------------


class _ParameterSpace:
    """Maps the unit box onto (F_o, l_mr, r) per muscle and qr per DoF within the bounds."""

    def __init__(self, muscles: MuscleSet, dofs: list[str], max_torque_ratio: float = 4.0) -> None:
        self.muscles, self.dofs = muscles, dofs
        self.f0 = muscles.array("max_isometric_force")
        self.lo = muscles.array("optimal_fiber_length")
        self.r0 = muscles.array("moment_arm")
        self.t0 = np.abs(self.r0) * self.f0
        if np.any(self.r0 == 0):
            raise InputError("every muscle needs a non-zero initial moment arm (its sign says its action)")
        self.dof_of = np.array([dofs.index(m.dof) for m in muscles.muscles])
        self.nm = len(muscles.muscles)
        self.n = 3 * self.nm + len(dofs)
        # Bounds of the peak torque, relative to each unit's own literature value.
        # (Relative to the DoF's strongest unit instead, so that a weak
        # antagonist may match its partner, made the throwing fit worse.)
        self.log_lo = np.log(MIN_TORQUE_RATIO * self.t0)
        self.log_hi = np.log(max(max_torque_ratio, 2 * MIN_TORQUE_RATIO) * self.t0)

    def blocks(self) -> list[np.ndarray]:
        """Variable indices per DoF: its muscles' F_o, l_mr, r and its qr."""
        out = []
        for k in range(len(self.dofs)):
            rows = np.flatnonzero(self.dof_of == k)
            out.append(np.concatenate([rows, self.nm + rows, 2 * self.nm + rows, [3 * self.nm + k]]))
        return out

    def decode(self, u: np.ndarray) -> MuscleSet:
        u = np.clip(u, 0, 1)
        nm = self.nm
        # The first block is the peak isometric torque |r| F_o, not F_o: with r
        # free too, F_o and r trade against each other almost exactly, while
        # the torque and the moment arm (fibre excursion) are nearly independent.
        torque = np.exp(self.log_lo + u[:nm] * (self.log_hi - self.log_lo))
        l_mr = self.lo * (0.8 + 0.4 * u[nm : 2 * nm])
        r = self.r0 * np.exp(np.log(0.25) + u[2 * nm : 3 * nm] * np.log(16.0))
        qr = -np.pi + 2 * np.pi * u[3 * nm :]
        return self.muscles.with_parameters(torque / np.abs(r), l_mr, r, qr[self.dof_of])

    def encode(self, muscles: MuscleSet) -> np.ndarray:
        nm = self.nm
        u = np.empty(self.n)
        torque = np.abs(muscles.array("moment_arm")) * muscles.array("max_isometric_force")
        u[:nm] = (np.log(torque) - self.log_lo) / (self.log_hi - self.log_lo)
        u[nm : 2 * nm] = (muscles.array("rest_length") / self.lo - 0.8) / 0.4
        u[2 * nm : 3 * nm] = (np.log(muscles.array("moment_arm") / self.r0) - np.log(0.25)) / np.log(16.0)
        qr = muscles.array("rest_angle")
        for k, _ in enumerate(self.dofs):
            u[3 * nm + k] = (qr[self.dof_of == k][0] + np.pi) / (2 * np.pi)
        return np.clip(u, 0, 1)


def _design_start(
    space: _ParameterSpace,
    u0: np.ndarray,
    f0: np.ndarray,
    cost: Callable[[np.ndarray], np.ndarray],
    n_points: int,
) -> np.ndarray:
    """The start of the global search: the best of ``u0`` and a space-filling design, per DoF.

    The design is an unscrambled Sobol sequence (the same for every seed), so
    the start never depends on luck. Each DoF block takes the design point whose
    own cost term is lowest; for a cost made of nearly separate DoF terms the
    blocks combine. A single CMA-ES started from the literature values lands in
    whichever basin is nearest: on the throwing sample, a stiff co-contracted
    elbow (r^2 about 0.1) or the right one, depending on the seed.
    """
    from scipy.stats import qmc

    m = int(np.ceil(np.log2(n_points + 1)))
    points = qmc.Sobol(space.n, scramble=False).random_base2(m)[1 : n_points + 1]
    f = cost(points)
    blocks = space.blocks()
    if f.ndim == 1 or f.shape[1] != len(blocks):
        k = int(np.argmin(np.asarray(f).reshape(len(points), -1).sum(axis=1)))
        return points[k].copy() if f[k].sum() < f0.sum() else u0
    candidates = np.vstack([u0, points])
    fc = np.vstack([f0[None], f])
    u = u0.copy()
    for j, b in enumerate(blocks):
        u[b] = candidates[int(np.argmin(fc[:, j])), b]
    return u


def _parameter_fit(
    sim: Simulator,
    activations: np.ndarray,
    rate_hz: float,
    *,
    seed: int,
    max_evaluations: int,
    polish_iterations: int,
    sigma0: float,
    progress: Callable[[float], None],
    cancel: CancelToken | None,
    start: MuscleSet | None = None,
    population: int = 16,
    design: int = 0,
    restarts: int = 1,
    search_sim: Simulator | None = None,
    max_torque_ratio: float = 4.0,
) -> tuple[MuscleSet, float, float, int, bool, list[float]]:
    """CMA-ES then Gauss-Newton over the simulator's muscles.

    The bounds are relative to ``sim.muscles`` (the initial values); the
    search starts at ``start`` (default: the initial values). ``search_sim``
    (same muscles and window, a coarser step) runs the design and the global
    search; the start, the polish and the result use ``sim``.
    """
    space = _ParameterSpace(sim.muscles, sim.muscle_dofs, max_torque_ratio)
    target = sim.target
    count = [0]

    def batch_q(u: np.ndarray, on: Simulator = sim):
        models = on.models_for([space.decode(x) for x in u])
        res = on.run_batch(activations, models=models, rate_hz=rate_hz)
        count[0] += len(u)
        return res

    def cost(u: np.ndarray, on: Simulator = sim) -> np.ndarray:
        res = batch_q(u, on)
        return _costs(res.q, on.target, res.stable, per_dof=True)

    coarse = search_sim or sim

    def search_cost(u: np.ndarray) -> np.ndarray:
        return cost(u, coarse)

    u0 = space.encode(start if start is not None else sim.muscles)
    f_start = cost(u0[None])[0]
    cost0 = float(f_start.sum())
    u_initial = u0
    if design > 0:
        f_coarse = f_start if coarse is sim else search_cost(u0[None])[0]
        u0 = _design_start(space, u0, f_coarse, search_cost, design)
        progress(0.1)
    budget_cma = max(0, max_evaluations - (polish_iterations * (space.n + 1) + 1) - count[0])
    # Independent short searches from the same start, the best kept: one
    # search falls into a poor basin now and then, all of them rarely do.
    u_best, f_best, converged, history = u0, float("inf"), False, []
    for i in range(max(1, restarts)):
        part = restarts and 0.8 / max(1, restarts)
        u_i, f_i, _, conv_i, hist_i = cma_es(
            search_cost,
            u0,
            sigma0,
            max_evaluations=budget_cma // max(1, restarts),
            population=population,
            blocks=space.blocks(),
            seed=seed * 7919 + i,
            progress=lambda f, i=i, part=part: progress(0.1 + part * (i + f)),
            cancel=cancel,
        )
        history.extend(hist_i)
        converged = converged or conv_i
        if f_i < f_best:
            u_best, f_best = u_i, f_i
    if coarse is not sim:
        f_best = float(cost(u_best[None])[0].sum())
    if f_best > cost0:
        u_best, f_best = u_initial, cost0
    if polish_iterations > 0 and f_best < UNSTABLE_COST:
        sst = np.maximum(np.sum((target - target.mean(axis=-1, keepdims=True)) ** 2, axis=-1), 1e-12)
        scale = 1.0 / np.sqrt(sst)[:, None]
        sub = slice(None, None, 4)
        step = 1e-3

        def residuals_batch(u: np.ndarray) -> np.ndarray:
            res = batch_q(u)
            r = (res.q - target[None]) * scale[None]
            r = np.where(np.isfinite(r), r, 10.0)
            return r[:, :, sub].reshape(len(u), -1) * 2.0  # *2: subsampling every 4th step

        cache: dict[bytes, np.ndarray] = {}

        def fun(u: np.ndarray) -> np.ndarray:
            key = u.tobytes()
            if key not in cache:
                cache[key] = residuals_batch(u[None])[0]
            return cache[key]

        def jac(u: np.ndarray) -> np.ndarray:
            _poll(cancel)
            h = np.where(u + step <= 1, step, -step)
            pts = u[None] + np.diag(h)
            rs = residuals_batch(pts)
            base = fun(u)
            progress(0.8 + 0.2 * min(1.0, count[0] / max(max_evaluations, 1)))
            return ((rs - base[None]) / h[:, None]).T

        try:
            sol = least_squares(
                fun, u_best, jac=jac, bounds=(0, 1), method="trf", max_nfev=polish_iterations, x_scale=0.05
            )
            f_pol = float(cost(sol.x[None])[0].sum())
            if f_pol < f_best:
                u_best, f_best = sol.x, f_pol
                history.append(f_best)
            converged = converged or sol.status > 0
        except Cancelled:
            raise
    return space.decode(u_best), cost0, f_best, count[0], converged, history


def optimise_parameters(
    sim: Simulator,
    synergies: np.ndarray,
    coefficients: np.ndarray,
    rate_hz: float,
    *,
    mode: str = "joint",
    seed: int = 0,
    max_evaluations: int = 2000,
    polish_iterations: int = 8,
    sigma0: float = 0.15,
    design: int = 64,
    restarts: int = 2,
    search_timestep_s: float | None = 0.002,
    max_torque_ratio: float = 4.0,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> ParameterResult:
    """Stage 2, equation 7 (see the module docstring).

    Args:
        sim: simulator with the initial muscles (left unchanged).
        synergies, coefficients: W (n_muscles, N) and C (N, n_ctrl) at ``rate_hz``.
        mode: ``"joint"`` (all muscle DoF at once) or ``"per_dof"`` (the paper's).
        seed: seed of the global search.
        max_evaluations: simulations allowed, design and polish included (per
            DoF in ``per_dof`` mode); a 2 ms simulation counts as one.
        polish_iterations: Gauss-Newton iterations after the global search.
        sigma0: initial CMA-ES step in the unit box.
        design: points of the space-filling design that picks the search's start.
        restarts: independent CMA-ES runs sharing the budget (the best is kept).
        search_timestep_s: time step of the design and the global search (a
            coarser step is about 2.5 times faster; r^2 differs by about 0.002
            on the throwing sample); the polish and the result use ``sim``'s
            step. None: ``sim``'s step throughout.
        max_torque_ratio: upper search bound of each muscle's peak isometric
            torque ``|r| F_o``, times its initial value (the lower is 0.02).
    """
    if mode not in ("joint", "per_dof"):
        raise InputError(f"mode must be 'joint' or 'per_dof', not {mode!r}", field="solve.parameter_mode")
    w, c = _check_inputs(sim, synergies, coefficients)
    t0 = time.perf_counter()
    initial = sim.muscles
    activations = w @ c
    stage = f"muscle parameters ({mode})"
    progress(0.0, stage)
    before = sim.run_batch(activations[None], rate_hz=rate_hz)
    r2_before = (
        r_squared(before.q[0], sim.target, sim.muscle_dofs)
        if before.stable[0]
        else {d: float("nan") for d in sim.muscle_dofs}
    )
    cost0 = float(_costs(before.q, sim.target, before.stable)[0])
    # The paper's procedure: each DoF with only its muscles, the others driven
    # (per_dof mode only; as a start for the joint search it misleads, see above).
    share = 1.0 if mode == "per_dof" else 0.0
    per_dof_budget = max_evaluations
    out = list(initial.muscles)
    n_eval, converged, history = 0, True, []
    n_dofs = len(sim.muscle_dofs)
    for k, dof in enumerate(sim.muscle_dofs if mode == "per_dof" else []):
        rows = initial.on(dof)
        sub = MuscleSet(tuple(initial.muscles[i] for i in rows), **_curve_constants(initial))
        part = subrange(progress, share * k / n_dofs, share * (k + 1) / n_dofs)
        sub_sim = sim.with_muscles(sub)
        fit, _, _, ne, conv, hist = _parameter_fit(
            sub_sim,
            activations[rows],
            rate_hz,
            seed=seed + k,
            max_evaluations=per_dof_budget,
            polish_iterations=polish_iterations if mode == "per_dof" else max(1, polish_iterations // 2),
            sigma0=sigma0,
            progress=lambda f, p=part, d=dof: p(f, f"{stage}: {d}"),
            cancel=cancel,
            design=design,
            search_sim=_coarse(sub_sim, search_timestep_s),
            max_torque_ratio=max_torque_ratio,
        )
        for j, i in enumerate(rows):
            out[i] = fit.muscles[j]
        n_eval += ne
        converged = converged and conv
        history.extend(hist)
    fitted = initial.with_parameters(
        [m.max_isometric_force for m in out],
        [m.rest_length for m in out],
        [m.moment_arm for m in out],
        [m.rest_angle for m in out],
    )
    if mode == "joint":
        # All muscle DoF free together, from the per-DoF result, within the same bounds.
        part = subrange(progress, share, 1.0)
        fitted, _, _, ne, converged, hist = _parameter_fit(
            sim,
            activations,
            rate_hz,
            seed=seed,
            max_evaluations=max(max_evaluations - n_eval, 1),
            polish_iterations=polish_iterations,
            sigma0=sigma0,
            progress=lambda f: part(f, stage),
            cancel=cancel,
            start=fitted,
            design=design,
            restarts=restarts,
            search_sim=_coarse(sim, search_timestep_s),
            max_torque_ratio=max_torque_ratio,
        )
        n_eval += ne
        history.extend(hist)
    final_sim_q = sim.run_batch(activations[None], models=sim.models_for([fitted]), rate_hz=rate_hz)
    cost = float(_costs(final_sim_q.q, sim.target, final_sim_q.stable)[0])
    improved = cost < cost0
    if not improved:
        warnings.warn(
            f"{stage} found nothing better than the initial parameters (cost {cost:.4g} vs {cost0:.4g}); keeping them",
            SynergyWarning,
            stacklevel=2,
        )
        fitted, cost, final_sim_q = initial, cost0, before
    if not converged:
        warnings.warn(
            f"{stage} stopped on its budget of {max_evaluations} simulations before converging; keeping the best found (cost {cost:.4g})",
            SynergyWarning,
            stacklevel=2,
        )
    r2_after = (
        r_squared(final_sim_q.q[0], sim.target, sim.muscle_dofs) if final_sim_q.stable[0] else dict(r2_before)
    )
    progress(1.0, stage)
    return ParameterResult(
        muscles=fitted,
        initial_muscles=initial,
        r2_before=r2_before,
        r2_after=r2_after,
        cost_before=cost0,
        cost=cost,
        n_evaluations=n_eval,
        converged=converged,
        improved=improved,
        mode=mode,
        time_s=time.perf_counter() - t0,
        history=history,
        q=final_sim_q.q[0],
    )


def _coarse(sim: Simulator, timestep_s: float | None) -> Simulator | None:
    """The same simulation at a coarser step for the global search (None: not coarser)."""
    if timestep_s is None or timestep_s <= sim.timestep * (1 + 1e-9):
        return None
    return sim.with_muscles(sim.muscles, timestep=float(timestep_s))


def _curve_constants(ms: MuscleSet) -> dict:
    return dict(
        lmin=ms.lmin,
        lmax=ms.lmax,
        vmax=ms.vmax,
        fpmax=ms.fpmax,
        fvmax=ms.fvmax,
        tau_ne=ms.tau_ne,
        tau_act=ms.tau_act,
        tau_deact=ms.tau_deact,
    )


def identifiable(muscles: MuscleSet) -> dict[str, dict[str, float]]:
    """Per muscle: the peak isometric torque ``|r| F_o`` (N m) and the joint angle of
    optimal fibre length ``qr + (l_mr - l_o) / r`` (rad). With one qr per DoF,
    l_mr and qr enter eq. 12 only through ``l_mr + r qr``, so these (not l_mr and
    qr separately) are what a fit can recover."""
    return {
        m.name: {
            "peak_torque": abs(m.moment_arm) * m.max_isometric_force,
            "optimal_angle": m.rest_angle + (m.rest_length - m.optimal_fiber_length) / m.moment_arm,
        }
        for m in muscles.muscles
    }


# ---- stage 3 --------------------------------------------------------------------------------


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


def _bspline_basis(n: int, rate_hz: float, knot_spacing_s: float) -> np.ndarray:
    """Cubic B-spline basis (n, K) with interior knots every ``knot_spacing_s``."""
    duration = (n - 1) / rate_hz
    k = max(1, int(round(duration / knot_spacing_s)))
    inner = np.linspace(0, duration, k + 1)
    knots = np.concatenate([[0.0] * 3, inner, [duration] * 3])
    t = np.arange(n) / rate_hz
    n_basis = len(knots) - 4
    basis = np.empty((n, n_basis))
    for i in range(n_basis):
        coef = np.zeros(n_basis)
        coef[i] = 1.0
        basis[:, i] = BSpline(knots, coef, 3, extrapolate=False)(t)
    return np.nan_to_num(basis)


def optimise_coefficients(
    sim: Simulator,
    synergies: np.ndarray,
    coefficients: np.ndarray,
    rate_hz: float,
    *,
    method: str = "horizon",
    seed: int = 0,
    knot_spacing_s: float = 0.1,
    regularisation: float = 1e-3,
    max_iterations: int = 30,
    lookahead_s: float = 0.03,
    additive: bool = False,
    tau_act: float = TAU_ACT,
    tau_ne: float = TAU_NE,
    max_knots: int = 32,
    jacobian_timestep_s: float | None = 0.002,
    refine_iterations: int = 10,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> CoefficientResult:
    """Stage 3: adapt C(t) with W fixed (see the module docstring).

    Args:
        sim: simulator with the (stage 2) muscles.
        synergies, coefficients: W and the recorded C (N, n_ctrl) at ``rate_hz``
            (the filter's T_e is ``1 / rate_hz``).
        method: ``"horizon"`` or ``"greedy"``.
        knot_spacing_s, regularisation, max_iterations: the horizon fit's gain
            resolution, penalty on log-gains, Gauss-Newton iterations.
        lookahead_s: the greedy fit's look-ahead window.
        additive: the horizon fit may also add a smooth non-negative excitation
            (one more spline per synergy), for bursts the recorded C(t) lacks.
        max_knots: at most this many gain intervals per synergy (long trials
            get a wider spacing than ``knot_spacing_s``).
        jacobian_timestep_s: the horizon fit's finite-difference Jacobian is
            simulated at this coarser step (about 2.5 times faster); the
            residuals and the result use ``sim``'s step. None: ``sim``'s step.
        refine_iterations: Gauss-Newton iterations per round of the horizon
            fit's balanced pass on knots twice as dense (0: no such pass).
    """
    if method not in ("horizon", "greedy"):
        raise InputError(
            f"method must be 'horizon' or 'greedy', not {method!r}", field="solve.coefficient_method"
        )
    w, c = _check_inputs(sim, synergies, coefficients)
    t0 = time.perf_counter()
    stage = f"coefficients ({method})"
    progress(0.0, stage)
    dt = 1.0 / rate_hz
    target = sim.target
    before = sim.run_batch((w @ c)[None], rate_hz=rate_hz)
    cost0 = float(_costs(before.q, target, before.stable)[0])
    r2_before = (
        r_squared(before.q[0], target, sim.muscle_dofs)
        if before.stable[0]
        else {d: float("nan") for d in sim.muscle_dofs}
    )
    if method == "horizon":
        raw, final, n_eval, converged = _horizon(
            sim,
            w,
            c,
            rate_hz,
            knot_spacing_s,
            regularisation,
            max_iterations,
            tau_act,
            tau_ne,
            progress,
            stage,
            cancel,
            additive=additive,
            max_knots=max_knots,
            coarse=_coarse(sim, jacobian_timestep_s),
            refine_iterations=refine_iterations,
        )
    else:
        raw, n_eval, converged = _greedy(sim, w, c, rate_hz, lookahead_s, progress, stage, cancel)
        final = activation_filter(raw, dt, tau_act, tau_ne)
    after = sim.run_batch((w @ final)[None], rate_hz=rate_hz)
    cost = float(_costs(after.q, target, after.stable)[0])
    improved = cost < cost0
    q_after = after.q[0]
    if not improved:
        warnings.warn(
            f"{stage} made the fit worse (cost {cost:.4g} vs {cost0:.4g}); the recorded coefficients are kept",
            SynergyWarning,
            stacklevel=2,
        )
        r2_after = (
            r_squared(q_after, target, sim.muscle_dofs)
            if after.stable[0]
            else {d: float("nan") for d in sim.muscle_dofs}
        )
        result_c, result_raw, q_after_kept, cost_kept = c.copy(), c.copy(), before.q[0], cost0
    else:
        r2_after = r_squared(q_after, target, sim.muscle_dofs)
        result_c, result_raw, q_after_kept, cost_kept = final, raw, q_after, cost
    if not converged:
        warnings.warn(
            f"{stage} stopped on its iteration budget before converging; keeping the best found",
            SynergyWarning,
            stacklevel=2,
        )
    corr = cross_correlation(c, final, rate_hz, max_lag_s=0.5)
    progress(1.0, stage)
    return CoefficientResult(
        coefficients=result_c,
        raw=result_raw,
        r2_before=r2_before,
        r2_after=r2_after,
        cost_before=cost0,
        cost=cost_kept,
        improved=improved,
        method=method,
        correlation=corr,
        n_evaluations=n_eval,
        converged=converged,
        time_s=time.perf_counter() - t0,
        q=q_after_kept,
    )


def _horizon(
    sim,
    w,
    c,
    rate_hz,
    knot_spacing_s,
    regularisation,
    max_iterations,
    tau_act,
    tau_ne,
    progress,
    stage,
    cancel,
    additive=False,
    max_knots=32,
    coarse=None,
    balance_rounds=2,
    refine_iterations=0,
    refine_rounds=REFINE_ROUNDS,
):
    dt = 1.0 / rate_hz
    n_syn, n = c.shape
    excitation = inverse_activation_filter(c, dt, tau_act, tau_ne)
    duration = (n - 1) / rate_hz
    spacing = max(knot_spacing_s, duration / max(1, max_knots))
    basis = _bspline_basis(n, rate_hz, spacing)
    k = basis.shape[1]
    target = sim.target
    sst = np.maximum(np.sum((target - target.mean(axis=-1, keepdims=True)) ** 2, axis=-1), 1e-12)
    scale = 1.0 / np.sqrt(sst)[:, None]
    # Residuals every 4 ms: the same instants on the fine and the coarse simulator.
    stride = max(1, int(round(0.004 / sim.timestep)))
    sub = slice(None, None, stride)
    fd_sim, fd_sub = sim, sub
    if coarse is not None:
        c_stride = 0.004 / coarse.timestep
        if abs(c_stride - round(c_stride)) < 1e-6 and round(c_stride) >= 1:
            n_fine = len(range(0, sim.n_steps, stride))
            n_coarse = len(range(0, coarse.n_steps, int(round(c_stride))))
            if n_fine == n_coarse:
                fd_sim, fd_sub = coarse, slice(None, None, int(round(c_stride)))
    weight = np.sqrt(stride)  # the subsampled sum stands for every step's
    lam = np.sqrt(regularisation)
    count = [0]

    n_gain = n_syn * k
    # Additive part: a smooth non-negative excitation that can add a burst the
    # recording lacks; exp(.) - 1 is 0 at the start with a non-zero gradient.
    add_scale = 0.05 * np.maximum(excitation.max(axis=1, keepdims=True), 1e-3)

    def coeffs(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        theta = theta.reshape(theta.shape[0], -1)
        gains = np.exp(np.einsum("bnk,tk->bnt", theta[:, :n_gain].reshape(-1, n_syn, k), basis))
        raw = excitation[None] * gains
        if additive:
            extra = np.exp(np.einsum("bnk,tk->bnt", theta[:, n_gain:].reshape(-1, n_syn, k), basis)) - 1.0
            raw = np.maximum(raw + add_scale[None] * extra, 0.0)
        return raw, activation_filter(raw, dt, tau_act, tau_ne)

    def residuals_batch(theta: np.ndarray, on=sim, on_sub=sub) -> np.ndarray:
        _, final = coeffs(theta)
        res = on.run_batch(np.einsum("mn,bnt->bmt", w, final), rate_hz=rate_hz)
        count[0] += len(theta)
        r = (res.q - on.target[None]) * (scale * dof_weight[:, None])[None]
        r = np.where(np.isfinite(r), r, 10.0)
        return np.concatenate(
            [r[:, :, on_sub].reshape(len(theta), -1) * weight, lam * penalty(theta)], axis=1
        )

    cache: dict[bytes, np.ndarray] = {}
    dof_weight = np.ones(len(sim.muscle_dofs))

    def penalty(theta):
        parts = theta.reshape(len(theta), -1, k)
        mean = parts.mean(axis=-1, keepdims=True)
        return (SHAPE_PENALTY * (parts - mean) + LEVEL_PENALTY * mean).reshape(len(theta), -1)

    def fun(theta):
        key = theta.tobytes() + dof_weight.tobytes()
        if key not in cache:
            cache[key] = residuals_batch(theta[None])[0]
        return cache[key]

    step = 1e-3
    iteration = [0]

    def jac(theta):
        _poll(cancel)
        iteration[0] += 1
        progress(min(0.95, iteration[0] / (max_iterations + 1)), stage)
        pts = np.vstack([theta[None], theta[None] + step * np.eye(theta.size)])
        rs = residuals_batch(pts, fd_sim, fd_sub)
        return ((rs[1:] - rs[:1]) / step).T

    theta0 = np.zeros(n_gain * (2 if additive else 1))
    sol = least_squares(fun, theta0, jac=jac, method="trf", max_nfev=max_iterations, x_scale=0.3)
    converged = sol.status > 0
    # Balance: the sum of 1 - r^2 lets one DoF carry most of the error (with
    # two synergies for three DoF something must give). Re-weighting each DoF
    # by its share of the error (a step towards the best worst DoF) and
    # refitting spreads it; the balanced result is kept only if its worst
    # DoF is better and its total cost at most 25 % higher.
    n_dof_res = len(sim.muscle_dofs) * len(range(0, sim.n_steps, stride))
    for _ in range(0 if refine_iterations > 0 else balance_rounds):
        base = fun(sol.x)[:n_dof_res].reshape(len(sim.muscle_dofs), -1) / dof_weight[:, None]
        e = np.sum(base**2, axis=1)
        if not np.all(np.isfinite(e)) or e.sum() <= 0:
            break
        previous = (sol.x, e)
        dof_weight = np.sqrt(e / e.mean())
        sol_b = least_squares(
            fun, sol.x, jac=jac, method="trf", max_nfev=max(2, max_iterations // 2), x_scale=0.3
        )
        dof_weight = np.ones(len(sim.muscle_dofs))
        e_b = np.sum(fun(sol_b.x)[:n_dof_res].reshape(len(sim.muscle_dofs), -1) ** 2, axis=1)
        if e_b.max() < previous[1].max() and e_b.sum() <= 1.25 * previous[1].sum():
            sol = sol_b
        else:
            break
    if refine_iterations > 0:
        # Coarse to fine: the same fit on knots twice as dense, started from the
        # coarse gains (the coarse spline space nests in the fine one, so the
        # start reproduces the coarse result). Each round weights every DoF by
        # its accumulated share of the error (iteratively re-weighted towards
        # the best worst DoF; re-weighting from the last round's errors alone
        # swings between elbow and wrist); a round is kept only if its worst
        # DoF is better and the total at most 25 % above the coarse fit's.
        coarse_basis, coarse_k = basis, k

        def dof_errors(x: np.ndarray) -> np.ndarray:
            saved = dof_weight.copy()
            dof_weight[:] = 1.0
            e = np.sum(fun(x)[:n_dof_res].reshape(len(sim.muscle_dofs), -1) ** 2, axis=1)
            dof_weight[:] = saved
            return e

        e_best = e_coarse = dof_errors(sol.x)
        intervals = max(1, int(round(duration / spacing)))
        basis = _bspline_basis(n, rate_hz, duration / (2 * intervals))
        k = basis.shape[1]
        n_gain = n_syn * k
        proj = np.linalg.lstsq(basis, coarse_basis, rcond=None)[0]
        x_best = np.einsum("kc,pnc->pnk", proj, sol.x.reshape(-1, n_syn, coarse_k)).reshape(-1)
        cache.clear()
        refined, e_last, w_acc = False, e_best, np.ones(len(sim.muscle_dofs))
        for _ in range(refine_rounds):
            if not (np.all(np.isfinite(e_last)) and e_last.sum() > 0):
                break
            w_acc = w_acc * np.sqrt(e_last / e_last.mean())
            w_acc = w_acc / np.sqrt(np.mean(w_acc**2))
            dof_weight[:] = w_acc
            sol_f = least_squares(fun, x_best, jac=jac, method="trf", max_nfev=refine_iterations, x_scale=0.3)
            dof_weight[:] = 1.0
            e_last = dof_errors(sol_f.x)
            if e_last.max() < e_best.max() and e_last.sum() <= 1.25 * e_coarse.sum():
                x_best, e_best, refined = sol_f.x, e_last, True
        if refined:
            sol.x = x_best
        else:
            basis, k, n_gain = coarse_basis, coarse_k, n_syn * coarse_k
            cache.clear()
    raw, final = coeffs(sol.x[None])
    return raw[0], final[0], count[0], converged


def _greedy(sim, w, c, rate_hz, lookahead_s, progress, stage, cancel):
    """The paper's eq. 8: per control sample, C(t_h) >= 0 minimising the error ahead."""
    period = int(round(1.0 / (rate_hz * sim.timestep)))
    if period < 1:
        raise InputError(f"control rate {rate_hz:g} Hz is faster than the simulation step", field="rate_hz")
    look = max(period, int(round(lookahead_s / sim.timestep)))
    n_syn, n = c.shape
    target = sim.target
    sst = np.maximum(np.sum((target - target.mean(axis=-1, keepdims=True)) ** 2, axis=-1), 1e-12)
    rows = [sim.dof_names.index(d) for d in sim.muscle_dofs]
    state = sim.initial_state
    raw = np.zeros_like(c)
    cmax = max(1.0, 2.0 * float(c.max()))
    n_eval = 0
    converged = True
    n_ctrl = min(n, (sim.n_steps - 1) // period)
    fd_step = 1e-4
    for j in range(n_ctrl):
        _poll(cancel)
        start = j * period
        horizon = min(look, sim.n_steps - 1 - start)
        tgt = target[:, start + 1 : start + 1 + horizon]

        def evaluate(cands: np.ndarray, start=start, horizon=horizon, tgt=tgt, state=state) -> np.ndarray:
            a = np.clip(cands @ w.T, 0, 1)[:, :, None] * np.ones(horizon)
            states = sim.states_from(state, start, a)
            q = np.swapaxes(sim.qpos_of(states)[:, :, rows], 1, 2)
            err = np.sum((q - tgt[None]) ** 2, axis=-1) / sst[None]
            return np.where(np.isfinite(err.sum(axis=1)), err.sum(axis=1), UNSTABLE_COST)

        def fg(x: np.ndarray, evaluate=evaluate) -> tuple[float, np.ndarray]:
            pts = np.vstack([x, x[None] + fd_step * np.eye(n_syn)])
            f = evaluate(pts)
            return float(f[0]), (f[1:] - f[0]) / fd_step

        x0 = raw[:, j - 1] if j > 0 else c[:, 0]
        sol = minimize(
            fg, x0, jac=True, method="L-BFGS-B", bounds=[(0.0, cmax)] * n_syn, options={"maxiter": 20}
        )
        n_eval += sol.nfev * (n_syn + 1)
        converged = converged and sol.success
        raw[:, j] = sol.x
        a = np.clip(w @ sol.x, 0, 1)[None, :, None] * np.ones(period)
        state = sim.states_from(state, start, a)[0, -1]
        if j % 10 == 0:
            progress(j / n_ctrl, stage)
    raw[:, n_ctrl:] = raw[:, n_ctrl - 1 : n_ctrl] if n_ctrl > 0 else c[:, n_ctrl:]
    return raw, n_eval, converged
