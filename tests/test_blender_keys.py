"""Keys an animator can work with, in one bpy session on a stored result:
whole frames at the scene's rate (or the recording's, by choice), one NLA
track and strip per stage, timeline markers at the recording's events, and
the ball keyed through release and a ballistic flight."""

from __future__ import annotations

import numpy as np
import pytest
from test_blender_support import pythons, run_blender

RATE = 100.0  # recording (Hz)
T0, T1 = 0.4, 1.6  # replayed window (s)
RELEASE = 1.02  # s

SCRIPT = """
import numpy as np
from synergy_control.operators import animation, apply, character, solve, store, timeline
from synergy_control.synergy_addon.character.skeleton import build_skeleton
scene = bpy.context.scene
s = scene.synergy
scene.render.fps, scene.render.fps_base = 24, 1.0
t_rec = np.arange(0.0, 2.0 + 1e-9, 1.0 / @RATE@)
dofs = ["shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r"]
t_sim = np.arange(@T0@, @T1@ + 1e-9, 0.001)
# a throw: the shoulder swings forward fast up to release, the elbow extends
phase = np.clip((t_sim - @T0@) / (@RELEASE@ - @T0@), 0, 1)
q_sim = np.vstack([-0.8 + 2.6 * phase ** 2, 1.6 - 1.4 * phase, 0.3 * phase])
stages = {}
for k, st in enumerate(("raw", "parameters", "coefficients")):
    stages[st] = {"time_s": t_sim, "q": q_sim * (0.8 + 0.1 * k), "activations": np.full((6, t_sim.size), 0.1 * k),
                  "coefficients": np.zeros((2, 10))}
muscles = ["deltoid_anterior", "deltoid_posterior", "biceps", "triceps_long", "wrist_flexors", "wrist_extensors"]
summary = {"dofs": dofs, "synergies": {"muscles": muscles}, "r2": {st: {} for st in stages}}
values = np.vstack([np.interp(t_rec, t_sim, q_sim[i]) for i in range(3)] + [0.3 * np.sin(t_rec)])
solve.store_results(scene, {
    "summary": summary, "config_toml": "", "mjcf": "", "stages": stages,
    "motion": {"names": dofs + ["hip_flexion_l"], "rate_hz": @RATE@, "time_s": t_rec, "values": values},
    "target_time_s": t_sim, "target": q_sim, "replay_window_s": [@T0@, @T1@],
    "events": [["Throw Start", @T0@], ["Foot Strike", 0.9], ["Ball Release", @RELEASE@], ["Throw End", @T1@],
               ["Throw Start", 1.7]],
})
s.height_m, s.mass_kg = 1.8, 75.0
RESULT["apply"] = list(bpy.ops.synergy.apply_result())
arm, body = s.armature, s.body_mesh

def key_frames(action, obj):
    out = []
    for fc in animation.fcurves(action, obj):
        co = [0.0] * (2 * len(fc.keyframe_points))
        fc.keyframe_points.foreach_get("co", co)
        out.append(co[0::2])
    return out

def whole(frames_lists, start, end):
    # every key on a whole frame, one per frame from start to end
    return all(np.allclose(f, np.round(f), atol=1e-4) and len(f) == end - start + 1 and f[0] == start
               and f[-1] == end for f in frames_lists)

RESULT["frames"] = [scene.frame_start, scene.frame_end, scene.render.fps]
RESULT["active"] = arm.animation_data.action.name
RESULT["whole"] = whole(key_frames(arm.animation_data.action, arm), scene.frame_start, scene.frame_end)
RESULT["body_whole"] = whole(key_frames(body.animation_data.action, body), scene.frame_start, scene.frame_end)
# negative control: the earlier keying at the recording's samples (fractional frames at 24 fps)
sk = build_skeleton(1.8, 75.0)
t_keep = t_rec[(t_rec >= @T0@) & (t_rec <= @T1@ + 1e-9)]
frac = character.key_joint_angles(arm, sk, scene, t_keep, np.zeros((sk.n_dofs, t_keep.size)), sk.dof_names,
                                  "fractional", t0_s=@T0@)
RESULT["fractional_whole"] = whole(key_frames(frac, arm), scene.frame_start, scene.frame_end)
animation.assign_action(arm, bpy.data.actions[RESULT["active"]])
# the keyed elbow at a whole frame is the simulation at that frame's time
scene.frame_set(13)
k, sign = character.joint_axes(arm, sk, "ulna_r")[0]
from synergy_control.synergy_addon.character import rig
rest_elbow = rig.rest_pose(sk)[sk.dof_index("elbow_flexion_r")]
RESULT["elbow_frame13"] = [sign * arm.pose.bones["forearm.R"].rotation_euler[k] + rest_elbow,
                           float(np.interp(@T0@ + 12 / 24, t_sim, stages["coefficients"]["q"][1]))]
RESULT["tracks"] = [[t.name, t.mute, [st.action.name for st in t.strips]] for t in arm.animation_data.nla_tracks]
RESULT["body_tracks"] = [[t.name, t.mute] for t in body.animation_data.nla_tracks]
RESULT["markers"] = sorted([m.name, m.frame] for m in scene.timeline_markers)
ball = bpy.data.objects["SynergyBall"]
path = []
for f in range(scene.frame_start, scene.frame_end + 1):
    scene.frame_set(f)
    path.append(list(ball.matrix_world.translation))
RESULT["ball"] = path
RESULT["release_frame"] = ball["synergy_release_frame"]
hand = timeline.hand_positions(scene, arm, "hand.R", np.arange(scene.frame_start, scene.frame_end + 1))
RESULT["hand"] = hand.tolist()
# the recording's rate, by choice: the scene runs at 100 fps, one key per sample
s.bake_rate = "RECORDING"
RESULT["apply2"] = list(bpy.ops.synergy.apply_result())
RESULT["frames2"] = [scene.frame_start, scene.frame_end, scene.render.fps]
RESULT["whole2"] = whole(key_frames(arm.animation_data.action, arm), scene.frame_start, scene.frame_end)
RESULT["n_actions"] = len([a for a in bpy.data.actions if a.name.startswith(arm.name)])
RESULT["n_tracks2"] = len(arm.animation_data.nla_tracks)
RESULT["markers2"] = sorted([m.name, m.frame] for m in scene.timeline_markers)
"""


