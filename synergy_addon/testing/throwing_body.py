"""The whole-body kinematics of the generated throwing sample: designed DoF, markers and a BVH (GENERATED).

* :func:`designed_dofs`: the 30 DoF outside the muscle-driven arm, minimum-jerk
  segments through the keys of :data:`DESIGN_KEYS` in each throw's slot;
* :func:`plug_in_gait_markers` and :func:`marker_positions`: the Plug-in Gait
  full-body markers, placed exactly on the skeleton's segments;
* :func:`bvh_from_coordinates`: the skeleton playing model coordinates as a BVH (Z up, cm).

Angles in radians, lengths in metres (centimetres in the BVH, as it says).
"""

from __future__ import annotations

import numpy as np

from .reference.throws import duration_s
from .throwing_model import Throw


def _smooth_step(x: np.ndarray) -> np.ndarray:
    """Minimum-jerk transition from 0 (x <= 0) to 1 (x >= 1)."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x * x)


def _keys(t: np.ndarray, keys: list[tuple[float, float]]) -> np.ndarray:
    """A trajectory through (time, value) keys with minimum-jerk segments; flat outside."""
    out = np.full_like(t, keys[0][1])
    for (t0, v0), (t1, v1) in zip(keys[:-1], keys[1:]):
        out += (v1 - v0) * _smooth_step((t - t0) / (t1 - t0))
    return out


# The designed DoF's keys in each throw's slot: (DoF, unit, ((time s, value, scaled), ...)), in the
# order they are summed. Values in degrees ("deg") or metres ("m"); a scaled value grows with the
# throw's gain (farther throws: bigger stride and rotation).
K = True
DESIGN_KEYS = (
    ("pelvis_tx", "m", ((0.15, 0, 0), (0.45, -0.08, K), (0.62, 0.30, K), (0.95, 0.42, K), (1.55, 0, 0))),
    ("pelvis_ty", "m", ((0.2, 0, 0), (0.45, -0.03, 0), (0.62, -0.07, K), (0.95, -0.05, 0), (1.5, 0, 0))),
    (
        "pelvis_rotation",
        "deg",
        ((0.1, 0, 0), (0.45, -35, K), (0.62, -20, K), (0.85, 25, K), (1.0, 30, K), (1.55, 0, 0)),
    ),
    ("pelvis_tilt", "deg", ((0.2, 0, 0), (0.5, -4, 0), (0.8, 6, K), (1.0, 10, K), (1.5, 0, 0))),
    (
        "lumbar_rotation",
        "deg",
        ((0.1, 0, 0), (0.5, -30, K), (0.68, -15, K), (0.85, 25, K), (1.05, 20, K), (1.55, 0, 0)),
    ),
    ("lumbar_extension", "deg", ((0.15, 0, 0), (0.55, 18, K), (0.75, 5, 0), (0.95, -25, K), (1.5, 0, 0))),
    ("lumbar_bending", "deg", ((0.2, 0, 0), (0.55, 8, 0), (0.8, -15, K), (1.0, -8, 0), (1.5, 0, 0))),
    # Stride: the left leg lifts and lands forward; the right leg pushes off.
    ("hip_flexion_l", "deg", ((0.15, 0, 0), (0.42, 45, K), (0.60, 30, K), (0.95, 25, K), (1.55, 0, 0))),
    ("knee_angle_l", "deg", ((0.15, 0, 0), (0.42, 60, K), (0.60, 15, 0), (0.95, 30, K), (1.55, 0, 0))),
    ("ankle_angle_l", "deg", ((0.2, 0, 0), (0.42, -15, 0), (0.60, 5, 0), (0.95, 10, 0), (1.5, 0, 0))),
    ("hip_flexion_r", "deg", ((0.2, 0, 0), (0.5, 10, 0), (0.78, -15, K), (1.0, -5, 0), (1.55, 0, 0))),
    ("knee_angle_r", "deg", ((0.2, 0, 0), (0.5, 25, 0), (0.78, 30, K), (1.0, 40, K), (1.55, 0, 0))),
    ("ankle_angle_r", "deg", ((0.2, 0, 0), (0.6, 10, 0), (0.8, -25, K), (1.0, -10, 0), (1.5, 0, 0))),
    ("hip_rotation_r", "deg", ((0.2, 0, 0), (0.45, -15, 0), (0.85, 20, 0), (1.5, 0, 0))),
    # Throwing arm: abducted and externally rotated while cocking, pronated after release.
    (
        "shoulder_adduction_r",
        "deg",
        ((0.1, 0, 0), (0.45, -65, K), (0.85, -75, K), (1.05, -40, 0), (1.55, 0, 0)),
    ),
    (
        "shoulder_rotation_r",
        "deg",
        ((0.1, 0, 0), (0.5, -50, K), (0.68, -65, K), (0.95, 10, 0), (1.15, 15, 0), (1.55, 0, 0)),
    ),
    ("pro_sup_r", "deg", ((0.1, 0, 0), (0.5, 20, 0), (0.8, 40, 0), (1.0, 90, K), (1.55, 0, 0))),
    ("wrist_deviation_r", "deg", ((0.2, 0, 0), (0.5, 10, 0), (0.85, -10, 0), (1.4, 0, 0))),
    # Glove arm: points at the target while cocking, then pulls down and in.
    ("shoulder_flexion_l", "deg", ((0.1, 0, 0), (0.5, 80, K), (0.75, 60, 0), (0.95, 20, 0), (1.5, 0, 0))),
    ("shoulder_adduction_l", "deg", ((0.1, 0, 0), (0.5, -30, 0), (0.75, -10, 0), (0.95, 10, 0), (1.5, 0, 0))),
    ("elbow_flexion_l", "deg", ((0.1, 0, 0), (0.5, 30, 0), (0.8, 80, 0), (1.0, 90, 0), (1.55, 0, 0))),
)
# Quiet standing posture shared by every frame (degrees): relaxed elbows.
STANDING_DEG = (("elbow_flexion_l", 15.0), ("pro_sup_l", 10.0))


def _slot_keys(keys, unit: str, k: float) -> list[tuple[float, float]]:
    """(time, value in SI) keys of one DoF in a slot whose gain factor is ``k``."""
    si = np.deg2rad if unit == "deg" else (lambda v: v)
    return [(t, si(v) * k if scaled else si(v)) for t, v, scaled in keys]


def designed_dofs(throws: list[Throw], rate_hz: float) -> dict[str, np.ndarray]:
    """The kinematically designed DoF of the whole body (radians, metres), by DoF name.

    In each slot (:data:`DESIGN_KEYS`): wind-up with the trunk turned away
    from the target (0.1 to 0.45 s), stride with the left leg landing at
    0.60 s, trunk rotation towards the target through the release (about
    0.78 s), follow-through with the trunk flexed, and recovery to quiet
    standing by the slot's end. Angles follow the skeleton's conventions
    (docs/skeleton.md).
    """
    n = int(round(duration_s(throws) * rate_hz))
    t = np.arange(n) / rate_hz
    out: dict[str, np.ndarray] = {}

    def add(name: str, value: np.ndarray) -> None:
        out[name] = out.get(name, np.zeros(n)) + value

    for th in throws:
        s = (t - th.start_s - th.shift_s) * 1.0  # time in the slot
        k = 0.6 + 0.4 * th.gain
        for name, unit, keys in DESIGN_KEYS:
            add(name, _keys(s, _slot_keys(keys, unit, k)))
    for name, deg in STANDING_DEG:
        add(name, np.full(n, np.deg2rad(deg)))
    return out


def plug_in_gait_markers(skeleton) -> list[tuple[str, str, np.ndarray]]:
    """Plug-in Gait full-body markers as (label, segment, offset in the segment frame, m).

    The offsets are those of the project's template
    ``synergy_addon/mocap/markersets/plug_in_gait_full_body.toml`` (made for 1.86 m),
    scaled to the subject's height.
    """
    from ..mocap.markers import load_marker_set

    template = load_marker_set("plug_in_gait_full_body")
    s = skeleton.height_m / 1.86
    return [(m.name, m.segment, s * np.asarray(m.offset, dtype=float)) for m in template.markers]


def marker_positions(skeleton, q: np.ndarray, markers) -> np.ndarray:
    """Global marker positions (n_frames, n_markers, 3), metres, for coordinates q (n_dofs, n_frames)."""
    from ..character.skeleton import segment_poses

    out = np.empty((q.shape[1], len(markers), 3))
    for f in range(q.shape[1]):
        poses = segment_poses(skeleton, q[:, f])
        for m, (_, segment, offset) in enumerate(markers):
            p, r = poses[segment]
            out[f, m] = p + r @ offset
    return out


def bvh_from_coordinates(skeleton, q: np.ndarray, rate_hz: float):
    """A BVH (Z up, centimetres) of the skeleton's segments playing coordinates q."""
    from ..io.bvh import BVHFile, BVHJoint

    axis_letter = {(1.0, 0.0, 0.0): ("X", 1.0), (-1.0, 0.0, 0.0): ("X", -1.0), (0.0, 1.0, 0.0): ("Y", 1.0)}
    axis_letter |= {(0.0, -1.0, 0.0): ("Y", -1.0), (0.0, 0.0, 1.0): ("Z", 1.0), (0.0, 0.0, -1.0): ("Z", -1.0)}
    dof_index = {d.name: i for i, d in enumerate(skeleton.dofs)}
    names = [g.name for g in skeleton.segments]
    joints, columns = [], []
    col = 0
    for g in skeleton.segments:
        channels, values = [], []
        if g.parent is None:
            # pelvis_tx forward (X), pelvis_ty up (Z), pelvis_tz right (-Y), in centimetres
            for name, letter, sign in (
                ("pelvis_tx", "X", 1.0),
                ("pelvis_tz", "Y", -1.0),
                ("pelvis_ty", "Z", 1.0),
            ):
                channels.append(f"{letter}position")
                values.append(100.0 * sign * q[dof_index[name]])
        used = []
        for name in g.dofs:
            dof = skeleton.dofs[dof_index[name]]
            if dof.type != "rotation":
                continue
            letter, sign = axis_letter[tuple(float(a) for a in dof.axis)]
            used.append(letter)
            channels.append(f"{letter}rotation")
            values.append(sign * q[dof_index[name]])
        for letter in "ZXY":
            if letter not in used:
                channels.append(f"{letter}rotation")
                values.append(np.zeros(q.shape[1]))
        offset = 100.0 * np.asarray(g.offset, dtype=float)
        tip = 100.0 * np.asarray(g.tip, dtype=float)
        has_child = any(h.parent == g.name for h in skeleton.segments)
        joints.append(
            BVHJoint(
                name=g.name,
                parent=None if g.parent is None else names.index(g.parent),
                offset=offset,
                channels=channels,
                end_site=None if has_child else tip,
                first_channel=col,
            )
        )
        col += len(channels)
        columns += values
    motion = np.array(columns).T
    return BVHFile(joints=joints, frame_time_s=1.0 / rate_hz, motion=motion, length_unit_m=0.01)
