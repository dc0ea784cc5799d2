"""The layout of a C3D file's frames, from its header and parameters, every copy checked.

A C3D file holds most layout numbers twice (header words and POINT/ANALOG
parameters); the copies must agree, rates, scales and counts must be
plausible, and the data block must hold what they declare. A file whose
counts agree but whose data stop early was cut short; one whose copies
disagree is damaged, and is refused by name (``docs/formats.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ._files import note
from .limits import check_rate

if TYPE_CHECKING:  # the codec is passed in
    from ._c3d_params import _Codec


@dataclass
class _Layout:
    """Where the frames are and what they hold, once header and parameters agree."""

    n_points: int
    n_analog: int
    ratio: int
    scale: float
    point_rate: float
    analog_rate: float
    first_frame: int
    n_frames: int
    data_offset: int

    @property
    def is_float(self) -> bool:
        return self.scale < 0

    @property
    def frame_words(self) -> int:
        return 4 * self.n_points + self.n_analog * self.ratio

    @property
    def frame_bytes(self) -> int:
        return self.frame_words * (4 if self.is_float else 2)


def _param_scalar(params: dict, group: str, name: str, path: str) -> float | None:
    """A numeric parameter's first value, None when absent; InputError when stored as text."""
    values = _param_numbers(params, group, name, path)
    if values is None:
        return None
    if values.size == 0:
        raise InputError("holds no value", path=path, field=f"{group}:{name}")
    return float(values[0])


def _param_numbers(params: dict, group: str, name: str, path: str) -> np.ndarray | None:
    """A numeric parameter with its continuations (SCALE, SCALE2...), None when absent.

    InputError when it is stored as text or holds NaN or infinity.
    """
    if name not in params.get(group, {}):
        return None
    parts = []
    k = 1
    key = name
    while key in params.get(group, {}):
        p = params[group][key]
        if p.dtype == -1 or isinstance(p.value, str | list):
            raise InputError(
                f"is stored as text ({str(p.value)[:20]!r}) where numbers are expected; the file is damaged",
                path=path,
                field=f"{group}:{key}",
            )
        parts.append(np.asarray(p.value if p.value is not None else [], dtype=float).ravel())
        k += 1
        key = f"{name}{k}"
    values = np.concatenate(parts) if parts else np.zeros(0)
    if not np.all(np.isfinite(values)):
        i = int(np.argmax(~np.isfinite(values)))
        raise InputError(
            f"item {i + 1} is {values[i]}; it must be a finite number", path=path, field=f"{group}:{name}"
        )
    return values


def _agree(param: float | None, header: float, what: str, word: str, path: str, field: str) -> float:
    """The parameter's value, which must equal the header's copy (the header's when absent)."""
    if param is None:
        return header
    if param != header:
        raise InputError(
            f"is {param:g} but the header's {what} ({word}) is {header:g}; the two copies must agree, so "
            "the file is damaged",
            path=path,
            field=field,
        )
    return param


def _layout(buf: bytes, params: dict, codec: _Codec, path: str, notes: list[str]) -> _Layout:
    """Counts, rates, scale, frames and data start, each checked against its other copy and the limits."""
    # header words (1-based word n is at byte 2*(n-1))
    h_points = codec.uint16(buf, 2)
    h_analog_per_frame = codec.uint16(buf, 4)
    h_scale = codec.float32(buf, 12)
    n_points = _agree(
        _count(params, "POINT", "USED", path), h_points, "point count", "word 2", path, "POINT:USED"
    )
    scale = _point_scale(params, h_scale, path)
    point_rate = _point_rate(params, codec.float32(buf, 20), path)
    n_analog = _count(params, "ANALOG", "USED", path) or 0
    ratio, analog_rate = _analog_ratio(params, n_analog, point_rate, codec, buf, path, notes)
    _agree(n_analog * ratio, h_analog_per_frame, "analog samples per frame", "word 3", path, "ANALOG:USED")
    if n_points == 0 and n_analog == 0:
        raise InputError(
            "POINT:USED and ANALOG:USED are both 0: the file holds neither 3D points nor analog channels",
            path=path,
            field="POINT:USED",
        )
    first_frame, n_frames = _frames(params, codec, buf, path)
    lay = _Layout(n_points, int(n_analog), ratio, scale, point_rate, analog_rate, first_frame, n_frames, 0)
    lay.data_offset = (_data_start(params, codec, buf, path, notes) - 1) * 512
    lay.n_frames = _frames_present(lay, len(buf), path, notes)
    return lay


