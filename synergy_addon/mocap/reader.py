"""The one motion reader: any motion file to the model's joint coordinates.

Both the ``motion`` command and ``solve`` read motion here, so the same file
gives the same angles in both:

* :func:`read_motion_any` (``motion``): BVH bones, C3D/TRC/Nexus-CSV markers
  (calibrated IK) or a table of coordinates, onto every skeleton DoF;
* :func:`read_configured_motion` (``solve``): the same readers driven by a
  ``[motion]`` config table, then only the post-processing of ``[motion.dofs]``
  (file column -> DoF), ``scale`` and ``offset_deg`` (:func:`map_coordinates`);
* :func:`~synergy_addon.mocap.tables.read_motion_table`: a ``.mot``/``.sto``/CSV
  table with the file's own column names, rotations in radians, honouring a declared unit.

Every path checks that the muscle-driven DoF are observed (a marker, a bone
or a column): otherwise :class:`InputError`, or with ``allow_missing`` a
warning, never a silent 0.

Units: radians and metres out; degrees only where a file or a config says so.
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..character.skeleton import MUSCLE_DOFS, Skeleton, build_skeleton
from ..errors import ConfigError, InputError, SynergyWarning, unknown_name_message
from ..logs import get_logger
from ..progress import CancelToken, ProgressCallback, no_progress
from ..recording import JointTrajectory, MarkerRecording
from .diagnostics import FitSummary, check_observed
from .markers import MarkerSet, available_marker_sets, load_marker_set, template_coverage
from .tables import read_motion_table

log = get_logger(__name__)

TABLE_FORMATS = ("mot", "sto", "csv", "txt", "tsv")
CAPTURE_FORMATS = ("bvh", "c3d", "trc")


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
        fit_summary: the diagnostics (:class:`~synergy_addon.mocap.diagnostics.FitSummary`):
            what the console prints and the Blender panel shows.
    """

    kind: str
    summary: str
    ik: object | None = None
    calibration: object | None = None
    marker_set: object | None = None
    lab_frame: str | None = None
    notes: list[str] = field(default_factory=list)
    fit_summary: FitSummary | None = None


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
    hip_joint_centre: str | None = None,
    units: str = "auto",
    required_dofs: tuple[str, ...] = MUSCLE_DOFS,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> tuple[JointTrajectory, MotionReport]:
    """The model's joint coordinates (rad / m, one row per skeleton DoF) from any motion file.

    * ``.bvh``: :func:`read_bvh` then :func:`~synergy_addon.mocap.motion.bvh_to_trajectory`
      with ``mapping`` (model segment -> bone, a dict or a TOML/JSON preset; default
      :func:`~synergy_addon.mocap.bones.map_bones` from the hierarchy);
    * ``.c3d``, ``.trc``, Vicon Nexus ``.csv``: the calibrated marker fit
      :func:`synergy_addon.mocap.calibration.fit_markers`, honouring the template's ``lab_frame``
      and ``[model]`` table. ``marker_set``: a template name, file or
      :class:`MarkerSet` (default :func:`guess_marker_set`: the template covering
      most muscle-driven DoF). ``static``: a static trial (path or
      :class:`MarkerRecording`), a frame range of the trial (``slice`` or
      ``"START:STOP"``), or None (frames spread over the trial). ``lab_frame``
      overrides the template's (default ``y_up`` for TRC); ``max_gap_s``,
      ``allow_missing``, ``offset_stiffness``, ``hip_joint_centre`` ("davis" or
      "template"; default the template's ``[model]`` rule) as in ``fit_markers``.
    * ``.mot``, ``.sto``, a plain ``.csv`` of coordinates: :func:`read_motion_table`
      (``units`` overrides the file's unit of rotations); columns named after model DoF
      are kept, the others dropped and reported.

    ``required_dofs`` (default the muscle-driven ones) must be observed: else
    :class:`InputError`, or with ``allow_missing`` a warning and 0.
    Returns the trajectory and a :class:`MotionReport` (``fit_summary`` included).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file; check the path", path=path)
    skeleton = skeleton or build_skeleton()
    ext = path.suffix.lower()
    if ext == ".bvh":
        log.info("%s: input kind bvh (bone rotations onto the model)", path)
        return _read_bvh_motion(path, mapping, skeleton, allow_missing, required_dofs, progress)
    if ext in (".mot", ".sto", ".txt", ".tsv") or (ext == ".csv" and not _is_marker_csv(path)):
        # a plain CSV of coordinates is in SI units (as the motion command writes) unless told otherwise
        table_units = "rad" if units == "auto" and ext == ".csv" else units
        log.info("%s: input kind coordinates (a table of joint angles, units %s)", path, table_units)
        raw = read_motion_table(path, units=table_units)
        traj = coordinates_onto_model(raw, skeleton)
        unobserved = check_observed(
            set(raw.names),
            skeleton.dof_names,
            required=required_dofs,
            allow_missing=allow_missing,
            path=str(path),
            what="no column of the file holds",
            remedy="name the columns after the model DoF",
        )
        progress(1.0, "reading coordinates")
        summary = FitSummary(str(path), "coordinates", traj.n_frames, traj.rate_hz, unobserved=unobserved)
        summary.notes = list(traj.notes)
        return traj, MotionReport("coordinates", summary.text(), notes=list(traj.notes), fit_summary=summary)
    if ext not in (".c3d", ".trc", ".csv"):
        raise InputError(
            "motion files are .bvh, .c3d, .trc, .csv, .mot or .sto; convert it to one of them", path=path
        )
    log.info("%s: input kind markers (calibrated inverse kinematics)", path)
    fit = dict(max_gap_s=max_gap_s, allow_missing=allow_missing, offset_stiffness=offset_stiffness)
    fit.update(
        hip_joint_centre=hip_joint_centre, required_dofs=required_dofs, progress=progress, cancel=cancel
    )
    return _read_marker_motion(path, marker_set, static, skeleton, lab_frame, fit)


def _read_bvh_motion(path, mapping, skeleton, allow_missing, required, progress):
    """A BVH file onto the model: bones mapped (given, a preset file, or from the hierarchy)."""
    from ..io.bvh import read_bvh
    from .motion import bvh_to_trajectory, mapped_dofs

    bvh = read_bvh(path)
    progress(0.3, "reading BVH")
    bones, notes = _bvh_bones(bvh, mapping)
    log.info(
        "BVH bones: %d of %d mapped to model segments (%s), %.2f cm per BVH unit",
        len(bones),
        len(bvh.joints),
        "from the hierarchy" if mapping is None else "given",
        bvh.length_unit_m * 100,
    )
    observed = mapped_dofs(bones, skeleton)
    unobserved = check_observed(
        observed,
        skeleton.dof_names,
        required=required,
        allow_missing=allow_missing,
        path=str(path),
        what="no bone of the BVH is mapped to",
        remedy="map the arm's bones with a bone-mapping preset (--markers MAPPING.toml, see docs/motion.md)",
    )
    with warnings.catch_warnings():
        # the unmapped DoF are reported once, below, by the summary
        warnings.simplefilter("ignore", SynergyWarning)
        traj = bvh_to_trajectory(bvh, bones, skeleton)
    progress(1.0, "reading BVH")
    summary = FitSummary(str(path), "bvh", bvh.n_frames, bvh.rate_hz, unobserved=unobserved)
    summary.undriven = [d for d in skeleton.dof_names if d not in observed and d not in unobserved]
    summary.notes = notes + [f"length unit {bvh.length_unit_m * 100:.2f} cm per BVH unit"]
    text = summary.text() + f"\n  bones: {len(bvh.joints)}, {len(bones)} mapped"
    return traj, MotionReport("bvh", text, notes=notes + list(traj.notes), fit_summary=summary)


def _bvh_bones(bvh, mapping) -> tuple[dict[str, str], list[str]]:
    """The bone mapping (given, a preset file, or from the hierarchy) and the length unit set on ``bvh``.

    The unit is a preset's ``unit_m``, else the one of the skeleton's standing height
    (:func:`~synergy_addon.mocap.bones.length_unit_from_height`), else the reader's guess.
    """
    from .bones import bvh_hierarchy, map_bones

    unit = None
    if isinstance(mapping, str | os.PathLike):
        mapping, unit = load_bone_preset(mapping)
    try:
        found = map_bones(bvh_hierarchy(bvh))
    except InputError:
        if mapping is None:
            raise
        found = None
    notes = list(found.notes) if found is not None and mapping is None else []
    bones = found.mapping if mapping is None else mapping
    if unit is None and found is not None:
        unit = found.unit_m
    if unit is not None:
        bvh.length_unit_m = float(unit)
    return bones, notes


def _read_marker_motion(path, marker_set, static, skeleton, lab_frame, fit: dict):
    """Markers (C3D, TRC, Nexus CSV) onto the model: template, calibration, IK, diagnostics.

    ``fit``: the keyword arguments of :func:`~synergy_addon.mocap.calibration.fit_markers`
    (``required_dofs`` among them, which also picks the template when none is given).
    """
    from ..io import read_markers
    from .calibration import fit_markers

    rec = read_markers(path)
    if isinstance(marker_set, MarkerSet):
        ms = marker_set
    elif marker_set is not None:
        ms = load_marker_set(marker_set)
    else:
        ms = guess_marker_set(rec, fit["required_dofs"])
    if marker_set is not None:
        log.info("marker set '%s' (given), %d marker(s)", ms.name, len(ms.markers))
    lab = lab_frame or ms.lab_frame or ("y_up" if path.suffix.lower() == ".trc" else "z_up")
    why = "given" if lab_frame else "the marker set's" if ms.lab_frame else "the file type's default"
    log.info("lab frame %s (%s)", lab, why)
    static_rec, frames = _static_spec(static, rec, path)
    res, cal = fit_markers(rec, ms, skeleton, lab_frame=lab, static=static_rec, static_frames=frames, **fit)
    text = res.summary.text() + "\n" + res.residual_table()
    report = MotionReport("markers", text, res, cal, ms, lab, list(res.notes), fit_summary=res.summary)
    return res.trajectory, report


def _static_spec(static, rec: MarkerRecording, path: Path):
    """The static trial (a recording) or the calibration frame range (a slice) from ``static``."""
    from ..io import read_markers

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
        log.info("calibration on frames %d:%d of the trial (given)", start, stop)
    elif static_rec is not None:
        log.info("calibration on the static trial %s", static_rec.source or "(given)")
    return static_rec, frames


def read_configured_motion(
    motion,
    skeleton: Skeleton,
    source=None,
    progress=no_progress,
    cancel=None,
    hip_joint_centre: str | None = None,
):
    """The motion of a ``[motion]`` table (:class:`~synergy_addon.config.MotionConfig`) as model DoF.

    The same readers as :func:`read_motion_any`; then ``[motion.dofs]`` (file column -> DoF,
    tables only), ``scale`` and ``offset_deg``. Returns a :class:`JointTrajectory` (rad / m)
    of the DoF the file holds; muscle-driven DoF it lacks raise unless ``allow_missing``.
    ``hip_joint_centre`` (a marker file's rule; None: the marker set's own) goes to the marker reader.
    """
    m = motion
    if m.file is None:
        raise ConfigError("no motion file: set [motion] file", path=source, field="motion.file")
    path = Path(m.file)
    if not path.is_file():
        raise InputError("the motion file does not exist; check [motion] file", path=path)
    fmt = m.format if m.format != "auto" else path.suffix.lower().lstrip(".")
    if fmt in TABLE_FORMATS:
        degree_columns = tuple(m.dofs.values())
        raw = read_motion_table(path, units=m.units, rate_hz=m.rate_hz, degree_columns=degree_columns)
        traj = map_coordinates(raw, skeleton, m.dofs, m.scale, m.offset_deg, path)
        check_observed(
            set(traj.names),
            skeleton.dof_names,
            allow_missing=m.allow_missing,
            path=str(path),
            what="no column of the motion file holds",
            remedy="map the file's columns to them in [motion.dofs]",
        )
        return traj
    if fmt not in CAPTURE_FORMATS:
        raise ConfigError(
            f"unknown motion format '{fmt}'; use mot, csv, bvh, c3d or trc",
            path=source,
            field="motion.format",
        )
    bones = _config_bones(m, skeleton, source, path) if fmt == "bvh" else None
    traj, _ = read_motion_any(
        path,
        marker_set=m.markers or None,
        skeleton=skeleton,
        mapping=bones,
        allow_missing=m.allow_missing,
        progress=progress,
        cancel=cancel,
        hip_joint_centre=hip_joint_centre,
    )
    # capture formats come out as model DoF already: [motion.dofs] does not apply
    return map_coordinates(traj, skeleton, {}, m.scale, m.offset_deg, path)


def _config_bones(m, skeleton: Skeleton, source, path: Path) -> dict[str, str] | None:
    """``[motion.bones]``, plus bones named in ``[motion.dofs]``, over the mapping from the hierarchy."""
    bones = dict(m.bones)
    # [motion.dofs] may name the bone of a DoF (the Blender panel does): that bone drives its segment
    for dof, bone in m.dofs.items():
        bones.setdefault(skeleton.dof(dof).segment.replace("ulna_", "radius_"), bone)
    for segment in bones:
        if segment not in skeleton.segment_names:
            raise ConfigError(
                unknown_name_message("model segment", segment, skeleton.segment_names),
                path=source,
                field=f"motion.bones.{segment}",
            )
    if not bones:
        return None
    from ..io.bvh import read_bvh
    from .bones import bvh_hierarchy, map_bones

    guessed = map_bones(bvh_hierarchy(read_bvh(path)), hints=bones).mapping
    return {**guessed, **bones}


def map_coordinates(
    raw: JointTrajectory,
    skeleton: Skeleton,
    dofs: dict[str, str],
    scale: dict[str, float],
    offset_deg: dict[str, float],
    path,
) -> JointTrajectory:
    """Model DoF from a trajectory's columns: ``dofs`` (DoF -> column; default the DoF's own name),
    times ``scale``, plus ``offset_deg`` (degrees, added in radians). Only the DoF found are returned."""
    names, rows = [], []
    for dof in skeleton.dof_names:
        column = dofs.get(dof, dof)
        if column in raw.names:
            names.append(dof)
            rows.append(raw.coordinate(column) * scale.get(dof, 1.0) + np.deg2rad(offset_deg.get(dof, 0.0)))
        elif dof in dofs:
            raise InputError(
                f"[motion.dofs] maps '{dof}' to {unknown_name_message('column', column, raw.names)[3:]}",
                path=path,
                field=f"motion.dofs.{dof}",
            )
    if not names:
        raise InputError(
            "no column of the motion file is a model DoF; map them in [motion.dofs]. "
            + unknown_name_message("column", skeleton.dof_names[0], raw.names),
            path=path,
        )
    return JointTrajectory(
        names,
        raw.rate_hz,
        np.array(rows),
        start_time_s=raw.start_time_s,
        source=str(path),
        notes=list(raw.notes),
    )


def _is_marker_csv(path: Path) -> bool:
    from ..io import _sniff

    return _sniff(path) == "nexus"


def load_bone_mapping(spec: str | os.PathLike) -> dict[str, str]:
    """A BVH bone mapping (model segment -> bone name) from a TOML or JSON file (``[bones]`` table or top level)."""
    return load_bone_preset(spec)[0]


def load_bone_preset(spec: str | os.PathLike) -> tuple[dict[str, str], float | None]:
    """A bone-mapping preset: (segment -> bone, metres per file unit or None), TOML or JSON.

    The file holds a ``[bones]`` table (or the mapping at its top level) and
    optionally ``unit_m`` (see :func:`~synergy_addon.mocap.bones.save_bone_preset`).
    """
    import json
    import tomllib

    p = Path(spec)
    if not p.is_file():
        raise InputError("a BVH bone mapping is a TOML or JSON file of model segment -> bone name", path=p)
    try:
        data = json.loads(p.read_text()) if p.suffix.lower() == ".json" else tomllib.loads(p.read_text())
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"cannot parse the bone mapping: {exc}", path=p) from None
    unit = data.pop("unit_m", None) if isinstance(data, dict) else None
    if unit is not None and (not isinstance(unit, int | float) or unit <= 0):
        raise InputError("unit_m must be a positive number (metres per file unit)", path=p, field="unit_m")
    data = data.get("bones", data) if isinstance(data, dict) else data
    if not isinstance(data, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in data.items()
    ):
        raise InputError("the bone mapping must map segment names to bone names (strings)", path=p)
    return dict(data), unit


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


def guess_marker_set(recording: MarkerRecording, required: tuple[str, ...] = MUSCLE_DOFS) -> MarkerSet:
    """The shipped template that suits ``recording`` best.

    Ranked first by how many of the ``required`` (muscle-driven) DoF its markers
    found in the file observe, then by the fraction of its markers found, then by
    how many (a full-body file picks the full-body set over a lower-body one).
    At least half of a template's markers must be found.
    """
    best, best_score = None, (-1, 0.0, 0)
    for name in available_marker_sets():
        ms = load_marker_set(name)
        score = template_coverage(ms, recording, required)
        log.debug(
            "marker set '%s': observes %d of %d required DoF, %.0f %% of its markers found",
            name,
            score[0],
            len(required),
            100 * score[1],
        )
        if score[1] >= 0.5 and score > best_score:
            best, best_score = ms, score
    if best is None:
        labels = [lab.split(":")[-1] for lab in recording.labels]
        raise InputError(
            f"no shipped marker set matches this file's labels ({_listed(labels)}); give one with --markers "
            "(a TOML file of marker -> segment and offset, see docs/motion.md)",
            path=recording.source or None,
        )
    log.info(
        "marker set '%s' chosen: the shipped set that covers most, its markers found observe %d of the %d "
        "required DoF, %d of its %d markers found",
        best.name,
        best_score[0],
        len(required),
        best_score[2],
        len(best.markers),
    )
    return best


def _listed(names: list[str], n: int = 20) -> str:
    """``names`` joined, the first ``n`` and '... and K more'."""
    return ", ".join(names[:n]) + (f" ... and {len(names) - n} more" if len(names) > n else "")
