"""The scene's solve config: every field the panels set exists in SolveConfig
and survives the TOML round trip; the muscle table's edits reach the solver."""

from __future__ import annotations

import textwrap

import pytest
from conftest import ARM_LIFTING_C3D, SAMPLES, needs_arm_lifting
from test_blender_support import run_blender

C3D = ARM_LIFTING_C3D
BVH = SAMPLES / "throwing" / "throwing.bvh"
THROWING = SAMPLES / "configs" / "throwing.toml"


# In the bpy script: what a config holds beside its dataclass fields (an
# attribute the operator set that TOML would drop), and the fields of two
# configs that differ, section by section.
COMPARE = """
import dataclasses
from synergy_control.synergy_addon.config import dump_config, loads_config

def stray_fields(config):
    stray = {}
    for f in dataclasses.fields(config):
        section = getattr(config, f.name)
        if dataclasses.is_dataclass(section):
            names = {g.name for g in dataclasses.fields(section)}
            extra = sorted(set(vars(section)) - names)
            if extra:
                stray[f.name] = extra
    return stray

def field_diff(config, back):
    diff = []
    for f in dataclasses.fields(config):
        a, b = getattr(config, f.name), getattr(back, f.name)
        if dataclasses.is_dataclass(a):
            for g in dataclasses.fields(a):
                if getattr(a, g.name) != getattr(b, g.name):
                    diff.append(f"{f.name}.{g.name}: {getattr(a, g.name)!r} != {getattr(b, g.name)!r}")
        elif f.compare and a != b:
            diff.append(f"{f.name}: {a!r} != {b!r}")
    return diff
"""


@needs_arm_lifting
@pytest.mark.blender
def test_config_from_panels_round_trips_field_by_field(tmp_path):
    result = run_blender(
        COMPARE
        + textwrap.dedent(f"""
        from synergy_control.operators import solve
        s = bpy.context.scene.synergy
        s.emg_path, s.motion_path = {str(C3D)!r}, {str(BVH)!r}
        for name, muscle, use in (("Delt_ant", "deltoid_anterior", True), ("Biceps", "biceps", True),
                                  ("Triceps", "triceps_long", True), ("Pec", "", True), ("Supra", "x", False)):
            c = s.channels.add()
            c.name, c.muscle, c.use = name, muscle, use
        for dof, bone, use in (("elbow_flexion_r", "ulna_r", True), ("shoulder_flexion_r", "humerus_r", True),
                               ("wrist_flexion_r", "hand_r", False)):
            d = s.dofs.add()
            d.name, d.bone, d.use = dof, bone, use
        for name, a, b in (("lift", 0.5, 2.5), ("hold", 3.0, 4.25)):
            w = s.windows.add()
            w.name, w.start_s, w.stop_s = name, a, b
        s.band_low_hz, s.band_high_hz, s.lowpass_hz, s.resample_hz = 20.0, 400.0, 5.0, 50.0
        s.n_synergies, s.vaf_threshold, s.restarts, s.seed = 2, 0.85, 3, 7
        s.height_m, s.mass_kg = 1.72, 68.5
        s.stage_raw, s.stage_parameters, s.stage_coefficients = False, True, True
        s.parameter_evaluations, s.coefficient_iterations = 33, 4
        s.hip_joint_centre = "DAVIS"
        config = solve.config_from_scene(bpy.context.scene)
        RESULT["stray"] = stray_fields(config)
        back = loads_config(dump_config(config), "/")
        RESULT["diff"] = field_diff(config, back)
        RESULT["equal"] = back == config
        # negative controls: a field lost in the round trip, an attribute set beside the fields
        back.solve.seed += 1
        RESULT["diff_broken"] = field_diff(config, back)
        config.solve.evaluations = 33
        RESULT["stray_broken"] = stray_fields(config)
        del config.solve.evaluations
        RESULT["values"] = {{
            "emg.file": str(config.emg.file), "emg.muscles": config.emg.muscles,
            "motion.file": str(config.motion.file), "motion.dofs": config.motion.dofs,
            "motion.hip_joint_centre": config.motion.hip_joint_centre,
            "trials.windows": [list(w) for w in config.trials.windows], "trials.names": config.trials.names,
            "processing": config.processing,
            "synergies": [config.synergies.n, config.synergies.threshold, config.synergies.restarts],
            "subject": [config.subject.height_m, config.subject.mass_kg],
            "solve": [config.solve.stages, config.solve.seed, config.solve.parameter_evaluations,
                      config.solve.coefficient_iterations],
        }}
        RESULT["has_filter_prop"] = "activation_filter" in s.bl_rna.properties
        """),
        tmp_path,
    )
    assert result["stray"] == {}
    assert result["diff"] == [] and result["equal"]
    # negative control: the same checks see a changed field and a stray attribute
    assert result["diff_broken"] == ["solve.seed: 7 != 8"]
    assert result["stray_broken"] == {"solve": ["evaluations"]}
    v = result["values"]
    assert v["emg.file"] == str(C3D) and v["motion.file"] == str(BVH)
    # "Pec" has no muscle and "Supra" is not ticked: neither is used
    assert v["emg.muscles"] == {"deltoid_anterior": "Delt_ant", "biceps": "Biceps", "triceps_long": "Triceps"}
    assert v["motion.dofs"] == {"elbow_flexion_r": "ulna_r", "shoulder_flexion_r": "humerus_r"}
    assert v["motion.hip_joint_centre"] == "davis"  # the Recording panel's Hip joint centre
    assert v["trials.windows"] == [[0.5, 2.5], [3.0, 4.25]] and v["trials.names"] == ["lift", "hold"]
    assert v["processing"] == {
        "band_low_hz": 20.0,
        "band_high_hz": 400.0,
        "lowpass_hz": 5.0,
        "target_rate_hz": 50.0,
    }
    assert v["synergies"] == [2, pytest.approx(0.85), 3]
    assert v["subject"] == [1.72, 68.5]
    assert v["solve"] == [["parameters", "coefficients"], 7, 33, 4]
    assert not result["has_filter_prop"]  # the Appendix C filter always runs; no dead switch


