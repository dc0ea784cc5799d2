"""A new user's whole session with the bpy module, in one script: import the
real pyomeca EMG and a BVH motion, map (guessed), extract, build the
character, solve on a small budget, apply (built-in and imported armature),
toggle the activation display, export, save and reload. Then the mistakes a
user makes: each is one report sentence and leaves the scene as it was."""

from __future__ import annotations

import numpy as np
import pytest
from bvh_synth import bvh_from_model
from conftest import ARM_LIFTING_C3D, needs_arm_lifting
from test_blender_support import run_blender

from synergy_addon.character.skeleton import build_skeleton
from synergy_addon.io.bvh import write_bvh

C3D = ARM_LIFTING_C3D
WINDOW = (1.0, 2.2)


def lifting_bvh(path) -> None:
    """6 s at 100 Hz: the right arm lifts forward and the elbow bends (T-pose rest, CMU names)."""
    skeleton = build_skeleton(1.70, 65.0)
    t = np.arange(600) / 100.0
    s = 0.5 - 0.5 * np.cos(2 * np.pi * t / 6.0)
    q = skeleton.standing_pose()[:, None].repeat(t.size, axis=1)
    q[skeleton.dof_index("shoulder_flexion_r")] = 1.2 * s
    q[skeleton.dof_index("elbow_flexion_r")] = 0.3 + 0.9 * s
    q[skeleton.dof_index("wrist_flexion_r")] = 0.1 * s
    q[skeleton.dof_index("shoulder_adduction_r")] = -0.15
    write_bvh(path, bvh_from_model(skeleton, q, rate_hz=100.0, t_pose=True))


def _recording_and_synergies(bvh) -> str:
    """Import EMG and motion (guessed mappings), one window, extract 2 synergies."""
    return f"""
        import numpy as np
        from pathlib import Path
        from synergy_control.operators import store, animation, curves, activation
        from synergy_control.synergy_addon.character.muscles import HOLZBAUR_2005
        scene = bpy.context.scene
        s = scene.synergy
        ops = {{}}

        def run(name, **kw):
            try:
                out = list(getattr(bpy.ops.synergy, name)(**kw))
            except RuntimeError as exc:
                out = str(exc)
            ops.setdefault(name, out)  # the first call of each: the user's session
            return out

        run("import_emg", filepath={str(C3D)!r})
        RESULT["guessed"] = {{c.name: c.muscle for c in s.channels if c.muscle in HOLZBAUR_2005}}
        for c in s.channels:
            c.use = c.muscle in HOLZBAUR_2005
        run("import_motion", filepath={str(bvh)!r})
        imported = s.armature
        RESULT["dof_bones"] = {{d.name: d.bone for d in s.dofs if d.name in
                               ("shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r", "pelvis_tx")}}
        s.windows.clear()
        w = s.windows.add()
        w.name, w.start_s, w.stop_s = "lift", {WINDOW[0]}, {WINDOW[1]}
        s.n_synergies, s.restarts = 2, 2
        run("extract")
        syn = store.meta(scene, "synergies")
        C = store.array(scene, "synergies", "C")
        empty = bpy.data.objects.get("Synergies")
        fcs = {{fc.data_path: fc for fc in animation.fcurves(empty.animation_data.action, empty)}}
        k = C.shape[1] // 2
        frame = float(animation.frames_for_times([k / syn["rate_hz"]], scene)[0])
        RESULT["syn"] = {{"n": syn["n"], "image": "Synergies" in bpy.data.images,
                          "curves": sorted(fcs), "c2_keyed": fcs['["c2"]'].evaluate(frame), "c2": float(C[1, k]),
                          "W_biceps": list(empty["W:biceps"])}}
        RESULT["W_stored"] = store.array(scene, "synergies", "W").tolist()
        RESULT["syn_muscles"] = syn["muscles"]
        """


