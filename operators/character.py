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


def build_armature(skeleton, name: str = "SynergySkeleton", collection=None):
    """An armature object with one bone per segment of ``skeleton``, in the standing pose."""
    from ..synergy_addon.character.skeleton import segment_poses

    poses = segment_poses(skeleton, skeleton.standing_pose())
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    (collection or bpy.context.scene.collection).objects.link(obj)
    view_layer = bpy.context.view_layer
    previous = view_layer.objects.active
    view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        for seg in skeleton.segments:
            origin = poses[seg.name][0]
            tip = np.asarray(seg.tip, dtype=float)
            if np.linalg.norm(tip) < 1e-4:
                tip = np.array([0.0, 0.0, 0.02])
            bone = arm.edit_bones.new(seg.name)
            bone.head, bone.tail, bone.roll = Vector(origin), Vector(origin + tip), 0.0
            if seg.parent is not None:
                bone.parent = arm.edit_bones[seg.parent]
                parent_tail = np.asarray(bone.parent.tail)
                bone.use_connect = bool(np.linalg.norm(parent_tail - origin) < 1e-6)
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
        view_layer.objects.active = previous
    obj["synergy_skeleton"] = {"height_m": skeleton.height_m, "mass_kg": skeleton.mass_kg}
    set_rotation_modes(obj, skeleton)
    return obj


def _rest_rotation(bone) -> np.ndarray:
    return np.array(bone.matrix_local.to_3x3())


def joint_axes(obj, skeleton, segment: str) -> list[tuple[int, float]] | None:
    """Bone-local (axis index, sign) of each rotation DoF of ``segment``, or None if not aligned."""
    B = _rest_rotation(obj.data.bones[segment])
    out = []
    for name in skeleton.segment(segment).dofs:
        dof = skeleton.dof(name)
        if dof.type != "rotation":
            continue
        local = B.T @ np.asarray(dof.axis)
        k = int(np.argmax(np.abs(local)))
        if abs(abs(local[k]) - 1.0) > 1e-6:
            return None
        out.append((k, float(np.sign(local[k]))))
    if len({k for k, _ in out}) != len(out):
        return None
    return out


def set_rotation_modes(obj, skeleton) -> None:
    """Euler order per bone matching its DoF order (quaternion where axes do not align)."""
    for seg in skeleton.segments:
        pb = obj.pose.bones[seg.name]
        axes = joint_axes(obj, skeleton, seg.name)
        if axes is None:
            pb.rotation_mode = "QUATERNION"
            continue
        # R = R(a1) R(a2) R(a3) is Blender's Euler order "a3 a2 a1".
        used = [AXES[k] for k, _ in axes]
        order = [a for a in AXES if a not in used] + used[::-1]
        pb.rotation_mode = "".join(order)


def bone_channels(obj, skeleton, q: np.ndarray, dof_names: list[str]) -> dict[str, tuple[str, np.ndarray]]:
    """Pose-bone channel values for joint coordinates ``q`` (n_dofs x n_frames, SI).

    Returns ``{data_path: (kind, values (n_components, n_frames))}``; DoF not in
    ``dof_names`` are 0. Translations (the pelvis) go to the root's location.
    """
    from ..synergy_addon.character.skeleton import axis_rotation

    q = np.atleast_2d(np.asarray(q, dtype=float))
    row = {name: i for i, name in enumerate(dof_names)}
    n_frames = q.shape[1]
    out = {}
    rest_height = skeleton.standing_pelvis_height
    for seg in skeleton.segments:
        if not seg.dofs:
            continue
        bone = obj.data.bones[seg.name]
        pb = obj.pose.bones[seg.name]
        B = _rest_rotation(bone)
        values = {d: (q[row[d]] if d in row else np.zeros(n_frames)) for d in seg.dofs}
        translations = [skeleton.dof(d) for d in seg.dofs if skeleton.dof(d).type == "translation"]
        if translations:
            t = sum(np.outer(np.asarray(d.axis), values[d.name]) for d in translations)
            if any(d.name == "pelvis_ty" for d in translations):
                t = t - np.outer([0.0, 0.0, 1.0], np.full(n_frames, rest_height))
            out[f'pose.bones["{seg.name}"].location'] = ("location", B.T @ t)
        rotations = [skeleton.dof(d) for d in seg.dofs if skeleton.dof(d).type == "rotation"]
        if not rotations:
            continue
        path = f'pose.bones["{seg.name}"]'
        if pb.rotation_mode == "QUATERNION":
            quats = np.empty((4, n_frames))
            for f in range(n_frames):
                R = np.eye(3)
                for d in rotations:
                    R = R @ axis_rotation(np.asarray(d.axis), values[d.name][f])
                quats[:, f] = Matrix((B.T @ R @ B).tolist()).to_quaternion()
            out[path + ".rotation_quaternion"] = ("quaternion", quats)
        else:
            euler = np.zeros((3, n_frames))
            for d, (k, sign) in zip(rotations, joint_axes(obj, skeleton, seg.name)):
                euler[k] = sign * values[d.name]
            out[path + ".rotation_euler"] = ("euler", euler)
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
    touched = {seg.name for seg in skeleton.segments if any(d in replace_dofs for d in seg.dofs)}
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


