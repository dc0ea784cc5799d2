"""OpenSim .sto/.mot/.trc readers and writers on the Arm26 tutorial files."""

from __future__ import annotations

import numpy as np
import pytest

from synergy_addon.errors import InputError, SynergyWarning
from synergy_addon.io import read_emg
from synergy_addon.io.opensim import (
    is_rotational,
    read_mot,
    read_opensim_table,
    read_sto_recording,
    read_trc,
    write_mot,
    write_sto,
    write_trc,
)
from synergy_addon.recording import JointTrajectory, MarkerRecording, Recording

MUSCLES = ["TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA"]


def test_table_header(shared_data):
    names, time, values, header = read_opensim_table(
        shared_data / "opensim_arm26" / "arm26_InverseKinematics.mot"
    )
    assert names == ["r_shoulder_elev", "r_elbow_flex"]
    assert header["name"] == "Coordinates" and header["indegrees"] == "yes" and header["nrows"] == "121"
    assert "Angles are in degrees." in header["text"]
    assert time.shape == (121,) and values.shape == (121, 2)
    assert values[0, 1] == pytest.approx(-0.05440752)


def test_ik_mot_in_radians(shared_data):
    traj = read_mot(shared_data / "opensim_arm26" / "arm26_InverseKinematics.mot")
    assert traj.names == ["r_shoulder_elev", "r_elbow_flex"] and traj.rate_hz == 120.0
    elbow = traj.coordinate("r_elbow_flex")
    # the README: elbow 0 to 90 degrees, first frame -0.05 degrees
    assert elbow[0] == pytest.approx(np.deg2rad(-0.05440752), rel=1e-9)
    assert np.rad2deg(elbow.max()) == pytest.approx(90.0, abs=0.5)
    q = read_mot(shared_data / "opensim_arm26" / "arm26_Kinematics_q.sto")
    assert q.rate_hz == 1000.0 and q.start_time_s == pytest.approx(0.03) and q.values.shape == (2, 961)


def test_static_optimization_activations(shared_data):
    rec = read_sto_recording(shared_data / "opensim_arm26" / "arm26_StaticOptimization_activation.sto")
    assert rec.channels == MUSCLES and rec.rate_hz == 120.0 and rec.data.shape == (6, 121)
    assert rec.data[0, 0] == pytest.approx(0.00132037)
    assert rec.data.min() >= 0.0 and rec.data.max() <= 1.0
    assert not rec.notes
    assert (
        read_emg(shared_data / "opensim_arm26" / "arm26_StaticOptimization_activation.sto").channels
        == MUSCLES
    )


def test_controls_with_variable_step_are_resampled(shared_data):
    path = shared_data / "opensim_arm26" / "arm26_controls.sto"
    names, time, values, _ = read_opensim_table(path)
    with pytest.warns(SynergyWarning, match="time step varies"):
        rec = read_sto_recording(path)
    assert rec.channels[:6] == MUSCLES and rec.rate_hz == 500.0
    assert any("interpolated onto a uniform grid at 500 Hz" in n for n in rec.notes)
    assert rec.start_time_s == pytest.approx(time[0])
    np.testing.assert_allclose(np.diff(rec.time_s), 1 / 500.0)
    # linear interpolation: at the original sample times that fall on the grid the values are the file's
    k = int(np.argmin(np.abs(time - 0.05)))
    assert time[k] == pytest.approx(0.05)
    j = int(round((0.05 - rec.start_time_s) * 500.0))
    np.testing.assert_allclose(rec.data[:, j], values[k], rtol=1e-9)
    with pytest.warns(SynergyWarning, match="at 1000 Hz"):
        assert read_sto_recording(path, rate_hz=1000.0).rate_hz == 1000.0


