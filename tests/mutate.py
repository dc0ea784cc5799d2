"""Byte-level mutations of recordings for the regression and fuzz tests.

``c3d_slots`` walks a C3D parameter section and says where each
parameter's type byte and data lie, so a test can set ``POINT:USED`` to 0 or
store ``ANALOG:OFFSET`` as text without a writer that would refuse it.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np


@dataclass
class Slot:
    """Where one C3D parameter lives in the file's bytes."""

    group: str
    name: str
    type_at: int  # byte offset of the type byte
    data_at: int  # byte offset of the first data byte
    dtype: int
    dims: tuple[int, ...]

    @property
    def size(self) -> int:
        return abs(self.dtype) * (int(np.prod(self.dims)) if self.dims else 1)


def c3d_endian(buf: bytes) -> str:
    pstart = (buf[0] - 1) * 512
    return ">" if buf[pstart + 3] == 86 else "<"


def c3d_slots(buf: bytes) -> dict[str, Slot]:
    """``{"GROUP:NAME": Slot}`` of an (Intel or MIPS) C3D file's parameters."""
    e = c3d_endian(buf)
    pos = (buf[0] - 1) * 512 + 4
    groups: dict[int, str] = {}
    raw = []
    while pos + 2 <= len(buf):
        n = abs(struct.unpack("b", buf[pos : pos + 1])[0])
        gid = struct.unpack("b", buf[pos + 1 : pos + 2])[0]
        if n == 0 or gid == 0:
            break
        name = buf[pos + 2 : pos + 2 + n].decode("latin-1").upper()
        p = pos + 2 + n
        (offset,) = struct.unpack(e + "H", buf[p : p + 2])
        if gid < 0:
            groups[-gid] = name
        else:
            dtype = struct.unpack("b", buf[p + 2 : p + 3])[0]
            nd = buf[p + 3]
            dims = tuple(buf[p + 4 : p + 4 + nd])
            raw.append((gid, name, p + 2, p + 4 + nd, dtype, dims))
        if offset == 0:
            break
        pos = p + offset
    return {
        f"{groups.get(g, '?')}:{nm}": Slot(groups.get(g, "?"), nm, t, d, dt, dm)
        for g, nm, t, d, dt, dm in raw
    }


def set_c3d_number(buf: bytes, key: str, value: float, index: int = 0) -> bytes:
    """``buf`` with item ``index`` of the numeric parameter ``key`` set to ``value``."""
    s = c3d_slots(buf)[key]
    e = c3d_endian(buf)
    out = bytearray(buf)
    if s.dtype == 2:
        out[s.data_at + 2 * index : s.data_at + 2 * index + 2] = struct.pack(e + "h", int(value))
    elif s.dtype == 4:
        out[s.data_at + 4 * index : s.data_at + 4 * index + 4] = struct.pack(e + "f", value)
    elif s.dtype == 1:
        out[s.data_at + index] = int(value) & 0xFF
    else:
        raise ValueError(f"{key} is not numeric")
    return bytes(out)


def set_c3d_type(buf: bytes, key: str, dtype: int) -> bytes:
    """``buf`` with the type byte of ``key`` changed (e.g. -1: its bytes read as text)."""
    s = c3d_slots(buf)[key]
    out = bytearray(buf)
    out[s.type_at] = dtype & 0xFF
    return bytes(out)


def set_header_word(buf: bytes, word: int, value: int) -> bytes:
    """``buf`` with the 1-based 16-bit header word ``word`` set to ``value``."""
    e = c3d_endian(buf)
    out = bytearray(buf)
    out[2 * (word - 1) : 2 * word] = struct.pack(e + "H", value & 0xFFFF)
    return bytes(out)
