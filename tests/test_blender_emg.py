"""Issue 2's way from panel to operator to core: import the real pyomeca
C3D through the EMG import operator, extract synergies, compare with the
command line, and keep everything through save and reload."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ARM_LIFTING_C3D, REPO, needs_arm_lifting
from test_blender_support import run_blender

C3D = ARM_LIFTING_C3D
MUSCLES = ["Delt_ant", "Delt_med", "Delt_post", "Biceps", "Triceps", "Trap_sup"]


@needs_arm_lifting
@pytest.mark.blender
def test_import_real_c3d_extract_save_reload(tmp_path):
    blend = tmp_path / "scene.blend"
    result = run_blender(
        f"""
        import numpy as np
        from synergy_control.operators import store
        scene = bpy.context.scene
        s = scene.synergy
        RESULT["import"] = list(bpy.ops.synergy.import_emg(filepath={str(C3D)!r}))
        RESULT["channels"] = [c.name for c in s.channels]
        RESULT["windows"] = [[w.start_s, w.stop_s] for w in s.windows]
        for c in s.channels:
            c.use = c.name in {MUSCLES!r}
        s.n_synergies, s.restarts, s.seed = 2, 10, 0
        RESULT["extract"] = list(bpy.ops.synergy.extract())
        W = store.array(scene, "synergies", "W")
        RESULT["W"] = W.tolist()
        RESULT["meta"] = store.meta(scene, "synergies")
        RESULT["curve"] = store.array(scene, "synergies", "vaf_curve").tolist()
        RESULT["image"] = "Synergies" in bpy.data.images
        bpy.ops.wm.save_as_mainfile(filepath={str(blend)!r})
        bpy.ops.wm.read_factory_settings(use_empty=True)
        RESULT["after_reset"] = store.has(bpy.context.scene, "synergies")
        bpy.ops.wm.open_mainfile(filepath={str(blend)!r})
        scene = bpy.context.scene
        RESULT["reloaded_W"] = store.array(scene, "synergies", "W").tolist()
        RESULT["reloaded_rec"] = store.meta(scene, "recording")["channels"]
        RESULT["reloaded_raw"] = store.array(scene, "recording", "data").shape
        RESULT["reloaded_channels"] = [c.name for c in scene.synergy.channels if c.use]
        """,
        tmp_path,
    )
    assert result["import"] == ["FINISHED"] and result["extract"] == ["FINISHED"]
    assert len(result["channels"]) == 13 and "Biceps" in result["channels"]
    assert result["windows"][0][0] == 0.0 and abs(result["windows"][0][1] - 5.8) < 0.01
    W = np.array(result["W"])
    assert W.shape == (6, 2)
    assert np.allclose(np.linalg.norm(W, axis=0), 1.0)
    assert result["meta"]["channels"] == MUSCLES and result["meta"]["n"] == 2
    # channels named like a model muscle are mapped onto it; the others keep their name
    assert result["meta"]["muscles"] == [
        "deltoid_anterior",
        "Delt_med",
        "deltoid_posterior",
        "biceps",
        "triceps_long",
        "Trap_sup",
    ]
    # the curve goes on past the chosen N (the shared extraction of the command line)
    assert len(result["curve"]) >= 2 and result["curve"][0] < result["curve"][1] <= 1.0
    assert result["image"]
    assert not result["after_reset"]
    assert np.array_equal(np.array(result["reloaded_W"]), W)
    assert len(result["reloaded_rec"]) == 13 and result["reloaded_raw"] == [13, 11600]
    assert result["reloaded_channels"] == MUSCLES

    # The same extraction through the solver's own functions (no bpy): same W.
    code = (
        "import json, warnings, sys; warnings.simplefilter('ignore')\n"
        "from synergy_addon.io import read_emg\n"
        "from synergy_addon.synergies import emg, nmf\n"
        "def W(muscles):\n"
        f"    e = emg.process_emg(read_emg({str(C3D)!r}, muscles))\n"
        "    return nmf.extract_synergies(e.data, 2, restarts=10, seed=0).W.tolist()\n"
        f"print(json.dumps([W({MUSCLES!r}), W({MUSCLES[1:] + MUSCLES[:1]!r})]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    same, shifted = (np.array(w) for w in json.loads(out.stdout))
    assert np.allclose(same, W, atol=1e-10)
    # negative control: the channels mapped one place off give another W, which the same check refuses
    assert not np.allclose(shifted, W, atol=1e-10)


@needs_arm_lifting
@pytest.mark.blender
def test_extract_matches_command_line(tmp_path):
    commands = REPO / "synergy_addon" / "commands"
    if not (commands / "extract.py").exists():
        pytest.skip("the command line has no extract command yet")
    out_dir = tmp_path / "cli"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "synergy_addon",
            "extract",
            str(C3D),
            "--muscles",
            *MUSCLES,
            "--n",
            "2",
            "--out",
            str(out_dir),
        ],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    )
    cli = json.loads((out_dir / "synergies.json").read_text())
    result = run_blender(
        f"""
        from synergy_control.operators import store
        s = bpy.context.scene.synergy
        bpy.ops.synergy.import_emg(filepath={str(C3D)!r})
        for c in s.channels:
            c.use = c.name in {MUSCLES!r}
        s.n_synergies = 2
        bpy.ops.synergy.extract()
        RESULT["W"] = store.array(bpy.context.scene, "synergies", "W").tolist()
        """,
        tmp_path,
    )
    W_cli = np.array(cli["W"])
    if W_cli.shape != (6, 2):
        W_cli = W_cli.T
    assert np.allclose(np.array(result["W"]), W_cli, atol=1e-6)


@needs_arm_lifting
@pytest.mark.blender
def test_bad_input_reports_and_changes_nothing(tmp_path):
    bogus = tmp_path / "not_emg.c3d"
    bogus.write_bytes(b"this is not a c3d file at all" * 10)
    result = run_blender(
        f"""
        from synergy_control.operators import store
        scene = bpy.context.scene
        reports = []
        try:
            bpy.ops.synergy.import_emg(filepath={str(bogus)!r})
        except RuntimeError as exc:
            reports.append(str(exc))
        RESULT["bogus"] = reports
        RESULT["stored_after_bogus"] = store.has(scene, "recording")
        bpy.ops.synergy.import_emg(filepath={str(C3D)!r})
        scene.synergy.n_synergies = 14
        try:
            bpy.ops.synergy.extract()
        except RuntimeError as exc:
            RESULT["too_many"] = str(exc)
        RESULT["synergies_after"] = store.has(scene, "synergies")
        for c in scene.synergy.channels:
            c.use = False
        try:
            bpy.ops.synergy.extract()
        except RuntimeError as exc:
            RESULT["none_ticked"] = str(exc)
        """,
        tmp_path,
    )
    assert result["bogus"] and str(tmp_path) in result["bogus"][0]
    assert not result["stored_after_bogus"]
    assert "N = 14" in result["too_many"] and "13" in result["too_many"]
    assert not result["synergies_after"]
    assert "tick" in result["none_ticked"]


@pytest.mark.blender
def test_channel_muscle_guess_matches_the_throwing_config(tmp_path):
    import tomllib

    throwing = REPO / "samples" / "throwing" / "throwing.c3d"
    config = REPO / "samples" / "configs" / "throwing.toml"
    if not (throwing.exists() and config.exists()):
        pytest.skip("the throwing sample is not there yet")
    expected = {ch: m for m, ch in tomllib.loads(config.read_text())["emg"]["muscles"].items()}
    result = run_blender(
        f"""
        bpy.ops.synergy.import_emg("INVOKE_DEFAULT", filepath={str(throwing)!r})
        RESULT["map"] = {{c.name: c.muscle for c in bpy.context.scene.synergy.channels}}
        """,
        tmp_path,
    )
    for channel, muscle in expected.items():
        assert result["map"][channel] == muscle
