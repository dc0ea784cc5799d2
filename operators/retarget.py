"""Key a solve onto an imported armature (BVH or FBX through Blender's importers).

The recorded motion was measured by :mod:`synergy_addon.mocap.motion`: each model
segment has an anatomical frame ``F`` in the rest pose, and a joint angle is
a Cardan angle of ``R = F_p^T G_p^T G_c F_c`` (``G``: the bone's rotation
from its rest pose, in armature space). Replacing a DoF is the inverse of
that measurement: the recorded ``R`` is decomposed, the DoF's angle is set
to the solver's, and the child bone gets the rotation that gives the new
``R``. The rest orientation of each bone (its roll, a T-pose rest) is
therefore taken into account, and measuring the keyed pose again gives the
solver's angle exactly.

In Blender terms, with ``Q`` the rest rotation of a bone in armature space
(``bone.matrix_local``) and ``B`` its pose basis rotation, the rotation from
rest is ``G = G_parent Q B Q^T``; bones are assumed to inherit their parent's
rotation (what both importers make).
"""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Euler, Matrix, Quaternion

from . import animation

RECORDING_KEY = "synergy_recording_action"
FRAME_START_KEY = "synergy_source_frame_start"
FPS_KEY = "synergy_source_fps"


def bone_order(arm) -> list:
    """Bones of the armature, every parent before its children."""
    out, seen = [], set()

    def visit(bone) -> None:
        out.append(bone)
        seen.add(bone.name)
        for child in bone.children:
            visit(child)

    for bone in arm.data.bones:
        if bone.parent is None:
            visit(bone)
    return out


def parent_indices(bones) -> list[int | None]:
    """The place in ``bones`` (a :func:`bone_order`) of every bone's parent; None for a root."""
    index = {b.name: i for i, b in enumerate(bones)}
    return [None if b.parent is None else index[b.parent.name] for b in bones]


def rest_bvh(arm, rate_hz: float = 100.0):
    """A one-frame :class:`BVHFile` of the armature's rest pose (armature space, identity rotations).

    Joint offsets are bone heads relative to the parent's head; leaves get
    an end site at their tail, so the anatomical frames of
    :mod:`synergy_addon.mocap.motion` come out as they do from the BVH file.
    """
    from ..synergy_addon.io.bvh import BVHFile, BVHJoint, guess_length_unit

    bones = bone_order(arm)
    joints, col = [], 0
    for b, parent in zip(bones, parent_indices(bones)):
        head = np.array(b.head_local)
        offset = head if parent is None else head - np.array(bones[parent].head_local)
        chans = (["Xposition", "Yposition", "Zposition"] if parent is None else []) + [
            "Xrotation",
            "Yrotation",
            "Zrotation",
        ]
        end = None if b.children else np.array(b.tail_local) - head
        joints.append(BVHJoint(b.name, parent, offset, chans, end_site=end, first_channel=col))
        col += len(chans)
    bvh = BVHFile(joints=joints, frame_time_s=1.0 / rate_hz, motion=np.zeros((1, col)), source=arm.name)
    bvh.length_unit_m = guess_length_unit(bvh)
    return bvh


def segment_mapping(arm, dof_bones: dict[str, str], skeleton) -> dict[str, str]:
    """Model segment -> bone: guessed from the names, the DoF table's bones first (as the solver reads a BVH)."""
    from ..synergy_addon.io.bvh import guess_bone_mapping

    bones: dict[str, str] = {}
    for dof, bone in dof_bones.items():
        if dof in skeleton.dof_names and bone in arm.data.bones:
            bones.setdefault(skeleton.dof(dof).segment.replace("ulna_", "radius_"), bone)
    return {**guess_bone_mapping(rest_bvh(arm), required=()), **bones}


