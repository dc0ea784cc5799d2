"""The kinematic model of the marker fit: forward kinematics, marker Jacobians, the per-frame solver.

:class:`KinematicModel` is the skeleton of :mod:`synergy_addon.character.skeleton`
(or a sub-chain of it) as flat arrays; :meth:`KinematicModel.forward` is the
numpy forward kinematics (the same composition as
:func:`synergy_addon.character.skeleton.segment_poses`), vectorised over frames.
:class:`MarkerProblem` attaches markers to it and gives their positions and
analytic Jacobian; :func:`synergy_addon.mocap.solver.gauss_newton` is the
projected, batched Levenberg-Marquardt used by the IK and the calibration.

Units: metres and radians.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..character.skeleton import Skeleton, build_skeleton
from ..errors import InputError
from ..recording import MarkerRecording
from .markers import MarkerSet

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
        # (DoF, body, axis as a column) of the DoF in each slot of their joint (translations: slot 0)
        self._axis_slots = []
        for k in range(3):
            d = np.flatnonzero(self._dof_slot == k)
            self._axis_slots.append((d, self.dof_body[d], self.dof_axes[d][:, None, :, None]))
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
            pos[lv] = pos[par] + (pr @ trans[lv][..., None])[..., 0]
        # world axis of each DoF: the parent's rotation times the rotations before it in its joint;
        # the last rotation of a joint leaves its own axis unchanged, so its world axis is the body's
        axis_w = np.empty((n_d, n_f, 3))
        (d0, b0, a0), (d1, b1, a1), (d2, b2, a2) = self._axis_slots
        axis_w[d0] = (parent_rot[b0] @ a0)[..., 0]
        axis_w[d1] = (parent_rot[b1] @ (pre1[b1] @ a1))[..., 0]
        axis_w[d2] = (rot[b2] @ a2)[..., 0]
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


class MarkerProblem:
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

    def markers(self, q: np.ndarray):
        """Model marker positions (m) and the FK products, for ``q`` of shape ``(n_dofs,)`` or ``(B, n_dofs)``."""
        rot, pos, axis_w, origin_w = self.model.forward(q)
        x = pos[..., self.body, :] + (rot[..., self.body, :, :] @ self.offsets[:, :, None])[..., 0]
        return x, rot, pos, axis_w, origin_w

    def jacobian(self, x: np.ndarray, axis_w: np.ndarray, origin_w: np.ndarray) -> np.ndarray:
        """d(marker positions)/dq, shape ``(..., n_markers, 3, n_dofs)``."""
        jt = self.jacobian_t(x, axis_w, origin_w, np.arange(self.model.n_dofs))
        return np.moveaxis(jt, -3, -1).swapaxes(-3, -2)

    def jacobian_t(
        self, x: np.ndarray, axis_w: np.ndarray, origin_w: np.ndarray, free: np.ndarray
    ) -> np.ndarray:
        """The Jacobian of the markers transposed, ``free`` DoF only: ``(..., n_free, 3, n_markers)``.

        The column of a rotation DoF is ``a x (x_m - o) = [a]x x_m - a x o``: one batched
        matrix product of the axes' cross-product matrices with the marker positions.
        That of a translation DoF is its axis, for the markers it moves.
        """
        a, o = axis_w[..., free, :], origin_w[..., free, :]
        sk = np.zeros(a.shape + (3,))
        sk[..., 0, 1], sk[..., 0, 2], sk[..., 1, 2] = -a[..., 2], a[..., 1], -a[..., 0]
        sk -= np.swapaxes(sk, -1, -2)
        n_f = free.size
        out = (sk.reshape(a.shape[:-2] + (3 * n_f, 3)) @ np.swapaxes(x, -1, -2)).reshape(
            a.shape[:-2] + (n_f, 3, x.shape[-2])
        )
        out -= np.cross(a, o)[..., None]
        out *= self.rot_mask.T[free][:, None, :]
        slides = np.flatnonzero(~self.model.dof_is_rotation[free])
        if slides.size:
            out[..., slides, :, :] = a[..., slides, :, None] * self.slide_mask.T[free[slides]][:, None, :]
        return out


def root_pose_guess(problem: MarkerProblem, target: np.ndarray, q: np.ndarray) -> np.ndarray:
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


def driven_dofs(problem: MarkerProblem) -> np.ndarray:
    """DoF moved by at least one marker of nonzero weight."""
    return np.any(problem.mask & (problem.weights[:, None] > 0), axis=0)


def matched_positions(
    markers: MarkerRecording, marker_set: MarkerSet, lab_frame: str, frames, allow_missing: bool
):
    """The set's markers found in ``markers`` and their positions in the model frame (m), ``frames`` only."""
    used, pos = marker_set.match(markers, allow_missing=allow_missing)
    pos = markers_in_model_frame(replace(markers, positions=pos, labels=used.names), lab_frame)
    return used, pos if frames is None else pos[frames]


def markers_in_model_frame(markers: MarkerRecording, lab: str) -> np.ndarray:
    if lab not in LAB_FRAMES:
        raise InputError(f"unknown lab frame '{lab}'; use one of {', '.join(LAB_FRAMES)}", field="lab_frame")
    return markers.positions @ LAB_FRAMES[lab].T
