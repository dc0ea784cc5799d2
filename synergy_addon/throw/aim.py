"""Aiming: the recorded body turned about the vertical, and where a throw points.

A thrower aims by turning. :func:`turned_motion` turns a recorded motion by
``yaw`` radians about the vertical line through ``pivot`` (world X, Y):
the pelvis translations rotate about the pivot and the pelvis orientation is
re-expressed in the model's tilt-list-rotation order; every other coordinate
is relative to the pelvis and stays as recorded. Gravity is vertical and the
ball's flight has no wind, so the turned throw lands at the recorded throw's
landing point turned the same way (tests/test_throw.py checks it).

Frames (synergy_addon.character.skeleton): Z up, X forward, Y left;
``pelvis_tx`` moves along X, ``pelvis_ty`` along Z, ``pelvis_tz`` along -Y;
``pelvis_tilt`` turns about -Y, ``pelvis_list`` about X, ``pelvis_rotation``
about Z, applied in that order (MuJoCo composes a body's joints in order).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

PELVIS = ("pelvis_tx", "pelvis_ty", "pelvis_tz", "pelvis_tilt", "pelvis_list", "pelvis_rotation")


def pelvis_position(motion, index: int = 0) -> np.ndarray:
    """World position of the pelvis origin at frame ``index``, metres (missing translations: 0)."""

    def value(name: str) -> float:
        return float(motion.coordinate(name)[index]) if name in motion.names else 0.0

    return np.array([value("pelvis_tx"), -value("pelvis_tz"), value("pelvis_ty")])


def turned_motion(motion, yaw: float, pivot: np.ndarray):
    """``motion`` turned by ``yaw`` (radians, counter-clockwise seen from above) about ``pivot`` (x, y)."""
    if abs(yaw) < 1e-12:
        return motion
    values = np.array(motion.values, dtype=float, copy=True)
    n = values.shape[1]

    def column(name: str) -> np.ndarray:
        return values[motion.names.index(name)] if name in motion.names else np.zeros(n)

    x, z_lat = column("pelvis_tx"), column("pelvis_tz")
    c, s = np.cos(yaw), np.sin(yaw)
    px, py = x - pivot[0], -z_lat - pivot[1]
    new_x = pivot[0] + c * px - s * py
    new_y = pivot[1] + s * px + c * py
    angles = np.column_stack([-column("pelvis_tilt"), column("pelvis_list"), column("pelvis_rotation")])
    turned = Rotation.from_euler("z", yaw) * Rotation.from_euler("YXZ", angles)
    out = np.unwrap(turned.as_euler("YXZ"), axis=0)
    # keep the recorded branch of each angle (unwrap keeps the path continuous)
    out += 2 * np.pi * np.round((angles[0] - out[0]) / (2 * np.pi))
    for name, row in (
        ("pelvis_tx", new_x),
        ("pelvis_tz", -new_y),
        ("pelvis_tilt", -out[:, 0]),
        ("pelvis_list", out[:, 1]),
        ("pelvis_rotation", out[:, 2]),
    ):
        if name not in motion.names:
            raise ValueError(f"turning the thrower needs the coordinate '{name}' in the motion")
        values[motion.names.index(name)] = row
    return replace(motion, values=values)


def azimuth(vector: np.ndarray) -> float:
    """Angle of a horizontal vector (x, y, ...) from +X towards +Y, radians."""
    return float(np.arctan2(vector[1], vector[0]))


def wrap_angle(a: float) -> float:
    """``a`` in (-pi, pi]."""
    return float((a + np.pi) % (2 * np.pi) - np.pi)
