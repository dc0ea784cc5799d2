"""From BVH bone rotations to the model's degrees of freedom (docs/motion.md has the figures).

The anatomical decomposition follows the ISB recommendations (Wu et al.
2005) with the sequences adapted to the skeleton's DoF axes (as OpenSim
full-body models do):

* every segment gets an anatomical frame: X anterior, Y to the subject's
  left, Z superior (along the long axis), parallel to the body frame in the
  anatomical posture (standing, arms hanging, palms forward);
* the joint rotation is the rotation of the child frame in the parent frame,
  ``R = F_p^T G_p^T G_c F_c`` (``G``: world rotation of a bone, ``F``: the
  anatomical frame of its segment in the BVH rest pose);
* it is split into the joint's DoF by a Cardan sequence of the DoF axes:
  shoulder and hip flexion (about -Y, i.e. the right-pointing axis), then
  adduction (about X), then axial rotation (about Z), each axis mirrored on
  the left side so the same sign means the same anatomical movement; elbow
  flexion, then the carrying angle (dropped), then pronation about the
  forearm axis (ISB elbow: flexion / carrying angle / pronation); wrist
  flexion, then deviation (the axial remainder dropped); trunk extension,
  bending, rotation; knee and ankle take the first angle of the same sequence.

Signs (positive): shoulder and hip flexion, adduction, internal rotation;
elbow flexion; pronation; wrist flexion (palm-ward), ulnar deviation; lumbar
extension; knee flexion; ankle dorsiflexion. These are the signs of the
skeleton's axes (see :mod:`synergy_addon.character.skeleton`).

The BVH rest pose need not be the anatomical one: a T-pose or A-pose rest is
handled by taking each segment's rest frame as the anatomical frame swung
(minimal rotation, no twist) onto the bone's rest direction, so a rest pose
reads as arms abducted by the rest angle.
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..character.skeleton import Skeleton, build_skeleton
from ..errors import InputError, SynergyWarning
from ..io.bvh import BVHFile, guess_bone_mapping, matrix_to_euler
from ..progress import CancelToken, ProgressCallback, no_progress
from ..recording import JointTrajectory, MarkerRecording
from .markers import MarkerSet, available_marker_sets, load_marker_set

# Joint groups: (child model segment whose BVH bone is read, parent model segment, DoF-carrying
# model segments, Cardan order of the skeleton axes, the DoF position of each angle in it).
# The order is written with the axis letters of the model frame; signs come from the skeleton.
JOINT_GROUPS: tuple[tuple[str, str, tuple[str, ...], str, tuple[int, ...]], ...] = (
    ("torso", "pelvis", ("torso",), "YXZ", (0, 1, 2)),
    ("humerus_{s}", "torso", ("humerus_{s}",), "YXZ", (0, 1, 2)),
    ("radius_{s}", "humerus_{s}", ("ulna_{s}", "radius_{s}"), "YXZ", (0, 2)),
    ("hand_{s}", "radius_{s}", ("hand_{s}",), "YXZ", (0, 1)),
    ("femur_{s}", "pelvis", ("femur_{s}",), "YXZ", (0, 1, 2)),
    ("tibia_{s}", "femur_{s}", ("tibia_{s}",), "YXZ", (0,)),
    ("calcn_{s}", "tibia_{s}", ("calcn_{s}",), "YXZ", (0,)),
)


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else v


def _swing(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The minimal rotation taking unit vector ``u`` onto unit vector ``v``."""
    axis = np.cross(u, v)
    s, c = np.linalg.norm(axis), float(np.dot(u, v))
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        perp = _unit(np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0]))
        return 2.0 * np.outer(perp, perp) - np.eye(3)
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def body_axes(bvh: BVHFile, mapping: dict[str, str]) -> np.ndarray:
    """The model axes (forward, left, up) in BVH world coordinates, as columns, from the rest pose."""
    rest = bvh.rest_positions()

    def at(seg: str) -> np.ndarray | None:
        return rest[bvh.index(mapping[seg])] if seg in mapping else None

    up = None
    for top in ("head", "torso"):
        if at(top) is not None and at("pelvis") is not None and np.linalg.norm(at(top) - at("pelvis")) > 1e-9:
            up = _unit(at(top) - at("pelvis"))
            break
    left = None
    for a, b in (("humerus_l", "humerus_r"), ("femur_l", "femur_r"), ("clavicle_l", "clavicle_r")):
        if at(a) is not None and at(b) is not None and np.linalg.norm(at(a) - at(b)) > 1e-9:
            left = _unit(at(a) - at(b))
            break
    if up is None or left is None:
        raise InputError(
            "cannot tell up and left in the BVH rest pose: map pelvis and torso (or head) and a left/right "
            "pair of arms or legs",
            path=bvh.source or None,
        )
    left = _unit(left - np.dot(left, up) * up)
    forward = np.cross(left, up)
    return np.column_stack([forward, left, up])