def test_trc_markers_in_metres(shared_data):
    m = read_trc(shared_data / "opensim_arm26" / "arm26_elbow_flex.trc")
    assert m.labels == ["r_acromion", "r_humerus_epicondyle", "r_radius_styloid"]
    assert m.rate_hz == 120.0 and m.positions.shape == (121, 3, 3)
    np.testing.assert_allclose(m.positions[0, 0], [-0.01305452443, 0.83950547557, 0.1695054756])


def test_rotational_rule():
    assert is_rotational("r_elbow_flex") and is_rotational("pelvis_tilt") and is_rotational("hip_rotation_r")
    for name in (
        "pelvis_tx",
        "pelvis_ty",
        "pelvis_tz",
        "tx",
        "knee_translation1",
        "ground_force_vx",
        "ground_torque_x",
    ):
        assert not is_rotational(name), name


def test_mot_round_trip_translation_stays_metres(tmp_path):
    t = np.arange(30) / 100.0
    values = np.vstack([0.5 * np.sin(t), 0.95 + 0.01 * t, 1.2 * t])
    traj = JointTrajectory(["r_elbow_flex", "pelvis_ty", "r_shoulder_elev"], 100.0, values, start_time_s=0.1)
    write_mot(tmp_path / "q.mot", traj)
    names, _, raw, header = read_opensim_table(tmp_path / "q.mot")
    assert header["indegrees"] == "yes"
    np.testing.assert_allclose(raw[:, 0], np.rad2deg(values[0]), rtol=1e-9)
    np.testing.assert_allclose(raw[:, 1], values[1], rtol=1e-9)  # metres, never degrees
    back = read_mot(tmp_path / "q.mot")
    assert back.names == traj.names and back.rate_hz == 100.0 and back.start_time_s == pytest.approx(0.1)
    np.testing.assert_allclose(back.values, values, rtol=1e-9, atol=1e-12)
    write_mot(tmp_path / "r.mot", traj, in_degrees=False)
    np.testing.assert_allclose(read_mot(tmp_path / "r.mot").values, values, rtol=1e-9, atol=1e-12)


def test_sto_and_trc_round_trip(tmp_path):
    rng = np.random.default_rng(11)
    rec = Recording(MUSCLES, 200.0, rng.uniform(0, 1, size=(6, 80)), start_time_s=0.5)
    write_sto(tmp_path / "a.sto", rec)
    back = read_sto_recording(tmp_path / "a.sto")
    assert back.channels == MUSCLES and back.rate_hz == 200.0
    np.testing.assert_allclose(back.data, rec.data, rtol=1e-9)
    pos = rng.normal(size=(20, 2, 3))
    pos[3:6, 1] = np.nan
    markers = MarkerRecording(["RSHO", "RWRA"], 60.0, pos)
    write_trc(tmp_path / "m.trc", markers)
    m = read_trc(tmp_path / "m.trc")
    assert m.labels == ["RSHO", "RWRA"] and m.rate_hz == 60.0
    np.testing.assert_allclose(m.positions, pos, rtol=1e-9, atol=1e-12)


def test_opensim4_comma_header(tmp_path):
    p = tmp_path / "v4.sto"
    p.write_text(
        "version=1\nOpenSimVersion=4.1\nDataType=double\ninDegrees=no\ndelimiter=,\nendheader\n"
        "time,BIClong,BRA\n0.0,0.1,0.2\n0.01,0.3,0.4\n0.02,0.5,0.6\n"
    )
    rec = read_sto_recording(p)
    assert rec.channels == ["BIClong", "BRA"] and rec.rate_hz == 100.0
    np.testing.assert_allclose(rec.data, [[0.1, 0.3, 0.5], [0.2, 0.4, 0.6]])


def test_fewer_rows_than_header_says(tmp_path):
    p = tmp_path / "cut.sto"
    p.write_text(
        "a\nversion=1\nnRows=10\nnColumns=2\ninDegrees=no\nendheader\ntime\tBRA\n0\t0.1\n0.1\t0.2\n0.2\t0.3\n"
    )
    with pytest.warns(SynergyWarning, match="nRows=10 but the file holds 3 complete rows"):
        rec = read_sto_recording(p)
    assert rec.n_samples == 3 and "cut short" in rec.notes[0]
    p.write_text(p.read_text().replace("nRows=10", "nRows=3").replace("nColumns=2", "nColumns=4"))
    with pytest.raises(InputError, match="nColumns=4 but the table has 2 columns"):
        read_opensim_table(p)


