"""C3D writer (float files, Intel, DEC or MIPS byte order), the inverse of :func:`read_c3d`."""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..recording import Event, MarkerRecording, Recording
from ._files import write_bytes_atomic
from .c3d import _PROCESSOR_NAMES, PROCESSOR_DEC, PROCESSOR_MIPS


def _ieee_to_dec(values: np.ndarray) -> bytes:
    """float32 values as VAX F-floats (the inverse of :func:`_dec_to_ieee`)."""
    bits = (np.asarray(values, dtype=np.float64) * 4.0).astype("<f4").view("<u4")
    swapped = ((bits & np.uint32(0xFFFF)) << np.uint32(16)) | (bits >> np.uint32(16))
    return swapped.astype("<u4").tobytes()


class _Encoder:
    def __init__(self, processor: int) -> None:
        self.processor = processor
        self.e = ">" if processor == PROCESSOR_MIPS else "<"

    def i2(self, values) -> bytes:
        return np.asarray(values, dtype=np.int64).astype(self.e + "i2").tobytes()

    def u2(self, values) -> bytes:
        return np.asarray(values, dtype=np.int64).astype(self.e + "u2").tobytes()

    def f4(self, values) -> bytes:
        if self.processor == PROCESSOR_DEC:
            return _ieee_to_dec(np.ravel(values))
        return np.asarray(values, dtype=np.float64).astype(self.e + "f4").tobytes()


def _param_bytes(
    enc: _Encoder, group_id: int, name: str, dtype: int, dims: tuple[int, ...], data: bytes, desc: str = ""
) -> bytes:
    nm = name.upper().encode("ascii")
    ds = desc.encode("ascii", "replace")[:255]
    body = struct.pack("<bB", dtype, len(dims)) + bytes(dims) + data + struct.pack("<B", len(ds)) + ds
    return struct.pack("<bb", len(nm), group_id) + nm + enc.i2([len(body) + 2]) + body


def _group_bytes(enc: _Encoder, group_id: int, name: str, desc: str = "") -> bytes:
    nm = name.upper().encode("ascii")
    ds = desc.encode("ascii", "replace")[:255]
    body = struct.pack("<B", len(ds)) + ds
    return struct.pack("<bb", len(nm), -group_id) + nm + enc.i2([len(body) + 2]) + body


def _chars(strings: list[str], width: int | None = None) -> tuple[tuple[int, ...], bytes]:
    enc = [s.encode("utf-8") for s in strings]
    # a dimension is one byte: longer strings are cut at 255 bytes
    width = min(255, width or max([len(e) for e in enc] + [1]))
    data = b"".join(e[:width].ljust(width, b" ") for e in enc)
    return (width, len(strings)), data


_GROUP_IDS = {"POINT": 1, "ANALOG": 2, "TRIAL": 3, "EVENT": 4}


def _signed16(v: int) -> int:
    return v - 65536 if v > 32767 else v


@dataclass(frozen=True)
class _Layout:
    """What the header and the parameters say about the frames: rates, counts, first and last frame."""

    point_rate: float
    n_frames: int
    ratio: int  # analog samples per frame
    n_points: int
    n_analog: int
    first_frame: int

    @property
    def last_frame(self) -> int:
        return self.first_frame + self.n_frames - 1


def _layout(path: Path, markers: MarkerRecording | None, analogs: Recording | None) -> _Layout:
    """The frame layout of markers and analogs written together (an InputError if they do not fit)."""
    if markers is None and analogs is None:
        raise InputError("nothing to write: give markers, analogs or both", path=path)
    if markers is not None:
        point_rate, n_frames = markers.rate_hz, markers.n_frames
    else:
        point_rate, n_frames = analogs.rate_hz, analogs.n_samples
    ratio = 0
    if analogs is not None:
        ratio_f = analogs.rate_hz / point_rate
        ratio = int(round(ratio_f))
        if ratio < 1 or abs(ratio - ratio_f) > 1e-9 * ratio_f:
            raise InputError(
                f"the analog rate {analogs.rate_hz} Hz is not a whole multiple of the marker rate {point_rate} Hz",
                path=path,
            )
        if analogs.n_samples != n_frames * ratio:
            raise InputError(
                f"{analogs.n_samples} analog samples do not fill {n_frames} frames of {ratio} samples",
                path=path,
            )
    n_points = 0 if markers is None else len(markers.labels)
    n_analog = 0 if analogs is None else len(analogs.channels)
    if n_points > 65535 or n_analog > 65535:
        raise InputError("more than 65535 points or analog channels cannot be written", path=path)
    start_time = markers.start_time_s if markers is not None else analogs.start_time_s
    if (
        markers is not None
        and analogs is not None
        and abs(markers.start_time_s - analogs.start_time_s) > 0.5 / analogs.rate_hz
    ):
        raise InputError(
            f"markers start at {markers.start_time_s:g} s and analogs at {analogs.start_time_s:g} s; a C3D frame "
            "holds both, so they must start together",
            path=path,
        )
    first_frame = int(round(start_time * point_rate)) + 1
    return _Layout(point_rate, n_frames, ratio, n_points, n_analog, first_frame)


