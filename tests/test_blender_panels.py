"""The panels follow Blender's habits, checked in one bpy session: every
operator has a poll() that says why it is greyed out, every property has a
tooltip, the defaults are the solver's, pickers instead of free text, live
updates of the activation display, trial windows from the recording's
events, the validation r^2 in the Results table, and failed or cancelled
operators that leave every datablock as it was (a hash before and after)."""

from __future__ import annotations

import pytest
from conftest import SAMPLES
from test_blender_support import SCENE_HASH, run_blender

THROWING_C3D = SAMPLES / "throwing" / "throwing.c3d"
THROWING = SAMPLES / "configs" / "throwing.toml"

SCRIPT = (
    SCENE_HASH
    + """
import inspect, time
import numpy as np
from synergy_control.operators import activation, character, jobs, safety, solve, store
from synergy_control.synergy_addon.config import SolverConfig, SubjectConfig, SynergiesConfig
from synergy_control.synergy_addon.errors import InputError
from synergy_control.synergy_addon.character.muscles import paper_arm_muscles
from synergy_control.synergy_addon.character.skeleton import build_skeleton
scene = bpy.context.scene
s = scene.synergy
wm = bpy.context.window_manager

# -- poll() with a reason on every operator
ops = [c for c in addon.operators.CLASSES if issubclass(c, bpy.types.Operator)]
# a poll of its own or one inherited from a mixin (operators.safety.IdleOperator), not Operator's
RESULT["no_poll"] = [c.__name__ for c in ops
                     if not any("poll" in k.__dict__ for k in c.__mro__ if k is not bpy.types.Operator)]
greyed = {}
for name in ("extract", "apply_result", "show_activation", "export_results", "export_config", "solve",
             "cancel_job", "window_remove", "windows_from_events"):
    try:
        getattr(bpy.ops.synergy, name)()
        greyed[name] = None
    except RuntimeError as exc:
        greyed[name] = str(exc).split("poll()", 1)[-1].strip()
RESULT["greyed"] = greyed

# -- a tooltip on every property (and the checker catches one without)
def undescribed(cls):
    return [p.identifier for p in cls.bl_rna.properties
            if p.identifier not in ("rna_type", "name") and not p.description]
pgs = [c for c in addon.operators.CLASSES if issubclass(c, bpy.types.PropertyGroup)]
RESULT["undescribed"] = {c.__name__: undescribed(c) for c in pgs if undescribed(c)}
class SYNERGY_PG_probe(bpy.types.PropertyGroup):
    bare: bpy.props.FloatProperty()
bpy.utils.register_class(SYNERGY_PG_probe)
RESULT["probe_caught"] = undescribed(SYNERGY_PG_probe)

# -- the defaults are the solver's single definition
props = addon.operators.properties.SYNERGY_PG_settings.bl_rna.properties
RESULT["defaults"] = {k: props[k].default for k in ("parameter_evaluations", "coefficient_iterations",
                                                     "n_synergies", "restarts", "seed", "height_m", "mass_kg")}
RESULT["config"] = {"parameter_evaluations": SolverConfig().parameter_evaluations,
                    "coefficient_iterations": SolverConfig().coefficient_iterations,
                    "n_synergies": SynergiesConfig().n, "restarts": SynergiesConfig().restarts,
                    "seed": SolverConfig().seed, "height_m": SubjectConfig().height_m,
                    "mass_kg": SubjectConfig().mass_kg}
RESULT["closed"] = sorted(c.__name__ for c in addon.panels.CLASSES
                          if "DEFAULT_CLOSED" in getattr(c, "bl_options", set()))
RESULT["enums"] = {k: props[k].type for k in ("result_stage", "replay_window", "colormap", "bake_rate",
                                              "event_start")}

# -- refusals of the core reach the panel; a failed solve changes nothing
s.emg_path = "/nowhere/emg.c3d"
h0 = scene_hash()
try:
    bpy.ops.synergy.solve()
    RESULT["solve_missing"] = "finished"
except RuntimeError as exc:
    RESULT["solve_missing"] = str(exc)
RESULT["panel_message"] = wm.synergy_job.message
RESULT["unchanged_failed_solve"] = scene_hash() == h0
s.emg_path = ""

# -- windows from the recording's events, the replayed throw
RESULT["import"] = list(bpy.ops.synergy.import_emg(filepath=@C3D@))
RESULT["muscle_names"] = [m.name for m in s.muscle_names]
RESULT["event_labels"] = [s.event_start, s.event_end]
RESULT["from_events"] = list(bpy.ops.synergy.windows_from_events())
RESULT["windows"] = [[w.name, round(w.start_s, 4), round(w.stop_s, 4)] for w in s.windows]
s.replay_window = "3"
RESULT["replay"] = solve.config_from_scene(scene).trials.replay
from synergy_control.operators import recording
# no release follows the last throw's end: 17 windows, not 18
RESULT["n_end_to_release"] = len(recording.windows_from_events(
    store.meta(scene, "recording")["events"], "Throw End", "Ball Release"))
s.event_start = "Throw Start"
s.event_end = "Throw Start"
bpy.ops.synergy.windows_from_events()
RESULT["n_start_to_start"] = len(s.windows)

# -- live updates of the activation display (no operator called)
sk = build_skeleton(1.8, 75.0)
arm = character.build_armature(sk)
body = character.build_body_mesh(arm, sk)
ms = paper_arm_muscles().muscles
activation.setup(body, character.muscle_regions(body, arm, sk, ms), "HEAT")
s.armature, s.body_mesh = arm, body
ramp = [n for n in body.modifiers[activation.MODIFIER].node_group.nodes if n.bl_idname == "ShaderNodeValToRGB"][0]
RESULT["ramp_before"] = len(ramp.color_ramp.elements)
s.colormap = "GREY_RED"
RESULT["ramp_after"] = [len(ramp.color_ramp.elements), list(ramp.color_ramp.elements[0].color)]
s.show_activation = False
RESULT["hidden"] = [body.modifiers[activation.MODIFIER].show_render, body.material_slots[0].link]
s.show_activation = True
RESULT["shown"] = [body.modifiers[activation.MODIFIER].show_render, body.material_slots[0].link]

# -- results: stage dropdown, validation median in the table
t = np.linspace(0.0, 1.0, 11)
summary = {"dofs": ["elbow_flexion_r"], "synergies": {"muscles": [m.name for m in ms]},
           "r2": {"raw": {"elbow_flexion_r": 0.5}, "coefficients": {"elbow_flexion_r": 0.9}},
           "r2_validation": {"coefficients": {"elbow_flexion_r": [0.7, 0.95, 0.8]}}}
payload = {"summary": summary, "config_toml": "", "mjcf": "",
           "stages": {st: {"time_s": t, "q": np.zeros((1, 11)), "activations": np.zeros((6, 11)),
                            "coefficients": np.zeros((2, 11))} for st in ("raw", "coefficients")},
           "motion": {"names": ["elbow_flexion_r"], "rate_hz": 10.0, "time_s": t, "values": np.zeros((1, 11))},
           "target_time_s": t, "target": np.zeros((1, 11)), "replay_window_s": [0.0, 1.0]}
solve.store_results(scene, payload)
solve.fill_tables(scene, summary)
from synergy_control.operators import properties
RESULT["stage_items"] = [i[0] for i in properties._stage_items(s, bpy.context)]
RESULT["stage_shown"] = s.result_stage
RESULT["rows"] = [[r.stage, round(r.r2, 4), round(r.validation_median, 4), r.n_validation] for r in s.r2]

# -- a failed apply (an error after the character was built) and a cancelled solve change nothing
s.armature, s.body_mesh = None, None
h2 = scene_hash()
real = character.key_joint_angles
def broken(*args, **kwargs):
    raise InputError("the keying failed on purpose")
character.key_joint_angles = broken
try:
    bpy.ops.synergy.apply_result()
    RESULT["apply_broken"] = "finished"
except RuntimeError as exc:
    RESULT["apply_broken"] = str(exc)
character.key_joint_angles = real
RESULT["unchanged_failed_apply"] = scene_hash() == h2
# the negative control: the same hash sees what a successful Build Character adds
bpy.ops.synergy.build_character()
RESULT["hash_sees_change"] = scene_hash() != h2
store.remove(scene, "results")
s.config_path = @CFG@
h3 = scene_hash()
real_solve = solve.solve
def cancelled(config, progress, cancel, *args):
    cancel.cancel()
    return real_solve(config, progress, cancel, *args)
solve.solve = cancelled
try:
    RESULT["cancel"] = list(bpy.ops.synergy.solve())
except RuntimeError as exc:
    RESULT["cancel"] = str(exc)
solve.solve = real_solve
RESULT["unchanged_cancelled"] = scene_hash() == h3
# saved scenes keep their file paths relative to the .blend
import os
s.emg_path = @C3D@
os.makedirs(@OUT@ + "/sub", exist_ok=True)
bpy.ops.wm.save_as_mainfile(filepath=@OUT@ + "/sub/scene.blend")
bpy.ops.wm.open_mainfile(filepath=@OUT@ + "/sub/scene.blend")
s = bpy.context.scene.synergy
RESULT["saved_paths"] = [s.emg_path, s.config_path, os.path.isfile(bpy.path.abspath(s.emg_path))]
"""
)