def _rest_frames(
    bvh: BVHFile, mapping: dict[str, str], skeleton: Skeleton, axes: np.ndarray
) -> dict[str, np.ndarray]:
    """Anatomical frame of every mapped segment in the BVH rest pose (columns in BVH coordinates)."""
    rest = bvh.rest_positions()
    frames = {}
    # the bone whose rest direction gives the long axis of each segment
    distal = {"humerus": "radius", "radius": "hand", "femur": "tibia", "tibia": "calcn", "calcn": "toes"}
    for seg, bone in mapping.items():
        if seg in ("pelvis", "torso", "head") or seg.startswith("clavicle"):
            frames[seg] = axes
            continue
        base, side = seg.rsplit("_", 1)
        k = bvh.index(bone)
        tip = None
        child_seg = f"{distal.get(base, '')}_{side}"
        if child_seg in mapping:
            tip = rest[bvh.index(mapping[child_seg])]
        else:
            kids = bvh.children(k)
            if kids:
                tip = rest[kids].mean(axis=0)
            elif bvh.joints[k].end_site is not None:
                tip = rest[k] + bvh.joints[k].end_site
        model_dir = _unit(
            np.asarray(skeleton.segment(seg).tip if seg in skeleton.segment_names else (0, 0, -1.0))
        )
        if tip is None or np.linalg.norm(tip - rest[k]) < 1e-9:
            frames[seg] = axes
            continue
        u = axes @ model_dir
        v = _unit(tip - rest[k])
        frames[seg] = _swing(u, v) @ axes
    return frames


