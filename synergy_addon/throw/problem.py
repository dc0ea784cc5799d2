"""One search problem: the costs of candidate C(t) and release steps on one scene for one target.

A :class:`ThrowProblem` rolls out batches of candidate parameters (gains and
knots, :mod:`.shape`) on a :class:`~.character.ThrowScene` and says where
each ball lands (the flight's closed form, :func:`.ball.flight`), how far
it misses the target, and what it costs in penalties: activations ``W C``
above 1, muscle-driven angles beyond the recorded range plus 10 degrees
(less a margin), correlations with the recorded C(t) below the minimum,
modulation beyond its bounds. :mod:`.search` drives it.

Public API: :class:`ThrowProblem`, ``RANGE_MARGIN_RAD``.
"""

from __future__ import annotations

import numpy as np

from .ball import GRAVITY, flight
from .scene import ThrowScene
from .shape import correlations, make_shape

RANGE_MARGIN_RAD = np.deg2rad(5.0)  # the search keeps 5 of the allowed 10 degrees in reserve


class ThrowProblem:
    """Costs of candidate parameters and release steps on one scene for one target (``options``: a
    :class:`~.search.ThrowOptions`)."""

    def __init__(self, scene: ThrowScene, target: np.ndarray, options, limits: np.ndarray):
        self.scene, self.target, self.options = scene, target, options
        self.plane_z = float(target[2]) + scene.ball.radius_m
        self.radius_t = float(np.hypot(*(target[:2] - scene.pivot[:2])))
        self.air = self.plane_z > scene.ball.radius_m + 0.01
        self.candidates = scene.release_candidates()
        ev = scene.throw.release_event_s
        self.centre = self.candidates[len(self.candidates) // 2] if ev is not None else None
        self.limits = limits
        self.rows = [scene.sim.dof_names.index(d) for d in scene.sim.muscle_dofs]
        self.W = scene.character.W
        self.n_rollouts = 0
        mid = self.centre if self.centre is not None else self.candidates[len(self.candidates) // 2]
        self.shape = make_shape(
            self.W.shape[1],
            scene.n_ctrl,
            scene.rate_hz,
            float(mid) * scene.dt,
            0 if options.freeze_gains else options.knots,
            options.knot_span_s,
            options.knot_scale,
        )

    def coefficients(self, params: np.ndarray) -> np.ndarray:
        """C ``(B, N, n_ctrl)`` of parameters ``(B, P)`` (:class:`.shape.Shape`)."""
        return self.shape.coefficients(self.scene.recorded_C, params)

    def evaluate(self, params: np.ndarray, release: int | None = None) -> dict:
        """Landing (B, n_release, 3), misses (B, n_release) and penalties (B,) of parameters (B, P).

        ``release`` None: the ball stays in the hand all along (the grid: every
        release step at once, angles checked with a 5 degree margin); an index
        of the candidates: the ball is released there (angles with 1 degree).
        """
        sc = self.scene
        C = self.coefficients(params)
        if release is None:
            # up to the last release step: what comes after depends on the release
            qpos, qvel = sc.roll(C, int(self.candidates[-1]) + 1)
            margin = RANGE_MARGIN_RAD
        else:
            qpos, qvel = sc.roll_released(C, int(self.candidates[release]))
            margin = np.deg2rad(1.0)
        self.n_rollouts += C.shape[0]
        pos, vel = sc.ball_states(qpos[:, self.candidates], qvel[:, self.candidates])
        b, n = pos.shape[:2]
        f = flight(pos.reshape(-1, 3), vel.reshape(-1, 3), sc.dt, sc.ball, self.plane_z)
        landing = f.landing.reshape(b, n, 3)
        radial = np.hypot(landing[..., 0] - sc.pivot[0], landing[..., 1] - sc.pivot[1])
        # a flight that never comes down to the plane misses by its distance from it, too
        short = np.where(f.landed, 0.0, self.plane_z - f.landing[:, 2]).reshape(b, n)
        miss = np.hypot(radial - self.radius_t, short)
        signed = np.where(short > 0, -miss, radial - self.radius_t)
        descending = np.ones_like(signed, bool)
        if self.air:
            # in the air the landing jumps where the ball starts to rise above the target's height:
            # the root sought is the ball's height at the target's distance, on its way down
            signed, vz = self.at_target_distance(pos, vel)
            descending = vz < 0
        q = qpos[:, :, self.rows]
        allowed = np.deg2rad(10.0) - margin
        # signed slack of each DoF's upper and lower limit (B, 2 n_dofs): > 0 beyond it
        slack = np.concatenate(
            [
                (q - (self.limits[:, 1] + allowed)).max(axis=1),
                ((self.limits[:, 0] - allowed) - q).max(axis=1),
            ],
            axis=1,
        )
        angle_pen = np.nan_to_num(np.maximum(slack, 0).max(axis=1), nan=10.0)
        act_pen = np.maximum(np.einsum("mn,bnt->bmt", self.W, C).max(axis=(1, 2)) - 1.0, 0.0)
        corr = correlations(sc.recorded_C, C)
        corr_pen = np.nan_to_num(np.maximum(self.options.min_correlation - corr, 0).max(axis=1), nan=1.0)
        unstable = ~np.isfinite(qpos).all(axis=(1, 2))
        shape_pen = corr_pen + self.shape.out_of_bounds(params) if self.shape.n_knots else 0.0
        return {
            "landing": landing,
            "miss": miss,
            "signed": signed,
            "descending": descending,
            "angle": angle_pen,
            "slack": np.nan_to_num(slack, nan=10.0),
            "activation": act_pen,
            "penalty": 10.0 * (angle_pen + act_pen + shape_pen) + np.where(unstable, 1e6, 0.0),
        }

    def at_target_distance(self, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height of the ball centre over the target's plane and its vertical speed ``(...,)`` when it
        is as far from the thrower as the target (drag-free; smooth in the release state)."""
        g = -GRAVITY[2]
        d = pos[..., :2] - self.scene.pivot[:2]
        v = vel[..., :2]
        vv = np.maximum((v * v).sum(axis=-1), 1e-9)
        dv = (d * v).sum(axis=-1)
        disc = np.maximum(dv * dv - vv * ((d * d).sum(axis=-1) - self.radius_t**2), 0.0)
        t = np.maximum((-dv + np.sqrt(disc)) / vv, 0.0)
        return pos[..., 2] + vel[..., 2] * t - 0.5 * g * t * t - self.plane_z, vel[..., 2] - g * t

    def release_cost(self) -> np.ndarray:
        """Cost (m^2) of each release candidate for moving away from the recorded release."""
        if self.centre is None:
            return np.zeros(len(self.candidates))
        dt = (self.candidates - self.centre) * self.scene.dt
        return (0.05 * dt / self.options.release_weight_s) ** 2

    def total(self, ev: dict, params: np.ndarray, style_weight: float = 1.0) -> np.ndarray:
        """Scalar cost (B, n_release) in m^2 (``style_weight`` scales the regularisation)."""
        return (
            ev["miss"] ** 2
            + self.release_cost()[None]
            + style_weight * self.shape.regularisation(params)[:, None]
            + (ev["penalty"] ** 2 + ev["penalty"])[:, None]
        )
