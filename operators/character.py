"""The character in Blender: the full-body armature and body mesh built from
:mod:`synergy_addon.character.skeleton`, and joint angles keyed onto it.

Bones: a bone's head is its segment's origin in the standing pose and its
tail is ``origin + segment.tip`` (the skeleton's segment frames are parallel
to the global frame at rest, Z up, as in Blender). A joint's rotation in the
segment frame, ``R = R(a1, q1) R(a2, q2) ...`` (intrinsic, the DoF in order),
becomes the pose bone's basis ``B^T R B`` where ``B`` is the bone's rest
orientation. Where every DoF axis of a joint is a bone axis (all joints of
the built-in skeleton), the bone uses an Euler rotation mode in the matching
order, so each F-curve holds one DoF's angle (radians, sign of the bone
axis) and reads as that angle in the Graph Editor; otherwise quaternions.
"""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Matrix, Vector

from . import animation

AXES = "XYZ"


def _rig():
    from ..synergy_addon.character import rig

    return rig


def _roll_target(bone_name: str) -> tuple[float, float, float]:
    """The direction a bone's Z axis is rolled towards: forward for limbs and spine, up for feet."""
    if bone_name.startswith(("foot.", "toe.", "heel.", "shoulder.")):
        return (0.0, 0.0, 1.0)
    return (0.0, -1.0, 0.0)  # the character faces -Y


def _bone_ends(skeleton, poses, seg) -> tuple[np.ndarray, np.ndarray]:
    """Head and tail (model frame) of the bone carrying ``seg`` in the standing pose."""
    rig = _rig()
    origin, R = poses[seg.name]
    tip = R @ np.asarray(seg.tip, dtype=float)
    if seg.name == "pelvis":
        return origin + tip, origin  # the metarig's hips bone points up, from the hips to the lumbar joint
    return origin, origin + rig.BONE_SPAN.get(seg.name, 1.0) * tip


def build_armature(skeleton, name: str = "SynergySkeleton", collection=None):
    """An armature with Blender's human-metarig bone names, facing -Y, in the standing pose.

    Bones follow :mod:`synergy_addon.character.rig` (one table maps them to
    the model's segments); rolls put each limb bone's X axis on its flexion
    axis; unused rotation axes are locked and the others limited to the
    DoF's range; the pose bones carry Rigify's rig types, so Rigify can
    generate a control rig from it.
    """
    from ..synergy_addon.character.skeleton import segment_poses

    rig = _rig()
    poses = segment_poses(skeleton, rig.rest_pose(skeleton))
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    (collection or bpy.context.scene.collection).objects.link(obj)
    view_layer = bpy.context.view_layer
    previous = view_layer.objects.active
    view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        _edit_bones(arm, skeleton, poses)
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
        view_layer.objects.active = previous
    obj["synergy_skeleton"] = {"height_m": skeleton.height_m, "mass_kg": skeleton.mass_kg}
    set_rotation_modes(obj, skeleton)
    set_limits(obj, skeleton)
    set_rigify_types(obj)
    return obj


def set_rigify_types(obj) -> None:
    """Give the metarig bones their Rigify rig types (Rigify reads them when it generates)."""
    rig = _rig()
    for bone, rig_type in rig.RIGIFY_TYPES.items():
        pb = obj.pose.bones.get(bone)
        if pb is None:
            continue
        if hasattr(pb, "rigify_type"):  # Rigify is enabled
            pb.rigify_type = rig_type
        else:  # Blender 4.x reads the ID property of the same name once Rigify is enabled
            pb["rigify_type"] = rig_type
    # Rigify shows its controls by bone collection: one collection with a UI row holds them all
    coll = obj.data.collections.get("Body") or obj.data.collections.new("Body")
    for bone in obj.data.bones:
        coll.assign(bone)
    if hasattr(coll, "rigify_ui_row"):
        coll.rigify_ui_row = 1
    else:
        coll["rigify_ui_row"] = 1


def _new_bone(arm, name: str, head, tail, parent: str | None):
    rig = _rig()
    bone = arm.edit_bones.new(name)
    bone.head, bone.tail = Vector(rig.to_blender(head)), Vector(rig.to_blender(tail))
    bone.align_roll(Vector(_roll_target(name)))
    if parent is not None:
        bone.parent = arm.edit_bones[parent]
        bone.use_connect = bool(np.linalg.norm(np.asarray(bone.parent.tail) - np.asarray(bone.head)) < 1e-6)
    return bone