def _tube(length: float, radius: float, rings: int = 10, sides: int = 16):
    """Vertices and quads of a closed tube along +Y from 0 to ``length`` (bone space)."""
    angles = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    ys = np.linspace(0.0, length, rings)
    # taper towards the distal end, like a limb
    radii = radius * (1.0 - 0.15 * ys / max(length, 1e-9))
    verts = [(r * np.cos(a), y, r * np.sin(a)) for y, r in zip(ys, radii) for a in angles]
    verts += [(0.0, 0.0, 0.0), (0.0, length, 0.0)]
    faces = []
    for i in range(rings - 1):
        for j in range(sides):
            a, b = i * sides + j, i * sides + (j + 1) % sides
            faces.append((a, b, b + sides, a + sides))
    bottom, top = rings * sides, rings * sides + 1
    for j in range(sides):
        faces.append((bottom, (j + 1) % sides, j))
        last = (rings - 1) * sides
        faces.append((top, last + j, last + (j + 1) % sides))
    return np.array(verts), faces


def build_body_mesh(armature_obj, skeleton, name: str = "SynergyBody"):
    """Tapered tubes per segment, skinned to the armature (vertex group per bone, armature modifier)."""
    scale = skeleton.height_m / 1.8
    all_verts, all_faces, owner = [], [], []
    groups: list[str] = []
    for seg in skeleton.segments:
        bone = armature_obj.data.bones[seg.name]
        if bone.length < 0.03:
            continue
        radius = {"torso": 0.15, "pelvis": 0.13, "head": 0.1}.get(
            seg.name, 0.045 if "hand" in seg.name else 0.055
        )
        verts, faces = _tube(bone.length, radius * scale)
        M = np.array(bone.matrix_local)
        world = verts @ M[:3, :3].T + M[:3, 3]
        base = sum(len(v) for v in all_verts)
        all_verts.append(world)
        all_faces.extend(tuple(base + i for i in f) for f in faces)
        owner.extend([len(groups)] * len(verts))
        groups.append(seg.name)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.vstack(all_verts).tolist(), [], all_faces)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    for coll in armature_obj.users_collection:
        coll.objects.link(obj)
    for g in groups:
        obj.vertex_groups.new(name=g)
    owner = np.asarray(owner)
    for gi in range(len(groups)):
        obj.vertex_groups[gi].add(np.flatnonzero(owner == gi).tolist(), 1.0, "REPLACE")
    obj.parent = armature_obj
    mod = obj.modifiers.new("Armature", "ARMATURE")
    mod.object = armature_obj
    return obj


def muscle_regions(body_obj, armature_obj, skeleton, muscles) -> dict[str, np.ndarray]:
    """Region weights of each muscle on the body mesh (rest pose).

    A pulley-routed unit acts on one DoF; its region is the limb segment
    proximal to that joint (the humerus for the elbow, the forearm for the
    wrist, the proximal humerus for the shoulder), on the front for a flexor
    (positive moment arm) and the back for an extensor.
    """
    from .activation import region_weights_from_polylines

    co = np.empty(3 * len(body_obj.data.vertices))
    body_obj.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    scale = skeleton.height_m / 1.8
    paths = {}
    for m in muscles:
        seg = skeleton.dof(m.dof).segment
        parent = skeleton.segment(seg).parent
        bone = armature_obj.data.bones[seg]
        if m.dof.startswith("shoulder") or parent is None or armature_obj.data.bones[parent].length < 0.1:
            head = np.asarray(bone.head_local)
            a, b = head, head + 0.45 * (np.asarray(bone.tail_local) - head)
        else:
            pbone = armature_obj.data.bones[parent]
            a, b = np.asarray(pbone.head_local), np.asarray(pbone.tail_local)
            if np.linalg.norm(b - a) < 1e-3 and pbone.parent is not None:
                a, b = np.asarray(pbone.parent.head_local), np.asarray(pbone.parent.tail_local)
        side = np.array([1.0, 0.0, 0.0]) * (0.05 * scale) * (1.0 if m.moment_arm > 0 else -1.0)
        inset = 0.15 * (b - a)
        paths[m.name] = np.array([a + inset + side, b - inset + side])
    return region_weights_from_polylines(co, paths, radius_m=0.07 * scale)