def _basis_rotations(arm, action, frames: np.ndarray) -> np.ndarray:
    """Pose basis rotation of every bone (bone_order) at ``frames`` of ``action``, (n_frames, n_bones, 3, 3)."""
    curves = {(fc.data_path, fc.array_index): fc for fc in animation.fcurves(action, arm)} if action else {}
    bones = bone_order(arm)
    out = np.broadcast_to(np.eye(3), (frames.size, len(bones), 3, 3)).copy()
    for k, b in enumerate(bones):
        pb = arm.pose.bones[b.name]
        mode = pb.rotation_mode
        prop = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
            mode, "rotation_euler"
        )
        current = list(getattr(pb, prop))
        path = f'pose.bones["{b.name}"].{prop}'
        rows = []
        for i, value in enumerate(current):
            fc = curves.get((path, i))
            rows.append(animation.sample(fc, frames) if fc is not None else np.full(frames.size, value))
        rows = np.array(rows).T
        for f, v in enumerate(rows):
            if mode == "QUATERNION":
                m = Quaternion(v).normalized().to_matrix()
            elif mode == "AXIS_ANGLE":
                m = Matrix.Rotation(v[0], 3, v[1:])
            else:
                m = Euler(v, mode).to_matrix()
            out[f, k] = np.array(m)
    return out


def rest_rotations(arm) -> np.ndarray:
    """Rest rotation ``Q`` of every bone (bone_order) in armature space, (n_bones, 3, 3)."""
    return np.array([np.array(b.matrix_local.to_3x3()) for b in bone_order(arm)])


def globals_from_basis(arm, basis: np.ndarray) -> np.ndarray:
    """Rotation from rest ``G = G_parent Q B Q^T`` of every bone, (n_frames, n_bones, 3, 3)."""
    Q = rest_rotations(arm)
    G = np.empty_like(basis)
    for k, parent in enumerate(parent_indices(bone_order(arm))):
        local = Q[k] @ basis[:, k] @ Q[k].T
        G[:, k] = local if parent is None else G[:, parent] @ local
    return G


def _group_of(dof: str, skeleton):
    """(rank, child segment, parent segment, order, slot of the DoF) of the motion.py joint group, or None."""
    from ..synergy_addon.mocap.motion import JOINT_GROUPS

    segment = skeleton.dof(dof).segment
    side = segment.rsplit("_", 1)[1] if segment.endswith(("_r", "_l")) else ""
    for rank, (child, parent, carriers, order, slots) in enumerate(JOINT_GROUPS):
        segs = tuple(c.format(s=side) for c in carriers)
        if segment not in segs:
            continue
        rot = [d for s in segs for d in skeleton.segment(s).dofs if skeleton.dof(d).type == "rotation"]
        return rank, child.format(s=side), parent.format(s=side), order, slots[rot.index(dof)]
    return None


def replace_dofs(
    arm, G: np.ndarray, mapping: dict[str, str], skeleton, q: dict[str, np.ndarray]
) -> np.ndarray:
    """Bone rotations ``G`` with the DoF in ``q`` (name -> angles per frame, radians) set.

    Each DoF's joint rotation (motion.py's measurement) is decomposed, the
    DoF's Cardan angle replaced and the child bone turned so it holds; the
    bones below it keep their local rotations. Proximal joints go first.
    Raises InputError for a DoF whose bones are not mapped.
    """
    from ..synergy_addon.io.bvh import euler_to_matrix, matrix_to_euler
    from ..synergy_addon.mocap.motion import _rest_frames, body_axes

    bvh = rest_bvh(arm)
    axes = body_axes(bvh, mapping)
    frames = _rest_frames(bvh, mapping, skeleton, axes)
    bones = bone_order(arm)
    index = {b.name: i for i, b in enumerate(bones)}
    groups: dict[tuple, dict[int, np.ndarray]] = {}
    for dof, values in q.items():
        rank, child, parent, order, slot = _mapped_group(arm, dof, skeleton, mapping)
        axis = np.asarray(skeleton.dof(dof).axis)
        groups.setdefault((rank, child, parent, order), {})[slot] = np.asarray(values) * np.sign(
            axis[np.abs(axis).argmax()]
        )
    G = G.copy()
    # proximal joints first (JOINT_GROUPS order), so a distal angle is measured on the new parent
    for (_, child, parent, order), slots in sorted(groups.items(), key=lambda kv: kv[0][:2]):
        c, p = index[mapping[child]], index[mapping[parent]]
        Fc, Fp = frames[child], frames[parent]
        rel = Fp.T @ np.swapaxes(G[:, p], 1, 2) @ G[:, c] @ Fc
        angles = matrix_to_euler(rel, order)
        for slot, values in slots.items():
            angles[:, slot] = values
        new_c = G[:, p] @ Fp @ euler_to_matrix(angles, order) @ Fc.T
        # the bones below the child keep their rotation relative to it
        delta = new_c @ np.swapaxes(G[:, c], 1, 2)
        for k in [c, *_descendants(bones, index, c)]:
            G[:, k] = delta @ G[:, k]
    return G