def _edit_bones(arm, skeleton, poses) -> None:
    rig = _rig()
    for seg in skeleton.segments:
        name = rig.bone_of(seg.name)
        if name in arm.edit_bones:
            continue  # the radius shares the forearm bone with the ulna
        head, tail = _bone_ends(skeleton, poses, seg)
        if np.linalg.norm(tail - head) < 1e-4:
            tail = head + np.array([0.0, 0.0, 0.02])
        _new_bone(arm, name, head, tail, rig.parent_bone(seg.name, seg.parent))
        # the rest of a split segment (upper spine, neck and head) right after its own bone
        origin, tip = poses[seg.name][0], poses[seg.name][1] @ np.asarray(seg.tip, dtype=float)
        for extra, (parent, owner, a, b) in rig.EXTRA_BONES.items():
            if owner == seg.name:
                _new_bone(arm, extra, origin + a * tip, origin + b * tip, parent)
    for side, blender in (("r", "R"), ("l", "L")):
        # Rigify's leg wants a heel bone across the back of the foot, on the floor
        ankle = poses[f"calcn_{side}"][0]
        width = 0.04 * skeleton.height_m / 1.8
        sign = -1.0 if side == "r" else 1.0
        head = np.array([ankle[0] - 0.02, ankle[1] - sign * width, 0.0])
        tail = np.array([ankle[0] - 0.02, ankle[1] + sign * width, 0.0])
        bone = _new_bone(arm, rig.HEEL.format(S=blender), head, tail, rig.bone_of(f"calcn_{side}"))
        bone.use_deform = False
    # as in the metarig: the neck and the upper arms start their own chains (Rigify reads chains)
    for name in rig.UNCONNECTED:
        arm.edit_bones[name].use_connect = False


def _rest_rotation(bone) -> np.ndarray:
    return np.array(bone.matrix_local.to_3x3())


def bone_dofs(skeleton, bone_name: str) -> list:
    """The model rotation DoF a bone carries, in joint order (the forearm: flexion, then pronation)."""
    rig = _rig()
    segs = [s for s in rig.segments_of(bone_name) if s in skeleton.segment_names]
    return [
        skeleton.dof(d) for s in segs for d in skeleton.segment(s).dofs if skeleton.dof(d).type == "rotation"
    ]


def rest_axes(skeleton, dofs) -> list[np.ndarray]:
    """Model-frame axis of each rotation DoF in the armature's rest pose (the DoF before it applied)."""
    from ..synergy_addon.character.skeleton import axis_rotation, segment_poses

    rig = _rig()
    q0 = rig.rest_pose(skeleton)
    poses = segment_poses(skeleton, q0)
    out = []
    for dof in dofs:
        seg = skeleton.segment(dof.segment)
        R = poses[seg.parent][1] if seg.parent is not None else np.eye(3)
        for name in seg.dofs:
            if name == dof.name:
                break
            d = skeleton.dof(name)
            if d.type == "rotation":
                R = R @ axis_rotation(np.asarray(d.axis), q0[skeleton.dof_index(name)])
        out.append(R @ np.asarray(dof.axis))
    return out


def _axes_of(B: np.ndarray, dofs, skeleton) -> list[tuple[int, float]] | None:
    rig = _rig()
    out = []
    for axis in rest_axes(skeleton, dofs):
        local = B.T @ (rig.MODEL_TO_BLENDER @ axis)
        k = int(np.argmax(np.abs(local)))
        if abs(abs(local[k]) - 1.0) > 1e-6:
            return None
        out.append((k, float(np.sign(local[k]))))
    if len({k for k, _ in out}) != len(out):
        return None
    return out


def joint_axes(obj, skeleton, segment: str) -> list[tuple[int, float]] | None:
    """Bone-local (axis index, sign) of each rotation DoF of ``segment``, or None if not aligned."""
    rig = _rig()
    bone = rig.bone_of(segment)
    dofs = bone_dofs(skeleton, bone)
    axes = _axes_of(_rest_rotation(obj.data.bones[bone]), dofs, skeleton)
    if axes is None:
        return None
    own = [i for i, d in enumerate(dofs) if d.segment == segment]
    return [axes[i] for i in own]


def _euler_ok(skeleton, dofs) -> bool:
    """Euler channels hold ``q - rest`` only when no DoF but the bone's first has a rest offset."""
    q0 = _rig().rest_pose(skeleton) - skeleton.standing_pose()
    return all(abs(q0[skeleton.dof_index(d.name)]) < 1e-12 for d in dofs[1:])


def set_rotation_modes(obj, skeleton) -> None:
    """Euler order per bone matching its DoF order (quaternion where axes do not align or rest is offset)."""
    for pb in obj.pose.bones:
        dofs = bone_dofs(skeleton, pb.name)
        axes = _axes_of(_rest_rotation(pb.bone), dofs, skeleton) if dofs else []
        if axes is None or not _euler_ok(skeleton, dofs):
            pb.rotation_mode = "QUATERNION"
            continue
        # R = R(a1) R(a2) R(a3) is Blender's Euler order "a3 a2 a1".
        used = [AXES[k] for k, _ in axes]
        order = [a for a in AXES if a not in used] + used[::-1]
        pb.rotation_mode = "".join(order)


