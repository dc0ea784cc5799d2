"""The recording side of a :class:`~.simulate.Simulator`: what its drive actuators replay.

Every simulated DoF gets a target from the recorded motion, sampled at every
step: a cubic spline of its coordinate and the spline's first two
derivatives (q, qdot, qacc); a DoF the motion lacks is held at the standing
pose. A drive's control is MuJoCo's inverse dynamics of that motion (the
feed-forward torque, ``mj_inverse``) plus its PD loop's set-point part
``kp q_d + kv qdot_d`` (the actuator subtracts ``kp q + kv qdot``).

Public API:

* :func:`check_motion(motion, muscle_dofs)`: the motion holds every muscle DoF and 4 frames
* :func:`replay_window(motion, timestep, start_s, stop_s) -> (start_s, time_s)`
* :func:`recorded_targets(motion, dof_names, skeleton, time_s) -> (q, qdot, qacc, missing)`
* :func:`missing_message(missing)`: the warning about DoF held at the standing pose
* :func:`feed_forward(model, drive_gains, driven, driven_rows, q, qdot, qacc) -> controls`

Units: seconds, radians, metres, newton metres (newtons on translations).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from ..errors import InputError
from ..recording import JointTrajectory
from .skeleton import Skeleton


def check_motion(motion: JointTrajectory, muscle_dofs: list[str]) -> None:
    """Refuse a motion that lacks a muscle-driven coordinate or has fewer than 4 frames."""
    for d in muscle_dofs:
        if d not in motion.names:
            raise InputError(
                f"the motion has no coordinate '{d}', which muscles drive; map it in [motion]",
                path=motion.source or None,
                channel=d,
            )
    if motion.n_frames < 4:
        raise InputError("the motion needs at least 4 frames", path=motion.source or None)


def replay_window(
    motion: JointTrajectory, timestep: float, start_s: float | None, stop_s: float | None
) -> tuple[float, np.ndarray]:
    """The replayed window's start and the time of every step in it, seconds (None: the motion's ends)."""
    t_motion = motion.time_s
    t0 = t_motion[0] if start_s is None else float(start_s)
    t1 = t_motion[-1] if stop_s is None else float(stop_s)
    if not (t_motion[0] - 1e-9 <= t0 < t1 <= t_motion[-1] + 1e-9):
        raise InputError(
            f"window {t0:.3f} to {t1:.3f} s lies outside the motion ({t_motion[0]:.3f} to {t_motion[-1]:.3f} s)",
            path=motion.source or None,
        )
    n_steps = int(np.floor((t1 - t0) / timestep + 1e-9)) + 1
    return t0, t0 + np.arange(n_steps) * timestep


def recorded_targets(
    motion: JointTrajectory, dof_names: list[str], skeleton: Skeleton, time_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """q, qdot, qacc ``(n_dofs, n_steps)`` of ``dof_names`` at ``time_s``, and the DoF the motion lacks.

    A lacking DoF is held at ``skeleton``'s standing pose; a coordinate with a
    NaN or infinite value is refused, naming its first bad frame.
    """
    standing = skeleton.standing_pose()
    q = np.empty((len(dof_names), time_s.size))
    qdot = np.empty_like(q)
    qacc = np.empty_like(q)
    missing = []
    for i, name in enumerate(dof_names):
        if name in motion.names:
            values = motion.coordinate(name)
            if not np.all(np.isfinite(values)):
                bad = int(np.flatnonzero(~np.isfinite(values))[0])
                raise InputError(
                    f"coordinate '{name}' is not finite",
                    path=motion.source or None,
                    channel=name,
                    frame=bad,
                )
            spline = CubicSpline(motion.time_s, values)
            q[i], qdot[i], qacc[i] = spline(time_s), spline(time_s, 1), spline(time_s, 2)
        else:
            missing.append(name)
            q[i], qdot[i], qacc[i] = standing[skeleton.dof_index(name)], 0.0, 0.0
    return q, qdot, qacc, missing


def missing_message(missing: list[str]) -> str:
    """The warning about driven coordinates the motion lacks (first six named)."""
    more = " ..." if len(missing) > 6 else ""
    return (
        f"the motion lacks {len(missing)} driven coordinates ({', '.join(missing[:6])}{more}); "
        "they are held at the standing pose"
    )


def feed_forward(
    model,
    drive_gains: dict[str, tuple[float, float]],
    driven: list[str],
    driven_rows: np.ndarray,
    q: np.ndarray,
    qdot: np.ndarray,
    qacc: np.ndarray,
) -> np.ndarray:
    """Drive controls ``(n_steps, n_driven)``: inverse dynamics of the recording + PD set-points.

    ``q``, ``qdot``, ``qacc`` are the targets ``(nq, n_steps)`` of every model DoF;
    ``driven_rows`` the rows of the ``driven`` DoF in them.
    """
    import mujoco

    data = mujoco.MjData(model)
    n_steps = q.shape[1]
    out = np.empty((n_steps, len(driven)))
    kp = np.array([drive_gains[d][0] for d in driven])
    kv = np.array([drive_gains[d][1] for d in driven])
    dof_adr = np.array([model.joint(d).dofadr[0] for d in driven], dtype=int)
    for h in range(n_steps):
        data.qpos[:] = q[:, h]
        data.qvel[:] = qdot[:, h]
        data.qacc[:] = qacc[:, h]
        mujoco.mj_inverse(model, data)
        out[h] = data.qfrc_inverse[dof_adr]
    return out + kp * q[driven_rows].T + kv * qdot[driven_rows].T