def replace_dofs_check(arm, dof_bones: dict[str, str], skeleton, dofs) -> dict[str, str]:
    """The segment mapping, or InputError for a DoF whose joint has no mapped bones (nothing is written)."""
    mapping = segment_mapping(arm, dof_bones, skeleton)
    for dof in dofs:
        _mapped_group(arm, dof, skeleton, mapping)
    return mapping


def _mapped_group(arm, dof: str, skeleton, mapping: dict[str, str]):
    """:func:`_group_of` the DoF, or InputError when it has none or a segment of its joint has no bone."""
    from ..synergy_addon.errors import InputError

    group = _group_of(dof, skeleton)
    if group is None:
        raise InputError(
            f"DoF '{dof}' is not a joint of the decomposition; it cannot be keyed on '{arm.name}'"
        )
    for seg in group[1:3]:  # the child and the parent segment
        if seg not in mapping:
            raise InputError(
                f"no bone of '{arm.name}' is mapped to segment '{seg}' (needed for '{dof}'); "
                "pick it in the DoF table (Recording panel)"
            )
    return group


def _descendants(bones, index, k: int) -> list[int]:
    out = []
    for child in bones[k].children:
        out.append(index[child.name])
        out += _descendants(bones, index, index[child.name])
    return out


def basis_from_globals(arm, G: np.ndarray) -> np.ndarray:
    """Inverse of :func:`globals_from_basis`: ``B = Q^T G_parent^T G Q``."""
    Q = rest_rotations(arm)
    B = np.empty_like(G)
    for k, parent in enumerate(parent_indices(bone_order(arm))):
        local = G[:, k] if parent is None else np.swapaxes(G[:, parent], 1, 2) @ G[:, k]
        B[:, k] = Q[k].T @ local @ Q[k]
    return B


def _rotation_values(pb, B: np.ndarray) -> tuple[str, np.ndarray]:
    """The bone's rotation property and its values per frame (continuous) for bases ``B``."""
    mode = pb.rotation_mode
    rows, prev = [], None
    for m in B:
        mat = Matrix(m.tolist())
        if mode == "QUATERNION":
            quat = mat.to_quaternion()
            if prev is not None:
                quat.make_compatible(prev)
            prev = quat
            rows.append(list(quat))
        elif mode == "AXIS_ANGLE":
            axis, angle = mat.to_quaternion().to_axis_angle()
            rows.append([angle, *axis])
        else:
            eul = mat.to_euler(mode) if prev is None else mat.to_euler(mode, prev)
            prev = eul
            rows.append(list(eul))
    prop = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
        mode, "rotation_euler"
    )
    return prop, np.array(rows).T


def source_frames(arm, action, times_s: np.ndarray, motion_start_s: float, rate_hz: float) -> np.ndarray:
    """Frames of the imported action at recording times (seconds).

    Blender's BVH importer puts sample k on frame ``frame_start + k`` (no
    frame-rate scaling); the import operator records both on the armature.
    """
    start = float(arm.get(FRAME_START_KEY, action.frame_range[0] if action else 1.0))
    fps = float(arm.get(FPS_KEY, rate_hz))
    return start + (np.asarray(times_s, dtype=float) - motion_start_s) * fps