def _ballistic(path: np.ndarray, release: int, fps: float) -> float:
    """Largest deviation (m) from one ballistic arc after ``release`` (up to landing)."""
    flight = path[release:]
    airborne = flight[:, 2] > flight[:, 2].min() + 1e-6
    n = int(np.argmin(airborne)) if not airborne.all() else len(flight)
    flight = flight[: max(n, 3)]
    t = np.arange(len(flight)) / fps
    v = (path[release] - path[release - 1]) * fps
    arc = path[release] + v * t[:, None] + 0.5 * np.array([0, 0, -9.81]) * t[:, None] ** 2
    return float(np.abs(flight - arc).max())


@pytest.mark.blender
@pytest.mark.parametrize("python", pythons())
def test_whole_frames_nla_markers_and_ball(tmp_path, python):
    script = SCRIPT.replace("@RATE@", repr(RATE)).replace("@T0@", repr(T0)).replace("@T1@", repr(T1))
    r = run_blender(script.replace("@RELEASE@", repr(RELEASE)), tmp_path, python)
    assert r["apply"] == ["FINISHED"] and r["apply2"] == ["FINISHED"]
    n24 = int(np.floor((T1 - T0) * 24 + 1e-6))
    assert r["frames"] == [1, 1 + n24, 24]
    assert r["whole"] and r["body_whole"]
    assert not r["fractional_whole"]  # the same check fails on fractional keys
    assert r["elbow_frame13"][0] == pytest.approx(r["elbow_frame13"][1], abs=1e-5)
    assert r["active"].endswith("coefficients")
    names = [t[0] for t in r["tracks"]]
    assert names == [
        "Synergy: Recorded",
        "Synergy: Raw synergies",
        "Synergy: After parameters",
        "Synergy: After C(t)",
    ]
    assert [t[1] for t in r["tracks"]] == [True, True, True, False]  # only the chosen stage plays
    assert all(len(t[2]) == 1 for t in r["tracks"]) and r["tracks"][-1][2] == [r["active"]]
    assert [t[0] for t in r["body_tracks"]] == names[1:]
    release = 1 + round((RELEASE - T0) * 24)
    assert r["markers"] == sorted(
        [
            ["Throw Start", 1],
            ["Foot Strike", 1 + round(0.5 * 24)],
            ["Ball Release", release],
            ["Throw End", round(1 + (T1 - T0) * 24)],
        ]
    )
    assert r["release_frame"] == release
    ball, hand = np.array(r["ball"]), np.array(r["hand"])
    k = release - 1  # index of the release frame
    assert np.abs(ball[: k + 1] - hand[: k + 1]).max() < 1e-4  # in the hand up to release
    assert np.linalg.norm(ball[k + 3] - hand[k + 3]) > 0.05  # and away from it after
    assert _ballistic(ball, k, 24.0) < 1e-4
    assert _ballistic(hand, k, 24.0) > 0.05  # negative control: the hand is no ballistic arc
    assert ball[:, 2].min() > 0.0  # never under the floor
    n100 = int(np.floor((T1 - T0) * 100 + 1e-6))
    assert r["frames2"] == [1, 1 + n100, 100] and r["whole2"]
    # applying again replaces its own actions, tracks and markers instead of piling them up
    assert r["n_tracks2"] == 4 and r["n_actions"] == 4  # recording + 3 stages
    assert ["Ball Release", 1 + round((RELEASE - T0) * 100)] in r["markers2"] and len(r["markers2"]) == 4
