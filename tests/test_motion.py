"""BVH bone rotations to the model's DoF: round trips through the skeleton and hand-made poses."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from bvh_synth import CMU_NAMES, bvh_from_model
from conftest import ARM_LIFTING_C3D, SAMPLES, needs_arm_lifting

from synergy_addon.character.skeleton import build_skeleton
from synergy_addon.errors import InputError, SynergyWarning
from synergy_addon.io.bvh import read_bvh, write_bvh
from synergy_addon.mocap.motion import bvh_to_trajectory


@pytest.fixture(scope="module")
def skeleton():
    return build_skeleton()


def random_motion(skeleton, n=15, seed=3):
    rng = np.random.default_rng(seed)
    q = np.zeros((skeleton.n_dofs, n))
    for i, d in enumerate(skeleton.dofs):
        lo, hi = d.range_rad
        if d.type == "rotation":
            # keep the middle Cardan angle away from gimbal lock (+-90 deg)
            q[i] = rng.uniform(max(lo, -1.2) * 0.6, min(hi, 1.2) * 0.6, n)
    q[skeleton.dof_index("pelvis_tx")] = np.linspace(0.0, 1.0, n)
    q[skeleton.dof_index("pelvis_ty")] = 1.0
    return q


@pytest.mark.parametrize("t_pose", [False, True])
@pytest.mark.parametrize("order", ["ZXY", "XYZ", "YZX"])
def test_bvh_of_a_known_motion_gives_back_its_dof(tmp_path, skeleton, t_pose, order):
    q = random_motion(skeleton)
    path = tmp_path / "motion.bvh"
    write_bvh(path, bvh_from_model(skeleton, q, t_pose=t_pose, order=order))
    traj = bvh_to_trajectory(read_bvh(path), skeleton=skeleton)
    assert traj.names == skeleton.dof_names
    assert traj.rate_hz == pytest.approx(60.0, rel=1e-5)
    rot = [d.type == "rotation" for d in skeleton.dofs]
    # the file keeps 6 decimals of degrees and of centimetres
    assert np.degrees(np.abs(traj.values[rot] - q[rot])).max() < 1e-3
    assert np.abs(traj.values[np.logical_not(rot)] - q[np.logical_not(rot)]).max() < 1e-6


def _t_pose_file(tmp_path, skeleton, edits):
    """A CMU-named T-pose BVH (Y up, Z forward, X left) with some channels set, degrees."""
    bvh = bvh_from_model(skeleton, np.zeros((skeleton.n_dofs, 1)), t_pose=True)
    # the T-pose BVH with all-zero channels is the rest pose itself: arms horizontal
    bvh.motion[:] = 0.0
    for bone, channel, degrees in edits:
        j = bvh.joints[bvh.index(bone)]
        bvh.motion[0, j.first_channel + j.channels.index(channel)] = np.radians(degrees)
    path = tmp_path / "pose.bvh"
    write_bvh(path, bvh)
    return bvh_to_trajectory(read_bvh(path), skeleton=skeleton)


def test_t_pose_rest_reads_as_90_degrees_abduction(tmp_path, skeleton):
    traj = _t_pose_file(tmp_path, skeleton, [])
    deg = dict(zip(traj.names, np.degrees(traj.values[:, 0])))
    assert deg["shoulder_adduction_r"] == pytest.approx(-90.0, abs=1e-6)
    assert deg["shoulder_adduction_l"] == pytest.approx(-90.0, abs=1e-6)
    for name in (
        "shoulder_flexion_r",
        "shoulder_rotation_r",
        "elbow_flexion_r",
        "pro_sup_r",
        "wrist_flexion_r",
    ):
        assert deg[name] == pytest.approx(0.0, abs=1e-6)


def test_signs_by_hand_arm_forward_and_elbow_flexed(tmp_path, skeleton):
    # BVH world: Y up, Z forward, X left. The right arm of the T-pose points to -X (the right);
    # +90 deg about +Y swings it to +Z (forward) = 90 deg of shoulder flexion from the neutral.
    traj = _t_pose_file(tmp_path, skeleton, [("RightArm", "Yrotation", 90.0)])
    deg = dict(zip(traj.names, np.degrees(traj.values[:, 0])))
    assert deg["shoulder_flexion_r"] == pytest.approx(90.0, abs=1e-4)
    assert deg["shoulder_adduction_r"] == pytest.approx(0.0, abs=1e-4)
    # In the palms-forward T-pose the elbow axis is vertical: the forearm turned +90 deg about +Y
    # points forward, i.e. 90 deg of elbow flexion; the left forearm does the same with -90 deg.
    traj = _t_pose_file(
        tmp_path, skeleton, [("RightForeArm", "Yrotation", 90.0), ("LeftForeArm", "Yrotation", -90.0)]
    )
    deg = dict(zip(traj.names, np.degrees(traj.values[:, 0])))
    assert deg["elbow_flexion_r"] == pytest.approx(90.0, abs=1e-4)
    assert deg["elbow_flexion_l"] == pytest.approx(90.0, abs=1e-4)
    assert deg["pro_sup_r"] == pytest.approx(0.0, abs=1e-4)
    # the hand turned towards the palm (forward, +Z) about the vertical is wrist flexion
    traj = _t_pose_file(tmp_path, skeleton, [("RightHand", "Yrotation", 30.0)])
    deg = dict(zip(traj.names, np.degrees(traj.values[:, 0])))
    assert deg["wrist_flexion_r"] == pytest.approx(30.0, abs=1e-4)


def test_unmapped_dof_are_zero_and_reported(tmp_path, skeleton):
    names = {k: v for k, v in CMU_NAMES.items() if not k.endswith("_l") or k.startswith(("femur", "humerus"))}
    q = random_motion(skeleton, n=3)
    path = tmp_path / "partial.bvh"
    write_bvh(path, bvh_from_model(skeleton, q, names=names))
    with pytest.warns(SynergyWarning, match="no bone mapped for .*elbow_flexion_l"):
        traj = bvh_to_trajectory(read_bvh(path), skeleton=skeleton)
    assert np.all(traj.coordinate("elbow_flexion_l") == 0.0)
    np.testing.assert_allclose(
        traj.coordinate("elbow_flexion_r"), q[skeleton.dof_index("elbow_flexion_r")], atol=1e-6
    )


def test_explicit_mapping_with_a_wrong_bone_name(tmp_path, skeleton):
    path = tmp_path / "m.bvh"
    write_bvh(path, bvh_from_model(skeleton, random_motion(skeleton, n=2)))
    bvh = read_bvh(path)
    with pytest.raises(InputError, match="no bone named 'RightArmX'. Did you mean 'RightArm'"):
        bvh_to_trajectory(bvh, mapping={"pelvis": "Hips", "humerus_r": "RightArmX"}, skeleton=skeleton)


# --- the command line -------------------------------------------------------------------------
def _run_cli(args):
    from synergy_addon.cli import main

    return main(["motion", *[str(a) for a in args]])


def _read_mot(path):
    from synergy_addon.io.opensim import read_mot

    return read_mot(path)


def test_cli_bvh_to_mot_and_csv(tmp_path, skeleton, capsys):
    q = random_motion(skeleton, n=8)
    src = tmp_path / "take.bvh"
    write_bvh(src, bvh_from_model(skeleton, q))
    out = tmp_path / "out"
    assert _run_cli([src, "--out", out]) == 0
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["take.csv", "take.mot"]
    mot = _read_mot(out / "take.mot")
    assert mot.names == skeleton.dof_names
    np.testing.assert_allclose(mot.values, q, atol=1e-6)
    header = (out / "take.mot").read_text().splitlines()
    assert "inDegrees=yes" in header
    csv = np.loadtxt(out / "take.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(csv[:, 1:].T, q, atol=1e-6)  # SI units: radians


def test_cli_trc_with_the_arm26_template(tmp_path, shared_data, capsys):
    src = shared_data / "opensim_arm26" / "arm26_elbow_flex.trc"
    out = tmp_path / "arm"
    # three markers cannot observe the wrist, a muscle-driven DoF: refused, unless allowed
    assert _run_cli([src, "--markers", "opensim_arm26", "--out", out]) == 1
    err = capsys.readouterr().err
    assert "arm26_elbow_flex.trc" in err and "wrist_flexion_r" in err and "--allow-missing" in err
    assert not out.exists()
    assert _run_cli([src, "--markers", "opensim_arm26", "--allow-missing", "--out", out]) == 0
    captured = capsys.readouterr()
    assert "wrist_flexion_r" in captured.err and "left at 0" in captured.err  # the console warning
    printed = captured.out
    assert "r_radius_styloid" in printed and "marker RMS" in printed
    mot = _read_mot(out / "arm26_elbow_flex.mot")
    ref = _read_mot(shared_data / "opensim_arm26" / "arm26_InverseKinematics.mot")
    assert np.corrcoef(mot.coordinate("elbow_flexion_r"), ref.coordinate("r_elbow_flex"))[0, 1] > 0.99
    residuals = (out / "arm26_elbow_flex_residuals.csv").read_text().splitlines()
    assert residuals[0] == "marker,segment,rms_mm,max_mm,frames" and len(residuals) == 4
    import json

    calib = json.loads((out / "arm26_elbow_flex_calibration.json").read_text())
    assert calib["lab_frame"] == "y_up" and set(calib["marker_offsets_m"]) == {
        "r_acromion",
        "r_humerus_epicondyle",
        "r_radius_styloid",
    }


def test_cli_c3d_guesses_the_marker_set_and_calibrates_on_a_range(tmp_path, shared_data, capsys):
    src = shared_data / "pyomeca_arm_lifting" / "markers_analogs.c3d"
    out = tmp_path / "lift"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        assert _run_cli([src, "--static", "0:300", "--out", out]) == 0
    printed = capsys.readouterr().out
    assert "set 'pyomeca_upper_body'" in printed
    mot = _read_mot(out / "markers_analogs.mot")
    assert mot.n_frames == 580 and mot.rate_hz == pytest.approx(100.0)
    assert np.ptp(np.degrees(mot.coordinate("shoulder_flexion_r"))) > 60.0


def test_cli_bad_input_leaves_the_output_folder_alone(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.mot").write_text("previous result")
    bad = tmp_path / "bad.bvh"
    bad.write_text(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Qrotation Yrotation\n}\nMOTION\n"
    )
    assert _run_cli([bad, "--out", out]) == 1
    assert "unknown channel 'Qrotation' on joint 'Hips'" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep.mot"]
    assert (out / "keep.mot").read_text() == "previous result"
    assert _run_cli([tmp_path / "missing.c3d", "--out", out]) == 1
    other = tmp_path / "take.xyz"
    other.write_text("1 2 3\n")
    assert _run_cli([other, "--out", out]) == 1
    assert "motion files are .bvh, .c3d, .trc, .csv, .mot or .sto" in capsys.readouterr().err
    assert _run_cli([tmp_path / "lift.c3d", "--static", "9:3", "--out", out]) == 1


def test_cli_mot_keeps_the_model_dof(tmp_path, skeleton, capsys):
    from synergy_addon.io.opensim import write_mot
    from synergy_addon.recording import JointTrajectory

    q = random_motion(skeleton, n=6)
    names = ["elbow_flexion_r", "knee_angle_l", "r_elbow_flex"]
    src = tmp_path / "coords.mot"
    rows = [q[skeleton.dof_index("elbow_flexion_r")], q[skeleton.dof_index("knee_angle_l")], np.ones(6)]
    write_mot(src, JointTrajectory(names, 50.0, np.array(rows)))
    out = tmp_path / "o"
    assert _run_cli([src, "--out", out]) == 1  # shoulder and wrist flexion (muscle-driven) are not there
    err = capsys.readouterr().err
    assert (
        "shoulder_flexion_r, wrist_flexion_r" in err
        and "columns not in the model dropped: r_elbow_flex" in err
    )
    assert _run_cli([src, "--allow-missing", "--out", out]) == 0
    assert "left at 0" in capsys.readouterr().err
    mot = _read_mot(out / "coords.mot")
    assert mot.names == skeleton.dof_names
    np.testing.assert_allclose(
        mot.coordinate("knee_angle_l"), q[skeleton.dof_index("knee_angle_l")], atol=1e-8
    )
    assert np.all(mot.coordinate("hip_flexion_r") == 0.0)
    none = tmp_path / "none.mot"
    write_mot(none, JointTrajectory(["r_elbow_flex"], 50.0, np.ones((1, 6))))
    assert _run_cli([none, "--out", out]) == 1
    assert "no column is named after a model DoF" in capsys.readouterr().err


def test_generated_throwing_bvh_reads_back_to_its_mot(skeleton):
    # samples/throwing is made by samples/make_throwing_sample.py with its own BVH writer: the same
    # coordinates as a .mot and as a BVH of the skeleton (Z up, cm, 3 decimals)
    from conftest import SAMPLES

    from synergy_addon.io.opensim import read_mot

    folder = SAMPLES / "throwing"
    if not (folder / "throwing.bvh").is_file() or not (folder / "throwing.mot").is_file():
        pytest.skip("the generated throwing sample is not there (samples/make_throwing_sample.py)")
    bvh = read_bvh(folder / "throwing.bvh")
    ours = bvh_to_trajectory(bvh, skeleton=skeleton)
    ref = read_mot(folder / "throwing.mot")
    n = min(ours.n_frames, ref.n_frames)
    assert n > 1000
    for name in ref.names:
        diff = np.abs(ours.coordinate(name)[:n] - ref.coordinate(name)[:n])
        if skeleton.dof(name).type == "rotation":
            assert np.degrees(diff).max() < 0.02, name
        else:
            assert diff.max() < 1e-4, name


def test_read_motion_any_reads_every_kind_onto_the_model(tmp_path, skeleton, shared_data):
    from synergy_addon.io.plain_csv import write_csv
    from synergy_addon.mocap.motion import read_motion_any
    from synergy_addon.progress import CancelToken

    q = random_motion(skeleton, n=8)
    bvh = tmp_path / "take.bvh"
    write_bvh(bvh, bvh_from_model(skeleton, q))
    traj, report = read_motion_any(bvh, skeleton=skeleton)
    assert report.kind == "bvh" and report.ik is None and traj.names == skeleton.dof_names
    np.testing.assert_allclose(traj.values, q, atol=1e-6)
    # our own CSV (time first, SI units) reads back as coordinates
    csv = tmp_path / "take.csv"
    write_csv(csv, traj.names, traj.values, traj.rate_hz, traj.start_time_s)
    back, report = read_motion_any(csv, skeleton=skeleton)
    assert report.kind == "coordinates"
    np.testing.assert_allclose(back.values, q, atol=1e-6)
    assert back.rate_hz == pytest.approx(traj.rate_hz)
    # markers: the template's lab frame (y_up) and [model] table (a 2-DoF arm chain) are honoured
    trc = shared_data / "opensim_arm26" / "arm26_elbow_flex.trc"
    stages = []
    arm26 = ("shoulder_flexion_r", "elbow_flexion_r")  # the two DoF the template observes
    traj, report = read_motion_any(
        trc,
        marker_set="opensim_arm26",
        skeleton=skeleton,
        required_dofs=arm26,
        progress=lambda f, s: stages.append(s),
    )
    assert report.kind == "markers" and report.lab_frame == "y_up"
    assert report.calibration.rms_mm < 10.0 and "r_radius_styloid" in report.summary
    moving = [n for n in traj.names if np.ptp(traj.coordinate(n)) > 0]
    assert moving == ["shoulder_flexion_r", "elbow_flexion_r"]
    assert {"calibration", "inverse kinematics"} <= set(stages)
    # a frame range out of the trial and a cancelled fit are clear errors
    with pytest.raises(InputError, match="outside the"):
        read_motion_any(trc, marker_set="opensim_arm26", static="5:100000", required_dofs=arm26)
    token = CancelToken()
    token.cancel()
    from synergy_addon.errors import Cancelled

    with pytest.raises(Cancelled):
        read_motion_any(trc, marker_set="opensim_arm26", cancel=token, required_dofs=arm26)
    with pytest.raises(InputError, match="no bone named 'NoSuchBone'"):
        read_motion_any(bvh, skeleton=skeleton, mapping={"pelvis": "NoSuchBone"}, allow_missing=True)
    other = tmp_path / "take.xyz"
    other.write_text("1 2 3\n")
    with pytest.raises(InputError, match="motion files are"):
        read_motion_any(other)


def test_the_same_trc_gives_the_same_angles_through_motion_and_solve(tmp_path, shared_data):
    """One reader: the motion command and solve's read_pipeline_motion agree on a TRC."""
    from synergy_addon.character.skeleton import build_skeleton
    from synergy_addon.config import default_config
    from synergy_addon.pipeline import read_pipeline_motion

    trc = shared_data / "opensim_arm26" / "arm26_elbow_flex.trc"
    out = tmp_path / "m"
    assert _run_cli([trc, "--markers", "opensim_arm26", "--allow-missing", "--out", out]) == 0
    via_motion = _read_mot(out / "arm26_elbow_flex.mot")
    config = default_config()
    config.motion.file = trc
    config.motion.markers = "opensim_arm26"
    config.motion.allow_missing = True
    via_solve = read_pipeline_motion(config, build_skeleton(height_m=1.86))
    for dof in ("shoulder_flexion_r", "elbow_flexion_r"):
        # the .mot keeps 6 significant digits of degrees
        np.testing.assert_allclose(via_solve.coordinate(dof), via_motion.coordinate(dof), atol=1e-5)
    assert np.ptp(np.degrees(via_solve.coordinate("elbow_flexion_r"))) > 60.0
    # solve refuses the unobserved wrist unless [motion] allow_missing, as the command does
    config.motion.allow_missing = False
    with pytest.raises(InputError, match="wrist_flexion_r"):
        read_pipeline_motion(config, build_skeleton(height_m=1.86))


