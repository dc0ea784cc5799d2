"""Our angles against other labs' own outputs stored in their files (figures in docs/motion.md)."""

import warnings

import numpy as np
import pytest
from conftest import SHARED_DATA

from synergy_addon.errors import InputError, SynergyWarning

PIG = SHARED_DATA / "btk_pig_motion" / "PiG_Motion3_FF.c3d"
needs_pig = pytest.mark.skipif(not PIG.is_file(), reason="../shared/data/btk_pig_motion is not here")


def _offset_rms(ours_deg: np.ndarray, ref_deg: np.ndarray) -> tuple[float, float]:
    ok = np.isfinite(ours_deg) & np.isfinite(ref_deg)
    d = ours_deg[ok] - ref_deg[ok]
    return float(d.mean()), float(np.sqrt(np.mean((d - d.mean()) ** 2)))


@pytest.fixture(scope="module")
def pig_fit():
    from synergy_addon.io import read_c3d
    from synergy_addon.mocap.reader import read_motion_any

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        traj, report = read_motion_any(PIG, allow_missing=True)
    return traj, report, read_c3d(PIG).markers


@needs_pig
def test_a_lower_body_file_refuses_to_fill_the_arm_with_zeros():
    from synergy_addon.mocap.reader import read_motion_any

    with pytest.raises(
        InputError, match=r"PiG_Motion3_FF.c3d: .*shoulder_flexion_r, elbow_flexion_r, wrist_flexion_r"
    ):
        read_motion_any(PIG)


@needs_pig
def test_plug_in_gait_knee_and_ankle_against_vicon(pig_fit):
    traj, report, markers = pig_fit
    summary = report.fit_summary
    assert summary.marker_set == "plug_in_gait_lower_body" and summary.marker_rms_mm <= 15.0
    for side in "LR":
        for joint, dof in (("Knee", "knee_angle"), ("Ankle", "ankle_angle")):
            ref = (
                markers.positions[:, markers.labels.index(f"{side}{joint}AnglesV"), 0] * 1000.0
            )  # stored as mm
            offset, rms = _offset_rms(np.degrees(traj.coordinate(f"{dof}_{side.lower()}")), ref)
            assert rms < 5.0, (side, joint, offset, rms)
            # negative control: against the other joint's angle the same check fails
            other = "Hip" if joint == "Knee" else "Knee"
            wrong = markers.positions[:, markers.labels.index(f"{side}{other}AnglesV"), 0] * 1000.0
            assert _offset_rms(np.degrees(traj.coordinate(f"{dof}_{side.lower()}")), wrong)[1] > 5.0


@needs_pig
def test_hip_on_its_limit_is_reported_not_silent(pig_fit):
    _, report, _ = pig_fit
    flagged = {d for d, frac, side in report.fit_summary.limit_warnings if side == "lower"}
    assert {"hip_flexion_r", "hip_flexion_l"} <= flagged
    assert "sits on its lower limit" in report.fit_summary.text()


ARM26 = SHARED_DATA / "opensim_arm26"


@pytest.mark.skipif(not ARM26.is_dir(), reason="../shared/data/opensim_arm26 is not here")
def test_arm26_against_opensim_inverse_kinematics():
    from synergy_addon.io.opensim import read_mot
    from synergy_addon.mocap.reader import read_motion_any

    arm = ("shoulder_flexion_r", "elbow_flexion_r")  # the two coordinates of Arm26
    traj, _ = read_motion_any(ARM26 / "arm26_elbow_flex.trc", marker_set="opensim_arm26", required_dofs=arm)
    ref = read_mot(ARM26 / "arm26_InverseKinematics.mot")
    for ours, theirs, bound in (
        ("shoulder_flexion_r", "r_shoulder_elev", 1.0),
        ("elbow_flexion_r", "r_elbow_flex", 2.0),
    ):
        a, b = np.degrees(traj.coordinate(ours)), np.degrees(ref.coordinate(theirs))
        n = min(a.size, b.size)
        offset, rms = _offset_rms(a[:n], b[:n])
        assert abs(offset) < 2.0 and rms < bound, (ours, offset, rms)  # measured +0.26/0.26, -0.63/0.70 deg
    # negative control: against OpenSim's elbow played backwards the same bound fails
    assert _offset_rms(a[:n], b[:n][::-1])[1] > 2.0
