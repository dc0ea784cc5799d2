"""Marker-based calibration of segment scales and marker offsets (paper, Appendix A and its ref. [43]).

The paper estimated the joint coordinates from Vicon markers "with an inverse
kinematics method allowing the segment lengths and marker positions to be
calibrated" (Muller et al., ISBS 2015). :func:`calibrate` alternates two steps
on a static trial or a frame range: (1) inverse kinematics of the calibration
frames with the current model; (2) with the segment rotations of (1) held,
every marker position is *linear* in the segment scale factors, the local
marker offsets and the root translation, so one regularised linear
least-squares problem gives all of them (offsets pulled towards the template,
scales towards 1); a joint Levenberg-Marquardt on poses, scales and offsets
together then finishes the fit, which the alternation alone approaches slowly.
Its calibration frames are seeded with the continuous IK of the whole range,
so wrong postures are not absorbed by wrong scales and offsets.
:func:`fit_markers` is calibration then IK, as the command line runs it.

Units: metres and radians; residuals in mm.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..character.skeleton import MUSCLE_DOFS, Skeleton, build_skeleton
from ..errors import InputError, SolverError, SynergyWarning
from ..logs import get_logger
from ..progress import CancelToken, ProgressCallback, no_progress, subrange
from ..recording import JointTrajectory, MarkerRecording
from .diagnostics import check_observed, log_fit, summarise_fit
from .kinematics import (
    KinematicModel,
    MarkerProblem,
    driven_dofs,
    matched_positions,
    model_from_skeleton,
    root_pose_guess,
)
from .markers import MarkerSet, observed_dofs
from .pelvis import hip_centre_rule
from .refine import joint_refine
from .solver import gauss_newton

if TYPE_CHECKING:
    from .ik import IKResult

log = get_logger(__name__)


def _calibration_frames(present: np.ndarray, n_frames: int) -> np.ndarray:
    """Up to ``n_frames`` frames, evenly spread, among those with the most markers present."""
    counts = present.sum(1)
    good = np.flatnonzero(counts == counts.max())
    return np.unique(good[np.linspace(0, len(good) - 1, min(n_frames, len(good))).round().astype(int)])


def _seed_poses(qs, pick, markers, used_set, model, lab_frame, frames, allow_missing, progress, cancel):
    """Start the calibration postures from the continuous IK of the range; returns which were seeded.

    Calibration frames far apart in a moving trial cannot warm-start one another: one fast
    movement or a near-singular shoulder sends the posture into another minimum, which the
    scales and offsets then absorb. The continuous, warm-started IK with the template does not.
    """
    from .ik import solve_ik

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
    return seeded


def _solve_poses(problem, qs, pos_c, present, free, seeded, known_pose: bool, first: bool) -> None:
    """One IK round over the calibration frames with the current model (``qs`` updated in place).

    With a ``known_pose`` only the root moves; otherwise every driven DoF, each frame
    warm-started from the previous one unless it was seeded.
    """
    model = problem.model
    root_free = np.flatnonzero(model.dof_body == 0)
    q = qs[0].copy()
    for k in range(len(qs)):
        pres = present[k] & (problem.weights > 0)
        target = np.where(pres[:, None], pos_c[k], 0.0)
        w = np.where(pres, np.sqrt(problem.weights), 0.0)
        measured = np.where(pres[:, None], pos_c[k], np.nan)
        if known_pose:
            qk = root_pose_guess(problem, measured, qs[k].copy()) if first else qs[k].copy()
            q = gauss_newton(problem, target[None], w[None], qk[None], root_free, 100, 1e-8, 1e-2, 1e-8)[0][0]
        else:
            if first and k == 0 and not seeded[k]:
                q = root_pose_guess(problem, measured, q)
            start = q if first and not seeded[k] else qs[k]
            iters = 200 if first and k == 0 else 40
            q = gauss_newton(problem, target[None], w[None], start[None], free, iters, 1e-7, 1e-2, 1e-8)[0][0]
        qs[k] = q


@dataclass
class Calibration:
    """Result of :func:`calibrate`: the scaled model, the fitted marker set and the fit quality (mm)."""

    model: KinematicModel
    marker_set: MarkerSet
    rms_mm: float
    scales: dict[str, float]
    poses: np.ndarray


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
    hip_joint_centre: str | None = None,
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
            most markers present are taken, evenly spread (movement at every joint
            places joint centres and offsets better than a static pose).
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
        hip_joint_centre: ``"davis"``: Plug-in Gait's pelvis and hip joint centres
            (:mod:`synergy_addon.mocap.pelvis`), held; default: the marker set's
            ``[model] hip_joint_centre``, else the template's (fitted like the rest).

    Returns a :class:`Calibration` (scaled model, fitted marker set, residual RMS in mm).
    """
    model = _working_copy(model)
    used_set, pos = matched_positions(markers, marker_set, lab_frame, frames, allow_missing)
    present = np.all(np.isfinite(pos), axis=2)
    if pos.shape[0] == 0:
        raise InputError("the calibration range has no frames", path=markers.source or None)
    pick = _calibration_frames(present, n_frames)
    _log_frames(pick, present, pose is not None)
    pos_c = pos[pick]
    used_set, k_off, bounds = hip_centre_rule(
        model, used_set, pos, hip_joint_centre, offset_stiffness, scale_bounds, markers.source
    )
    template = used_set.offsets().copy()
    problem = MarkerProblem(model, used_set)
    free = np.flatnonzero(driven_dofs(problem))
    qs, seeded = _start_poses(
        pose, pick, markers, used_set, model, lab_frame, frames, allow_missing, progress, cancel
    )
    if pose is None:
        progress = subrange(progress, 0.5, 1.0)  # the first half went to the continuous IK
    stiffness = (k_off, scale_stiffness, bounds)
    data = (qs, pos_c, present[pick], template)
    offsets, rms = _alternate(
        problem, data, free, seeded, pose is not None, stiffness, iterations, progress, cancel
    )
    if refine_iterations > 0:
        # alternation converges slowly (the poses absorb length errors): finish with a joint
        # Levenberg-Marquardt on poses, scales and offset corrections together
        moving = free if pose is None else np.flatnonzero(model.dof_body == 0)
        offsets, rms = joint_refine(
            model, problem, qs, pos_c, present[pick], template, offsets, stiffness, moving, refine_iterations
        )
    progress(1.0, "calibration")
    offsets = _reported_offsets(model, problem, qs, pos_c, present[pick], offsets)
    return _calibration(problem, used_set, offsets, rms, qs)


