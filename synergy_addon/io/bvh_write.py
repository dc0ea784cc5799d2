"""Writing a :class:`~synergy_addon.io.bvh.BVHFile` back to a BVH file
(rotations in degrees, joints in hierarchy order), atomically."""

from __future__ import annotations

from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._files import write_text_atomic

if TYPE_CHECKING:
    from .bvh import BVHFile


def write_bvh(path: str | PathLike, bvh: BVHFile, precision: int = 6) -> None:
    """Write ``bvh`` as a BVH file (rotations back to degrees), atomically."""
    path = Path(path)
    lines = ["HIERARCHY"]

    def fmt(v: np.ndarray) -> str:
        return " ".join(f"{x:.{precision}f}" for x in v)

    def emit(k: int, depth: int) -> None:
        j = bvh.joints[k]
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if j.parent is None else 'JOINT'} {j.name}")
        lines.append(pad + "{")
        lines.append(f"{pad}\tOFFSET {fmt(j.offset)}")
        lines.append(f"{pad}\tCHANNELS {len(j.channels)} {' '.join(j.channels)}".rstrip())
        for c in bvh.children(k):
            emit(c, depth + 1)
        if j.end_site is not None:
            lines.extend([f"{pad}\tEnd Site", pad + "\t{", f"{pad}\t\tOFFSET {fmt(j.end_site)}", pad + "\t}"])
        lines.append(pad + "}")

    for k, j in enumerate(bvh.joints):
        if j.parent is None:
            emit(k, 0)
    # the file's channel order may differ from the in-memory columns after edits: rebuild it
    order = [bvh.joints[k] for k in _file_order(bvh)]
    cols = [j.first_channel + i for j in order for i in range(len(j.channels))]
    data = bvh.motion[:, cols].copy()
    rot = [n for n, c in enumerate(c for j in order for c in j.channels) if c.endswith("rotation")]
    data[:, rot] = np.degrees(data[:, rot])
    lines += ["MOTION", f"Frames: {bvh.n_frames}", f"Frame Time: {bvh.frame_time_s:.8f}"]
    lines += [fmt(row) for row in data]
    write_text_atomic(path, "\n".join(lines) + "\n")


def _file_order(bvh: BVHFile) -> list[int]:
    order: list[int] = []

    def visit(k: int) -> None:
        order.append(k)
        for c in bvh.children(k):
            visit(c)

    for k, j in enumerate(bvh.joints):
        if j.parent is None:
            visit(k)
    return order
