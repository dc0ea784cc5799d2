"""Which BVH bone is which model segment: the naming families of CMU, Mixamo,
Bandai-Namco and similar skeletons, and the DoF each segment drives.

:func:`guess_bone_mapping` maps the model's segments onto a
:class:`~synergy_addon.io.bvh.BVHFile`'s bones from their names (and, for
the candidates it lists when one is missing, their place in the hierarchy).
"""

from __future__ import annotations

import difflib
import re
from typing import TYPE_CHECKING

from ..errors import InputError

if TYPE_CHECKING:
    from .bvh import BVHFile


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
