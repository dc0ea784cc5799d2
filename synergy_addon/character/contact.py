"""Feet on the floor: the pelvis translation and the leg angles that keep a
replayed body in ground contact (numpy only).

A recording's joint angles rarely put the feet exactly on a floor: the
pelvis height of a standing model, marker and fitting errors, or no pelvis
translation at all leave a foot under the floor or skating over it. Two
corrections fix it, frame by frame:

1. **The pelvis** (:func:`pelvis_contact`) moves so that the lowest point of
   the feet (heel, the two sides of the ball of the foot, the toe tip) is on
   the floor (``z = 0``) and one planted foot (the longer-standing one while
   both are down) keeps its contact point where it landed.
2. **The legs** (:func:`pin_feet`): while both feet are down only one can be
   held by the pelvis; the other is held by leg inverse kinematics. A foot is
   *planted* from the frame its lowest point comes within ``CONTACT_M`` of
   the floor slower than ``PLANT_SPEED_M_S`` until it rises above
   ``RELEASE_M`` (height and speed, with hysteresis). While planted, its
   contact point keeps its horizontal place: the ankle is moved by the
   foot's slide and an analytic two-bone IK (:func:`two_bone_ik`) turns the
   hip and knee to reach it, keeping the leg's swivel as recorded, and the
   ankle keeps the foot's recorded orientation as closely as its one axis
   allows. When the foot lifts, the correction fades out over ``BLEND_S``
   (smoothstep), so the leg returns to the recording without a jump. A foot
   the recording drags farther than ``MAX_PIN_M`` takes a short step instead
   (:func:`foot_offsets`); a target out of the leg's reach raises the foot.

Only the pelvis translation and the leg DoF (hip, knee, ankle) change; the
arms, trunk and pelvis rotation stay the recording's. Positions in metres,
model frame (X forward, Y left, Z up); angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CONTACT_M = 0.01  # a foot point this close to the floor touches it
RELEASE_M = 0.02  # a planted foot is released when its lowest point rises above this
PLANT_SPEED_M_S = 1.5  # a foot touching the floor slower than this plants (a swing does not)
PLANTED_M_S = 0.25  # the report's planted rule (the usual contact label): on the floor, slower than this
BLEND_S = 0.2  # the leg correction fades out over this time after the foot lifts
MAX_PIN_M = 0.08  # a foot dragged farther than this from its pin takes a step instead
STEP_S, STEP_M = 0.25, 0.02  # how long that step takes and how high it lifts the foot
STEP_RISE = 0.3  # the part of the step the foot rises (and lands) in place
REACH = 0.999  # the IK straightens a leg no further than this fraction of its length (or the recording)
SIDES = ("r", "l")
TRANSLATIONS = ("pelvis_tx", "pelvis_ty", "pelvis_tz")


@dataclass
class ContactReport:
    """How well the feet keep the floor (m): the deepest point under it; the largest slide of a
    foot while planted (on the floor and slower than ``PLANTED_M_S``), and while merely on the
    floor (within ``CONTACT_M``, whatever its speed), one contact point at a time."""

    penetration_m: float
    slide_m: dict[str, float]
    slide_on_floor_m: dict[str, float]


def leg_dofs(side: str) -> tuple[str, ...]:
    """The leg DoF the IK may change (hip flexion, adduction, rotation, knee, ankle)."""
    return tuple(
        f"{n}_{side}" for n in ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle")
    )


# ----------------------------------------------------------------------------- kinematics


def _rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotations (n, 3, 3) of ``angles`` (n,) about the unit ``axis`` (Rodrigues)."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def frame_poses(skeleton, q: np.ndarray, segments=None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Forward kinematics over frames: ``{segment: (origins (n, 3), rotations (n, 3, 3))}``.

    The same composition as :func:`.skeleton.segment_poses` for every column
    of ``q`` (n_dofs x n_frames) at once; ``segments`` limits it to those and
    their ancestors.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = q.shape[1]
    index = {d.name: i for i, d in enumerate(skeleton.dofs)}
    wanted = None
    if segments is not None:
        wanted = set()
        for name in segments:
            seg = skeleton.segment(name)
            while seg is not None and seg.name not in wanted:
                wanted.add(seg.name)
                seg = skeleton.segment(seg.parent) if seg.parent else None
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for seg in skeleton.segments:
        if wanted is not None and seg.name not in wanted:
            continue
        if seg.parent is None:
            p, r = np.zeros((n, 3)), np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        else:
            pp, pr = poses[seg.parent]
            p, r = pp + pr @ np.asarray(seg.offset, dtype=float), pr.copy()
        for name in seg.dofs:
            dof = skeleton.dofs[index[name]]
            axis = np.asarray(dof.axis, dtype=float)
            if dof.type == "translation":
                p = p + (r @ axis) * q[index[name]][:, None]
            else:
                r = r @ _rotations(axis, q[index[name]])
        poses[seg.name] = (p, r)
    return poses


def sole_points(skeleton, side: str) -> np.ndarray:
    """The foot's contact points in its ``calcn`` frame (4, 3): heel, ball (lateral, medial), toe tip."""
    s = skeleton.height_m / 1.8
    calc, toes = skeleton.segment(f"calcn_{side}"), skeleton.segment(f"toes_{side}")
    mtp = np.asarray(calc.tip, dtype=float)
    lateral = np.array([0.0, 0.04 * s, 0.0])
    # the toes are welded to the foot (no DoF): their tip is a point of the foot's frame
    tip = np.asarray(toes.offset, dtype=float) + np.asarray(toes.tip, dtype=float)
    return np.array([[-0.05 * s, 0.0, mtp[2]], mtp + lateral, mtp - lateral, tip])


