"""``python -m synergy_addon motion FILE``: motion capture to the model's joint angles.

Reads a BVH, C3D, TRC or MOT file and writes, into ``--out`` (default: the
file's folder):

* ``<stem>.mot``: the model's coordinates, one column per DoF named after it
  (rotations in degrees, as the file header says);
* ``<stem>.csv``: the same in SI units (radians, metres) with a time column;
* for marker input, ``<stem>_residuals.csv`` (per-marker RMS and maximum
  distance, mm) and ``<stem>_calibration.json`` (segment scale factors and
  fitted marker offsets).

Each file is written beside its destination and moved into place at the end,
so a failure leaves the previous outputs as they were; a file of the same name
that this tool did not write (the input itself, with the default ``--out``)
is refused, never replaced (:func:`synergy_addon.outputs.add_to_folder`).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from ..errors import InputError
from ..logs import get_logger
from ..mocap.pelvis import HIP_CENTRE_RULES
from ..outputs import add_to_folder, reserve

log = get_logger(__name__)

NAME = "motion"
HELP = "Motion capture (BVH, C3D, TRC, MOT) to the model's joint angles (.mot and CSV), with calibrated IK."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="a .bvh, .c3d, .trc, .csv or .mot/.sto file")
    parser.add_argument(
        "--markers",
        help="marker set template name or TOML/JSON file (marker input; default: the template that matches "
        "the file's labels best), or for BVH a TOML/JSON bone mapping (model segment -> bone)",
    )
    parser.add_argument(
        "--static",
        help="calibration: a static trial file (.c3d/.trc) or a frame range of FILE as START:STOP "
        "(default: frames spread over the whole trial)",
    )
    parser.add_argument("--out", help="output folder (default: beside FILE)")
    parser.add_argument("--lab-frame", choices=["z_up", "y_up"], help="vertical axis of the marker file")
    parser.add_argument(
        "--height", type=float, default=1.86, help="subject height in m for the initial skeleton"
    )
    parser.add_argument(
        "--max-gap", type=float, default=0.1, help="longest marker gap filled, s (default 0.1)"
    )
    parser.add_argument(
        "--allow-missing",
        action="store_true",
        help="go on without template markers absent from the file and with muscle-driven DoF that no "
        "marker or bone observes (they are left at 0, with a warning)",
    )
    parser.add_argument(
        "--offset-stiffness",
        type=float,
        default=0.1,
        help="calibration: pull of the marker offsets to the template (default 0.1; lower trusts the "
        "markers more, e.g. 0.01 when the segment lengths differ much from the skeleton's)",
    )
    parser.add_argument(
        "--hip-joint-centre",
        choices=HIP_CENTRE_RULES,
        help="calibration: davis places the hip centres from the pelvis markers (LASI, RASI, LPSI, RPSI) by "
        "Plug-in Gait's regression and holds them; template fits the template's (default: the marker "
        "set's [model] hip_joint_centre, else template)",
    )


# the options of run() passed on to read_motion_any: (its keyword, the argparse dest)
READ_OPTIONS = (
    ("static", "static"),
    ("lab_frame", "lab_frame"),
    ("max_gap_s", "max_gap"),
    ("allow_missing", "allow_missing"),
    ("offset_stiffness", "offset_stiffness"),
    ("hip_joint_centre", "hip_joint_centre"),
)


def run(args: argparse.Namespace) -> int:
    from ..progress import TerminalProgress

    path = Path(args.file)
    if not path.is_file():
        raise InputError("no such file; check the path", path=path)
    out = Path(args.out) if args.out else path.parent
    progress = TerminalProgress()
    try:
        # the folder is checked and locked before the work: the outputs are about twice the input
        with reserve(out, need_bytes=2 * path.stat().st_size + 1024**2):
            options = {key: getattr(args, dest) for key, dest in READ_OPTIONS}
            files, summary = convert(path, args.markers, args.height, progress, **options)
            log.info("writing %d file(s) into %s", len(files), out)
            written = add_to_folder(out, files)
    finally:
        progress.close()
    print(summary)
    for p in written:
        print(f"wrote {p}")
    return 0


def convert(
    path: Path, markers: str | None = None, height_m: float = 1.86, progress=None, **options
) -> tuple[dict[str, bytes], str]:
    """Convert ``path`` to the model's coordinates; returns {file name: content} and a text summary.

    ``markers``: the marker set (marker input) or the bone mapping (BVH); ``height_m``: the
    subject's height for the skeleton; ``options``: keywords of
    :func:`~synergy_addon.mocap.reader.read_motion_any` (``static``, ``lab_frame``, ``max_gap_s``,
    ``allow_missing``, ``offset_stiffness``, ``hip_joint_centre``).
    """
    from ..character.skeleton import build_skeleton
    from ..io._files import read_text
    from ..io.opensim import write_mot
    from ..io.plain_csv import write_csv
    from ..mocap.motion import read_motion_any
    from ..progress import no_progress

    progress = progress or no_progress
    path = Path(path)
    skeleton = build_skeleton(height_m=height_m)
    is_bvh = path.suffix.lower() == ".bvh"
    log.info("skeleton of a %.2f m subject", height_m)
    traj, report = read_motion_any(
        path,
        marker_set=None if is_bvh else markers,
        skeleton=skeleton,
        mapping=markers if is_bvh else None,
        progress=progress,
        **options,
    )
    stem = path.stem
    outputs: dict[str, bytes] = {}
    if report.kind == "markers":
        outputs.update({f"{stem}{k}": v for k, v in _marker_outputs(report).items()})
    with tempfile.TemporaryDirectory() as tmp:
        mot = Path(tmp) / f"{stem}.mot"
        csv = Path(tmp) / f"{stem}.csv"
        write_mot(mot, traj, in_degrees=True)
        write_csv(csv, traj.names, traj.values, traj.rate_hz, traj.start_time_s)
        outputs[mot.name] = read_text(mot).encode("utf-8")
        outputs[csv.name] = read_text(csv).encode("utf-8")
    progress(1.0, "done")
    return outputs, report.summary


def _marker_outputs(report) -> dict[str, bytes]:
    """The residual table and the calibration of a marker fit, as file contents."""
    res, cal = report.ik, report.calibration
    lines = ["marker,segment,rms_mm,max_mm,frames"]
    lines += [f"{r.marker},{r.segment},{r.rms_mm:.3f},{r.max_mm:.3f},{r.n_frames}" for r in res.residuals]
    calib = {
        "marker_set": report.marker_set.name,
        "lab_frame": report.lab_frame,
        "calibration_rms_mm": cal.rms_mm,
        "segment_scales": cal.scales,
        "marker_offsets_m": {m.name: [float(v) for v in m.offset] for m in cal.marker_set.markers},
        "unsolved_frames": {k: len(v) for k, v in res.unsolved.items()},
        "undriven_dofs": res.undriven,
        "notes": res.notes,
        "fit_summary": report.fit_summary.as_dict() if report.fit_summary is not None else None,
    }
    return {
        "_residuals.csv": ("\n".join(lines) + "\n").encode("utf-8"),
        "_calibration.json": (json.dumps(calib, indent=2) + "\n").encode("utf-8"),
    }
