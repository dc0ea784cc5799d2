"""Keying and activation colours on the built-in character, against bpy 5.0
(layered, slotted actions) and bpy 4.5 (both APIs; the legacy one forced too)."""

from __future__ import annotations

import numpy as np
import pytest
from test_blender_support import pythons, run_blender

SCRIPT = """
import numpy as np
from synergy_control.operators import activation, animation, character
from synergy_control.synergy_addon.character import muscles as muscles_mod
from synergy_control.synergy_addon.character.skeleton import build_skeleton, segment_poses
from synergy_control.synergy_addon.character import rig
M = rig.MODEL_TO_BLENDER
scene = bpy.context.scene
scene.render.fps, scene.render.fps_base, scene.frame_start = 24, 1.0, 1
API = {api!r}
sk = build_skeleton(1.80, 75.0)
arm = character.build_armature(sk)
rate = 100.0
t = np.arange(101) / rate
names = sk.dof_names
rng = np.random.default_rng(0)
q_rec = np.zeros((len(names), t.size))
for i, d in enumerate(sk.dofs):
    if d.type == "rotation":
        q_rec[i] = 0.2 * np.sin(2 * np.pi * (0.5 + 0.1 * i) * t)
q_rec[names.index("pelvis_ty")] = sk.standing_pelvis_height + 0.02 * t
original = character.key_joint_angles(arm, sk, scene, t, q_rec, names, "recorded", api=API)
def snapshot(action):
    return {{f"{{fc.data_path}}[{{fc.array_index}}]": [tuple(k.co) for k in fc.keyframe_points]
            for fc in animation.fcurves(action, arm, api=API)}}
before = snapshot(original)
muscle_dofs = ["shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r"]
q_sim = np.vstack([0.8 * np.sin(np.pi * t), 1.2 * t, -0.3 * t])
q_full = q_rec.copy()
for j, d in enumerate(muscle_dofs):
    q_full[names.index(d)] = q_sim[j]
new = character.key_joint_angles(arm, sk, scene, t, q_full, names, "simulated", api=API, replace_dofs=muscle_dofs)
RESULT["original_unchanged"] = snapshot(original) == before
RESULT["active"] = arm.animation_data.action.name
RESULT["new_name"] = new.name
curves = {{f"{{fc.data_path}}[{{fc.array_index}}]": fc for fc in animation.fcurves(new, arm, api=API)}}
elbow_axes = character.joint_axes(arm, sk, "ulna_r")
k, sign = elbow_axes[0]
fc = curves[f'pose.bones["forearm.R"].rotation_euler[{{k}}]']
chosen = [0, 37, 50, 100]
frames = animation.frames_for_times(t[chosen], scene)
RESULT["elbow_frames"] = frames.tolist()
# a channel holds the angle from the rest pose
RESULT["elbow_keys"] = (sign * animation.sample(fc, frames) + rig.rest_pose(sk)[names.index("elbow_flexion_r")]).tolist()
RESULT["elbow_expected"] = q_sim[1, chosen].tolist()
# negative control: the recording's elbow there (what a key of the wrong action would give)
RESULT["elbow_recorded"] = q_rec[names.index("elbow_flexion_r"), chosen].tolist()
fc_leg = curves[f'pose.bones["thigh.R"].rotation_euler[{{character.joint_axes(arm, sk, "femur_r")[0][0]}}]']
RESULT["leg_from_recording"] = float(np.max(np.abs(animation.sample(fc_leg, frames) * character.joint_axes(arm, sk, "femur_r")[0][1] - q_rec[names.index("hip_flexion_r"), chosen])))
# Blender's metarig conventions: names, facing -Y, limits
RESULT["bones"] = sorted(b.name for b in arm.data.bones)
bones = arm.data.bones
RESULT["facing"] = [bones["hand.L"].head_local[0] > 0.1, bones["hand.R"].head_local[0] < -0.1,
                    bones["toe.R"].tail_local[1] < bones["foot.R"].head_local[1] - 0.1]
RESULT["locks"] = {{n: list(arm.pose.bones[n].lock_rotation) for n in ("shin.R", "forearm.R", "upper_arm.R", "toe.L")}}
lim = arm.pose.bones["forearm.R"].constraints["DoF range"]
RESULT["elbow_limit_deg"] = [np.degrees(lim.min_x), np.degrees(lim.max_x), lim.use_limit_x]
RESULT["modes"] = {{n: arm.pose.bones[n].rotation_mode for n in ("upper_arm.R", "forearm.R", "hand.R", "spine", "thigh.L")}}
# The whole pose at an integer frame against the solver's forward kinematics
# (the armature's rest is the model's rest pose, elbows and knees a little bent).
rest = segment_poses(sk, rig.rest_pose(sk))
errs = []
for f in (1, 9, 17, 25):
    scene.frame_set(f)
    ts = (f - 1) / 24.0
    qv = np.array([np.interp(ts, t, row) for row in q_rec])
    for j, d in enumerate(muscle_dofs):
        qv[names.index(d)] = np.interp(ts, t, q_sim[j])
    poses = segment_poses(sk, qv)
    for seg in ("humerus_r", "radius_r", "hand_r", "femur_r", "torso", "pelvis", "head", "toes_l", "clavicle_r"):
        bone = rig.bone_of(seg)
        R = M @ poses[seg][1] @ rest[seg][1].T @ M.T @ np.array(arm.data.bones[bone].matrix_local.to_3x3())
        errs.append(float(np.abs(np.array(arm.pose.bones[bone].matrix.to_3x3()) - R).max()))
        head = poses[seg][0] + (poses[seg][1] @ np.array(sk.segment(seg).tip) if seg == "pelvis" else 0.0)
        errs.append(float(np.abs(np.array(arm.pose.bones[bone].head) - M @ head).max()))
RESULT["fk_error"] = max(errs)

# Activation colours on the generated body mesh.
body = character.build_body_mesh(arm, sk)
ms = muscles_mod.paper_arm_muscles().muscles
weights = character.muscle_regions(body, arm, sk, ms)
activation.setup(body, weights, "HEAT")
act = {{m.name: np.full(t.size, 0.05) for m in ms}}
act["biceps"] = np.clip(np.sin(np.pi * t), 0, 1) ** 2   # peak 1.0 at t = 0.5 s
activation.key_activations(body, scene, t, act)
mask = activation.mask(body, "biceps")
others = np.sum([activation.mask(body, m.name) for m in ms if m.name != "biceps"], axis=0)
region = (mask > 0.5)
outside = (mask == 0) & (others == 0)
cols = {{}}
for f in (1, 13):   # t = 0 and t = 0.5 s
    scene.frame_set(f)
    cols[f] = activation.evaluated_colors(body, bpy.context.evaluated_depsgraph_get())
ts = np.array([0.0, 0.5])
expect = {{}}
for f, tt in zip((1, 13), ts):
    level = sum(activation.mask(body, m.name) * np.interp(tt, t, act[m.name]) for m in ms)
    expect[f] = activation.colormap(level, "HEAT")
RESULT["n_region"] = int(region.sum())
RESULT["n_outside"] = int(outside.sum())
RESULT["region_change"] = float(np.abs(cols[13][region] - cols[1][region]).max())
RESULT["outside_change"] = float(np.abs(cols[13][outside] - cols[1][outside]).max())
RESULT["colormap_error"] = max(float(np.abs(cols[f] - expect[f]).max()) for f in (1, 13))
# negative control: the peak frame's colours against a zero activation's
RESULT["colormap_error_zero"] = float(np.abs(cols[13] - activation.colormap(0.0 * level, "HEAT")).max())
peak = body.data.vertices[int(np.argmax(mask))]
RESULT["biceps_groups"] = [body.vertex_groups[g.group].name for g in peak.groups if g.weight > 0.5]

# A tiny Workbench render at the peak and at rest: red pixels only at the peak.
cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
scene.collection.objects.link(cam)
humerus_mid = (np.array(arm.data.bones["upper_arm.R"].head_local) + np.array(arm.data.bones["upper_arm.R"].tail_local)) / 2
cam.location = humerus_mid + np.array([0.0, -1.2, 0.0])  # in front: the character faces -Y
cam.rotation_euler = (np.pi / 2, 0.0, 0.0)
cam.data.lens = 50
scene.camera = cam
scene.render.engine = "BLENDER_WORKBENCH"
scene.display.shading.light = "FLAT"
scene.display.shading.color_type = "VERTEX"
scene.view_settings.view_transform = "Standard"
scene.render.resolution_x = scene.render.resolution_y = 48
scene.render.resolution_percentage = 100
reds = {{}}
for f in (1, 13):
    scene.frame_set(f)
    scene.render.filepath = f"{{bpy.path.abspath('//')}}render_{{f}}.png" if bpy.data.filepath else f"/tmp/synergy_render_{{API}}_{{f}}.png"
    scene.render.filepath = {outdir!r} + f"/render_{{f}}.png"
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(scene.render.filepath)
    px = np.array(img.pixels[:]).reshape(-1, 4)
    # warm (yellow to red) pixels: only where a muscle is well above rest
    reds[f] = int(np.sum((px[:, 0] > 0.5) & (px[:, 2] < 0.3)))
RESULT["red_pixels"] = reds
"""


