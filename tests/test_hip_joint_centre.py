"""The hip joint centre rule of a solve's config: ``[motion] hip_joint_centre``.

It loads, refuses a misspelling naming the field and the nearest choice, survives the
TOML round trip, moves a Plug-in Gait recording's hip angles when switched between
Davis' regression and the template's centres, and is ignored (warned) for a table of angles.
In Blender the marker import reports the rule and the markers the IK trusts less, and a
chosen config file's rule is shown in the Recording panel.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest
from conftest import ARM_LIFTING_C3D, SHARED_DATA, needs_arm_lifting

from synergy_addon.config import HIP_JOINT_CENTRES, HipJointCentre, dump_config, loads_config
from synergy_addon.errors import ConfigError, SynergyWarning
from synergy_addon.mocap.pelvis import HIP_CENTRE_RULES as RULES

PIG = SHARED_DATA / "btk_pig_motion" / "PiG_Motion3_FF.c3d"
needs_pig = pytest.mark.skipif(not PIG.is_file(), reason=f"the Plug-in Gait recording is not at {PIG}")
# the first 0.6 s of the trial: enough frames to calibrate and to see the hip angles move
FRAMES = 60
HIPS = ("hip_flexion_l", "hip_flexion_r", "hip_adduction_l", "hip_adduction_r")


def test_the_config_key_loads_round_trips_and_defaults_to_the_marker_sets_rule(tmp_path):
    assert loads_config("").motion.hip_joint_centre == HipJointCentre.MARKER_SET
    # the choices are the marker reader's rules plus "as the marker set says"
    assert set(HIP_JOINT_CENTRES) == {"marker_set", *RULES}
    for rule in HIP_JOINT_CENTRES:
        config = loads_config(f'[motion]\nhip_joint_centre = "{rule}"\n', tmp_path)
        assert config.motion.hip_joint_centre is HipJointCentre(rule)
        text = dump_config(config)
        assert f'hip_joint_centre = "{rule}"' in text
        assert loads_config(text, tmp_path) == config


def test_a_misspelt_rule_is_refused_naming_the_field_and_the_nearest():
    with pytest.raises(ConfigError) as err:
        loads_config('[motion]\nhip_joint_centre = "davies"\n')
    message = str(err.value)
    assert "motion.hip_joint_centre" in message and "Did you mean 'davis'?" in message
    assert all(rule in message for rule in HIP_JOINT_CENTRES)
    # negative control: the same check on the right spelling raises nothing
    loads_config('[motion]\nhip_joint_centre = "davis"\n')


def _hip_angles(path, rule: str) -> np.ndarray:
    """The hip DoF (rad) the solve's motion reader gives for the marker file ``path`` under ``rule``."""
    from synergy_addon.character.skeleton import build_skeleton
    from synergy_addon.solve.inputs import read_pipeline_motion

    config = loads_config(
        f'[motion]\nfile = "{path.name}"\nallow_missing = true\nhip_joint_centre = "{rule}"\n', path.parent
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)  # the arm DoF this gait trial lacks
        traj = read_pipeline_motion(config, build_skeleton(height_m=1.8, mass_kg=75.0))
    return np.array([traj.coordinate(d) for d in HIPS])


def _moved_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.nanmax(np.abs(a - b))))


@needs_pig
def test_the_rule_moves_a_plug_in_gait_recordings_hip_angles(tmp_path):
    from synergy_addon.io import read_c3d
    from synergy_addon.io.c3d_write import write_c3d

    markers = read_c3d(PIG).markers
    short = replace(markers, positions=markers.positions[:FRAMES], events=[], notes=[])
    write_c3d(tmp_path / "pig.c3d", short)
    davis = _hip_angles(tmp_path / "pig.c3d", "davis")
    template = _hip_angles(tmp_path / "pig.c3d", "template")
    own = _hip_angles(tmp_path / "pig.c3d", "marker_set")
    assert _moved_deg(davis, template) > 2.0
    # negative control: two reads under the same rule (the Plug-in Gait set's own is davis) do not differ
    assert not _moved_deg(davis, own) > 2.0
    np.testing.assert_array_equal(davis, own)


