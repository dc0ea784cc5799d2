"""From BVH bone rotations to the model's degrees of freedom (docs/motion.md has the figures).

The anatomical decomposition follows the ISB recommendations (Wu et al.
2005) with the sequences adapted to the skeleton's DoF axes (as OpenSim
full-body models do):

* every segment gets an anatomical frame: X anterior, Y to the subject's
  left, Z superior (along the long axis), parallel to the body frame in the
  anatomical posture (standing, arms hanging, palms forward);
* the joint rotation is the rotation of the child frame in the parent frame,
  ``R = F_p^T G_p^T G_c F_c`` (``G``: world rotation of a bone, ``F``: the
  anatomical frame of its segment in the BVH rest pose);
* it is split into the joint's DoF by a Cardan sequence of the DoF axes:
  shoulder and hip flexion (about -Y, i.e. the right-pointing axis), then
  adduction (about X), then axial rotation (about Z), each axis mirrored on
  the left side so the same sign means the same anatomical movement; elbow
  flexion, then the carrying angle (dropped), then pronation about the
  forearm axis (ISB elbow: flexion / carrying angle / pronation); wrist
  flexion, then deviation (the axial remainder dropped); trunk extension,
  bending, rotation; knee and ankle take the first angle of the same sequence.

Signs (positive): shoulder and hip flexion, adduction, internal rotation;
elbow flexion; pronation; wrist flexion (palm-ward), ulnar deviation; lumbar
extension; knee flexion; ankle dorsiflexion. These are the signs of the
skeleton's axes (see :mod:`synergy_addon.character.skeleton`).

The BVH rest pose need not be the anatomical one: a T-pose or A-pose rest is
handled by taking each segment's rest frame as the anatomical frame swung
(minimal rotation, no twist) onto the bone's rest direction, so a rest pose
reads as arms abducted by the rest angle.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..character.skeleton import Skeleton, build_skeleton
from ..errors import InputError, SynergyWarning
from ..io.bvh import BVHFile, matrix_to_euler
from ..recording import JointTrajectory

# Joint groups: (child model segment whose BVH bone is read, parent model segment, DoF-carrying
# model segments, Cardan order of the skeleton axes, the DoF position of each angle in it).
# The order is written with the axis letters of the model frame; signs come from the skeleton.
JOINT_GROUPS: tuple[tuple[str, str, tuple[str, ...], str, tuple[int, ...]], ...] = (
    ("torso", "pelvis", ("torso",), "YXZ", (0, 1, 2)),
    ("humerus_{s}", "torso", ("humerus_{s}",), "YXZ", (0, 1, 2)),
    ("radius_{s}", "humerus_{s}", ("ulna_{s}", "radius_{s}"), "YXZ", (0, 2)),
    ("hand_{s}", "radius_{s}", ("hand_{s}",), "YXZ", (0, 1)),
    ("femur_{s}", "pelvis", ("femur_{s}",), "YXZ", (0, 1, 2)),
    ("tibia_{s}", "femur_{s}", ("tibia_{s}",), "YXZ", (0,)),
    ("calcn_{s}", "tibia_{s}", ("calcn_{s}",), "YXZ", (0,)),
)


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else v


def _swing(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The minimal rotation taking unit vector ``u`` onto unit vector ``v``."""
    axis = np.cross(u, v)
    s, c = np.linalg.norm(axis), float(np.dot(u, v))
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        perp = _unit(np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0]))
        return 2.0 * np.outer(perp, perp) - np.eye(3)
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def body_axes(bvh: BVHFile, mapping: dict[str, str]) -> np.ndarray:
    """The model axes (forward, left, up) in BVH world coordinates, as columns, from the rest pose."""
    rest = bvh.rest_positions()

    def at(seg: str) -> np.ndarray | None:
        return rest[bvh.index(mapping[seg])] if seg in mapping else None

    up = None
    for top in ("head", "torso"):
        if at(top) is not None and at("pelvis") is not None and np.linalg.norm(at(top) - at("pelvis")) > 1e-9:
            up = _unit(at(top) - at("pelvis"))
            break
    left = None
    for a, b in (("humerus_l", "humerus_r"), ("femur_l", "femur_r"), ("clavicle_l", "clavicle_r")):
        if at(a) is not None and at(b) is not None and np.linalg.norm(at(a) - at(b)) > 1e-9:
            left = _unit(at(a) - at(b))
            break
    if up is None or left is None:
        raise InputError(
            "cannot tell up and left in the BVH rest pose: map pelvis and torso (or head) and a left/right "
            "pair of arms or legs",
            path=bvh.source or None,
        )
    left = _unit(left - np.dot(left, up) * up)
    forward = np.cross(left, up)
    return np.column_stack([forward, left, up])


def _rest_frames(
    bvh: BVHFile, mapping: dict[str, str], skeleton: Skeleton, axes: np.ndarray
) -> dict[str, np.ndarray]:
    """Anatomical frame of every mapped segment in the BVH rest pose (columns in BVH coordinates)."""
    rest = bvh.rest_positions()
    frames = {}
    # the bone whose rest direction gives the long axis of each segment
    distal = {"humerus": "radius", "radius": "hand", "femur": "tibia", "tibia": "calcn", "calcn": "toes"}
    for seg, bone in mapping.items():
        if seg in ("pelvis", "torso", "head") or seg.startswith("clavicle"):
            frames[seg] = axes
            continue
        base, side = seg.rsplit("_", 1)
        k = bvh.index(bone)
        tip = None
        child_seg = f"{distal.get(base, '')}_{side}"
        if child_seg in mapping:
            tip = rest[bvh.index(mapping[child_seg])]
        else:
            kids = bvh.children(k)
            if kids:
                tip = rest[kids].mean(axis=0)
            elif bvh.joints[k].end_site is not None:
                tip = rest[k] + bvh.joints[k].end_site
        model_dir = _unit(
            np.asarray(skeleton.segment(seg).tip if seg in skeleton.segment_names else (0, 0, -1.0))
        )
        if tip is None or np.linalg.norm(tip - rest[k]) < 1e-9:
            frames[seg] = axes
            continue
        u = axes @ model_dir
        v = _unit(tip - rest[k])
        frames[seg] = _swing(u, v) @ axes
    return frames


