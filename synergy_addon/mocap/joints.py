"""Ball joints in the marker fit: the shoulder without a singularity in overhead motion.

The skeleton's three-rotation joints (shoulder, hip, lumbar, pelvis) are Cardan
sequences (flexion, adduction, rotation). At an adduction of +-90 deg (the arm
abducted to the horizontal, where throwers spend their release) the first and
third axes align: a fit that steps in the Cardan angles is then ill-conditioned
and jumps between the sequence's two branches. Inside the fit such a joint is
therefore moved as a ball joint: each Gauss-Newton step is a small rotation
``omega`` about the joint's three axes held in the parent frame (the same
Jacobian columns at any posture, so no gimbal lock), applied as
``R_local <- exp([omega]) R_local``; the new rotation is then written back as
the skeleton's DoF, choosing among the equivalent angles (the two Cardan
branches and the 2 pi wraps) those within the joint limits and nearest the
previous ones, which unwraps the DoF continuously across frames.

Units: radians.
"""

from __future__ import annotations

import numpy as np

# a joint is moved as a ball joint when its middle angle can reach +-90 deg inside its range
_POLE_MARGIN = np.deg2rad(1.0)


def ball_joints(model) -> np.ndarray:
    """The DoF triples ``(n, 3)`` of joints with three rotations about orthogonal axes.

    Such a Cardan sequence has two solutions for every joint rotation:
    ``(a, b, c)`` and ``(a + pi, pi - b, c + pi)`` (the middle axis flipped by
    the half turns about the outer ones), besides the 2 pi wraps of each angle.
    """
    out = []
    for b in range(len(model.bodies)):
        rots = [int(d) for d in model._body_dofs[b] if model.dof_is_rotation[d]]
        if len(rots) != 3:
            continue
        ax = model.dof_axes[rots]
        if np.max(np.abs(ax @ ax.T - np.eye(3))) < 1e-9:
            out.append(rots)
    return np.array(out, dtype=int).reshape(-1, 3)


def singular_joints(model) -> np.ndarray:
    """The ball joints whose middle angle can reach +-90 deg (the singular posture) inside its limits."""
    keep = []
    for trip in ball_joints(model):
        lo, hi = model.lower[trip[1]], model.upper[trip[1]]
        if lo < -np.pi / 2 + _POLE_MARGIN or hi > np.pi / 2 - _POLE_MARGIN:
            keep.append(trip)
    return np.array(keep, dtype=int).reshape(-1, 3)


