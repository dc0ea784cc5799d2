"""Retargeting onto a Rigify rig: the control rig Rigify generates headless
from the built-in armature (a metarig) is keyed with a solve's result (a
recorded body with a simulated arm) through its FK controls, the bone map
detected from the names; the joint angles measured on the rig's ORG- bones
(what its DEF- bones follow) are within 1 degree of the solve's. A wrong map
(left and right upper arm swapped) fails the same check."""

from __future__ import annotations

import pytest
from test_blender_support import run_blender

# joint -> (parent segment, child segment, its DoF in order); the shared forearm bone carries
# the radius (elbow flexion on the ulna, then pronation)
JOINTS = {
    f"{j}_{s}": spec
    for s in "rl"
    for j, spec in {
        "shoulder": (
            f"clavicle_{s}",
            f"humerus_{s}",
            [f"shoulder_{d}_{s}" for d in ("flexion", "adduction", "rotation")],
        ),
        "elbow": (f"humerus_{s}", f"radius_{s}", [f"elbow_flexion_{s}", f"pro_sup_{s}"]),
        "wrist": (f"radius_{s}", f"hand_{s}", [f"wrist_flexion_{s}", f"wrist_deviation_{s}"]),
        "hip": ("pelvis", f"femur_{s}", [f"hip_{d}_{s}" for d in ("flexion", "adduction", "rotation")]),
        "knee": (f"femur_{s}", f"tibia_{s}", [f"knee_angle_{s}"]),
        "ankle": (f"tibia_{s}", f"calcn_{s}", [f"ankle_angle_{s}"]),
    }.items()
}
JOINTS["lumbar"] = ("pelvis", "torso", ["lumbar_extension", "lumbar_bending", "lumbar_rotation"])

SCRIPT = """
import addon_utils
import numpy as np
from scipy.spatial.transform import Rotation
from synergy_control.operators import animation, character, retarget
from synergy_control.synergy_addon.character import rig as rigdata
from synergy_control.synergy_addon.character.skeleton import build_skeleton, segment_poses
addon_utils.enable("rigify", default_set=True)
scene = bpy.context.scene
# 50 fps, 21 frames: each keyed or measured frame evaluates the whole rig (the main cost)
scene.render.fps, scene.render.fps_base, scene.frame_start = 50, 1.0, 1
sk = build_skeleton(1.75, 70.0)
arm = character.build_armature(sk)
character.set_rigify_types(arm)
bpy.context.view_layer.objects.active = arm
arm.select_set(True)
RESULT["generate"] = list(bpy.ops.pose.rigify_generate())
rig = [o for o in bpy.data.objects if o.type == "ARMATURE" and o is not arm][0]
RESULT["detected"] = retarget.is_rigify(rig) and not retarget.is_rigify(arm)
RESULT["rig"] = rig.name

# the solve's result: a recorded whole body with the muscle-driven arm simulated
names = sk.dof_names
t = np.arange(21) / 50.0
q = np.zeros((len(names), t.size))
for i, d in enumerate(sk.dofs):
    if d.type == "rotation":
        lo, hi = d.range_rad
        q[i] = np.clip(0.25 * np.sin(2 * np.pi * (0.7 + 0.13 * i) * t + i), lo + 0.05, hi - 0.05)
for name in ("knee_angle_r", "knee_angle_l", "elbow_flexion_l"):
    q[names.index(name)] += 0.6
q[names.index("pelvis_ty")] = sk.standing_pelvis_height
q[names.index("pelvis_tx")] = 0.3 * t
arm_dofs = ["shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r"]
q_sim = np.vstack([0.9 + 0.6 * np.sin(4 * t), 1.3 - 0.8 * t, 0.3 * np.cos(5 * t)])
for row, name in enumerate(arm_dofs):
    q[names.index(name)] = q_sim[row]
character.key_joint_angles(arm, sk, scene, t, q, names, "solve")
frames = np.round(animation.frames_for_times(t, scene))

M = rigdata.MODEL_TO_BLENDER
rest = segment_poses(sk, rigdata.rest_pose(sk))
JOINTS = {joints!r}

def measure(obj, prefix):
    # joint angles from the bones' pose: R_seg = M^T P Q^T M R_seg(rest), R_rel = R_parent^T R_child
    out = {{}}
    for f in frames:
        scene.frame_set(int(f))
        seg_R = {{}}
        for parent, child, dofs in JOINTS.values():
            for seg in (parent, child):
                b = obj.pose.bones[prefix + rigdata.bone_of(seg)]
                P = np.array(b.matrix.to_3x3())
                Q = np.array(b.bone.matrix_local.to_3x3())
                seg_R[seg] = M.T @ P @ Q.T @ M @ rest[seg][1]
        for parent, child, dofs in JOINTS.values():
            rel = seg_R[parent].T @ seg_R[child]
            axes = [np.asarray(sk.dof(d).axis) for d in dofs]
            idx = [int(np.abs(a).argmax()) for a in axes]
            idx += [k for k in range(3) if k not in idx]
            angles = Rotation.from_matrix(rel).as_euler("".join("XYZ"[k] for k in idx[:3]))
            for j, d in enumerate(dofs):
                out.setdefault(d, []).append(float(angles[j] * np.sign(axes[j][idx[j]])))
    return out

def errors(measured):
    return {{d: float(np.degrees(np.max(np.abs(np.array(v) - q[names.index(d)])))) for d, v in measured.items()}}

RESULT["source_error"] = errors(measure(arm, ""))
levels = retarget.rigify_levels(rig)
RESULT["controls"] = [c for level in levels for c, _ in level]
action = retarget.key_rigify(rig, arm, scene, frames, "solve on rig")
RESULT["action"] = rig.animation_data.action.name == action.name
RESULT["rig_error"] = errors(measure(rig, "ORG-"))
RESULT["def_error"] = errors({{d: v for d, v in measure(rig, "DEF-").items() if d.startswith(("wrist", "ankle"))}})
# the negative control: the left and right upper arm swapped in the map
swapped = [[(c, {{"upper_arm.R": "upper_arm.L", "upper_arm.L": "upper_arm.R"}}.get(b, b)) for c, b in level]
           for level in levels]
retarget.key_rigify(rig, arm, scene, frames, "swapped", levels=swapped)
RESULT["swapped_error"] = errors(measure(rig, "ORG-"))
# every stage of the solve, one action each (the source keeps its own)
other = character.key_joint_angles(arm, sk, scene, t, np.zeros_like(q) + q[:, :1], names, "still")
animation.assign_action(arm, bpy.data.actions["solve"])
stages = retarget.key_rigify_stages(scene, rig, arm, [("recording", other), ("coefficients", bpy.data.actions["solve"])], frames)
RESULT["stages"] = [(st, a.name, a["synergy_stage"]) for st, a in stages]
RESULT["source_kept"] = arm.animation_data.action.name
RESULT["stage_error"] = max(errors(measure(rig, "ORG-")).values())
# not a Rigify rig: one sentence, nothing keyed
try:
    retarget.key_rigify(arm, arm, scene, frames, "nothing")
except Exception as exc:
    RESULT["refused"] = f"{{type(exc).__name__}}: {{exc}}"
"""


