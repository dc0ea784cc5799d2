"""Calibration and inverse kinematics: synthetic checks with known answers, then real files."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from synergy_addon.character.skeleton import build_skeleton, segment_poses
from synergy_addon.errors import Cancelled, InputError, SynergyWarning
from synergy_addon.mocap.ik import calibrate, model_from_skeleton, solve_ik
from synergy_addon.mocap.kinematics import MarkerProblem
from synergy_addon.mocap.markers import MarkerDef, load_marker_set
from synergy_addon.progress import CancelToken
from synergy_addon.recording import MarkerRecording

# six medial markers added to Plug-in Gait make the 45-marker full-body set of the benchmark
MEDIAL = [
    ("RMKN", "femur_r", (0.0, 0.05, -0.45)),
    ("LMKN", "femur_l", (0.0, -0.05, -0.45)),
    ("RMMA", "tibia_r", (0.005, 0.035, -0.44)),
    ("LMMA", "tibia_l", (0.005, -0.035, -0.44)),
    ("RMEL", "humerus_r", (0.0, 0.035, -0.283)),
    ("LMEL", "humerus_l", (0.0, -0.035, -0.283)),
]


def full_body_set():
    ms = load_marker_set("plug_in_gait_full_body")
    ms.markers += [MarkerDef(n, s, np.array(o)) for n, s, o in MEDIAL]
    return ms


def smooth_motion(skeleton, n, rate=100.0, seed=0, amplitude=0.25):
    """A smooth whole-body movement inside the joint ranges (rad / m), (n_dofs, n); ``amplitude``
    is the fraction of each half range swept (capped at 0.5 rad, or 1 rad for a wider sweep)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    q = np.zeros((skeleton.n_dofs, n))
    for i, d in enumerate(skeleton.dofs):
        if d.type == "translation":
            continue
        lo, hi = d.range_rad
        centre = np.clip(0.0, lo + 0.2, hi - 0.2) if hi - lo < 2 * np.pi else 0.0
        amp = min(amplitude * (hi - lo) / 2, 0.5 if amplitude <= 0.25 else 1.0)
        q[i] = np.clip(
            centre + amp * np.sin(2 * np.pi * rng.uniform(0.2, 0.8) * t + rng.uniform(0, 6)), lo, hi
        )
    q[skeleton.dof_index("pelvis_tx")] = 0.8 * t
    q[skeleton.dof_index("pelvis_ty")] = 1.0 + 0.02 * np.sin(4 * t)
    q[skeleton.dof_index("pelvis_rotation")] += 2.5  # facing away from +X: the root guess must find it
    return q


def synthetic_markers(model, marker_set, q, noise_m=0.0, seed=1):
    x = MarkerProblem(model, marker_set).markers(q.T)[0]
    x = x + np.random.default_rng(seed).normal(0.0, noise_m, x.shape)
    return MarkerRecording(marker_set.names, 100.0, x, source="synthetic")


@pytest.fixture(scope="module")
def skeleton():
    return build_skeleton()


def test_forward_kinematics_matches_the_skeleton(skeleton):
    model = model_from_skeleton(skeleton)
    q = np.random.default_rng(2).uniform(-0.8, 0.8, (5, skeleton.n_dofs))
    rot, pos, _, _ = model.forward(q)
    for f in range(5):
        poses = segment_poses(skeleton, q[f])
        for b, name in enumerate(model.bodies):
            np.testing.assert_allclose(pos[f, b], poses[name][0], atol=1e-12)
            np.testing.assert_allclose(rot[f, b], poses[name][1], atol=1e-12)


def test_analytic_jacobian_matches_finite_differences(skeleton):
    model = model_from_skeleton(skeleton)
    problem = MarkerProblem(model, full_body_set())
    q = np.random.default_rng(3).uniform(-0.6, 0.6, model.n_dofs)
    x, _, _, axis_w, origin_w = problem.markers(q)
    jac = problem.jacobian(x, axis_w, origin_w)
    h = 1e-6
    for d in range(model.n_dofs):
        dq = np.zeros(model.n_dofs)
        dq[d] = h
        num = (problem.markers(q + dq)[0] - problem.markers(q - dq)[0]) / (2 * h)
        np.testing.assert_allclose(jac[:, :, d], num, atol=1e-8)


