"""OpenSim storage files: ``.sto``/``.mot`` tables and ``.trc`` marker files.

A ``.sto``/``.mot`` file is a header of ``key=value`` lines (``version``,
``nRows``, ``nColumns``, ``inDegrees``, and in OpenSim 4 ``OpenSimVersion``,
``DataType``, ``delimiter``) and free text, closed by ``endheader``; then a
row of column names starting with ``time`` and the rows of numbers, tab (or
comma, or white-space) separated. Old (version 1, name on the first line)
and OpenSim 4 headers are both read.

Rotational and translational columns of a ``.mot``: a column is a
translation (metres, never converted) when its name ends in ``_tx``,
``_ty`` or ``_tz`` (``pelvis_tx``), or is ``tx``/``ty``/``tz``, or contains
``translation``; a column is not an angle when its name contains ``force``,
``torque``, ``moment``, ``_v[xyz]``, ``_p[xyz]`` (ground reaction columns)
either. Every other column is a rotation, in degrees when the header says
``inDegrees=yes`` (turned to radians here).
"""

from __future__ import annotations

import os
import re
import warnings

import numpy as np

from ..errors import InputError, SynergyWarning
from ..recording import JointTrajectory, MarkerRecording, Recording
from ._files import cut_mid_line, read_text, time_digits, write_text_atomic
from .c3d import LENGTH_FACTORS
from .limits import (
    MAX_ABS_ANGLE_DEG,
    MAX_ABS_POSITION_M,
    MAX_ABS_SAMPLE,
    MAX_ABS_TIME_S,
    check_array_size,
    check_number,
    check_rate,
    check_values,
)

_TRANSLATION = re.compile(r"(^t[xyz]$|_t[xyz]$|translation)", re.IGNORECASE)
_NOT_ANGLE = re.compile(r"(force|torque|moment|_v[xyz]$|_p[xyz]$|_[fm][xyz]$)", re.IGNORECASE)


def is_rotational(name: str) -> bool:
    """True for a coordinate column in degrees/radians (see the module docstring)."""
    return not (_TRANSLATION.search(name) or _NOT_ANGLE.search(name) or name.lower() == "time")


def _split_row(line: str, delimiter: str | None) -> list[str]:
    if delimiter is None:
        return line.split()
    return [c.strip() for c in line.rstrip("\r\n").split(delimiter)]


