"""The Solve and Results operators on the generated throwing sample (its
first 4 throws, a quick optimiser budget): the same r^2 as the command line,
the result keyed onto the built-in character, exports, save and reload, a
failed and a cancelled run that change nothing."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO, SAMPLES
from test_blender_support import run_blender

THROWING = SAMPLES / "configs" / "throwing.toml"


def quick_config(tmp_path):
    """throwing.toml with a small optimiser budget, written beside the test."""
    sys.path.insert(0, str(REPO))
    from synergy_addon.config import dump_config, load_config

    config = load_config(THROWING)
    # the first 4 throws (the replayed one first), one validated: the claims here
    # are about the Blender side and agreement with the command line, not quality
    config.trials.windows = config.trials.windows[:4]
    config.trials.names = config.trials.names[:4]
    config.trials.validate = [1]
    config.synergies.restarts = 3
    config.solve.parameter_evaluations = 20
    config.solve.coefficient_iterations = 3
    config.output.plots = False
    config.output.dir = tmp_path / "cli_out"
    path = tmp_path / "quick.toml"
    path.write_text(dump_config(config))
    return path


def _cli_r2(cfg, folder) -> dict:
    """The r^2 that ``python -m synergy_addon solve cfg`` writes into ``folder``."""
    subprocess.run(
        [sys.executable, "-m", "synergy_addon", "solve", str(cfg), "--out", str(folder), "--no-plots"],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads((folder / "results.json").read_text())["r2"]


def _assert_same_r2(cli: dict, r2: dict) -> None:
    """Every stage's and DoF's r^2 of ``r2`` equals the command line's ``cli`` to 1e-12."""
    for stage, table in r2.items():
        for dof, value in table.items():
            assert cli[stage][dof] == pytest.approx(value, abs=1e-12), (stage, dof)


def _solve_apply_export_reload(cfg, out, blend) -> str:
    """The Blender side: solve, build, apply, export, save and reload; what it saw goes to RESULT."""
    return f"""
        import numpy as np
        from synergy_control.operators import store, animation, character, activation
        scene = bpy.context.scene
        s = scene.synergy
        s.config_path = {str(cfg)!r}
        s.height_m, s.mass_kg = 1.86, 72.0
        RESULT["solve"] = list(bpy.ops.synergy.solve())
        RESULT["r2_rows"] = [[r.name, r.stage, r.r2, r.paper_r2] for r in s.r2]
        meta = store.meta(scene, "results")
        RESULT["r2"] = meta["summary"]["r2"]
        RESULT["build"] = list(bpy.ops.synergy.build_character())
        RESULT["apply"] = list(bpy.ops.synergy.apply_result())
        arm = s.armature
        RESULT["action"] = arm.animation_data.action.name
        RESULT["recording_kept"] = arm["synergy_recording_action"] in bpy.data.actions
        # keyed elbow angle at the recording's frames equals the simulation there
        from synergy_control.synergy_addon.character.skeleton import build_skeleton
        sk = build_skeleton(1.86, 72.0)
        stage = meta["stages"][-1]
        t_sim = store.array(scene, "results", stage + ".time_s")
        q_sim = store.array(scene, "results", stage + ".q")
        dofs = meta["summary"]["dofs"]
        k, sign = character.joint_axes(arm, sk, "ulna_r")[0]
        fc = [f for f in animation.fcurves(arm.animation_data.action, arm)
              if f.data_path == 'pose.bones["forearm.R"].rotation_euler' and f.array_index == k][0]
        t_pick = np.array([t_sim[0], t_sim[0] + 0.5, t_sim[0] + 1.0])
        frames = animation.frames_for_times(t_pick, scene, t0_s=t_sim[0])
        from synergy_control.synergy_addon.character import rig
        rest = rig.rest_pose(sk)[sk.dof_index("elbow_flexion_r")]  # channels hold the angle from the rest pose
        RESULT["elbow_keyed"] = (sign * animation.sample(fc, frames) + rest).tolist()
        RESULT["elbow_sim"] = [float(np.interp(x, t_sim, q_sim[dofs.index("elbow_flexion_r")])) for x in t_pick]
        # negative control: the simulation a quarter second later is not what was keyed
        RESULT["elbow_sim_late"] = [float(np.interp(x + 0.25, t_sim, q_sim[dofs.index("elbow_flexion_r")]))
                                    for x in t_pick]
        RESULT["frame_end"] = scene.frame_end
        body = s.body_mesh
        RESULT["body_action"] = body.animation_data.action.name
        bpy.ops.synergy.export_results(filepath={str(out) + "/"!r})
        bpy.ops.synergy.export_config(filepath={str(out / "scene.toml")!r})
        RESULT["show"] = list(bpy.ops.synergy.show_activation())
        bpy.ops.wm.save_as_mainfile(filepath={str(blend)!r})
        bpy.ops.wm.open_mainfile(filepath={str(blend)!r})
        scene = bpy.context.scene
        RESULT["reloaded_r2"] = store.meta(scene, "results")["summary"]["r2"]
        RESULT["reloaded_rows"] = len(scene.synergy.r2)
        RESULT["reloaded_action"] = scene.synergy.armature.animation_data.action.name
        """


