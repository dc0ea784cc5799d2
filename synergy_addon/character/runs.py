"""What a :class:`~.simulate.Simulator` simulates and gives back.

* :class:`Character(skeleton, muscles)`: a skeleton and the muscle table acting on it.
* :func:`reduced_skeleton(skeleton, dofs)`: the segments that matter to ``dofs`` (their
  ancestors and descendants), the body a ``reduced=True`` simulator builds.
* :class:`SimulationResult`: one run sampled at every step (``muscle_q``, ``muscle_target``,
  ``write_controls(path)``); :class:`BatchResult`: the muscle-DoF angles of many rollouts.
* :func:`replay(model, initial_qpos, initial_qvel, controls)`: a run again in plain MuJoCo,
  from the written MJCF and controls.

Units: seconds, radians, metres.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .muscles import MuscleSet
from .skeleton import Skeleton


@dataclass(frozen=True)
class Character:
    """A skeleton and the muscle table acting on it."""

    skeleton: Skeleton
    muscles: MuscleSet


def reduced_skeleton(skeleton: Skeleton, dofs: list[str]) -> Skeleton:
    """The segments that are ancestors or descendants of those moved by ``dofs``."""
    owners = {skeleton.dof(d).segment for d in dofs}
    parent = {s.name: s.parent for s in skeleton.segments}
    keep: set[str] = set()
    for name in owners:
        node: str | None = name
        while node is not None:
            keep.add(node)
            node = parent[node]
    changed = True
    while changed:
        changed = False
        for s in skeleton.segments:
            if s.parent in keep and s.name not in keep and _has_ancestor_in(s.name, owners, parent):
                keep.add(s.name)
                changed = True
    segments = tuple(s for s in skeleton.segments if s.name in keep)
    kept_dofs = tuple(d for d in skeleton.dofs if d.segment in keep)
    return replace(skeleton, segments=segments, dofs=kept_dofs)


def _has_ancestor_in(name: str, owners: set[str], parent: dict[str, str | None]) -> bool:
    node: str | None = name
    while node is not None:
        if node in owners:
            return True
        node = parent[node]
    return False


@dataclass
class SimulationResult:
    """One simulated trajectory, sampled at every step (``time_s``, seconds).

    ``q``/``qdot``/``target`` are ``(n_dofs, n_steps)`` over ``dof_names``
    (radians / metres); ``activations`` ``(n_muscles, n_steps)``; ``controls``
    ``(n_steps, n_actuators)`` are the actuator controls in model order
    (``actuator_names``), enough to replay the run on the written MJCF.
    """

    time_s: np.ndarray
    dof_names: list[str]
    q: np.ndarray
    qdot: np.ndarray
    target: np.ndarray
    muscle_dofs: list[str]
    activations: np.ndarray
    controls: np.ndarray
    actuator_names: list[str]
    max_tracking_error: float

    @property
    def muscle_q(self) -> np.ndarray:
        """Angles of the muscle-driven DoF, ``(n_muscle_dofs, n_steps)``, radians."""
        return self.q[[self.dof_names.index(d) for d in self.muscle_dofs]]

    @property
    def muscle_target(self) -> np.ndarray:
        return self.target[[self.dof_names.index(d) for d in self.muscle_dofs]]

    def write_controls(self, path: str | os.PathLike) -> Path:
        """CSV of the controls (time_s, then one column per actuator), for replaying the MJCF."""
        path = Path(path)
        header = ",".join(["time_s", *self.actuator_names])
        from ..outputs_files import write_text_atomic

        text = io.StringIO()
        np.savetxt(
            text,
            np.column_stack([self.time_s, self.controls]),
            delimiter=",",
            header=header,
            comments="",
            fmt="%.12g",
        )
        write_text_atomic(path, text.getvalue())
        return path


@dataclass
class BatchResult:
    """Muscle-DoF angles of many rollouts: ``q`` ``(B, n_muscle_dofs, n_steps)``, radians;
    ``stable`` ``(B,)`` is False where a rollout blew up (its q is then NaN from there)."""

    q: np.ndarray
    stable: np.ndarray
    failure: list[str]


def replay(model, initial_qpos: np.ndarray, initial_qvel: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """Step a plain MuJoCo model with recorded controls; returns qpos ``(n_steps, nq)``
    (row 0 is the initial state, row h the state after h steps)."""
    import mujoco

    data = mujoco.MjData(model)
    data.qpos[:] = initial_qpos
    data.qvel[:] = initial_qvel
    out = np.empty((controls.shape[0], model.nq))
    for h in range(controls.shape[0]):
        out[h] = data.qpos
        data.ctrl[:] = controls[h]
        mujoco.mj_step(model, data)
    return out