def _solve_and_results(out) -> str:
    """Build the character, solve on a small budget, apply, toggle the display, export, apply again."""
    return f"""
        s.height_m, s.mass_kg = 1.70, 65.0
        run("build_character")
        builtin = s.armature
        RESULT["table"] = sorted(m.name for m in s.muscles)
        s.parameter_evaluations, s.coefficient_iterations = 6, 1
        run("solve")
        meta = store.meta(scene, "results")
        RESULT["r2_rows"] = len(s.r2)
        RESULT["stages"] = meta["stages"] if meta else None
        run("apply_result")
        stage = meta["stages"][-1]
        RESULT["builtin_action"] = builtin.animation_data.action.name
        fcs = {{fc.data_path: fc for fc in animation.fcurves(empty.animation_data.action, empty)}}
        t_sim = store.array(scene, "results", stage + ".time_s")
        acts = store.array(scene, "results", stage + ".activations")
        t_mid = float(t_sim[0]) + 0.5
        f_mid = float(animation.frames_for_times([t_mid], scene, t0_s=float(t_sim[0]))[0])
        i = meta["summary"]["synergies"]["muscles"].index("biceps")
        RESULT["act_keyed"] = fcs['["a:biceps"]'].evaluate(f_mid)
        RESULT["act_sim"] = float(np.interp(t_mid, t_sim, acts[i]))
        body = s.body_mesh
        s.show_activation = False
        run("show_activation")
        RESULT["hidden"] = [body.modifiers[activation.MODIFIER].show_render, body.material_slots[0].link]
        s.show_activation = True
        run("show_activation")
        RESULT["shown"] = [body.modifiers[activation.MODIFIER].show_render, body.material_slots[0].link]
        run("export_results", filepath=str(Path({str(out)!r})) + "/")
        run("export_config", filepath={str(out / "scene.toml")!r})
        RESULT["exported"] = sorted(p.name for p in Path({str(out)!r}).iterdir())
        # the imported armature can be driven too
        original = imported.animation_data.action.name
        s.armature = imported
        run("apply_result")
        RESULT["imported_action"] = [original, imported.animation_data.action.name]
        """


def _mistakes(tmp_path, bad, blend) -> str:
    """The user's mistakes: one sentence each, the scene unchanged; then save."""
    return f"""
        def snapshot():
            return (sorted(scene.get("synergy_store", {{}}).keys()), repr(store.meta(scene, "synergies")),
                    store.array(scene, "synergies", "W").tolist(), repr(store.meta(scene, "results")),
                    [(c.name, c.muscle, c.use) for c in s.channels], len(bpy.data.objects),
                    sorted(a.name for a in bpy.data.actions), s.armature.name, s.emg_path)
        before = snapshot()
        errors = {{}}
        errors["missing_emg"] = run("import_emg", filepath={str(tmp_path / "nothing.c3d")!r})
        errors["wrong_ext_emg"] = run("import_emg", filepath={str(bad)!r})
        errors["missing_motion"] = run("import_motion", filepath={str(tmp_path / "nothing.bvh")!r})
        errors["wrong_ext_motion"] = run("import_motion", filepath={str(bad)!r})
        errors["config_ext"] = run("export_config", filepath={str(tmp_path / "scene.txt")!r})
        s.n_synergies = 9
        errors["extract_n"] = run("extract")
        errors["solve_n"] = run("solve")
        s.n_synergies = 2
        s.stage_raw = s.stage_parameters = s.stage_coefficients = False
        errors["no_stage"] = run("solve")
        s.stage_raw = s.stage_parameters = s.stage_coefficients = True
        biceps = [m for m in s.muscles if m.name == "biceps"][0]
        force, biceps.max_isometric_force = biceps.max_isometric_force, 0.0
        errors["zero_force"] = run("solve")
        biceps.max_isometric_force = force
        RESULT["errors"] = errors
        RESULT["unchanged"] = snapshot() == before
        # negative control: the same snapshot sees one channel unticked
        s.channels[0].use = not s.channels[0].use
        RESULT["snapshot_sees_a_channel"] = snapshot() != before
        s.channels[0].use = not s.channels[0].use
        bpy.ops.wm.save_as_mainfile(filepath={str(blend)!r})
        """


def _reload(blend) -> str:
    return f"""
        bpy.ops.wm.open_mainfile(filepath={str(blend)!r})
        scene = bpy.context.scene
        s = scene.synergy
        RESULT["reloaded"] = {{
            "recording": store.meta(scene, "recording")["channels"][:2],
            "W": store.array(scene, "synergies", "W").tolist(),
            "results": store.meta(scene, "results")["stages"],
            "r2_rows": len(s.r2), "channels": len(s.channels), "armature": s.armature.name,
            "curves": bpy.data.objects["Synergies"].animation_data.action.name,
            "actions": sorted(a.name for a in bpy.data.actions),
        }}
        RESULT["ops"] = ops
        """