@pytest.mark.blender
@pytest.mark.slow
def test_solve_apply_export_reload_and_cli(tmp_path):
    if not THROWING.exists():
        pytest.skip("samples/configs/throwing.toml is not there yet")
    cfg = quick_config(tmp_path)
    out = tmp_path / "export"
    blend = tmp_path / "solved.blend"
    result = run_blender(_solve_apply_export_reload(cfg, out, blend), tmp_path)
    assert result["solve"] == ["FINISHED"]
    assert result["build"] == ["FINISHED"] and result["apply"] == ["FINISHED"]
    assert result["action"].endswith("coefficients") and result["recording_kept"]
    assert np.allclose(result["elbow_keyed"], result["elbow_sim"], atol=2e-3)
    # negative control: the same check on the simulation shifted in time fails
    assert not np.allclose(result["elbow_keyed"], result["elbow_sim_late"], atol=2e-3)
    assert result["frame_end"] > 30
    stages = {row[1] for row in result["r2_rows"]}
    assert stages == {"raw", "parameters", "coefficients"}
    paper = {(r[0], r[1]): r[3] for r in result["r2_rows"]}
    assert abs(paper[("elbow_flexion_r", "coefficients")] - 0.9489) < 1e-6  # float32 property
    assert result["reloaded_r2"] == result["r2"] and result["reloaded_rows"] == 9
    assert result["reloaded_action"] == result["action"]
    for name in (
        "model.xml",
        "results.json",
        "activations_coefficients.csv",
        "activations_coefficients.sto",
        "scene.toml",
    ):
        assert (out / name).is_file(), name
    assert "<mujoco" in (out / "model.xml").read_text()

    # The command line on the same config: the same r^2 to the last digit.
    cli = _cli_r2(cfg, tmp_path / "cli")
    _assert_same_r2(cli, result["r2"])
    # negative control: one r^2 off by 1e-9 fails the same comparison
    off = json.loads(json.dumps(result["r2"]))
    off["coefficients"]["elbow_flexion_r"] += 1e-9
    with pytest.raises(AssertionError):
        _assert_same_r2(cli, off)
    # The exported scene config reproduces the solve settings.
    from synergy_addon.config import load_config

    exported = load_config(out / "scene.toml")
    assert exported.solve.parameter_evaluations == 20 and exported.emg.muscles["biceps"] == "Biceps"


@pytest.mark.blender
def test_failed_and_cancelled_solves_change_nothing(tmp_path):
    if not THROWING.exists():
        pytest.skip("samples/configs/throwing.toml is not there yet")
    bad = tmp_path / "bad.toml"
    bad.write_text(THROWING.read_text().replace('file = "../throwing/throwing.c3d"', 'file = "missing.c3d"'))
    cfg = quick_config(tmp_path)
    result = run_blender(
        f"""
        import time
        from synergy_control.operators import jobs, store, solve
        scene = bpy.context.scene
        scene.synergy.config_path = {str(bad)!r}
        try:
            bpy.ops.synergy.solve()
        except RuntimeError as exc:
            RESULT["error"] = str(exc)
        RESULT["after_error"] = store.has(scene, "results")
        scene.synergy.config_path = {str(cfg)!r}
        config = solve.config_from_scene(scene)
        job = jobs.Job("solve", lambda p, c: solve.solve(config, p, c)).start()
        time.sleep(1.0)
        job.cancel()
        t = time.perf_counter()
        while not job.poll():
            time.sleep(0.01)
        RESULT["cancel_latency_s"] = time.perf_counter() - t
        RESULT["cancelled"] = job.cancelled
        RESULT["after_cancel"] = store.has(scene, "results")
        """,
        tmp_path,
    )
    assert "missing.c3d" in result["error"]
    assert not result["after_error"] and not result["after_cancel"]
    assert result["cancelled"]
    assert result["cancel_latency_s"] < 5.0
