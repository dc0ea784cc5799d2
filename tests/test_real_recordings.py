"""Our angles against other labs' own outputs stored in their files (figures in docs/motion.md)."""

import warnings

import numpy as np
import pytest
from conftest import SHARED_DATA

from synergy_addon.errors import InputError, SynergyWarning

PIG = SHARED_DATA / "btk_pig_motion" / "PiG_Motion3_FF.c3d"
# real recordings, read in place: these tests compare with other labs' own outputs, which no
# generated file has; the code they cover is also checked on generated markers (tests/test_ik.py)
needs_pig = pytest.mark.skipif(
    not PIG.is_file(), reason=f"real recording not found: {PIG} (set SYNERGY_SHARED_DATA)"
)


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


def _vicon(markers, label):
    """A Vicon model output stored as a point (degrees stored as mm)."""
    return markers.positions[:, markers.labels.index(label)] * 1000.0


@needs_pig
def test_plug_in_gait_hip_knee_and_ankle_against_vicon(pig_fit):
    traj, report, markers = pig_fit
    summary = report.fit_summary
    assert summary.marker_set == "plug_in_gait_lower_body" and summary.marker_rms_mm <= 15.0
    assert not summary.limit_warnings
    for side in "LR":
        for joint, dof in (("Hip", "hip_flexion"), ("Knee", "knee_angle"), ("Ankle", "ankle_angle")):
            ours = np.degrees(traj.coordinate(f"{dof}_{side.lower()}"))
            offset, rms = _offset_rms(ours, _vicon(markers, f"{side}{joint}AnglesV")[:, 0])
            # measured: hip -0.5/-0.9 deg offset, 0.5/0.8 RMS; knee +2.1/-0.3, 2.5/2.5; ankle +9.4/+4.5, 3.2/2.5
            assert rms < 5.0 and abs(offset) < 12.0, (side, joint, offset, rms)
            # negative control: against the other joint's angle the same check fails
            other = "Knee" if joint != "Knee" else "Hip"
            assert _offset_rms(ours, _vicon(markers, f"{side}{other}AnglesV")[:, 0])[1] > 5.0


@needs_pig
def test_template_hip_centres_miss_vicon_and_the_limit_is_reported():
    # negative control of the hip check: the template's pelvis (hip centres 13 cm behind the ASIS
    # instead of Davis' 5 cm) tilts the fitted pelvis, parks the hip on its -30 deg limit and says so
    from dataclasses import replace

    from synergy_addon.io import read_c3d
    from synergy_addon.mocap.markers import load_marker_set
    from synergy_addon.mocap.reader import read_motion_any

    ms = load_marker_set("plug_in_gait_lower_body")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        traj, report = read_motion_any(PIG, marker_set=replace(ms, model={}), allow_missing=True)
    markers = read_c3d(PIG).markers
    flagged = {d for d, frac, side in report.fit_summary.limit_warnings if side == "lower"}
    assert {"hip_flexion_r", "hip_flexion_l"} <= flagged
    assert "sits on its lower limit" in report.fit_summary.text()
    for side in "LR":
        ours = np.degrees(traj.coordinate(f"hip_flexion_{side.lower()}"))
        offset, rms = _offset_rms(ours, _vicon(markers, f"{side}HipAnglesV")[:, 0])
        assert rms > 5.0
        assert not (rms < 5.0 and abs(offset) < 12.0)  # the whole check of the Davis test fails here


@needs_pig
def test_davis_hip_centres_are_on_vicons_femur_axes():
    # Vicon stores its femur frames (xFEO the knee centre, xFEP along the femur's long axis towards
    # the hip): the hip centre our regression places from the pelvis markers must lie on those axes
    from synergy_addon.io import read_c3d
    from synergy_addon.mocap.pelvis import davis_offsets, pelvis_frames

    markers = read_c3d(PIG).markers
    pt = {n: markers.positions[:, markers.labels.index(n)] for n in markers.labels}
    origin, rot = pelvis_frames(pt["LASI"], pt["RASI"], pt["LPSI"], pt["RPSI"])
    half = np.nanmean(np.linalg.norm(pt["LASI"] - pt["RASI"], axis=1)) / 2
    leg = np.mean([np.nanpercentile(np.linalg.norm(pt[s + "ASI"] - pt[s + "ANK"], axis=1), 95) for s in "LR"])
    for side, sign in (("L", 1.0), ("R", -1.0)):
        for hjc, bound in (
            (davis_offsets(half, leg) * [1.0, sign, 1.0], 0.003),
            (np.array([-0.13, 0.027 * sign, -0.07]), None),
        ):
            centre = origin + np.einsum("fij,j->fi", rot, hjc)
            knee, axis = pt[side + "FEO"], pt[side + "FEP"] - pt[side + "FEO"]
            axis /= np.linalg.norm(axis, axis=1, keepdims=True)
            d = centre - knee
            miss = np.linalg.norm(d - np.sum(d * axis, axis=1, keepdims=True) * axis, axis=1)
            if bound is not None:
                assert np.nanmax(miss) < bound, (side, np.nanmax(miss))
            else:  # negative control: the template's hip centre (13 cm behind the ASIS, 7 cm below)
                assert np.nanmedian(miss) > 0.02


ARM26 = SHARED_DATA / "opensim_arm26"


@pytest.mark.skipif(not ARM26.is_dir(), reason=f"real recording not found: {ARM26} (set SYNERGY_SHARED_DATA)")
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