def test_ik_recovers_a_known_full_body_motion(skeleton):
    model = model_from_skeleton(skeleton)
    ms = full_body_set()
    assert len(ms.markers) == 45
    q = smooth_motion(skeleton, 200)
    rec = synthetic_markers(model, ms, q)
    seen = []
    res = solve_ik(rec, ms, model, progress=lambda f, s: seen.append(f))
    assert res.undriven == [] and res.unsolved == {}
    err = np.abs(res.trajectory.values - q)
    assert np.degrees(err[model.dof_is_rotation]).max() < 1e-3
    assert err[~model.dof_is_rotation].max() < 1e-6
    assert max(r.rms_mm for r in res.residuals) < 1e-3
    assert seen[-1] == 1.0 and all(np.diff(seen) >= 0)


def test_ik_with_noise_keeps_errors_of_the_noise_size(skeleton):
    model = model_from_skeleton(skeleton)
    ms = full_body_set()
    q = smooth_motion(skeleton, 150, seed=4)
    res = solve_ik(synthetic_markers(model, ms, q, noise_m=0.002), ms, model)
    rms = {r.marker: r.rms_mm for r in res.residuals}
    # 2 mm of noise per coordinate is 3.5 mm per marker; the fit absorbs part of it
    assert 1.5 < np.mean(list(rms.values())) < 3.5
    err = np.degrees(np.sqrt(np.mean((res.trajectory.values - q) ** 2, axis=1)))
    for name in (
        "shoulder_flexion_r",
        "elbow_flexion_r",
        "hip_flexion_l",
        "knee_angle_r",
        "lumbar_extension",
    ):
        assert err[model.dof_names.index(name)] < 2.0, name


def test_calibration_recovers_segment_scales_and_offsets(skeleton):
    truth = model_from_skeleton(skeleton)
    truth.scales[truth.body_index("humerus_r")] = 1.10
    truth.scales[truth.body_index("femur_l")] = 0.92
    truth.scales[truth.body_index("tibia_r")] = 1.05
    truth.prepare()
    ms = full_body_set()
    rng = np.random.default_rng(5)
    # a subject whose markers sit up to ~1 cm away from the template, on segments of other lengths
    seg_scale = truth.scales[[truth.body_index(m.segment) for m in ms.markers]]
    true_offsets = seg_scale[:, None] * ms.offsets() + rng.normal(0.0, 0.003, ms.offsets().shape)
    true_set = ms.with_offsets(true_offsets)
    q = smooth_motion(skeleton, 300, seed=6)
    rec = synthetic_markers(truth, true_set, q, noise_m=0.0005)
    before = solve_ik(rec, ms, model_from_skeleton(skeleton))
    cal = calibrate(rec, ms, skeleton, n_frames=15)
    # Plug-in Gait places few markers per segment: joint centres (hence lengths) are found from
    # the movement to a few per cent; the scales move the right way by most of the change
    for seg, true in (("humerus_r", 1.10), ("femur_l", 0.92), ("tibia_r", 1.05)):
        assert abs(cal.scales[seg] - true) < 0.06, seg
        assert (cal.scales[seg] - 1.0) * (true - 1.0) > 0 and abs(cal.scales[seg] - 1.0) > 0.3 * abs(
            true - 1.0
        ), seg
    untouched = [s for b, s in cal.scales.items() if b in ("humerus_l", "tibia_l", "torso")]
    assert max(abs(s - 1.0) for s in untouched) < 0.03
    after = solve_ik(rec, cal.marker_set, cal.model)
    rms_before = np.mean([r.rms_mm for r in before.residuals])
    rms_after = np.mean([r.rms_mm for r in after.residuals])
    assert rms_after < 1.0 < 5.0 < rms_before
    err = np.degrees(np.abs(after.trajectory.values - q)[truth.dof_is_rotation])
    assert np.median(err) < 1.0


