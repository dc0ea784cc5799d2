"""MATLAB ``.mat`` files (versions 5 to 7) through :func:`scipy.io.loadmat`.

Recognised layouts, as top-level variables or as fields of one struct (the
only struct in the file, or the one named by ``variable=``):

* samples: ``data``, ``emg``, ``EMG``, ``signals``, ``samples``, ``values``
  or ``X`` (2-D, real);
* rate in Hz: ``fs``, ``Fs``, ``rate``, ``rate_hz``, ``srate``,
  ``sampling_rate``, ``SampleRate``, ``freq``; or else a ``time``/``t``
  vector (uniform, seconds);
* names: ``labels``, ``channels``, ``names``, ``channel_names``,
  ``muscles`` (cell array of strings or char matrix);
* optional ``units`` (cell array, V/mV/uV) and ``start_time_s``.

Orientation: the dimension whose length equals the number of names holds
the channels (rows if both do); without names, the shorter dimension does,
and channels are called ``ch1``, ``ch2``...

MATLAB 7.3 files are HDF5, which scipy does not read: re-save them with
``save(file, ..., '-v7')``.
"""

from __future__ import annotations

import io
import os

import numpy as np

from ..errors import InputError
from ..recording import Recording
from ._files import write_bytes_atomic
from .c3d import unit_to_volts
from .limits import (
    MAX_ABS_SAMPLE,
    MAX_ABS_TIME_S,
    check_array_size,
    check_number,
    check_rate,
    check_values,
    check_volts,
)
from .opensim import rate_from_times

DATA_KEYS = ("data", "emg", "EMG", "signals", "samples", "values", "X")
RATE_KEYS = ("fs", "Fs", "FS", "rate", "rate_hz", "srate", "sampling_rate", "SampleRate", "freq")
NAME_KEYS = ("labels", "channels", "names", "channel_names", "muscles", "Labels", "Channels")
TIME_KEYS = ("time", "t", "Time")


def _strings(value) -> list[str]:
    arr = np.asarray(value)
    if arr.dtype.kind in ("U", "S"):
        if arr.ndim == 0:
            return [str(arr)]
        return [str(s).strip() for s in arr.ravel()]
    if arr.dtype == object:
        out = []
        for item in arr.ravel():
            out += _strings(item)
        return out
    raise TypeError("not strings")


def _fields(obj) -> dict:
    if isinstance(obj, dict):
        return {k: v for k, v in obj.items() if not k.startswith("__")}
    arr = np.asarray(obj)
    if arr.dtype.names:
        rec = arr.ravel()[0]
        return {k: rec[k] for k in arr.dtype.names}
    return {}


def _is_struct(value) -> bool:
    arr = np.asarray(value)
    return arr.dtype.names is not None and arr.size >= 1


def _pick(fields: dict, keys: tuple[str, ...]):
    for k in keys:
        if k in fields:
            return k, fields[k]
    return None, None


def read_mat(
    path: str | os.PathLike,
    channels: list[str] | None = None,
    *,
    variable: str | None = None,
    rate_hz: float | None = None,
) -> Recording:
    """Read a recording from a ``.mat`` file (layouts in the module docstring), volts.

    Args:
        channels: keep only these channels (in this order).
        variable: name of the struct holding the fields, if not the only one.
        rate_hz: the rate in Hz when the file has neither a rate nor a time vector.
    """
    path = str(path)
    fields, where = _locate(_load(path), variable, path)
    data, names = _samples(fields, where, path)
    rate, start = _rate_and_start(fields, where, data.shape[1], rate_hz, path)
    units = _units(fields, data, names)
    # NaN marks a gap (MATLAB's missing value); infinity and absurd numbers are damage
    check_volts(data, names, units, path=path, rate_hz=rate, start_s=start)
    check_values(data, path=path, limit=MAX_ABS_SAMPLE, unit="", names=names, rate_hz=rate, start_s=start)
    rec = Recording(names, rate, data, start_time_s=start, source=path, units=units)
    return rec.select(channels) if channels is not None else rec


