"""The shape of a new C(t): gains and a smooth multiplicative modulation of each synergy.

A new throw's coefficients are the nearest recorded throw's, reshaped::

    C_i(t) = C_near,i(t) * exp(l_i + sum_k a_ik B_k(t))

``l_i`` is the log-gain of synergy ``i`` (its intensity) and ``a_ik`` the
log-modulation at knot ``k``: the ``B_k`` are normalised Gaussian bumps
centred on ``n_knots`` knots spread evenly from ``knot_span_s[0]`` before to
``knot_span_s[1]`` after the recorded release (0.6 s before to 0.3 s after
by default: wind-up, acceleration, braking), one knot spacing wide; they sum
to 1 at every instant, so equal ``a_ik`` are a gain and the modulation
levels off to the end knots' values outside the span. Every factor is
positive: C(t) stays non-negative. The modulation is regularised towards 1
(a log-modulation of ``knot_scale`` costs as much as a 5 cm miss) and held
within a factor ``exp(MAX_LOG_MODULATION)`` = 2, and each synergy's new C(t)
must keep a correlation of at least ``min_correlation`` with the recorded one.

The parameters of B candidate throws are one array ``(B, N (1 + K))``: the N
log-gains, then the N x K log-modulations row by row.

:func:`shape_search` is the search's move when changing the miss along its
gradient runs into a limit (a joint's recorded range, an activation of 1, the
correlation): a small seeded evolution strategy over gains and knots, every
release step of the window tried for each candidate.

Public API: :class:`Shape`, :func:`make_shape`, :func:`correlations`, :func:`shape_search`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_LOG_MODULATION = float(np.log(2.0))  # the modulation stays within a factor 2 either way
GAIN_SCALE = 0.5  # a log-gain of 0.5 costs as much as a 5 cm miss
# the shape search weighs the regularisation a tenth: there the landing comes first, the style being
# held by the hard limits (correlation, modulation bounds, joint ranges, activations)
SEARCH_STYLE_WEIGHT = 0.1


@dataclass(frozen=True)
class Shape:
    """Gains and knots of N synergies over a window of ``n_ctrl`` coefficient samples.

    Attributes:
        n_synergies: N.
        basis: ``(K, n_ctrl)`` the normalised bumps (K = 0: gains only).
        knot_times_s: ``(K,)`` knot times from the window's start, s.
        knot_scale: prior scale of a log-modulation (regularisation towards 1).
    """

    n_synergies: int
    basis: np.ndarray
    knot_times_s: np.ndarray
    knot_scale: float = 0.25

    @property
    def n_knots(self) -> int:
        return int(self.basis.shape[0])

    @property
    def size(self) -> int:
        return self.n_synergies * (1 + self.n_knots)

    @property
    def scales(self) -> np.ndarray:
        """Prior scale of each parameter ``(P,)``: gains, then knots."""
        n, k = self.n_synergies, self.n_knots
        return np.concatenate([np.full(n, GAIN_SCALE), np.full(n * k, self.knot_scale)])

    def from_gains(self, log_gains: np.ndarray) -> np.ndarray:
        """Parameters ``(B, P)`` of log-gains ``(B, N)``, the modulation flat (1)."""
        log_gains = np.atleast_2d(log_gains)
        out = np.zeros((log_gains.shape[0], self.size))
        out[:, : self.n_synergies] = log_gains
        return out

    def split(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Log-gains ``(B, N)`` and log-modulations ``(B, N, K)`` of parameters ``(B, P)``."""
        params = np.atleast_2d(params)
        n = self.n_synergies
        return params[:, :n], params[:, n:].reshape(params.shape[0], n, self.n_knots)

    def log_factor(self, params: np.ndarray) -> np.ndarray:
        """``log(C / C_near)`` ``(B, N, n_ctrl)``."""
        log_g, a = self.split(params)
        return log_g[:, :, None] + np.einsum("bnk,kt->bnt", a, self.basis)

    def coefficients(self, recorded: np.ndarray, params: np.ndarray) -> np.ndarray:
        """C ``(B, N, n_ctrl)`` of parameters ``(B, P)`` from the recorded C ``(N, n_ctrl)``."""
        return np.exp(self.log_factor(params)) * recorded[None]

    def regularisation(self, params: np.ndarray) -> np.ndarray:
        """Cost ``(B,)`` in m^2 of moving away from the recorded C(t) (gains 1, modulation 1)."""
        return ((0.05 * np.atleast_2d(params) / self.scales) ** 2).sum(axis=1)

    def out_of_bounds(self, params: np.ndarray) -> np.ndarray:
        """How far ``(B,)`` any log-modulation goes beyond +-MAX_LOG_MODULATION."""
        _, a = self.split(params)
        if a.size == 0:
            return np.zeros(np.atleast_2d(params).shape[0])
        return np.maximum(np.abs(a) - MAX_LOG_MODULATION, 0.0).max(axis=(1, 2))