def test_short_gaps_are_filled_and_long_gaps_leave_dof_unsolved(skeleton):
    model = model_from_skeleton(skeleton)
    ms = full_body_set()
    q = smooth_motion(skeleton, 200, seed=7)
    rec = synthetic_markers(model, ms, q)
    pos = rec.positions.copy()
    pos[40:45, ms.names.index("RKNE")] = np.nan  # 50 ms: filled
    pos[100:150, ms.names.index("RFIN")] = np.nan  # 500 ms: the only hand marker
    rec = MarkerRecording(rec.labels, rec.rate_hz, pos, source="gappy.c3d")
    with pytest.warns(SynergyWarning) as record:
        res = solve_ik(rec, ms, model)
    text = " ".join(str(w.message) for w in record)
    assert "'RKNE': 5 frame(s) of short gaps filled" in text
    assert "wrist_flexion_r" in text and "unsolved" in text
    wrist = res.trajectory.coordinate("wrist_flexion_r")
    assert (
        np.isnan(wrist[100:150]).all() and np.isfinite(wrist[:100]).all() and np.isfinite(wrist[150:]).all()
    )
    assert set(res.unsolved) == {"wrist_flexion_r", "wrist_deviation_r"}
    np.testing.assert_array_equal(res.unsolved["wrist_flexion_r"], np.arange(100, 150))
    # the rest is still solved, through the filled gap too
    knee = res.trajectory.coordinate("knee_angle_r")
    assert np.degrees(np.abs(knee - q[skeleton.dof_index("knee_angle_r")])).max() < 0.5
    fin = next(r for r in res.residuals if r.marker == "RFIN")
    assert fin.n_frames == 150


def test_missing_and_duplicate_markers(skeleton):
    model = model_from_skeleton(skeleton)
    ms = full_body_set()
    rec = synthetic_markers(model, ms, smooth_motion(skeleton, 5))
    keep = [i for i, n in enumerate(rec.labels) if n not in ("LTOE", "RWRB")]
    partial = MarkerRecording(
        [rec.labels[i] for i in keep], 100.0, rec.positions[:, keep], source="trial.c3d"
    )
    with pytest.raises(
        InputError,
        match=r"trial.c3d: 2 marker\(s\) of set 'plug_in_gait_full_body' are not in the file: RWRB, LTOE",
    ):
        solve_ik(partial, ms, model)
    with pytest.warns(SynergyWarning, match="left out of the fit"):
        res = solve_ik(partial, ms, model, allow_missing=True)
    assert "LTOE" not in [r.marker for r in res.residuals]
    dup = MarkerRecording(["A", "B", "A"], 100.0, np.zeros((2, 3, 3)), source="dup.c3d")
    with pytest.raises(InputError, match="duplicate marker labels A"):
        solve_ik(dup, ms, model)


def test_cancel_stops_the_solve(skeleton):
    model = model_from_skeleton(skeleton)
    ms = full_body_set()
    rec = synthetic_markers(model, ms, smooth_motion(skeleton, 50))
    token = CancelToken()
    token.cancel()
    with pytest.raises(Cancelled):
        solve_ik(rec, ms, model, cancel=token)


def arm26_elbow_flexion(folder):
    """Fit ``arm26_elbow_flex.trc`` of ``folder``: (IKResult, OpenSim's IK table, our and its elbow, deg).

    Arm26 has two DoF (shoulder elevation, elbow flexion); with three markers the arm-only chain
    keeps the same two, since shoulder rotation and elbow flexion trade off for a straight arm.
    The first frame is Arm26's default posture (both coordinates ~0): a known-pose calibration.
    """
    from synergy_addon.io.opensim import read_mot, read_trc

    markers = read_trc(folder / "arm26_elbow_flex.trc")
    reference = read_mot(folder / "arm26_InverseKinematics.mot")
    model = model_from_skeleton(root="clavicle_r", dofs=["shoulder_flexion_r", "elbow_flexion_r"])
    ms = load_marker_set("opensim_arm26")
    cal = calibrate(markers, ms, model, lab_frame="y_up", frames=slice(0, 1), pose=np.zeros(model.n_dofs))
    res = solve_ik(markers, cal.marker_set, cal.model, lab_frame="y_up")
    ours = np.degrees(res.trajectory.coordinate("elbow_flexion_r"))
    return res, reference, ours, np.degrees(reference.coordinate("r_elbow_flex"))


