"""The per-frame solver of the marker fit: a projected, batched Levenberg-Marquardt.

:func:`gauss_newton` fits the coordinates of a batch of independent frames to
their markers at once (numpy, vectorised over the batch), with the joint
limits as an active set, the ball-joint steps of :mod:`synergy_addon.mocap.joints`
and the analytic Jacobian of :class:`synergy_addon.mocap.kinematics.MarkerProblem`,
which is kept while the steps stay small (a chord step).

Units: metres and radians.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np

from ..logs import get_logger
from .joints import fixed_axes, step_balls

if TYPE_CHECKING:
    from .kinematics import MarkerProblem

# the Jacobian is evaluated again once the accepted steps since the last evaluation exceed this (rad / m)
_REUSE_RAD = 2e-3

log = get_logger(__name__)


def gauss_newton(
    problem: MarkerProblem,
    target: np.ndarray,
    w: np.ndarray,
    q0: np.ndarray,
    free: np.ndarray,
    max_iter: int,
    tol: float,
    damping: float,
    prior: float,
    balls: np.ndarray | None = None,
):
    """Projected Levenberg-Marquardt, batched over independent frames.

    ``target`` ``(B, n_markers, 3)`` (zeros where missing), ``w`` ``(B, n_markers)``
    (sqrt weights, 0 where missing), ``q0`` ``(B, n_dofs)`` the warm start.
    ``balls``: DoF triples moved as ball joints (:mod:`synergy_addon.mocap.joints`:
    steps are rotations about axes held in the parent frame, no gimbal lock).
    Returns q ``(B, n_dofs)``, model markers ``(B, n_markers, 3)``, the weighted
    Jacobian of the free DoF ``(B, 3 n_markers, n_free)`` (rows: x of every marker,
    then y, then z; evaluated near the solution) and the cost ``(B,)``.
    """
    model = problem.model
    col = {int(d): k for k, d in enumerate(free)}
    balls = _stepped_balls(balls, col, q0)
    in_ball = np.isin(free, balls.ravel())
    q = q0.copy()
    x, rot, axis_w, origin_w, r, cost = _evaluate(problem, target, w, q)
    lam = np.full(q0.shape[0], damping)
    done = np.zeros(q0.shape[0], dtype=bool)
    jt, stale = None, np.inf
    fs = slice(None) if np.array_equal(free, np.arange(model.n_dofs)) else free  # views when all are free
    lo_f, hi_f, q0_f = model.lower[fs], model.upper[fs], q0[:, fs]
    debug = log.isEnabledFor(logging.DEBUG)
    cost_start = float(np.max(cost)) if debug else 0.0
    iterations = 0
    for _ in range(max_iter):
        iterations += 1
        if stale > _REUSE_RAD:
            # near the minimum the Jacobian hardly changes: it is kept while the steps since it
            # was evaluated add up to less than _REUSE_RAD (a chord step; r is always fresh)
            jt, h_jac = _weighted_jacobian(problem, balls, x, rot, axis_w, origin_w, free, w)
            stale = 0.0
        qf = q[:, fs]
        h, g = _damped_system(h_jac, jt, r, lam, prior, qf - q0_f)
        step = _limited_step(h, g, qf, lo_f, hi_f, in_ball)
        # converged before trying the step: it is tiny, or the linear model promises no real decrease
        total_old = cost + prior * np.sum((qf - q0_f) ** 2, axis=1)
        promised = 2.0 * np.sum(g * step, axis=1) - np.einsum("bi,bij,bj->b", step, h_jac, step)
        done |= (np.max(np.abs(step), axis=1) < 1e-2 * tol) | (promised <= 1e-6 * total_old + 1e-14)
        if done.all():
            break
        q_new = q.copy()
        q_new[:, fs] = np.clip(qf + step, lo_f, hi_f)
        if balls.size:
            step_balls(model, balls, rot, q, q_new, step, col)
        x_new, rot_new, axis_new, origin_new, r_new, cost_new = _evaluate(problem, target, w, q_new)
        pen_new = prior * np.sum((q_new[:, fs] - q0_f) ** 2, axis=1)
        better = (cost_new + pen_new <= total_old) & ~done
        moved = np.max(np.abs(q_new - q), axis=1)
        # converged: a tiny step (accepted or not), or no longer any real decrease of the cost
        # (a rejected step that changes the cost by a hair is also the end: it is rounding noise)
        small_gain = np.abs(total_old - cost_new - pen_new) <= 1e-6 * total_old + 1e-14
        q, x, r, cost, axis_w, origin_w, rot = _take(
            better,
            (q, x, r, cost, axis_w, origin_w, rot),
            (q_new, x_new, r_new, cost_new, axis_new, origin_new, rot_new),
        )
        lam = np.where(better, np.maximum(lam * 0.3, 1e-7), np.minimum(lam * 10.0, 1e6))
        stale += float(np.max(np.where(better, moved, 0.0)))
        done |= (moved < tol) | small_gain | (lam >= 1e6)
        if done.all():
            break
    if debug:
        _log_run(q.shape[0], iterations, max_iter, int(done.sum()), cost_start, float(np.max(cost)))
    return q, x, None if jt is None else np.swapaxes(jt, 1, 2), cost


def _log_run(n_frames, iterations, max_iter, converged, cost_start, cost_end) -> None:
    log.debug(
        "Gauss-Newton: %d frame(s), %d of %d iteration(s), %d converged, worst weighted cost %.3g -> %.3g m^2",
        n_frames,
        iterations,
        max_iter,
        converged,
        cost_start,
        cost_end,
    )


def _evaluate(problem: MarkerProblem, target: np.ndarray, w: np.ndarray, q: np.ndarray) -> tuple:
    """At ``q``: model markers, segment rotations, joint axes and origins, weighted residuals, cost."""
    x, rot, _, axis_w, origin_w = problem.markers(q)
    r = (target - x) * w[..., None]
    return x, rot, axis_w, origin_w, r, np.sum(r * r, axis=(1, 2))


def _weighted_jacobian(problem: MarkerProblem, balls, x, rot, axis_w, origin_w, free, w) -> tuple:
    """The weighted Jacobian of the free DoF, transposed ``(B, n_free, 3 n_markers)``, and its J^T J."""
    axes = fixed_axes(problem.model, balls, rot, axis_w) if balls.size else axis_w
    n_b, n_free = w.shape[0], free.size
    jt = (problem.jacobian_t(x, axes, origin_w, free) * w[:, None, None, :]).reshape(n_b, n_free, -1)
    return jt, jt @ np.swapaxes(jt, 1, 2)


def _damped_system(h_jac, jt, r, lam, prior, dq) -> tuple[np.ndarray, np.ndarray]:
    """The damped normal equations ``h step = g`` of one iteration (``dq``: free DoF minus warm start)."""
    diag = np.arange(h_jac.shape[1])
    h = h_jac.copy()
    g = (jt @ np.swapaxes(r, 1, 2).reshape(r.shape[0], -1, 1))[..., 0]
    # a weak pull towards the warm start keeps unobservable directions still
    # Marquardt scaling, floored so weakly observed DoF are damped too
    hd = h[:, diag, diag]
    h[:, diag, diag] += prior + lam[:, None] * (hd + 1e-2 * hd.mean(axis=1, keepdims=True) + 1e-12)
    g -= prior * dq
    return h, g


def _stepped_balls(balls, col: dict, q0: np.ndarray) -> np.ndarray:
    """The ball joints (DoF triples) all free and near their singular posture in some frame of ``q0``.

    Far from it the Cardan steps are well conditioned (and cheaper): only joints within 60 deg
    of it (middle angle beyond 30 deg from 0) are stepped as ball joints.
    """
    balls = np.array(
        [t for t in (balls if balls is not None else []) if all(int(d) in col for d in t)], dtype=int
    ).reshape(-1, 3)
    return balls[np.any(np.abs(np.cos(q0[:, balls[:, 1]])) < 0.87, axis=0)] if balls.size else balls


def _take(better: np.ndarray, old: tuple, new: tuple) -> tuple:
    """``old`` with the frames where ``better`` replaced by ``new``'s (arrays with frames first)."""
    if better.all():
        return new
    if better.any():
        for o, n in zip(old, new):
            o[better] = n[better]
    return old


