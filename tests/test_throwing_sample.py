"""The generated throwing sample: committed files = a fresh generation, protocol, and synergy recovery."""

from __future__ import annotations

import copy
import dataclasses
import importlib.util
import json
import sys

import numpy as np
import pytest
from conftest import SAMPLES

from synergy_addon.config import load_config
from synergy_addon.io import read_c3d, read_emg
from synergy_addon.io.bvh import read_bvh
from synergy_addon.io.opensim import read_mot

SAMPLE = SAMPLES / "throwing"
FILES = (
    "README.md",
    "throwing.c3d",
    "throwing_emg.csv",
    "throwing.mot",
    "throwing.bvh",
    "events.csv",
    "ground_truth.json",
    "ground_truth_coefficients.csv",
)


def _generator():
    if "make_throwing_sample" in sys.modules:
        return sys.modules["make_throwing_sample"]
    spec = importlib.util.spec_from_file_location("make_throwing_sample", SAMPLES / "make_throwing_sample.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    out = tmp_path_factory.mktemp("throwing")
    _generator().generate(out)
    return out


@pytest.fixture(scope="module")
def truth():
    return json.loads((SAMPLE / "ground_truth.json").read_text())


def test_committed_files_exist_are_small_and_say_generated():
    sizes = {name: (SAMPLE / name).stat().st_size for name in FILES}
    total_mb = sum(sizes.values()) / 1e6
    print(f"throwing sample: {total_mb:.1f} MB in {len(FILES)} files")
    assert total_mb < 8.0
    readme = (SAMPLE / "README.md").read_text()
    assert "GENERATED" in readme.splitlines()[0]
    assert "No person was recorded" in readme


def _assert_json_close(a, b, where="ground_truth.json"):
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _assert_json_close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_json_close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12), where
    else:
        assert a == b, where