def test_units_rad_on_a_mot_marked_in_degrees_keeps_the_numbers(tmp_path):
    from synergy_addon.io.opensim import write_mot
    from synergy_addon.mocap.reader import read_motion_table
    from synergy_addon.recording import JointTrajectory

    src = tmp_path / "deg.mot"
    write_mot(src, JointTrajectory(["elbow_flexion_r"], 10.0, np.array([[0.1, 0.5, 1.0]])), in_degrees=True)
    as_file = read_motion_table(src)
    np.testing.assert_allclose(as_file.values[0], [0.1, 0.5, 1.0], atol=1e-6)
    # the file says degrees (5.73, 28.6, 57.3); the config says those numbers are radians
    overridden = read_motion_table(src, units="rad")
    np.testing.assert_allclose(overridden.values[0], np.degrees([0.1, 0.5, 1.0]), rtol=1e-5)
    assert not np.allclose(overridden.values, as_file.values)


# At 100 Hz a human joint turning faster than 1000 deg/s is not motion but a branch change, a
# wrap or a jump of the fit: the simulator's drives would have to follow it (the solve failed so).
MAX_JUMP_DEG_100HZ = 10.0


def _largest_jump_deg(values: np.ndarray, rotation_rows: list[int]) -> tuple[float, int]:
    """The largest frame-to-frame change of the rotation DoF (deg) and the row it is on."""
    jumps = np.nanmax(np.abs(np.diff(values[rotation_rows], axis=1)), axis=1)
    k = int(np.argmax(jumps))
    return float(np.degrees(jumps[k])), rotation_rows[k]


