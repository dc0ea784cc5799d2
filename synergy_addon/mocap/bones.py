"""Which bone of a motion-capture skeleton is which model segment: from the hierarchy first.

Bone names differ between every exporter (CMU's ``LeftShoulder`` is the
upper arm, Mixamo's the clavicle), so :func:`map_bones` reads the skeleton's
structure and geometry, and uses names only as hints:

* the pelvis is the first joint from which three chains of 3 or more joints
  leave (two legs and the spine); the spine is the largest of them;
* the chest (model ``torso``) is where the spine branches into the two arms
  and the neck; the head is the deepest joint of the neck chain that has a
  length (a child or a tail);
* along an arm chain, joints at the same place as the one before (CMU's
  ``lhand``) and twist or roll helpers (Rigify's ``DEF-upper_arm.L.001``)
  are folded into their segment; the hand is where the chain branches into
  fingers (or its last joint), the forearm and upper arm the two joints
  before it, the clavicle the one before those;
* along a leg chain: thigh, shin, foot, toes, after any joint sitting on the pelvis;
* left and right come from the names (Left/Right, L/R, ``.L``/``_l``) or,
  without them, from the feet: forward is the toes' direction, left = up x forward;
* the length unit comes from the standing height of the rest pose
  (:func:`length_unit_from_height`).

The input is a :class:`Hierarchy` (names, parents, rest-pose head positions
and optional tails), so a BVH file (:func:`bvh_hierarchy`) and an FBX
armature imported by Blender go through the same mapping.
Mappings are saved and loaded as TOML presets (:func:`save_bone_preset`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from os import PathLike

import numpy as np

from ..errors import InputError

# Metres per file unit that skeleton files use; the CMU database's ASF unit is 1/0.45 inch.
KNOWN_UNITS_M = {
    "mm": 0.001,
    "cm": 0.01,
    "inch": 0.0254,
    "CMU (1/0.45 inch)": 0.0254 / 0.45,
    "dm": 0.1,
    "m": 1.0,
}
# Ankle joint to the top of the head of a standing adult, m (the nominal 1.75 m subject less the ankle height).
STANDING_SPAN_M = 1.65
_END = re.compile(r"(_end$|nub$|end$|top$|tip$)", re.IGNORECASE)
_TWIST = re.compile(r"(twist|roll|share|bend|helper|\.0\d\d$|_0\d\d$)", re.IGNORECASE)


@dataclass
class Hierarchy:
    """A skeleton's rest pose in any format.

    Attributes:
        names: bone (joint) names.
        parents: parent index of each bone, -1 for a root.
        heads: rest-pose position of each joint, ``(n, 3)``, in the file's unit and axes.
        tails: optional rest-pose end of each bone (BVH End Site, Blender bone tail), NaN where unknown.
        source: the file, for messages.
    """

    names: list[str]
    parents: list[int]
    heads: np.ndarray
    tails: np.ndarray | None = None
    source: str = ""

    def children(self, k: int) -> list[int]:
        return [i for i, p in enumerate(self.parents) if p == k]


@dataclass
class BoneMapping:
    """What :func:`map_bones` found: model segment -> bone name, the unit (m per file unit), notes."""

    mapping: dict[str, str]
    unit_m: float
    up: np.ndarray
    notes: list[str] = field(default_factory=list)


def bvh_hierarchy(bvh) -> Hierarchy:
    """The :class:`Hierarchy` of a :class:`~synergy_addon.io.bvh.BVHFile` (End Sites as tails)."""
    rest = bvh.rest_positions()
    tails = np.full_like(rest, np.nan)
    for k, j in enumerate(bvh.joints):
        if j.end_site is not None:
            tails[k] = rest[k] + j.end_site
    parents = [-1 if j.parent is None else int(j.parent) for j in bvh.joints]
    return Hierarchy([j.name for j in bvh.joints], parents, rest, tails, bvh.source)


def _side_of(name: str) -> str:
    from ..io.bvh import _normalise

    return _normalise(name)[1]


def _subtree(h: Hierarchy, k: int) -> list[int]:
    out, todo = [], [k]
    while todo:
        j = todo.pop()
        out.append(j)
        todo += h.children(j)
    return out


def _scale(h: Hierarchy) -> float:
    return float(np.max(np.ptp(h.heads, axis=0))) or 1.0


def _chain(h: Hierarchy, start: int) -> list[int]:
    """The path from ``start`` to the leaf farthest from it (the limb's main line)."""
    leaves = [j for j in _subtree(h, start) if not h.children(j)]
    far = max(leaves, key=lambda j: np.linalg.norm(h.heads[j] - h.heads[start]))
    path = [far]
    while path[-1] != start:
        path.append(h.parents[path[-1]])
    return path[::-1]


def _runs(h: Hierarchy, chain: list[int], after: np.ndarray | None = None) -> list[list[int]]:
    """The chain's joints grouped by place: coincident joints and twist helpers join the run before."""
    eps = 1e-3 * _scale(h)
    runs: list[list[int]] = []
    for j in chain:
        if after is not None and not runs and np.linalg.norm(h.heads[j] - after) < eps:
            continue  # sits on the joint the limb leaves from (CMU's LHipJoint on the hips)
        if runs and (np.linalg.norm(h.heads[j] - h.heads[runs[-1][0]]) < eps or _TWIST.search(h.names[j])):
            runs[-1].append(j)
        else:
            runs.append([j])
    return runs


def _carrier(h: Hierarchy, run: list[int]) -> int:
    """The joint of a run whose rotation is the segment's: the last coincident one (it carries the
    rotations of all before it: the throwing rig's ulna -> radius, CMU's LeftWrist -> lhand), before
    any twist helper (Rigify's DEF-upper_arm.L.001 turns only the lower half of the bone)."""
    plain = [j for j in run if not _TWIST.search(h.names[j])]
    return plain[-1] if plain else run[0]


def _has_length(h: Hierarchy, k: int) -> bool:
    return bool(h.children(k)) or (h.tails is not None and np.all(np.isfinite(h.tails[k])))


def _arm(h: Hierarchy, start: int) -> dict[str, int]:
    """Clavicle, humerus, radius and hand of the arm chain leaving from ``start``."""
    runs = _runs(h, _chain(h, start))
    if len(runs) < 4:
        return _by_name(h, [j for r in runs for j in r], ("clavicle", "humerus", "radius", "hand"))
    hand = next((i for i, r in enumerate(runs) if i >= 2 and any(len(h.children(j)) > 1 for j in r)), None)
    if hand is None:
        # no fingers: the last joint that is not an end marker (Mixamo's "..._End", "...Nub")
        real = [i for i, r in enumerate(runs) if not _END.search(h.names[r[0]])]
        hand = real[-1] if real else len(runs) - 1
    out = {}
    for name, i in (("hand", hand), ("radius", hand - 1), ("humerus", hand - 2), ("clavicle", hand - 3)):
        if i >= 0:
            out[name] = _carrier(h, runs[i])
    return out


def _leg(h: Hierarchy, start: int, pelvis: int) -> dict[str, int]:
    """Femur, tibia, calcaneus and toes of the leg chain leaving from ``start``."""
    runs = _runs(h, _chain(h, start), after=h.heads[pelvis])
    runs = [r for r in runs if _has_length(h, r[0])]
    if len(runs) < 3:
        return _by_name(h, [j for r in runs for j in r], ("femur", "tibia", "calcn", "toes"))
    return {
        name: _carrier(h, runs[i])
        for i, name in enumerate(("femur", "tibia", "calcn", "toes"))
        if i < len(runs)
    }


def _by_name(h: Hierarchy, joints: list[int], segments: tuple[str, ...]) -> dict[str, int]:
    """Segments of a limb too short to read by structure, from the bone names (the patterns of io.bvh)."""
    from ..io.bvh import SEGMENT_PATTERNS, _normalise

    out: dict[str, int] = {}
    for j in joints:
        base = _normalise(h.names[j])[0]
        for seg in segments:
            pats = SEGMENT_PATTERNS.get(f"{seg}_{{s}}", ())
            if seg not in out and any(re.fullmatch(p.replace("{s}", ""), base) for p in pats):
                out[seg] = j
                break
    return out


def _branch_point(h: Hierarchy, start: int, min_size: int, n: int, n_children: int) -> int | None:
    """The first joint from ``start`` (breadth first) with ``n_children`` children or more, ``n`` of
    them chains of ``min_size`` joints or more."""
    todo = [start]
    while todo:
        k = todo.pop(0)
        kids = h.children(k)
        if len(kids) >= n_children and sum(len(_subtree(h, c)) >= min_size for c in kids) >= n:
            return k
        todo += h.children(k)
    return None


def map_bones(hierarchy: Hierarchy, hints: dict[str, str] | None = None) -> BoneMapping:
    """Model segment -> bone name, from the hierarchy and geometry (see the module docstring).

    ``hints`` (segment -> bone) are kept as they are. Segments the skeleton does not
    have (no arms, say) are left out and said in ``notes``; the caller decides
    whether that is an error (:func:`~synergy_addon.mocap.diagnostics.check_observed`).
    Raises :class:`InputError` when no pelvis with two legs and a spine is found.
    """
    h = hierarchy
    roots = [k for k, p in enumerate(h.parents) if p < 0]
    pelvis = _branch_point(h, roots[0], 3, 2, 3) if roots else None
    if pelvis is None:
        raise InputError(
            "no pelvis found in the skeleton (a joint with two legs and a spine below it); "
            "give a bone mapping preset (model segment -> bone)",
            path=h.source or None,
        )
    limbs = sorted(h.children(pelvis), key=lambda c: -len(_subtree(h, c)))
    spine, legs = limbs[0], limbs[1:3]
    up = _unit(np.mean(h.heads[_subtree(h, spine)], axis=0) - h.heads[pelvis])
    found: dict[str, int] = {"pelvis": pelvis}
    chest = _branch_point(h, spine, 3, 1, 2)
    notes = []
    arms: list[int] = []
    if chest is None:
        chest = _chain(h, spine)[-2] if len(_chain(h, spine)) > 1 else spine
        notes.append("no arms in the skeleton: the spine does not branch into two chains")
    else:
        kids = h.children(chest)
        if len(kids) >= 3:
            # the neck reaches highest; the arms are the two largest of the others
            neck = max(kids, key=lambda c: np.dot(h.heads[_chain(h, c)[-1]] - h.heads[chest], up))
            head = [j for j in _chain(h, neck) if _has_length(h, j) and not _END.search(h.names[j])]
            if head:
                found["head"] = head[-1]
            kids = [c for c in kids if c != neck]
        arms = sorted(kids, key=lambda c: -len(_subtree(h, c)))[:2]
        if len(h.children(chest)) == 2 and len(_subtree(h, arms[1])) < 3:
            arms = arms[:1]  # one arm and, beside it, the neck
    found["torso"] = chest
    leg_maps = [m for m in (_leg(h, c, pelvis) for c in legs) if m]
    arm_maps = [m for m in (_arm(h, c) for c in arms) if m]
    sides = _sides(h, leg_maps, arm_maps, up, notes)
    for limb, side in zip(leg_maps + arm_maps, sides):
        for seg, k in limb.items():
            found[f"{seg}_{side}"] = k
    mapping = {seg: h.names[k] for seg, k in found.items()}
    mapping.update(hints or {})
    unit = length_unit_from_height(h, up)
    notes.append(f"length unit {unit * 100:.3g} cm per file unit, from the standing height")
    return BoneMapping(mapping, unit, up, notes)


def _sides(h: Hierarchy, legs: list[dict], arms: list[dict], up: np.ndarray, notes: list[str]) -> list[str]:
    """'l'/'r' for each limb: from the names where both of a pair say, else from the geometry."""
    out = []
    forward = None
    feet = [(leg["calcn"], leg["toes"]) for leg in legs if "calcn" in leg and "toes" in leg]
    if feet:
        fwd = np.mean([h.heads[t] - h.heads[c] for c, t in feet], axis=0)
        forward = _unit(fwd - np.dot(fwd, up) * up)
    for pair, top in ((legs, "femur"), (arms, "humerus")):
        named = [_side_of(h.names[limb.get(top, next(iter(limb.values())))]) for limb in pair]
        if len(pair) == 2 and sorted(named) == ["l", "r"]:
            out += named
            continue
        if forward is None or len(pair) != 2:
            out += ["r", "l"][: len(pair)]
            notes.append(f"left and right of the {'legs' if top == 'femur' else 'arms'} guessed by order")
            continue
        left = np.cross(up, forward)
        pos = [np.dot(h.heads[limb.get(top, next(iter(limb.values())))], left) for limb in pair]
        out += ["l", "r"] if pos[0] > pos[1] else ["r", "l"]
    return out


def length_unit_from_height(h: Hierarchy, up: np.ndarray) -> float:
    """Metres per file unit: the rest pose's ankle-to-head-top span against a standing adult's.

    The estimate (:data:`STANDING_SPAN_M` over the span) is snapped to the nearest unit of
    :data:`KNOWN_UNITS_M` (on a log scale), so a tall or short subject still reads right.
    """
    pts = h.heads if h.tails is None else np.vstack([h.heads, h.tails[np.all(np.isfinite(h.tails), axis=1)]])
    heights = pts @ up
    span = float(heights.max() - heights.min())
    if span <= 0:
        return 1.0
    estimate = STANDING_SPAN_M / span
    units = np.array(list(KNOWN_UNITS_M.values()))
    return float(units[np.argmin(np.abs(np.log(units / estimate)))])


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else v


def save_bone_preset(path: str | PathLike, mapping: dict[str, str], unit_m: float | None = None) -> None:
    """Write a bone-mapping preset (TOML: ``unit_m`` and a ``[bones]`` table of segment -> bone)."""
    lines = ["# bone mapping preset: model segment = bone name"]
    if unit_m is not None:
        lines.append(f"unit_m = {unit_m!r}")
    lines.append("[bones]")
    lines += [f'{seg} = "{bone}"' for seg, bone in mapping.items()]
    from ..outputs import write_text_atomic

    write_text_atomic(path, "\n".join(lines) + "\n")