def wrap_near(value: np.ndarray, ref: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``value`` plus the multiple of 2 pi that brings it nearest ``ref`` within [lo, hi] (NaN if none)."""
    k = np.round((ref - value) / (2 * np.pi))
    cands = value[..., None] + 2 * np.pi * (k[..., None] + np.array([0.0, -1.0, 1.0]))
    ok = (cands >= lo[..., None] - 1e-9) & (cands <= hi[..., None] + 1e-9)
    dist = np.where(ok, np.abs(cands - ref[..., None]), np.inf)
    best = np.take_along_axis(cands, dist.argmin(-1)[..., None], -1)[..., 0]
    return np.where(ok.any(-1), best, np.nan)


def _alternative(a: np.ndarray) -> np.ndarray:
    return np.stack([a[:, 0] + np.pi, np.pi - a[:, 1], a[:, 2] + np.pi], axis=1)


def continuous_branch(model, balls: np.ndarray, q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Pick, per frame and joint, the equivalent angles nearest ``ref`` (same rotation, same markers).

    ``q``, ``ref``: ``(B, n_dofs)``. Every rotation DoF is first wrapped by 2 pi
    towards ``ref``; each ball joint then takes whichever of its two Cardan
    solutions lies within the joint limits and nearest ``ref``, so that a
    trajectory passing near the singular pose (middle angle at +-90 deg) stays on
    its branch instead of jumping by 180 deg.
    """
    q = q.copy()
    rot = model.dof_is_rotation
    lo, hi = model.lower, model.upper
    wrapped = wrap_near(q[:, rot], ref[:, rot], lo[rot], hi[rot])
    q[:, rot] = np.where(np.isfinite(wrapped), wrapped, q[:, rot])
    if balls.size == 0:
        return q
    # all joints at once (their DoF are disjoint): (B, n_joints, 3)
    a, r = q[:, balls], ref[:, balls]
    alt = np.stack([a[..., 0] + np.pi, np.pi - a[..., 1], a[..., 2] + np.pi], axis=-1)
    alt = wrap_near(alt, r, lo[balls], hi[balls])
    inside = np.all(np.isfinite(alt), axis=-1)
    closer = np.sum((alt - r) ** 2, axis=-1) < np.sum((a - r) ** 2, axis=-1)
    q[:, balls] = np.where((inside & closer)[..., None], alt, a)
    return q


def roomiest_branch(model, balls: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Each ball joint on the branch farthest from its joint limits (for a first frame, with no past).

    The two branches are the same posture; the one with the larger smallest
    margin to a limit is the anatomical reading (a thrower's arm at 92 deg of
    flexion, not at -88 deg, against the -90 deg limit).
    """
    q = q.copy()
    lo, hi = model.lower, model.upper
    for trip in balls:
        a = q[:, trip]
        alt = wrap_near(_alternative(a), a, lo[trip], hi[trip])
        inside = np.all(np.isfinite(alt), axis=1)
        lo_t, hi_t = lo[trip], hi[trip]
        margin_alt = np.min(np.minimum(alt - lo_t, hi_t - alt), axis=1)
        take = inside & (
            np.where(inside, margin_alt, -np.inf) > np.min(np.minimum(a - lo_t, hi_t - a), axis=1)
        )
        if take.any():
            q[np.ix_(take, trip)] = alt[take]
    return q


def local_rotation(angles: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """``R_a0(q0) R_a1(q1) R_a2(q2)`` for angles ``(B, 3)`` about the signed unit ``axes`` ``(3, 3)``."""
    out = np.broadcast_to(np.eye(3), (angles.shape[0], 3, 3)).copy()
    for k in range(3):
        out = out @ _rodrigues(angles[:, k, None] * axes[k])
    return out


def _rodrigues(omega: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(B, 3, 3)`` of rotation vectors ``omega`` ``(B, 3)`` (rad)."""
    theta = np.linalg.norm(omega, axis=1)
    k = omega / np.where(theta > 1e-12, theta, 1.0)[:, None]
    kx = np.zeros((omega.shape[0], 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx = kx - np.swapaxes(kx, 1, 2)
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def fixed_axes(model, balls: np.ndarray, rot: np.ndarray, axis_w: np.ndarray) -> np.ndarray:
    """``axis_w`` ``(B, n_dofs, 3)`` with each ball joint's axes held in its parent frame.

    ``rot``: body rotations ``(B, n_bodies, 3, 3)``. These are the Jacobian axes of
    the step ``omega`` of :func:`step_balls`: the same at any posture, no gimbal lock.
    """
    out = axis_w.copy()
    parents = model.parents[model.dof_body[balls[:, 0]]]
    frames = np.where((parents >= 0)[None, :, None, None], rot[:, np.maximum(parents, 0)], np.eye(3))
    out[:, balls.ravel()] = np.einsum("bnij,nkj->bnki", frames, model.dof_axes[balls]).reshape(
        rot.shape[0], -1, 3
    )
    return out


def step_balls(
    model, balls: np.ndarray, rot: np.ndarray, q: np.ndarray, q_new: np.ndarray, step, col
) -> None:
    """Apply the ball joints' steps as rotations: ``q_new[:, trip]`` from ``exp([omega]) R_local(q)``.

    ``rot``: body rotations at ``q`` ``(B, n_bodies, 3, 3)`` (the local rotation is the
    parent's transposed times the body's). ``step`` ``(B, n_free)`` holds ``omega`` in
    the columns ``col[dof]``; the result takes, of the two Cardan branches each wrapped
    nearest ``q``, the nearer one within the limits (clipped if neither is). All joints
    are done at once, frames and joints stacked.
    """
    n_b, n_j = q.shape[0], balls.shape[0]
    axes = model.dof_axes[balls]  # (n_j, 3, 3)
    omega = np.einsum(
        "bnk,nkj->bnj", step[:, [col[int(d)] for d in balls.ravel()]].reshape(n_b, n_j, 3), axes
    )
    bodies = model.dof_body[balls[:, 0]]
    parents = model.parents[bodies]
    frame = np.where((parents >= 0)[None, :, None, None], rot[:, np.maximum(parents, 0)], np.eye(3))
    local = np.swapaxes(frame, -1, -2) @ rot[:, bodies]  # (B, n_j, 3, 3)
    turned = (_rodrigues(omega.reshape(-1, 3)) @ local.reshape(-1, 3, 3)).reshape(n_b, n_j, 3, 3)
    new = _angles_by_joint(turned, axes)
    old = q[:, balls]
    lo, hi = model.lower[balls], model.upper[balls]
    best = np.full_like(old, np.nan)
    best_d = np.full(old.shape[:2], np.inf)
    for cand in (new, _alternative(new.reshape(-1, 3)).reshape(new.shape)):
        cand = old + np.mod(cand - old + np.pi, 2 * np.pi) - np.pi  # the wrap nearest the old angles
        d = np.where(
            np.all((cand >= lo - 1e-9) & (cand <= hi + 1e-9), -1), np.sum((cand - old) ** 2, -1), np.inf
        )
        take = d < best_d
        best[take], best_d[take] = cand[take], d[take]
    fallback = np.clip(old + np.mod(new - old + np.pi, 2 * np.pi) - np.pi, lo, hi)
    q_new[:, balls] = np.where(np.isfinite(best), best, fallback)


def _angles_by_joint(rot: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """The angles ``(B, n_j, 3)`` about each joint's signed ``axes`` ``(n_j, 3, 3)`` of ``rot`` ``(B, n_j, 3, 3)``."""
    from ..io.bvh import matrix_to_euler

    idx = np.abs(axes).argmax(2)  # (n_j, 3)
    signs = np.take_along_axis(axes, idx[..., None], 2)[..., 0]
    orders = ["".join("XYZ"[i] for i in row) for row in idx]
    out = np.empty(rot.shape[:2] + (3,))
    for order in set(orders):
        js = [k for k, o in enumerate(orders) if o == order]
        out[:, js] = matrix_to_euler(rot[:, js], order) * signs[js]
    return out


# within this of the singular posture the split of a joint's outer angles is taken from the frames around
_POLE_ZONE = np.deg2rad(10.0)


def _pole_sign(axes: np.ndarray, pole: float) -> float:
    """+1 when, at middle angle ``pole``, the rotation depends on ``q0 + q2`` only; -1 for ``q0 - q2``."""
    base = np.array([[0.3, pole, -0.4]])
    turned = local_rotation(base + [[0.1, 0.0, 0.0]], axes)
    plus = local_rotation(base + [[0.0, 0.0, 0.1]], axes)
    return 1.0 if np.abs(turned - plus).max() < 1e-9 else -1.0


def continuous_near_poles(
    model, balls: np.ndarray, values: np.ndarray, residual_m: np.ndarray | None = None, stiffness: float = 1.0
) -> np.ndarray:
    """The outer angles of each ball joint, continuous through its singular posture.

    ``values`` ``(n_dofs, n_frames)`` (rad; NaN where unsolved). At a middle angle of
    +-90 deg the rotation fixes only ``q0 + s q2`` (``s`` = +-1); near it the other
    combination ``q0 - s q2`` rests on a few tenths of a millimetre of marker noise.
    That combination is refitted, in the frames within 10 deg of a pole that see
    it poorly, as the smoothest curve (second differences, weight ``stiffness``)
    through them, each weighted by how well it sees it:
    ``(cos q1 / sin 10 deg)^2 (1 mm / residual)^2`` with ``residual_m`` the
    frame's RMS marker residual (m; 1 mm if not given). Every other frame is kept
    and the curve joins them; ``q0``, ``q2`` are rebuilt with ``q0 + s q2``
    unchanged. Each pole is done on its own with its own ``s`` on every frame:
    ``s`` flips where ``q1`` crosses 0, and a curve through both signs would turn
    the joint (a real pelvis, 8 mm of residual, list crossing 0: 110 deg in
    20 ms). Frames outside the zones, and noise-free markers, change nothing.
    Returns a copy.
    """
    out = values.copy()
    for trip in balls:
        a, b, c = out[trip]
        ok = np.isfinite(a) & np.isfinite(b) & np.isfinite(c)
        if ok.sum() < 5:
            continue
        noise = np.full(ok.sum(), 1e-3) if residual_m is None else np.maximum(residual_m[ok], 1e-9)
        near = np.abs(np.cos(b[ok])) < np.sin(_POLE_ZONE)
        # outside the pole zone the outer angles are well seen whatever the residual: kept
        weight = np.where(
            near, np.minimum(1.0, (np.cos(b[ok]) / np.sin(_POLE_ZONE)) ** 2 * (1e-3 / noise) ** 2), 1.0
        )
        axes = model.dof_axes[trip]
        for pole in (np.pi / 2, -np.pi / 2):
            # one pole at a time, with that pole's sign on every frame, so that v = q0 - s q2 is
            # continuous across the frames it joins (the sign flips where q1 crosses 0)
            free = (weight < 1.0) & (np.sign(np.sin(b[ok])) == np.sign(pole))
            if not free.any():
                continue
            s = _pole_sign(axes, pole)
            u, v = a[ok] + s * c[ok], a[ok] - s * c[ok]
            v_fit = _smoothest(v, np.where(free, weight, 1.0), stiffness)
            a_ok, c_ok = a[ok], c[ok]
            a_ok[free], c_ok[free] = (u[free] + v_fit[free]) / 2, s * (u[free] - v_fit[free]) / 2
            a[ok], c[ok] = a_ok, c_ok
        out[trip] = a, b, c
    return out


def _smoothest(v: np.ndarray, weight: np.ndarray, stiffness: float) -> np.ndarray:
    """``v`` with its frames of weight below 1 refitted: the smoothest curve (second differences,
    ``stiffness``) through them, weighted, and through the frames of full weight, which are kept."""
    from scipy.sparse import csr_matrix, diags
    from scipy.sparse.linalg import spsolve

    n = v.size
    free = weight < 1.0
    if not free.any():
        return v.copy()
    d2 = csr_matrix(diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(n - 2, n)))
    df, dx = d2[:, np.flatnonzero(free)], d2[:, np.flatnonzero(~free)]
    lhs = diags(weight[free]) + stiffness * (df.T @ df)
    rhs = weight[free] * v[free] - stiffness * (df.T @ (dx @ v[~free]))
    out = v.copy()
    out[free] = spsolve(lhs.tocsc(), rhs)
    return out