def test_arm26_elbow_flexion_follows_opensim(shared_data):
    res, _, ours, ref = arm26_elbow_flexion(shared_data / "opensim_arm26")
    r = np.corrcoef(ours, ref)[0, 1]
    rms = np.sqrt(np.mean((ours - ref) ** 2))
    print(f"arm26 elbow flexion: r = {r:.5f}, RMS error = {rms:.2f} deg")
    assert r >= 0.99 and rms < 3.0
    # negative control: the same bounds fail against OpenSim's elbow played backwards
    r_back = np.corrcoef(ours, ref[::-1])[0, 1]
    assert not (r_back >= 0.99 and np.sqrt(np.mean((ours - ref[::-1]) ** 2)) < 3.0)
    assert max(x.rms_mm for x in res.residuals) < 10.0


def test_pyomeca_right_arm_fit_and_wrist_follows_the_box(shared_data):
    from synergy_addon.io.c3d import read_c3d

    markers = read_c3d(shared_data / "pyomeca_arm_lifting" / "markers_analogs.c3d").markers
    ms = load_marker_set("pyomeca_upper_body")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        cal = calibrate(markers, ms, n_frames=20)
        res = solve_ik(markers, cal.marker_set, cal.model)
    arm = [r for r in res.residuals if r.segment in ("humerus_r", "ulna_r", "radius_r", "hand_r")]
    assert len(arm) == 19
    rms = float(np.sqrt(np.mean([r.rms_mm**2 for r in arm])))
    print(f"pyomeca arm markers: RMS {rms:.1f} mm, worst marker {max(r.rms_mm for r in arm):.1f} mm")
    assert rms < 15.0 and max(r.rms_mm for r in arm) < 15.0
    # the model's wrist (hand origin) follows the box while the hand holds it: the box sits at
    # 0.70 m, is lifted to ~1.0 m and left on a shelf; the hand reaches up from ~0.17 m and goes back
    q = res.trajectory.values.T
    assert np.isfinite(q).all()
    wrist = cal.model.forward(q)[1][:, cal.model.body_index("hand_r")]
    box_cols = [i for i, n in enumerate(markers.labels) if n.startswith("boite")]
    box = np.nanmean(markers.positions[:, box_cols], axis=1)
    styloid = markers.marker("Daphnee:STYLr")
    holding = np.linalg.norm(box - styloid, axis=1) < 0.35  # from the markers, not from the fit
    assert holding.sum() > 200
    assert np.ptp(wrist[:, 2]) > 0.6
    lift = box[holding, 2].max() - box[holding, 2].min()
    assert lift > 0.2
    assert wrist[holding, 2].max() - wrist[holding, 2].min() == pytest.approx(lift, abs=0.06)
    # the measured styloid marker itself correlates with the box at only r = 0.945 over these frames
    # (the 0.35 m criterion takes in the reach and the release): the model's wrist must do as well
    r_marker = np.corrcoef(styloid[holding, 2], box[holding, 2])[0, 1]
    r_model = np.corrcoef(wrist[holding, 2], box[holding, 2])[0, 1]
    assert r_marker > 0.9
    assert r_model > r_marker - 0.01