def bvh_to_trajectory(
    bvh: BVHFile, mapping: dict[str, str] | None = None, skeleton: Skeleton | None = None
) -> JointTrajectory:
    """Joint coordinates of the model (rad / m) from a BVH file.

    Args:
        bvh: the file, from :func:`synergy_addon.io.bvh.read_bvh`.
        mapping: model segment -> bone name (default :func:`guess_bone_mapping`).
        skeleton: the model skeleton (default :func:`build_skeleton`).

    Returns a :class:`JointTrajectory` with one row per skeleton DoF; DoF
    whose bones are not mapped are 0 and listed in ``notes`` (and warned).
    """
    skeleton = skeleton or build_skeleton()
    if mapping is None:
        mapping = guess_bone_mapping(bvh)
    else:
        for seg, bone in mapping.items():
            bvh.index(bone)
            if seg not in skeleton.segment_names:
                skeleton.segment(seg)
    axes = body_axes(bvh, mapping)
    frames = _rest_frames(bvh, mapping, skeleton, axes)
    rot, pos = bvh.global_transforms()
    n_f = bvh.n_frames
    values = np.zeros((skeleton.n_dofs, n_f))
    done: set[str] = set()

    def seg_world(seg: str) -> np.ndarray:
        return rot[:, bvh.index(mapping[seg])] @ frames[seg]

    if "pelvis" in mapping:
        w = np.einsum("ji,fjk->fik", axes, seg_world("pelvis"))  # in model world coordinates
        _assign(values, skeleton, ("pelvis",), "YXZ", (0, 1, 2), w, done)
        root = np.einsum("ji,fj->fi", axes, pos[:, bvh.index(mapping["pelvis"])]) * bvh.length_unit_m
        for d in skeleton.segment("pelvis").dofs:
            dof = skeleton.dof(d)
            if dof.type == "translation":
                values[skeleton.dof_index(d)] = root @ np.asarray(dof.axis)
                done.add(d)
    for child, parent, carriers, order, slots in JOINT_GROUPS:
        for side in ("r", "l") if "{s}" in child else ("",):
            c, p = child.format(s=side), parent.format(s=side)
            segs = tuple(x.format(s=side) for x in carriers)
            if c not in mapping or p not in mapping:
                continue
            rel = np.swapaxes(seg_world(p), 1, 2) @ seg_world(c)
            _assign(values, skeleton, segs, order, slots, rel, done)
    missing = [d for d in skeleton.dof_names if d not in done]
    notes = []
    if missing:
        notes.append(f"no bone mapped for {', '.join(missing)}: left at 0")
        warnings.warn(f"{bvh.source}: {notes[-1]}", SynergyWarning, stacklevel=2)
    return JointTrajectory(
        names=skeleton.dof_names, rate_hz=bvh.rate_hz, values=values, source=bvh.source, notes=notes
    )


def _assign(values, skeleton, segs, order, slots, rel, done) -> None:
    """Split relative rotations ``rel`` (n_frames, 3, 3) into the rotational DoF of ``segs``."""
    dofs = [skeleton.dof(d) for s in segs for d in skeleton.segment(s).dofs]
    dofs = [d for d in dofs if d.type == "rotation"]
    if len(dofs) != len(slots):
        raise InputError(f"the skeleton's joint of {', '.join(segs)} does not match the decomposition table")
    angles = matrix_to_euler(rel, order)
    for dof, slot in zip(dofs, slots):
        axis = np.asarray(dof.axis)
        k = int(np.abs(axis).argmax())
        if "XYZ"[k] != order[slot]:
            raise InputError(
                f"DoF '{dof.name}' turns about {axis}, not the {order[slot]} axis of the sequence"
            )
        values[skeleton.dof_index(dof.name)] = angles[:, slot] * np.sign(axis[k])
        done.add(dof.name)


@dataclass
class MotionReport:
    """What :func:`read_motion_any` did, besides the trajectory.

    Attributes:
        kind: ``"bvh"``, ``"markers"`` or ``"coordinates"`` (.mot/.sto/.csv of joint angles).
        summary: one paragraph for a terminal (the marker residual table included).
        ik, calibration: the marker fit (:class:`synergy_addon.mocap.ik.IKResult`,
            :class:`synergy_addon.mocap.ik.Calibration`); None for other inputs.
        marker_set: the template used (marker input); lab_frame: the lab frame used.
        notes: sentences on what was guessed, dropped, filled or left unsolved.
    """

    kind: str
    summary: str
    ik: object | None = None
    calibration: object | None = None
    marker_set: object | None = None
    lab_frame: str | None = None
    notes: list[str] = field(default_factory=list)


