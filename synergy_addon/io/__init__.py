"""Readers and writers of the file formats labs and animators use.

Each reader returns one of the types of :mod:`synergy_addon.recording`.
:func:`read_emg` picks the reader from the file's extension (and content,
where extensions are ambiguous, e.g. a Vicon Nexus CSV versus a plain CSV).

Public API (units: seconds, volts, metres, radians)::

    read_emg(path, channels=None, *, rate_hz=None, time_column=None, **options) -> Recording
        # options: columns= (plain CSV), variable= (MAT)
    read_markers(path) -> MarkerRecording       # .c3d, .trc, Nexus .csv
    read_motion(path) -> JointTrajectory        # .mot, .sto
    pick_emg_channels(rec, descriptions=None, channels=None, *, by_label=True, copy=True) -> Recording
    is_emg_label(label, description="") -> bool
    read_c3d(path) -> C3DFile   # .markers, .analogs, .events, .parameters, .analog_descriptions, .notes
    write_c3d(path, markers=None, analogs=None, events=(), *, analog_descriptions=None, processor="Intel")
    read_nexus_csv(path) -> NexusCSV            # .analogs, .markers, .analog_descriptions
    read_plain_csv(path, rate_hz=None, time_column=None, columns=None) -> Recording
    write_csv(path, names, data, rate_hz, start_time_s=0.0)
    read_opensim_table(path) -> (names, time, values, header)
    read_sto_recording(path, rate_hz=None) -> Recording
    read_mot(path, rate_hz=None) -> JointTrajectory
    read_trc(path) -> MarkerRecording
    write_mot(path, traj, in_degrees=True); write_sto(path, recording); write_trc(path, markers)
    read_mat(path, channels=None, *, variable=None, rate_hz=None) -> Recording
    write_mat(path, recording)

The readers of other modules load on first use (``from synergy_addon.io
import read_trc`` works). Formats, rules and limits: ``docs/formats.md``.

Which channels :func:`read_emg` takes when ``channels`` is None is described
in :func:`pick_emg_channels` (module ``emg_channels``) and in ``docs/formats.md``.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError
from ..logs import get_logger
from ..recording import JointTrajectory, MarkerRecording, Recording
from .c3d import C3DFile, read_c3d, unit_to_volts
from .c3d_write import write_c3d
from .emg_channels import MUSCLE_ABBREVIATIONS, MUSCLE_STEMS, is_emg_label, pick_emg_channels, short_name

__all__ = [
    "MUSCLE_ABBREVIATIONS",
    "MUSCLE_STEMS",
    "C3DFile",
    "is_emg_label",
    "pick_emg_channels",
    "read_c3d",
    "read_emg",
    "read_markers",
    "read_motion",
    "unit_to_volts",
    "short_name",
    "write_c3d",
]

log = get_logger(__name__)


def _sniff(path: Path) -> str:
    """The format of ``path``: "c3d", "nexus", "csv", "opensim", "mat"."""
    ext = path.suffix.lower()
    try:
        with open(path, "rb") as fh:
            head = fh.read(512)
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror or exc})", path=path) from None
    if ext == ".c3d":
        return "c3d"
    if ext == ".mat":
        return "mat"
    if ext in (".sto", ".mot"):
        return "opensim"
    if ext in (".csv", ".txt", ".tsv", ".emg", ".dat"):
        first = head.lstrip(b"\xef\xbb\xbf").split(b"\n", 1)[0].strip().lower()
        if first.startswith((b"devices", b"trajectories", b"model outputs", b"joints")):
            return "nexus"
        if b"endheader" in head.lower():
            return "opensim"
        return "csv"
    if len(head) >= 2 and head[1] == 0x50 and head[0] >= 2 and ext == "":
        return "c3d"
    raise InputError(
        f"unknown file type '{ext or '(no extension)'}'; EMG is read from .c3d, .csv (Vicon Nexus or plain), "
        ".txt/.tsv, .sto/.mot and .mat files",
        path=path,
    )


# [emg] format values -> reader
EMG_FORMAT_KINDS = {
    "c3d": "c3d",
    "csv": "csv",
    "nexus_csv": "nexus",
    "sto": "opensim",
    "mot": "opensim",
    "mat": "mat",
}


def _format_kind(format: str, path: Path) -> str:
    if format not in EMG_FORMAT_KINDS:
        raise InputError(
            f"unknown EMG format '{format}'; use auto or one of {', '.join(EMG_FORMAT_KINDS)}",
            path=path,
            field="emg.format",
        )
    return EMG_FORMAT_KINDS[format]


def read_emg(
    path: str | os.PathLike,
    channels: list[str] | tuple[str, ...] | None = None,
    *,
    rate_hz: float | None = None,
    time_column: str | None = None,
    format: str = "auto",
    **options,
) -> Recording:
    """Read raw EMG from any supported file, in volts, ``(n_channels, n_samples)``.

    Args:
        path: a .c3d, Vicon Nexus .csv, plain .csv/.txt/.tsv, OpenSim
            .sto/.mot or MATLAB .mat file.
        channels: labels (or Vicon short names such as 'Delt_ant') to take,
            in this order; None takes the channels that look like EMG (see
            :func:`pick_emg_channels`).
        rate_hz: sampling rate in Hz for text/MAT files without a time column
            or rate variable.
        time_column: name of the time column of a plain CSV (auto-detected
            otherwise).
        format: "auto" (from the extension and content) or the reader to use whatever the
            extension: "c3d", "csv", "nexus_csv", "sto", "mot", "mat" (the config's ``[emg] format``).
        options: passed to the reader (``variable=`` for .mat files).

    Raises:
        InputError: unknown type, unreadable file, no EMG channel, unknown
            channel (the message suggests the nearest label).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file; check the path", path=path)
    kind = _sniff(path) if format == "auto" else _format_kind(format, path)
    allowed = {"csv": {"columns"}, "mat": {"variable"}}.get(kind, set())
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise InputError(
            f"option '{unknown[0]}' does not apply to this file type ({kind}); "
            f"options here: {', '.join(sorted(allowed)) or 'none'}",
            path=path,
        )
    rec, descriptions = _read_channels(path, kind, rate_hz, time_column, options)
    if rate_hz is not None and kind in ("c3d", "nexus") and abs(rec.rate_hz - rate_hz) > 1e-6 * rec.rate_hz:
        raise InputError(
            f"the file is sampled at {rec.rate_hz:g} Hz but {rate_hz:g} Hz was given; leave the rate out "
            "(the file's own rate is used) or check that this is the right file",
            path=path,
        )
    log.info("%s: %d channel(s) at %g Hz, read as %s", path, len(rec.channels), rec.rate_hz, kind)
    by_label = kind in ("c3d", "nexus")
    from ..synergies.channels import relabel_units, screen_channels

    # the samples are volts now: say so; channels picked automatically are screened for quality
    out = relabel_units(pick_emg_channels(rec, descriptions, channels, by_label=by_label, copy=False))
    return screen_channels(out)[0] if channels is None else out


def _read_channels(
    path: Path, kind: str, rate_hz, time_column, options: dict
) -> tuple[Recording, list | None]:
    """The channels of the file by the reader of ``kind``, and their descriptions where the format has them."""
    if kind == "c3d":
        c3d = read_c3d(path)
        if c3d.analogs is None:
            raise InputError("the C3D file has no analog channels, hence no EMG", path=path)
        rec = c3d.analogs
        descriptions = c3d.analog_descriptions
    elif kind == "nexus":
        from .nexus_csv import read_nexus_csv

        nexus = read_nexus_csv(path)
        if nexus.analogs is None:
            raise InputError("the Vicon CSV export has no Devices section, hence no EMG", path=path)
        rec, descriptions = nexus.analogs, nexus.analog_descriptions
    elif kind == "opensim":
        from .opensim import read_sto_recording

        rec, descriptions = read_sto_recording(path, rate_hz=rate_hz), None
    elif kind == "mat":
        from .matlab import read_mat

        rec, descriptions = read_mat(path, rate_hz=rate_hz, **options), None
    else:
        from .plain_csv import read_plain_csv

        rec = read_plain_csv(path, rate_hz=rate_hz, time_column=time_column, **options)
        descriptions = None
    return rec, descriptions


def read_markers(path: str | os.PathLike) -> MarkerRecording:
    """Marker trajectories in metres (NaN gaps) from a .c3d, .trc or Vicon Nexus .csv file."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file; check the path", path=path)
    markers = _read_marker_file(path)
    log.info(
        "%s: %d marker(s), %d frame(s) at %g Hz", path, len(markers.labels), markers.n_frames, markers.rate_hz
    )
    return markers


def _read_marker_file(path: Path) -> MarkerRecording:
    ext = path.suffix.lower()
    if ext == ".trc":
        from .opensim import read_trc

        return read_trc(path)
    kind = _sniff(path) if ext in (".c3d", ".csv", ".txt") else "other"
    if kind == "c3d":
        markers = read_c3d(path).markers
        if not markers.labels:
            raise InputError("the C3D file has no 3D points (POINT:USED is 0)", path=path)
        return markers
    if kind == "nexus":
        from .nexus_csv import read_nexus_csv

        markers = read_nexus_csv(path).markers
        if markers is None:
            raise InputError("the Vicon CSV export has no Trajectories section", path=path)
        return markers
    raise InputError(
        f"markers are read from .c3d, .trc and Vicon Nexus .csv files, not '{ext or '(no extension)'}'",
        path=path,
    )


def read_motion(path: str | os.PathLike) -> JointTrajectory:
    """Joint coordinates (radians / metres) from an OpenSim .mot or .sto file."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file; check the path", path=path)
    if path.suffix.lower() not in (".mot", ".sto"):
        raise InputError(
            f"joint coordinates are read here from .mot and .sto files, not '{path.suffix or '(no extension)'}'",
            path=path,
        )
    from .opensim import read_mot

    return read_mot(path)


def __getattr__(name: str):
    # the other readers load on first use, so importing the package stays cheap
    lazy = {
        "read_nexus_csv": "nexus_csv",
        "NexusCSV": "nexus_csv",
        "read_plain_csv": "plain_csv",
        "write_csv": "plain_csv",
        "read_opensim_table": "opensim",
        "read_sto_recording": "opensim",
        "read_mot": "opensim",
        "read_trc": "opensim",
        "write_mot": "opensim",
        "write_sto": "opensim",
        "write_trc": "opensim",
        "read_mat": "matlab",
        "write_mat": "matlab",
    }
    if name in lazy:
        import importlib

        module = importlib.import_module(f".{lazy[name]}", __name__)
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