def set_limits(obj, skeleton) -> None:
    """Lock the rotation axes a bone has no DoF on; limit the others to the DoF's range (local space)."""
    for pb in obj.pose.bones:
        dofs = bone_dofs(skeleton, pb.name)
        if pb.name == "spine" or pb.rotation_mode == "QUATERNION":
            continue  # the root turns freely
        axes = _axes_of(_rest_rotation(pb.bone), dofs, skeleton) if dofs else []
        used = {k: (d, sign) for d, (k, sign) in zip(dofs, axes or [])}
        pb.lock_rotation = [k not in used for k in range(3)]
        if not used:
            continue
        limit = pb.constraints.new("LIMIT_ROTATION")
        limit.name, limit.owner_space = "DoF range", "LOCAL"
        q0 = _rig().rest_pose(skeleton)
        for k, (dof, sign) in used.items():
            rest = q0[skeleton.dof_index(dof.name)]
            lo, hi = sorted((sign * (dof.range_rad[0] - rest), sign * (dof.range_rad[1] - rest)))
            axis = AXES[k].lower()
            setattr(limit, f"use_limit_{axis}", True)
            setattr(limit, f"min_{axis}", lo)
            setattr(limit, f"max_{axis}", hi)


def bone_channels(obj, skeleton, q: np.ndarray, dof_names: list[str]) -> dict[str, tuple[str, np.ndarray]]:
    """Pose-bone channel values for joint coordinates ``q`` (n_dofs x n_frames, SI).

    Returns ``{data_path: (kind, values (n_components, n_frames))}``; DoF not in
    ``dof_names`` are 0. Translations (the pelvis) go to the root's location,
    corrected for the root bone's head sitting at the hips rather than at the
    pelvis origin (the lumbar joint). Bones with no DoF (head, clavicles,
    toes) get their rest rotation, so they are keyed too.
    """

    rig = _rig()
    M = rig.MODEL_TO_BLENDER
    q = np.atleast_2d(np.asarray(q, dtype=float))
    row = {name: i for i, name in enumerate(dof_names)}
    n_frames = q.shape[1]
    value = {d.name: (q[row[d.name]] if d.name in row else np.zeros(n_frames)) for d in skeleton.dofs}
    q0 = rig.rest_pose(skeleton)
    out = {}
    for pb in obj.pose.bones:
        B = _rest_rotation(pb.bone)
        rotations = bone_dofs(skeleton, pb.name)
        # the angle from the rest pose (only the first DoF of a bone has a rest bend)
        moved = {d.name: value[d.name] - q0[skeleton.dof_index(d.name)] for d in rotations}
        path = f'pose.bones["{pb.name}"]'
        if pb.name == rig.bone_of("pelvis"):
            out[path + ".location"] = ("location", _root_location(obj, skeleton, value, M, B))
        if pb.rotation_mode == "QUATERNION":
            out[path + ".rotation_quaternion"] = (
                "quaternion",
                _quaternions(skeleton, rotations, value, q0, B, n_frames),
            )
        elif rotations or pb.name in rig.SEGMENT_BONES.values():
            euler = np.zeros((3, n_frames))
            for d, (k, sign) in zip(rotations, _axes_of(B, rotations, skeleton) or []):
                euler[k] = sign * moved[d.name]
            out[path + ".rotation_euler"] = ("euler", euler)
    return out


def _quaternions(skeleton, rotations, value, q0, B, n_frames) -> np.ndarray:
    """Pose basis ``B^T M R_p0 J(q) J(q0)^T R_p0^T M^T B`` of a bone as quaternions (4, n_frames).

    ``J`` is the joint rotation of the bone's DoF (intrinsic, model frame),
    ``R_p0`` the parent segment's rotation in the rest pose.
    """
    from ..synergy_addon.character.skeleton import axis_rotation, segment_poses

    rig = _rig()
    M = rig.MODEL_TO_BLENDER
    if not rotations:
        return np.tile([[1.0], [0.0], [0.0], [0.0]], (1, n_frames))
    parent = skeleton.segment(rotations[0].segment).parent
    R_p0 = segment_poses(skeleton, q0)[parent][1] if parent else np.eye(3)
    J0 = np.eye(3)
    for d in rotations:
        J0 = J0 @ axis_rotation(np.asarray(d.axis), q0[skeleton.dof_index(d.name)])
    pre, post = B.T @ M @ R_p0, J0.T @ R_p0.T @ M.T @ B
    quats = np.empty((4, n_frames))
    prev = None
    for f in range(n_frames):
        J = np.eye(3)
        for d in rotations:
            J = J @ axis_rotation(np.asarray(d.axis), value[d.name][f])
        quat = Matrix((pre @ J @ post).tolist()).to_quaternion()
        if prev is not None:
            quat.make_compatible(prev)  # no sign flips between frames
        prev = quat
        quats[:, f] = quat
    return quats


