"""Marker-based skeleton calibration and inverse kinematics (paper, Appendix A and its ref. [43]).

The paper estimated the joint coordinates from Vicon markers "with an inverse
kinematics method allowing the segment lengths and marker positions to be
calibrated" (Muller et al., ISBS 2015). This module does the same on the
skeleton of :mod:`synergy_addon.character.skeleton`:

* :func:`calibrate` alternates two steps on a static trial or a frame range:
  (1) inverse kinematics of the calibration frames with the current model;
  (2) with the segment rotations of (1) held, every marker position is
  *linear* in the segment scale factors, the local marker offsets and the
  root translation, so one regularised linear least-squares problem gives all
  of them (offsets pulled towards the template, scales towards 1); a joint
  Levenberg-Marquardt on poses, scales and offsets together then finishes
  the fit, which the alternation alone approaches slowly.
* :func:`solve_ik` is a per-frame damped Gauss-Newton (Levenberg-Marquardt)
  weighted least-squares fit of the model markers to the measured ones, with
  joint limits (an active set), warm-started from the previous frame, with
  an analytic Jacobian from the numpy forward kinematics below (the same
  composition as :func:`synergy_addon.character.skeleton.segment_poses`). Each frame
  keeps the Cardan branch of its three-rotation joints nearest its warm
  start (no 180 deg flips near the singular pose), and a frame that fits far
  worse than its neighbours (a fast movement took it out of the warm
  start's basin) is solved again from the frame before it.
* :func:`calibrate` seeds the postures of its calibration frames with that
  continuous IK of the whole range, so wrong postures are not absorbed by
  wrong scales and offsets.

Gaps: gaps up to ``max_gap_s`` are filled by cubic interpolation (said in a
warning); markers missing in longer gaps drop out of the fit for those
frames, and a DoF that the remaining markers no longer determine is NaN there
(listed in :attr:`IKResult.unsolved`). DoF that no marker drives at all are
held at their neutral value (:attr:`IKResult.undriven`).

Units: metres and radians throughout; residuals are reported in mm.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from ..character.skeleton import Skeleton, build_skeleton
from ..errors import InputError, SolverError, SynergyWarning
from ..progress import CancelToken, ProgressCallback, no_progress, subrange
from ..recording import JointTrajectory, MarkerRecording
from .markers import MarkerSet

# Rotation from a lab frame to the model frame (X forward, Y left, Z up).
LAB_FRAMES = {
    "z_up": np.eye(3),
    # OpenSim / TRC: X forward, Y up, Z right
    "y_up": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
}


def _skew(v: np.ndarray) -> np.ndarray:
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@dataclass
class KinematicModel:
    """A kinematic tree for inverse kinematics (a skeleton or a sub-chain of it).

    Attributes:
        bodies: segment names, parents first.
        parents: parent index per body (-1 for the root).
        offsets: joint centre of each body in its parent frame, ``(n_bodies, 3)``, m.
        dof_names, dof_body, dof_is_rotation, dof_axes, lower, upper: one entry per DoF,
            in the order they are applied within each body.
        scales: segment scale factor of each body (applies to its children's offsets).
    """

    bodies: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    dof_names: list[str]
    dof_body: np.ndarray
    dof_is_rotation: np.ndarray
    dof_axes: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    scales: np.ndarray = field(default=None)

    def __post_init__(self) -> None:
        if self.scales is None:
            self.scales = np.ones(len(self.bodies))
        n_b, n_d = len(self.bodies), len(self.dof_names)
        self._k = np.array([_skew(a) for a in self.dof_axes]).reshape(-1, 3, 3)
        self._k2 = self._k @ self._k
        self._body_dofs = [np.flatnonzero(self.dof_body == b) for b in range(n_b)]
        # Padded tables for the vectorised forward kinematics: up to 3 rotations per body
        # (index n_d = identity) and the translations, which must come before them.
        self._rot_slots = np.full((n_b, 3), n_d, dtype=int)
        self._slide = [(d, b) for b in range(n_b) for d in self._body_dofs[b] if not self.dof_is_rotation[d]]
        for b in range(n_b):
            rots = [d for d in self._body_dofs[b] if self.dof_is_rotation[d]]
            if len(rots) > 3:
                raise ValueError(f"segment '{self.bodies[b]}' has more than 3 rotational DoF")
            kinds = self.dof_is_rotation[self._body_dofs[b]]
            if np.any(np.diff(kinds.astype(int)) < 0):
                raise ValueError(f"segment '{self.bodies[b]}': translations must come before rotations")
            self._rot_slots[b, : len(rots)] = rots
        self._dof_slot = np.zeros(n_d, dtype=int)
        for b in range(n_b):
            for k, d in enumerate(self._rot_slots[b]):
                if d < n_d:
                    self._dof_slot[d] = k
        depth = np.array([len(self.ancestors(b)) - 1 for b in range(n_b)])
        levels = [np.flatnonzero(depth == lv) for lv in range(1, depth.max() + 1)] if n_b > 1 else []
        self._levels = [(lv, self.parents[lv]) for lv in levels]
        self._root = int(np.flatnonzero(self.parents < 0)[0])
        self._slide_dofs = np.array([d for d, _ in self._slide], dtype=int)
        self._slide_bodies = np.array([b for _, b in self._slide], dtype=int)
        # translation of every body from the slide DoF values: (n_bodies * 3, n_slides) @ q_slides
        self._slide_matrix = np.zeros((n_b * 3, len(self._slide)))
        for k, (d, b) in enumerate(self._slide):
            self._slide_matrix[3 * b : 3 * b + 3, k] = self.dof_axes[d]

    @property
    def n_dofs(self) -> int:
        return len(self.dof_names)

    def body_index(self, name: str) -> int:
        if name not in self.bodies:
            from ..errors import unknown_name_message

            raise InputError(unknown_name_message("segment", name, self.bodies))
        return self.bodies.index(name)

    def scaled_offsets(self) -> np.ndarray:
        par = np.maximum(self.parents, 0)
        return self.offsets * np.where(self.parents >= 0, self.scales[par], 1.0)[:, None]

    def ancestors(self, body: int) -> list[int]:
        out = []
        while body >= 0:
            out.append(body)
            body = int(self.parents[body])
        return out

    def forward(self, q: np.ndarray):
        """Forward kinematics for coordinates ``q`` (rad / m), shape ``(n_dofs,)`` or ``(n_frames, n_dofs)``.

        Returns body rotations ``(..., n_bodies, 3, 3)``, body origins
        ``(..., n_bodies, 3)`` and the world axis and origin ``(..., n_dofs, 3)``
        of every DoF. Vectorised over frames and over the segments of each level
        of the tree (7 levels for the full body): the cost is a few dozen numpy
        calls whatever the number of frames.
        """
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        q = np.atleast_2d(q)
        n_f, n_d, n_b = q.shape[0], self.n_dofs, len(self.bodies)
        # body-major layout (n_bodies, n_frames, ...): gathers by body index stay contiguous
        qt = q.T
        s, c = np.sin(qt), np.cos(qt)
        rot_dof = np.empty((n_d + 1, n_f, 3, 3))
        rot_dof[:-1] = (
            np.eye(3) + s[..., None, None] * self._k[:, None] + (1.0 - c)[..., None, None] * self._k2[:, None]
        )
        rot_dof[:-1][~self.dof_is_rotation] = np.eye(3)
        rot_dof[-1] = np.eye(3)
        slots = self._rot_slots
        pre1 = rot_dof[slots[:, 0]]
        pre2 = pre1 @ rot_dof[slots[:, 1]]
        local = pre2 @ rot_dof[slots[:, 2]]
        trans = np.repeat(self._scaled[:, None, :], n_f, axis=1)
        if self._slide_dofs.size:
            trans += (self._slide_matrix @ qt[self._slide_dofs]).reshape(n_b, 3, n_f).transpose(0, 2, 1)
        rot = np.empty((n_b, n_f, 3, 3))
        pos = np.empty((n_b, n_f, 3))
        parent_rot = np.empty((n_b, n_f, 3, 3))
        r0 = self._root
        parent_rot[r0] = np.eye(3)
        rot[r0] = local[r0]
        pos[r0] = trans[r0]
        for lv, par in self._levels:
            pr = rot[par]
            parent_rot[lv] = pr
            rot[lv] = pr @ local[lv]
            pos[lv] = pos[par] + (pr * trans[lv][..., None, :]).sum(-1)
        # world axis of each DoF: parent rotation times the rotations before it in its joint
        before = np.where(
            (self._dof_slot == 0)[:, None, None, None],
            np.eye(3),
            np.where((self._dof_slot == 1)[:, None, None, None], pre1[self.dof_body], pre2[self.dof_body]),
        )
        local_axis = (before * self.dof_axes[:, None, None, :]).sum(-1)
        axis_w = (parent_rot[self.dof_body] * local_axis[..., None, :]).sum(-1)
        origin_w = pos[self.dof_body]
        if single:
            return rot[:, 0], pos[:, 0], axis_w[:, 0], origin_w[:, 0]
        return (
            rot.transpose(1, 0, 2, 3),
            pos.transpose(1, 0, 2),
            axis_w.transpose(1, 0, 2),
            origin_w.transpose(1, 0, 2),
        )

    def prepare(self) -> None:
        """Cache the scaled offsets (call after changing ``scales`` or ``offsets``)."""
        self._scaled = self.scaled_offsets()

    def copy(self) -> KinematicModel:
        return replace(self, offsets=self.offsets.copy(), scales=self.scales.copy())


def model_from_skeleton(
    skeleton: Skeleton | None = None,
    root: str | None = None,
    root_translation: bool = True,
    include: list[str] | None = None,
    dofs: list[str] | None = None,
) -> KinematicModel:
    """The IK model of ``skeleton`` (default :func:`build_skeleton`), or of the sub-tree under ``root``.

    With ``root`` given (e.g. ``"clavicle_r"`` for an arm-only chain), that
    segment is fixed in orientation to the model frame and, if
    ``root_translation``, free to translate (three DoF ``root_tx/ty/tz``).
    ``include`` keeps only those segments; ``dofs`` keeps only those DoF of
    the skeleton (the others are locked at 0, e.g. a 2-DoF arm).
    """
    skeleton = skeleton or build_skeleton()
    segs = list(skeleton.segments)
    if root is not None:
        names = {root}
        keep = []
        for s in segs:
            if s.name == root or s.parent in names:
                names.add(s.name)
                keep.append(s)
        if not keep:
            skeleton.segment(root)  # raises with suggestions
        segs = keep
    if include is not None:
        segs = [s for s in segs if s.name in include or s.name == (root or segs[0].name)]
    bodies = [s.name for s in segs]
    parents, offsets = [], []
    dof_names, dof_body, is_rot, axes, lo, hi = [], [], [], [], [], []
    for b, s in enumerate(segs):
        is_root = b == 0
        parents.append(-1 if is_root else bodies.index(s.parent))
        offsets.append(np.zeros(3) if is_root else np.asarray(s.offset, dtype=float))
        if is_root and root is not None:
            if root_translation:
                for k, ax in enumerate(np.eye(3)):
                    dof_names.append(f"root_t{'xyz'[k]}")
                    dof_body.append(b)
                    is_rot.append(False)
                    axes.append(ax)
                    lo.append(-50.0)
                    hi.append(50.0)
            continue
        for name in s.dofs:
            if dofs is not None and name not in dofs:
                continue
            d = skeleton.dof(name)
            dof_names.append(d.name)
            dof_body.append(b)
            is_rot.append(d.type == "rotation")
            axes.append(np.asarray(d.axis, dtype=float))
            lo.append(d.range_rad[0])
            hi.append(d.range_rad[1])
    model = KinematicModel(
        bodies=bodies,
        parents=np.array(parents, dtype=int),
        offsets=np.array(offsets, dtype=float),
        dof_names=dof_names,
        dof_body=np.array(dof_body, dtype=int),
        dof_is_rotation=np.array(is_rot, dtype=bool),
        dof_axes=np.array(axes, dtype=float).reshape(-1, 3),
        lower=np.array(lo, dtype=float),
        upper=np.array(hi, dtype=float),
    )
    model.prepare()
    return model


@dataclass
class MarkerResidual:
    """Distance between a measured marker and the fitted model marker, over the solved frames."""

    marker: str
    segment: str
    rms_mm: float
    max_mm: float
    n_frames: int


@dataclass
class IKResult:
    """What :func:`solve_ik` returns.

    Attributes:
        trajectory: the coordinates (rad / m), one row per model DoF; NaN where unsolved.
        residuals: per-marker RMS and maximum distance (mm).
        unsolved: DoF name -> frame indices left NaN (long gaps).
        undriven: DoF no marker drives (held at 0).
        model: the (calibrated) model used; marker_set: the markers used, with their offsets.
        frame_rms_mm: RMS marker residual of each frame (mm), NaN for frames not solved.
        notes: sentences on what was filled, dropped or left unsolved.
    """

    trajectory: JointTrajectory
    residuals: list[MarkerResidual]
    unsolved: dict[str, np.ndarray]
    undriven: list[str]
    model: KinematicModel
    marker_set: MarkerSet
    frame_rms_mm: np.ndarray
    notes: list[str] = field(default_factory=list)

    def residual_table(self) -> str:
        """The per-marker residual report as text (mm)."""
        lines = [f"{'marker':<20} {'segment':<12} {'RMS mm':>8} {'max mm':>8} {'frames':>7}"]
        for r in self.residuals:
            lines.append(f"{r.marker:<20} {r.segment:<12} {r.rms_mm:8.2f} {r.max_mm:8.2f} {r.n_frames:7d}")
        return "\n".join(lines)


@dataclass
class Calibration:
    """Result of :func:`calibrate`: the scaled model, the fitted marker set and the fit quality (mm)."""

    model: KinematicModel
    marker_set: MarkerSet
    rms_mm: float
    scales: dict[str, float]
    poses: np.ndarray


class _Problem:
    """Markers attached to a model, with the fast residual / Jacobian evaluation of the IK."""

    def __init__(self, model: KinematicModel, marker_set: MarkerSet) -> None:
        self.model = model
        self.set = marker_set
        self.body = np.array([model.body_index(m.segment) for m in marker_set.markers], dtype=int)
        self.offsets = marker_set.offsets()
        self.weights = marker_set.weights()
        n_m, n_d = len(self.body), model.n_dofs
        # mask[m, d]: DoF d moves marker m (its body is d's body or below it)
        self.mask = np.zeros((n_m, n_d), dtype=bool)
        for m, b in enumerate(self.body):
            anc = model.ancestors(int(b))
            self.mask[m] = np.isin(model.dof_body, anc)
        self.rot_mask = self.mask & model.dof_is_rotation[None, :]
        self.slide_mask = self.mask & ~model.dof_is_rotation[None, :]
        self._rot_maskf = self.rot_mask[:, None, :].astype(float)
        self._slides = np.flatnonzero(~model.dof_is_rotation)
        self._slide_maskf = self.slide_mask[:, None, self._slides].astype(float)

    def markers(self, q: np.ndarray):
        """Model marker positions (m) and the FK products, for ``q`` of shape ``(n_dofs,)`` or ``(B, n_dofs)``."""
        rot, pos, axis_w, origin_w = self.model.forward(q)
        x = pos[..., self.body, :] + (rot[..., self.body, :, :] @ self.offsets[:, :, None])[..., 0]
        return x, rot, pos, axis_w, origin_w

    def jacobian(self, x: np.ndarray, axis_w: np.ndarray, origin_w: np.ndarray) -> np.ndarray:
        """d(marker positions)/dq, shape ``(..., n_markers, 3, n_dofs)``."""
        # column of a rotation DoF: a x (x_m - o) = a x x_m - a x o, written per component
        ax = axis_w[..., None, :, :]  # (..., 1, n_dofs, 3)
        xm = x[..., :, None, :]  # (..., n_markers, 1, 3)
        ao = np.cross(axis_w, origin_w)[..., None, :, :]
        out = np.empty(x.shape[:-1] + (3, axis_w.shape[-2]))
        out[..., 0, :] = ax[..., 1] * xm[..., 2] - ax[..., 2] * xm[..., 1] - ao[..., 0]
        out[..., 1, :] = ax[..., 2] * xm[..., 0] - ax[..., 0] * xm[..., 2] - ao[..., 1]
        out[..., 2, :] = ax[..., 0] * xm[..., 1] - ax[..., 1] * xm[..., 0] - ao[..., 2]
        out *= self._rot_maskf
        if self._slides.size:
            out[..., self._slides] = (
                np.swapaxes(axis_w[..., self._slides, :], -1, -2)[..., None, :, :] * self._slide_maskf
            )
        return out


def _fill_gaps(positions: np.ndarray, rate_hz: float, max_gap_s: float, labels: list[str]):
    """Fill NaN gaps up to ``max_gap_s`` by cubic interpolation; return filled copy and notes."""
    from scipy.interpolate import CubicSpline

    out = positions.copy()
    notes = []
    max_gap = int(round(max_gap_s * rate_hz))
    n_f = positions.shape[0]
    for m in range(positions.shape[1]):
        valid = np.all(np.isfinite(positions[:, m]), axis=1)
        if valid.all() or valid.sum() < 4:
            continue
        idx = np.flatnonzero(valid)
        spline = CubicSpline(idx, positions[idx, m], axis=0)
        filled, long_gaps = 0, 0
        k = 0
        while k < n_f:
            if valid[k]:
                k += 1
                continue
            start = k
            while k < n_f and not valid[k]:
                k += 1
            length = k - start
            if start > 0 and k < n_f and length <= max_gap:
                out[start:k, m] = spline(np.arange(start, k))
                filled += length
            else:
                long_gaps += 1
        if filled:
            notes.append(
                f"marker '{labels[m]}': {filled} frame(s) of short gaps filled by cubic interpolation"
            )
        if long_gaps:
            notes.append(
                f"marker '{labels[m]}': {long_gaps} gap(s) longer than {max_gap_s * 1000:.0f} ms (or at the ends) "
                "left out of the fit"
            )
    return out, notes


def _root_pose_guess(problem: _Problem, target: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Set the root DoF so the markers of the root-most segments best match ``target`` (Kabsch)."""
    model = problem.model
    root_dofs = np.flatnonzero(model.dof_body == 0)
    if len(root_dofs) == 0:
        return q
    x, *_ = problem.markers(q)
    present = np.all(np.isfinite(target), axis=1) & (problem.weights > 0)
    # markers on bodies that only the root moves give the cleanest guess; else use all
    depth = np.array([len(model.ancestors(int(b))) for b in problem.body])
    for level in range(1, depth.max() + 1):
        sel = present & (depth <= level)
        if sel.sum() >= 3:
            break
    else:
        sel = present
    if sel.sum() < 3:
        return q
    a, b = x[sel], target[sel]
    ca, cb = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((b - cb).T @ (a - ca))
    d = np.sign(np.linalg.det(u @ vt))
    r = u @ np.diag([1.0, 1.0, d]) @ vt
    rot_dofs = [k for k in root_dofs if model.dof_is_rotation[k]]
    slide_dofs = [k for k in root_dofs if not model.dof_is_rotation[k]]
    q = q.copy()
    if len(rot_dofs) == 3:
        from ..io.bvh import matrix_to_euler

        axes = model.dof_axes[rot_dofs]
        idx = np.abs(axes).argmax(1)
        signs = axes[np.arange(3), idx]
        if len(set(idx)) == 3:
            order = "".join("XYZ"[i] for i in idx)
            # rotations about signed axes: R = prod R_i(sign_i q_i)
            q[rot_dofs] = matrix_to_euler(r, order) * signs
    rot_now, pos_now, *_ = model.forward(q)
    x_now = pos_now[problem.body] + np.einsum("mij,mj->mi", rot_now[problem.body], problem.offsets)
    shift = (b - x_now[sel]).mean(0)
    for k in slide_dofs:
        q[k] += model.dof_axes[k] @ shift
    return q


def _gauss_newton(
    problem: _Problem,
    target: np.ndarray,
    w: np.ndarray,
    q0: np.ndarray,
    free: np.ndarray,
    max_iter: int,
    tol: float,
    damping: float,
    prior: float,
):
    """Projected Levenberg-Marquardt, batched over independent frames.

    ``target`` ``(B, n_markers, 3)`` (zeros where missing), ``w`` ``(B, n_markers)``
    (sqrt weights, 0 where missing), ``q0`` ``(B, n_dofs)`` the warm start.
    Returns q ``(B, n_dofs)``, model markers ``(B, n_markers, 3)``, the weighted
    Jacobian of the free DoF ``(B, 3 n_markers, n_free)`` and the cost ``(B,)``.
    """
    model = problem.model
    lo, hi = model.lower[free], model.upper[free]
    n_b, n_free = q0.shape[0], free.size
    q = q0.copy()
    x, _, _, axis_w, origin_w = problem.markers(q)
    r = (target - x) * w[..., None]
    cost = np.sum(r * r, axis=(1, 2))
    lam = np.full(n_b, damping)
    done = np.zeros(n_b, dtype=bool)
    diag = np.arange(n_free)
    jf = None
    for _ in range(max_iter):
        jac = problem.jacobian(x, axis_w, origin_w)[..., free] * w[:, :, None, None]
        jf = jac.reshape(n_b, -1, n_free)
        jt = np.swapaxes(jf, 1, 2)
        h = jt @ jf
        g = (jt @ r.reshape(n_b, -1, 1))[..., 0]
        # a weak pull towards the warm start keeps unobservable directions still
        # Marquardt scaling, floored so weakly observed DoF are damped too
        hd = h[:, diag, diag]
        h[:, diag, diag] += prior + lam[:, None] * (hd + 1e-2 * hd.mean(axis=1, keepdims=True) + 1e-12)
        g -= prior * (q[:, free] - q0[:, free])
        step = _solve_batch(h, g)
        # joint limits: a DoF on its bound that the step pushes outwards is held (active set),
        # so the other DoF take a consistent Gauss-Newton step instead of a clipped one
        qf = q[:, free]
        active = ((qf <= lo + 1e-12) & (step < 0)) | ((qf >= hi - 1e-12) & (step > 0))
        if active.any():
            rows = np.flatnonzero(active.any(axis=1))
            ha, ga, act = h[rows], g[rows], active[rows]
            keep = ~act
            ha = ha * (keep[:, :, None] & keep[:, None, :])
            ha[:, diag, diag] += act
            ga = np.where(keep, ga, 0.0)
            step[rows] = _solve_batch(ha, ga)
        q_new = q.copy()
        q_new[:, free] = np.clip(q[:, free] + step, lo, hi)
        x_new, _, _, axis_new, origin_new = problem.markers(q_new)
        r_new = (target - x_new) * w[..., None]
        cost_new = np.sum(r_new * r_new, axis=(1, 2))
        pen_new = prior * np.sum((q_new[:, free] - q0[:, free]) ** 2, axis=1)
        pen_old = prior * np.sum((q[:, free] - q0[:, free]) ** 2, axis=1)
        total_old = cost + pen_old
        better = (cost_new + pen_new <= total_old) & ~done
        moved = np.max(np.abs(q_new - q), axis=1)
        # converged: a tiny step (accepted or not), or no longer any real decrease of the cost
        # (a rejected step that changes the cost by a hair is also the end: it is rounding noise)
        small_gain = np.abs(total_old - cost_new - pen_new) <= 1e-6 * total_old + 1e-14
        q[better], x[better], r[better], cost[better] = (
            q_new[better],
            x_new[better],
            r_new[better],
            cost_new[better],
        )
        axis_w[better], origin_w[better] = axis_new[better], origin_new[better]
        lam = np.where(better, np.maximum(lam * 0.3, 1e-7), np.minimum(lam * 10.0, 1e6))
        done |= (moved < tol) | small_gain | (lam >= 1e6)
        if done.all():
            break
    return q, x, jf, cost


def _ball_joints(model: KinematicModel) -> np.ndarray:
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


def _wrap_near(value: np.ndarray, ref: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``value`` plus the multiple of 2 pi that brings it nearest ``ref`` within [lo, hi] (NaN if none)."""
    k = np.round((ref - value) / (2 * np.pi))
    cands = value[..., None] + 2 * np.pi * (k[..., None] + np.array([0.0, -1.0, 1.0]))
    ok = (cands >= lo[..., None] - 1e-9) & (cands <= hi[..., None] + 1e-9)
    dist = np.where(ok, np.abs(cands - ref[..., None]), np.inf)
    best = np.take_along_axis(cands, dist.argmin(-1)[..., None], -1)[..., 0]
    return np.where(ok.any(-1), best, np.nan)


def _continuous_branch(
    model: KinematicModel, balls: np.ndarray, q: np.ndarray, ref: np.ndarray
) -> np.ndarray:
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
    wrapped = _wrap_near(q[:, rot], ref[:, rot], lo[rot], hi[rot])
    q[:, rot] = np.where(np.isfinite(wrapped), wrapped, q[:, rot])
    for trip in balls:
        a = q[:, trip]
        alt = np.stack([a[:, 0] + np.pi, np.pi - a[:, 1], a[:, 2] + np.pi], axis=1)
        alt = _wrap_near(alt, ref[:, trip], lo[trip], hi[trip])
        inside = np.all(np.isfinite(alt), axis=1)
        closer = np.sum((alt - ref[:, trip]) ** 2, axis=1) < np.sum((a - ref[:, trip]) ** 2, axis=1)
        take = inside & closer
        if take.any():
            q[np.ix_(take, trip)] = alt[take]
    return q


def _solve_batch(h: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Solve h[i] x[i] = g[i] for a stack of symmetric systems (least squares if singular)."""
    try:
        return np.linalg.solve(h, g[..., None])[..., 0]
    except np.linalg.LinAlgError:
        return np.stack([np.linalg.lstsq(hb, gb, rcond=None)[0] for hb, gb in zip(h, g)])


def _driven_dofs(problem: _Problem) -> np.ndarray:
    """DoF moved by at least one marker of nonzero weight."""
    return np.any(problem.mask & (problem.weights[:, None] > 0), axis=0)


def _markers_in_model_frame(markers: MarkerRecording, lab: str) -> np.ndarray:
    if lab not in LAB_FRAMES:
        raise InputError(f"unknown lab frame '{lab}'; use one of {', '.join(LAB_FRAMES)}", field="lab_frame")
    return markers.positions @ LAB_FRAMES[lab].T


def _single_threaded_blas():
    """Limit BLAS to one thread: the IK does many tiny products where threads only add contention."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # not bundled everywhere (Blender); the IK is then just slower on busy machines
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def solve_ik(
    markers: MarkerRecording,
    marker_set: MarkerSet,
    model: KinematicModel | Skeleton | None = None,
    *,
    lab_frame: str = "z_up",
    frames: slice | None = None,
    max_gap_s: float = 0.1,
    allow_missing: bool = False,
    max_iter: int = 15,
    tol: float = 1e-5,
    block: int = 8,
    first_frame_iter: int = 200,
    initial_pose: np.ndarray | None = None,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> IKResult:
    """Per-frame inverse kinematics of ``markers`` on ``model``.

    Args:
        markers: measured trajectories (m), in the lab frame ``lab_frame``
            (``"z_up"``: C3D/Vicon; ``"y_up"``: OpenSim TRC).
        marker_set: markers -> segments with local offsets (m), e.g. from :func:`calibrate`.
        model: a :class:`KinematicModel` (e.g. ``calibrate(...).model``) or a skeleton.
        frames: the frames to solve (default all).
        max_gap_s: gaps up to this length are filled by cubic interpolation, s.
        allow_missing: markers of the set absent from the file are dropped with a warning.
        max_iter, tol: Gauss-Newton iterations per frame and step tolerance (rad / m).
        block: frames solved together (batched) from the same warm start.
        first_frame_iter: iterations for the first frame (from the root pose guess).
        initial_pose: starting coordinates of the first frame (model DoF order).

    Returns an :class:`IKResult`; the trajectory has one row per model DoF
    (radians / metres) and NaN where a long gap leaves a DoF undetermined.
    """
    with _single_threaded_blas():
        return _solve_ik(
            markers,
            marker_set,
            model,
            lab_frame,
            frames,
            max_gap_s,
            allow_missing,
            max_iter,
            tol,
            block,
            first_frame_iter,
            initial_pose,
            progress,
            cancel,
        )


def _solve_ik(
    markers,
    marker_set,
    model,
    lab_frame,
    frames,
    max_gap_s,
    allow_missing,
    max_iter,
    tol,
    block,
    first_frame_iter,
    initial_pose,
    progress,
    cancel,
) -> IKResult:
    if not isinstance(model, KinematicModel):
        model = model_from_skeleton(model)
    model.prepare()
    used_set, pos = marker_set.match(markers, allow_missing=allow_missing)
    pos = _markers_in_model_frame(replace(markers, positions=pos, labels=used_set.names), lab_frame)
    if frames is not None:
        pos = pos[frames]
    n_f = pos.shape[0]
    if n_f == 0:
        raise InputError("no frames to solve", path=markers.source or None)
    pos, notes = _fill_gaps(pos, markers.rate_hz, max_gap_s, used_set.names)
    for note in notes:
        warnings.warn(note, SynergyWarning, stacklevel=2)
    problem = _Problem(model, used_set)
    driven = _driven_dofs(problem)
    undriven = [model.dof_names[d] for d in np.flatnonzero(~driven)]
    if undriven:
        notes.append(f"no marker drives {', '.join(undriven)}: held at 0")
    free = np.flatnonzero(driven)
    q = np.zeros(model.n_dofs) if initial_pose is None else np.asarray(initial_pose, dtype=float).copy()
    values = np.full((model.n_dofs, n_f), np.nan)
    present_all = np.all(np.isfinite(pos), axis=2)
    w_all = np.sqrt(problem.weights)
    sq_err = np.full((n_f, len(problem.body)), np.nan)
    unsolved: dict[str, list[int]] = {}
    prior = 1e-8
    weighted = problem.weights > 0
    solvable = np.flatnonzero((present_all & weighted).sum(1) >= 3)
    for f in np.setdiff1d(np.arange(n_f), solvable):
        for d in free:
            unsolved.setdefault(model.dof_names[d], []).append(int(f))
    started = solvable.size > 0
    q_prev, prev_f, last_f = None, 0, 0
    balls = _ball_joints(model)
    retry_mm, retried, cost_ref = 0.5, 0, 0.0
    k = 0
    while k < solvable.size:
        if cancel is not None:
            cancel.check()
        # the first frame alone, from a root pose guess; then blocks of consecutive frames solved
        # together (batched), each warm-started from the last solved frame plus its velocity
        if k == 0:
            idx = solvable[:1]
        else:
            idx = solvable[k : k + block]
        present = present_all[idx] & weighted
        target = np.where(present[..., None], pos[idx], 0.0)
        w = np.where(present, w_all, 0.0)
        if k == 0:
            if initial_pose is None:
                q = _root_pose_guess(problem, np.where(present[0, :, None], pos[idx[0]], np.nan), q)
            q0 = q[None]
            iters, tol_k, damp = first_frame_iter, tol * 0.1, 1e-2
        else:
            steps = (idx - last_f)[:, None]
            vel = np.zeros_like(q) if q_prev is None else (q - q_prev) / max(last_f - prev_f, 1)
            q0 = np.clip(q[None] + steps * vel[None], model.lower, model.upper)
            q0[:, ~driven] = 0.0
            iters, tol_k, damp = max_iter, tol, 1e-4
        qb, x, jac, cost = _gauss_newton(problem, target, w, q0, free, iters, tol_k, damp, prior)
        # equivalent angles nearest the warm start: no 180 deg flips of the shoulder's Cardan sequence
        qb = _continuous_branch(model, balls, qb, q0 if k > 0 else np.zeros_like(q0))
        if k > 0:
            # a frame fitting much worse than its neighbours left the warm start's basin (fast
            # movement, near-singular shoulder): solve it again from the frame before it, in order
            floor = (retry_mm * 1e-3) ** 2 * np.sum(w * w, axis=1)
            for j in np.flatnonzero(cost > 2.0 * cost_ref + floor):
                if j == 0:
                    start = q0[0]
                else:
                    before = qb[j - 2] if j > 1 else q
                    start = np.clip(2 * qb[j - 1] - before, model.lower, model.upper)
                    start[~driven] = 0.0
                qr, xr, jr, cr = _gauss_newton(
                    problem,
                    target[j : j + 1],
                    w[j : j + 1],
                    start[None],
                    free,
                    4 * max_iter,
                    tol,
                    damp,
                    prior,
                )
                if cr[0] < cost[j]:
                    qb[j] = _continuous_branch(model, balls, qr, start[None])[0]
                    x[j], jac[j], cost[j] = xr[0], jr[0], cr[0]
                retried += 1
        cost_ref = float(np.median(cost))
        values[:, idx] = qb.T
        values[np.ix_(~driven, idx)] = 0.0
        partial = ~present[:, weighted].all(axis=1)
        for j in np.flatnonzero(partial):
            # only DoF that a missing marker would have driven can have been lost to the gap
            lost = problem.mask[weighted & ~present[j]].any(axis=0)
            for d in _unobservable(jac[j], free):
                if not lost[d]:
                    continue
                values[d, idx[j]] = np.nan
                unsolved.setdefault(model.dof_names[d], []).append(int(idx[j]))
        ok = present_all[idx]
        err = np.sum((pos[idx] - x) ** 2, axis=2)
        sq_err[idx] = np.where(ok, err, np.nan)
        if k == 0:
            q_prev, prev_f = None, int(idx[0])
        else:
            q_prev, prev_f = (qb[-2], int(idx[-2])) if idx.size > 1 else (q, last_f)
        q, last_f = qb[-1].copy(), int(idx[-1])
        k += idx.size
        progress(k / solvable.size, "inverse kinematics")
    if not started:
        raise InputError(
            "no frame has 3 or more of the set's markers; check the marker set matches the file",
            path=markers.source or None,
        )
    unsolved_arr = {k: np.array(v, dtype=int) for k, v in unsolved.items()}
    if unsolved_arr:
        worst = sorted(unsolved_arr.items(), key=lambda kv: -len(kv[1]))[:6]
        msg = "; ".join(f"{k}: {len(v)} frame(s)" for k, v in worst)
        note = f"long marker gaps leave DoF unsolved (NaN): {msg}"
        notes.append(note)
        warnings.warn(note, SynergyWarning, stacklevel=2)
    residuals = []
    for m, md in enumerate(used_set.markers):
        e = sq_err[:, m]
        e = e[np.isfinite(e)]
        residuals.append(
            MarkerResidual(
                md.name,
                md.segment,
                float(np.sqrt(e.mean()) * 1000) if e.size else float("nan"),
                float(np.sqrt(e.max()) * 1000) if e.size else float("nan"),
                int(e.size),
            )
        )
    with np.errstate(invalid="ignore"):
        frame_rms = (
            np.sqrt(np.nanmean(sq_err, axis=1)) * 1000 if np.isfinite(sq_err).any() else np.full(n_f, np.nan)
        )
    start = markers.start_time_s + (0 if frames is None else (frames.start or 0)) / markers.rate_hz
    traj = JointTrajectory(
        names=list(model.dof_names),
        rate_hz=markers.rate_hz,
        values=values,
        start_time_s=start,
        source=markers.source,
        notes=list(notes),
    )
    progress(1.0, "inverse kinematics")
    return IKResult(traj, residuals, unsolved_arr, undriven, model, used_set, frame_rms, notes)


def _unobservable(jac: np.ndarray, free: np.ndarray, mu: float = 1e-7) -> list[int]:
    """Free DoF whose estimate is set by the regulariser rather than by the markers."""
    h = jac.T @ jac
    var = np.diag(np.linalg.inv(h + mu * np.eye(h.shape[0])))
    return [int(free[k]) for k in np.flatnonzero(var * mu > 0.1)]


def calibrate(
    markers: MarkerRecording,
    marker_set: MarkerSet,
    model: KinematicModel | Skeleton | None = None,
    *,
    lab_frame: str = "z_up",
    frames: slice | None = None,
    n_frames: int = 20,
    pose: np.ndarray | None = None,
    iterations: int = 3,
    refine_iterations: int = 15,
    offset_stiffness: float = 0.1,
    scale_stiffness: float = 1e-4,
    scale_bounds: tuple[float, float] = (0.7, 1.4),
    allow_missing: bool = False,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> Calibration:
    """Fit segment scale factors and marker offsets on a static trial or a frame range.

    Args:
        markers: the static trial (or the motion trial with ``frames``), m.
        marker_set: template; its offsets are the starting values and the prior.
        model: model or skeleton to scale (not modified; a scaled copy is returned).
        frames: frame range used (default all); ``n_frames`` frames of it with the
            most markers present are taken, evenly spread. A range with movement
            at every joint identifies joint centres and offsets better than a
            static pose when the posture is solved.
        pose: if given, the subject holds this known posture (model DoF order,
            rad / m, root DoF excepted) in the calibration frames, as in
            OpenSim's marker placement; otherwise the posture is solved.
        iterations: alternations of IK and the linear offset / scale fit (the start).
        refine_iterations: then iterations of the joint fit of poses, scales and offsets.
        offset_stiffness: weight of the pull of each offset to the template,
            relative to a marker residual (1: a 1 cm offset change costs as much
            as a 1 cm residual).
        scale_stiffness: weight of the pull of the scale factors towards 1 (m).
        scale_bounds: allowed range of each scale factor.

    Returns a :class:`Calibration` (scaled model, fitted marker set, residual RMS in mm).
    """
    if not isinstance(model, KinematicModel):
        model = model_from_skeleton(model)
    model = model.copy()
    model.prepare()
    used_set, pos = marker_set.match(markers, allow_missing=allow_missing)
    pos = _markers_in_model_frame(replace(markers, positions=pos, labels=used_set.names), lab_frame)
    if frames is not None:
        pos = pos[frames]
    present = np.all(np.isfinite(pos), axis=2)
    if pos.shape[0] == 0:
        raise InputError("the calibration range has no frames", path=markers.source or None)
    counts = present.sum(1)
    good = np.flatnonzero(counts == counts.max())
    pick = good[np.linspace(0, len(good) - 1, min(n_frames, len(good))).round().astype(int)]
    pick = np.unique(pick)
    pos_c = pos[pick]
    template = used_set.offsets().copy()
    offsets = template.copy()
    problem = _Problem(model, used_set)
    driven = _driven_dofs(problem)
    free = np.flatnonzero(driven)
    root_slide = np.flatnonzero((model.dof_body == 0) & ~model.dof_is_rotation)
    qs = np.zeros((len(pick), model.n_dofs))
    if pose is not None:
        qs[:] = np.asarray(pose, dtype=float)
    seeded = np.zeros(len(pick), dtype=bool)
    if pose is None:
        # calibration frames far apart in a moving trial cannot warm-start one another: one fast
        # movement or a near-singular shoulder sends the posture into another minimum, which the
        # scales and offsets then absorb. Their starting postures come from the continuous,
        # warm-started IK of the whole range with the template.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SynergyWarning)
            seed_ik = solve_ik(
                markers,
                used_set,
                model.copy(),
                lab_frame=lab_frame,
                frames=frames,
                allow_missing=allow_missing,
                progress=subrange(progress, 0.0, 0.5),
                cancel=cancel,
            )
        seed_q = seed_ik.trajectory.values[:, pick].T
        seeded = np.all(np.isfinite(seed_q), axis=1)
        qs[seeded] = seed_q[seeded]
        progress = subrange(progress, 0.5, 1.0)
    rms = np.nan
    for it in range(iterations):
        if cancel is not None:
            cancel.check()
        problem.offsets = offsets
        model.prepare()
        q = qs[0].copy()
        for k in range(len(pick)):
            pres = present[pick[k]] & (problem.weights > 0)
            target = np.where(pres[:, None], pos_c[k], 0.0)
            w = np.where(pres, np.sqrt(problem.weights), 0.0)
            if pose is None:
                if it == 0 and k == 0 and not seeded[k]:
                    q = _root_pose_guess(problem, np.where(pres[:, None], pos_c[k], np.nan), q)
                iters = 200 if it == 0 and k == 0 else 40
                start = q if it == 0 and not seeded[k] else qs[k]
                q = _gauss_newton(problem, target[None], w[None], start[None], free, iters, 1e-7, 1e-2, 1e-8)[
                    0
                ][0]
            else:
                # known posture: only the root moves
                root_free = np.flatnonzero(model.dof_body == 0)
                qk = qs[k].copy()
                if it == 0:
                    qk = _root_pose_guess(problem, np.where(pres[:, None], pos_c[k], np.nan), qk)
                q = _gauss_newton(problem, target[None], w[None], qk[None], root_free, 100, 1e-8, 1e-2, 1e-8)[
                    0
                ][0]
            qs[k] = q
        offsets, scales, rms = _fit_offsets_and_scales(
            model,
            problem,
            qs,
            pos_c,
            present[pick],
            template,
            offset_stiffness,
            scale_stiffness,
            scale_bounds,
            root_slide,
        )
        model.scales = scales
        progress((it + 1) / (iterations + 1), "calibration")
    if refine_iterations > 0:
        # alternation converges slowly (the poses absorb length errors): finish with a joint
        # Levenberg-Marquardt on poses, scales and offset corrections together
        moving = free if pose is None else np.flatnonzero(model.dof_body == 0)
        offsets, rms = _joint_refine(
            model,
            problem,
            qs,
            pos_c,
            present[pick],
            template,
            offsets,
            offset_stiffness,
            scale_stiffness,
            scale_bounds,
            moving,
            refine_iterations,
        )
    progress(1.0, "calibration")
    # markers that are only reported (weight 0) take their mean position in their segment
    rot_c, pos_b, *_ = model.forward(qs)
    for m in np.flatnonzero(problem.weights <= 0):
        b = int(problem.body[m])
        ok = present[pick, m]
        if ok.any():
            local = np.einsum("fji,fj->fi", rot_c[ok, b], pos_c[ok, m] - pos_b[ok, b])
            offsets[m] = local.mean(axis=0)
    problem.offsets = offsets
    model.prepare()
    fitted = used_set.with_offsets(offsets)
    scale_map = {b: float(s) for b, s in zip(model.bodies, model.scales)}
    return Calibration(model, fitted, float(rms), scale_map, qs)


def _fit_offsets_and_scales(model, problem, qs, pos, present, template, k_off, k_scale, bounds, root_slide):
    """Linear least squares for scales, marker offsets and root positions, the rotations held.

    With the segment rotations of the calibration poses fixed, a marker is at
    ``p_root + sum_k R_parent(k) s_parent(k) o_k + R_b (s_b d0_m + delta_m)``: linear in
    the scale factors ``s``, the offset corrections ``delta`` (pulled to 0 with weight
    ``k_off``) and the root position of each frame. Scales are pulled to 1 (``k_scale``)
    and bounded. Returns the fitted offsets ``s_b d0_m + delta_m``, the scales and the RMS (mm).
    """
    n_b = len(model.bodies)
    n_m = len(problem.body)
    n_f = qs.shape[0]
    n_u = n_b + 3 * n_m + 3 * n_f
    rows, rhs = [], []
    base_offsets = model.offsets
    rot_all, pos_all, *_ = model.forward(qs)
    for f in range(n_f):
        rot = rot_all[f]
        for m in range(n_m):
            if not present[f, m] or problem.weights[m] <= 0:
                continue
            w = np.sqrt(problem.weights[m])
            a = np.zeros((3, n_u))
            b = int(problem.body[m])
            for k in model.ancestors(b)[:-1]:  # every non-root body on the way adds its scaled offset
                p = int(model.parents[k])
                a[:, p] += rot[p] @ base_offsets[k]
            a[:, b] += rot[b] @ template[m]
            a[:, n_b + 3 * m : n_b + 3 * m + 3] = rot[b]
            a[:, n_b + 3 * n_m + 3 * f : n_b + 3 * n_m + 3 * f + 3] = np.eye(3)
            rows.append(w * a)
            rhs.append(w * pos[f, m])
    prior_rows, prior_rhs = [], []
    off_w = np.sqrt(k_off)
    for m in range(n_m):
        a = np.zeros((3, n_u))
        a[:, n_b + 3 * m : n_b + 3 * m + 3] = off_w * np.eye(3)
        prior_rows.append(a)
        prior_rhs.append(np.zeros(3))
    for b in range(n_b):
        a = np.zeros((1, n_u))
        a[0, b] = np.sqrt(k_scale)
        prior_rows.append(a)
        prior_rhs.append(np.array([a[0, b]]))
    a_mat = np.vstack(rows + prior_rows)
    b_vec = np.concatenate([np.ravel(r) for r in rhs] + [np.ravel(r) for r in prior_rhs])
    from scipy.optimize import lsq_linear

    lb = np.full(n_u, -np.inf)
    ub = np.full(n_u, np.inf)
    lb[:n_b], ub[:n_b] = bounds
    sol = lsq_linear(a_mat, b_vec, bounds=(lb, ub), method="bvls" if n_u < 400 else "trf")
    if not np.all(np.isfinite(sol.x)):
        raise SolverError("the calibration least-squares problem failed; check the static trial's markers")
    x = sol.x
    scales = x[:n_b]
    delta = x[n_b : n_b + 3 * n_m].reshape(n_m, 3)
    offsets = scales[problem.body][:, None] * template + delta
    n_rows = sum(len(r) for r in rhs)
    resid = (a_mat @ x - b_vec)[:n_rows]
    # rows come in threes (x, y, z of one marker): RMS of the marker distance
    rms = float(np.sqrt(np.mean(resid**2) * 3) * 1000) if n_rows else float("nan")
    # store the root positions in the poses so the next IK round starts from them
    for f in range(n_f):
        t = x[n_b + 3 * n_m + 3 * f : n_b + 3 * n_m + 3 * f + 3]
        shift = t - pos_all[f, 0]
        for k in root_slide:
            qs[f, k] += model.dof_axes[k] @ shift
    return offsets, scales, rms


def _joint_refine(
    model, problem, qs, pos, present, template, offsets, k_off, k_scale, bounds, moving, n_iter
):
    """Levenberg-Marquardt on the calibration poses, segment scales and marker offsets at once.

    Unknowns: the ``moving`` DoF of every calibration frame, one scale per segment and
    a correction ``delta`` per marker (offset = scale * template + delta). The
    Jacobian of a marker with respect to the poses is the IK one; with respect to
    the scales and corrections it is the linear map of :func:`_fit_offsets_and_scales`.
    Modifies ``model.scales``, ``qs`` and ``problem.offsets``; returns the offsets and the RMS (mm).
    """
    n_f, n_m, n_b = qs.shape[0], len(problem.body), len(model.bodies)
    n_q = moving.size
    w = np.sqrt(np.where(present, problem.weights[None, :], 0.0))  # (n_f, n_m)
    seg = problem.body
    scales = model.scales.copy()
    delta = offsets - scales[seg][:, None] * template
    # (child, parent) pairs on the way from each marker's segment to the root
    chains = [[(k, int(model.parents[k])) for k in model.ancestors(int(seg[m]))[:-1]] for m in range(n_m)]
    target = np.where(present[..., None], pos, 0.0)

    def evaluate(qs_, scales_, delta_):
        model.scales = scales_
        model.prepare()
        problem.offsets = scales_[seg][:, None] * template + delta_
        x, rot, bpos, axis_w, origin_w = problem.markers(qs_)
        r = (target - x) * w[..., None]
        cost = float(np.sum(r**2) + k_off * np.sum(delta_**2) + k_scale * np.sum((scales_ - 1) ** 2))
        return x, rot, axis_w, origin_w, r, cost

    x, rot, axis_w, origin_w, r, cost = evaluate(qs, scales, delta)
    lam = 1e-3
    n_u = n_f * n_q + n_b + 3 * n_m
    for _ in range(n_iter):
        jq = problem.jacobian(x, axis_w, origin_w)[..., moving] * w[..., None, None]  # (n_f, n_m, 3, n_q)
        # d x_m / d s_p: the rotated unscaled offset of p's child on m's chain, and the template offset
        js = np.zeros((n_f, n_m, n_b, 3))
        for m, links in enumerate(chains):
            for k, p in links:
                js[:, m, p] += rot[:, p] @ model.offsets[k]
        js[:, np.arange(n_m), seg] += np.einsum("fmij,mj->fmi", rot[:, seg], template)
        js = np.swapaxes(js, 2, 3) * w[..., None, None]  # (n_f, n_m, 3, n_b)
        jd = rot[:, seg] * w[..., None, None]  # (n_f, n_m, 3, 3)
        jac = np.zeros((n_f * n_m * 3 + n_b + 3 * n_m, n_u))
        for f in range(n_f):
            rows = slice(f * n_m * 3, (f + 1) * n_m * 3)
            jac[rows, f * n_q : (f + 1) * n_q] = jq[f].reshape(-1, n_q)
            jac[rows, n_f * n_q : n_f * n_q + n_b] = js[f].reshape(-1, n_b)
            block = np.zeros((n_m, 3, n_m, 3))
            block[np.arange(n_m), :, np.arange(n_m), :] = jd[f]
            jac[rows, n_f * n_q + n_b :] = block.reshape(n_m * 3, n_m * 3)
        base = n_f * n_m * 3
        jac[base : base + n_b, n_f * n_q : n_f * n_q + n_b] = np.sqrt(k_scale) * np.eye(n_b)
        jac[base + n_b :, n_f * n_q + n_b :] = np.sqrt(k_off) * np.eye(3 * n_m)
        res = np.concatenate(
            [r.reshape(-1), -np.sqrt(k_scale) * (scales - 1), -np.sqrt(k_off) * delta.reshape(-1)]
        )
        h = jac.T @ jac
        g = jac.T @ res
        while True:
            hd = h + lam * np.diag(np.diag(h) + 1e-9)
            try:
                step = np.linalg.solve(hd, g)
            except np.linalg.LinAlgError:
                step = np.linalg.lstsq(hd, g, rcond=None)[0]
            qs_new = qs.copy()
            # poses are not clipped to the joint limits here: projected steps stall the joint fit,
            # and the calibration poses only serve to place joint centres and markers
            qs_new[:, moving] = qs[:, moving] + step[: n_f * n_q].reshape(n_f, n_q)
            scales_new = np.clip(scales + step[n_f * n_q : n_f * n_q + n_b], *bounds)
            delta_new = delta + step[n_f * n_q + n_b :].reshape(n_m, 3)
            out = evaluate(qs_new, scales_new, delta_new)
            if out[-1] <= cost:
                qs[:], scales, delta = qs_new, scales_new, delta_new
                x, rot, axis_w, origin_w, r, cost_new = out
                gain = cost - cost_new
                cost = cost_new
                lam = max(lam * 0.3, 1e-9)
                break
            lam *= 10.0
            if lam > 1e8:
                gain = 0.0
                break
        if gain <= 1e-9 * cost + 1e-16:
            break
    evaluate(qs, scales, delta)
    ok = w > 0
    d2 = np.sum((target - x) ** 2, axis=2)[ok]
    return problem.offsets.copy(), float(np.sqrt(d2.mean()) * 1000) if d2.size else float("nan")


def fit_markers(
    markers: MarkerRecording,
    marker_set: MarkerSet,
    skeleton: Skeleton | None = None,
    *,
    lab_frame: str | None = None,
    static: MarkerRecording | None = None,
    static_frames: slice | None = None,
    max_gap_s: float = 0.1,
    allow_missing: bool = False,
    offset_stiffness: float = 0.1,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> tuple[IKResult, Calibration]:
    """Calibrate then solve, as the command line does; the trajectory has every skeleton DoF.

    Honours the marker set's ``lab_frame`` and ``[model]`` table (sub-chain
    ``root``/``dofs``, ``calibration_pose = "neutral"``). Calibration uses
    ``static`` (a static trial) or ``static_frames`` of ``markers`` (default:
    frames spread over the whole trial; the first frame for a neutral pose).
    DoF outside a sub-chain are 0 in the returned trajectory. ``offset_stiffness``:
    the pull of the marker offsets to the template (see :func:`calibrate`).
    """

    skeleton = skeleton or build_skeleton()
    lab = lab_frame or marker_set.lab_frame or "z_up"
    model = model_from_skeleton(
        skeleton, root=marker_set.model.get("root"), dofs=marker_set.model.get("dofs")
    )
    pose = np.zeros(model.n_dofs) if marker_set.model.get("calibration_pose") == "neutral" else None
    static_rec = static if static is not None else markers
    frames = static_frames
    if pose is not None and frames is None and static is None:
        frames = slice(0, 1)  # the known posture holds at the start of the trial
    cal = calibrate(
        static_rec,
        marker_set,
        model,
        lab_frame=lab,
        frames=frames,
        pose=pose,
        allow_missing=allow_missing,
        offset_stiffness=offset_stiffness,
        progress=subrange(progress, 0.0, 0.3),
        cancel=cancel,
    )
    res = solve_ik(
        markers,
        cal.marker_set,
        cal.model,
        lab_frame=lab,
        max_gap_s=max_gap_s,
        allow_missing=allow_missing,
        progress=subrange(progress, 0.3, 1.0),
        cancel=cancel,
    )
    traj = res.trajectory
    if traj.names != skeleton.dof_names:
        values = np.zeros((skeleton.n_dofs, traj.n_frames))
        for k, n in enumerate(traj.names):
            if n in skeleton.dof_names:
                values[skeleton.dof_index(n)] = traj.values[k]
        res.trajectory = JointTrajectory(
            skeleton.dof_names, traj.rate_hz, values, traj.start_time_s, traj.source, list(traj.notes)
        )
    return res, cal
