"""Blender and the solver read the same BVH to the same angles.

An armature is keyed in Blender (bones in several directions and rolls,
connected bones with 3 channels and free ones with 6, several rotation
modes), exported with Blender's bundled BVH exporter, read back by
:func:`synergy_addon.io.bvh.read_bvh`, and imported again with Blender's
bundled importer; every comparison is on world rotations and positions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
from mathutils import Euler, Matrix, Vector  # noqa: E402  (bpy must come first)

from synergy_addon.io.bvh import read_bvh  # noqa: E402

pytestmark = pytest.mark.blender

N_FRAMES = 12
# name, parent, head, tail, roll (rad), connected, rotation mode
BONES = [
    ("Hips", None, (0.0, 0.0, 1.0), (0.0, 0.0, 1.12), 0.0, False, "ZXY"),
    ("Spine", "Hips", (0.0, 0.0, 1.12), (0.0, 0.02, 1.5), 0.0, True, "XYZ"),
    ("Head", "Spine", (0.0, 0.02, 1.5), (0.0, 0.0, 1.75), 0.2, True, "YZX"),
    ("RightArm", "Spine", (-0.18, 0.0, 1.45), (-0.46, 0.0, 1.45), 0.3, False, "ZXY"),
    ("RightForeArm", "RightArm", (-0.46, 0.0, 1.45), (-0.72, -0.03, 1.45), -0.4, True, "XZY"),
    ("RightHand", "RightForeArm", (-0.72, -0.03, 1.45), (-0.8, -0.03, 1.44), 0.0, True, "ZYX"),
    ("LeftArm", "Spine", (0.18, 0.0, 1.45), (0.3, 0.0, 1.2), -0.3, False, "YXZ"),
    ("LeftForeArm", "LeftArm", (0.3, 0.0, 1.2), (0.38, 0.1, 0.98), 0.0, True, "ZXY"),
]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle of the rotation a^T b, degrees (from the chordal distance: acos of the trace is too
    coarse near zero for Blender's single-precision matrices)."""
    chord = np.linalg.norm(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))
    return math.degrees(2.0 * math.asin(min(1.0, chord / (2.0 * math.sqrt(2.0)))))