@pytest.mark.blender
def test_panels_follow_blender_habits(tmp_path):
    if not THROWING_C3D.exists():
        pytest.skip("samples/throwing is not there")
    script = SCRIPT.replace("@C3D@", repr(str(THROWING_C3D))).replace("@CFG@", repr(str(THROWING)))
    script = script.replace("@OUT@", repr(str(tmp_path)))
    r = run_blender(script, tmp_path)
    assert r["no_poll"] == []
    g = r["greyed"]
    assert all(g[k] for k in g), g  # every one refused with a reason
    assert "import one first" in g["extract"] and "run the solve first" in g["apply_result"]
    assert "nothing is running" in g["cancel_job"] and "no events" in g["windows_from_events"]
    assert r["undescribed"] == {}
    assert r["probe_caught"] == ["bare"]
    assert r["defaults"] == pytest.approx(r["config"])
    assert {
        "SYNERGY_PT_processing",
        "SYNERGY_PT_solver_settings",
        "SYNERGY_PT_muscles",
        "SYNERGY_PT_export",
    } <= set(r["closed"])
    assert set(r["enums"].values()) == {"ENUM"}
    assert r["panel_message"] and r["panel_message"] in r["solve_missing"]
    assert r["unchanged_failed_solve"]
    assert r["import"] == ["FINISHED"] and "biceps" in r["muscle_names"]
    assert r["event_labels"] == ["Throw Start", "Throw End"]
    assert r["from_events"] == ["FINISHED"]
    windows = r["windows"]
    assert len(windows) == 18 and windows[0] == ["throw 01 (2 m)", 0.4, 2.0] and windows[-1][2] == 29.2
    assert r["replay"] == 3
    assert r["n_end_to_release"] == 17 and r["n_start_to_start"] == 17
    assert r["ramp_before"] == 3 and r["ramp_after"][0] == 2
    assert r["ramp_after"][1] == pytest.approx([0.6, 0.6, 0.6, 1.0])
    assert r["hidden"] == [False, "DATA"] and r["shown"] == [True, "OBJECT"]
    assert r["stage_items"] == ["coefficients", "raw"] and r["stage_shown"] == "coefficients"
    assert ["coefficients", 0.9, 0.8, 3] in r["rows"] and [
        "raw",
        0.5,
        pytest.approx(float("nan"), nan_ok=True),
        0,
    ] in r["rows"]
    assert "on purpose" in r["apply_broken"] and r["unchanged_failed_apply"]
    assert r["hash_sees_change"]
    assert "cancelled" in str(r["cancel"]).lower() and r["unchanged_cancelled"]
    emg, cfg, found = r["saved_paths"]
    assert emg.startswith("//") and cfg.startswith("//") and found
