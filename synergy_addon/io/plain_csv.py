"""Plain delimited text: one header row of names, then one row per sample.

The separator (comma, semicolon or tab) is taken from the header row. The
time column is the one named ``time_column``, or else the first whose name
is ``time``, ``t``, ``time (s)``, ``time_s``, ``seconds`` or ``Time (s)``
(ignoring case); without one, ``rate_hz`` must be given. Times must be
uniform (to 1% of the step, or 1e-9 s): the first row that is not raises an
:class:`InputError` naming it. Values are taken as volts unless the column
name ends in a unit in brackets, e.g. ``Biceps (mV)``, ``Biceps [uV]``.
"""

from __future__ import annotations

import os
import re
import warnings

import numpy as np

from ..errors import InputError, SynergyWarning, unknown_name_message
from ..recording import Recording
from ._files import cut_mid_line, read_text, time_digits, write_text_atomic
from .c3d import unit_to_volts
from .limits import MAX_ABS_SAMPLE, check_rate, check_values, check_volts
from .opensim import rate_from_times

TIME_NAMES = ("time", "t", "time (s)", "time(s)", "time_s", "time [s]", "seconds", "sec", "times")
_UNIT_SUFFIX = re.compile(r"^(.*?)\s*[\(\[]\s*([^\)\]]+)\s*[\)\]]\s*$")


def _separator(line: str) -> str:
    counts = {sep: line.count(sep) for sep in ("\t", ";", ",")}
    sep = max(counts, key=counts.get)
    return sep if counts[sep] else ","


def _parse_rows(
    lines: list[str],
    sep: str,
    n_cols: int,
    path: str,
    first_line: int,
    notes: list[str] | None = None,
    names: list[str] | None = None,
    cut_last: bool = False,
) -> np.ndarray:
    if (
        lines
        and (cut_last or len(lines[-1].split(sep)) < n_cols)
        and all(len(ln.split(sep)) >= n_cols for ln in lines[:-1])
    ):
        # a file cut short mid-row: keep the complete rows
        msg = (
            f"{path}: the last row ({first_line + len(lines) - 1}) is incomplete (the file was cut short); "
            f"the {len(lines) - 1} complete rows were read"
        )
        warnings.warn(msg, SynergyWarning, stacklevel=4)
        if notes is not None:
            notes.append(msg)
        lines = lines[:-1]
    out = np.full((len(lines), n_cols), np.nan)
    for i, line in enumerate(lines):
        cells = line.split(sep)
        if len(cells) < n_cols:
            raise InputError(
                f"{len(cells)} values for {n_cols} columns; every row needs one value per column",
                path=path,
                field=f"row {first_line + i}",
            )
        if len(cells) > n_cols and any(c.strip() for c in cells[n_cols:]):
            # a stray separator would shift every later value into the next channel
            raise InputError(
                f"{len(cells)} values for {n_cols} columns (a stray '{sep}' in the row?); every row needs one "
                "value per column",
                path=path,
                field=f"row {first_line + i}",
            )
        for j in range(n_cols):
            c = cells[j].strip()
            if c == "" or c.lower() in ("nan", "na", "n/a"):
                continue
            try:
                # semicolon files come from locales that write decimal commas
                out[i, j] = float(c.replace(",", ".")) if sep == ";" else float(c)
            except ValueError:
                name = names[j] if names and j < len(names) else f"column {j + 1}"
                raise InputError(
                    f"'{c}' is not a number", path=path, channel=name, field=f"row {first_line + i}"
                ) from None
    return out


def read_table_text(path: str | os.PathLike, notes: list[str] | None = None) -> tuple[list[str], np.ndarray]:
    """Header names and a ``(n_rows, n_columns)`` float array (NaN in empty cells).

    A last row cut short is dropped with a warning (and a sentence in ``notes``).
    """
    path = str(path)
    text = read_text(path)
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError("the file is empty", path=path)
    sep = _separator(lines[0])
    names = [c.strip().strip('"') for c in lines[0].split(sep)]
    while names and not names[-1]:
        names.pop()
    if not names:
        raise InputError("the header row holds no column names", path=path, field="row 1")
    # a file without a header would silently lose its first sample as "names"
    try:
        [float(n) for n in names]
        raise InputError(
            "the first row holds numbers, not column names; add a header row of channel names",
            path=path,
            field="row 1",
        )
    except ValueError:
        pass
    empty = [i + 1 for i, n in enumerate(names) if not n]
    if empty:
        raise InputError(f"column {empty[0]} has no name in the header row", path=path, field="row 1")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(
            f"column name '{dup[0]}' appears more than once in the header; give each column its own name",
            path=path,
            channel=dup[0],
        )
    # a last row without its line end may have lost digits: it is dropped, with a warning
    cut = cut_mid_line(text) and len(lines) > 1 and text.splitlines()[-1] == lines[-1]
    values = _parse_rows(lines[1:], sep, len(names), path, 2, notes, names, cut)
    return names, values


