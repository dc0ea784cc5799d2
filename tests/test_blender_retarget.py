"""Apply to Armature on an imported BVH armature (T-pose rest, CMU names).

A BVH made from the skeleton's own kinematics is imported with Blender's
importer (through Import Motion), a result is applied, and the keyed pose is
written back out with Blender's BVH exporter; synergy_addon.mocap.motion's
measurement of that file must give the solver's angles on the muscle-driven
DoF and the recording on every other one."""

from __future__ import annotations

import numpy as np
import pytest
from bvh_synth import CMU_NAMES, bvh_from_model
from test_blender_support import pythons, run_blender

from synergy_addon.character.skeleton import build_skeleton
from synergy_addon.io.bvh import read_bvh, write_bvh
from synergy_addon.mocap.motion import bvh_to_trajectory

DOFS = ["shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r"]
RATE = 50.0  # the recording; the scene runs at 100 fps
T0, T1 = 0.2, 0.6  # simulated window (s)


def recorded_motion(skeleton) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(40) / RATE
    q = skeleton.standing_pose()[:, None].repeat(t.size, axis=1)
    ramp = {
        "shoulder_flexion_r": 0.3 + 0.8 * t,
        "shoulder_adduction_r": -0.3 + 0.2 * np.sin(3 * t),
        "shoulder_rotation_r": 0.2 * t,
        "elbow_flexion_r": 0.4 + 0.5 * t,
        "pro_sup_r": 0.5 - 0.3 * t,
        "wrist_flexion_r": -0.1 + 0.2 * t,
        "wrist_deviation_r": 0.1,
        "hip_flexion_l": 0.5 * np.sin(2 * t),
        "lumbar_bending": 0.1 * t,
        "elbow_flexion_l": 0.7,
    }
    for name, values in ramp.items():
        q[skeleton.dof_index(name)] = values
    return t, q


def solver_angles(t_sim: np.ndarray) -> np.ndarray:
    return np.vstack([0.9 + 0.4 * np.sin(4 * t_sim), 1.3 - 0.6 * t_sim, 0.25 * np.cos(5 * t_sim)])


MIXAMO_NAMES = {seg: f"mixamorig:{name}" for seg, name in CMU_NAMES.items()}
CASES = [pytest.param(p.values[0], CMU_NAMES, False, id=f"cmu-{p.id}", marks=p.marks) for p in pythons()] + [
    pytest.param(pythons()[0].values[0], MIXAMO_NAMES, True, id="mixamo-fbx-bpy5.0")
]


def _import_script(src, fbx_path, fbx: bool) -> str:
    """Import Motion of the BVH (or, the Mixamo way, of the same armature through an FBX)."""
    return f"""
        import numpy as np
        from synergy_control.operators import solve, animation, store
        scene = bpy.context.scene
        scene.render.fps, scene.render.fps_base = 100, 1.0
        s = scene.synergy
        RESULT["import"] = list(bpy.ops.synergy.import_motion(filepath={str(src)!r}))
        if {fbx!r}:
            bpy.ops.object.select_all(action="DESELECT")
            s.armature.select_set(True)
            bpy.context.view_layer.objects.active = s.armature
            bpy.ops.export_scene.fbx(filepath={str(fbx_path)!r}, use_selection=True,
                                     bake_anim=True, add_leaf_bones=False)
            for o in list(bpy.data.objects):
                bpy.data.objects.remove(o)
            for a in list(bpy.data.actions):
                bpy.data.actions.remove(a)
            RESULT["import"] = list(bpy.ops.synergy.import_motion(filepath={str(fbx_path)!r}))
        arm = s.armature
        original = arm.animation_data.action
        def keys(action):
            return {{f"{{fc.data_path}}[{{fc.array_index}}]": [list(k.co) for k in fc.keyframe_points]
                    for fc in animation.fcurves(action, arm)}}
        before = keys(original)
        """


def _store_script() -> str:
    """A stored result: the solver's angles of DOFS over [T0, T1], the recording's rate."""
    return f"""
        t_sim = np.arange({T0}, {T1} + 1e-9, 0.001)
        q_sim = np.vstack([0.9 + 0.4 * np.sin(4 * t_sim), 1.3 - 0.6 * t_sim, 0.25 * np.cos(5 * t_sim)])
        t_rec = np.arange(40) / {RATE}
        solve.store_results(scene, {{
            "summary": {{"dofs": {DOFS!r}, "synergies": {{"muscles": ["biceps"]}}, "r2": {{}}}},
            "config_toml": "", "mjcf": "",
            "stages": {{"coefficients": {{"time_s": t_sim, "q": q_sim, "activations": np.zeros((1, t_sim.size))}}}},
            "motion": {{"names": ["elbow_flexion_r"], "rate_hz": {RATE}, "time_s": t_rec,
                        "values": np.zeros((1, t_rec.size))}},
            "target_time_s": t_sim, "target": q_sim, "replay_window_s": [{T0}, {T1}],
        }})
        """