def read_motion_any(
    path: str | os.PathLike,
    *,
    marker_set: str | os.PathLike | MarkerSet | None = None,
    static: str | os.PathLike | slice | MarkerRecording | None = None,
    skeleton: Skeleton | None = None,
    mapping: dict[str, str] | str | os.PathLike | None = None,
    lab_frame: str | None = None,
    max_gap_s: float = 0.1,
    allow_missing: bool = False,
    offset_stiffness: float = 0.1,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> tuple[JointTrajectory, MotionReport]:
    """The model's joint coordinates (rad / m, one row per skeleton DoF) from any motion file.

    * ``.bvh``: :func:`read_bvh` then :func:`bvh_to_trajectory` with ``mapping``
      (model segment -> bone, a dict or a TOML/JSON file; default guessed from names);
    * ``.c3d``, ``.trc``, Vicon Nexus ``.csv``: the calibrated marker fit
      :func:`synergy_addon.mocap.ik.fit_markers`, honouring the template's ``lab_frame``
      and ``[model]`` table. ``marker_set``: a template name, file or
      :class:`MarkerSet` (default: the shipped template sharing most labels).
      ``static``: a static trial (path or :class:`MarkerRecording`), a frame range
      of the trial (``slice`` or ``"START:STOP"``), or None (frames spread over
      the trial). ``lab_frame`` overrides the template's (default ``y_up`` for TRC);
      ``max_gap_s``, ``allow_missing``, ``offset_stiffness`` as in ``fit_markers``.
    * ``.mot``, ``.sto``: :func:`synergy_addon.io.read_motion`; a plain ``.csv`` of
      coordinates (a ``time`` column, radians / metres, as the ``motion`` command
      writes): columns named after model DoF are kept, the others dropped and
      reported, missing DoF are 0.

    Returns the trajectory and a :class:`MotionReport`.
    Raises :class:`InputError` for unreadable files or unknown extensions.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file; check the path", path=path)
    skeleton = skeleton or build_skeleton()
    ext = path.suffix.lower()
    if ext == ".bvh":
        from ..io.bvh import read_bvh

        bvh = read_bvh(path)
        progress(0.5, "reading BVH")
        bones = load_bone_mapping(mapping) if isinstance(mapping, (str, os.PathLike)) else mapping
        traj = bvh_to_trajectory(bvh, bones, skeleton)
        progress(1.0, "reading BVH")
        text = f"{path.name}: {bvh.n_frames} frames at {bvh.rate_hz:.1f} Hz, {len(bvh.joints)} bones"
        return traj, MotionReport("bvh", text, notes=list(traj.notes))
    if ext in (".mot", ".sto") or (ext == ".csv" and not _is_marker_csv(path)):
        if ext == ".csv":
            from ..io.plain_csv import read_plain_csv

            rec = read_plain_csv(path)
            raw = JointTrajectory(
                rec.channels, rec.rate_hz, rec.data, rec.start_time_s, str(path), list(rec.notes)
            )
        else:
            from ..io import read_motion

            raw = read_motion(path)
        traj = coordinates_onto_model(raw, skeleton)
        progress(1.0, "reading coordinates")
        text = f"{path.name}: {traj.n_frames} frames at {traj.rate_hz:.1f} Hz"
        return traj, MotionReport("coordinates", text, notes=list(traj.notes))
    if ext not in (".c3d", ".trc", ".csv"):
        raise InputError("motion files are .bvh, .c3d, .trc, .csv, .mot or .sto", path=path)
    from ..io import read_markers
    from .ik import fit_markers

    rec = read_markers(path)
    if isinstance(marker_set, MarkerSet):
        ms = marker_set
    elif marker_set is not None:
        ms = load_marker_set(marker_set)
    else:
        ms = guess_marker_set(rec)
    lab = lab_frame or ms.lab_frame or ("y_up" if ext == ".trc" else "z_up")
    static_rec, frames = None, None
    if isinstance(static, slice):
        frames = static
    elif isinstance(static, MarkerRecording):
        static_rec = static
    elif static is not None:
        m = re.fullmatch(r"\s*(\d*)\s*:\s*(\d*)\s*", str(static))
        if m:
            frames = slice(int(m.group(1) or 0), int(m.group(2)) if m.group(2) else rec.n_frames)
        else:
            static_rec = read_markers(static)
    if frames is not None:
        start = frames.start or 0
        stop = rec.n_frames if frames.stop is None else frames.stop
        if not 0 <= start < stop <= rec.n_frames:
            raise InputError(
                f"static frame range {frames.start}:{frames.stop} is outside the {rec.n_frames} frames "
                "of the trial; give START:STOP within it",
                path=path,
            )
    res, cal = fit_markers(
        rec,
        ms,
        skeleton,
        lab_frame=lab,
        static=static_rec,
        static_frames=frames,
        max_gap_s=max_gap_s,
        allow_missing=allow_missing,
        offset_stiffness=offset_stiffness,
        progress=progress,
        cancel=cancel,
    )
    weighted = [r for r, md in zip(res.residuals, res.marker_set.markers) if md.weight > 0]
    rms = float(np.sqrt(np.nanmean([r.rms_mm**2 for r in weighted]))) if weighted else float("nan")
    text = (
        f"{path.name}: {rec.n_frames} frames at {rec.rate_hz:.1f} Hz, {len(res.residuals)} markers of set "
        f"'{ms.name}'; calibration RMS {cal.rms_mm:.1f} mm; IK residual RMS {rms:.1f} mm over the fitted markers\n"
        + res.residual_table()
    )
    report = MotionReport("markers", text, res, cal, ms, lab, list(res.notes))
    return res.trajectory, report


def _is_marker_csv(path: Path) -> bool:
    from ..io import _sniff

    return _sniff(path) == "nexus"


def load_bone_mapping(spec: str | os.PathLike) -> dict[str, str]:
    """A BVH bone mapping (model segment -> bone name) from a TOML or JSON file (``[bones]`` table or top level)."""
    import json
    import tomllib

    p = Path(spec)
    if not p.is_file():
        raise InputError("a BVH bone mapping is a TOML or JSON file of model segment -> bone name", path=p)
    try:
        data = json.loads(p.read_text()) if p.suffix.lower() == ".json" else tomllib.loads(p.read_text())
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"cannot parse the bone mapping: {exc}", path=p) from None
    data = data.get("bones", data) if isinstance(data, dict) else data
    if not isinstance(data, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in data.items()
    ):
        raise InputError("the bone mapping must map segment names to bone names (strings)", path=p)
    return dict(data)


def coordinates_onto_model(traj: JointTrajectory, skeleton: Skeleton) -> JointTrajectory:
    """Keep the columns named after model DoF (the others are dropped and reported); missing DoF are 0."""
    known = [n for n in traj.names if n in skeleton.dof_names]
    if not known:
        raise InputError(
            "no column is named after a model DoF (e.g. "
            + ", ".join(skeleton.dof_names[:5])
            + "); rename the columns or solve from markers",
            path=traj.source or None,
        )
    values = np.zeros((skeleton.n_dofs, traj.n_frames))
    for n in known:
        values[skeleton.dof_index(n)] = traj.values[traj.names.index(n)]
    notes = list(traj.notes)
    dropped = [n for n in traj.names if n not in skeleton.dof_names]
    if dropped:
        notes.append(f"columns not in the model dropped: {', '.join(dropped)}")
        warnings.warn(f"{traj.source}: {notes[-1]}", SynergyWarning, stacklevel=2)
    return JointTrajectory(skeleton.dof_names, traj.rate_hz, values, traj.start_time_s, traj.source, notes)


def guess_marker_set(recording: MarkerRecording) -> MarkerSet:
    """The shipped template sharing most labels with ``recording`` (at least half of its markers)."""
    stripped = {lab.split(":")[-1] for lab in recording.labels}
    best, best_score = None, 0.0
    for name in available_marker_sets():
        ms = load_marker_set(name)
        score = len(stripped & {m.name for m in ms.markers}) / len(ms.markers)
        if score > best_score:
            best, best_score = ms, score
    if best is None or best_score < 0.5:
        raise InputError(
            "no shipped marker set matches this file's labels; give one with --markers (a TOML file of "
            "marker -> segment and offset, see docs/motion.md)",
            path=recording.source or None,
        )
    return best