class _Parameters:
    """The parameter section, one parameter at a time."""

    def __init__(self, enc: _Encoder) -> None:
        self.enc = enc
        self.parts = [_group_bytes(enc, i, g) for g, i in _GROUP_IDS.items()]

    def raw(self, g: str, name: str, dtype: int, dims: tuple[int, ...], data: bytes) -> None:
        self.parts.append(_param_bytes(self.enc, _GROUP_IDS[g], name, dtype, dims, data))

    def ints(self, g: str, name: str, values: list[int], scalar: bool = True) -> None:
        dims = () if scalar and len(values) == 1 else (len(values),)
        self.raw(g, name, 2, dims, self.enc.i2(values))

    def floats(self, g: str, name: str, values: list[float]) -> None:
        dims = () if len(values) == 1 else (len(values),)
        self.raw(g, name, 4, dims, self.enc.f4(values))

    def chars(self, g: str, name: str, strings: list[str]) -> None:
        # more than 255 labels go on in LABELS2, LABELS3... (a dimension is one byte)
        for k in range(0, max(len(strings), 1), 255):
            dims, data = _chars(strings[k : k + 255])
            self.raw(g, name + (str(k // 255 + 1) if k else ""), -1, dims, data)

    def text(self, g: str, name: str, text: str) -> None:
        data = text.encode("utf-8")
        self.raw(g, name, -1, (len(data),), data)


def _analog_parameters(p: _Parameters, analogs: Recording, descriptions: list[str]) -> None:
    n_analog = len(analogs.channels)
    p.floats("ANALOG", "RATE", [analogs.rate_hz])
    p.floats("ANALOG", "GEN_SCALE", [1.0])
    for k in range(0, n_analog, 255):
        suffix = str(k // 255 + 1) if k else ""
        n_k = min(255, n_analog - k)
        p.raw("ANALOG", "SCALE" + suffix, 4, (n_k,), p.enc.f4([1.0] * n_k))
        p.raw("ANALOG", "OFFSET" + suffix, 2, (n_k,), p.enc.i2([0] * n_k))
    p.chars("ANALOG", "LABELS", list(analogs.channels))
    p.chars("ANALOG", "DESCRIPTIONS", descriptions or [""] * n_analog)
    p.chars("ANALOG", "UNITS", ["V"] * n_analog)
    p.text("ANALOG", "FORMAT", "SIGNED")


def _parameter_section(
    enc: _Encoder,
    processor: int,
    lay: _Layout,
    markers,
    analogs,
    events: list[Event],
    descriptions: list[str],
) -> tuple[bytes, int]:
    """The parameter blocks (padded to 512 bytes) and DATA_START, the first block of the frames."""
    p = _Parameters(enc)
    p.ints("POINT", "USED", [_signed16(lay.n_points)])
    p.floats("POINT", "SCALE", [-1.0])
    p.floats("POINT", "RATE", [lay.point_rate])
    p.ints("POINT", "FRAMES", [_signed16(min(lay.n_frames, 65535))])
    p.text("POINT", "UNITS", "mm")
    if lay.n_points:
        p.chars("POINT", "LABELS", list(markers.labels))
        p.chars("POINT", "DESCRIPTIONS", [""] * lay.n_points)
    p.ints("ANALOG", "USED", [_signed16(lay.n_analog)])
    if lay.n_analog:
        _analog_parameters(p, analogs, descriptions)
    first, last = lay.first_frame, lay.last_frame
    p.ints("TRIAL", "ACTUAL_START_FIELD", [_signed16(first & 0xFFFF), first >> 16], scalar=False)
    p.ints("TRIAL", "ACTUAL_END_FIELD", [_signed16(last & 0xFFFF), last >> 16], scalar=False)
    p.ints("EVENT", "USED", [len(events)])
    if events:
        times = np.array([[e.time_s // 60.0, e.time_s - 60.0 * (e.time_s // 60.0)] for e in events])
        p.raw("EVENT", "TIMES", 4, (2, len(events)), enc.f4(times.ravel()))
        p.chars("EVENT", "LABELS", [e.label for e in events])
        p.chars("EVENT", "CONTEXTS", [e.context for e in events])
    # DATA_START is only known once the parameter size is: a placeholder of the same size is replaced
    p.ints("POINT", "DATA_START", [0])
    n_param_blocks = (4 + len(b"".join(p.parts)) + 2 + 511) // 512
    data_start = 2 + n_param_blocks
    p.parts[-1] = _param_bytes(enc, _GROUP_IDS["POINT"], "DATA_START", 2, (), enc.i2([_signed16(data_start)]))
    body = b"".join(p.parts) + struct.pack("<bb", 0, 0)
    params = struct.pack("<BBBB", 1, 0x50, n_param_blocks, processor) + body
    return params.ljust(n_param_blocks * 512, b"\x00"), data_start


def _header(enc: _Encoder, lay: _Layout, data_start: int, events: list[Event]) -> bytes:
    header = bytearray(512)
    header[0:2] = bytes([2, 0x50])
    first, last = min(lay.first_frame, 65535), min(lay.last_frame, 65535)
    header[2:12] = enc.u2([lay.n_points, lay.n_analog * lay.ratio, first, last, 10])
    header[12:16] = enc.f4([-1.0])
    header[16:20] = enc.u2([min(data_start, 65535), lay.ratio])
    header[20:24] = enc.f4([lay.point_rate])
    if events:
        header[298:302] = enc.i2([12345, min(len(events), 18)])
        for i, e in enumerate(events[:18]):
            header[304 + 4 * i : 308 + 4 * i] = enc.f4([e.time_s])
            header[376 + i] = 1
            header[396 + 4 * i : 400 + 4 * i] = e.label.encode("ascii", "replace")[:4].ljust(4, b" ")
    return bytes(header)


def _frames(lay: _Layout, markers, analogs) -> np.ndarray:
    """Every frame's points (x, y, z mm, residual; -1 where invalid) then its analog samples."""
    n_frames, n_points = lay.n_frames, lay.n_points
    frame = np.zeros((n_frames, 4 * n_points + lay.n_analog * lay.ratio))
    if n_points:
        pos_mm = markers.positions * 1000.0
        invalid = ~np.all(np.isfinite(pos_mm), axis=2)
        pts = np.zeros((n_frames, n_points, 4))
        pts[:, :, :3] = np.where(invalid[:, :, None], 0.0, pos_mm)
        pts[:, :, 3] = np.where(invalid, -1.0, 0.0)
        frame[:, : 4 * n_points] = pts.reshape(n_frames, 4 * n_points)
    if lay.n_analog:
        frame[:, 4 * n_points :] = analogs.data.T.reshape(n_frames, lay.ratio * lay.n_analog)
    return frame


def write_c3d(
    path: str | os.PathLike,
    markers: MarkerRecording | None = None,
    analogs: Recording | None = None,
    events: list[Event] | tuple[Event, ...] = (),
    *,
    analog_descriptions: list[str] | None = None,
    processor: str = "Intel",
) -> None:
    """Write a float C3D file with POINT, ANALOG, TRIAL and EVENT groups.

    Markers are written in millimetres (NaN as invalid points, residual -1);
    analog channels in volts (UNITS "V", SCALE 1, OFFSET 0, GEN_SCALE 1).
    The analog rate must be a whole multiple of the marker rate (the ratio
    is the number of analog samples per frame); without markers the point
    rate is the analog rate. ``analog_descriptions`` fill
    ANALOG:DESCRIPTIONS (e.g. "EMG" so other programs see the EMG channels
    as such). ``processor`` ("Intel", "DEC" or "MIPS") exists
    to test readers on every byte order; Intel is what every reader takes.
    The file is written atomically.
    """
    path = Path(path)
    codes = {v: k for k, v in _PROCESSOR_NAMES.items()}
    if processor not in codes:
        raise InputError(f"processor must be one of {', '.join(codes)}, not '{processor}'", path=path)
    enc = _Encoder(codes[processor])
    lay = _layout(path, markers, analogs)
    descriptions = list(analog_descriptions or [])
    if lay.n_analog and len(descriptions) not in (0, lay.n_analog):
        raise InputError(f"{len(descriptions)} analog descriptions for {lay.n_analog} channels", path=path)
    events = list(events)
    if len(events) > 255:
        raise InputError(
            f"{len(events)} events: a C3D EVENT group holds at most 255; split the trial or drop events",
            path=path,
        )
    params, data_start = _parameter_section(
        enc, codes[processor], lay, markers, analogs, events, descriptions
    )
    payload = _header(enc, lay, data_start, events) + params + enc.f4(_frames(lay, markers, analogs).ravel())
    payload = payload.ljust(((len(payload) + 511) // 512) * 512, b"\x00")
    write_bytes_atomic(path, payload)
