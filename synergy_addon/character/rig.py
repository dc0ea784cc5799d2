"""The built-in armature in Blender's conventions: the bone names of Blender's
human metarig (Rigify), facing -Y, and the one table that maps them to the
solver's OpenSim-style segments. Pure data and numpy, no bpy.

The solver's global frame is X forward, Y left, Z up; Blender's metarig
faces -Y with the character's left on +X, so a model vector ``v`` is
``MODEL_TO_BLENDER @ v`` in the armature (a -90 degree turn about Z).

Each model segment is carried by one bone (``SEGMENT_BONES``); the forearm's
two model segments (ulna: elbow flexion, radius: pronation) share the bone
``forearm.*``, so an animator sees one forearm with two rotations. Bones
with no model segment of their own (``EXTRA_BONES``) are rigid parts of
their parent's segment (the upper spine, the neck and head) or helpers
Rigify's leg needs (``heel.02.*``). The solver has no DoF for the head, the
clavicles or the toes: their bones are keyed at the pose the recording
implies (rest relative to their parent), so layers and Rigify controls can
animate them on top.
"""

from __future__ import annotations

import numpy as np

MODEL_TO_BLENDER = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

_SIDES = {"r": "R", "l": "L"}


def _sided(table: dict) -> dict:
    """The table with each ``{s}``/``{S}`` key written out for both sides (values too, when text)."""
    out = {}
    for seg, bone in table.items():
        if "{s}" in seg or "{S}" in seg:
            for model, blender in _SIDES.items():
                out[seg.format(s=model, S=blender)] = (
                    bone.format(S=blender) if isinstance(bone, str) else bone
                )
        else:
            out[seg] = bone
    return out


# model segment -> bone of the built-in armature (Blender human metarig names)
SEGMENT_BONES: dict[str, str] = _sided(
    {
        "pelvis": "spine",
        "torso": "spine.001",
        "head": "spine.004",
        "clavicle_{s}": "shoulder.{S}",
        "humerus_{s}": "upper_arm.{S}",
        "ulna_{s}": "forearm.{S}",
        "radius_{s}": "forearm.{S}",
        "hand_{s}": "hand.{S}",
        "femur_{s}": "thigh.{S}",
        "tibia_{s}": "shin.{S}",
        "calcn_{s}": "foot.{S}",
        "toes_{s}": "toe.{S}",
    }
)

# bone -> (parent bone, segment it belongs to, start and end as fractions of the segment's tip)
# The torso is split into three spine bones and the head segment into neck
# and head as in the metarig; they move rigidly with their segment.
EXTRA_BONES: dict[str, tuple[str, str, float, float]] = {
    "spine.002": ("spine.001", "torso", 0.35, 0.7),
    "spine.003": ("spine.002", "torso", 0.7, 1.0),
    "spine.005": ("spine.004", "head", 0.2, 0.35),
    "spine.006": ("spine.005", "head", 0.35, 1.0),
}
# where a segment's own bone ends, as a fraction of its tip (the rest is EXTRA_BONES)
BONE_SPAN: dict[str, float] = {"torso": 0.35, "head": 0.2}

# Rigify rig types of the metarig (rigify_type on the pose bones), so Rigify generates a control rig
RIGIFY_TYPES: dict[str, str] = _sided(
    {
        "spine": "spines.basic_spine",
        "spine.004": "spines.super_head",
        "shoulder.{S}": "basic.super_copy",
        "upper_arm.{S}": "limbs.arm",
        "thigh.{S}": "limbs.leg",
    }
)
HEEL = "heel.02.{S}"
# bones that start a chain of their own although they touch their parent (as in the metarig)
UNCONNECTED = ("spine.004", "upper_arm.L", "upper_arm.R")


# The rest pose bends the elbows and knees a little, as the metarig does, so
# Rigify can tell which way they bend (a straight chain has no pole), and
# holds the arms 10 degrees out so the body's hands stay clear of the thighs.
# The elbow and knee bends are the first DoF of their bones, whose channels
# stay Euler angles (q - rest); the shoulder, a ball joint, turns by quaternion.
REST_BEND_DEG: dict[str, float] = _sided(
    {"elbow_flexion_{s}": 5.0, "knee_angle_{s}": 5.0, "shoulder_adduction_{s}": -10.0}
)


