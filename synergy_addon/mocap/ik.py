"""Per-frame inverse kinematics of markers on the skeleton (paper, Appendix A and its ref. [43]).

:func:`solve_ik` is a per-frame damped Gauss-Newton (Levenberg-Marquardt)
weighted least-squares fit of the model markers to the measured ones, with
joint limits (an active set), warm-started from the previous frame, with the
analytic Jacobian of :mod:`synergy_addon.mocap.kinematics`. Each frame keeps
the Cardan branch of its three-rotation joints nearest its warm start (no
180 deg flips near the singular pose), and a frame that fits far worse than
its neighbours (a fast movement took it out of the warm start's basin) is
solved again from the frame before it. Calibration (segment scales and
marker offsets) is :mod:`synergy_addon.mocap.calibration`; its names are
importable from here too.

Gaps: gaps up to ``max_gap_s`` are filled by cubic interpolation (said in a
warning); markers missing in longer gaps drop out of the fit for those
frames, and a DoF that the remaining markers no longer determine is NaN there
(listed in :attr:`IKResult.unsolved`). DoF that no marker drives at all are
held at their neutral value (:attr:`IKResult.undriven`).

Units: metres and radians throughout; residuals are reported in mm.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ..character.skeleton import Skeleton
from ..errors import InputError, SynergyWarning
from ..progress import CancelToken, ProgressCallback, no_progress
from ..recording import JointTrajectory, MarkerRecording
from .joints import ball_joints, continuous_branch, continuous_near_poles, roomiest_branch, singular_joints
from .kinematics import (
    LAB_FRAMES,
    KinematicModel,
    MarkerProblem,
    driven_dofs,
    matched_positions,
    model_from_skeleton,
    root_pose_guess,
)
from .markers import MarkerSet
from .solver import gauss_newton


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
        summary: the fit's diagnostics (:class:`~synergy_addon.mocap.diagnostics.FitSummary`),
            set by :func:`~synergy_addon.mocap.calibration.fit_markers`; None from a bare solve.
    """

    trajectory: JointTrajectory
    residuals: list[MarkerResidual]
    unsolved: dict[str, np.ndarray]
    undriven: list[str]
    model: KinematicModel
    marker_set: MarkerSet
    frame_rms_mm: np.ndarray
    notes: list[str] = field(default_factory=list)
    summary: object | None = None

    def residual_table(self) -> str:
        """The per-marker residual report as text (mm)."""
        lines = [f"{'marker':<20} {'segment':<12} {'RMS mm':>8} {'max mm':>8} {'frames':>7}"]
        for r in self.residuals:
            lines.append(f"{r.marker:<20} {r.segment:<12} {r.rms_mm:8.2f} {r.max_mm:8.2f} {r.n_frames:7d}")
        return "\n".join(lines)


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
    gimbal_free: bool = True,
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
        gimbal_free: move the joints that can reach their singular posture (shoulders,
            pelvis) as ball joints inside the fit (:mod:`synergy_addon.mocap.joints`);
            False steps in their Cardan angles (singular with the arm at the horizontal).

    Returns an :class:`IKResult`; the trajectory has one row per model DoF
    (radians / metres) and NaN where a long gap leaves a DoF undetermined.
    """
    with _single_threaded_blas():
        if not isinstance(model, KinematicModel):
            model = model_from_skeleton(model)
        model.prepare()
        used_set, pos = matched_positions(markers, marker_set, lab_frame, frames, allow_missing)
        if pos.shape[0] == 0:
            raise InputError("no frames to solve", path=markers.source or None)
        pos, notes = _fill_gaps(pos, markers.rate_hz, max_gap_s, used_set.names)
        for note in notes:
            warnings.warn(note, SynergyWarning, stacklevel=2)
        solver = _Solver(model, used_set, pos, max_iter, tol, gimbal_free)
        solver.run(block, first_frame_iter, initial_pose, progress, cancel, markers.source)
        if gimbal_free:
            # the outer angles near the singular posture: continuous across frames, not noise
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # frames with no marker
                residual = np.sqrt(np.nanmean(solver.sq_err, axis=1))
            solver.values = continuous_near_poles(model, solver.balls, solver.values, residual)
        start = markers.start_time_s + (0 if frames is None else (frames.start or 0)) / markers.rate_hz
        progress(1.0, "inverse kinematics")
        return solver.result(markers, start, notes)


# frames of the past a block's warm start is extrapolated from
_HISTORY = 8


def extrapolate(frames: np.ndarray, q: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Coordinates at frames ``at`` from those solved at ``frames`` ``(n,)`` -> ``q`` ``(n, n_dofs)``.

    A straight line through the last two frames, or with four or more a parabola fitted
    (least squares) to them: a smooth movement's warm start within a few tenths of a degree
    of the solution, where two noisy frames give one off by the noise times the distance.
    """
    t = frames - frames[-1]
    if t.size < 2:
        return np.repeat(q[-1:], at.size, axis=0)
    if t.size < 4:
        vel = (q[-1] - q[-2]) / max(t[-1] - t[-2], 1)
        return q[-1] + (at - frames[-1])[:, None] * vel
    coef = np.linalg.lstsq(np.vander(t, 3), q, rcond=None)[0]
    return np.vander(at - frames[-1], 3) @ coef