@needs_arm_lifting
def test_arm_lifting_ik_moves_every_dof_by_bounded_steps_at_100_hz():
    """The solve's own motion reading (subject size, marker set) gives DoF a drive can follow."""
    from dataclasses import replace

    from synergy_addon.config import load_config
    from synergy_addon.mocap.reader import read_configured_motion

    cfg = load_config(SAMPLES / "configs" / "arm_lifting.toml")
    skeleton = build_skeleton(cfg.subject.height_m, cfg.subject.mass_kg)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)  # the recording's marker gaps
        traj = read_configured_motion(replace(cfg.motion, file=ARM_LIFTING_C3D), skeleton, source=cfg.source)
    assert traj.rate_hz == pytest.approx(100.0) and traj.n_frames == 580
    rows = [traj.names.index(d.name) for d in skeleton.dofs if d.type == "rotation" and d.name in traj.names]
    jump, row = _largest_jump_deg(traj.values, rows)
    assert jump <= MAX_JUMP_DEG_100HZ, (traj.names[row], jump)
    assert np.ptp(np.degrees(traj.coordinate("shoulder_flexion_r"))) > 60.0  # the arm does lift
    # negative control: one frame of the pelvis on its other Cardan branch (the same posture)
    broken = traj.values.copy()
    tilt, lst, rot = (traj.names.index(n) for n in ("pelvis_tilt", "pelvis_list", "pelvis_rotation"))
    f = traj.n_frames // 2
    broken[[tilt, lst, rot], f] = broken[tilt, f] + np.pi, np.pi - broken[lst, f], broken[rot, f] + np.pi
    assert _largest_jump_deg(broken, rows)[0] > MAX_JUMP_DEG_100HZ