@pytest.mark.blender
def test_muscle_table_edits_reach_the_solver(tmp_path):
    if not THROWING.exists():
        pytest.skip("samples/configs/throwing.toml is not there yet")
    result = run_blender(
        f"""
        import numpy as np
        from synergy_control.operators import store
        scene = bpy.context.scene
        s = scene.synergy
        s.config_path = {str(THROWING)!r}
        s.height_m, s.mass_kg = 1.86, 72.0
        s.stage_raw, s.stage_parameters, s.stage_coefficients = True, False, False
        RESULT["first"] = list(bpy.ops.synergy.solve())
        meta = store.meta(scene, "results")
        RESULT["F0"] = meta["summary"]["parameters"]["biceps"]["initial"]["F_o"]
        q0 = store.array(scene, "results", "raw.q")
        table = {{m.name: m for m in s.muscles}}
        RESULT["table_F0"] = table["biceps"].max_isometric_force
        RESULT["slack0"] = table["biceps"].tendon_slack_length
        table["biceps"].max_isometric_force = 1500.0
        table["triceps_long"].optimal_fiber_length = 0.12
        RESULT["second"] = list(bpy.ops.synergy.solve())
        meta = store.meta(scene, "results")
        p = meta["summary"]["parameters"]
        RESULT["F1"] = p["biceps"]["initial"]["F_o"]
        RESULT["l1"] = p["triceps_long"]["initial"]["l_mr"]
        RESULT["F_other"] = p["deltoid_anterior"]["initial"]["F_o"]
        RESULT["overrides"] = meta["muscle_overrides"]
        RESULT["mjcf_biceps"] = [l for l in meta["mjcf"].splitlines() if 'name="biceps"' in l and "gainprm" in l][0]
        q1 = store.array(scene, "results", "raw.q")
        RESULT["dq_deg"] = float(np.rad2deg(np.max(np.abs(q1 - q0))))
        RESULT["table_after"] = [m.max_isometric_force for m in s.muscles if m.name == "biceps"][0]
        bpy.ops.synergy.export_config(filepath={str(tmp_path / "scene.toml")!r})
        """,
        tmp_path,
    )
    assert result["first"] == result["second"] == ["FINISHED"]
    assert result["F0"] == pytest.approx(624.3) and result["table_F0"] == pytest.approx(624.3)
    assert result["slack0"] == pytest.approx(0.2723)
    assert result["F1"] == pytest.approx(1500.0) and result["l1"] == pytest.approx(0.12)
    assert result["F_other"] == pytest.approx(1142.6)  # untouched rows keep the literature value
    assert result["overrides"] == {
        "biceps": {"max_isometric_force": 1500.0},
        "triceps_long": {"optimal_fiber_length": 0.12},
    }
    assert "1500" in result["mjcf_biceps"]
    assert result["dq_deg"] > 0.5  # a stronger biceps moves the arm differently
    assert result["table_after"] == pytest.approx(1500.0)