OPERATORS = (
    "import_emg",
    "import_motion",
    "extract",
    "build_character",
    "solve",
    "apply_result",
    "show_activation",
    "export_results",
    "export_config",
)
EXPORTED = {
    "model.xml",
    "results.json",
    "scene.toml",
    "activations_coefficients.csv",
    "activations_coefficients.sto",
}


def _check_session(result) -> None:
    """Every operator of the session finished; the mappings, synergies, solve and keys are right."""
    for name in OPERATORS:
        assert result["ops"][name] == ["FINISHED"], (name, result["ops"][name])
    g = result["guessed"]
    assert g["Delt_ant"] == "deltoid_anterior" and g["Delt_post"] == "deltoid_posterior"
    assert g["Biceps"] == "biceps" and g["Triceps"] == "triceps_long"
    assert result["dof_bones"] == {
        "shoulder_flexion_r": "RightArm",
        "elbow_flexion_r": "RightForeArm",
        "wrist_flexion_r": "RightHand",
        "pelvis_tx": "Hips",
    }
    syn = result["syn"]
    assert syn["n"] == 2 and syn["image"] and syn["curves"] == ['["c1"]', '["c2"]']
    assert syn["c2_keyed"] == pytest.approx(syn["c2"], rel=1e-5, abs=1e-6)
    assert syn["W_biceps"] == pytest.approx(result["W_stored"][result["syn_muscles"].index("biceps")])
    assert result["table"] == ["biceps", "deltoid_anterior", "deltoid_posterior", "triceps_long"]
    assert result["stages"] == ["raw", "parameters", "coefficients"]
    assert result["r2_rows"] >= 2
    assert result["act_keyed"] == pytest.approx(result["act_sim"], abs=1e-4)
    assert result["hidden"] == [False, "DATA"] and result["shown"] == [True, "OBJECT"]
    assert EXPORTED <= set(result["exported"])
    original, keyed = result["imported_action"]
    assert keyed != original and keyed.endswith("coefficients")


def _check_mistakes(e: dict) -> None:
    """Each mistake is one sentence naming what is wrong."""
    for key, text in e.items():
        assert isinstance(text, str), f"{key} did not fail: {text}"
        line = text.strip().splitlines()
        assert len(line) == 1 and "Traceback" not in text and len(text) < 400, text
    assert "nothing.c3d" in e["missing_emg"] and "no such file" in e["missing_emg"]
    assert "notes.xyz" in e["wrong_ext_emg"] and ".xyz" in e["wrong_ext_emg"]
    assert "nothing.bvh" in e["missing_motion"]
    assert "'.xyz'" in e["wrong_ext_motion"] and ".bvh" in e["wrong_ext_motion"]
    assert ".toml" in e["config_ext"]
    assert "9" in e["extract_n"] and "4 muscles" in e["extract_n"]
    assert "9 synergies for 4 muscles" in e["solve_n"] and "Synergies panel" in e["solve_n"]
    assert "stage" in e["no_stage"]
    assert "biceps" in e["zero_force"] and "positive" in e["zero_force"]


@needs_arm_lifting
@pytest.mark.blender
@pytest.mark.slow
def test_new_user_session_end_to_end(tmp_path):
    if not C3D.exists():
        pytest.skip("samples/pyomeca_arm_lifting is missing")
    bvh = tmp_path / "lift.bvh"
    lifting_bvh(bvh)
    blend = tmp_path / "session.blend"
    bad = tmp_path / "notes.xyz"
    bad.write_text("not EMG\n")
    script = _recording_and_synergies(bvh) + _solve_and_results(tmp_path / "export")
    script += _mistakes(tmp_path, bad, blend) + _reload(blend)
    result = run_blender(script, tmp_path, timeout=400)
    _check_session(result)
    _check_mistakes(result["errors"])
    assert result["unchanged"] and result["snapshot_sees_a_channel"]
    r = result["reloaded"]
    assert r["recording"] == ["Delt_ant", "Infra"] and r["W"] == result["W_stored"]
    assert r["results"][-1] == "coefficients" and r["r2_rows"] == result["r2_rows"] and r["channels"] > 4
    assert r["armature"] == "lift" and r["curves"] == "Synergies coefficients"
    original, keyed = result["imported_action"]
    assert f"{original}" in r["actions"] and keyed in r["actions"]