def _load(path: str) -> dict:
    """The variables of the file, or InputError saying what to do (HDF5, damaged, too large)."""
    from scipy.io import loadmat

    try:
        with open(path, "rb") as fh:
            head = fh.read(128)
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror or exc})", path=path) from None
    # loadmat's own message for HDF5 files does not say what to do
    if b"MATLAB 7.3" in head or head[:8] == b"\x89HDF\r\n\x1a\n":
        raise InputError(
            "this is a MATLAB 7.3 (HDF5) file, which cannot be read here; re-save it in MATLAB with "
            "save(filename, ..., '-v7')",
            path=path,
        )
    _check_declared_sizes(path)
    try:
        # squeeze_me: MATLAB's 1x1 scalars and 1xN cell arrays come out as scalars and vectors
        return loadmat(path, squeeze_me=True, struct_as_record=True, chars_as_strings=True)
    except NotImplementedError:
        raise InputError(
            "this MATLAB file version cannot be read (7.3/HDF5?); re-save it with save(filename, ..., '-v7')",
            path=path,
        ) from None
    except Exception as exc:  # scipy raises ValueError, TypeError, OSError... for damaged files
        raise InputError(f"not a readable MATLAB .mat file ({exc})", path=path) from None


def _locate(contents: dict, variable: str | None, path: str) -> tuple[dict, str]:
    """The fields holding the recording (top level or a struct's) and a phrase naming where they are."""
    fields = _fields(contents)
    where = "the file's variables"
    if variable is not None:
        if variable not in fields or not _is_struct(fields[variable]):
            from ..errors import unknown_name_message

            structs = [k for k, v in fields.items() if _is_struct(v)]
            raise InputError(unknown_name_message("struct", variable, structs), path=path)
        return _fields(fields[variable]), f"struct '{variable}'"
    if _pick(fields, DATA_KEYS)[0] is None:
        structs = [k for k, v in fields.items() if _is_struct(v)]
        if len(structs) == 1:
            return _fields(fields[structs[0]]), f"struct '{structs[0]}'"
        if len(structs) > 1:
            raise InputError(
                f"several structs ({', '.join(structs)}) and no data variable; say which with variable=",
                path=path,
            )
    return fields, where


def _samples(fields: dict, where: str, path: str) -> tuple[np.ndarray, list[str]]:
    """The ``(n_channels, n_samples)`` matrix and the channel names."""
    dkey, data = _pick(fields, DATA_KEYS)
    if dkey is None:
        raise InputError(
            f"no data matrix in {where} (looked for {', '.join(DATA_KEYS)}); found: "
            f"{', '.join(fields) or 'nothing'}",
            path=path,
        )
    data = np.asarray(data)
    if data.dtype.kind not in "fiub" or data.ndim not in (1, 2):
        raise InputError(f"'{dkey}' is not a real 1-D or 2-D numeric matrix", path=path, field=dkey)
    data = np.atleast_2d(data.astype(float))
    nkey, names_raw = _pick(fields, NAME_KEYS)
    names = None
    if nkey is not None:
        try:
            names = _strings(names_raw)
        except TypeError:
            raise InputError("the channel names are not strings", path=path, field=nkey) from None
    # both layouts are common (EMG toolboxes write samples x channels); the names decide
    if names is not None:
        if data.shape[0] == len(names):
            pass
        elif data.shape[1] == len(names):
            data = data.T
        else:
            raise InputError(
                f"{len(names)} names for a {data.shape[0]} x {data.shape[1]} matrix; one name per channel",
                path=path,
                field=nkey,
            )
    else:
        if data.shape[0] > data.shape[1]:
            data = data.T
        names = [f"ch{i + 1}" for i in range(data.shape[0])]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError("the channel name appears more than once", path=path, channel=dup[0])
    return data, names