def test_a_rule_for_a_table_of_angles_is_ignored_with_one_warning(tmp_path):
    from synergy_addon.character.skeleton import build_skeleton
    from synergy_addon.io.opensim import write_mot
    from synergy_addon.recording import JointTrajectory
    from synergy_addon.solve.inputs import read_pipeline_motion

    skeleton = build_skeleton()
    values = np.zeros((len(skeleton.dof_names), 5))
    write_mot(tmp_path / "q.mot", JointTrajectory(skeleton.dof_names, 100.0, values))
    reads = {}
    for rule in ("template", "marker_set"):
        config = loads_config(f'[motion]\nfile = "q.mot"\nhip_joint_centre = "{rule}"\n', tmp_path)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            reads[rule] = read_pipeline_motion(config, skeleton)
        said = [str(w.message) for w in caught if issubclass(w.category, SynergyWarning)]
        reads[rule + " warnings"] = [s for s in said if "hip_joint_centre" in s]
    (said,) = reads["template warnings"]
    assert "'template' is ignored" in said and "q.mot" in said
    # negative control: the marker set's own rule (the default) says nothing; both read the same angles
    assert reads["marker_set warnings"] == []
    np.testing.assert_array_equal(reads["template"].values, reads["marker_set"].values)


@needs_arm_lifting
@needs_pig
@pytest.mark.blender
def test_the_blender_marker_import_reports_the_rule_and_the_markers_trusted_less(tmp_path):
    from test_blender_support import run_blender

    config = tmp_path / "hips.toml"
    config.write_text('[motion]\nhip_joint_centre = "template"\n')
    r = run_blender(
        f"""
from synergy_control.operators.recording_motion import marker_fit_plan
from synergy_control.synergy_addon.io import read_markers
s = bpy.context.scene.synergy
RESULT["import"] = list(bpy.ops.synergy.import_markers(filepath={str(ARM_LIFTING_C3D)!r}))
arm, pig = read_markers({str(ARM_LIFTING_C3D)!r}), read_markers({str(PIG)!r})
RESULT["arm"] = marker_fit_plan(arm, s.height_m, s.mass_kg, "marker_set")
RESULT["arm_davis"] = marker_fit_plan(arm, s.height_m, s.mass_kg, "davis")
RESULT["pig"] = marker_fit_plan(pig, s.height_m, s.mass_kg, "marker_set")
from synergy_control.operators.recording_motion import _solve_hip_rule
from synergy_control.operators.solve import config_from_scene
RESULT["default"] = s.hip_joint_centre
s.config_path = {str(config)!r}
RESULT["kept"] = [s.hip_joint_centre, _solve_hip_rule(s), str(config_from_scene(bpy.context.scene).motion.hip_joint_centre)]
s.hip_joint_centre = "DAVIS"
RESULT["chosen"] = [_solve_hip_rule(s), str(config_from_scene(bpy.context.scene).motion.hip_joint_centre)]
""",
        tmp_path,
    )
    assert r["import"] == ["FINISHED"]
    # two lines of the report: the marker set and the rule, then the markers trusted less and why
    assert [level for level, _ in r["arm"]] == ["INFO", "INFO"], r["arm"]
    lines = [text for _, text in r["arm"]]
    assert "marker set 'pyomeca_upper_body', hip joint centre template (the default)" in lines[0]
    trusted_less = [t for t in lines if t.startswith("IK trusts less")]
    assert len(trusted_less) == 1 and "CLAV_SC" in trusted_less[0] and "welded to 'torso'" in trusted_less[0]
    # negative control: the Plug-in Gait lower body has no marker below full weight, and keeps its own rule
    assert [t for _, t in r["pig"] if t.startswith("IK trusts less")] == []
    assert "hip joint centre davis (the marker set's)" in r["pig"][0][1]
    # Davis asked for on a file without pelvis markers: a warning naming them
    warned = [t for level, t in r["arm_davis"] if level == "WARNING"]
    assert len(warned) == 1 and "LASI" in warned[0]
    # "As the config" (the default) keeps the chosen file's rule; a rule picked in the panel wins
    assert r["default"] == "AS_CONFIG" and r["kept"] == ["AS_CONFIG", "template", "template"], r["kept"]
    assert r["chosen"] == ["davis", "davis"]  # negative control: the panel's choice does change the solve's