def _working_copy(model: KinematicModel | Skeleton | None) -> KinematicModel:
    """A prepared copy of ``model`` (a skeleton, or the default one, made a model first) to scale."""
    if not isinstance(model, KinematicModel):
        model = model_from_skeleton(model)
    model = model.copy()
    model.prepare()
    return model


def _start_poses(pose, pick, markers, used_set, model, lab_frame, frames, allow_missing, progress, cancel):
    """The starting postures of the calibration frames and which of them the continuous IK seeded.

    A known ``pose`` is held in every frame (none seeded); otherwise :func:`_seed_poses`.
    """
    qs = np.zeros((len(pick), model.n_dofs))
    if pose is not None:
        qs[:] = np.asarray(pose, dtype=float)
        return qs, np.zeros(len(pick), dtype=bool)
    seeded = _seed_poses(
        qs, pick, markers, used_set, model, lab_frame, frames, allow_missing, progress, cancel
    )
    return qs, seeded


def _calibration(problem, used_set, offsets, rms, qs) -> Calibration:
    """The :class:`Calibration` of the fitted ``offsets``, the model's scales as they are."""
    model = problem.model
    problem.offsets = offsets
    model.prepare()
    scale_map = {b: float(s) for b, s in zip(model.bodies, model.scales)}
    log.info(
        "calibration: marker RMS %.1f mm, segment scales %.3f to %.3f",
        rms,
        min(scale_map.values()),
        max(scale_map.values()),
    )
    return Calibration(model, used_set.with_offsets(offsets), float(rms), scale_map, qs)


def _log_frames(pick: np.ndarray, present: np.ndarray, known_pose: bool) -> None:
    """The calibration frames: how many of the range, the posture, the markers present."""
    log.info(
        "calibration: %d frame(s) of %d, %s, with up to %d of %d markers present",
        len(pick),
        present.shape[0],
        "the known posture held" if known_pose else "the posture solved",
        int(present[pick].sum(axis=1).max(initial=0)),
        present.shape[1],
    )
    log.debug("calibration frames (of the range): %s", pick.tolist())