def read_plain_csv(
    path: str | os.PathLike,
    rate_hz: float | None = None,
    time_column: str | None = None,
    columns: list[str] | None = None,
) -> Recording:
    """Read named columns of a delimited text file as a :class:`Recording` (volts).

    Args:
        rate_hz: sampling rate in Hz when there is no time column.
        time_column: name of the time column (seconds); auto-detected if None.
        columns: the columns to take, in this order (default: all but time).
    """
    path = str(path)
    notes: list[str] = []
    names, values = read_table_text(path, notes)
    if values.shape[0] == 0:
        raise InputError("the file has a header but no samples", path=path)
    t_idx = None
    if time_column is not None:
        if time_column not in names:
            raise InputError(unknown_name_message("time column", time_column, names), path=path)
        t_idx = names.index(time_column)
    else:
        for i, n in enumerate(names):
            if n.strip().lower() in TIME_NAMES:
                t_idx = i
                break
    start = 0.0
    if t_idx is not None:
        t = values[:, t_idx]
        rate, start = _uniform_rate(t, path, names[t_idx])
        if rate_hz is not None and abs(rate_hz - rate) > 1e-6 * rate:
            raise InputError(
                f"the time column gives {rate:g} Hz but rate_hz={rate_hz:g} Hz was asked; leave rate_hz out or fix the file",
                path=path,
                channel=names[t_idx],
            )
    elif rate_hz is None:
        raise InputError(
            "no time column (named 'time', 't' or 'Time (s)') and no rate given; give the sampling rate "
            "(rate_hz) or the name of the time column",
            path=path,
        )
    else:
        rate = float(rate_hz)
    rate = check_rate(rate, path=path, field="rate_hz" if t_idx is None else names[t_idx])
    data_names = [n for i, n in enumerate(names) if i != t_idx]
    if columns is not None:
        for c in columns:
            if c not in data_names:
                raise InputError(unknown_name_message("column", c, data_names), path=path)
        data_names = list(columns)
    rows = [names.index(n) for n in data_names]
    data = values[:, rows].T.copy()
    channels, units = [], []
    for i, n in enumerate(data_names):
        m = _UNIT_SUFFIX.match(n)
        unit = "V"
        if m and unit_to_volts(m.group(2)) is not None:
            unit = m.group(2).strip()
            data[i] *= unit_to_volts(unit)
            n = m.group(1)
        channels.append(n)
        units.append(unit)
    # empty and NaN cells are gaps; infinite or absurd numbers are damage
    check_volts(
        data, channels, [u if u != "V" else "" for u in units], path=path, rate_hz=rate, start_s=start
    )
    check_values(data, path=path, limit=MAX_ABS_SAMPLE, unit="V", names=channels, rate_hz=rate, start_s=start)
    for i, n in enumerate(channels):
        bad = np.isnan(data[i])
        if bad.any():
            first = int(np.argmax(bad))
            msg = (
                f"{path}: column '{n}' has {int(bad.sum())} empty or NaN cells, the first in row {first + 2}"
            )
            notes.append(msg)
            warnings.warn(msg, SynergyWarning, stacklevel=2)
    return Recording(channels, rate, data, start_time_s=start, source=path, units=units, notes=notes)


def _uniform_rate(t: np.ndarray, path: str, name: str) -> tuple[float, float]:
    """Rate and start of a uniform time column; InputError naming the first bad row."""
    if not np.all(np.isfinite(t)):
        row = int(np.argmax(~np.isfinite(t))) + 2
        raise InputError("empty, NaN or infinite time cell", path=path, channel=name, field=f"row {row}")
    if t.size < 2:
        raise InputError(
            "a single sample: the rate cannot be read from the time column", path=path, channel=name
        )
    dt = np.diff(t)
    step = float(np.median(dt))
    if step <= 0:
        raise InputError("time does not increase", path=path, channel=name)
    bad = np.abs(dt - step) > max(0.01 * step, 1e-9)
    if bad.any():
        k = int(np.argmax(bad))
        raise InputError(
            f"the time step is not uniform: {dt[k]:.6g} s between rows {k + 2} and {k + 3} where the "
            f"step is {step:.6g} s; resample the file to a uniform rate",
            path=path,
            channel=name,
            field=f"row {k + 3}",
            time_s=float(t[k + 1]),
        )
    return rate_from_times(t), float(t[0])


def write_csv(
    path: str | os.PathLike,
    names: list[str],
    data: np.ndarray,
    rate_hz: float,
    start_time_s: float = 0.0,
) -> None:
    """Write ``data`` ``(n_channels, n_samples)`` with a leading ``time`` column (s).

    Numbers are written with 9 significant digits (float32-exact round trip
    at least); the file is replaced atomically.
    """
    data = np.atleast_2d(np.asarray(data, dtype=float))
    if data.shape[0] != len(names):
        raise InputError(f"{len(names)} names for {data.shape[0]} rows of data", path=path)
    if rate_hz <= 0:
        raise InputError(f"rate must be positive, got {rate_hz} Hz", path=path)
    t = start_time_s + np.arange(data.shape[1]) / rate_hz
    header = ",".join(["time"] + [str(n) for n in names])
    lines = [header]
    # the time column gets the digits a late start needs (t = 1e9 s at 100 Hz), the samples 9
    digits = time_digits(t)
    lines += [f"{ti:.{digits}g}," + ",".join(f"{v:.9g}" for v in row) if row.size else f"{ti:.{digits}g}"
              for ti, row in zip(t, data.T)]  # fmt: skip
    write_text_atomic(path, "\n".join(lines) + "\n")