def test_bad_opensim_files(tmp_path):
    p = tmp_path / "x.mot"
    p.write_text("time\tq\n0\t1\n")
    with pytest.raises(InputError, match="no 'endheader'") as err:
        read_mot(p)
    assert "x.mot" in str(err.value)
    p.write_text("endheader\ntime\tq\n0\t1\n0.1\tabc\n")
    with pytest.raises(InputError, match="channel 'q', field 'line 4': 'abc' is not a number"):
        read_mot(p)
    p.write_text("endheader\ntime\tq\n0.1\t1\n0.1\t2\n")
    with pytest.raises(InputError, match="times must increase"):
        read_mot(p)
    p.write_text("endheader\nframe\tq\n0\t1\n")
    with pytest.raises(InputError, match="not 'time'"):
        read_mot(p)
    t = tmp_path / "x.trc"
    t.write_text("hello\n")
    with pytest.raises(InputError, match="not a .trc file"):
        read_trc(t)


def test_dispatch_markers_and_motion(shared_data, tmp_path):
    from synergy_addon.io import read_markers, read_motion

    folder = shared_data / "opensim_arm26"
    assert read_markers(folder / "arm26_elbow_flex.trc").labels[0] == "r_acromion"
    assert read_motion(folder / "arm26_InverseKinematics.mot").names == ["r_shoulder_elev", "r_elbow_flex"]
    assert len(read_markers(shared_data / "vicon_nexus_csv" / "abridged_data.csv").labels) == 4
    with pytest.warns(SynergyWarning):
        assert read_markers(shared_data / "c3d_org_sample01" / "Eb015si.c3d").positions.shape == (450, 26, 3)
    with pytest.raises(InputError, match="not '.trc2'"):
        p = tmp_path / "a.trc2"
        p.write_text("x")
        read_markers(p)


def test_comma_separated_trc(tmp_path):
    p = tmp_path / "c.trc"
    p.write_text(
        "PathFileType,4,(X/Y/Z),c.trc\nDataRate,CameraRate,NumFrames,NumMarkers,Units\n50,50,2,1,m\n"
        "Frame#,Time,HEAD,,\n,,X1,Y1,Z1\n\n1,0,0.1,0.2,0.3\n2,0.02,0.4,,0.6\n"
    )
    m = read_trc(p)
    assert m.labels == ["HEAD"] and m.rate_hz == 50.0
    np.testing.assert_allclose(m.positions[:, 0], [[0.1, 0.2, 0.3], [0.4, np.nan, 0.6]])


def test_table_cut_short_mid_row(tmp_path):
    p = tmp_path / "cut.mot"
    p.write_text(
        "q\nnRows=4\ninDegrees=yes\nendheader\ntime\tr_elbow_flex\tpelvis_tx\n0\t90\t1\n0.1\t45\t2\n0.2\t0"
    )
    with pytest.warns(SynergyWarning, match="holds 2 complete rows"):
        traj = read_mot(p)
    np.testing.assert_allclose(traj.values, [[np.pi / 2, np.pi / 4], [1.0, 2.0]])


# --- damaged tables: gaps, absurd values, late starts


@pytest.mark.parametrize("cell, shown", [("", "empty or NaN"), ("nan", "empty or NaN"), ("inf", "inf")])
def test_mot_cells_without_a_number_are_refused(tmp_path, cell, shown):
    p = tmp_path / "gap.mot"
    p.write_text(
        "Coordinates\nversion=1\nnRows=3\nnColumns=3\ninDegrees=yes\nendheader\n"
        f"time\telbow_flexion_r\tpelvis_tx\n0\t10\t0.1\n0.01\t{cell}\t0.1\n0.02\t12\t0.1\n"
    )
    with pytest.raises(InputError, match=f"channel 'elbow_flexion_r', field 'line 9': the cell is {shown}"):
        read_mot(p)
    with pytest.raises(InputError, match="has no gaps"):
        read_sto_recording(p)