def _alternate(problem, data, free, seeded, known_pose, stiffness, iterations, progress, cancel):
    """Rounds of IK of the calibration frames then the linear fit of scales and offsets.

    ``data``: (poses, positions, presence, template offsets); the poses are updated in
    place and ``model.scales`` set. Returns the offsets and the RMS (mm).
    """
    model = problem.model
    qs, pos, present, template = data
    root_slide = np.flatnonzero((model.dof_body == 0) & ~model.dof_is_rotation)
    offsets, rms = template.copy(), np.nan
    for it in range(iterations):
        if cancel is not None:
            cancel.check()
        problem.offsets = offsets
        model.prepare()
        _solve_poses(problem, qs, pos, present, free, seeded, known_pose, first=it == 0)
        offsets, model.scales, rms = _fit_offsets_and_scales(
            model, problem, qs, pos, present, template, *stiffness, root_slide
        )
        log.debug("calibration round %d/%d: marker RMS %.2f mm", it + 1, iterations, rms)
        progress((it + 1) / (iterations + 1), "calibration")
    return offsets, rms


def _reported_offsets(model, problem, qs, pos, present, offsets) -> np.ndarray:
    """``offsets`` with each marker of weight 0 (reported, not fitted) at its mean place in its segment."""
    offsets = offsets.copy()
    rot, origin, *_ = model.forward(qs)
    for m in np.flatnonzero(problem.weights <= 0):
        b = int(problem.body[m])
        ok = present[:, m]
        if ok.any():
            offsets[m] = np.einsum("fji,fj->fi", rot[ok, b], pos[ok, m] - origin[ok, b]).mean(axis=0)
    return offsets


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
    for m in range(n_m):
        a = np.zeros((3, n_u))
        a[:, n_b + 3 * m : n_b + 3 * m + 3] = np.sqrt(k_off[m]) * np.eye(3)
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


def _check_observed(markers, marker_set, skeleton, model, required, allow_missing):
    """The matched set and the required DoF its markers leave unobserved (raises unless allowed)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)  # calibrate() matches again and warns
        used, _ = marker_set.match(markers, allow_missing=allow_missing)
    observed = observed_dofs([m.segment for m in used.markers if m.weight > 0], skeleton, model.dof_names)
    unobserved = check_observed(
        observed,
        model.dof_names,
        required=required,
        allow_missing=allow_missing,
        path=markers.source or None,
        what=f"no marker of set '{marker_set.name}' found in the file observes",
    )
    return used, unobserved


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
    hip_joint_centre: str | None = None,
    required_dofs: tuple[str, ...] = MUSCLE_DOFS,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> tuple[IKResult, Calibration]:
    """Calibrate then solve, as the command line does; the trajectory has every skeleton DoF.

    Honours the marker set's ``lab_frame`` and ``[model]`` table (sub-chain
    ``root``/``dofs``, ``calibration_pose = "neutral"``). Calibration uses
    ``static`` (a static trial) or ``static_frames`` of ``markers`` (default:
    frames spread over the whole trial; the first frame for a neutral pose).
    DoF outside a sub-chain are 0 in the returned trajectory. ``offset_stiffness``:
    the pull of the marker offsets to the template, ``hip_joint_centre`` ("davis" or
    "template", default the marker set's): the rule placing the hip centres (see :func:`calibrate`).
    ``required_dofs`` (default the muscle-driven ones) must be observed by a
    marker: else :class:`InputError`, or with ``allow_missing`` a warning. The
    fit's diagnostics are in ``IKResult.summary`` (:class:`FitSummary`).
    """

    skeleton = skeleton or build_skeleton()
    lab = lab_frame or marker_set.lab_frame or "z_up"
    model = model_from_skeleton(
        skeleton, root=marker_set.model.get("root"), dofs=marker_set.model.get("dofs")
    )
    used, unobserved = _check_observed(markers, marker_set, skeleton, model, required_dofs, allow_missing)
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
        hip_joint_centre=hip_joint_centre,
        progress=subrange(progress, 0.0, 0.3),
        cancel=cancel,
    )
    from .ik import solve_ik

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
    res.notes = list(dict.fromkeys(used.notes + res.notes))
    res.summary = summarise_fit(res, cal, source=markers.source, unobserved=unobserved)
    log_fit(res)
    return res, cal