def foot_points(skeleton, q: np.ndarray) -> dict[str, np.ndarray]:
    """World points of each sole, ``{side: (n_frames, 4, 3)}``, for coordinates ``q`` (n_dofs x n_frames)."""
    poses = frame_poses(skeleton, q, [f"calcn_{side}" for side in SIDES])
    out = {}
    for side in SIDES:
        o, R = poses[f"calcn_{side}"]
        out[side] = o[:, None, :] + np.einsum("fij,kj->fki", R, sole_points(skeleton, side))
    return out


def _lowest(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lowest point of each frame (n_frames, 3) and which one it is (n_frames,)."""
    k = np.argmin(points[:, :, 2], axis=1)
    return points[np.arange(len(points)), k], k


def _lowest_speed(points: np.ndarray, which: np.ndarray, rate_hz: float) -> np.ndarray:
    """Horizontal speed of the lowest point (its own velocity, not a jump between points), m/s."""
    if len(points) < 2:
        return np.zeros(len(points))
    v = np.gradient(points[:, :, :2], axis=0) * rate_hz
    return np.linalg.norm(v[np.arange(len(points)), which], axis=1)


# ----------------------------------------------------------------------------- the pelvis


def pelvis_contact(skeleton, q: np.ndarray) -> np.ndarray:
    """``q`` with the pelvis translation corrected so the feet keep the floor (step 1 of the module).

    The anchor is one point of one foot (the lowest point of the planted
    foot): while it stays the lowest point of that foot and on the floor it
    does not move; when the foot rolls onto another point, or the other foot
    takes the weight, the new point is anchored where it touches.
    """
    q = np.array(q, dtype=float)
    names = skeleton.dof_names
    tx, ty, tz = (names.index(n) for n in TRANSLATIONS)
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


# ----------------------------------------------------------------------------- the legs


def planted_frames(points: np.ndarray, rate_hz: float) -> np.ndarray:
    """Frames (bool, n_frames) a foot is planted, from its sole points (n_frames, 4, 3).

    A contact starts where the lowest point is within ``CONTACT_M`` of the
    floor and slower than ``PLANT_SPEED_M_S``, and lasts until it rises above
    ``RELEASE_M``.
    """
    low, which = _lowest(points)
    speed = _lowest_speed(points, which, rate_hz)
    out = np.zeros(len(points), dtype=bool)
    down = False
    for f in range(len(points)):
        z = low[f, 2]
        down = z < RELEASE_M if down else bool(z < CONTACT_M and speed[f] < PLANT_SPEED_M_S)
        out[f] = down
    return out


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def foot_offsets(points: np.ndarray, planted: np.ndarray, rate_hz: float) -> np.ndarray:
    """Offset of a foot (n_frames, 3: x, y and a lift) that holds its planted contact point in place.

    While planted, the lowest point stays where it was when it became the
    lowest (the offset takes out its slide; rolling from heel to toe moves the
    contact to the new point without a jump). When the foot lifts, the offset
    fades to zero over ``BLEND_S`` with a smoothstep. A foot the recording
    drags more than ``MAX_PIN_M`` along the floor takes a step instead, over
    ``STEP_S``: it rises in place (up to ``STEP_M``), moves through the air to
    where the recording has it when the step comes down, lands there in place
    and plants again.
    """
    low, which = _lowest(points)
    n_blend, n_step = max(2, round(BLEND_S * rate_hz)), max(2, round(STEP_S * rate_hz))
    d = np.zeros((len(points), 3))
    current, pin, released, step, d_release = np.zeros(2), None, None, None, np.zeros(2)
    for f in range(len(points)):
        if step is not None and f - step[0] >= n_step:  # landed: what is left fades out unless it plants
            step, released, d_release = None, f, current.copy()
        if step is not None:  # a step is not interrupted: it rises in place, moves, lands in place
            start, k, lifted, landed = step
            t = (f - start + 1) / n_step
            move = _smoothstep(np.array((t - STEP_RISE) / (1.0 - 2.0 * STEP_RISE)))
            d[f, :2] = lifted + move * (landed - lifted) - points[f, k, :2]
            d[f, 2] = STEP_M * np.sin(np.pi * t)
            current = d[f, :2].copy()
            continue
        if planted[f]:
            if pin is None or pin[0] != which[f]:
                pin = (which[f], low[f, :2] + current)
            current = pin[1] - points[f, pin[0], :2]
            released = None
            if np.linalg.norm(current) > MAX_PIN_M:
                # it lands where the recording has that point when the step comes down
                down = min(f + round((1.0 - STEP_RISE) * n_step), len(points) - 1)
                step, pin = (f, pin[0], pin[1], points[down, pin[0], :2].copy()), None
            d[f, :2] = current
            continue
        if pin is not None:
            released, d_release, pin = f, current.copy(), None
        if released is not None:
            t = min((f - released + 1) / n_blend, 1.0)
            current = d_release * (1.0 - _smoothstep(np.array(t)))
        d[f, :2] = current
    return d


def _decompose(R: np.ndarray, axes: list[np.ndarray]) -> np.ndarray:
    """Angles (n, 3) of intrinsic rotations about three signed coordinate axes giving ``R`` (n, 3, 3)."""
    idx = [int(np.abs(a).argmax()) for a in axes]
    sign = np.array([np.sign(a[i]) for a, i in zip(axes, idx)])
    i, j, k = idx
    e = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    b = np.arcsin(np.clip(e * R[:, i, k], -1.0, 1.0))
    a = np.arctan2(-e * R[:, j, k], R[:, k, k])
    c = np.arctan2(-e * R[:, i, j], R[:, i, i])
    return np.stack([a, b, c], axis=1) * sign


def _best_angle(M: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Angle (n,) about ``axis`` whose rotation is closest to each ``M`` (n, 3, 3)."""
    skew = M - np.swapaxes(M, 1, 2)
    vee = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=1) / 2.0
    along = np.einsum("i,fij,j->f", axis, M, axis)
    return np.arctan2(2.0 * (vee @ axis), np.trace(M, axis1=1, axis2=2) - along)


