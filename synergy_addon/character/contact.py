"""Feet on the floor: the pelvis translation that keeps a replayed body in
ground contact (numpy only).

A recording's joint angles rarely put the feet exactly on a floor: the
pelvis height of a standing model, marker and fitting errors, or no pelvis
translation at all leave a foot under the floor or skating over it. Here the
pelvis is moved, frame by frame, so that

* the lowest point of the feet (heel, the two sides of the ball of the foot,
  the toe tip) is on the floor (``z = 0``), and
* the planted foot (the one on the floor, the longer-standing one while both
  are) keeps its contact point where it landed: its horizontal slide is
  taken out of the pelvis translation.

The joint angles are not touched. Positions in metres, model frame (X
forward, Y left, Z up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CONTACT_M = 0.01  # a foot point this close to the floor touches it
PLANTED_M_S = 0.25  # and a foot on the floor moving slower than this is planted (not swinging through)
SIDES = ("r", "l")


@dataclass
class ContactReport:
    """How well the feet keep the floor (m): the deepest point under it, the largest slide of a
    planted foot (on the floor and slower than ``PLANTED_M_S``), and of a foot merely on the floor."""

    penetration_m: float
    slide_m: dict[str, float]
    slide_on_floor_m: dict[str, float]


def foot_points(skeleton, q: np.ndarray) -> dict[str, np.ndarray]:
    """World points of each sole, ``{side: (n_frames, n_points, 3)}``, for coordinates ``q`` (n_dofs x n_frames)."""
    from .skeleton import segment_poses

    s = skeleton.height_m / 1.8
    out = {side: [] for side in SIDES}
    for f in range(q.shape[1]):
        poses = segment_poses(skeleton, q[:, f])
        for side in SIDES:
            calc = skeleton.segment(f"calcn_{side}")
            toes = skeleton.segment(f"toes_{side}")
            o, R = poses[calc.name]
            mtp = np.asarray(calc.tip, dtype=float)
            heel = np.array([-0.05 * s, 0.0, mtp[2]])
            lateral = np.array([0.0, 0.04 * s, 0.0])
            local = np.array([heel, mtp + lateral, mtp - lateral])
            to, tR = poses[toes.name]
            tip = to + tR @ np.asarray(toes.tip, dtype=float)
            out[side].append(np.vstack([o + local @ R.T, tip]))
    return {side: np.array(points) for side, points in out.items()}


def _lowest(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lowest point of each frame (n_frames, 3) and which one it is (n_frames,)."""
    k = np.argmin(points[:, :, 2], axis=1)
    return points[np.arange(len(points)), k], k


def ground_contact(skeleton, q: np.ndarray) -> np.ndarray:
    """``q`` with the pelvis translation corrected so the feet keep the floor (see the module).

    The anchor is one point of one foot (the lowest point of the planted
    foot): while it stays the lowest point of that foot and on the floor it
    does not move; when the foot rolls onto another point, or the other foot
    takes the weight, the new point is anchored where it touches.
    """
    q = np.array(q, dtype=float)
    names = skeleton.dof_names
    tx, ty, tz = (names.index(n) for n in ("pelvis_tx", "pelvis_ty", "pelvis_tz"))
    feet = foot_points(skeleton, q)
    low = {side: _lowest(p) for side, p in feet.items()}
    lift = -np.minimum(low["r"][0][:, 2], low["l"][0][:, 2])
    shift = np.zeros((q.shape[1], 2))  # horizontal correction (x, y) of the pelvis
    anchor, since, landed = None, {"r": -1, "l": -1}, None
    for f in range(q.shape[1]):
        if f:
            shift[f] = shift[f - 1]
        down = [side for side in SIDES if low[side][0][f, 2] + lift[f] < CONTACT_M]
        for side in SIDES:
            since[side] = (since[side] if since[side] >= 0 else f) if side in down else -1
        if anchor is None or anchor[0] not in down or low[anchor[0]][1][f] != anchor[1]:
            # the foot standing longest, on its lowest point, where that point is now
            side = min(down, key=lambda sd: since[sd]) if down else None
            anchor = None if side is None else (side, low[side][1][f])
            landed = None if side is None else low[side][0][f, :2] + shift[f]
        if anchor is not None:
            shift[f] = landed - low[anchor[0]][0][f, :2]
    q[ty] += lift
    q[tx] += shift[:, 0]
    q[tz] -= shift[:, 1]  # pelvis_tz is along the model's right (-Y)
    return q


def contact_report(skeleton, q: np.ndarray, rate_hz: float) -> ContactReport:
    """Deepest foot point under the floor, and each foot's largest slide while it is planted (m).

    Planted: the same point of the foot lowest, on the floor and slower than
    ``PLANTED_M_S`` (the usual height-and-speed rule of foot-contact labels).
    """
    feet = foot_points(skeleton, q)
    deepest = max(float(-p[:, :, 2].min()) for p in feet.values())
    slide, on_floor = {}, {}
    for side, points in feet.items():
        low, which = _lowest(points)
        speed = np.linalg.norm(np.gradient(low[:, :2], axis=0), axis=1) * rate_hz
        touching = low[:, 2] < CONTACT_M
        slide[side] = _worst_slide(low, which, touching & (speed < PLANTED_M_S))
        on_floor[side] = _worst_slide(low, which, touching)
    return ContactReport(max(deepest, 0.0), slide, on_floor)


def _worst_slide(low: np.ndarray, which: np.ndarray, down: np.ndarray) -> float:
    """Largest horizontal travel of one contact (the same foot point, down throughout), m."""
    worst, start = 0.0, None
    for f in range(len(low)):
        if not down[f] or (start is not None and which[f] != which[start]):
            start = None
        if down[f] and start is None:
            start = f
        if start is not None:
            worst = max(worst, float(np.linalg.norm(low[f, :2] - low[start, :2])))
    return worst