@pytest.mark.blender
def test_retarget_onto_a_rigify_rig(tmp_path):
    r = run_blender(SCRIPT.format(joints=JOINTS), tmp_path, timeout=600)
    assert r["generate"] == ["FINISHED"] and r["detected"] and r["action"]
    assert {"upper_arm_fk.R", "forearm_fk.R", "hand_fk.R", "thigh_fk.L", "torso"} <= set(r["controls"])
    # the measurement itself: exact on the armature the solve was keyed on
    assert max(r["source_error"].values()) < 0.01, r["source_error"]
    # on the Rigify rig, every joint of the body within 1 degree of the solve (the arm's simulated DoF too)
    assert max(r["rig_error"].values()) < 1.0, r["rig_error"]
    for dof in ("shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r"):
        assert dof in r["rig_error"]
    assert max(r["def_error"].values()) < 1.0, r["def_error"]
    # negative control: the swapped map fails the same check, on both shoulders
    assert r["swapped_error"]["shoulder_flexion_r"] > 1.0 and r["swapped_error"]["shoulder_adduction_l"] > 1.0
    assert r["refused"].startswith("InputError") and "Rigify" in r["refused"]
    rig = r["rig"]
    assert r["stages"] == [
        ["recording", f"{rig} recording", "recording"],
        ["coefficients", f"{rig} coefficients", "coefficients"],
    ]
    assert r["source_kept"] == "solve" and r["stage_error"] < 1.0


def test_rigify_bone_map_from_the_names():
    """The map is found from the names (ORG-/DEF-/MCH- prefixes stripped), controls preferred
    over deform bones; a rig without ORG- bones, or without controls, gives nothing to key."""
    from synergy_addon.character.rig import metarig_name, rigify_controls

    assert [metarig_name(n) for n in ("ORG-upper_arm.R", "DEF-thigh.L", "MCH-foot.R", "hand_fk.L")] == [
        "upper_arm.R",
        "thigh.L",
        "foot.R",
        "hand_fk.L",
    ]
    names = ["root", "torso", "ORG-spine", "spine_fk", "tweak_spine.001", "ORG-spine.001", "ORG-shoulder.R"]
    names += ["shoulder.R", "ORG-upper_arm.R", "DEF-upper_arm.R", "upper_arm_fk.R", "upper_arm_ik.R"]
    names += ["ORG-forearm.R", "forearm_fk.R", "ORG-hand.R", "hand_fk.R", "DEF-hand.R"]
    levels = rigify_controls(names)
    pairs = dict(p for level in levels for p in level)
    assert pairs == {
        "torso": "spine",
        "spine_fk": "spine",
        "tweak_spine.001": "spine.001",
        "shoulder.R": "shoulder.R",
        "upper_arm_fk.R": "upper_arm.R",
        "forearm_fk.R": "forearm.R",
        "hand_fk.R": "hand.R",
    }
    # parents before children: the upper arm's level comes before the forearm's
    order = [c for level in levels for c, _ in level]
    assert order.index("upper_arm_fk.R") < order.index("forearm_fk.R") < order.index("hand_fk.R")
    # negative controls: the metarig itself (no ORG- bones) and a rig whose controls are gone
    assert (
        rigify_controls(
            [n.removeprefix("ORG-") for n in names if not n.startswith(("DEF-", "tweak", "torso"))]
        )
        == []
    )
    assert rigify_controls([n for n in names if n.startswith(("ORG-", "DEF-"))]) == []