def _count(params: dict, group: str, name: str, path: str) -> int | None:
    value = _param_scalar(params, group, name, path)
    if value is None:
        return None
    # counts are 16-bit and written signed by some programs: 65535 points read as -1
    return int(value) & 0xFFFF


def _point_scale(params: dict, h_scale: float, path: str) -> float:
    scale = _param_scalar(params, "POINT", "SCALE", path)
    scale = h_scale if scale is None else scale
    if not np.isfinite(scale) or scale == 0:
        raise InputError(
            f"is {scale}; it must be a non-zero number (negative for float files)",
            path=path,
            field="POINT:SCALE",
        )
    if np.isfinite(h_scale) and h_scale != 0 and (h_scale < 0) != (scale < 0):
        raise InputError(
            f"is {scale:g} but the header's scale (words 7-8) is {h_scale:g}: one says the numbers are 16-bit "
            "integers, the other 32-bit floats, so the file is damaged",
            path=path,
            field="POINT:SCALE",
        )
    return scale


def _point_rate(params: dict, h_rate: float, path: str) -> float:
    rate = _param_scalar(params, "POINT", "RATE", path)
    if rate is None or rate == 0:
        # some writers leave POINT:RATE 0 and keep the rate in the header only
        return check_rate(h_rate, path=path, field="header frame rate (words 11-12)")
    rate = check_rate(rate, path=path, field="POINT:RATE")
    if np.isfinite(h_rate) and h_rate > 0 and abs(h_rate - rate) > 1e-3 * rate:
        raise InputError(
            f"is {rate:g} Hz but the header's frame rate (words 11-12) is {h_rate:g} Hz; the two copies must "
            "agree, so the file is damaged",
            path=path,
            field="POINT:RATE",
        )
    return rate


def _analog_ratio(params, n_analog, point_rate, codec, buf, path, notes) -> tuple[int, float]:
    """Analog samples per frame and the analog rate (Hz)."""
    if not n_analog:
        return 0, 0.0
    h_analog_per_frame = codec.uint16(buf, 4)
    analog_rate = _param_scalar(params, "ANALOG", "RATE", path)
    if analog_rate is None or analog_rate == 0:
        ratio = codec.uint16(buf, 18) or h_analog_per_frame // n_analog
        if ratio < 1:
            raise InputError(
                "ANALOG:RATE is absent and the header gives no analog samples per frame; the file is damaged",
                path=path,
                field="ANALOG:RATE",
            )
        return ratio, check_rate(ratio * point_rate, path=path, field="ANALOG:RATE")
    analog_rate = check_rate(analog_rate, path=path, field="ANALOG:RATE")
    ratio = int(round(analog_rate / point_rate))
    if ratio >= 1 and abs(ratio * point_rate - analog_rate) <= 1e-3 * analog_rate:
        return ratio, analog_rate
    # the frames hold a whole number of analog samples: trust the header's count
    per_frame = h_analog_per_frame // n_analog
    if per_frame < 1 or per_frame * n_analog != h_analog_per_frame:
        raise InputError(
            f"is {analog_rate:g} Hz, not a whole multiple (at least 1) of POINT:RATE {point_rate:g} Hz, and "
            "the header does not say how many analog samples a frame holds; the file is damaged",
            path=path,
            field="ANALOG:RATE",
        )
    msg = (
        f"{path}: ANALOG:RATE {analog_rate:g} Hz is not a whole multiple of POINT:RATE "
        f"{point_rate:g} Hz; the header's {per_frame} samples per frame give {per_frame * point_rate:g} Hz"
    )
    note(notes, msg, stacklevel=4)
    return per_frame, per_frame * point_rate