def test_committed_sample_equals_a_fresh_generation(fresh):
    # Same seed, same numbers. Text is compared exactly where it holds no
    # simulated value, numbers to 1e-9 elsewhere, so a last-bit difference of
    # another platform's maths library does not count as a change.
    for name in ("README.md", "events.csv"):
        assert (fresh / name).read_bytes() == (SAMPLE / name).read_bytes(), name
    _assert_json_close(
        json.loads((fresh / "ground_truth.json").read_text()),
        json.loads((SAMPLE / "ground_truth.json").read_text()),
    )
    for name in ("ground_truth_coefficients.csv",):
        np.testing.assert_allclose(
            np.loadtxt(fresh / name, delimiter=",", skiprows=1),
            np.loadtxt(SAMPLE / name, delimiter=",", skiprows=1),
            rtol=1e-9,
        )
    ma, mb = read_mot(fresh / "throwing.mot"), read_mot(SAMPLE / "throwing.mot")
    assert ma.names == mb.names
    np.testing.assert_allclose(ma.values, mb.values, rtol=1e-9, atol=1e-9)
    ba, bb = read_bvh(fresh / "throwing.bvh"), read_bvh(SAMPLE / "throwing.bvh")
    assert [j.name for j in ba.joints] == [j.name for j in bb.joints]
    np.testing.assert_allclose(ba.motion, bb.motion, atol=2e-5)  # 3 decimals in the file
    ca, cb = read_c3d(fresh / "throwing.c3d"), read_c3d(SAMPLE / "throwing.c3d")
    assert ca.markers.labels == cb.markers.labels and ca.analogs.channels == cb.analogs.channels
    np.testing.assert_allclose(ca.markers.positions, cb.markers.positions, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(ca.analogs.data, cb.analogs.data, rtol=1e-6, atol=1e-10)
    assert [(e.label, e.time_s, e.context) for e in ca.events] == [
        (e.label, e.time_s, e.context) for e in cb.events
    ]
    ea, eb = read_emg(fresh / "throwing_emg.csv"), read_emg(SAMPLE / "throwing_emg.csv")
    np.testing.assert_allclose(ea.data, eb.data, rtol=0, atol=0.11e-6)  # 0.1 uV steps in the file
    # on this machine the files are in fact byte-identical
    same = [n for n in FILES if (fresh / n).read_bytes() == (SAMPLE / n).read_bytes()]
    print(f"byte-identical: {len(same)} of {len(FILES)} files")


def test_the_comparison_of_a_generation_catches_a_change(truth):
    """Negative controls of the test above: a changed number, file or seed is caught."""

    changed = copy.deepcopy(truth)
    changed["throws"][7]["gain"] *= 1 + 1e-8
    with pytest.raises(AssertionError, match=r"throws\[7\]\.gain"):
        _assert_json_close(changed, truth)
    del changed["throws"][17]
    with pytest.raises(AssertionError, match="throws"):
        _assert_json_close(changed, truth)
    # another seed draws another protocol: the committed one belongs to the documented seed
    gen = _generator()
    assert truth["seed"] == gen.SEED
    other = gen.protocol(gen.SEED + 1)
    assert [round(t.gain, 9) for t in gen.protocol(gen.SEED)] == [t["gain"] for t in truth["throws"]]
    assert [round(t.gain, 9) for t in other] != [t["gain"] for t in truth["throws"]]


def test_protocol_18_throws_6_per_distance_amplitude_grows(truth):
    throws = truth["throws"]
    assert len(throws) == 18
    distances = [t["distance_m"] for t in throws]
    assert distances == [2.0] * 6 + [4.0] * 6 + [7.0] * 6
    gains = {d: np.mean([t["gain"] for t in throws if t["distance_m"] == d]) for d in (2.0, 4.0, 7.0)}
    assert gains[2.0] < gains[4.0] < gains[7.0]
    # throw-to-throw variation in amplitude and timing
    assert np.std([t["gain"] for t in throws if t["distance_m"] == 7.0]) > 0.01
    assert np.std([t["timing_shift_s"] for t in throws]) > 0.005
    assert truth["subject"] == {"height_m": 1.86, "mass_kg": 72.0}
    assert truth["generated"] is True


def test_formats_rates_and_marker_layout(truth):
    c3d = read_c3d(SAMPLE / "throwing.c3d")
    assert c3d.markers.rate_hz == 100.0 and c3d.analogs.rate_hz == 1000.0
    pig = {
        "LFHD",
        "RFHD",
        "C7",
        "T10",
        "CLAV",
        "STRN",
        "RSHO",
        "RELB",
        "RWRA",
        "RWRB",
        "RFIN",
        "LASI",
        "RASI",
        "LPSI",
        "RPSI",
        "LKNE",
        "RKNE",
        "LANK",
        "RANK",
        "LHEE",
        "RTOE",
    }
    assert pig <= set(c3d.markers.labels)
    assert len(c3d.analogs.channels) == 6
    assert c3d.markers.n_frames * 10 == c3d.analogs.n_samples
    labels = [e.label for e in c3d.events]
    assert labels.count("Ball Release") == 18 and labels.count("Throw Start") == 18
    # the CSV holds the same EMG as the C3D (0.1 uV steps in the CSV, read back in volts)
    csv = read_emg(SAMPLE / "throwing_emg.csv")
    assert csv.rate_hz == 1000.0 and csv.channels == [c.split(".")[0] for c in c3d.analogs.channels]
    np.testing.assert_allclose(csv.data, c3d.analogs.data, rtol=0, atol=0.051e-6)
    # raw EMG looks raw: zero mean, bursts far above the baseline
    x = c3d.analogs.data
    assert np.all(np.abs(x.mean(axis=1)) < 0.05 * x.std(axis=1))
    quiet = x[:, :300].std(axis=1)
    assert np.all(np.abs(x).max(axis=1) > 8 * quiet)  # quiet standing holds a tonic co-activation


def test_the_whole_body_throws(truth):
    mot = read_mot(SAMPLE / "throwing.mot")
    deg = np.rad2deg

    def span(name, frames=slice(None)):
        v = mot.coordinate(name)[frames]
        return float(v.max() - v.min())

    assert span("pelvis_tx") > 0.25  # stride forward (m)
    assert deg(span("pelvis_rotation")) > 40 and deg(span("lumbar_rotation")) > 40  # trunk rotation
    assert deg(span("hip_flexion_l")) > 30 and deg(span("knee_angle_l")) > 40  # lead leg stride
    assert deg(span("shoulder_adduction_r")) > 60 and deg(span("shoulder_rotation_r")) > 50  # cocking
    assert (
        deg(span("shoulder_flexion_r")) > 60
        and deg(span("elbow_flexion_r")) > 60
        and deg(span("wrist_flexion_r")) > 60
    )
    # at ball release the hand is above the shoulder and fast, faster for farther throws
    c3d = read_c3d(SAMPLE / "throwing.c3d")
    hand, shoulder = c3d.markers.marker("RFIN"), c3d.markers.marker("RSHO")
    speed = np.linalg.norm(np.gradient(hand, 0.01, axis=0), axis=1)
    at_release = {2.0: [], 7.0: []}
    for th in truth["throws"]:
        f = int(round(th["release_s"] * 100))
        assert hand[f, 2] > shoulder[f, 2]
        assert speed[f] > 7.0  # m/s
        assert deg(mot.coordinate("shoulder_flexion_r")[f]) > 60
        at_release.get(th["distance_m"], []).append(speed[f])
    # (10.5 vs 9.7 m/s with the checked segment lengths of the skeleton; 1 m/s apart before)
    assert np.mean(at_release[7.0]) > np.mean(at_release[2.0]) + 0.5
    # the BVH plays the same motion: the pelvis translation is the .mot's (cm)
    bvh = read_bvh(SAMPLE / "throwing.bvh")
    assert bvh.n_frames == mot.n_frames
    np.testing.assert_allclose(bvh.root_translation_m()[:, 0], mot.coordinate("pelvis_tx"), atol=1e-4)


def test_markers_sit_on_the_skeleton_playing_the_motion():
    from synergy_addon.character.skeleton import build_skeleton, segment_poses

    gen = _generator()
    sk = build_skeleton(1.86, 72.0)
    mot = read_mot(SAMPLE / "throwing.mot")
    c3d = read_c3d(SAMPLE / "throwing.c3d")
    markers = gen.plug_in_gait_markers(sk)
    for frame in (0, 880, 2500):
        q = np.array([mot.coordinate(n)[frame] for n in sk.dof_names])
        poses = segment_poses(sk, q)
        for label, segment, offset in markers:
            p, r = poses[segment]
            # the C3D stores float32 millimetres
            np.testing.assert_allclose(c3d.markers.marker(label)[frame], p + r @ offset, atol=2e-4)


def test_config_windows_are_the_generated_throws(truth):
    cfg = load_config(SAMPLES / "configs" / "throwing.toml")
    assert [list(w) for w in cfg.trials.windows] == [t["window_s"] for t in truth["throws"]]
    assert cfg.trials.replay == 0 and truth["throws"][0]["distance_m"] == 2.0


def test_extraction_recovers_the_generator_synergies(truth):
    from goldens import golden_values

    from synergy_addon.synergies.emg import ProcessingSettings
    from synergy_addon.synergies.extraction import NmfOptions, extract
    from synergy_addon.synergies.nmf import match_synergies

    cfg = load_config(SAMPLES / "configs" / "throwing.toml")
    rec = read_emg(SAMPLE / "throwing.c3d", channels=list(cfg.emg.muscles.values()))
    ex = extract(rec, ProcessingSettings(), n=2, windows=cfg.trials.windows, options=NmfOptions(restarts=5))
    s = ex.chosen
    W_true = np.array(truth["synergies"]["W_peak_normalised"])
    _, cosines = match_synergies(W_true, s.W)
    print(f"throwing sample, N = 2: VAF {s.vaf:.4f}, cosines {np.round(cosines, 4)}")
    assert s.vaf > 0.90
    assert np.all(cosines >= 0.95)
    # not trivially exact: the muscle-specific drive keeps the VAF below 100%
    assert s.vaf < 0.995
    # negative control: the same bound refuses the generator's W before the per-muscle peak
    # normalisation (cosines 0.93, 0.98): it tells a step of the processing apart
    assert not np.all(match_synergies(W_true, np.array(truth["synergies"]["W"]))[1] >= 0.95)
    golden = golden_values(
        "throwing_extraction",
        {
            "vaf_curve": [round(v, 5) for v in ex.vafs],
            "cosines": [round(float(c), 5) for c in cosines],
            "atol": 1e-4,
        },  # fmt: skip
        "tests/test_throwing_sample.py::test_extraction_recovers_the_generator_synergies",
        "VAF for N = 1..6 and cosines of the N = 2 synergies with the generator's W_peak_normalised, "
        "throwing.c3d cut into the 18 windows of throwing.toml, default processing, 5 restarts, seed 0; "
        "atol covers another BLAS",
    )
    np.testing.assert_allclose(ex.vafs, golden["vaf_curve"], atol=golden["atol"])
    np.testing.assert_allclose(cosines, golden["cosines"], atol=golden["atol"])
    # negative control: the same tolerance refuses the curve of a 7 Hz envelope low-pass
    other = extract(rec, ProcessingSettings(lowpass_hz=7.0), n=2, windows=cfg.trials.windows,
                    options=NmfOptions(restarts=1))  # fmt: skip
    assert not np.allclose(other.vafs, golden["vaf_curve"], atol=golden["atol"])


def test_the_bvh_decodes_to_the_same_coordinates_as_the_mot():
    import warnings

    from synergy_addon.character.skeleton import build_skeleton
    from synergy_addon.mocap.motion import bvh_to_trajectory

    sk = build_skeleton(1.86, 72.0)
    bvh = read_bvh(SAMPLE / "throwing.bvh")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # welded bones (clavicles, toes) carry no DoF
        traj = bvh_to_trajectory(bvh, None, sk)
    mot = read_mot(SAMPLE / "throwing.mot")
    worst = 0.0
    for name in sk.dof_names:
        a, b = traj.coordinate(name), mot.coordinate(name)
        err = np.abs(a - b).max() if sk.dof(name).type == "translation" else np.rad2deg(np.abs(a - b)).max()
        worst = max(worst, err)
        assert err < (1e-4 if sk.dof(name).type == "translation" else 0.01), name
    print(f"BVH vs .mot: worst difference {worst:.4f} (deg or m)")


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """One run of the ``demo`` command (seed 0): its printed text, its folder and its PipelineResult.

    The demo solves samples/configs/throwing.toml with stages raw, parameters
    and coefficients; the seed-0 case of the any-seed test reads the same
    solve instead of running it again (the raw stage is a replay with the
    initial muscles and changes nothing downstream).
    """
    import contextlib
    import io

    from synergy_addon import pipeline
    from synergy_addon.cli import main

    solved = []
    real = pipeline.run_pipeline

    def keep(*args, **kwargs):
        solved.append(real(*args, **kwargs))
        return solved[-1]

    out = tmp_path_factory.mktemp("demo") / "demo"
    printed = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(printed):
        mp.setattr(pipeline, "run_pipeline", keep)
        rc = main(["demo", "--out", str(out), "--no-plots"])
    assert rc == 0 and len(solved) == 1
    return {"printed": printed.getvalue(), "out": out, "result": solved[0]}


TARGET_R2 = 0.95  # the target after stage 3, on every muscle-driven DoF


@pytest.mark.slow
def test_the_demo_beats_the_paper_on_every_dof(demo_run):
    from synergy_addon.pipeline import PAPER_R2

    out = demo_run["out"]
    assert "GENERATED" in demo_run["printed"] and str(out) in demo_run["printed"]
    data = json.loads((out / "results.json").read_text())
    paper = PAPER_R2["2-synergy"]
    for stage in ("raw", "parameters", "coefficients"):
        print(stage, {d: round(v, 4) for d, v in data["r2"][stage].items()})
    for dof, ref in paper["coefficients"].items():
        assert data["r2"]["coefficients"][dof] > ref, dof
        assert data["r2"]["coefficients"][dof] >= TARGET_R2, dof
    # negative control: the character with its initial (literature) muscles misses both bounds
    assert not all(data["r2"]["raw"][d] >= TARGET_R2 for d in paper["coefficients"])
    assert not all(data["r2"]["raw"][d] > ref for d, ref in paper["coefficients"].items())
    # C(t) keeps its recorded shape: the optimised coefficients correlate with the recorded ones
    assert all(c["peak_r"] > 0.5 for c in data["cross_correlation"].values())
    print("demo timings (s):", {k: round(v, 1) for k, v in data["timings_s"].items()})


def _assert_reaches_the_target(result, seed: int) -> None:
    r2 = result.r2
    print(f"seed {seed}:", {s: {d: round(v, 4) for d, v in r2[s].items()} for s in r2}, result.timings_s)
    for dof in ("shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r"):
        assert r2["coefficients"][dof] >= TARGET_R2, (seed, dof)
        # stage 3 starts from stage 2's muscles: it must not lose what stage 2 reached
        assert r2["coefficients"][dof] > r2["parameters"][dof] - 0.02, (seed, dof)
    for syn in result.cross_correlation["synergies"]:
        # C(t) keeps its shape: high correlation without shift, and the peak
        # near zero lag lies within 0.1 s (the global peak may sit at the
        # spacing of a synergy's two bursts, about 0.5 s, which then line up)
        lags, r = np.array(syn["lags_s"]), np.array(syn["r"])
        near = np.abs(lags) <= 0.15
        assert syn["zero_lag_r"] > 0.6
        assert abs(lags[near][np.argmax(r[near])]) <= 0.1


def _throwing_solve(seed: int, stages: list[str], **synergies):
    """samples/configs/throwing.toml solved with solver seed ``seed`` and the given stages."""
    import warnings

    from synergy_addon.errors import SynergyWarning
    from synergy_addon.pipeline import run_pipeline

    config = load_config(SAMPLES / "configs" / "throwing.toml")
    config = dataclasses.replace(
        config,
        solve=dataclasses.replace(config.solve, seed=seed, stages=stages),
        synergies=dataclasses.replace(config.synergies, **synergies),
        trials=dataclasses.replace(config.trials, validate_stages=[]),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        return run_pipeline(config)


def _same_synergies(a, b) -> bool:
    """The same setup and W, C(t) and VAF bit for bit: everything downstream of the extraction
    (stages 2 and 3) is then the same, whatever the seed and the stages asked for."""

    def setup(config):
        return dataclasses.replace(
            config,
            solve=dataclasses.replace(config.solve, seed=0, stages=[]),
            trials=dataclasses.replace(config.trials, validate_stages=[]),
            output=dataclasses.replace(config.output, dir=None, plots=True, overwrite=False),
        )

    same_setup = setup(a.config) == setup(b.config)
    return bool(
        same_setup and np.array_equal(a.W, b.W) and np.array_equal(a.C_all, b.C_all) and a.vaf == b.vaf
    )


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_any_seed_reaches_the_target_after_stage_3(seed, demo_run):
    """The result must not hinge on a lucky seed: r^2 >= 0.95 on every DoF after C(t) for each.

    The seed draws only the random NMF restarts (the first restart starts
    from NNDSVDa, the Sobol design of stage 2 is unscrambled). A seed whose
    extraction (a raw-stage run, a few seconds) gives the demo's W and C(t)
    bit for bit has the demo's stages 2 and 3 (seed 0), which are checked;
    a seed that changes the synergies is solved in full here.
    """
    demo = demo_run["result"]  # the demo's own solve, seed 0
    assert demo.config.solve.seed == 0
    result = demo
    if seed != 0:
        extracted = _throwing_solve(seed, ["raw"])
        assert extracted.config.solve.seed == seed
        if not _same_synergies(extracted, demo):
            result = _throwing_solve(seed, ["parameters", "coefficients"])
    _assert_reaches_the_target(result, seed)


@pytest.mark.slow
def test_the_seed_comparison_tells_another_extraction_apart(demo_run):
    # negative controls of the comparison above (the solve would then run in full): fewer NMF
    # iterations give other synergies, a last-bit change of C(t) is seen, and so is a setting
    # stage 2 reads, while the seed alone is not
    demo = demo_run["result"]
    assert not _same_synergies(_throwing_solve(0, ["raw"], max_iterations=3), demo)
    changed = copy.copy(demo)
    changed.C_all = demo.C_all * (1 + 1e-15)
    assert not _same_synergies(changed, demo)
    changed = copy.copy(demo)
    for solve, same in (({"parameter_evaluations": 10}, False), ({"seed": 5}, True)):
        changed.config = dataclasses.replace(
            demo.config, solve=dataclasses.replace(demo.config.solve, **solve)
        )
        assert _same_synergies(changed, demo) is same, solve
