"""C3D writer (float files, Intel, DEC or MIPS byte order), the inverse of :func:`read_c3d`."""

from __future__ import annotations

import os
import struct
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
    if markers is None and analogs is None:
        raise InputError("nothing to write: give markers, analogs or both", path=path)
    if markers is not None:
        point_rate = markers.rate_hz
        n_frames = markers.n_frames
    else:
        point_rate = analogs.rate_hz
        n_frames = analogs.n_samples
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
    last_frame = first_frame + n_frames - 1

    groups: list[bytes] = []
    gid = {"POINT": 1, "ANALOG": 2, "TRIAL": 3, "EVENT": 4}
    for g, i in gid.items():
        groups.append(_group_bytes(enc, i, g))

    def p_int(g: str, name: str, values: list[int], scalar: bool = True) -> None:
        dims = () if scalar and len(values) == 1 else (len(values),)
        groups.append(_param_bytes(enc, gid[g], name, 2, dims, enc.i2(values)))

    def p_float(g: str, name: str, values: list[float], scalar: bool = True) -> None:
        dims = () if scalar and len(values) == 1 else (len(values),)
        groups.append(_param_bytes(enc, gid[g], name, 4, dims, enc.f4(values)))

    def p_chars(g: str, name: str, strings: list[str]) -> None:
        # more than 255 labels go on in LABELS2, LABELS3... (a dimension is one byte)
        for k in range(0, max(len(strings), 1), 255):
            dims, data = _chars(strings[k : k + 255])
            groups.append(_param_bytes(enc, gid[g], name + (str(k // 255 + 1) if k else ""), -1, dims, data))

    def p_text(g: str, name: str, text: str) -> None:
        data = text.encode("utf-8")
        groups.append(_param_bytes(enc, gid[g], name, -1, (len(data),), data))

    def signed16(v: int) -> int:
        return v - 65536 if v > 32767 else v

    p_int("POINT", "USED", [signed16(n_points)])
    p_float("POINT", "SCALE", [-1.0])
    p_float("POINT", "RATE", [point_rate])
    p_int("POINT", "FRAMES", [signed16(min(n_frames, 65535))])
    p_text("POINT", "UNITS", "mm")
    if n_points:
        p_chars("POINT", "LABELS", list(markers.labels))
        p_chars("POINT", "DESCRIPTIONS", [""] * n_points)
    p_int("ANALOG", "USED", [signed16(n_analog)])
    if n_analog:
        p_float("ANALOG", "RATE", [analogs.rate_hz])
        p_float("ANALOG", "GEN_SCALE", [1.0])
        for k in range(0, n_analog, 255):
            suffix = str(k // 255 + 1) if k else ""
            n_k = min(255, n_analog - k)
            groups.append(_param_bytes(enc, gid["ANALOG"], "SCALE" + suffix, 4, (n_k,), enc.f4([1.0] * n_k)))
            groups.append(_param_bytes(enc, gid["ANALOG"], "OFFSET" + suffix, 2, (n_k,), enc.i2([0] * n_k)))
        p_chars("ANALOG", "LABELS", list(analogs.channels))
        descriptions = list(analog_descriptions or [])
        if len(descriptions) not in (0, n_analog):
            raise InputError(f"{len(descriptions)} analog descriptions for {n_analog} channels", path=path)
        p_chars("ANALOG", "DESCRIPTIONS", descriptions or [""] * n_analog)
        p_chars("ANALOG", "UNITS", ["V"] * n_analog)
        p_text("ANALOG", "FORMAT", "SIGNED")
    p_int("TRIAL", "ACTUAL_START_FIELD", [signed16(first_frame & 0xFFFF), first_frame >> 16], scalar=False)
    p_int("TRIAL", "ACTUAL_END_FIELD", [signed16(last_frame & 0xFFFF), last_frame >> 16], scalar=False)
    events = list(events)
    if len(events) > 255:
        raise InputError(
            f"{len(events)} events: a C3D EVENT group holds at most 255; split the trial or drop events",
            path=path,
        )
    p_int("EVENT", "USED", [len(events)])
    if events:
        times = np.array([[e.time_s // 60.0, e.time_s - 60.0 * (e.time_s // 60.0)] for e in events])
        groups.append(_param_bytes(enc, gid["EVENT"], "TIMES", 4, (2, len(events)), enc.f4(times.ravel())))
        p_chars("EVENT", "LABELS", [e.label for e in events])
        p_chars("EVENT", "CONTEXTS", [e.context for e in events])

    # DATA_START is only known once the parameter size is: a placeholder of the same size is replaced
    groups.append(_param_bytes(enc, gid["POINT"], "DATA_START", 2, (), enc.i2([0])))
    n_param_blocks = (4 + len(b"".join(groups)) + 2 + 511) // 512
    data_start = 2 + n_param_blocks
    groups[-1] = _param_bytes(enc, gid["POINT"], "DATA_START", 2, (), enc.i2([signed16(data_start)]))
    body = b"".join(groups) + struct.pack("<bb", 0, 0)
    params = struct.pack("<BBBB", 1, 0x50, n_param_blocks, codes[processor]) + body
    params = params.ljust(n_param_blocks * 512, b"\x00")

    header = bytearray(512)
    header[0:2] = bytes([2, 0x50])
    words = enc.u2([n_points, n_analog * ratio, min(first_frame, 65535), min(last_frame, 65535), 10])
    header[2:12] = words
    header[12:16] = enc.f4([-1.0])
    header[16:20] = enc.u2([min(data_start, 65535), ratio])
    header[20:24] = enc.f4([point_rate])
    if events:
        header[298:302] = enc.i2([12345, min(len(events), 18)])
        for i, e in enumerate(events[:18]):
            header[304 + 4 * i : 308 + 4 * i] = enc.f4([e.time_s])
            header[376 + i] = 1
            header[396 + 4 * i : 400 + 4 * i] = e.label.encode("ascii", "replace")[:4].ljust(4, b" ")

    frame = np.zeros((n_frames, 4 * n_points + n_analog * ratio))
    if n_points:
        pos_mm = markers.positions * 1000.0
        invalid = ~np.all(np.isfinite(pos_mm), axis=2)
        pts = np.zeros((n_frames, n_points, 4))
        pts[:, :, :3] = np.where(invalid[:, :, None], 0.0, pos_mm)
        pts[:, :, 3] = np.where(invalid, -1.0, 0.0)
        frame[:, : 4 * n_points] = pts.reshape(n_frames, 4 * n_points)
    if n_analog:
        frame[:, 4 * n_points :] = analogs.data.T.reshape(n_frames, ratio * n_analog)
    payload = bytes(header) + params + enc.f4(frame.ravel())
    payload = payload.ljust(((len(payload) + 511) // 512) * 512, b"\x00")
    write_bytes_atomic(path, payload)
