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
in :func:`pick_emg_channels` and in ``docs/formats.md``.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError, SynergyWarning, nearest, unknown_name_message
from ..recording import JointTrajectory, MarkerRecording, Recording
from .c3d import C3DFile, read_c3d, unit_to_volts
from .c3d_write import write_c3d

__all__ = [
    "C3DFile",
    "is_emg_label",
    "pick_emg_channels",
    "read_c3d",
    "read_emg",
    "read_markers",
    "read_motion",
    "write_c3d",
]

# Stems of muscle names (full or abbreviated) that mark a channel as EMG when
# a word of its label starts with one of them.
MUSCLE_STEMS = (
    "delt",
    "bicep",
    "tricep",
    "trap",
    "dent",
    "serrat",
    "supra",
    "infra",
    "subscap",
    "pec",
    "dors",
    "latiss",
    "rhomb",
    "teres",
    "brachi",
    "brachio",
    "flex",
    "exten",
    "carpi",
    "digit",
    "pronat",
    "supinat",
    "anconeus",
    "coracobr",
    "rectus",
    "femor",
    "vast",
    "semiten",
    "semimem",
    "tibial",
    "gastro",
    "gastroc",
    "soleus",
    "glut",
    "sartor",
    "gracil",
    "adduct",
    "abduct",
    "perone",
    "fibular",
    "tensor",
    "erector",
    "spinae",
    "multifid",
    "obliq",
    "abdomin",
    "sternoc",
    "scm",
    "masset",
    "tempor",
    "splen",
    "levator",
    "iliop",
    "psoas",
    "hamstr",
    "quadri",
    "plantar",
    "poplit",
    "palmaris",
    "thenar",
    "inteross",
    "lumbric",
    "frontal",
    "orbicul",
    "zygomat",
    "omohy",
)
# Common abbreviations, matched as whole words only.
MUSCLE_ABBREVIATIONS = {
    "vl",
    "vm",
    "vmo",
    "vi",
    "rf",
    "bf",
    "bfl",
    "bfs",
    "st",
    "sm",
    "ta",
    "tib",
    "gm",
    "gl",
    "gas",
    "gasm",
    "gasl",
    "mg",
    "lg",
    "sol",
    "tfl",
    "gmed",
    "gmax",
    "gmaxs",
    "gmaxi",
    "gmin",
    "add",
    "pl",
    "es",
    "eo",
    "io",
    "ra",
    "ld",
    "pm",
    "ad",
    "md",
    "pd",
    "ut",
    "mt",
    "lt",
    "bb",
    "tb",
    "br",
    "fcr",
    "fcu",
    "ecr",
    "ecu",
    "ecrl",
    "ecrb",
    "fds",
    "fdp",
    "edc",
    "apl",
    "sa",
    "ssp",
    "isp",
    "ssc",
    "tmaj",
    "tmin",
    "pec",
    "trap",
    "delt",
    "bic",
    "tri",
    "emg",
}
# Force plates and other non-EMG devices.
_FORCE_LABEL = re.compile(r"^(f|m|c|cop)[xyz]\d*$", re.IGNORECASE)
_FORCE_WORDS = ("force", "moment", "platform", "plate", "torque", "cop", "accel", "gyro", "trigger", "sync")
# Vicon's default names of an unnamed sensor ("Sensor 12.EMG12", "Voltage.1").
_DEFAULT_PREFIX = re.compile(r"^(sensor\s*\d+|voltage|channel\s*\d*|analog\s*\d*)$", re.IGNORECASE)


def _words(text: str) -> list[str]:
    return [w for w in re.split(r"[^0-9a-zA-Z]+|_", text.lower()) if w]


def _is_force_like(label: str, description: str = "") -> bool:
    words = _words(label)
    if any(_FORCE_LABEL.match(w) for w in words) or _FORCE_LABEL.match(label.strip()):
        return True
    text = f"{label} {description}".lower()
    return any(w in text for w in _FORCE_WORDS) and "emg" not in label.lower()