def test_marker_set_files_and_their_errors(tmp_path):
    from synergy_addon.mocap.markers import available_marker_sets

    assert {
        "plug_in_gait_full_body",
        "plug_in_gait_upper_body",
        "plug_in_gait_lower_body",
        "pyomeca_upper_body",
        "opensim_arm26",
    } <= set(available_marker_sets())
    full = load_marker_set("plug_in_gait_full_body")
    assert len(full.markers) == 39 and len(set(full.names)) == 39
    lower = load_marker_set("plug_in_gait_lower_body")
    assert set(lower.names) <= set(full.names) and len(lower.markers) == 16
    pyo = load_marker_set("pyomeca_upper_body")
    assert len(pyo.markers) == 43 and sum(m.weight == 0 for m in pyo.markers) == 8
    # mirrored sides: the left marker is the right one with Y negated
    np.testing.assert_allclose(
        full.offsets()[full.names.index("LELB")], full.offsets()[full.names.index("RELB")] * [1, -1, 1]
    )
    # a lab's own mapping, in millimetres, as JSON
    own = tmp_path / "lab.json"
    own.write_text(
        '{"name": "lab", "units": "mm", "markers": {"ELB": {"segment": "humerus_r", "offset": [0, -35, -283]}}}'
    )
    ms = load_marker_set(own)
    np.testing.assert_allclose(ms.markers[0].offset, [0.0, -0.035, -0.283])
    with pytest.raises(
        InputError,
        match="no marker set file or template named 'plug_in_gate_full_body'. Did you mean 'plug_in_gait_full_body'",
    ):
        load_marker_set("plug_in_gate_full_body")
    dup = tmp_path / "dup.json"
    dup.write_text('{"markers": {"A": {"segment": "pelvis"}, "A": {"segment": "torso"}}}')
    with pytest.raises(InputError, match="duplicate marker or key A"):
        load_marker_set(dup)
    for text, field in [
        ('units = "furlong"\nmarkers.A = { segment = "pelvis" }', "units"),
        ('markers.A = { segment = "pelvis", offset = [1, 2] }', "markers.A.offset"),
        ("markers.A = { offset = [1, 2, 3] }", "markers.A"),
        ('markers.A = { segment = "pelvis", weight = -1 }', "markers.A.weight"),
    ]:
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(InputError, match=f"field '{field}'"):
            load_marker_set(bad)
    broken = tmp_path / "broken.toml"
    broken.write_text("markers.A = {")
    with pytest.raises(InputError, match="not valid TOML"):
        load_marker_set(broken)
    # a template segment the model does not have
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(
        'markers.A = { segment = "scapula_r" }\nmarkers.B = { segment = "pelvis" }\nmarkers.C = { segment = "pelvis" }'
    )
    rec = MarkerRecording(["A", "B", "C"], 100.0, np.zeros((2, 3, 3)))
    with pytest.raises(InputError, match="no segment named 'scapula_r'"):
        solve_ik(rec, load_marker_set(wrong))


def test_gap_in_an_unrelated_marker_does_not_unsolve_weak_dof(skeleton):
    model = model_from_skeleton(skeleton)
    ms = full_body_set()
    q = smooth_motion(skeleton, 60, seed=8)
    rec = synthetic_markers(model, ms, q)
    pos = rec.positions.copy()
    pos[20:50, ms.names.index("LTOE")] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        res = solve_ik(MarkerRecording(rec.labels, 100.0, pos), ms, model)
    # the left foot keeps its heel marker: nothing is lost
    assert res.unsolved == {}
    assert np.isfinite(res.trajectory.values).all()


def test_ball_joint_branches_are_the_same_rotation_and_stay_continuous(skeleton):
    # (a, b, c) and (a + pi, pi - b, c + pi) put every marker at the same place; the one nearest
    # the previous frame is kept, so a solve passing near b = -90 deg does not flip by 180 deg
    from synergy_addon.mocap.joints import ball_joints as _ball_joints
    from synergy_addon.mocap.joints import continuous_branch as _continuous_branch

    model = model_from_skeleton(skeleton)
    ms = load_marker_set("plug_in_gait_full_body")
    problem = MarkerProblem(model, ms)
    balls = _ball_joints(model)
    names = {model.dof_names[t[0]] for t in balls}
    assert {"pelvis_tilt", "lumbar_extension", "shoulder_flexion_r", "hip_flexion_l"} <= names
    sh = [t for t in balls if model.dof_names[t[0]] == "shoulder_flexion_r"][0]
    q = np.zeros((1, model.n_dofs))
    q[0, sh] = np.radians([40.0, -80.0, -30.0])
    alt = q.copy()
    alt[0, sh] = np.radians([220.0, -100.0, 150.0])  # the other branch (flexion beyond its range)
    x0 = problem.markers(q)[0]
    x1 = problem.markers(alt)[0]
    assert np.abs(x0 - x1).max() < 1e-12
    fixed = _continuous_branch(model, balls, alt, q)
    assert np.degrees(np.abs(fixed - q)).max() < 1e-9
    # without a reason to flip (the reference is on the current branch) nothing changes
    assert np.array_equal(_continuous_branch(model, balls, q, q), q)