def make_shape(
    n_synergies: int,
    n_ctrl: int,
    rate_hz: float,
    release_s: float,
    n_knots: int = 4,
    knot_span_s: tuple[float, float] = (0.6, 0.3),
    knot_scale: float = 0.25,
) -> Shape:
    """The :class:`Shape` of a window whose recorded release is ``release_s`` after its start."""
    t = np.arange(n_ctrl) / float(rate_hz)
    if n_knots <= 0:
        return Shape(n_synergies, np.zeros((0, n_ctrl)), np.zeros(0), knot_scale)
    lo = max(release_s - knot_span_s[0], 0.0)
    hi = min(release_s + knot_span_s[1], t[-1])
    knots = np.linspace(lo, hi, n_knots) if n_knots > 1 else np.array([release_s])
    width = (hi - lo) / (n_knots - 1) if n_knots > 1 else knot_span_s[0] + knot_span_s[1]
    phi = np.exp(-0.5 * ((t[None] - knots[:, None]) / max(width, 1e-3)) ** 2)
    return Shape(n_synergies, phi / phi.sum(axis=0, keepdims=True), knots, knot_scale)


def correlations(recorded: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Pearson correlation ``(B, N)`` of each synergy's C ``(B, N, T)`` with the recorded ``(N, T)``."""
    a = recorded - recorded.mean(axis=1, keepdims=True)
    b = C - C.mean(axis=2, keepdims=True)
    num = np.einsum("nt,bnt->bn", a, b)
    den = np.sqrt((a * a).sum(axis=1)[None] * (b * b).sum(axis=2))
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def shape_search(problem, p: np.ndarray, options, log: list, cancel=None) -> tuple[np.ndarray, int]:
    """Search the gains and knots around ``p`` (P,) for the lowest cost, every release step tried.

    Where the miss cannot be zeroed along its gradient (the joint ranges, the
    activations or the release stop it), the best release moves with the
    parameters, so the search is a small evolution strategy in the
    parameters scaled by their prior scales: ``options.shape_population``
    candidates a batch, rolled out with the ball held and every release step of
    the window tried for each (as the grid), the mean moved to the best
    quarter's, the step shrunk when a batch finds nothing better; at most
    ``options.shape_iterations`` batches (seeded: the same throw every time).
    The regularisation counts a tenth (``SEARCH_STYLE_WEIGHT``) here: at a
    miss of 10 cm it would otherwise hold the search back as much as the miss
    pulls it on. Returns the best parameters and their release candidate.
    """
    shape: Shape = problem.shape
    rng = np.random.default_rng(20161)
    sigma = shape.scales
    ev = problem.evaluate(p[None])
    cost = problem.total(ev, p[None], SEARCH_STYLE_WEIGHT)[0]
    best_r = int(np.argmin(cost))
    best, best_cost, best_miss = p.copy(), float(cost[best_r]), float(ev["miss"][0, best_r])
    mean, step, lam = best.copy(), 0.5, int(options.shape_population)
    mu = max(2, lam // 4)
    weights = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    weights /= weights.sum()
    for it in range(options.shape_iterations):
        if cancel is not None:
            cancel.check()
        cand = mean[None] + step * rng.standard_normal((lam, p.size)) * sigma[None]
        ev = problem.evaluate(cand)
        total = problem.total(ev, cand, SEARCH_STYLE_WEIGHT)
        r = total.argmin(axis=1)
        c = total[np.arange(lam), r]
        order = np.argsort(c)
        mean = weights @ cand[order[:mu]]
        i = int(order[0])
        improved = c[i] < best_cost
        if improved:
            best, best_cost, best_r, best_miss = (
                cand[i].copy(),
                float(c[i]),
                int(r[i]),
                float(ev["miss"][i, r[i]]),
            )
        step *= 1.2 if improved else 0.6
        log.append({"shape_batch": it + 1, "candidates": lam, "miss_m": best_miss, "step": step})
        if best_miss <= 0.5 * options.tolerance_m:
            break
    return best, best_r