def key_imported(
    arm,
    scene,
    skeleton,
    times_s: np.ndarray,
    q: dict[str, np.ndarray],
    dof_bones: dict[str, str],
    action_name: str,
    motion_start_s: float,
    rate_hz: float,
    t0_s: float,
):
    """Key the recording with the DoF ``q`` replaced onto ``arm`` in a new action.

    ``times_s``: recording samples to key (seconds); ``q``: DoF -> angles at
    those samples (radians). The recorded action (kept with a fake user,
    never changed) is sampled at the samples, every bone of it re-keyed at
    the fractional scene frames of :func:`animation.frames_for_times`, and
    the bones of the replaced DoF get the rotations that make motion.py's
    measurement equal ``q``. Returns the new action.
    """
    recorded = bpy.data.actions.get(arm.get(RECORDING_KEY, ""))
    if recorded is None and arm.animation_data is not None:
        recorded = arm.animation_data.action
    # everything that can fail comes before the scene is touched
    mapping = segment_mapping(arm, dof_bones, skeleton)
    src = source_frames(arm, recorded, times_s, motion_start_s, rate_hz)
    G = globals_from_basis(arm, _basis_rotations(arm, recorded, src))
    B = basis_from_globals(arm, replace_dofs(arm, G, mapping, skeleton, q))
    if recorded is not None:
        recorded.use_fake_user = True
        arm[RECORDING_KEY] = recorded.name
    frames = animation.frames_for_times(times_s, scene, t0_s)
    if recorded is not None:
        animation.assign_action(arm, recorded)
    action = animation.copy_action(recorded, arm, action_name)
    # the rest of the body: every curve of the recording, at the new frames
    originals = (
        {(f.data_path, f.array_index): f for f in animation.fcurves(recorded, arm)} if recorded else {}
    )
    for fc in animation.fcurves(action, arm):
        original = originals.get((fc.data_path, fc.array_index))
        if original is not None:
            animation.key(fc, frames, animation.sample(original, src))
    # only the child bone of each replaced joint turns; the bones below keep their local rotation
    changed = {mapping[_group_of(d, skeleton)[1]] for d in q}
    for k, b in enumerate(bone_order(arm)):
        if b.name not in changed:
            continue
        pb = arm.pose.bones[b.name]
        prop, values = _rotation_values(pb, B[:, k])
        prefix = f'pose.bones["{b.name}"].rotation_'
        animation.remove_fcurves(action, arm, lambda p, prefix=prefix: p.startswith(prefix))
        animation.key_path(action, arm, f'pose.bones["{b.name}"].{prop}', frames, values, group=b.name)
    action["synergy_stage"] = action_name
    return action


# ----------------------------------------------------------------------------- Rigify control rigs


def rigify_levels(arm) -> list:
    """The controls of a Rigify rig to key (see :func:`synergy_addon.character.rig.rigify_controls`)."""
    from ..synergy_addon.character.rig import rigify_controls

    return rigify_controls([b.name for b in arm.data.bones])


def is_rigify(arm) -> bool:
    """Whether ``arm`` is a Rigify rig generated from the built-in armature (its ORG- bones and controls)."""
    return arm is not None and arm.type == "ARMATURE" and bool(rigify_levels(arm))


def _check_rigify(rig, source, levels) -> None:
    from ..synergy_addon.errors import InputError

    if not levels:
        raise InputError(
            f"'{rig.name}' is not a Rigify rig of the built-in armature (no ORG- bones with FK controls); "
            "generate one with Rigify's Generate Rig from the armature of Build Full-Body Character"
        )
    missing = sorted({b for level in levels for _, b in level if b not in source.pose.bones})
    missing += sorted({c for level in levels for c, _ in level if c not in rig.pose.bones})
    if missing:
        raise InputError(
            f"bones {', '.join(missing)} are missing from '{source.name}' or '{rig.name}'; "
            "generate the rig again from the built-in armature"
        )


def _snap_frame(rig, source, levels) -> None:
    """Put each control where its metarig bone of ``source`` is now, level by level (parents first)."""
    to_rig = rig.matrix_world.inverted() @ source.matrix_world
    for level in levels:
        for control, bone in level:
            src = source.pose.bones[bone]
            # the bone's move from its rest pose, carried rigidly onto the control's rest
            moved = src.matrix @ src.bone.matrix_local.inverted()
            rest = rig.data.bones[control].matrix_local
            rig.pose.bones[control].matrix = to_rig @ moved @ to_rig.inverted() @ rest
        bpy.context.view_layer.update()