def test_mot_absurd_values_and_flags_are_refused(tmp_path):
    head = "Coordinates\nversion=1\nnRows=2\nnColumns=3\ninDegrees={}\nendheader\ntime\telbow_flexion_r\tpelvis_tx\n"
    p = tmp_path / "big.mot"
    p.write_text(head.format("yes") + "0\t1e300\t0.1\n0.01\t12\t0.1\n")
    with pytest.raises(InputError, match="channel 'elbow_flexion_r'.*coordinate of 1e\\+300 degrees"):
        read_mot(p)
    p.write_text(head.format("yes") + "0\t10\t5000\n0.01\t12\t0.1\n")
    with pytest.raises(InputError, match="channel 'pelvis_tx'.*5000 m is outside -1000 to 1000 m"):
        read_mot(p)
    p.write_text(head.format("maybe") + "0\t10\t0.1\n0.01\t12\t0.1\n")
    with pytest.raises(InputError, match="inDegrees is 'maybe'; it must be yes or no"):
        read_mot(p)
    p.write_text(head.format("yes") + "0\t10\t0.1\n1e-300\t12\t0.1\n")
    with pytest.raises(InputError, match="must be from 0.01 to 100000 Hz"):
        read_mot(p)


def test_late_start_keeps_a_distinct_time_column(tmp_path):
    """A .mot starting at t = 1e9 s: the written times used to repeat (9 significant digits)."""
    from synergy_addon.io.plain_csv import write_csv

    t = 1e9 + np.arange(50) / 100.0
    p = tmp_path / "late.mot"
    lines = [f"{ti!r}\t{k}" for k, ti in enumerate(t)]
    p.write_text(
        "Coordinates\nnRows=50\nnColumns=2\ninDegrees=yes\nendheader\ntime\telbow_flexion_r\n"
        + "\n".join(lines)
        + "\n"
    )
    traj = read_mot(p)
    assert traj.start_time_s == 1e9 and traj.rate_hz == pytest.approx(100.0)
    write_mot(tmp_path / "out.mot", traj)
    write_csv(tmp_path / "out.csv", traj.names, traj.values, traj.rate_hz, traj.start_time_s)
    again = read_mot(tmp_path / "out.mot")
    csv_t = np.loadtxt(tmp_path / "out.csv", delimiter=",", skiprows=1)[:, 0]
    for times in (again.time_s, csv_t):
        assert np.all(np.diff(times) > 0) and np.allclose(times, t, rtol=0, atol=1e-6)
    # negative control: the nine digits the writers used keep 1e9 s at 100 Hz apart no more
    assert len(set(f"{ti:.9g}" for ti in t)) < len(t)


def test_trc_damaged_rate_and_values(tmp_path):
    from synergy_addon.io.opensim import read_trc

    m = MarkerRecording(["A"], 100.0, np.ones((3, 1, 3)))
    write_trc(tmp_path / "m.trc", m)
    text = (tmp_path / "m.trc").read_text()
    (tmp_path / "r.trc").write_text(text.replace("100\t100\t3", "0\t0\t3", 1))
    with pytest.raises(InputError, match="DataRate"):
        read_trc(tmp_path / "r.trc")
    (tmp_path / "v.trc").write_text(text.replace("\t1000\t1000\t1000", "\t1000\tinf\t1000", 1))
    with pytest.raises(InputError, match="channel 'A'.*marker position of inf m"):
        read_trc(tmp_path / "v.trc")
    assert read_trc(tmp_path / "m.trc").n_frames == 3  # negative control
