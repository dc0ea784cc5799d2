"""Apply to Armature with a Rigify rig picked: the rig Rigify generates headless
from the built-in armature is keyed with every stage of a stored result (the
built-in armature, hidden as an animator hides the metarig, keyed as usual and
baked onto the rig's controls), one NLA track per stage. The joint angles
measured on the rig's ORG- bones (with test_blender_rigify's measurement) are
within 1 degree of the solve's; the same check fails with a wrong bone map
(left and right upper arm swapped)."""

from __future__ import annotations

import pytest
from test_blender_rigify import JOINTS
from test_blender_rigify import SCRIPT as RIGIFY_SCRIPT
from test_blender_support import pythons, run_blender

T0, T1 = 0.4, 1.2  # replayed window (s)
# The scene; the recording is 100 Hz. 25 fps: 21 keyed frames per stage (each
# baked frame evaluates the whole rig, the test's main cost), the same window.
FPS = 25

# test_blender_rigify's measuring code (the rig's joint angles from its bones' pose), reused as it is
_RIGIFY = RIGIFY_SCRIPT.format(joints=JOINTS)
MEASURE = _RIGIFY[_RIGIFY.index("M = rigdata.MODEL_TO_BLENDER") : _RIGIFY.index('RESULT["source_error"]')]

SCRIPT = """
import addon_utils
import numpy as np
from scipy.spatial.transform import Rotation
from synergy_control.operators import animation, apply, retarget, solve, store, timeline
from synergy_control.synergy_addon.character import rig as rigdata
from synergy_control.synergy_addon.character.skeleton import build_skeleton, segment_poses
addon_utils.enable("rigify", default_set=True)
scene = bpy.context.scene
s = scene.synergy
scene.render.fps, scene.render.fps_base, scene.frame_start = @FPS@, 1.0, 1
s.height_m, s.mass_kg = 1.75, 70.0
sk = build_skeleton(s.height_m, s.mass_kg)
names = sk.dof_names

# a stored result: a recorded whole body (100 Hz) and three stages of the simulated arm (1 kHz)
t_rec = np.arange(0.0, 2.0 + 1e-9, 0.01)
motion_names, values = [], []
for i, d in enumerate(sk.dofs):
    if d.type == "rotation":
        lo, hi = d.range_rad
        motion_names.append(d.name)
        values.append(np.clip(0.25 * np.sin(2 * np.pi * (0.7 + 0.13 * i) * t_rec + i), lo + 0.05, hi - 0.05))
for name in ("knee_angle_r", "knee_angle_l", "elbow_flexion_l"):
    values[motion_names.index(name)] = values[motion_names.index(name)] + 0.6
motion_names.append("pelvis_tx")
values.append(0.3 * t_rec)
dofs = ["shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r"]
t_sim = np.arange(@T0@, @T1@ + 1e-9, 0.001)
stages = {}
for k, st in enumerate(("raw", "parameters", "coefficients")):
    q_arm = np.vstack([0.9 + 0.6 * np.sin(4 * t_sim), 1.3 - 0.8 * t_sim, 0.3 * np.cos(5 * t_sim)])
    stages[st] = {"time_s": t_sim, "q": q_arm * (0.8 + 0.1 * k), "activations": np.full((6, t_sim.size), 0.1 * k),
                  "coefficients": np.zeros((2, 10))}
muscles = ["deltoid_anterior", "deltoid_posterior", "biceps", "triceps_long", "wrist_flexors", "wrist_extensors"]
solve.store_results(scene, {
    "summary": {"dofs": dofs, "synergies": {"muscles": muscles}, "r2": {st: {} for st in stages}},
    "config_toml": "", "mjcf": "", "stages": stages,
    "motion": {"names": motion_names, "rate_hz": 100.0, "time_s": t_rec, "values": np.vstack(values)},
    "target_time_s": t_sim, "target": stages["coefficients"]["q"], "replay_window_s": [@T0@, @T1@],
})

# the built-in armature, a Rigify rig generated from it, the armature hidden
RESULT["build"] = list(bpy.ops.synergy.build_character())
arm = s.armature
bpy.ops.object.select_all(action="DESELECT")
bpy.context.view_layer.objects.active = arm
arm.select_set(True)
RESULT["generate"] = list(bpy.ops.pose.rigify_generate())
rig = [o for o in bpy.data.objects if o.type == "ARMATURE" and o is not arm][0]
arm.hide_set(True)
s.rigify_rig = rig
RESULT["apply"] = list(bpy.ops.synergy.apply_result())
RESULT["rig"], RESULT["arm"] = rig.name, arm.name

# the solve's joint angles at the keyed frames: the recording (feet on the floor), the stage's arm
meta, data = store.meta(scene, "results"), store.arrays(scene, "results")
times = timeline.bake_times(scene, @T0@, @T1@)
frames = np.round(animation.frames_for_times(times, scene, @T0@))
q_rec = apply.recorded_q(sk, meta, data, times)

def solve_q(stage):
    q = q_rec.copy()
    for row, name in enumerate(dofs):
        q[names.index(name)] = np.interp(times, t_sim, stages[stage]["q"][row])
    return q

@MEASURE@

q = solve_q("coefficients")
RESULT["arm_error"] = errors(measure(arm, ""))
RESULT["rig_error"] = errors(measure(rig, "ORG-"))
# the arm check means something: the recording's own arm is degrees away from the solve's
RESULT["arm_vs_recording"] = float(np.degrees(np.abs(q - q_rec).max()))
ad = rig.animation_data
RESULT["active"] = ad.action.name
RESULT["tracks"] = [(t.name, t.mute, [st.action.name for st in t.strips]) for t in ad.nla_tracks]
RESULT["whole"] = all(
    float(k.co[0]).is_integer() for fc in animation.fcurves(ad.action, rig) for k in fc.keyframe_points
)
# another stage's strip plays it: the recording
ad.action = bpy.data.actions[f"{rig.name} recording"]
q = q_rec
RESULT["recording_error"] = max(errors(measure(rig, "ORG-")).values())
# Applying again and the swapped map exercise the extension's own logic on the
# calls checked above: they run once, on the newest bpy.
if @FULL@:
    # applying again replaces the rig's own actions and tracks
    RESULT["again"] = list(bpy.ops.synergy.apply_result())
    RESULT["n_tracks"] = len(rig.animation_data.nla_tracks)
    RESULT["rig_actions"] = sorted(a.name for a in bpy.data.actions if a.name.startswith(rig.name))
    # negative control: the left and right upper arm swapped in the map fails the same check
    animation.assign_action(arm, bpy.data.actions[f"{arm.name} coefficients"])
    swapped = [[(c, {"upper_arm.R": "upper_arm.L", "upper_arm.L": "upper_arm.R"}.get(b, b)) for c, b in level]
               for level in retarget.rigify_levels(rig)]
    retarget.key_rigify(rig, arm, scene, frames, "swapped", levels=swapped)
    q = solve_q("coefficients")
    RESULT["swapped_error"] = errors(measure(rig, "ORG-"))
# refusals, one sentence each: the rig picked as Armature, a Rigify rig that is none
for armature, rigify in ((rig, None), (arm, arm)):
    s.armature, s.rigify_rig = armature, rigify
    try:
        bpy.ops.synergy.apply_result()
    except RuntimeError as exc:
        RESULT.setdefault("refused", []).append(str(exc))
"""


