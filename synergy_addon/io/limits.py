"""Plausibility limits of the readers, and the checks every reader shares.

A number a file declares (a rate, a count, a scale, a frame time) or holds
(a voltage, a marker position, a joint angle) is refused when it lies
outside what the format allows or what a body in a laboratory can produce.
Each refusal is one :class:`~synergy_addon.errors.InputError` sentence naming
the file, the field or channel, the value and the allowed range. Why each
limit is where it is: ``docs/errors.md``.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError

# Rates, Hz. EMG amplifiers sample at 1-4 kHz, force plates and DAQs at up to
# 10-20 kHz, the fastest motion-capture cameras at about 10 kHz: 100 kHz
# leaves a factor of 5 above any of them and refuses 1e300 Hz.
MAX_RATE_HZ = 100_000.0
# A sample every 100 s is the slowest a recording of movement can mean.
MIN_RATE_HZ = 0.01
# Volts on a channel whose unit is a voltage: analog-to-digital converters of
# EMG systems span +-10 V at most, so 100 V is already ten times the range.
MAX_ABS_VOLTS = 100.0
# Any other analog sample (force-plate newtons, N.mm moments reach 1e5).
MAX_ABS_SAMPLE = 1e9
# Marker and root positions, metres: a capture volume is under 100 m across.
MAX_ABS_POSITION_M = 1_000.0
# Joint angles, degrees: unwrapped angles of a long spin stay far below 1e5
# (280 turns); 1e300 degrees is a damaged file.
MAX_ABS_ANGLE_DEG = 1e5
# Times, seconds: a start time may be an absolute clock (1e9 s is 2001 in Unix time).
MAX_ABS_TIME_S = 1e10
# Arrays a reader or a setting may make: 2 GiB of float64 (the machine the
# tool targets has 8 GiB or more; a run also needs copies).
MAX_ARRAY_BYTES = 2 * 1024**3
# Simulation steps in one replayed window (dt 1 ms for 200 s, or 0.1 ms for 20 s):
# the optimisation simulates the window hundreds of times.
MAX_SIMULATION_STEPS = 200_000


def _range_text(low: float, high: float, unit: str) -> str:
    return f"{low:g} to {high:g} {unit}".rstrip()


def check_number(
    value, *, path, field: str, low: float, high: float, unit: str = "", what: str = "", integer: bool = False
) -> float:
    """``value`` as a float (an int when ``integer``), or InputError naming ``field`` and the range."""
    what = what or f"{field} "
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise InputError(
            f"{what}is {value!r}, not a number; it must be {_range_text(low, high, unit)}",
            path=path,
            field=field,
        ) from None
    if not math.isfinite(x) or not low <= x <= high or (integer and x != int(x)):
        kind = "a whole number " if integer else ""
        raise InputError(
            f"{what}is {value!r}; it must be {kind}from {_range_text(low, high, unit)}",
            path=path,
            field=field,
        )
    return int(x) if integer else x


def check_rate(rate_hz, *, path, field: str) -> float:
    """A sampling or frame rate in Hz within ``MIN_RATE_HZ``..``MAX_RATE_HZ``."""
    return check_number(rate_hz, path=path, field=field, low=MIN_RATE_HZ, high=MAX_RATE_HZ, unit="Hz")


def check_values(
    values: np.ndarray,
    *,
    path,
    limit: float,
    unit: str,
    names: list[str] | None = None,
    rate_hz: float | None = None,
    start_s: float = 0.0,
    kind: str = "sample",
    axis_rows: bool = True,
    gaps: bool = True,
) -> None:
    """Refuse infinite values, values beyond ``limit`` and (unless ``gaps``) NaN.

    ``values`` is ``(n_channels, n_samples)`` when ``axis_rows`` (channel
    ``names[i]`` is row ``i``), else ``(n_frames, n_channels, ...)``. The
    message names the channel, the sample's time or frame, the value and
    the limit.
    """
    arr = np.asarray(values, dtype=float)
    if arr.size == 0:
        return
    bad = np.isinf(arr) | (np.abs(np.nan_to_num(arr, nan=0.0)) > limit)
    if not gaps:
        bad |= np.isnan(arr)
    if not bad.any():
        return
    idx = tuple(int(i) for i in np.argwhere(bad)[0])
    if axis_rows:
        channel, sample = idx[0], idx[1] if len(idx) > 1 else 0
    else:
        sample, channel = idx[0], idx[1] if len(idx) > 1 else 0
    name = names[channel] if names and channel < len(names) else f"#{channel + 1}"
    value = float(arr[idx])
    where = {"frame": sample} if rate_hz is None else {"time_s": start_s + sample / rate_hz}
    if np.isnan(value):
        msg = f"{kind} {sample + 1} is empty or NaN, and this format has no gaps; fill or remove it"
    else:
        msg = f"a {kind} of {value:g} {unit} is outside -{limit:g} to {limit:g} {unit}; the file is damaged or its unit is wrong"
    raise InputError(msg, path=path, channel=name, **where)


def check_volts(
    data: np.ndarray, names: list[str], units: list[str], *, path, rate_hz: float, start_s: float
) -> None:
    """Refuse channels whose unit is a voltage and that exceed ``MAX_ABS_VOLTS`` (data already in volts)."""
    from .c3d import unit_to_volts

    rows = [i for i, u in enumerate(units) if i < len(data) and unit_to_volts(u) is not None]
    if not rows:
        return
    try:
        check_values(
            data[rows], path=path, limit=MAX_ABS_VOLTS, unit="V", names=[names[i] for i in rows],
            rate_hz=rate_hz, start_s=start_s,
        )  # fmt: skip
    except InputError as exc:
        raise InputError(
            exc.message + " (if the numbers are in mV or uV, say so in the unit)",
            path=path, channel=exc.channel, time_s=exc.time_s,
        ) from None  # fmt: skip


def check_array_size(n_items: float, *, path, what: str, bytes_per_item: int = 8, hint: str = "") -> None:
    """Refuse making an array of ``n_items`` above ``MAX_ARRAY_BYTES``, saying the estimated size."""
    size = float(n_items) * bytes_per_item
    if size > MAX_ARRAY_BYTES:
        raise InputError(
            f"{what} would hold {n_items:.3g} values ({size / 1024**3:.3g} GiB), more than the "
            f"{MAX_ARRAY_BYTES / 1024**3:g} GiB allowed{'; ' + hint if hint else ''}",
            path=path,
        )


def check_envelope_rate(recording, target_rate_hz: float | None) -> None:
    """Refuse an envelope rate above the recording's: resampling up adds samples, not information.

    The refusal gives the estimated size of the resampled envelopes.
    """
    if target_rate_hz is None:
        return
    path = recording.source or None
    rate = float(recording.rate_hz)
    target = check_rate(target_rate_hz, path=path, field="target_rate_hz")
    if target > rate * (1 + 1e-9):
        n = recording.data.shape[0] * recording.data.shape[1] * target / rate
        raise InputError(
            f"the envelope rate {target:g} Hz is above the recording's {rate:g} Hz: the envelopes would hold "
            f"{n:.3g} samples ({8 * n / 1024**2:.3g} MiB) and no more information; choose at most {rate:g} Hz "
            "(the paper uses 100 Hz)",
            path=path,
            field="target_rate_hz",
        )


def check_simulation_budget(
    duration_s: float, timestep_s: float, *, path=None, field: str = "solve.timestep_s"
) -> None:
    """Refuse a replayed window of more than ``MAX_SIMULATION_STEPS`` steps, with the estimate."""
    steps = float(duration_s) / float(timestep_s)
    if not math.isfinite(steps) or steps > MAX_SIMULATION_STEPS:
        raise InputError(
            f"replaying {duration_s:g} s at a time step of {timestep_s:g} s takes {steps:.3g} simulation steps "
            f"per evaluation, more than the {MAX_SIMULATION_STEPS} allowed; use a larger time step or a "
            "shorter trial window",
            path=path,
            field=field,
        )
