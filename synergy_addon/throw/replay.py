"""Re-simulation of an edited C(t): the character run forward again, the ball thrown again.

A :class:`ThrowPlan` is what a throw needs besides C(t): which recorded throw
the body replays, how far it is turned, when the ball is released and the
target's height (where the landing is measured). :func:`resimulate` runs
the character from any C(t) under that plan, in well under a second for a
1.6 s throw once the scene is built (benchmarks/bench_throw.py times it).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError
from .character import ThrowCharacter
from .scene import ThrowMotion


@dataclass(frozen=True)
class ThrowPlan:
    """Everything of a throw but C(t) (seconds, radians, metres)."""

    nearest_index: int
    yaw_rad: float
    release_time_s: float
    target: tuple[float, float, float]

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> ThrowPlan:
        try:
            return cls(
                int(d["nearest_index"]),
                float(d["yaw_rad"]),
                float(d["release_time_s"]),
                tuple(map(float, d["target"])),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"the throw's plan is incomplete ({exc}); throw again", field="plan") from None


def plan_of(solution) -> ThrowPlan:
    """The plan of a :class:`~synergy_addon.throw.search.ThrowSolution`."""
    return ThrowPlan(
        solution.nearest_index,
        solution.yaw_rad,
        solution.release_time_s,
        tuple(float(v) for v in solution.target),
    )


def resimulate(
    character: ThrowCharacter, plan: ThrowPlan, coefficients: np.ndarray
) -> tuple[ThrowMotion, np.ndarray]:
    """Run ``coefficients`` C ``(N, n)`` (at the envelope rate) under ``plan``.

    Returns the motion and the landing point (x, y, z), metres. C is padded or
    cropped to the window; negative values are clipped to 0.
    """
    C = np.asarray(coefficients, float)
    n_syn = character.W.shape[1]
    if C.ndim != 2 or C.shape[0] != n_syn:
        raise InputError(
            f"C(t) has shape {C.shape}; it needs {n_syn} rows, one per synergy", field="coefficients"
        )
    if not np.all(np.isfinite(C)):
        bad = int(np.argwhere(~np.isfinite(C))[0, 1])
        raise InputError("C(t) is not finite", field="coefficients", frame=bad)
    if not 0 <= plan.nearest_index < len(character.throws):
        raise InputError(
            f"the plan replays recorded throw {plan.nearest_index}; the character has {len(character.throws)}",
            field="plan.nearest_index",
        )
    scene = character.scene(plan.nearest_index, plan.yaw_rad)
    step = int(round((plan.release_time_s - scene.time_s[0]) / scene.dt))
    plane = float(plan.target[2]) + scene.ball.radius_m
    motion = scene.simulate(np.maximum(C, 0.0), step, plane)
    return motion, landing_of(motion, scene.ball.radius_m)


def landing_of(motion: ThrowMotion, radius_m: float) -> np.ndarray:
    """Where the ball lands: the bottom of the ball where it comes down to the target's height
    (or, never rising that high, at its highest point), metres."""
    return motion.ball_centre_at_landing - np.array([0.0, 0.0, radius_m])


def full_body_q(
    character: ThrowCharacter, plan: ThrowPlan, motion: ThrowMotion
) -> tuple[list[str], np.ndarray]:
    """Every coordinate of the full skeleton at ``motion.time_s``: the recorded body turned by the
    plan's yaw, the simulated coordinates (arm, trunk) from ``motion``. Returns (names, q (n, T)), SI."""
    from .aim import turned_motion

    skeleton = character.skeleton
    names = skeleton.dof_names
    recorded = turned_motion(character.motion, plan.yaw_rad, character.pivot(plan.nearest_index))
    q = np.tile(skeleton.standing_pose()[:, None], (1, motion.time_s.size))
    for row, name in enumerate(recorded.names):
        if name in names:
            q[names.index(name)] = np.interp(motion.time_s, recorded.time_s, recorded.values[row])
    for row, name in enumerate(motion.dof_names):
        q[names.index(name)] = motion.q[row]
    return names, q
