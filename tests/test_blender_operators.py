"""The small operators (trial windows, motion import) and the list of all
operators, so a new one cannot land without a test running it."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ARM_LIFTING_C3D, SAMPLES, needs_arm_lifting
from test_blender_support import run_blender

BVH = SAMPLES / "throwing" / "throwing.bvh"
C3D = ARM_LIFTING_C3D

# operator -> the test that runs it
COVERED = {
    "import_emg": "test_blender_emg",
    "extract": "test_blender_emg",
    "cancel_job": "test_blender_jobs",
    "window_add": "this file",
    "window_remove": "this file",
    "windows_from_events": "test_blender_panels",
    "import_motion": "this file",
    "import_markers": "this file",
    "solve": "test_blender_solve",
    "build_character": "test_blender_solve",
    "apply_result": "test_blender_solve",
    "show_activation": "test_blender_solve",
    "export_results": "test_blender_solve",
    "export_config": "test_blender_solve",
    "throw_at_target": "test_blender_throw",
    "bone_map_save": "test_blender_import",
    "bone_map_load": "test_blender_import",
    "throw_resimulate": "test_blender_throw",
    "load_sample": "test_blender_sample",
}


@pytest.mark.blender
def test_every_operator_has_a_test(tmp_path):
    result = run_blender("RESULT['ops'] = sorted(dir(bpy.ops.synergy))", tmp_path)
    assert sorted(COVERED) == result["ops"]


@needs_arm_lifting
@pytest.mark.blender
def test_windows_and_motion_import(tmp_path):
    if not BVH.exists():
        pytest.skip("samples/throwing/throwing.bvh is not there yet")
    result = run_blender(
        f"""
        s = bpy.context.scene.synergy
        bpy.ops.synergy.window_add()
        bpy.ops.synergy.window_add()
        RESULT["windows"] = [[w.name, w.start_s, w.stop_s] for w in s.windows]
        s.window_index = 0
        bpy.ops.synergy.window_remove()
        RESULT["left"] = [w.name for w in s.windows]
        bpy.ops.synergy.window_remove()
        try:
            bpy.ops.synergy.window_remove()
        except RuntimeError as exc:
            RESULT["empty_error"] = str(exc)
        import addon_utils
        addon_utils.disable("io_anim_bvh")
        RESULT["motion"] = list(bpy.ops.synergy.import_motion(filepath={str(BVH)!r}))
        arm = s.armature
        RESULT["armature"] = arm.name if arm else None
        RESULT["bones"] = len(arm.data.bones)
        RESULT["has_action"] = arm.animation_data is not None and arm.animation_data.action is not None
        RESULT["dofs"] = [[d.name, d.bone] for d in s.dofs][:40]
        scene = bpy.context.scene
        scene.render.fps = 25
        RESULT["markers"] = list(bpy.ops.synergy.import_markers(filepath={str(C3D)!r}))
        parent = bpy.data.objects["markers_analogs.markers"]
        RESULT["n_markers"] = len(parent.children)
        child = sorted(parent.children, key=lambda o: o.name)[0]
        from synergy_control.operators import animation
        fcs = animation.fcurves(child.animation_data.action, child)
        RESULT["marker_name"] = child.name
        RESULT["marker_key"] = [list(fc.keyframe_points[10].co) for fc in fcs]
        try:
            bpy.ops.synergy.import_motion(filepath={str(tmp_path / "nothing.bvh")!r})
        except RuntimeError as exc:
            RESULT["missing_error"] = str(exc)
        """,
        tmp_path,
    )
    assert [w[0] for w in result["windows"]] == ["trial 1", "trial 2"]
    assert result["windows"][0][1:] == [0.0, 1.0]  # no recording yet: a one-second window
    assert result["left"] == ["trial 2"]
    assert "no trial window" in result["empty_error"]
    assert result["motion"] == ["FINISHED"] and result["bones"] > 10 and result["has_action"]
    mapped = dict(result["dofs"])
    # the elbow is read on the forearm bone, as synergy_addon.mocap.motion measures it (flexion, then pronation)
    assert mapped["elbow_flexion_r"] == "radius_r" and mapped["pro_sup_r"] == "radius_r"
    assert mapped["shoulder_flexion_r"] == "humerus_r"
    assert mapped["pelvis_tx"] == "pelvis"
    assert "nothing.bvh" in result["missing_error"]
    # markers: frame = 1 + t * 25 at 100 Hz; positions equal the solver's reader (metres)
    from synergy_addon.io import read_markers

    markers = read_markers(C3D)
    assert result["markers"] == ["FINISHED"] and result["n_markers"] == len(markers.labels) == 51
    label = result["marker_name"].split(".", 2)[-1]
    xyz = markers.marker(label)
    ok = np.flatnonzero(np.all(np.isfinite(xyz), axis=1))
    i = ok[10]
    frames = [k[0] for k in result["marker_key"]]
    assert np.allclose(frames, 1 + (markers.time_s[i] - markers.start_time_s) * 25.0, atol=1e-4)
    assert np.allclose([k[1] for k in result["marker_key"]], xyz[i], atol=1e-6)


@pytest.mark.blender
def test_idle_operators_wait_for_a_running_job(tmp_path):
    """IdleOperator: registered with undo, greyed out with the reason while a job runs."""
    result = run_blender(
        """
        from synergy_control.operators import jobs, safety
        idle_ops = ["import_emg", "window_add", "import_motion", "import_markers"]
        ops = {name: getattr(bpy.types, "SYNERGY_OT_" + name) for name in idle_ops}
        RESULT["mixin"] = [issubclass(c, safety.IdleOperator) for c in ops.values()]
        RESULT["options"] = [sorted(c.bl_options) for c in ops.values()]
        RESULT["free"] = [getattr(bpy.ops.synergy, n).poll() for n in idle_ops]

        class Busy:
            done = False

        jobs._active = Busy()
        RESULT["busy"] = [getattr(bpy.ops.synergy, n).poll() for n in idle_ops]
        try:
            bpy.ops.synergy.window_add()
        except RuntimeError as exc:
            RESULT["refusal"] = str(exc)
        jobs._active = None
        """,
        tmp_path,
    )
    assert all(result["mixin"])
    assert result["options"] == [["REGISTER", "UNDO"]] * 4
    assert result["free"] == [True] * 4
    # negative control: the same poll with a job running refuses, with the reason
    assert result["busy"] == [False] * 4
    assert "a solver job is running" in result["refusal"]
