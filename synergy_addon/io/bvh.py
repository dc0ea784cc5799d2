"""BVH (Biovision hierarchy) motion files: read, write, and map bones onto the model.

A BVH file is a hierarchy of joints (each with an ``OFFSET`` from its parent
and a list of ``CHANNELS``) followed by one line of channel values per frame.
Rotation channels are in degrees in the file and in radians here; position
channels keep the file's length unit (``BVHFile.length_unit_m`` converts).

Rotation convention (the one of the format, of Blender's importer and of
MotionBuilder): for a joint whose channels are ``Zrotation Xrotation
Yrotation`` the local rotation is ``R = Rz(z) @ Rx(x) @ Ry(y)``, i.e. the
matrices are multiplied in the order the channels are listed, and a point of
the child is carried to the parent by ``p_parent = offset + R @ p_child``.
Any order of the three rotation channels and any placement of the position
channels is accepted, on any joint.

The rotation helpers live in ``euler`` and the bone-to-segment mapping in
``bvh_bones``; both are importable from here.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

import numpy as np

from ..errors import InputError, SynergyWarning
from ._files import cut_mid_line, read_text
from .bvh_bones import (
    REQUIRED_SEGMENTS,
    SEGMENT_DOFS,
    SEGMENT_PATTERNS,
    _normalise,
    guess_bone_mapping,
    model_segments,
    segment_dofs,
)
from .bvh_write import write_bvh
from .euler import axis_rotation, euler_to_matrix, matrix_to_euler
from .limits import (
    MAX_ABS_ANGLE_DEG,
    MAX_ABS_POSITION_M,
    MAX_RATE_HZ,
    MIN_RATE_HZ,
    check_values,
)

__all__ = [
    "CHANNEL_NAMES",
    "REQUIRED_SEGMENTS",
    "SEGMENT_DOFS",
    "SEGMENT_PATTERNS",
    "BVHFile",
    "BVHJoint",
    "_normalise",
    "axis_rotation",
    "euler_to_matrix",
    "guess_bone_mapping",
    "guess_length_unit",
    "matrix_to_euler",
    "model_segments",
    "read_bvh",
    "segment_dofs",
    "write_bvh",
]

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_LOOKUP = {c.lower(): c for c in CHANNEL_NAMES}


@dataclass
class BVHJoint:
    """One joint of the hierarchy.

    Attributes:
        name: the joint (bone) name as in the file.
        parent: index of the parent joint in ``BVHFile.joints`` (None for a root).
        offset: position of the joint in its parent's frame, file length unit.
        channels: channel names in file order (e.g. ``["Zrotation", "Xrotation", "Yrotation"]``).
        end_site: offset of the ``End Site`` below this joint, or None.
        first_channel: column of the first channel of this joint in ``BVHFile.motion``.
    """

    name: str
    parent: int | None
    offset: np.ndarray
    channels: list[str]
    end_site: np.ndarray | None = None
    first_channel: int = 0

    @property
    def rotation_order(self) -> str:
        """The rotation axes in channel order, e.g. ``"ZXY"``."""
        return "".join(c[0] for c in self.channels if c.endswith("rotation"))


@dataclass
class BVHFile:
    """A BVH file in memory.

    Attributes:
        joints: the hierarchy in file order (a parent always comes before its children).
        frame_time_s: seconds between frames.
        motion: channel values, shape ``(n_frames, n_channels)``; rotations in
            radians, positions in the file's length unit.
        source: the file it came from.
        length_unit_m: metres per file length unit (a guess: 0.01 for
            centimetre files, see :func:`guess_length_unit`), used by
            :meth:`root_translation_m`.
        notes: what the reader skipped or changed, as sentences.
    """

    joints: list[BVHJoint]
    frame_time_s: float
    motion: np.ndarray
    source: str = ""
    length_unit_m: float = 0.01
    notes: list[str] = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        return self.motion.shape[0]

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.frame_time_s

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    def index(self, name: str) -> int:
        """Index of the joint ``name``; an :class:`InputError` lists the nearest names."""
        from ..errors import unknown_name_message

        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise InputError(unknown_name_message("bone", name, self.names), path=self.source or None)

    def children(self, index: int) -> list[int]:
        return [i for i, j in enumerate(self.joints) if j.parent == index]

    def channel_values(self, joint: int | str, channel: str) -> np.ndarray:
        """Values of one channel over the frames (radians or file length unit), or zeros if absent."""
        j = self.joints[self.index(joint) if isinstance(joint, str) else joint]
        if channel not in j.channels:
            return np.zeros(self.n_frames)
        return self.motion[:, j.first_channel + j.channels.index(channel)]

    def local_rotations(self) -> np.ndarray:
        """Local rotation of every joint, shape ``(n_frames, n_joints, 3, 3)``."""
        out = np.broadcast_to(np.eye(3), (self.n_frames, len(self.joints), 3, 3)).copy()
        for k, j in enumerate(self.joints):
            rot = [(c[0], j.first_channel + i) for i, c in enumerate(j.channels) if c.endswith("rotation")]
            if not rot:
                continue
            axes = "".join(a for a, _ in rot)
            out[:, k] = euler_to_matrix(self.motion[:, [col for _, col in rot]], axes)
        return out

    def local_translations(self) -> np.ndarray:
        """Local translation of every joint (offset plus position channels), ``(n_frames, n_joints, 3)``, file unit."""
        out = np.broadcast_to(
            np.array([j.offset for j in self.joints]), (self.n_frames, len(self.joints), 3)
        ).copy()
        for k, j in enumerate(self.joints):
            for i, c in enumerate(j.channels):
                if c.endswith("position"):
                    # position channels replace the offset on that axis, as Blender and MotionBuilder read them
                    out[:, k, "XYZ".index(c[0])] = self.motion[:, j.first_channel + i]
        return out

    def global_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """World rotation ``(n_frames, n_joints, 3, 3)`` and position ``(n_frames, n_joints, 3)`` (file unit)."""
        local_r = self.local_rotations()
        local_t = self.local_translations()
        rot = np.empty_like(local_r)
        pos = np.empty_like(local_t)
        for k, j in enumerate(self.joints):
            if j.parent is None:
                rot[:, k] = local_r[:, k]
                pos[:, k] = local_t[:, k]
            else:
                rot[:, k] = rot[:, j.parent] @ local_r[:, k]
                pos[:, k] = pos[:, j.parent] + np.einsum("fij,fj->fi", rot[:, j.parent], local_t[:, k])
        return rot, pos

    def rest_positions(self) -> np.ndarray:
        """Joint positions in the rest pose (all channels zero, offsets only), ``(n_joints, 3)``, file unit."""
        pos = np.zeros((len(self.joints), 3))
        for k, j in enumerate(self.joints):
            pos[k] = j.offset if j.parent is None else pos[j.parent] + j.offset
        return pos

    def root_translation_m(self) -> np.ndarray:
        """World position of the first root over the frames, ``(n_frames, 3)``, metres."""
        return self.local_translations()[:, 0] * self.length_unit_m


def _tokens_with_lines(text: str):
    for lineno, line in enumerate(text.splitlines(), start=1):
        for tok in line.split():
            yield tok, lineno


def guess_length_unit(bvh: BVHFile) -> float:
    """Metres per file unit, guessed from the standing height of the rest pose.

    A rest skeleton taller than 20 units is taken to be in centimetres (CMU,
    Mixamo, Bandai-Namco files), one between 3 and 20 in inches is not
    distinguishable from decimetres, so anything under 3 units is read as metres.
    """
    rest = bvh.rest_positions()
    ends = [rest[k] + j.end_site for k, j in enumerate(bvh.joints) if j.end_site is not None]
    pts = np.vstack([rest, *ends]) if ends else rest
    extent = float(np.max(np.ptp(pts, axis=0))) if len(pts) > 1 else 0.0
    if extent > 20:
        return 0.01
    if extent > 3:
        return 0.0254
    return 1.0


def read_bvh(path: str | PathLike) -> BVHFile:
    """Read a BVH file; rotations in radians, positions in the file unit.

    Raises :class:`InputError` for an unknown channel name (naming the line and
    joint), a malformed hierarchy or non-numeric motion values. A file with
    fewer frames than its ``Frames:`` line promises is read up to what is
    there, with a :class:`SynergyWarning`.
    """
    path = Path(path)
    text = read_text(path)
    head, body = _split_motion(text, path)
    joints = _parse_hierarchy(head, path)
    n_channels = sum(len(j.channels) for j in joints)
    frame_time, values, notes = _parse_motion(body, path, n_channels, head.count("\n") + 2)
    rot = _rotation_columns(joints)
    values[:, rot] = np.radians(values[:, rot])
    bvh = BVHFile(joints=joints, frame_time_s=frame_time, motion=values, source=str(path), notes=notes)
    bvh.length_unit_m = guess_length_unit(bvh)
    _check_motion_values(bvh)
    return bvh


def _split_motion(text: str, path: Path) -> tuple[str, str]:
    m = re.search(r"(?im)^\s*MOTION\s*$", text)
    if not text.lstrip().upper().startswith("HIERARCHY"):
        raise InputError("not a BVH file: it must start with HIERARCHY", path=path)
    if m is None:
        raise InputError("no MOTION section after the hierarchy; the file is truncated", path=path)
    return text[: m.start()], text[m.end() :]


def _number(tokens: list[tuple[str, int]], idx: int, what: str, path: Path) -> float:
    """The finite number at token ``idx`` of the hierarchy (an InputError naming its line)."""
    tok, line = tokens[idx] if idx < len(tokens) else ("end of file", tokens[-1][1])
    try:
        x = float(tok)
    except ValueError:
        raise InputError(f"line {line}: expected a number for {what}, found '{tok}'", path=path) from None
    if not np.isfinite(x):
        raise InputError(f"line {line}: {what} is '{tok}'; it must be a finite number", path=path)
    return x


def _read_channels(tokens: list[tuple[str, int]], i: int, joint: BVHJoint, path: Path) -> int:
    """The CHANNELS line at token ``i`` onto ``joint`` (canonical names); returns how many."""
    line = tokens[i][1]
    n = _channel_count(tokens, i + 1, path)
    names = [t for t, _ in tokens[i + 2 : i + 2 + n]]
    for t, ln in tokens[i + 2 : i + 2 + n]:
        canonical = _CHANNEL_LOOKUP.get(t.lower())
        if canonical is None:
            raise InputError(
                f"line {ln}: unknown channel '{t}' on joint '{joint.name}'; BVH channels are "
                f"{', '.join(CHANNEL_NAMES)}",
                path=path,
                channel=t,
            )
        if canonical in joint.channels:
            raise InputError(f"line {ln}: channel '{t}' twice on joint '{joint.name}'", path=path)
        joint.channels.append(canonical)
    if len(names) != n:
        raise InputError(f"line {line}: joint '{joint.name}' declares {n} channels", path=path)
    return n


def _parse_hierarchy(head: str, path: Path) -> list[BVHJoint]:
    tokens = list(_tokens_with_lines(head))
    joints: list[BVHJoint] = []
    stack: list[int | None] = []  # joint index per open brace (None for End Site)
    pending: tuple[str, int | None] | None = None
    in_end_site = False
    col = 0
    i = 1  # skip HIERARCHY
    current: int | None = None

    while i < len(tokens):
        tok, line = tokens[i]
        key = tok.upper()
        if key in ("ROOT", "JOINT"):
            if i + 1 >= len(tokens):
                raise InputError(f"line {line}: {tok} without a name", path=path)
            name = tokens[i + 1][0]
            parent = current if key == "JOINT" else None
            if key == "JOINT" and current is None:
                raise InputError(f"line {line}: JOINT '{name}' outside any ROOT", path=path)
            pending = (name, parent)
            i += 2
        elif key == "END":
            in_end_site = True
            i += 2  # "End Site"
        elif tok == "{":
            if in_end_site:
                stack.append(None)
            elif pending is not None:
                joints.append(BVHJoint(name=pending[0], parent=pending[1], offset=np.zeros(3), channels=[]))
                current = len(joints) - 1
                stack.append(current)
                pending = None
            else:
                raise InputError(f"line {line}: '{{' without a ROOT, JOINT or End Site before it", path=path)
            i += 1
        elif tok == "}":
            if not stack:
                raise InputError(f"line {line}: unbalanced '}}'", path=path)
            closed = stack.pop()
            if closed is None:
                in_end_site = False
            else:
                current = joints[closed].parent
            i += 1
        elif key == "OFFSET":
            off = np.array([_number(tokens, i + 1 + a, "OFFSET", path) for a in range(3)])
            if in_end_site:
                joints[current].end_site = off
            elif current is not None:
                joints[current].offset = off
            i += 4
        elif key == "CHANNELS":
            if current is None or in_end_site:
                raise InputError(f"line {line}: CHANNELS outside a joint", path=path)
            n = _read_channels(tokens, i, joints[current], path)
            joints[current].first_channel = col
            col += n
            i += 2 + n
        else:
            raise InputError(f"line {line}: unexpected '{tok}' in the hierarchy", path=path)
    if stack:
        raise InputError("the hierarchy has unclosed braces; the file is truncated", path=path)
    if not joints:
        raise InputError("the hierarchy has no ROOT joint", path=path)
    return joints


def _channel_count(tokens: list[tuple[str, int]], idx: int, path: Path) -> int:
    """The number after CHANNELS: a whole number from 0 to 6 (three positions, three rotations)."""
    tok, line = tokens[idx] if idx < len(tokens) else ("end of file", tokens[-1][1])
    if not tok.isdigit() or int(tok) > len(CHANNEL_NAMES):
        raise InputError(
            f"line {line}: the channel count is '{tok}'; it must be a whole number from 0 to {len(CHANNEL_NAMES)}",
            path=path,
            field="CHANNELS",
        )
    return int(tok)


def _check_motion_values(bvh: BVHFile) -> None:
    """Refuse offsets and positions beyond MAX_ABS_POSITION_M and rotations beyond MAX_ABS_ANGLE_DEG."""
    unit = bvh.length_unit_m
    for j in bvh.joints:
        for off in (j.offset, j.end_site):
            if off is not None and np.max(np.abs(off)) * unit > MAX_ABS_POSITION_M:
                raise InputError(
                    f"joint '{j.name}' has an OFFSET of {np.max(np.abs(off)):g} file units "
                    f"({np.max(np.abs(off)) * unit:g} m); offsets must lie within {MAX_ABS_POSITION_M:g} m",
                    path=bvh.source,
                    field="OFFSET",
                )
    names = [f"{j.name} {c}" for j in bvh.joints for c in j.channels]
    rot = _rotation_columns(bvh.joints)
    pos = np.setdiff1d(np.arange(bvh.motion.shape[1]), rot)
    deg = np.degrees(bvh.motion[:, rot])
    check_values(deg, path=bvh.source, limit=MAX_ABS_ANGLE_DEG, unit="degrees", names=[names[c] for c in rot],
                 kind="rotation", axis_rows=False)  # fmt: skip
    check_values(bvh.motion[:, pos] * unit, path=bvh.source, limit=MAX_ABS_POSITION_M, unit="m",
                 names=[names[c] for c in pos], kind="position", axis_rows=False)  # fmt: skip


def _parse_motion(body: str, path: Path, n_channels: int, first_line: int):
    lines = body.splitlines()
    notes: list[str] = []
    n_frames = None
    frame_time = None
    k = 0
    while k < len(lines) and (n_frames is None or frame_time is None):
        line = lines[k].strip()
        k += 1
        if not line:
            continue
        low = line.lower()
        if low.startswith("frames:"):
            try:
                n_frames = int(line.split(":", 1)[1])
            except ValueError:
                raise InputError(f"line {first_line + k - 1}: bad 'Frames:' value", path=path) from None
        elif low.startswith("frame time:"):
            try:
                frame_time = float(line.split(":", 1)[1])
            except ValueError:
                raise InputError(f"line {first_line + k - 1}: bad 'Frame Time:' value", path=path) from None
        else:
            raise InputError(
                f"line {first_line + k - 1}: expected 'Frames:' and 'Frame Time:' after MOTION", path=path
            )
    if n_frames is None or frame_time is None:
        raise InputError("the MOTION section lacks 'Frames:' or 'Frame Time:'", path=path)
    if n_frames < 1:
        raise InputError(f"'Frames:' is {n_frames}; the file must hold at least one frame", path=path,
                         field="Frames")  # fmt: skip
    if not 1 / MAX_RATE_HZ <= frame_time <= 1 / MIN_RATE_HZ:
        raise InputError(
            f"'Frame Time:' is {frame_time:g}; it must be positive seconds, from {1 / MAX_RATE_HZ:g} to "
            f"{1 / MIN_RATE_HZ:g} s ({MAX_RATE_HZ:g} to {MIN_RATE_HZ:g} frames per second)",
            path=path,
            field="Frame Time",
        )
    rows = []
    for offset, line in enumerate(lines[k:]):
        parts = line.split()
        if not parts:
            continue
        lineno = first_line + k + offset
        if offset == len(lines[k:]) - 1 and cut_mid_line(body):
            # no line end: the file was cut short, maybe inside a number
            notes.append(f"line {lineno}: the last frame has no line end (the file was cut short); dropped")
            break
        if len(parts) != n_channels:
            if len(rows) < n_frames and offset == len(lines[k:]) - 1:
                notes.append(f"line {lineno}: last frame has {len(parts)} of {n_channels} values; dropped")
                break
            raise InputError(
                f"line {lineno}: {len(parts)} values for {n_channels} channels", path=path, frame=len(rows)
            )
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise InputError(f"line {lineno}: non-numeric motion value", path=path, frame=len(rows)) from None
    if not rows:
        raise InputError(f"'Frames:' promises {n_frames} frames but no line of values follows", path=path)
    if len(rows) < n_frames:
        notes.append(
            f"the header promises {n_frames} frames but the file has {len(rows)}; read what is there"
        )
    elif len(rows) > n_frames:
        notes.append(
            f"the file has {len(rows)} frames, more than the {n_frames} of its header; all were read"
        )
    for note in notes:
        warnings.warn(f"{path}: {note}", SynergyWarning, stacklevel=3)
    values = np.array(rows, dtype=float).reshape(len(rows), n_channels)
    if not np.all(np.isfinite(values)):
        bad = int(np.argwhere(~np.isfinite(values))[0, 0])
        raise InputError("NaN or infinite motion value", path=path, frame=bad)
    return frame_time, values, notes


def _rotation_columns(joints: list[BVHJoint]) -> np.ndarray:
    cols = [j.first_channel + i for j in joints for i, c in enumerate(j.channels) if c.endswith("rotation")]
    return np.array(cols, dtype=int)
