"""Tables of joint coordinates (OpenSim ``.mot``/``.sto``, CSV) with the file's own column names.

:func:`read_motion_table` reads them with rotations in radians: by the
``.mot`` header's ``inDegrees``, by a declared unit (``[motion] units``), which
overrides the file, or for an undeclared CSV by a guess that says so.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import InputError, SynergyWarning
from ..recording import JointTrajectory


def read_motion_table(
    path: str | os.PathLike,
    *,
    units: str = "auto",
    rate_hz: float = 0.0,
    degree_columns: tuple[str, ...] = (),
) -> JointTrajectory:
    """A ``.mot``/``.sto``/CSV table with the file's own column names, rotations in radians.

    ``units``: ``"auto"`` (the ``.mot`` header's ``inDegrees``; for CSV a guess, warned),
    ``"deg"`` or ``"rad"`` (overrides the file). ``rate_hz`` (Hz) where there is no time
    column. ``degree_columns`` are converted with the rotations (columns mapped to DoF).
    """
    from ..io.opensim import is_rotational, read_mot
    from ..io.plain_csv import read_table_text

    path = Path(path)
    if path.suffix.lower() in (".mot", ".sto"):
        traj = read_mot(path, rate_hz=rate_hz or None)
        in_file_deg = any("degrees" in note.lower() for note in traj.notes)
        if units == "rad" and in_file_deg:
            # the reader converted by the file's inDegrees flag; the config says they are radians
            traj = _scale_rotations(
                traj, 180.0 / np.pi, f'{path.name}: [motion] units = "rad" overrides inDegrees'
            )
        elif units == "deg" and not in_file_deg:
            traj = _scale_rotations(
                traj, np.pi / 180.0, f'{path.name}: [motion] units = "deg": rotations converted'
            )
        return traj
    names, table = read_table_text(path)
    lowered = [n.strip().lower() for n in names]
    time_col = next(
        (i for i, n in enumerate(lowered) if n in ("time", "t", "time_s", "time (s)", "seconds")), None
    )
    if time_col is None:
        if not rate_hz:
            raise InputError(
                "the motion table has no time column; set [motion] rate_hz (Hz) or add a 'time' column",
                path=path,
            )
        rate, t0, cols = rate_hz, 0.0, list(range(len(names)))
    else:
        t = table[:, time_col]
        if t.size < 2 or not np.all(np.diff(t) > 0):
            raise InputError("the time column must increase", path=path, field=names[time_col])
        rate, t0 = rate_hz or 1.0 / float(np.median(np.diff(t))), float(t[0])
        cols = [i for i in range(len(names)) if i != time_col]
    values = table[:, cols].T.copy()
    col_names = [names[i].strip() for i in cols]
    degrees = units == "deg" or (units == "auto" and _guess_degrees(values, col_names, path))
    if degrees:
        for k, n in enumerate(col_names):
            if is_rotational(n) or n in degree_columns:
                values[k] = np.deg2rad(values[k])
    return JointTrajectory(col_names, rate, values, start_time_s=t0, source=str(path))


def _guess_degrees(values: np.ndarray, names: list[str], path) -> bool:
    """Whether undeclared rotations look like degrees (any above 2 pi), said in a warning."""
    from ..io.opensim import is_rotational

    rot = [i for i, n in enumerate(names) if is_rotational(n)]
    big = bool(rot) and float(np.nanmax(np.abs(values[rot]))) > 2.0 * np.pi
    warnings.warn(
        f"{path}: the angle unit is not declared; the values look like {'degrees' if big else 'radians'}. "
        'Set [motion] units = "deg" or "rad" to be sure.',
        SynergyWarning,
        stacklevel=3,
    )
    return big


def _scale_rotations(traj: JointTrajectory, factor: float, note: str) -> JointTrajectory:
    """The rotational columns times ``factor``, with ``note`` added."""
    from ..io.opensim import is_rotational

    values = traj.values.copy()
    for i, n in enumerate(traj.names):
        if is_rotational(n):
            values[i] = values[i] * factor
    return replace(traj, values=values, notes=[*traj.notes, note])