def _frames(params: dict, codec: _Codec, buf: bytes, path: str) -> tuple[int, int]:
    """First frame number and the number of frames the file declares, its copies agreeing."""
    h_first, h_last = codec.uint16(buf, 6), codec.uint16(buf, 8)
    if h_first < 1:
        raise InputError(
            "the header's first frame (word 4) is 0; frames are numbered from 1, so the file is damaged",
            path=path,
        )
    s = _param_numbers(params, "TRIAL", "ACTUAL_START_FIELD", path)
    e = _param_numbers(params, "TRIAL", "ACTUAL_END_FIELD", path)
    if s is not None and e is not None and s.size >= 2 and e.size >= 2:
        first = (int(s[0]) & 0xFFFF) + 65536 * (int(s[1]) & 0xFFFF)
        last = (int(e[0]) & 0xFFFF) + 65536 * (int(e[1]) & 0xFFFF)
        # the 32-bit TRIAL range holds long trials whose 16-bit header copy saturated or wrapped
        if first == h_first and last >= first and (last == h_last or _header_overflowed(h_last, last)):
            return first, last - first + 1
        raise InputError(
            f"TRIAL:ACTUAL_START_FIELD/END_FIELD give frames {first} to {last} but the header frames {h_first} to "
            f"{h_last}; the copies must agree, so the file is damaged",
            path=path,
            field="TRIAL:ACTUAL_END_FIELD",
        )
    n_frames = h_last - h_first + 1 if h_last >= h_first else 0
    pf = _param_scalar(params, "POINT", "FRAMES", path)
    if pf is not None:
        pf = int(pf) & 0xFFFF if _get_dtype(params, "POINT", "FRAMES") == 2 else int(pf)
        # POINT:FRAMES may say more only where the header's 16-bit last frame overflowed
        if pf != n_frames and not (pf > n_frames and _header_overflowed(h_last, h_first + pf - 1)):
            raise InputError(
                f"is {pf} but the header's first and last frames ({h_first}, {h_last}) give {n_frames} frames; "
                "the two must agree, so the file is damaged",
                path=path,
                field="POINT:FRAMES",
            )
        n_frames = pf
    if n_frames < 1:
        raise InputError(
            f"the header's first and last frames ({h_first}, {h_last}) declare no frame; the file holds no data "
            "or is damaged",
            path=path,
            field="POINT:FRAMES",
        )
    return h_first, n_frames


def _header_overflowed(h_last: int, last: int) -> bool:
    """Whether the header's 16-bit last frame is ``last`` saturated at 65535 or wrapped past it."""
    return last > 65535 and h_last in (65535, last & 0xFFFF)


def _data_start(params: dict, codec: _Codec, buf: bytes, path: str, notes: list[str]) -> int:
    """The 512-byte block where the frames start (1-based), after the parameter section."""
    param_block = buf[0]
    n_blocks = buf[(param_block - 1) * 512 + 2]
    first_free = param_block + max(n_blocks, 1)
    n_file_blocks = (len(buf) + 511) // 512
    header = codec.uint16(buf, 16)
    param = _param_scalar(params, "POINT", "DATA_START", path)
    param = None if param is None else int(param) & 0xFFFF

    def valid(block: int | None) -> bool:
        return block is not None and first_free <= block <= n_file_blocks + 1

    if valid(param) and valid(header) and param != header:
        raise InputError(
            f"is block {param} but the header says block {header}; the two copies must agree, so the file "
            "is damaged",
            path=path,
            field="POINT:DATA_START",
        )
    if valid(param):
        return param
    if valid(header):
        if param is not None:
            msg = (
                f"{path}: POINT:DATA_START is {param}, inside the header or the parameter section (blocks 1 to "
                f"{first_free - 1}); the header's copy, block {header}, was used"
            )
            note(notes, msg, stacklevel=5)
        return header
    raise InputError(
        f"is {param if param is not None else header}; the data must start after the parameter section, at "
        f"block {first_free} to {n_file_blocks + 1} of this file",
        path=path,
        field="POINT:DATA_START",
    )


def _frames_present(lay: _Layout, size: int, path: str, notes: list[str]) -> int:
    """The frames to read: all those declared, or those present in a file cut short."""
    available = max(0, size - lay.data_offset)
    fb = lay.frame_bytes
    declared = lay.n_frames
    if declared * fb > available:
        got = available // fb
        if got == 0:
            raise InputError(
                f"the header promises {declared} frames but the data block (from byte {lay.data_offset}) is "
                f"missing or shorter than one frame of {fb} bytes; the file was cut short after its parameters",
                path=path,
            )
        msg = (
            f"{path}: the data block is shorter than the header promises: {got} of {declared} frames are in "
            f"the file (it was cut short); the {got} frames present were read"
        )
        note(notes, msg, stacklevel=4)
        return got
    extra = (available - declared * fb) // fb
    if (available - declared * fb - 511) // fb >= 1:  # the last block is padded to 512 bytes
        raise InputError(
            f"the data block holds {available} bytes, {extra} frames more than the {declared} frames of {fb} "
            f"bytes that POINT:USED {lay.n_points}, ANALOG:USED {lay.n_analog} and the frame numbers declare; "
            "these counts are damaged",
            path=path,
        )
    return declared


def _get_dtype(params: dict, group: str, name: str) -> int:
    p = params.get(group, {}).get(name)
    return 0 if p is None else p.dtype