@pytest.fixture
def keyed_armature(tmp_path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.preferences.addon_enable(module="io_anim_bvh")
    scene = bpy.context.scene
    scene.render.fps = 50
    arm = bpy.data.armatures.new("Rig")
    obj = bpy.data.objects.new("Rig", arm)
    scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    for name, parent, head, tail, roll, connected, _ in BONES:
        eb = arm.edit_bones.new(name)
        eb.head, eb.tail, eb.roll = head, tail, roll
        if parent:
            eb.parent = arm.edit_bones[parent]
            eb.use_connect = connected
    bpy.ops.object.mode_set(mode="POSE")
    rng = np.random.default_rng(7)
    keyed = {}
    for f in range(1, N_FRAMES + 1):
        scene.frame_set(f)
        for name, *_, mode in BONES:
            pb = obj.pose.bones[name]
            pb.rotation_mode = mode
            angles = rng.uniform(-1.0, 1.0, 3)
            pb.rotation_euler = Euler(angles, mode)
            pb.keyframe_insert("rotation_euler", frame=f)
            if name in ("Hips", "RightArm"):
                pb.location = Vector(rng.uniform(-0.1, 0.1, 3))
                pb.keyframe_insert("location", frame=f)
            keyed[(name, f)] = np.array(Euler(angles, mode).to_matrix())
    bpy.ops.object.mode_set(mode="OBJECT")
    path = tmp_path / "keyed.bvh"
    bpy.ops.export_anim.bvh(filepath=str(path), frame_start=1, frame_end=N_FRAMES, rotate_mode="NATIVE")
    return obj, path, keyed


def _blender_world(obj, frame):
    """Bone name -> (rotation from rest to pose in armature space, head position), at ``frame``."""
    bpy.context.scene.frame_set(frame)
    out = {}
    for pb in obj.pose.bones:
        rest = np.array(pb.bone.matrix_local.to_3x3())
        pose = np.array(pb.matrix.to_3x3())
        out[pb.name] = (pose @ rest.T, np.array(pb.head))
    return out


def test_blender_export_reads_back_to_the_keyed_angles(keyed_armature):
    obj, path, keyed = keyed_armature
    bvh = read_bvh(path)
    assert bvh.names == [b[0] for b in BONES]
    assert bvh.n_frames == N_FRAMES and bvh.frame_time_s == pytest.approx(0.02)
    # connected bones carry 3 channels, the others 6
    assert [len(j.channels) for j in bvh.joints] == [6 if not b[5] else 3 for b in BONES]
    rot, pos = bvh.global_transforms()
    local = bvh.local_rotations()
    worst_world = worst_local = worst_pos = 0.0
    for f in range(N_FRAMES):
        ref = _blender_world(obj, f + 1)
        for k, (name, parent, *_rest) in enumerate(BONES):
            r_ref, head = ref[name]
            worst_world = max(worst_world, _angle_deg(rot[f, k], r_ref))
            worst_pos = max(worst_pos, float(np.abs(pos[f, k] - head).max()))
            # the keyed rotation (bone space), seen in the world-aligned frames of the BVH: conjugated
            # by the bone's rest orientation, and for a child relative to its parent's world rotation
            rest = np.array(obj.data.bones[name].matrix_local.to_3x3())
            in_world = rest @ keyed[(name, f + 1)] @ rest.T
            if parent:
                # a child's world rotation = parent's world rotation @ its own (bones inherit rotation)
                in_world = ref[parent][0] @ in_world
                worst_local = max(worst_local, _angle_deg(local[f, k], ref[parent][0].T @ in_world))
            else:
                worst_local = max(worst_local, _angle_deg(local[f, k], in_world))
    assert worst_world < 0.01
    assert worst_local < 0.01
    assert worst_pos < 1e-5
    # negative control: the same world comparison one frame off (the file's frame f against
    # Blender's frame f + 1) is degrees away
    shifted = max(
        _angle_deg(rot[f, k], _blender_world(obj, f + 2)[name][0])
        for f in range(N_FRAMES - 1)
        for k, (name, *_rest) in enumerate(BONES)
    )
    assert shifted > 1.0, shifted


def test_root_bone_angles_are_the_keyed_euler_angles(keyed_armature):
    # The root's rest frame is rotated (a bone along +Z); its keyed Euler angles, re-expressed in the
    # world-aligned BVH frame, are the file's channels: compare angle by angle, in degrees.
    obj, path, keyed = keyed_armature
    bvh = read_bvh(path)
    from synergy_addon.io.bvh import matrix_to_euler

    root = bvh.joints[0]
    order = root.rotation_order
    rest = np.array(obj.data.bones["Hips"].matrix_local.to_3x3())
    for f in range(N_FRAMES):
        expect = matrix_to_euler(rest @ keyed[("Hips", f + 1)] @ rest.T, order)
        got = np.array([bvh.channel_values(0, f"{a}rotation")[f] for a in order])
        assert np.degrees(np.abs(got - expect)).max() < 0.01


def test_blender_importer_and_reader_agree(keyed_armature, tmp_path):
    _, path, _ = keyed_armature
    bvh = read_bvh(path)
    rot, pos = bvh.global_transforms()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.preferences.addon_enable(module="io_anim_bvh")
    # the exporter writes Blender's own axes (Z up), so import without axis conversion
    bpy.ops.import_anim.bvh(
        filepath=str(path), axis_forward="Y", axis_up="Z", rotate_mode="NATIVE", frame_start=1
    )
    imported = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    assert imported.matrix_world == Matrix.Identity(4)
    worst_rot = worst_pos = 0.0
    for f in range(N_FRAMES):
        ref = _blender_world(imported, f + 1)
        for k, j in enumerate(bvh.joints):
            r_ref, head = ref[j.name]
            worst_rot = max(worst_rot, _angle_deg(rot[f, k], r_ref))
            worst_pos = max(worst_pos, float(np.abs(pos[f, k] - head).max()))
    assert worst_rot < 0.01
    assert worst_pos < 1e-5