def _limited_step(h, g, qf, lo, hi, exempt) -> np.ndarray:
    """The Gauss-Newton step with the joint limits as an active set.

    A DoF on its bound that the step pushes outwards is held, so the other DoF
    take a consistent step instead of a clipped one. ``exempt`` DoF (ball joints,
    whose steps are rotations) are limited when written back instead.
    """
    step = solve_batch(h, g)
    active = (((qf <= lo + 1e-12) & (step < 0)) | ((qf >= hi - 1e-12) & (step > 0))) & ~exempt
    if active.any():
        diag = np.arange(h.shape[1])
        rows = np.flatnonzero(active.any(axis=1))
        ha, ga, act = h[rows], g[rows], active[rows]
        keep = ~act
        ha = ha * (keep[:, :, None] & keep[:, None, :])
        ha[:, diag, diag] += act
        ga = np.where(keep, ga, 0.0)
        step[rows] = solve_batch(ha, ga)
    return step


def solve_batch(h: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Solve h[i] x[i] = g[i] for a stack of symmetric systems (least squares if singular)."""
    try:
        return np.linalg.solve(h, g[..., None])[..., 0]
    except np.linalg.LinAlgError:
        return np.stack([np.linalg.lstsq(hb, gb, rcond=None)[0] for hb, gb in zip(h, g)])
