"""Vicon Nexus CSV export ("Export CSV" of a trial).

The file is a sequence of sections separated by blank lines. Each section
starts with its name ("Devices", "Trajectories", "Model Outputs", ...), then
one row with the rate in Hz, one row with device or marker names (each name
at the first column of its block), one row of channel names (``Frame``,
``Sub Frame``, then one per column), one row of units, then the samples.
In the Devices section a frame holds several sub-frames: the rate row is the
analog rate. In the Trajectories section every marker spans X, Y, Z columns
and an empty cell is a gap.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, SynergyWarning
from ..recording import MarkerRecording, Recording
from ._files import cut_mid_line, read_text
from .c3d import LENGTH_FACTORS, unit_to_volts
from .limits import MAX_ABS_POSITION_M, MAX_ABS_SAMPLE, MAX_RATE_HZ, check_rate, check_values, check_volts


@dataclass
class NexusCSV:
    """What :func:`read_nexus_csv` returns.

    Attributes:
        analogs: the Devices section (volts where the unit is a voltage), or None.
        markers: the Trajectories section in metres with NaN gaps, or None.
        analog_descriptions: the device name of each analog channel.
        notes: what the reader changed or skipped.
    """

    analogs: Recording | None
    markers: MarkerRecording | None
    analog_descriptions: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _split(line: str, sep: str) -> list[str]:
    return [c.strip() for c in line.rstrip("\r\n").split(sep)]


def _blank(cells: list[str]) -> bool:
    return not any(cells)


def _spans(names_row: list[str], n: int) -> list[str]:
    """The block name over every column (a name holds until the next one)."""
    # Nexus writes a device or marker name once, above the first of its columns
    out, current = [], ""
    for j in range(n):
        cell = names_row[j] if j < len(names_row) else ""
        if cell:
            current = cell
        out.append(current)
    return out


def _numbers(rows: list[list[str]], names: list[str], path: str, first_line: int) -> np.ndarray:
    """The samples below a section's header; ``names`` are the column (channel) names."""
    n_cols = len(names)
    out = np.full((len(rows), n_cols), np.nan)
    for i, cells in enumerate(rows):
        if len(cells) > n_cols and any(cells[n_cols:]):
            raise InputError(
                f"{len(cells)} values for {n_cols} columns (a stray separator?); the export is damaged",
                path=path,
                field=f"line {first_line + i}",
            )
        for j in range(min(n_cols, len(cells))):
            c = cells[j]
            if c:
                try:
                    out[i, j] = float(c)
                except ValueError:
                    raise InputError(
                        f"'{c}' is not a number; the file is damaged or not a Nexus CSV export",
                        path=path,
                        channel=names[j] or f"column {j + 1}",
                        field=f"line {first_line + i}",
                    ) from None
    return out


def _sections(lines: list[list[str]]) -> dict[str, tuple[int, list[list[str]]]]:
    """``{name: (line number of the name, rows after it up to the next blank line)}``."""
    out: dict[str, tuple[int, list[list[str]]]] = {}
    i = 0
    while i < len(lines):
        cells = lines[i]
        if _blank(cells):
            i += 1
            continue
        name = cells[0]
        start = i
        i += 1
        rows = []
        while i < len(lines) and not _blank(lines[i]):
            rows.append(lines[i])
            i += 1
        out.setdefault(name, (start + 1, rows))
    return out


def _rate(rows: list[list[str]], section: str, path: str) -> float:
    try:
        rate = float(rows[0][0])
    except (IndexError, ValueError):
        raise InputError(
            f"the {section} section has no rate row (a number in Hz under the section name)", path=path
        ) from None
    return check_rate(rate, path=path, field=f"{section} rate")


def _sub_frames(column: np.ndarray, path: str) -> int:
    """Sub-frames per frame from the Sub Frame column (0, 1, ... n-1)."""
    finite = column[np.isfinite(column)]
    if finite.size == 0:
        return 1
    top = float(finite.max())
    if top < 0 or top != int(top) or top + 1 > MAX_RATE_HZ:
        raise InputError(
            f"the Sub Frame column reaches {top:g}; sub-frames are whole numbers from 0", path=path,
            channel="Sub Frame",
        )  # fmt: skip
    return int(top) + 1


