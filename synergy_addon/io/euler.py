"""Rotation matrices about the coordinate axes and Tait-Bryan (Euler) angles
in any axis order, in radians: the convention of BVH files (see
:mod:`synergy_addon.io.bvh`), where ``R = R_a0 @ R_a1 @ R_a2`` in the order
the channels are listed.
"""

from __future__ import annotations

import numpy as np


def euler_to_matrix(angles: np.ndarray, axes: str) -> np.ndarray:
    """Rotation matrices ``R = R_a0(angles[..., 0]) @ R_a1(...) @ ...`` for axes like ``"ZXY"``; radians."""
    angles = np.asarray(angles, dtype=float)
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for i, a in enumerate(axes):
        out = out @ axis_rotation(a, angles[..., i])
    return out


def axis_rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices about the coordinate axis ``"X"``, ``"Y"`` or ``"Z"`` by ``angle`` radians."""
    angle = np.asarray(angle, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(angle), np.zeros_like(angle)
    if axis == "X":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "Y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    elif axis == "Z":
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    else:
        raise ValueError(f"axis must be X, Y or Z, not {axis!r}")
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def matrix_to_euler(rot: np.ndarray, axes: str) -> np.ndarray:
    """Angles (radians) ``(..., 3)`` such that ``euler_to_matrix(angles, axes) == rot`` for a Tait-Bryan order.

    The middle angle is in [-pi/2, pi/2]; at gimbal lock the first angle takes the whole rotation.
    """
    if len(axes) != 3 or len(set(axes)) != 3:
        raise ValueError(f"Tait-Bryan order of three distinct axes expected, got {axes!r}")
    i, j, k = ("XYZ".index(a) for a in axes)
    # sign of the permutation (i, j, k): +1 for XYZ, YZX, ZXY
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    rot = np.asarray(rot, dtype=float)
    r_ik = rot[..., i, k]
    b = np.arcsin(np.clip(sign * r_ik, -1.0, 1.0))
    a = np.arctan2(-sign * rot[..., j, k], rot[..., k, k])
    c = np.arctan2(-sign * rot[..., i, j], rot[..., i, i])
    locked = np.abs(sign * r_ik) > 1 - 1e-12
    if np.any(locked):
        a_l = np.arctan2(sign * rot[..., k, j], rot[..., j, j])
        a = np.where(locked, a_l, a)
        c = np.where(locked, 0.0, c)
    return np.stack([a, b, c], axis=-1)