def _root_location(obj, skeleton, value: dict, M: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Location channel of the root bone: ``B^T (delta + (I - R)(o - h))`` per frame (armature frame)."""
    from ..synergy_addon.character.skeleton import axis_rotation

    pelvis = skeleton.segment("pelvis")
    n = len(next(iter(value.values())))
    t = np.zeros((3, n))
    for name in pelvis.dofs:
        d = skeleton.dof(name)
        if d.type == "translation":
            t += np.outer(np.asarray(d.axis), value[name])
    t[2] -= skeleton.standing_pelvis_height
    delta = M @ t
    o_minus_h = M @ (-np.asarray(pelvis.tip, dtype=float))  # pelvis origin minus the bone's head (hips)
    out = np.empty((3, n))
    rotations = [skeleton.dof(d) for d in pelvis.dofs if skeleton.dof(d).type == "rotation"]
    for f in range(n):
        R = np.eye(3)
        for d in rotations:
            R = R @ axis_rotation(M @ np.asarray(d.axis), value[d.name][f])
        out[:, f] = B.T @ (delta[:, f] + (np.eye(3) - R) @ o_minus_h)
    return out


def key_joint_angles(
    obj,
    skeleton,
    scene,
    times_s: np.ndarray,
    q: np.ndarray,
    dof_names: list[str],
    action_name: str,
    t0_s: float = 0.0,
    api: str = "auto",
    replace_dofs: list[str] | None = None,
):
    """Key joint coordinates onto the armature in a NEW action (the old one is copied, not changed).

    ``q`` (n x n_frames, SI) holds the rows ``dof_names``. With
    ``replace_dofs`` (e.g. the simulated arm DoF) only the bones carrying
    one of them are re-keyed, from all their rows of ``q``; every other bone
    keeps the copied action's curves (the recording).
    """
    frames = animation.frames_for_times(times_s, scene, t0_s)
    ad = obj.animation_data
    source = ad.action if ad is not None else None
    action = animation.copy_action(source, obj, action_name, api=api)
    replace_dofs = list(dof_names) if replace_dofs is None else list(replace_dofs)
    rig = _rig()
    touched = {rig.bone_of(seg.name) for seg in skeleton.segments if any(d in replace_dofs for d in seg.dofs)}
    channels = bone_channels(obj, skeleton, q, dof_names)
    cleared: set[str] = set()
    for path, (_, values) in channels.items():
        bone = path.split('"')[1]
        if source is not None and bone not in touched:
            continue
        if bone not in cleared:
            prefix = f'pose.bones["{bone}"].'
            animation.remove_fcurves(action, obj, lambda p, prefix=prefix: p.startswith(prefix), api=api)
            cleared.add(bone)
        animation.key_path(action, obj, path, frames, values, group=bone, api=api)
    return action


def build_body_mesh(armature_obj, skeleton, name: str = "SynergyBody"):
    """The continuous skinned body (see :mod:`.body`)."""
    from .body import build_body_object

    return build_body_object(armature_obj, skeleton, name)


def muscle_regions(body_obj, armature_obj, skeleton, muscles) -> dict[str, np.ndarray]:
    """Region weights of each muscle on the body mesh (rest pose).

    A pulley-routed unit acts on one DoF; its region is the limb segment
    proximal to that joint (the humerus for the elbow, the forearm for the
    wrist, the proximal humerus for the shoulder), on the front for a flexor
    (positive moment arm) and the back for an extensor.
    """
    from .activation import region_weights_from_polylines

    rig = _rig()
    bones = armature_obj.data.bones
    co = np.empty(3 * len(body_obj.data.vertices))
    body_obj.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    scale = skeleton.height_m / 1.8
    forward = rig.to_blender([1.0, 0.0, 0.0])
    paths = {}
    for m in muscles:
        seg = skeleton.dof(m.dof).segment
        parent = skeleton.segment(seg).parent
        bone = bones[rig.bone_of(seg)]
        if m.dof.startswith("shoulder") or parent is None or bones[rig.bone_of(parent)].length < 0.1:
            head = np.asarray(bone.head_local)
            a, b = head, head + 0.45 * (np.asarray(bone.tail_local) - head)
        else:
            pbone = bones[rig.bone_of(parent)]
            a, b = np.asarray(pbone.head_local), np.asarray(pbone.tail_local)
        side = forward * (0.05 * scale) * (1.0 if m.moment_arm > 0 else -1.0)
        inset = 0.15 * (b - a)
        paths[m.name] = np.array([a + inset + side, b - inset + side])
    return region_weights_from_polylines(co, paths, radius_m=0.07 * scale)