def is_emg_label(label: str, description: str = "") -> bool:
    """True when a channel label looks like EMG: it contains "EMG" or a muscle name.

    Force-plate and other device channels (Fx, Fy, Fz, Mx, My, Mz, Cx..., any
    label or description with "force", "moment", "platform"...) never count.
    The description is used only to exclude, not to include.
    """
    if _is_force_like(label, description):
        return False
    if "emg" in label.lower():
        return True
    from ..synergies.channels import clinical_muscle

    if clinical_muscle(label) is not None:  # LREC, RVAS, R_DELA ...
        return True
    for w in _words(label):
        w_alpha = re.sub(r"\d+$", "", w)
        if w in MUSCLE_ABBREVIATIONS or w_alpha in MUSCLE_ABBREVIATIONS:
            return True
        if any(w.startswith(stem) for stem in MUSCLE_STEMS):
            return True
    return False


def short_name(label: str) -> str:
    """The user's muscle name of a Vicon ``Name.Channel`` label ('Delt_ant.EMG1' -> 'Delt_ant')."""
    if "." in label:
        prefix = label.split(".", 1)[0].strip()
        if prefix and not _DEFAULT_PREFIX.match(prefix):
            return prefix
    return label


def _is_unused(row: np.ndarray) -> bool:
    finite = row[np.isfinite(row)]
    return finite.size == 0 or bool(np.all(finite == finite[0]) and finite[0] == 0.0)


def pick_emg_channels(
    rec: Recording,
    descriptions: list[str] | None = None,
    channels: list[str] | tuple[str, ...] | None = None,
    *,
    by_label: bool = True,
    copy: bool = True,
) -> Recording:
    """Select the EMG channels of ``rec``; see ``docs/formats.md`` for the rule.

    With ``channels`` given, each name must match a channel label or its
    short name (the part before the dot of Vicon's ``Name.EMG1``), exactly or
    else ignoring case; a name that matches nothing raises an
    :class:`InputError` naming the file and the nearest label. With
    ``channels`` None and ``by_label`` True, the channels whose label passes
    :func:`is_emg_label` are taken (if none does, those whose description
    contains "EMG" and that are not force-like); with ``by_label`` False all
    channels are candidates. In both cases all-zero (unused) slots are
    skipped, said in ``notes`` and as a :class:`SynergyWarning`. Channels get
    their short names when those are unique. With ``copy`` False and every
    channel taken in order, the samples array is shared with ``rec`` (saves
    memory on long recordings).
    """
    path = rec.source or None
    descriptions = list(descriptions or [])
    descriptions += [""] * (len(rec.channels) - len(descriptions))
    shorts = [short_name(c) for c in rec.channels]
    notes = list(rec.notes)
    if channels is not None:
        if isinstance(channels, str):
            channels = [channels]
        rows = []
        for name in channels:
            row = _find(name, rec.channels, shorts)
            if row is None:
                raise InputError(_unknown_channel_message(name, rec, descriptions, shorts), path=path)
            if row in rows:
                raise InputError(f"channel '{name}' is requested twice; list each muscle once", path=path)
            if _is_unused(rec.data[row]):
                raise InputError(
                    "the channel holds only zeros (an unused slot); choose another channel",
                    path=path,
                    channel=name,
                )
            rows.append(row)
    else:
        if by_label:
            rows = [i for i, c in enumerate(rec.channels) if is_emg_label(c, descriptions[i])]
            if not rows:
                rows = [
                    i
                    for i, c in enumerate(rec.channels)
                    if "emg" in descriptions[i].lower() and not _is_force_like(c, "")
                ]
        else:
            rows = list(range(len(rec.channels)))
        unused = [i for i in rows if _is_unused(rec.data[i])]
        if unused:
            names = ", ".join(rec.channels[i] for i in unused)
            msg = f"{rec.source or 'recording'}: {len(unused)} unused EMG slot(s) (all zeros or empty) skipped: {names}"
            notes.append(msg)
            warnings.warn(msg, SynergyWarning, stacklevel=3)
        rows = [i for i in rows if i not in unused]
        if not rows:
            from ..synergies.channels import listed as _listed

            listed = _listed(rec.channels)
            raise InputError(
                f"no EMG channel found (labels with 'EMG' or a muscle name, not all zeros); channels in the "
                f"file: {listed}. Name the channels to use explicitly",
                path=path,
            )
    names = [rec.channels[i] for i in rows]
    picked_shorts = [shorts[i] for i in rows]
    if len(set(picked_shorts)) == len(picked_shorts) and picked_shorts != names:
        renamed = [f"'{a}' -> '{b}'" for a, b in zip(names, picked_shorts) if a != b]
        notes.append(f"channels named by their muscle: {', '.join(renamed)}")
        names = picked_shorts
    out = Recording(
        names,
        rec.rate_hz,
        rec.data if not copy and rows == list(range(len(rec.channels))) else rec.data[rows],
        start_time_s=rec.start_time_s,
        events=list(rec.events),
        source=rec.source,
        units=[rec.units[i] for i in rows],
        notes=notes,
    )
    _check_channels(out, [rec.units[i] for i in rows])
    return out


