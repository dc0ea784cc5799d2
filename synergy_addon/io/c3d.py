"""C3D reader and writer in plain numpy (no compiled dependency to bundle).

The format (https://www.c3d.org, "The C3D File Format User Guide") is a
512-byte header, a parameter section of groups and parameters, and a data
section of frames. Each frame holds the 3D points (X, Y, Z and a residual
word) followed by ``ANALOG:RATE / POINT:RATE`` samples of every analog
channel. Numbers are stored as 16-bit integers (``POINT:SCALE > 0``) or
32-bit floats (``POINT:SCALE < 0``) in the byte order of the processor
written in the parameter section: Intel (little-endian), DEC (little-endian
integers, VAX floats) or MIPS/SGI (big-endian).

Conversions done here: analog samples become
``(raw - OFFSET) * SCALE * GEN_SCALE`` and then volts according to
``ANALOG:UNITS`` (V, mV, uV/µV; other units are kept as they are with a
:class:`~synergy_addon.errors.SynergyWarning`); points become metres from
``POINT:UNITS`` (mm, cm, m); a negative residual marks a gap (NaN).

The numbers and the parameter section are decoded in ``_c3d_params``, the
frames located in ``_c3d_layout``; ``c3d_write`` writes files.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, SynergyWarning
from ..recording import Event, MarkerRecording, Recording
from ._c3d_layout import _Layout, _layout, _param_numbers, _param_scalar
from ._c3d_params import (
    _PROCESSOR_NAMES,
    PROCESSOR_DEC,
    PROCESSOR_INTEL,
    PROCESSOR_MIPS,
    C3DParameter,
    _Codec,
    _dec_to_ieee,
    _decode_text,
    _get,
    _joined,
    _parse_parameters,
    _scalar,
    _unique,
)
from ._files import note
from .limits import (
    MAX_ABS_POSITION_M,
    MAX_ABS_SAMPLE,
    MAX_ABS_TIME_S,
    check_values,
    check_volts,
)

__all__ = [
    "LENGTH_FACTORS",
    "OTHER_UNITS",
    "PROCESSOR_DEC",
    "PROCESSOR_INTEL",
    "PROCESSOR_MIPS",
    "VOLT_FACTORS",
    "_PROCESSOR_NAMES",
    "C3DFile",
    "C3DParameter",
    "_dec_to_ieee",
    "read_c3d",
    "unit_to_volts",
]

# Factors to volts; keys are lower-cased with the micro sign folded to "u".
VOLT_FACTORS = {"v": 1.0, "volt": 1.0, "volts": 1.0, "mv": 1e-3, "uv": 1e-6, "nv": 1e-9, "kv": 1e3}
# Units of channels that are not voltages (force plates, accelerometers): kept as
# they are without a warning, since nothing about them is unexpected.
OTHER_UNITS = {
    "n",
    "nt",
    "kn",
    "nm",
    "n.m",
    "n*m",
    "nmm",
    "n.mm",
    "n*mm",
    "ntmm",
    "mm",
    "cm",
    "m",
    "deg",
    "rad",
    "g",
    "m/s2",
    "m/s^2",
    "mm/s2",
    "deg/s",
    "rad/s",
    "%",
    "kg",
    "pa",
    "kpa",
    "w",
    "s",
}
LENGTH_FACTORS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "dm": 0.1, "in": 0.0254}


@dataclass
class C3DFile:
    """What :func:`read_c3d` returns.

    Attributes:
        markers: 3D points in metres, NaN in gaps (empty when the file has none).
        analogs: every analog channel, converted to volts where the unit allows.
        events: the EVENT group's events (or the header's when there is none).
        parameters: ``{"GROUP": {"NAME": C3DParameter}}``.
        notes: what the reader changed or skipped.
        analog_descriptions: ANALOG:DESCRIPTIONS, one per analog channel.
        processor: "Intel", "DEC" or "MIPS".
        source: the file path.
    """

    markers: MarkerRecording
    analogs: Recording | None
    events: list[Event]
    parameters: dict[str, dict[str, C3DParameter]]
    notes: list[str] = field(default_factory=list)
    processor: str = "Intel"
    source: str = ""
    analog_descriptions: list[str] = field(default_factory=list)

    def parameter(self, group: str, name: str, default: Any = None) -> Any:
        """Value of ``GROUP:NAME`` or ``default`` when it is absent."""
        p = self.parameters.get(group.upper(), {}).get(name.upper())
        return default if p is None else p.value


def _unit_key(unit: str) -> str:
    return unit.strip().lower().replace("µ", "u").replace("μ", "u")


def unit_to_volts(unit: str) -> float | None:
    """Factor that turns a sample in ``unit`` into volts, or None if not a voltage."""
    return VOLT_FACTORS.get(_unit_key(unit))


# ---------------------------------------------------------------- reader


def read_c3d(path: str | os.PathLike) -> C3DFile:
    """Read a C3D file: markers in metres, analog channels in volts, events.

    Every count, offset, rate and scale of the header and the parameters is
    checked against the other copies the file holds and against
    :mod:`~synergy_addon.io.limits`; samples and positions too.

    Raises:
        InputError: not a C3D file, unknown processor, damaged parameters,
            header and parameters that contradict each other, values out of range.
    Warns:
        SynergyWarning: truncated data block (the frames present are read),
            unknown analog units, duplicate labels.
    """
    path = str(path)
    try:
        buf = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror or exc})", path=path) from None
    if len(buf) < 512 + 4:
        raise InputError(
            f"{len(buf)} bytes is too short for a C3D file (header alone is 512 bytes)", path=path
        )
    param_block = buf[0]
    if buf[1] != 0x50 or param_block < 2:
        raise InputError(
            "not a C3D file (the second byte of the header is not 0x50); check the file type", path=path
        )
    pstart = (param_block - 1) * 512
    if pstart + 4 > len(buf):
        raise InputError(
            f"the header puts the parameter section at block {param_block}, past the end of the "
            f"{len(buf)}-byte file; the file is damaged or cut short",
            path=path,
        )
    processor = buf[pstart + 3]
    if processor not in _PROCESSOR_NAMES:
        raise InputError(
            f"unknown processor type {processor} in the parameter section (expected 84 Intel, 85 DEC or "
            "86 MIPS); the file is damaged or not a C3D file",
            path=path,
        )
    codec = _Codec(processor)
    params, notes = _parse_parameters(buf, pstart, codec, path)
    lay = _layout(buf, params, codec, path, notes)
    # a view of the file's words: each part is decoded to float64 on its own,
    # so a long recording is never held twice in double precision
    raw = np.frombuffer(
        buf,
        dtype=codec.word_dtype(lay.is_float),
        count=lay.n_frames * lay.frame_words,
        offset=lay.data_offset,
    ).reshape(lay.n_frames, lay.frame_words)
    n_points = lay.n_points
    markers = _points(
        codec.decode(raw[:, : 4 * n_points], lay.is_float),
        params,
        n_points,
        lay.scale,
        lay.is_float,
        lay.point_rate,
        lay.first_frame,
        path,
        notes,
    )
    analogs = None
    if lay.n_analog:
        analogs = _analogs(raw[:, 4 * n_points :], codec, params, lay, path, notes)
    events = _events(params, buf, codec, path, notes)
    markers.events = list(events)
    markers.notes = list(notes)
    if analogs is not None:
        analogs.events = list(events)
        analogs.notes = list(notes) + analogs.notes
    n_analog = lay.n_analog
    descriptions = [str(x) for x in _joined(params, "ANALOG", "DESCRIPTIONS")][:n_analog]
    descriptions += [""] * (n_analog - len(descriptions))
    return C3DFile(markers, analogs, events, params, notes, _PROCESSOR_NAMES[processor], path, descriptions)


def _points(raw, params, n_points, scale, is_float, rate, first_frame, path, notes) -> MarkerRecording:
    n_frames = raw.shape[0]
    labels = [str(x) for x in _joined(params, "POINT", "LABELS")][:n_points]
    labels += [f"POINT{i + 1}" for i in range(len(labels), n_points)]
    labels = [lb if lb else f"POINT{i + 1}" for i, lb in enumerate(labels)]
    labels = _unique(labels, "point", path, notes)
    pts = raw[:, : 4 * n_points].reshape(n_frames, n_points, 4)
    xyz = pts[:, :, :3].copy()
    if not is_float:
        xyz *= scale
    # the residual word: high byte camera mask, low byte residual; -1 means invalid
    residual = pts[:, :, 3]
    # NaN residuals (seen in some float files) count as invalid too
    invalid = ~(residual >= 0)
    xyz[invalid] = np.nan
    unit = str(_get(params, "POINT", "UNITS", "mm") or "mm").strip().lower()
    factor = LENGTH_FACTORS.get(unit)
    if factor is None:
        msg = f"{path}: POINT:UNITS '{unit}' is not a length unit known here; millimetres were assumed"
        note(notes, msg, stacklevel=3)
        factor = 1e-3
    xyz *= factor
    start = (first_frame - 1) / rate if first_frame >= 1 else 0.0
    check_values(
        xyz, path=path, limit=MAX_ABS_POSITION_M, unit="m", names=labels, rate_hz=rate, start_s=start,
        kind="marker position", axis_rows=False,
    )  # fmt: skip
    return MarkerRecording(labels, rate, xyz, start_time_s=start, source=path)


def _per_channel(
    params: dict, name: str, n_analog: int, default: float, path: str, notes: list[str]
) -> np.ndarray:
    """ANALOG:OFFSET or ANALOG:SCALE, one per channel (the default for channels it lacks, said in a note)."""
    values = _param_numbers(params, "ANALOG", name, path)
    out = np.full(n_analog, default)
    if values is None:
        return out
    out[: min(n_analog, values.size)] = values[:n_analog]
    if values.size < n_analog:
        msg = (
            f"{path}: ANALOG:{name} has {values.size} values for {n_analog} channels; the last "
            f"{n_analog - values.size} channels use {default:g}"
        )
        note(notes, msg, stacklevel=4)
    return out


def _analogs(raw, codec, params, lay: _Layout, path: str, notes: list[str]) -> Recording:
    n_frames, n_analog, ratio, is_float = raw.shape[0], lay.n_analog, lay.ratio, lay.is_float
    # frame-major, then sample within the frame, then channel
    by_sample = raw.reshape(n_frames, ratio, n_analog)
    samples = np.empty((n_analog, n_frames * ratio))
    for i in range(n_analog):
        samples[i] = codec.decode(by_sample[:, :, i], is_float).ravel()
    fmt = str(_get(params, "ANALOG", "FORMAT", "SIGNED") or "SIGNED").strip().upper()
    rec_notes: list[str] = []
    off = _per_channel(params, "OFFSET", n_analog, 0.0, path, rec_notes)
    sc = _per_channel(params, "SCALE", n_analog, 1.0, path, rec_notes)
    if not is_float and fmt == "UNSIGNED":
        samples[samples < 0] += 65536
        off = np.where(off < 0, off + 65536, off)
    gen_scale = _param_scalar(params, "ANALOG", "GEN_SCALE", path)
    gen_scale = 1.0 if gen_scale is None else gen_scale
    if gen_scale == 0:
        raise InputError("is 0, which would zero every channel; it must be a non-zero number", path=path,
                         field="ANALOG:GEN_SCALE")  # fmt: skip
    # in place: an hour of 16 channels at 2 kHz is close to a gigabyte per copy
    samples -= off[:, None]
    samples *= (sc * gen_scale)[:, None]

    labels = [str(x) for x in _joined(params, "ANALOG", "LABELS")][:n_analog]
    labels += [f"ANALOG{i + 1}" for i in range(len(labels), n_analog)]
    labels = [lb if lb else f"ANALOG{i + 1}" for i, lb in enumerate(labels)]
    labels = _unique(labels, "analog", path, notes)
    units = [str(x) for x in _joined(params, "ANALOG", "UNITS")][:n_analog]
    units += ["V"] * (n_analog - len(units))
    unknown = []
    for i, unit in enumerate(units):
        factor = unit_to_volts(unit) if unit.strip() else 1.0
        if factor is not None:
            samples[i] *= factor
        elif _unit_key(unit) not in OTHER_UNITS:
            unknown.append(f"'{labels[i]}' ({unit})")
    if unknown:
        msg = (
            f"{path}: analog channel(s) {', '.join(unknown)} are not in a voltage unit; their numbers were "
            "kept as they are in the file (not volts)"
        )
        rec_notes.append(msg)
        warnings.warn(msg, SynergyWarning, stacklevel=3)
    start = (lay.first_frame - 1) / lay.point_rate if lay.first_frame >= 1 else 0.0
    rate = lay.analog_rate
    volts = [u if u.strip() else "V" for u in units]
    check_volts(samples, labels, volts, path=path, rate_hz=rate, start_s=start)
    check_values(samples, path=path, limit=MAX_ABS_SAMPLE, unit="(file unit)", names=labels, rate_hz=rate,
                 start_s=start)  # fmt: skip
    return Recording(labels, rate, samples, start_time_s=start, source=path, units=units, notes=rec_notes)


def _f32_decimal(value: float) -> float:
    """The shortest decimal that a float32 stands for: a time written as 0.4 s reads back as 0.4."""
    return float(np.format_float_positional(np.float32(value), unique=True, trim="0"))


def _events(params: dict, buf: bytes, codec: _Codec, path: str, notes: list[str]) -> list[Event]:
    events: list[Event] = []
    if "EVENT" in params:
        used = int(_scalar(_get(params, "EVENT", "USED"), 0))
        labels = [str(x) for x in _joined(params, "EVENT", "LABELS")]
        contexts = [str(x) for x in _joined(params, "EVENT", "CONTEXTS")]
        times = _get(params, "EVENT", "TIMES")
        if times is not None and used and not isinstance(times, str | list):
            t = np.asarray(times, dtype=float).reshape(-1, 2) if np.size(times) >= 2 else np.zeros((0, 2))
            for i in range(min(used, t.shape[0])):
                label = labels[i] if i < len(labels) else f"EVENT{i + 1}"
                ctx = contexts[i] if i < len(contexts) else ""
                events.append(Event(label, _f32_decimal(t[i, 0]) * 60.0 + _f32_decimal(t[i, 1]), ctx))
    if not events and codec.int16(buf, 298) == 12345:
        n = codec.int16(buf, 300)
        n = max(0, min(n, 18))
        times = codec.floats(buf, n, 304) if n else []
        for i in range(n):
            label = _decode_text(buf[396 + 4 * i : 400 + 4 * i]) or f"EVENT{i + 1}"
            events.append(Event(label, _f32_decimal(times[i])))
    bad = [e.label for e in events if not abs(e.time_s) <= MAX_ABS_TIME_S]
    if bad:
        msg = f"{path}: event(s) {', '.join(bad[:5])} have no valid time (NaN or beyond {MAX_ABS_TIME_S:g} s) and were skipped"
        note(notes, msg, stacklevel=3)
        events = [e for e in events if abs(e.time_s) <= MAX_ABS_TIME_S]
    events.sort(key=lambda e: e.time_s)
    return events