class _Solver:
    """The state of one IK run: frames solved in order, warm-started, in small batches."""

    def __init__(self, model, used_set, pos, max_iter, tol, gimbal_free) -> None:
        self.model, self.used_set, self.pos = model, used_set, pos
        self.max_iter, self.tol = max_iter, tol
        self.problem = MarkerProblem(model, used_set)
        self.driven = driven_dofs(self.problem)
        self.free = np.flatnonzero(self.driven)
        n_f = pos.shape[0]
        self.values = np.full((model.n_dofs, n_f), np.nan)
        self.present_all = np.all(np.isfinite(pos), axis=2)
        self.weighted = self.problem.weights > 0
        self.w_all = np.sqrt(self.problem.weights)
        self.sq_err = np.full((n_f, len(self.problem.body)), np.nan)
        self.unsolved: dict[str, list[int]] = {}
        self.branches = ball_joints(model)
        # the joints stepped as ball joints: those that can reach the singular posture
        self.balls = singular_joints(model) if gimbal_free else None
        self.prior, self.retry_mm, self.cost_ref = 1e-8, 0.5, 0.0

    def _fit(self, target, w, q0, iters, tol, damp):
        return gauss_newton(self.problem, target, w, q0, self.free, iters, tol, damp, self.prior, self.balls)

    def run(self, block, first_iter, initial_pose, progress, cancel, source) -> None:
        """Solve every frame with 3 or more weighted markers, in order."""
        model = self.model
        solvable = np.flatnonzero((self.present_all & self.weighted).sum(1) >= 3)
        if solvable.size == 0:
            raise InputError(
                "no frame has 3 or more of the set's markers; check the marker set matches the file",
                path=source or None,
            )
        for f in np.setdiff1d(np.arange(self.pos.shape[0]), solvable):
            for d in self.free:
                self.unsolved.setdefault(model.dof_names[d], []).append(int(f))
        q = np.zeros(model.n_dofs) if initial_pose is None else np.asarray(initial_pose, dtype=float).copy()
        hist_f, hist_q, k = np.zeros(0), np.zeros((0, model.n_dofs)), 0
        while k < solvable.size:
            if cancel is not None:
                cancel.check()
            # the first frame alone, from a root pose guess; then blocks of consecutive frames solved
            # together (batched), each warm-started by extrapolating the frames solved before it
            idx = solvable[:1] if k == 0 else solvable[k : k + block]
            if k == 0:
                qb = self._first(idx, q, initial_pose is None, first_iter)
            else:
                q0 = np.clip(extrapolate(hist_f, hist_q, idx), model.lower, model.upper)
                q0[:, ~self.driven] = 0.0
                qb = self._block(idx, q0, hist_q[-1])
            hist_f = np.concatenate([hist_f, idx])[-_HISTORY:]
            hist_q = np.concatenate([hist_q, qb])[-_HISTORY:]
            k += idx.size
            progress(k / solvable.size, "inverse kinematics")

    def _targets(self, idx):
        present = self.present_all[idx] & self.weighted
        return present, np.where(present[..., None], self.pos[idx], 0.0), np.where(present, self.w_all, 0.0)

    def _first(self, idx, q, guess, iters) -> np.ndarray:
        """The first frame, from the root pose guess; each ball joint on its roomiest branch."""
        present, target, w = self._targets(idx)
        if guess:
            q = root_pose_guess(self.problem, np.where(present[0, :, None], self.pos[idx[0]], np.nan), q)
        qb, x, jac, cost = self._fit(target, w, q[None], iters, self.tol * 0.1, 1e-2)
        qb = continuous_branch(self.model, self.branches, qb, np.zeros_like(qb))
        qb = roomiest_branch(self.model, self.branches, qb)
        self._record(idx, qb, x, jac, cost, present)
        return qb

    def _block(self, idx, q0, q_last) -> np.ndarray:
        """A block of frames from their warm starts; frames that fit far worse are solved again."""
        present, target, w = self._targets(idx)
        qb, x, jac, cost = self._fit(target, w, q0, self.max_iter, self.tol, 1e-4)
        # equivalent angles nearest the warm start: no 180 deg flips of the shoulder's Cardan sequence
        qb = continuous_branch(self.model, self.branches, qb, q0)
        # a frame fitting much worse than its neighbours left the warm start's basin (fast
        # movement, near-singular shoulder): solve it again from the frame before it, in order
        floor = (self.retry_mm * 1e-3) ** 2 * np.sum(w * w, axis=1)
        for j in np.flatnonzero(cost > 2.0 * self.cost_ref + floor):
            if j == 0:
                start = q0[0]
            else:
                before = qb[j - 2] if j > 1 else q_last
                start = np.clip(2 * qb[j - 1] - before, self.model.lower, self.model.upper)
                start[~self.driven] = 0.0
            sl = slice(j, j + 1)
            qr, xr, jr, cr = self._fit(target[sl], w[sl], start[None], 4 * self.max_iter, self.tol, 1e-4)
            if cr[0] < cost[j]:
                qb[j] = continuous_branch(self.model, self.branches, qr, start[None])[0]
                x[j], jac[j], cost[j] = xr[0], jr[0], cr[0]
        self.cost_ref = float(np.median(cost))
        self._record(idx, qb, x, jac, cost, present)
        return qb

    def _record(self, idx, qb, x, jac, cost, present) -> None:
        """Store a block's coordinates and residuals; DoF a gap leaves undetermined are NaN."""
        model, weighted = self.model, self.weighted
        self.values[:, idx] = qb.T
        self.values[np.ix_(~self.driven, idx)] = 0.0
        for j in np.flatnonzero(~present[:, weighted].all(axis=1)):
            # only DoF that a missing marker would have driven can have been lost to the gap
            lost = self.problem.mask[weighted & ~present[j]].any(axis=0)
            for d in _unobservable(jac[j], self.free):
                if lost[d]:
                    self.values[d, idx[j]] = np.nan
                    self.unsolved.setdefault(model.dof_names[d], []).append(int(idx[j]))
        err = np.sum((self.pos[idx] - x) ** 2, axis=2)
        self.sq_err[idx] = np.where(self.present_all[idx], err, np.nan)

    def result(self, markers: MarkerRecording, start: float, notes: list[str]) -> IKResult:
        """The :class:`IKResult`: trajectory, per-marker residuals, unsolved and undriven DoF."""
        model = self.model
        undriven = [model.dof_names[d] for d in np.flatnonzero(~self.driven)]
        if undriven:
            notes.append(f"no marker drives {', '.join(undriven)}: held at 0")
        unsolved = {k: np.array(v, dtype=int) for k, v in self.unsolved.items()}
        if unsolved:
            worst = sorted(unsolved.items(), key=lambda kv: -len(kv[1]))[:6]
            note = "long marker gaps leave DoF unsolved (NaN): " + "; ".join(
                f"{k}: {len(v)} frame(s)" for k, v in worst
            )
            notes.append(note)
            warnings.warn(note, SynergyWarning, stacklevel=3)
        residuals = []
        for m, md in enumerate(self.used_set.markers):
            e = self.sq_err[:, m][np.isfinite(self.sq_err[:, m])]
            rms, top = (np.sqrt(e.mean()) * 1000, np.sqrt(e.max()) * 1000) if e.size else (np.nan, np.nan)
            residuals.append(MarkerResidual(md.name, md.segment, float(rms), float(top), int(e.size)))
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # frames with no marker at all
            frame_rms = np.sqrt(np.nanmean(self.sq_err, axis=1)) * 1000
        traj = JointTrajectory(
            list(model.dof_names), markers.rate_hz, self.values, start, markers.source, list(notes)
        )
        return IKResult(traj, residuals, unsolved, undriven, model, self.used_set, frame_rms, notes)


def _unobservable(jac: np.ndarray, free: np.ndarray, mu: float = 1e-7) -> list[int]:
    """Free DoF whose estimate is set by the regulariser rather than by the markers."""
    h = jac.T @ jac
    var = np.diag(np.linalg.inv(h + mu * np.eye(h.shape[0])))
    return [int(free[k]) for k in np.flatnonzero(var * mu > 0.1)]


# calibration lives in its own module; these names stay importable from here
from .calibration import Calibration, calibrate, fit_markers  # noqa: E402

__all__ = [
    "LAB_FRAMES",
    "Calibration",
    "IKResult",
    "KinematicModel",
    "MarkerResidual",
    "calibrate",
    "fit_markers",
    "model_from_skeleton",
    "solve_ik",
]