@pytest.mark.blender
@pytest.mark.parametrize("python", pythons())
def test_apply_onto_a_rigify_rig(tmp_path, python):
    script = SCRIPT.replace("@MEASURE@", MEASURE).replace("@FPS@", str(FPS))
    script = script.replace("@T0@", repr(T0)).replace("@T1@", repr(T1))
    full = python == pythons()[0].values[0]  # bpy 5.0
    script = script.replace("@FULL@", repr(full))
    r = run_blender(script, tmp_path, python, timeout=600)
    assert r["build"] == ["FINISHED"] and r["generate"] == ["FINISHED"] and r["apply"] == ["FINISHED"]
    rig, arm = r["rig"], r["arm"]
    # the hidden built-in armature plays the solve exactly (the measurement itself)
    assert max(r["arm_error"].values()) < 0.01, r["arm_error"]
    # the rig: every joint of the body within 1 degree of the solve's, the simulated arm among them
    assert max(r["rig_error"].values()) < 1.0, r["rig_error"]
    assert {"shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r", "knee_angle_l"} <= set(r["rig_error"])
    assert r["arm_vs_recording"] > 5.0
    assert r["recording_error"] < 1.0
    assert r["whole"]
    # one NLA track per stage, one strip each; the chosen stage active and the only one playing
    assert r["active"] == f"{rig} coefficients"
    assert r["tracks"] == [
        ["Synergy: Recorded", True, [f"{rig} recording"]],
        ["Synergy: Raw synergies", True, [f"{rig} raw"]],
        ["Synergy: After parameters", True, [f"{rig} parameters"]],
        ["Synergy: After C(t)", False, [f"{rig} coefficients"]],
    ]
    if full:
        assert r["again"] == ["FINISHED"] and r["n_tracks"] == 4
        assert r["rig_actions"] == sorted(
            f"{rig} {st}" for st in ("recording", "raw", "parameters", "coefficients")
        )
        # negative control: the wrong map fails the 1 degree check on both shoulders
        swapped = r["swapped_error"]
        assert swapped["shoulder_flexion_r"] > 1.0 and swapped["shoulder_adduction_l"] > 1.0
    picked_as_armature, not_rigify = r["refused"]
    assert f"'{rig}' is a Rigify rig" in picked_as_armature
    assert f"'{arm}' is not a Rigify rig" in not_rigify