def _unique(names: list[str], notes: list[str], what: str, path: str) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    dup = []
    for n in names:
        if n in seen:
            seen[n] += 1
            out.append(f"{n}_{seen[n]}")
            dup.append(f"'{n}' -> '{n}_{seen[n]}'")
        else:
            seen[n] = 1
            out.append(n)
    if dup:
        notes.append(f"{path}: repeated {what} names renamed: {', '.join(dup)}")
    return out


def read_nexus_csv(path: str | os.PathLike) -> NexusCSV:
    """Read the Devices (analog) and Trajectories (marker) sections of a Nexus CSV.

    Analog channels come back in volts where their unit is V/mV/uV (others
    are kept as they are), ``(n_channels, n_samples)`` at the Devices rate;
    markers in metres, NaN in empty cells.
    """
    path = str(path)
    text = read_text(path)
    raw_lines = text.splitlines()
    if not raw_lines:
        raise InputError("the file is empty", path=path)
    # European Excel re-saves use semicolons
    sep = ";" if raw_lines[0].count(";") > raw_lines[0].count(",") else ","
    lines = [_split(ln, sep) for ln in raw_lines]
    sections = _sections(lines)
    notes: list[str] = []
    if "Devices" not in sections and "Trajectories" not in sections:
        raise InputError(
            "no 'Devices' or 'Trajectories' section; this is not a Vicon Nexus CSV export", path=path
        )
    markers = None

    def cut(line0: int, rows: list) -> bool:
        # the section ends the file and its last line has no line end: it may be cut inside a number
        return cut_mid_line(text) and line0 + len(rows) == len(raw_lines) and len(rows) > 4

    if "Trajectories" in sections:
        line0, rows = sections["Trajectories"]
        markers = _trajectories(rows, line0, path, notes, cut(line0, rows))
    analogs, descriptions = None, []
    if "Devices" in sections:
        line0, rows = sections["Devices"]
        analogs, descriptions = _devices(
            rows, line0, path, notes, None if markers is None else markers.rate_hz, cut(line0, rows)
        )
    return NexusCSV(analogs, markers, descriptions, notes)


def _header(rows: list[list[str]], section: str, path: str) -> tuple[list[str], list[str], list[str], int]:
    if len(rows) < 4:
        raise InputError(
            f"the {section} section stops before its header rows (rate, names, channels, units)", path=path
        )
    names_row, chan_row, units_row = rows[1], rows[2], rows[3]
    if len(chan_row) < 2 or chan_row[0].lower() != "frame":
        raise InputError(
            f"the {section} section's channel row does not start with 'Frame'; the export is damaged",
            path=path,
        )
    n_cols = len(chan_row)
    while n_cols > 2 and not chan_row[n_cols - 1]:
        n_cols -= 1
    return names_row, chan_row[:n_cols], units_row, n_cols