def _check(result):
    assert result["original_unchanged"]
    assert result["active"] == "simulated" and result["new_name"] == "simulated"
    # Keys are at fractional frames: t = 0.37 s is frame 1 + 0.37 * 24 = 9.88.
    assert np.allclose(result["elbow_frames"], [1.0, 9.88, 13.0, 25.0])
    assert np.allclose(result["elbow_keys"], result["elbow_expected"], atol=1e-6)
    # negative control: the same check against the recording's elbow fails
    assert not np.allclose(result["elbow_keys"], result["elbow_recorded"], atol=1e-6)
    assert result["leg_from_recording"] < 1e-6
    for bone in (
        "spine",
        "spine.003",
        "spine.004",
        "spine.006",
        "shoulder.R",
        "upper_arm.R",
        "forearm.R",
        "hand.R",
        "thigh.L",
        "shin.L",
        "foot.L",
        "toe.L",
        "heel.02.L",
    ):
        assert bone in result["bones"], bone
    assert not [b for b in result["bones"] if b.endswith(("_r", "_l"))]  # no OpenSim names left
    assert all(result["facing"])
    assert result["locks"]["shin.R"] == [False, True, True] and result["locks"]["toe.L"] == [True, True, True]
    assert result["locks"]["forearm.R"].count(False) == 2
    lo, hi, on = result["elbow_limit_deg"]
    assert on and sorted([abs(lo), abs(hi)]) == pytest.approx(
        [15.0, 155.0], abs=1e-3
    )  # -10..160 from the 5 deg rest
    # Euler per DoF, but the shoulder (a ball joint held 10 degrees out at rest) turns by quaternion
    assert result["modes"]["upper_arm.R"] == "QUATERNION"
    assert "QUATERNION" not in [m for b, m in result["modes"].items() if b != "upper_arm.R"]
    assert result["fk_error"] < 1e-4
    assert result["n_region"] > 10 and result["n_outside"] > 100
    assert result["region_change"] > 0.5
    assert result["outside_change"] < 1e-6
    assert result["colormap_error"] < 1e-4
    # negative control: the same comparison with a zero activation fails at the peak
    assert result["colormap_error_zero"] > 0.1
    assert result["biceps_groups"] == ["upper_arm.R"]  # the biceps' region lies on the upper arm
    assert result["red_pixels"]["1"] == 0
    assert result["red_pixels"]["13"] >= 5


@pytest.mark.blender
@pytest.mark.parametrize("python", pythons())
def test_keying_and_activation_colours(tmp_path, python):
    _check(run_blender(SCRIPT.format(api="auto", outdir=str(tmp_path)), tmp_path, python))


@pytest.mark.blender
@pytest.mark.parametrize("python", [p for p in pythons() if p.id == "bpy4.5"])
def test_legacy_fcurves_api_on_4x(tmp_path, python):
    # Blender 4.2-4.3 have only Action.fcurves; 4.5 still has it, so force it there.
    _check(run_blender(SCRIPT.format(api="legacy", outdir=str(tmp_path)), tmp_path, python))