def _rate_and_start(
    fields: dict, where: str, n_samples: int, rate_hz: float | None, path: str
) -> tuple[float, float]:
    """The rate (Hz) from a rate variable, a uniform time vector or ``rate_hz``; the start (s)."""
    rkey, rate = _pick(fields, RATE_KEYS)
    tkey, time = _pick(fields, TIME_KEYS)
    start = 0.0
    if rkey is not None:
        try:
            rate = float(np.asarray(rate, dtype=float).ravel()[0])
        except (TypeError, ValueError, IndexError):
            raise InputError("the rate is not a number", path=path, field=rkey) from None
    elif tkey is not None:
        try:
            time = np.asarray(time, dtype=float).ravel()
        except (TypeError, ValueError):
            raise InputError("the time vector is not numbers", path=path, field=tkey) from None
        if not np.all(np.isfinite(time)):
            raise InputError("the time vector holds NaN or infinity", path=path, field=tkey)
        if time.size != n_samples or time.size < 2:
            raise InputError(f"{time.size} times for {n_samples} samples", path=path, field=tkey)
        dt = np.diff(time)
        step = float(np.median(dt))
        if step <= 0 or np.any(np.abs(dt - step) > max(0.01 * step, 1e-9)):
            raise InputError("the time vector is not uniform; resample the data first", path=path, field=tkey)
        rate = rate_from_times(time)
        start = float(time[0])
    elif rate_hz is not None:
        rate = float(rate_hz)
    else:
        raise InputError(
            f"no sampling rate in {where} (looked for {', '.join(RATE_KEYS)} or a time vector); give rate_hz",
            path=path,
        )
    rate = check_rate(rate, path=path, field=rkey or tkey or "rate_hz")
    if rate_hz is not None and abs(rate_hz - rate) > 1e-6 * rate:
        raise InputError(f"the file says {rate:g} Hz but rate_hz={rate_hz:g} Hz was asked", path=path)
    if "start_time_s" in fields:
        start = _scalar_field(fields["start_time_s"], "start_time_s", path)
    check_number(start, path=path, field="start_time_s", low=-MAX_ABS_TIME_S, high=MAX_ABS_TIME_S, unit="s")
    return rate, start


def _units(fields: dict, data: np.ndarray, names: list[str]) -> list[str]:
    """Each channel's unit; channels in mV or uV are converted to volts in place."""
    units = ["V"] * len(names)
    if "units" in fields:
        try:
            units_in = _strings(fields["units"])
        except TypeError:
            units_in = []
        if len(units_in) == 1:
            units_in = units_in * len(names)
        if len(units_in) == len(names):
            for i, u in enumerate(units_in):
                f = unit_to_volts(u)
                if f is not None:
                    data[i] *= f
            units = units_in
    return units


def _scalar_field(value, name: str, path: str) -> float:
    """A real scalar of the file (``start_time_s``); InputError when text, empty or not one number."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu" or arr.size != 1:
        shown = repr(arr.tolist())[:30] if arr.size else "empty"
        raise InputError(f"is {shown}; it must be one number (seconds)", path=path, field=name)
    return float(arr.ravel()[0])


def _check_declared_sizes(path: str) -> None:
    """Refuse, before loading, variables whose declared size exceeds the memory budget (a compressed file
    can declare a matrix far larger than itself)."""
    from scipy.io import whosmat

    try:
        variables = whosmat(path)
    except Exception:  # a damaged file: loadmat below says so in its own words
        return
    for name, shape, _ in variables:
        check_array_size(float(np.prod([float(d) for d in shape])), path=path, what=f"variable '{name}'")


def write_mat(path: str | os.PathLike, recording: Recording) -> None:
    """Write ``data`` (channels x samples, volts), ``fs`` (Hz), ``labels``, ``units``, ``start_time_s``."""
    from scipy.io import savemat

    labels = np.empty(len(recording.channels), dtype=object)
    labels[:] = list(recording.channels)
    units = np.empty(len(recording.channels), dtype=object)
    units[:] = ["V"] * len(recording.channels)
    buf = io.BytesIO()
    savemat(
        buf,
        {
            "data": recording.data,
            "fs": float(recording.rate_hz),
            "labels": labels,
            "units": units,
            "start_time_s": float(recording.start_time_s),
        },
        do_compression=True,
    )
    write_bytes_atomic(path, buf.getvalue())