def test_throwing_sample_markers_recover_its_ground_truth(skeleton):
    # samples/throwing: Plug-in Gait markers placed exactly on the skeleton by
    # samples/make_throwing_sample.py; a correct calibration + IK gives back its coordinates
    from conftest import SAMPLES

    folder = SAMPLES / "throwing"
    if not (folder / "throwing.c3d").is_file() or not (folder / "throwing.mot").is_file():
        pytest.skip("the generated throwing sample is not there (samples/make_throwing_sample.py)")
    check_throwing_recovery(folder, skeleton)


def check_throwing_recovery(folder, skeleton):
    """The checks of the throwing sample in ``folder`` (also run on a freshly generated copy)."""
    from synergy_addon.io import read_markers
    from synergy_addon.io.opensim import read_mot
    from synergy_addon.mocap.motion import read_motion_any

    truth = read_mot(folder / "throwing.mot")
    # the precondition of the exact answers: the file's markers are the template on today's skeleton
    template = load_marker_set("plug_in_gait_full_body")
    used, measured = template.match(read_markers(folder / "throwing.c3d"))
    model = model_from_skeleton(skeleton)
    q_true = np.array([truth.coordinate(d) for d in model.dof_names]).T
    n = min(len(q_true), len(measured))
    off = np.linalg.norm(
        MarkerProblem(model, used).markers(q_true[:n:50])[0] - measured[:n:50], axis=-1
    ).max()
    if off > 1e-4:
        pytest.skip(
            f"samples/throwing is not on today's skeleton (markers {off * 1000:.1f} mm off): "
            "skeleton.py changed since it was generated; regenerate it with samples/make_throwing_sample.py"
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        traj, report = read_motion_any(
            folder / "throwing.c3d", marker_set="plug_in_gait_full_body", skeleton=skeleton
        )
    assert report.kind == "markers" and report.lab_frame == "z_up"
    n = min(traj.n_frames, truth.n_frames)
    assert n > 2900
    # the template is the generator's: every scale is 1 and the markers fit to a micrometre
    assert max(abs(s - 1.0) for s in report.calibration.scales.values()) < 1e-3
    assert report.calibration.rms_mm < 0.01
    ik_q = np.array([traj.coordinate(d)[:n] for d in truth.names])
    gt_q = np.array([truth.coordinate(d)[:n] for d in truth.names])
    # the generator's simulated arm hyperextends the right elbow to -22 deg in 37 frames, beyond
    # the skeleton's range (-10 deg): there the IK holds the elbow at its limit
    lo = np.array([skeleton.dof(d).range_rad[0] for d in truth.names])
    hi = np.array([skeleton.dof(d).range_rad[1] for d in truth.names])
    inside = np.all((gt_q >= lo[:, None] - 1e-9) & (gt_q <= hi[:, None] + 1e-9), axis=0)
    assert 2900 < inside.sum() < n
    elbow = truth.names.index("elbow_flexion_r")
    assert np.all(ik_q[elbow] >= lo[elbow] - 1e-9)
    for name in ("shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r"):
        k = truth.names.index(name)
        err = np.degrees(ik_q[k] - gt_q[k])
        rms = float(np.sqrt(np.mean(err**2)))
        # the test's bound; measured 0.20, 0.87, 0.67 deg (all of it in the out-of-range frames)
        assert rms < 1.0, (name, rms)
        assert np.abs(err[inside]).max() < 0.01, name
        # no jumps: the frame-to-frame change follows the truth's (which itself reaches 16 deg/frame)
        dj = np.abs(np.diff(np.degrees(ik_q[k])) - np.diff(np.degrees(gt_q[k])))
        assert dj.max() < 10.0, (name, dj.max())
    rot = [k for k, d in enumerate(truth.names) if skeleton.dof(d).type == "rotation"]
    assert np.degrees(np.abs(ik_q[rot][:, inside] - gt_q[rot][:, inside])).max() < 0.01


def test_head_and_acromion_markers_are_down_weighted_and_the_summary_says_why(skeleton):
    # the skeleton has no neck and no shoulder-girdle DoF: the Plug-in Gait head markers ride on the
    # trunk (weight 0.2) and the acromion markers on the welded clavicle (0.5); the summary says so
    from synergy_addon.mocap.diagnostics import summarise_fit

    model = model_from_skeleton(skeleton)
    ms = load_marker_set("plug_in_gait_full_body")
    weights = {m.name: m.weight for m in ms.markers}
    assert all(weights[n] == 0.2 for n in ("RFHD", "LFHD", "RBHD", "LBHD"))
    assert weights["RSHO"] == weights["LSHO"] == 0.5
    assert all(w == 1.0 for n, w in weights.items() if n[1:] not in ("FHD", "BHD", "SHO"))
    rec = synthetic_markers(model, ms, smooth_motion(skeleton, 20, seed=9))
    summary = summarise_fit(solve_ik(rec, ms, model), emit=False)
    low = {m: (w, why) for m, w, why in summary.down_weighted}
    assert set(low) == {"RFHD", "LFHD", "RBHD", "LBHD", "RSHO", "LSHO"}
    assert "'head' has no DoF of its own: welded to 'torso'" in low["RFHD"][1]
    assert "'clavicle_r' has no DoF of its own" in low["RSHO"][1]
    assert "down-weighted: " in summary.text() and summary.as_dict()["down_weighted"]
    # negative control: at full weight nothing is listed
    full = ms.with_offsets(ms.offsets())
    for m in full.markers:
        m.weight = 1.0
    assert summarise_fit(solve_ik(rec, full, model), emit=False).down_weighted == []


def test_davis_hip_centres_need_the_four_pelvis_markers(skeleton):
    # the lower-body template asks for Plug-in Gait's pelvis (Davis' hip centres); without LPSI the
    # template's hip centres are fitted, with a warning; asked for explicitly it is an error
    model = model_from_skeleton(skeleton)
    ms = load_marker_set("plug_in_gait_lower_body")
    assert ms.model["hip_joint_centre"] == "davis"
    rec = synthetic_markers(model, ms, smooth_motion(skeleton, 30, seed=12))
    keep = [i for i, n in enumerate(rec.labels) if n != "LPSI"]
    partial = MarkerRecording([rec.labels[i] for i in keep], 100.0, rec.positions[:, keep], source="gait.c3d")
    with pytest.warns(SynergyWarning, match=r"gait.c3d: .*hip_joint_centre = 'davis' needs .*missing: LPSI"):
        cal = calibrate(partial, ms, skeleton, n_frames=5, refine_iterations=0, allow_missing=True)
    hip = cal.model.offsets[cal.model.body_index("femur_l")]
    np.testing.assert_allclose(hip, model.offsets[model.body_index("femur_l")])  # the template's
    with pytest.raises(InputError, match="missing: LPSI"), warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        calibrate(partial, ms, skeleton, n_frames=5, hip_joint_centre="davis", allow_missing=True)
    # with all four the hip centres move to the regression's place (lateral: inter-ASIS / 2 - C sin 0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        cal = calibrate(rec, ms, skeleton, n_frames=5, refine_iterations=0)
    assert np.abs(cal.model.offsets[cal.model.body_index("femur_l")] - hip).max() > 0.01