def read_opensim_table(path: str | os.PathLike) -> tuple[list[str], np.ndarray, np.ndarray, dict[str, str]]:
    """Read a ``.sto``/``.mot`` table.

    Returns:
        names: the column names after ``time``.
        time: shape ``(n_rows,)`` in seconds.
        values: shape ``(n_rows, n_columns - 1)``, as in the file (degrees
            stay degrees here).
        header: the ``key=value`` pairs of the header (keys lower-cased),
            plus ``"name"`` (first line) and ``"text"`` (free text lines).
    """
    path = str(path)
    raw_text = read_text(path)
    lines = raw_text.splitlines()
    end = next((i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader"), None)
    if end is None:
        raise InputError(
            "no 'endheader' line; this is not an OpenSim .sto/.mot file (or its header is damaged)", path=path
        )
    header = _header(lines[:end])
    body = [(i, ln) for i, ln in enumerate(lines[end + 1 :], start=end + 2) if ln.strip()]
    if not body:
        raise InputError("no column names after 'endheader'", path=path)
    delimiter = _delimiter(header, body[0][1])
    cols = _columns(body[0], delimiter, path)
    n_cols = len(cols)
    if len(body) >= 2:
        last = _split_row(body[-1][1], delimiter)
        # a last row without its line end may have lost digits as well as cells
        if (len(last) < n_cols and len(body[-1][1].split()) < n_cols) or cut_mid_line(raw_text):
            # a file cut short mid-row: the complete rows are kept (and the nRows check says so)
            header["cut_row"] = f"line {body[-1][0]} is incomplete and was dropped"
            body = body[:-1]
    rows = _rows(body[1:], delimiter, cols, path)
    _check_counts(header, rows.shape[0], n_cols, path)
    if rows.shape[0] == 0:
        raise InputError("the table has no rows", path=path)
    time = rows[:, 0]
    if np.isnan(time).any():
        bad = int(np.argmax(np.isnan(time)))
        raise InputError("empty time cell", path=path, field=f"line {body[bad + 1][0]}")
    _refuse_gaps(rows, cols, [ln for ln, _ in body[1:]], path)
    if rows.shape[0] > 1 and np.any(np.diff(time) <= 0):
        bad = int(np.argmax(np.diff(time) <= 0)) + 1
        raise InputError(
            f"time goes from {time[bad - 1]:.6g} s to {time[bad]:.6g} s; times must increase",
            path=path,
            field=f"line {body[bad + 1][0]}",
        )
    return cols[1:], time, rows[:, 1:], header


def _header(lines: list[str]) -> dict[str, str]:
    """The ``key=value`` pairs (keys lower-cased), the first line as "name", free text as "text"."""
    header: dict[str, str] = {"name": "", "text": ""}
    text = []
    for i, ln in enumerate(lines):
        s = ln.strip()
        if "=" in s and " " not in s.split("=", 1)[0]:
            k, v = s.split("=", 1)
            header[k.strip().lower()] = v.strip()
        elif i == 0:
            header["name"] = s
        elif s:
            text.append(s)
    header["text"] = "\n".join(text)
    return header


def _delimiter(header: dict[str, str], name_line: str) -> str | None:
    delim = header.get("delimiter")
    if delim in ("\\t", "tab"):
        return "\t"
    if delim:
        return delim
    if "\t" in name_line:
        return "\t"
    return "," if "," in name_line else None


def _columns(name_row: tuple[int, str], delimiter: str | None, path: str) -> list[str]:
    """The column names, ``time`` first, each once."""
    cols = [c for c in _split_row(name_row[1], delimiter)]
    while cols and not cols[-1]:
        cols.pop()
    if not cols or cols[0].lower() != "time":
        raise InputError(
            f"the first column is '{cols[0] if cols else ''}', not 'time'; OpenSim tables start with a time column",
            path=path,
            field=f"line {name_row[0]}",
        )
    dup = sorted({n for n in cols[1:] if cols[1:].count(n) > 1})
    if dup:
        raise InputError("the column appears more than once; rename one of them", path=path, channel=dup[0])
    return cols


def _rows(body: list[tuple[int, str]], delimiter: str | None, cols: list[str], path: str) -> np.ndarray:
    """The numbers, ``(n_rows, n_columns)``; NaN where a cell is empty."""
    n_cols = len(cols)
    rows = np.full((len(body), n_cols), np.nan)
    for r, (lineno, ln) in enumerate(body):
        cells = _split_row(ln, delimiter)
        # whitespace-padded tab files may carry leading blanks in the first cell only
        if delimiter == "\t" and len(cells) < n_cols:
            cells = ln.split()
        if len(cells) < n_cols:
            raise InputError(f"{len(cells)} values for {n_cols} columns", path=path, field=f"line {lineno}")
        if any(c.strip() for c in cells[n_cols:]):
            raise InputError(
                f"{len(cells)} values for {n_cols} columns (a stray separator?)",
                path=path,
                field=f"line {lineno}",
            )
        for j in range(n_cols):
            c = cells[j].strip()
            if not c:
                continue
            try:
                rows[r, j] = float(c)
            except ValueError:
                raise InputError(
                    f"'{c}' is not a number", path=path, channel=cols[j], field=f"line {lineno}"
                ) from None
    return rows


def _check_counts(header: dict[str, str], n_rows: int, n_cols: int, path: str) -> None:
    """nColumns must match; fewer rows than nRows (or a row cut short) is said in a warning."""
    if "ncolumns" in header:
        try:
            promised_cols = int(header["ncolumns"])
        except ValueError:
            promised_cols = n_cols
        if promised_cols != n_cols:
            raise InputError(
                f"the header says nColumns={promised_cols} but the table has {n_cols} columns",
                path=path,
                field="nColumns",
            )
    if "nrows" in header:
        try:
            promised = int(header["nrows"])
        except ValueError:
            promised = n_rows
        if n_rows < promised:
            msg = (
                f"{path}: the header promises nRows={promised} but the file holds {n_rows} complete rows "
                f"(it was cut short); the {n_rows} rows present were read"
            )
            header["truncated"] = msg
            warnings.warn(msg, SynergyWarning, stacklevel=3)
    if "cut_row" in header and "truncated" not in header:
        msg = f"{path}: {header['cut_row']} (the file was cut short); the {n_rows} complete rows were read"
        header["truncated"] = msg
        warnings.warn(msg, SynergyWarning, stacklevel=3)


def _refuse_gaps(rows: np.ndarray, cols: list[str], linenos: list[int], path: str) -> None:
    """Refuse empty, NaN and infinite cells (OpenSim tables have no gaps) and times beyond MAX_ABS_TIME_S."""
    bad = ~np.isfinite(rows)
    bad[:, 0] |= np.abs(np.nan_to_num(rows[:, 0])) > MAX_ABS_TIME_S
    if bad.any():
        r, j = (int(i) for i in np.argwhere(bad)[0])
        what = "empty or NaN" if np.isnan(rows[r, j]) else f"{rows[r, j]:g}"
        allowed = f"a time within {MAX_ABS_TIME_S:g} s" if j == 0 else "a finite number"
        raise InputError(
            f"the cell is {what}; an OpenSim table has no gaps and each cell must be {allowed}: fill the "
            "gap or remove the row",
            path=path,
            channel=cols[j],
            field=f"line {linenos[r]}",
        )


COMMON_RATES = (
    10.0,
    25.0,
    30.0,
    50.0,
    60.0,
    100.0,
    120.0,
    200.0,
    240.0,
    250.0,
    500.0,
    1000.0,
    2000.0,
    4000.0,
    5000.0,
    10000.0,
    20000.0,
)


def rate_from_times(time: np.ndarray) -> float:
    """Rate in Hz of uniform times; a whole number of Hz when the times' printing explains the difference."""
    rate = (time.size - 1) / float(time[-1] - time[0])
    whole = round(rate)
    return float(whole) if whole > 0 and abs(rate - whole) <= 1e-5 * rate else rate


def _uniform(
    time: np.ndarray, values: np.ndarray, rate_hz: float | None, path: str
) -> tuple[float, float, np.ndarray, list[str]]:
    """Rate, start and ``(n_columns, n_samples)`` values on a uniform grid (resampled if needed)."""
    notes: list[str] = []
    if rate_hz is not None:
        rate_hz = check_rate(rate_hz, path=path, field="rate_hz")
    if time.size < 2:
        if rate_hz is None:
            raise InputError("a single row: the rate cannot be read; give rate_hz", path=path)
        return float(rate_hz), float(time[0]), values.T.copy(), notes
    dt = np.diff(time)
    step = float(np.median(dt))
    # printed times jitter in their last digit (Static Optimization's -2e-7 start): 1% of a step is uniform
    uniform = np.all(np.abs(dt - step) <= max(0.01 * step, 1e-9))
    if uniform and rate_hz is None:
        rate = check_rate(rate_from_times(time), path=path, field="time step (rate)")
        return rate, float(time[0]), values.T.copy(), notes
    if rate_hz is not None:
        rate = float(rate_hz)
    else:
        # a common rate at or above the median step's, so that no detail is lost
        rate = next((r for r in COMMON_RATES if r >= (1.0 - 1e-6) / step), 1.0 / step)
        rate = check_rate(rate, path=path, field="time step (rate)")
    n = int(np.floor((time[-1] - time[0]) * rate + 1e-9)) + 1
    # a time column with one long pause would make a grid far larger than the file
    check_array_size(n * values.shape[1], path=path, what=f"a uniform grid at {rate:g} Hz over {time[-1] - time[0]:g} s",
                     hint="check the time column for a jump")  # fmt: skip
    grid = time[0] + np.arange(n) / rate
    # linear, not spline: excitations are bounded in [0, 1] and must stay so
    out = np.vstack([np.interp(grid, time, values[:, j]) for j in range(values.shape[1])])
    if not uniform:
        notes.append(
            f"{path}: the time step varies from {dt.min():.6g} s to {dt.max():.6g} s; the columns were "
            f"linearly interpolated onto a uniform grid at {rate:g} Hz ({n} samples)"
        )
        warnings.warn(notes[-1], SynergyWarning, stacklevel=3)
    else:
        notes.append(f"{path}: resampled from {1.0 / step:g} Hz to {rate:g} Hz by linear interpolation")
    return rate, float(time[0]), out, notes


def read_sto_recording(path: str | os.PathLike, rate_hz: float | None = None) -> Recording:
    """Activations or excitations of a ``.sto`` as a :class:`Recording` (dimensionless, 0..1).

    A variable time step (OpenSim's integrator output, e.g. CMC controls) is
    linearly interpolated onto a uniform grid at ``rate_hz`` (default: the
    inverse of the median step), which a note says.
    """
    path = str(path)
    names, time, values, header = read_opensim_table(path)
    check_values(values, path=path, limit=MAX_ABS_SAMPLE, unit="", names=names, axis_rows=False)
    rate, start, data, notes = _uniform(time, values, rate_hz, path)
    if "truncated" in header:
        notes.insert(0, header["truncated"])
    return Recording(
        names, rate, data, start_time_s=start, source=path, units=["1"] * len(names), notes=notes
    )


def read_mot(path: str | os.PathLike, rate_hz: float | None = None) -> JointTrajectory:
    """Joint coordinates of a ``.mot``/``.sto``: radians for rotations, metres for translations.

    ``inDegrees=yes`` turns rotational columns (see :func:`is_rotational`)
    into radians; translations such as ``pelvis_tx`` stay in metres.
    """
    path = str(path)
    names, time, values, header = read_opensim_table(path)
    flag = header.get("indegrees", "no").strip().lower()
    if flag not in ("yes", "true", "1", "no", "false", "0"):
        raise InputError(f"inDegrees is '{flag}'; it must be yes or no", path=path, field="inDegrees")
    in_degrees = flag in ("yes", "true", "1")
    values = values.copy()
    if in_degrees:
        for j, n in enumerate(names):
            if is_rotational(n):
                values[:, j] = np.deg2rad(values[:, j])
    rot = [j for j, n in enumerate(names) if is_rotational(n)]
    trans = [j for j, n in enumerate(names) if _TRANSLATION.search(n)]
    for cols, limit, unit, scale in ((rot, MAX_ABS_ANGLE_DEG, "degrees", np.degrees(1.0)),
                                     (trans, MAX_ABS_POSITION_M, "m", 1.0)):  # fmt: skip
        check_values(values[:, cols] * scale, path=path, limit=limit, unit=unit, names=[names[j] for j in cols],
                     kind="coordinate", axis_rows=False)  # fmt: skip
    rate, start, data, notes = _uniform(time, values, rate_hz, path)
    if "truncated" in header:
        notes.insert(0, header["truncated"])
    if in_degrees:
        notes.append("rotational columns converted from degrees to radians")
    return JointTrajectory(names, rate, data, start_time_s=start, source=path, notes=notes)


def read_trc(path: str | os.PathLike) -> MarkerRecording:
    """Markers of a ``.trc`` file in metres (``Units`` mm, cm or m), NaN for empty cells."""
    path = str(path)
    text = read_text(path)
    lines = text.splitlines()
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise InputError("not a .trc file (the first line is not 'PathFileType ...')", path=path)
    sep = "\t" if "\t" in lines[1] else ","
    keys = lines[1].split(sep)
    vals = lines[2].split(sep)
    meta = {k.strip(): v.strip() for k, v in zip(keys, vals)}
    try:
        rate = float(meta.get("DataRate", meta.get("CameraRate", "")))
        n_markers = int(meta["NumMarkers"])
        n_frames = int(meta["NumFrames"])
    except (KeyError, ValueError):
        raise InputError(
            "the header lacks DataRate, NumFrames or NumMarkers (line 3); the file is damaged", path=path
        ) from None
    rate = check_rate(rate, path=path, field="DataRate")
    unit = meta.get("Units", "mm").strip().lower()
    factor = LENGTH_FACTORS.get(unit)
    if factor is None:
        raise InputError(f"Units '{unit}' is not mm, cm or m", path=path, field="Units")
    label_cells = lines[3].split(sep)
    labels = [c.strip() for c in label_cells[2:] if c.strip()]
    if len(labels) != n_markers:
        raise InputError(
            f"{len(labels)} marker names on line 4 but NumMarkers={n_markers}", path=path, field="NumMarkers"
        )
    dup = sorted({n for n in labels if labels.count(n) > 1})
    if dup:
        raise InputError("the marker name appears twice; rename one", path=path, channel=dup[0])
    data_lines = [(i, ln) for i, ln in enumerate(lines[5:], start=6) if ln.strip()]
    if data_lines and cut_mid_line(text):
        # the last line has no line end: the file was cut short, maybe inside a number
        lineno = data_lines.pop()[0]
        msg = f"{path}: line {lineno} has no line end (the file was cut short) and was dropped"
        warnings.warn(msg, SynergyWarning, stacklevel=2)
    n_cols = 2 + 3 * n_markers
    arr = np.full((len(data_lines), n_cols), np.nan)
    for r, (lineno, ln) in enumerate(data_lines):
        cells = ln.rstrip("\r\n").split(sep)
        if len(cells) > n_cols and any(c.strip() for c in cells[n_cols:]):
            raise InputError(
                f"{len(cells)} values for {n_cols} columns (NumMarkers={n_markers}); a stray separator?",
                path=path,
                field=f"line {lineno}",
            )
        for j in range(min(n_cols, len(cells))):
            c = cells[j].strip()
            if c:
                try:
                    arr[r, j] = float(c)
                except ValueError:
                    raise InputError(f"'{c}' is not a number", path=path, field=f"line {lineno}") from None
    notes = []
    if arr.shape[0] < n_frames:
        msg = (
            f"{path}: the header promises NumFrames={n_frames} but the file holds {arr.shape[0]} frames "
            f"(it was cut short); the {arr.shape[0]} frames present were read"
        )
        notes.append(msg)
        warnings.warn(msg, SynergyWarning, stacklevel=2)
    if arr.shape[0] == 0:
        raise InputError("no frames after the header", path=path)
    xyz = arr[:, 2:].reshape(-1, n_markers, 3) * factor
    start = float(arr[0, 1]) if np.isfinite(arr[0, 1]) else 0.0
    start = check_number(start, path=path, field="Time", low=-MAX_ABS_TIME_S, high=MAX_ABS_TIME_S, unit="s")
    # empty cells are gaps (NaN); an infinite or absurd coordinate is damage
    check_values(xyz, path=path, limit=MAX_ABS_POSITION_M, unit="m", names=labels, rate_hz=rate, start_s=start,
                 kind="marker position", axis_rows=False)  # fmt: skip
    return MarkerRecording(labels, rate, xyz, start_time_s=start, source=path, notes=notes)


def _table_text(name: str, columns: list[str], time: np.ndarray, values: np.ndarray, in_degrees: bool) -> str:
    lines = [
        name,
        "version=1",
        f"nRows={time.size}",
        f"nColumns={len(columns) + 1}",
        f"inDegrees={'yes' if in_degrees else 'no'}",
        "endheader",
        "\t".join(["time"] + list(columns)),
    ]
    digits = time_digits(time)
    lines += [
        f"{t:.{digits}g}\t" + "\t".join(f"{v:.10g}" for v in row)
        for t, row in zip(time, np.reshape(values, (time.size, -1)))
    ]
    return "\n".join(lines) + "\n"


def write_mot(path: str | os.PathLike, traj: JointTrajectory, in_degrees: bool = True) -> None:
    """Write joint coordinates as a ``.mot`` (rotations in degrees when ``in_degrees``)."""
    values = traj.values.T.copy()
    if in_degrees:
        for j, n in enumerate(traj.names):
            if is_rotational(n):
                values[:, j] = np.rad2deg(values[:, j])
    write_text_atomic(path, _table_text("Coordinates", traj.names, traj.time_s, values, in_degrees))


def write_sto(path: str | os.PathLike, recording: Recording) -> None:
    """Write a :class:`Recording` (activations, excitations) as a ``.sto``."""
    write_text_atomic(
        path, _table_text("Storage", recording.channels, recording.time_s, recording.data.T, False)
    )


def write_trc(path: str | os.PathLike, markers: MarkerRecording) -> None:
    """Write markers as a ``.trc`` in millimetres (gaps as empty cells)."""
    n = markers.n_frames
    m = len(markers.labels)
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{os.path.basename(str(path))}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{markers.rate_hz:g}\t{markers.rate_hz:g}\t{n}\t{m}\tmm\t{markers.rate_hz:g}\t1\t{n}",
        "Frame#\tTime\t" + "\t".join(f"{lb}\t\t" for lb in markers.labels),
        "\t\t" + "\t".join(f"X{k + 1}\tY{k + 1}\tZ{k + 1}" for k in range(m)),
        "",
    ]
    mm = markers.positions * 1000.0
    t = markers.time_s
    for f in range(n):
        cells = [str(f + 1), f"{t[f]:.10g}"]
        cells += ["" if not np.isfinite(v) else f"{v:.10g}" for v in mm[f].ravel()]
        lines.append("\t".join(cells))
    write_text_atomic(path, "\n".join(lines) + "\n")