def _swing(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The smallest rotations (n, 3, 3) taking directions ``u`` onto ``w`` (n, 3)."""
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    w = w / np.linalg.norm(w, axis=1, keepdims=True)
    axis = np.cross(u, w)
    s = np.linalg.norm(axis, axis=1)
    c = np.einsum("fi,fi->f", u, w)
    out = np.broadcast_to(np.eye(3), (len(u), 3, 3)).copy()
    for f in np.flatnonzero(s > 1e-12):
        out[f] = _rotations(axis[f] / s[f], np.array([np.arctan2(s[f], c[f])]))[0]
    return out


def poses_ankle(skeleton, q: np.ndarray, side: str) -> np.ndarray:
    """The ankle centre of ``side`` over frames (n, 3)."""
    return frame_poses(skeleton, q, [f"calcn_{side}"])[f"calcn_{side}"][0]


def two_bone_ik(skeleton, q: np.ndarray, side: str, ankle: np.ndarray, foot_R: np.ndarray) -> np.ndarray:
    """Leg DoF (5, n) that put the ankle of ``side`` at ``ankle`` (n, 3), the foot turned close to ``foot_R``.

    Analytic: the knee angle from the hip-ankle distance (law of cosines,
    capped at ``REACH`` of the leg's length: beyond it the ankle is raised
    rather than pulled), then the smallest turn of the recorded thigh that
    points the leg at the ankle (the swivel of the knee stays the
    recording's), then the hip angles from that thigh, and the ankle angle
    that brings the foot closest to ``foot_R``.
    """
    names = skeleton.dof_names
    rows = [names.index(n) for n in leg_dofs(side)]
    femur, tibia = skeleton.segment(f"femur_{side}"), skeleton.segment(f"tibia_{side}")
    poses = frame_poses(skeleton, q, [f"femur_{side}"])
    pelvis_p, pelvis_R = poses["pelvis"]
    hip = pelvis_p + pelvis_R @ np.asarray(femur.offset, dtype=float)
    femur_R = poses[f"femur_{side}"][1]
    l1 = float(np.linalg.norm(tibia.offset))
    l2 = float(np.linalg.norm(skeleton.segment(f"calcn_{side}").offset))
    w = np.asarray(ankle, dtype=float) - hip
    # as straight as REACH allows, or as the recording has it
    recorded = np.linalg.norm(poses_ankle(skeleton, q, side) - hip, axis=1)
    reach = np.minimum(np.maximum(REACH * (l1 + l2), recorded), l1 + l2)
    far = np.linalg.norm(w, axis=1) > reach
    if far.any():  # out of reach: the ankle rises (the foot leaves the floor) instead of sliding
        flat = np.minimum(np.linalg.norm(w[far, :2], axis=1), reach[far])
        w[far, 2] = -np.sqrt(reach[far] ** 2 - flat**2)
        w[far, :2] *= (flat / np.maximum(np.linalg.norm(w[far, :2], axis=1), 1e-12))[:, None]
    d = np.clip(np.linalg.norm(w, axis=1), abs(l1 - l2) + 1e-6, reach)
    knee = np.pi - np.arccos(np.clip((l1**2 + l2**2 - d**2) / (2 * l1 * l2), -1.0, 1.0))
    knee_axis = np.asarray(skeleton.dof(f"knee_angle_{side}").axis, dtype=float)
    shank = _rotations(knee_axis, knee) @ np.array([0.0, 0.0, -l2])
    u = femur_R @ (np.array([0.0, 0.0, -l1]) + shank)[..., None]
    new_femur = _swing(u[..., 0], w) @ femur_R
    local = np.swapaxes(pelvis_R, 1, 2) @ new_femur
    hip_axes = [np.asarray(skeleton.dof(n).axis, dtype=float) for n in leg_dofs(side)[:3]]
    hip_angles = _decompose(local, hip_axes)
    ankle_axis = np.asarray(skeleton.dof(f"ankle_angle_{side}").axis, dtype=float)
    tibia_R = new_femur @ _rotations(knee_axis, knee)
    out = np.array(q[rows], dtype=float)
    out[:3] = hip_angles.T
    out[3] = knee
    out[4] = _best_angle(np.swapaxes(tibia_R, 1, 2) @ foot_R, ankle_axis)
    return out


def pin_feet(skeleton, q: np.ndarray, rate_hz: float, iterations: int = 4) -> np.ndarray:
    """``q`` with the leg DoF turned so each planted foot's contact point stays put (step 2 of the module).

    The ankle goes where the recorded foot would be if its slide were taken
    out; a few passes correct for the foot's small turn under the IK (each
    pass moves the ankle by what is still missing at the contact point).
    Frames with no correction keep the recorded angles exactly.
    """
    q = np.array(q, dtype=float)
    names = skeleton.dof_names
    raw = foot_points(skeleton, q)
    for side in SIDES:
        points = raw[side]
        offsets = foot_offsets(points, planted_frames(points, rate_hz), rate_hz)
        frames = np.flatnonzero(np.abs(offsets).max(axis=1) > 1e-9)
        if frames.size == 0:
            continue
        rows = [names.index(n) for n in leg_dofs(side)]
        sub = q[:, frames]
        poses = frame_poses(skeleton, sub, [f"calcn_{side}"])
        ankle0, foot_R = poses[f"calcn_{side}"]
        low, which = _lowest(points[frames])
        goal = low + offsets[frames]
        local = sole_points(skeleton, side)[which]
        target = ankle0 + offsets[frames]
        best, error = sub[rows].copy(), np.full(frames.size, np.inf)
        for _ in range(iterations):
            sub[rows] = two_bone_ik(skeleton, sub, side, target, foot_R)
            o, R = frame_poses(skeleton, sub, [f"calcn_{side}"])[f"calcn_{side}"]
            miss = goal - (o + np.einsum("fij,fj->fi", R, local))
            # keep each frame's best pass (a goal out of reach must not drive the target away)
            better = np.linalg.norm(miss, axis=1) < error
            best[:, better] = sub[np.ix_(rows, np.flatnonzero(better))]
            error[better] = np.linalg.norm(miss[better], axis=1)
            target = target + miss
        sub[rows] = best
        q[np.ix_(rows, frames)] = sub[rows]
    return q


def ground_contact(skeleton, q: np.ndarray, rate_hz: float = 100.0, legs: bool = True) -> np.ndarray:
    """``q`` (n_dofs x n_frames, sampled at ``rate_hz``) with the feet on the floor (see the module).

    ``legs=False`` corrects the pelvis only (the joint angles stay the recording's).
    """
    q = pelvis_contact(skeleton, q)
    return pin_feet(skeleton, q, rate_hz) if legs else q


# ----------------------------------------------------------------------------- the report


def contact_report(skeleton, q: np.ndarray, rate_hz: float) -> ContactReport:
    """Deepest foot point under the floor, and each foot's largest slide while planted and on the floor (m).

    Planted: on the floor and slower than ``PLANTED_M_S`` (the usual
    height-and-speed rule of foot-contact labels). On the floor: within
    ``CONTACT_M`` at any speed, the stricter check (a foot skating fast over
    the floor is not "planted" but is still skating).
    """
    feet = foot_points(skeleton, q)
    deepest = max(float(-p[:, :, 2].min()) for p in feet.values())
    slide, on_floor = {}, {}
    for side, points in feet.items():
        low, which = _lowest(points)
        speed = _lowest_speed(points, which, rate_hz)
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