def _unknown_channel_message(name: str, rec: Recording, descriptions: list[str], shorts: list[str]) -> str:
    """Nearest label among all channels; the list shows the EMG channels in use, by short name."""
    used_emg = [
        shorts[i] if shorts.count(shorts[i]) == 1 else c
        for i, c in enumerate(rec.channels)
        if is_emg_label(c, descriptions[i]) and not _is_unused(rec.data[i])
    ]
    if not used_emg:
        return unknown_name_message("EMG channel", name, _unique_names(rec.channels, shorts))
    listed = ", ".join(used_emg[:20]) + (" ..." if len(used_emg) > 20 else "")
    return (
        f"no EMG channel named '{name}'.{nearest(name, _unique_names(rec.channels, shorts))} "
        f"EMG channels in the file: {listed} (any other channel label is accepted too)."
    )


def _unique_names(labels: list[str], shorts: list[str]) -> list[str]:
    out = []
    for a, b in zip(labels, shorts):
        out.append(a)
        if b != a:
            out.append(b)
    return out


def _find(name: str, labels: list[str], shorts: list[str]) -> int | None:
    for pool in (labels, shorts):
        if name in pool:
            return pool.index(name)
    lowered = name.strip().lower()
    for pool in (labels, shorts):
        hits = [i for i, c in enumerate(pool) if c.strip().lower() == lowered]
        if len(hits) == 1:
            return hits[0]
    return None


def _check_channels(rec: Recording, units: list[str]) -> None:
    """Refuse EMG beyond MAX_ABS_VOLTS; warn about non-voltage units and NaN samples of the selected channels."""
    from .limits import check_volts

    check_volts(
        rec.data, rec.channels, units, path=rec.source or None, rate_hz=rec.rate_hz, start_s=rec.start_time_s
    )
    where = rec.source or "recording"
    # "1" marks dimensionless activations/excitations (OpenSim), which are expected
    odd = [
        f"'{name}' ({units[i]})"
        for i, name in enumerate(rec.channels)
        if i < len(units) and units[i].strip() not in ("", "1", "-") and unit_to_volts(units[i]) is None
    ]
    if odd:
        msg = f"{where}: channel(s) {', '.join(odd)} are not in a voltage unit; their numbers are used as they are"
        rec.notes.append(msg)
        warnings.warn(msg, SynergyWarning, stacklevel=4)
    for i, name in enumerate(rec.channels):
        bad = ~np.isfinite(rec.data[i])
        # A reader that already reported this channel's NaN cells (with their rows) is not repeated.
        told = any(f"'{name}'" in note and "NaN" in note for note in rec.notes)
        if bad.any() and not told:
            first = int(np.argmax(bad))
            msg = (
                f"{where}: channel '{name}' has {int(bad.sum())} missing (NaN) samples, "
                f"the first at t = {rec.start_time_s + first / rec.rate_hz:.3f} s"
            )
            rec.notes.append(msg)
            warnings.warn(msg, SynergyWarning, stacklevel=4)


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
    if rate_hz is not None and kind in ("c3d", "nexus") and abs(rec.rate_hz - rate_hz) > 1e-6 * rec.rate_hz:
        raise InputError(
            f"the file is sampled at {rec.rate_hz:g} Hz but {rate_hz:g} Hz was given; leave the rate out "
            "(the file's own rate is used) or check that this is the right file",
            path=path,
        )
    by_label = kind in ("c3d", "nexus")
    from ..synergies.channels import relabel_units, screen_channels

    # the samples are volts now: say so; channels picked automatically are screened for quality
    out = relabel_units(pick_emg_channels(rec, descriptions, channels, by_label=by_label, copy=False))
    return screen_channels(out)[0] if channels is None else out


def read_markers(path: str | os.PathLike) -> MarkerRecording:
    """Marker trajectories in metres (NaN gaps) from a .c3d, .trc or Vicon Nexus .csv file."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file; check the path", path=path)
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