def _basis_values(pb, prev) -> tuple[list[float], list[float]]:
    """Location and rotation (in the bone's rotation mode, continuous with ``prev``) of its pose basis."""
    basis = pb.matrix_basis
    if pb.rotation_mode == "QUATERNION":
        rot = basis.to_quaternion()
        if prev is not None:
            rot.make_compatible(Quaternion(prev))
    elif pb.rotation_mode == "AXIS_ANGLE":
        axis, angle = basis.to_quaternion().to_axis_angle()
        return list(basis.to_translation()), [angle, *axis]
    else:
        rot = (
            basis.to_euler(pb.rotation_mode)
            if prev is None
            else basis.to_euler(pb.rotation_mode, Euler(prev))
        )
    return list(basis.to_translation()), list(rot)


def key_rigify(rig, source, scene, frames: np.ndarray, action_name: str, levels=None):
    """Key the pose ``source`` (the built-in armature) plays at ``frames`` onto the Rigify rig ``rig``.

    Baked onto the animator's controls (the limbs' FK controls, with the
    IK/FK switches keyed to FK; the spine's torso, FK and tweak controls), one
    key per frame, by snapping each control to its metarig bone, parents
    first. ``levels`` overrides the detected map (``[[(control, metarig
    bone), ...], ...]``). Rigify's ORG- and DEF- bones then follow the
    controls. Returns the new action. Raises InputError (nothing written)
    when ``rig`` is not a Rigify rig of the built-in armature.
    """
    from ..synergy_addon.character.rig import RIGIFY_FK_SWITCHES

    levels = rigify_levels(rig) if levels is None else levels
    _check_rigify(rig, source, levels)
    if rig.animation_data is not None:
        rig.animation_data.action = None
    controls = [c for level in levels for c, _ in level]
    for c in controls:
        rig.pose.bones[c].matrix_basis = Matrix.Identity(4)
    switches = [(b, p) for b, p in RIGIFY_FK_SWITCHES if b in rig.pose.bones and p in rig.pose.bones[b]]
    for b, p in switches:
        rig.pose.bones[b][p] = 1.0
    frames = np.asarray(frames, dtype=float)
    loc = {c: [] for c in controls}
    rot = {c: [] for c in controls}
    current = scene.frame_current
    try:
        for frame in frames:
            scene.frame_set(int(np.floor(frame)), subframe=float(frame - np.floor(frame)))
            _snap_frame(rig, source, levels)
            for c in controls:
                where, turn = _basis_values(rig.pose.bones[c], rot[c][-1] if rot[c] else None)
                loc[c].append(where)
                rot[c].append(turn)
    finally:
        scene.frame_set(current)
    action = animation.copy_action(None, rig, action_name)
    for c in controls:
        pb = rig.pose.bones[c]
        prop = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
            pb.rotation_mode, "rotation_euler"
        )
        base = f'pose.bones["{c}"]'
        animation.key_path(action, rig, f"{base}.{prop}", frames, np.array(rot[c]).T, group=c)
        animation.key_path(action, rig, f"{base}.location", frames, np.array(loc[c]).T, group=c)
    for b, p in switches:
        animation.key_path(action, rig, f'pose.bones["{b}"]["{p}"]', frames[:1], np.ones((1, 1)), group=b)
    action["synergy_stage"] = action_name
    return action


def key_rigify_stages(scene, rig, source, stage_actions, frames: np.ndarray) -> list:
    """Each stage's action of the built-in armature ``source`` baked onto the Rigify rig ``rig``.

    ``stage_actions``: ``[(stage, action), ...]`` as *Apply to Armature* makes
    them (the chosen stage last); returns ``[(stage, rig action), ...]`` with
    the actions named ``<rig> <stage>``, for :func:`.timeline.stage_tracks`.
    The source keeps its active action.
    """
    levels = rigify_levels(rig)
    _check_rigify(rig, source, levels)
    keep = source.animation_data.action if source.animation_data else None
    out = []
    try:
        for stage, action in stage_actions:
            animation.assign_action(source, action)
            baked = key_rigify(rig, source, scene, frames, f"{rig.name} {stage}", levels=levels)
            baked["synergy_stage"] = stage
            out.append((stage, baked))
    finally:
        if keep is not None:
            animation.assign_action(source, keep)
    return out