def _apply_export_script(out, forearm: str) -> str:
    """Apply, export the keyed pose as BVH, apply again, then apply with the forearm unmapped."""
    return f"""
        RESULT["apply"] = list(bpy.ops.synergy.apply_result())
        RESULT["action"] = arm.animation_data.action.name
        RESULT["original"] = original.name
        RESULT["unchanged"] = keys(original) == before
        RESULT["frame_end"] = scene.frame_end
        bpy.ops.object.select_all(action="DESELECT")
        arm.select_set(True)
        bpy.context.view_layer.objects.active = arm
        bpy.ops.export_anim.bvh(filepath={str(out)!r}, frame_start=1, frame_end=scene.frame_end)
        # applying twice starts again from the recording, not from the first result
        RESULT["again"] = list(bpy.ops.synergy.apply_result())
        RESULT["unchanged_again"] = keys(original) == before
        # an unmapped forearm is a report sentence and changes nothing
        action_before = arm.animation_data.action.name
        for d in s.dofs:
            if d.bone == {forearm!r}:
                d.bone = ""
        arm.data.bones[{forearm!r}].name = "bone_17"
        try:
            bpy.ops.synergy.apply_result()
        except RuntimeError as exc:
            RESULT["unmapped"] = str(exc)
        RESULT["action_after_error"] = arm.animation_data.action.name == action_before
        """


# everything else plays the recording (the other angles of the arm's joints included)
OTHERS = (
    "shoulder_adduction_r",
    "shoulder_rotation_r",
    "pro_sup_r",
    "wrist_deviation_r",
    "hip_flexion_l",
    "lumbar_bending",
    "elbow_flexion_l",
)


def _check_keyed(keyed, recorded, t, fbx: bool) -> None:
    """The exported pose: the solver's angles on DOFS (not the recording's), the recording elsewhere."""
    t_sim = np.arange(T0, T1 + 1e-9, 0.001)
    q_sim = solver_angles(t_sim)
    # exported frame j is scene frame 1 + j, i.e. time T0 + j / 100; recording samples are every 2nd
    j = np.arange(0, keyed.values.shape[1], 2)
    times = T0 + j / 100.0
    assert times.size >= 15
    for row, dof in enumerate(DOFS):
        want = np.interp(times, t_sim, q_sim[row])
        got = keyed.coordinate(dof)[j]
        assert np.max(np.abs(np.rad2deg(got - want))) < 0.1, dof
        # the negative control: the recording's own angle there is degrees away from the solve's
        assert np.max(np.abs(np.rad2deg(got - np.interp(times, t, recorded.coordinate(dof))))) > 1.0, dof
    # Through an FBX the armature's rest pose is the FBX importer's (its bone rolls), so the
    # recording measured on it is another one; there the muscle-driven DoF above are the check.
    for dof in () if fbx else OTHERS:
        want = np.interp(times, t, recorded.coordinate(dof))
        got = keyed.coordinate(dof)[j]
        assert np.max(np.abs(np.rad2deg(got - want))) < 0.1, dof


@pytest.mark.blender
@pytest.mark.parametrize(("python", "names", "fbx"), CASES)
def test_apply_on_imported_bvh_armature(tmp_path, python, names, fbx):
    skeleton = build_skeleton(1.8, 75.0)
    t, q = recorded_motion(skeleton)
    src = tmp_path / "tpose.bvh"
    write_bvh(src, bvh_from_model(skeleton, q, rate_hz=RATE, t_pose=True, names=names))
    forearm = names["radius_r"]
    recorded = bvh_to_trajectory(read_bvh(src), skeleton=skeleton)
    out = tmp_path / "keyed.bvh"
    script = _import_script(src, tmp_path / "mixamo.fbx", fbx) + _store_script()
    result = run_blender(script + _apply_export_script(out, forearm), tmp_path, python)
    assert result["import"] == ["FINISHED"] and result["apply"] == ["FINISHED"]
    assert result["action"] != result["original"] and result["unchanged"] and result["unchanged_again"]
    assert result["frame_end"] == 1 + round((T1 - T0) * 100)
    _check_keyed(bvh_to_trajectory(read_bvh(out), skeleton=skeleton), recorded, t, fbx)
    assert forearm not in result["unmapped"] and "radius_r" in result["unmapped"]
    assert "DoF table" in result["unmapped"] and result["action_after_error"]