def _devices(
    rows, line0, path, notes, frame_rate: float | None, cut: bool = False
) -> tuple[Recording, list[str]]:
    rate = _rate(rows, "Devices", path)
    names_row, chan_row, units_row, n_cols = _header(rows, "Devices", path)
    devices = _spans(names_row, n_cols)
    data = _numbers(rows[4:], chan_row, path, line0 + 5)
    if data.shape[0] == 0:
        raise InputError("the Devices section has no samples", path=path)
    has_sub = chan_row[1].lower().replace(" ", "") == "subframe"
    first_col = 2 if has_sub else 1
    labels = [c or f"Channel{j + 1}" for j, c in enumerate(chan_row[first_col:], start=first_col)]
    labels = _unique(labels, notes, "channel", path)
    units = [units_row[j] if j < len(units_row) else "" for j in range(first_col, n_cols)]
    samples = data[:, first_col:].T.copy()
    for i, u in enumerate(units):
        factor = unit_to_volts(u) if u else None
        if factor is not None:
            samples[i] *= factor
    frame0 = data[0, 0] if np.isfinite(data[0, 0]) else 1.0
    sub0 = data[0, 1] if has_sub and np.isfinite(data[0, 1]) else 0.0
    n_sub = _sub_frames(data[:, 1], path) if has_sub else 1
    if n_sub > 1 and frame_rate is not None and abs(rate - frame_rate) <= 1e-9 * rate:
        # some exports write the frame rate over the Devices: the sub-frames then give the analog rate
        msg = (
            f"{path}: the Devices rate row ({rate:g} Hz) is the frame rate; with {n_sub} sub-frames per frame "
            f"the analog rate is {rate * n_sub:g} Hz"
        )
        notes.append(msg)
        rate = rate * n_sub
    rate = check_rate(rate, path=path, field="Devices rate")
    point_rate = rate / n_sub
    start = (frame0 - 1.0) / point_rate + sub0 / rate
    check_volts(samples, labels, units, path=path, rate_hz=rate, start_s=start)
    check_values(samples, path=path, limit=MAX_ABS_SAMPLE, unit="(file unit)", names=labels, rate_hz=rate,
                 start_s=start)  # fmt: skip
    # a file cut short ends in a row with fewer cells than the channel row
    rec_notes = list(notes)
    lengths = [len(r) for r in rows[4:]]
    if lengths and (lengths[-1] < n_cols or cut) and all(n >= n_cols for n in lengths[:-1]):
        got = samples.shape[1] - 1
        msg = (
            f"{path}: the last Devices row (line {line0 + 4 + len(lengths)}) is incomplete (the file was cut "
            f"short); the {got} complete samples were kept"
        )
        rec_notes.append(msg)
        warnings.warn(msg, SynergyWarning, stacklevel=3)
        samples = samples[:, :got]
        if got == 0:
            raise InputError(
                "the Devices section holds no complete sample (the file was cut short)", path=path
            )
    rec = Recording(labels, rate, samples, start_time_s=start, source=path, units=units, notes=rec_notes)
    return rec, devices[first_col:]


def _trajectories(rows, line0, path, notes, cut: bool = False) -> MarkerRecording:
    rate = _rate(rows, "Trajectories", path)
    names_row, chan_row, units_row, n_cols = _header(rows, "Trajectories", path)
    blocks = _spans(names_row, n_cols)
    has_sub = chan_row[1].lower().replace(" ", "") == "subframe"
    first_col = 2 if has_sub else 1
    n_markers = (n_cols - first_col) // 3
    if n_markers == 0:
        raise InputError("the Trajectories section has no marker columns", path=path)
    labels = [blocks[first_col + 3 * k] or f"Marker{k + 1}" for k in range(n_markers)]
    labels = _unique(labels, notes, "marker", path)
    unit = (units_row[first_col] if len(units_row) > first_col else "mm").strip().lower() or "mm"
    factor = LENGTH_FACTORS.get(unit)
    if factor is None:
        raise InputError(
            f"marker unit '{unit}' is not a length unit (mm, cm or m)", path=path, field="units row"
        )
    if cut:
        msg = f"{path}: the last Trajectories row (line {line0 + len(rows)}) has no line end (the file was cut short); it was dropped"
        notes.append(msg)
        warnings.warn(msg, SynergyWarning, stacklevel=3)
        rows = rows[:-1]
    data = _numbers(rows[4:], chan_row, path, line0 + 5)
    xyz = data[:, first_col : first_col + 3 * n_markers].reshape(-1, n_markers, 3) * factor
    frame0 = data[0, 0] if data.shape[0] and np.isfinite(data[0, 0]) else 1.0
    check_values(xyz, path=path, limit=MAX_ABS_POSITION_M, unit="m", names=labels, rate_hz=rate,
                 start_s=(frame0 - 1.0) / rate, kind="marker position", axis_rows=False)  # fmt: skip
    return MarkerRecording(
        labels, rate, xyz, start_time_s=(frame0 - 1.0) / rate, source=path, notes=list(notes)
    )
