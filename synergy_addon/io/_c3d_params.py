"""Decoding of a C3D file's numbers and of its parameter section (groups,
parameters and their values), in the byte order and float format of the
processor that wrote it: Intel, DEC (VAX floats) or MIPS. Used by
:func:`synergy_addon.io.c3d.read_c3d`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ._files import note

PROCESSOR_INTEL = 84
PROCESSOR_DEC = 85
PROCESSOR_MIPS = 86
_PROCESSOR_NAMES = {PROCESSOR_INTEL: "Intel", PROCESSOR_DEC: "DEC", PROCESSOR_MIPS: "MIPS"}


@dataclass
class C3DParameter:
    """One parameter of the parameter section, decoded.

    ``value`` is a numpy array (numbers, Fortran dimension order reversed so
    that ``value[i]`` is the i-th item) or a list / nested list of strings
    for character parameters, or a scalar / str when it has no dimensions.
    """

    group: str
    name: str
    value: Any
    description: str = ""
    dtype: int = 0
    dims: tuple[int, ...] = ()


def _dec_to_ieee(raw: np.ndarray) -> np.ndarray:
    """VAX F-floats (read as little-endian uint32) to IEEE float32."""
    raw = raw.astype(np.uint32)
    swapped = ((raw & np.uint32(0xFFFF)) << np.uint32(16)) | (raw >> np.uint32(16))
    out = swapped.view(np.float32).astype(np.float64) / 4.0
    # a VAX exponent of zero is zero whatever the fraction holds
    out[(swapped & np.uint32(0x7F800000)) == 0] = 0.0
    return out


class _Codec:
    """Byte-order aware decoding of the words of one file."""

    def __init__(self, processor: int) -> None:
        self.processor = processor
        self.endian = ">" if processor == PROCESSOR_MIPS else "<"

    def ints(self, buf: bytes, count: int | None = None, offset: int = 0) -> np.ndarray:
        return np.frombuffer(
            buf, dtype=self.endian + "i2", count=-1 if count is None else count, offset=offset
        )

    def floats(self, buf: bytes, count: int | None = None, offset: int = 0) -> np.ndarray:
        n = -1 if count is None else count
        if self.processor == PROCESSOR_DEC:
            return _dec_to_ieee(np.frombuffer(buf, dtype="<u4", count=n, offset=offset))
        return np.frombuffer(buf, dtype=self.endian + "f4", count=n, offset=offset).astype(np.float64)

    def word_dtype(self, is_float: bool) -> str:
        """numpy dtype of one stored word (DEC floats are decoded from uint32)."""
        if not is_float:
            return self.endian + "i2"
        return "<u4" if self.processor == PROCESSOR_DEC else self.endian + "f4"

    def decode(self, words: np.ndarray, is_float: bool) -> np.ndarray:
        """Stored words (a view of ``word_dtype``) as float64."""
        if is_float and self.processor == PROCESSOR_DEC:
            return _dec_to_ieee(words)
        return words.astype(np.float64)

    def int16(self, buf: bytes, offset: int) -> int:
        return int(self.ints(buf, 1, offset)[0])

    def uint16(self, buf: bytes, offset: int) -> int:
        return int(np.frombuffer(buf, dtype=self.endian + "u2", count=1, offset=offset)[0])

    def float32(self, buf: bytes, offset: int) -> float:
        return float(self.floats(buf, 1, offset)[0])


def _sbyte(b: int) -> int:
    return b - 256 if b > 127 else b


def _decode_text(raw: bytes) -> str:
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return text.replace("\x00", " ").strip()


def _parameter_value(dtype: int, dims: tuple[int, ...], data: bytes, codec: _Codec) -> Any:
    """Decode the data bytes of one parameter (dimensions in file order)."""
    if dtype == -1:
        if not dims:
            return _decode_text(data)
        length = dims[0]
        rest = dims[1:]
        n = int(np.prod(rest)) if rest else 1
        strings = [_decode_text(data[i * length : (i + 1) * length]) for i in range(n)]
        if not rest:
            return strings[0]
        if len(rest) == 1:
            return strings
        # Fortran order: the first remaining dimension varies fastest
        arr = np.array(strings, dtype=object).reshape(rest[::-1])
        return arr.tolist()
    if dtype == 1:
        values = np.frombuffer(data, dtype=np.int8).astype(np.int64)
    elif dtype == 2:
        values = codec.ints(data).astype(np.int64)
    elif dtype == 4:
        values = codec.floats(data)
    else:
        raise ValueError(f"unknown parameter type {dtype}")
    if not dims:
        return values[0].item() if values.size else None
    return values.reshape(dims[::-1])


def _parse_parameters(buf: bytes, start: int, codec: _Codec, path: str) -> tuple[dict, list[str]]:
    """Walk the linked list of groups and parameters from byte ``start``."""
    group_names: dict[int, str] = {}
    group_desc: dict[int, str] = {}
    raw_params: list[tuple[int, C3DParameter]] = []
    notes: list[str] = []
    pos = start + 4
    end = len(buf)
    while pos + 2 <= end:
        name_len = abs(_sbyte(buf[pos]))
        group_id = _sbyte(buf[pos + 1])
        if name_len == 0 or group_id == 0:
            break
        name = _decode_text(buf[pos + 2 : pos + 2 + name_len]).upper()
        p = pos + 2 + name_len
        if p + 2 > end:
            break
        offset = codec.uint16(buf, p)
        next_pos = p + offset if offset else end
        p += 2
        try:
            if group_id < 0:
                desc_len = buf[p]
                group_names[-group_id] = name
                group_desc[-group_id] = _decode_text(buf[p + 1 : p + 1 + desc_len])
            else:
                dtype = _sbyte(buf[p])
                ndims = buf[p + 1]
                dims = tuple(int(d) for d in buf[p + 2 : p + 2 + ndims])
                p += 2 + ndims
                size = abs(dtype) * (int(np.prod(dims)) if dims else 1)
                if p + size > end:
                    raise ValueError("data past the end of the parameter section")
                value = _parameter_value(dtype, dims, buf[p : p + size], codec)
                p += size
                desc_len = buf[p] if p < end else 0
                desc = _decode_text(buf[p + 1 : p + 1 + desc_len])
                raw_params.append((group_id, C3DParameter("", name, value, desc, dtype, dims)))
        except (ValueError, IndexError) as exc:
            notes.append(f"parameter '{name}' could not be decoded ({exc}); it was skipped")
        if offset == 0 or next_pos <= pos:
            break
        pos = next_pos
    params: dict[str, dict[str, C3DParameter]] = {g: {} for g in group_names.values()}
    for gid, prm in raw_params:
        gname = group_names.get(gid, f"GROUP{gid}")
        prm.group = gname
        params.setdefault(gname, {})[prm.name] = prm
    if not params:
        raise InputError(
            "the parameter section holds no groups; the file is not a C3D file or is damaged", path=path
        )
    return params, notes


def _get(params: dict, group: str, name: str, default: Any = None) -> Any:
    p = params.get(group, {}).get(name)
    return default if p is None else p.value


def _as_list(value: Any) -> list:
    if value is None:
        return []
    if isinstance(value, str):
        return [value]
    if isinstance(value, np.ndarray):
        return value.ravel().tolist()
    if isinstance(value, list):
        return value
    return [value]


def _joined(params: dict, group: str, name: str) -> list:
    """A parameter with its continuations (LABELS, LABELS2, LABELS3 ...)."""
    out = _as_list(_get(params, group, name))
    k = 2
    while name + str(k) in params.get(group, {}):
        out += _as_list(_get(params, group, name + str(k)))
        k += 1
    return out


def _scalar(value: Any, default: float) -> float:
    values = _as_list(value)
    if not values:
        return default
    try:
        return float(values[0])
    except (TypeError, ValueError):
        return default


def _unique(labels: list[str], kind: str, path: str, notes: list[str]) -> list[str]:
    """Make labels unique (a duplicate gets ``_2``, ``_3``...), saying so."""
    seen: dict[str, int] = {}
    out = []
    for label in labels:
        if label in seen:
            seen[label] += 1
            new = f"{label}_{seen[label]}"
            msg = f"{path}: {kind} label '{label}' appears more than once; the copy was renamed '{new}'"
            note(notes, msg, stacklevel=4)
            out.append(new)
        else:
            seen[label] = 1
            out.append(label)
    return out
