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
"""

from __future__ import annotations

import difflib
import re
import warnings
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

import numpy as np

from ..errors import InputError, SynergyWarning
from ._files import cut_mid_line, read_text, write_text_atomic
from .limits import (
    MAX_ABS_ANGLE_DEG,
    MAX_ABS_POSITION_M,
    MAX_RATE_HZ,
    MIN_RATE_HZ,
    check_values,
)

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


def euler_to_matrix(angles: np.ndarray, axes: str) -> np.ndarray:
    """Rotation matrices ``R = R_a0(angles[..., 0]) @ R_a1(...) @ ...`` for axes like ``"ZXY"``; radians."""
    angles = np.asarray(angles, dtype=float)
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for i, a in enumerate(axes):
        out = out @ axis_rotation(a, angles[..., i])
    return out


def axis_rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices about the coordinate axis ``"X"``, ``"Y"`` or ``"Z"`` by ``angle`` radians."""
    angle = np.asarray(angle, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(angle), np.zeros_like(angle)
    if axis == "X":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "Y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    elif axis == "Z":
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    else:
        raise ValueError(f"axis must be X, Y or Z, not {axis!r}")
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def matrix_to_euler(rot: np.ndarray, axes: str) -> np.ndarray:
    """Angles (radians) ``(..., 3)`` such that ``euler_to_matrix(angles, axes) == rot`` for a Tait-Bryan order.

    The middle angle is in [-pi/2, pi/2]; at gimbal lock the first angle takes the whole rotation.
    """
    if len(axes) != 3 or len(set(axes)) != 3:
        raise ValueError(f"Tait-Bryan order of three distinct axes expected, got {axes!r}")
    i, j, k = ("XYZ".index(a) for a in axes)
    # sign of the permutation (i, j, k): +1 for XYZ, YZX, ZXY
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    rot = np.asarray(rot, dtype=float)
    r_ik = rot[..., i, k]
    b = np.arcsin(np.clip(sign * r_ik, -1.0, 1.0))
    a = np.arctan2(-sign * rot[..., j, k], rot[..., k, k])
    c = np.arctan2(-sign * rot[..., i, j], rot[..., i, i])
    locked = np.abs(sign * r_ik) > 1 - 1e-12
    if np.any(locked):
        a_l = np.arctan2(sign * rot[..., k, j], rot[..., j, j])
        a = np.where(locked, a_l, a)
        c = np.where(locked, 0.0, c)
    return np.stack([a, b, c], axis=-1)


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


def _parse_hierarchy(head: str, path: Path) -> list[BVHJoint]:
    tokens = list(_tokens_with_lines(head))
    joints: list[BVHJoint] = []
    stack: list[int | None] = []  # joint index per open brace (None for End Site)
    pending: tuple[str, int | None] | None = None
    in_end_site = False
    col = 0
    i = 1  # skip HIERARCHY
    current: int | None = None

    def number(idx: int, what: str) -> float:
        tok, line = tokens[idx] if idx < len(tokens) else ("end of file", tokens[-1][1])
        try:
            x = float(tok)
        except ValueError:
            raise InputError(f"line {line}: expected a number for {what}, found '{tok}'", path=path) from None
        if not np.isfinite(x):
            raise InputError(f"line {line}: {what} is '{tok}'; it must be a finite number", path=path)
        return x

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
            off = np.array([number(i + 1 + a, "OFFSET") for a in range(3)])
            if in_end_site:
                joints[current].end_site = off
            elif current is not None:
                joints[current].offset = off
            i += 4
        elif key == "CHANNELS":
            if current is None or in_end_site:
                raise InputError(f"line {line}: CHANNELS outside a joint", path=path)
            n = _channel_count(tokens, i + 1, path)
            joint = joints[current]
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
            joint.first_channel = col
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


# --- bone naming families --------------------------------------------------------------------
# Model segment -> name patterns (regular expressions on the normalised bone name: prefix such as
# "mixamorig:" removed, lower case, separators dropped, side marker replaced by "{s}" = l or r).
# CMU: Hips, LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase, LowerBack, Spine, Spine1, Neck, Head,
#      LeftShoulder, LeftArm, LeftForeArm, LeftHand.
# Mixamo: mixamorig:Hips, Spine, Spine1, Spine2, Neck, Head, LeftShoulder, LeftArm, LeftForeArm,
#      LeftHand, LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase.
# Bandai-Namco motion dataset: Hips, Spine, Chest, Neck, Head, Shoulder_L, UpperArm_L, LowerArm_L,
#      Hand_L, UpperLeg_L, LowerLeg_L, Foot_L, Toes_L.
SEGMENT_PATTERNS: dict[str, tuple[str, ...]] = {
    "pelvis": (r"hips?", r"pelvis", r"root", r"jointroot"),
    "torso": (r"spine2", r"chest", r"spine1", r"upperchest", r"thorax", r"spine", r"torso"),
    "head": (r"head",),
    "clavicle_{s}": (r"{s}shoulder", r"{s}clavicle", r"{s}collar"),
    "humerus_{s}": (r"{s}(upper)?arm", r"{s}humerus"),
    "radius_{s}": (r"{s}(fore|lower)arm", r"{s}radius", r"{s}elbow", r"{s}ulna"),
    "hand_{s}": (r"{s}hand", r"{s}wrist"),
    "femur_{s}": (r"{s}(up|upper)leg", r"{s}thigh", r"{s}femur", r"{s}hip"),
    "tibia_{s}": (r"{s}(lower)?leg", r"{s}shin", r"{s}knee", r"{s}tibia", r"{s}calf"),
    "calcn_{s}": (r"{s}foot", r"{s}ankle", r"{s}calcn"),
    "toes_{s}": (r"{s}toe(base|s)?", r"{s}toes"),
}

# The DoF each model segment's rotation (relative to its parent segment) drives; see motion.py.
SEGMENT_DOFS: dict[str, tuple[str, ...]] = {
    "pelvis": ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty", "pelvis_tz"),
    "torso": ("lumbar_extension", "lumbar_bending", "lumbar_rotation"),
    "head": ("neck_flexion", "neck_bending", "neck_rotation"),
    "humerus_{s}": ("shoulder_flexion_{s}", "shoulder_adduction_{s}", "shoulder_rotation_{s}"),
    "radius_{s}": ("elbow_flexion_{s}", "pro_sup_{s}"),
    "hand_{s}": ("wrist_flexion_{s}", "wrist_deviation_{s}"),
    "femur_{s}": ("hip_flexion_{s}", "hip_adduction_{s}", "hip_rotation_{s}"),
    "tibia_{s}": ("knee_angle_{s}",),
    "calcn_{s}": ("ankle_angle_{s}", "subtalar_angle_{s}"),
    "toes_{s}": ("mtp_angle_{s}",),
}

# Segments the muscle-driven DoF need; a BVH that cannot provide them is refused.
REQUIRED_SEGMENTS = ("pelvis", "torso", "humerus_r", "radius_r", "hand_r")


def model_segments() -> list[str]:
    """The model segments a BVH bone can be mapped onto, right side first."""
    out = []
    for seg in SEGMENT_PATTERNS:
        out += [seg.format(s="r"), seg.format(s="l")] if "{s}" in seg else [seg]
    return list(dict.fromkeys(out))


def segment_dofs(segment: str) -> tuple[str, ...]:
    """The model DoF names driven by ``segment``'s rotation."""
    side = segment[-1] if segment.endswith(("_r", "_l")) else ""
    key = segment[:-1] + "{s}" if side else segment
    return tuple(d.format(s=side) for d in SEGMENT_DOFS.get(key, ()))


_PREFIX = re.compile(r"^.*[:|]")  # "mixamorig:Hips", "Armature|Hips"


def _normalise(name: str) -> tuple[str, str]:
    """(name without side marker, side 'l'/'r'/'') of a bone name."""
    base = _PREFIX.sub("", name)
    base = re.sub(r"^(bip\d*|joint|def|mixamorig\d*)[_\s.]*", "", base, flags=re.IGNORECASE)
    side = ""
    patterns = [
        (r"^(left|right)", 1),
        (r"(left|right)$", 1),
        (r"^([lr])(?=[A-Z_.\s])", 1),
        (r"[_.\s]([lr])$", 1),
        (r"^([lr])[_.\s]", 1),
    ]
    for pat, group in patterns:
        m = re.search(pat, base, flags=0 if "A-Z" in pat else re.IGNORECASE)
        if m:
            side = m.group(group)[0].lower()
            base = base[: m.start(group)] + base[m.end(group) :]
            break
    return re.sub(r"[^a-z0-9]", "", base.lower()), side


# The model segment above each one, to find candidate bones by position in the hierarchy.
_PARENT_SEGMENT = {
    "torso": "pelvis",
    "head": "torso",
    "clavicle": "torso",
    "humerus": "clavicle",
    "radius": "humerus",
    "hand": "radius",
    "femur": "pelvis",
    "tibia": "femur",
    "calcn": "tibia",
    "toes": "calcn",
}


def _candidates(bvh: BVHFile, seg: str, mapping: dict[str, str], used: set[str], n: int = 4) -> list[str]:
    """Unmapped bones that could be ``seg``: below its nearest mapped ancestor, nearest first, then by name."""
    base, _, side = seg.partition("_")
    up = _PARENT_SEGMENT.get(base)
    anchor = None
    while up is not None:
        key = up if up in ("pelvis", "torso", "head") else f"{up}_{side}"
        if key in mapping:
            anchor = bvh.index(mapping[key])
            break
        up = _PARENT_SEGMENT.get(up)
    found: list[str] = []
    if anchor is not None:
        level = [anchor]
        for _ in range(4):
            level = [c for k in level for c in bvh.children(k)]
            found += [bvh.joints[c].name for c in level if bvh.joints[c].name not in used]
    unmapped = [nm for nm in bvh.names if nm not in used]
    by_name = difflib.get_close_matches(base, [nm.lower() for nm in unmapped], n=n, cutoff=0.3)
    found += [nm for nm in unmapped if nm.lower() in by_name]
    return list(dict.fromkeys(found))[:n] or unmapped[:n]


def guess_bone_mapping(bvh: BVHFile, required: tuple[str, ...] = REQUIRED_SEGMENTS) -> dict[str, str]:
    """Map model segments onto BVH bones from the names (CMU, Mixamo, Bandai-Namco and similar).

    Returns ``{model_segment: bone_name}`` for every segment found. Each
    segment takes the first pattern of :data:`SEGMENT_PATTERNS` that matches
    a bone; for the torso the bone highest up the spine below the neck wins.
    Raises :class:`InputError` when a segment of ``required`` is not found,
    naming the DoF left unmapped and listing candidate bones.
    """
    normalised = {j.name: _normalise(j.name) for j in bvh.joints}
    mapping: dict[str, str] = {}
    used: set[str] = set()
    for key, patterns in SEGMENT_PATTERNS.items():
        sides = ("r", "l") if "{s}" in key else ("",)
        for side in sides:
            seg = key.format(s=side)
            for pat in patterns:
                rx = re.compile("^" + pat.replace("{s}", "") + "$")
                hits = [
                    n
                    for n, (base, sd) in normalised.items()
                    if sd == side and n not in used and rx.match(base)
                ]
                if hits:
                    mapping[seg] = hits[0]
                    used.add(hits[0])
                    break
    missing = [s for s in required if s not in mapping]
    if missing:
        lines = []
        for seg in missing:
            dofs = ", ".join(segment_dofs(seg)) or "none"
            cands = _candidates(bvh, seg, mapping, used)
            lines.append(f"segment '{seg}' (DoF {dofs}): candidates {', '.join(cands) or 'none'}")
        raise InputError(
            "cannot map the skeleton's bones onto the model: "
            + "; ".join(lines)
            + ". Give the mapping explicitly (model segment -> bone name).",
            path=bvh.source or None,
        )
    return mapping