def rest_pose(skeleton) -> np.ndarray:
    """Joint coordinates of the armature's rest pose: standing, elbows and knees bent (rad, m)."""
    q = skeleton.standing_pose().copy()
    for name, deg in REST_BEND_DEG.items():
        if name in skeleton.dof_names:
            q[skeleton.dof_index(name)] = np.radians(deg)
    return q


def bone_of(segment: str) -> str:
    """The built-in armature's bone for a model segment (KeyError for an unknown one)."""
    return SEGMENT_BONES[segment]


def segments_of(bone: str) -> list[str]:
    """The model segments a bone carries, proximal first (the forearm: ulna, radius)."""
    return [seg for seg, b in SEGMENT_BONES.items() if b == bone]


def parent_bone(segment: str, parent_segment: str | None) -> str | None:
    """The bone a segment's bone hangs from (the last spine bone for the clavicles and the neck)."""
    if parent_segment is None:
        return None
    if parent_segment == "torso" and segment in ("head", "clavicle_r", "clavicle_l"):
        return "spine.003"
    return SEGMENT_BONES[parent_segment]


def to_blender(v) -> np.ndarray:
    """A model vector (or rows of vectors) in the armature's frame."""
    return np.asarray(v, dtype=float) @ MODEL_TO_BLENDER.T


# ----------------------------------------------------------------------------- Rigify control rigs

RIGIFY_PREFIXES = ("ORG-", "DEF-", "MCH-")
# the metarig bones whose pose a Rigify rig generated from the built-in armature is keyed with, in
# order: a bone's controls hang (through Rigify's helper bones) from the controls before it
_RIGIFY_LEVELS: tuple[tuple[str, ...], ...] = (
    ("spine",),
    ("spine.001", "spine.002", "spine.003"),
    ("shoulder.{S}", "thigh.{S}"),
    ("upper_arm.{S}", "shin.{S}"),
    ("forearm.{S}", "foot.{S}"),
    ("hand.{S}", "toe.{S}"),
)
# the limbs' IK/FK switch (a custom property of these bones; 1.0 = FK)
RIGIFY_FK_SWITCHES: tuple[tuple[str, str], ...] = tuple(
    (f"{b}_parent.{S}", "IK_FK") for b in ("upper_arm", "thigh") for S in _SIDES.values()
)


def metarig_name(bone: str) -> str:
    """A Rigify bone's metarig name: ``ORG-upper_arm.R`` -> ``upper_arm.R`` (other names unchanged)."""
    for prefix in RIGIFY_PREFIXES:
        if bone.startswith(prefix):
            return bone[len(prefix) :]
    return bone


def _fk_name(bone: str) -> str:
    """``upper_arm.R`` -> ``upper_arm_fk.R`` (Rigify's FK control of a limb bone)."""
    base, dot, side = bone.rpartition(".")
    return f"{base}_fk.{side}" if dot and side in _SIDES.values() else f"{bone}_fk"


def rigify_controls(bone_names) -> list[list[tuple[str, str]]]:
    """The controls of a Rigify rig to key, ``[[(control, metarig bone), ...], ...]`` level by level.

    The rig is recognised by its ``ORG-`` bones (the metarig's bones, kept
    by Rigify with their rest pose); each is keyed through its animator's
    control, found from the names: the limb's FK control (``upper_arm_fk.R``),
    else the control of the same name (``shoulder.R``, ``toe.R``), else the
    spine's tweak (``tweak_spine.001``); the spine's root also moves ``torso``.
    Each level's controls hang only from those of earlier levels. Empty
    when the names are not a Rigify rig's of a metarig with these bones.
    """
    names = set(bone_names)
    org = {metarig_name(n) for n in names if n.startswith("ORG-")}
    levels: list[list[tuple[str, str]]] = []
    if "spine" in org and "torso" in names:
        levels.append([("torso", "spine")])
    for level in _RIGIFY_LEVELS:
        pairs = []
        for pattern in level:
            for bone in dict.fromkeys(pattern.format(S=S) for S in _SIDES.values()):
                if bone not in org:
                    continue
                control = next(
                    (c for c in (_fk_name(bone), bone, f"tweak_{bone}") if c in names and c != f"ORG-{bone}"),
                    None,
                )
                if control is not None:
                    pairs.append((control, bone))
        if pairs:
            levels.append(pairs)
    return levels if len(levels) > 1 else []