def bvh_to_trajectory(
    bvh: BVHFile, mapping: dict[str, str] | None = None, skeleton: Skeleton | None = None
) -> JointTrajectory:
    """Joint coordinates of the model (rad / m) from a BVH file.

    Args:
        bvh: the file, from :func:`synergy_addon.io.bvh.read_bvh`.
        mapping: model segment -> bone name (default :func:`synergy_addon.mocap.bones.map_bones`,
            from the hierarchy; its length unit is then set on ``bvh`` too).
        skeleton: the model skeleton (default :func:`build_skeleton`).

    Returns a :class:`JointTrajectory` with one row per skeleton DoF; DoF
    whose bones are not mapped are 0 and listed in ``notes`` (and warned).
    """
    skeleton = skeleton or build_skeleton()
    if mapping is None:
        from .bones import bvh_hierarchy, map_bones

        found = map_bones(bvh_hierarchy(bvh))
        mapping, bvh.length_unit_m = found.mapping, found.unit_m
    else:
        for seg, bone in mapping.items():
            bvh.index(bone)
            if seg not in skeleton.segment_names:
                skeleton.segment(seg)
    axes = body_axes(bvh, mapping)
    frames = _rest_frames(bvh, mapping, skeleton, axes)
    rot, pos = bvh.global_transforms()
    n_f = bvh.n_frames
    values = np.zeros((skeleton.n_dofs, n_f))
    done: set[str] = set()

    def seg_world(seg: str) -> np.ndarray:
        return rot[:, bvh.index(mapping[seg])] @ frames[seg]

    if "pelvis" in mapping:
        w = np.einsum("ji,fjk->fik", axes, seg_world("pelvis"))  # in model world coordinates
        _assign(values, skeleton, ("pelvis",), "YXZ", (0, 1, 2), w, done)
        root = np.einsum("ji,fj->fi", axes, pos[:, bvh.index(mapping["pelvis"])]) * bvh.length_unit_m
        for d in skeleton.segment("pelvis").dofs:
            dof = skeleton.dof(d)
            if dof.type == "translation":
                values[skeleton.dof_index(d)] = root @ np.asarray(dof.axis)
                done.add(d)
    for child, parent, carriers, order, slots in JOINT_GROUPS:
        for side in ("r", "l") if "{s}" in child else ("",):
            c, p = child.format(s=side), parent.format(s=side)
            segs = tuple(x.format(s=side) for x in carriers)
            if c not in mapping or p not in mapping:
                continue
            rel = np.swapaxes(seg_world(p), 1, 2) @ seg_world(c)
            _assign(values, skeleton, segs, order, slots, rel, done)
    missing = [d for d in skeleton.dof_names if d not in done]
    notes = []
    if missing:
        notes.append(f"no bone mapped for {', '.join(missing)}: left at 0")
        warnings.warn(f"{bvh.source}: {notes[-1]}", SynergyWarning, stacklevel=2)
    return JointTrajectory(
        names=skeleton.dof_names, rate_hz=bvh.rate_hz, values=values, source=bvh.source, notes=notes
    )


def mapped_dofs(mapping: dict[str, str], skeleton: Skeleton) -> set[str]:
    """The skeleton DoF that :func:`bvh_to_trajectory` measures with ``mapping`` (segment -> bone)."""
    done = set(skeleton.segment("pelvis").dofs) if "pelvis" in mapping else set()
    for child, parent, carriers, _, _ in JOINT_GROUPS:
        for side in ("r", "l") if "{s}" in child else ("",):
            if child.format(s=side) in mapping and parent.format(s=side) in mapping:
                for seg in carriers:
                    done.update(skeleton.segment(seg.format(s=side)).dofs)
    return done


def _assign(values, skeleton, segs, order, slots, rel, done) -> None:
    """Split relative rotations ``rel`` (n_frames, 3, 3) into the rotational DoF of ``segs``."""
    dofs = [skeleton.dof(d) for s in segs for d in skeleton.segment(s).dofs]
    dofs = [d for d in dofs if d.type == "rotation"]
    if len(dofs) != len(slots):
        raise InputError(f"the skeleton's joint of {', '.join(segs)} does not match the decomposition table")
    angles = matrix_to_euler(rel, order)
    for dof, slot in zip(dofs, slots):
        axis = np.asarray(dof.axis)
        k = int(np.abs(axis).argmax())
        if "XYZ"[k] != order[slot]:
            raise InputError(
                f"DoF '{dof.name}' turns about {axis}, not the {order[slot]} axis of the sequence"
            )
        values[skeleton.dof_index(dof.name)] = angles[:, slot] * np.sign(axis[k])
        done.add(dof.name)


# the readers moved to .reader; these names stay importable from here
from .reader import (  # noqa: E402
    MotionReport,
    coordinates_onto_model,
    guess_marker_set,
    load_bone_mapping,
    read_motion_any,
)

__all__ = [
    "JOINT_GROUPS",
    "MotionReport",
    "body_axes",
    "bvh_to_trajectory",
    "coordinates_onto_model",
    "guess_marker_set",
    "load_bone_mapping",
    "read_motion_any",
]
