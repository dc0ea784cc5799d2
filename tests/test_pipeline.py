"""The whole pipeline end to end on a short piece of the generated throwing sample, and its bad inputs."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from conftest import SAMPLES

from synergy_addon.cli import main
from synergy_addon.config import load_config, loads_config, save_config
from synergy_addon.errors import Cancelled, ConfigError, InputError
from synergy_addon.pipeline import PAPER_R2, run_pipeline
from synergy_addon.progress import CancelToken
from synergy_addon.report import r2_table, write_results

THROWING = SAMPLES / "configs" / "throwing.toml"


def short_config(**solve):
    """The throwing config cut to 4 throws, with small optimiser budgets (a few seconds)."""
    c = load_config(THROWING)
    c.trials.windows = c.trials.windows[:4]
    c.trials.names = c.trials.names[:4]
    c.synergies.restarts = 3
    c.solve.parameter_evaluations = 48
    c.solve.coefficient_iterations = 2
    c.trials.validate = [1, 2]
    for key, value in solve.items():
        setattr(c.solve, key, value)
    return c


@pytest.fixture(scope="module")
def solved():
    calls = []
    result = run_pipeline(short_config(), progress=lambda f, s: calls.append((f, s)))
    return result, calls


def test_pipeline_end_to_end(solved):
    result, calls = solved
    assert result.muscles == [
        "deltoid_anterior",
        "deltoid_posterior",
        "biceps",
        "triceps_long",
        "wrist_flexors",
        "wrist_extensors",
    ]
    assert result.dofs == ["shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r"]
    assert result.n_synergies == 2 and result.W.shape == (6, 2)
    np.testing.assert_allclose(np.linalg.norm(result.W, axis=0), 1.0, atol=1e-9)
    assert result.vaf > 0.9
    assert set(result.stages) == {"raw", "parameters", "coefficients"}
    # the replayed trial is the first 2 m throw: its window and 1 ms steps
    assert result.replay_window_s == (0.4, 2.0)
    assert result.target_time_s[0] == pytest.approx(0.4) and np.diff(result.target_time_s)[
        0
    ] == pytest.approx(1e-3)
    for stage in result.stages.values():
        assert stage.q.shape == result.target.shape
        assert set(stage.r2) == set(result.dofs)
    # the q_d the stages compare with is the recorded motion of the sample
    from synergy_addon.io.opensim import read_mot

    mot = read_mot(SAMPLES / "throwing" / "throwing.mot")
    k = int(round(1.0 * 100))
    np.testing.assert_allclose(result.target[1, 600], mot.coordinate("elbow_flexion_r")[k], atol=1e-9)
    # no stage is reported better than it is: the stage r^2 equals r^2 recomputed from its q
    from synergy_addon.metrics import r_squared

    for stage in result.stages.values():
        again = r_squared(stage.q, result.target, result.dofs)
        for d in result.dofs:
            assert stage.r2[d] == pytest.approx(again[d], abs=1e-12)
    # negative control: the same comparison sees the final stage's q shifted by 0.5 degrees
    last = result.stages["coefficients"]
    shifted = r_squared(last.q + np.deg2rad(0.5), result.target, result.dofs)
    assert any(last.r2[d] != pytest.approx(shifted[d], abs=1e-12) for d in result.dofs)
    print(r2_table(result))
    # progress: fractions in [0, 1], never going back, with the stage names
    fractions = [f for f, _ in calls]
    assert fractions[-1] == pytest.approx(1.0) and min(fractions) >= 0.0
    assert all(b >= a - 1e-9 for a, b in zip(fractions, fractions[1:]))
    names = " ".join(s for _, s in calls)
    for word in ("reading EMG", "stage 1", "stage 2", "stage 3"):
        assert word in names


def test_validation_throws_are_scored_per_stage(solved, tmp_path):
    """One r^2 per validation throw and stage; each equals a fresh simulation of that throw."""
    result, _ = solved
    assert result.calibration_labels == ["2m_1"] and result.validation_labels == ["2m_2", "2m_3"]
    assert set(result.r2_validation) == {"parameters", "coefficients"}
    for per_dof in result.r2_validation.values():
        assert set(per_dof) == set(result.dofs) and all(len(v) == 2 for v in per_dof.values())
    # independent check: simulate throw 2m_3 with the result's parameters and its own recorded C(t)
    from synergy_addon.character.muscles import muscles_for
    from synergy_addon.solve.inputs import Inputs as _Inputs
    from synergy_addon.solve.throws import Throws as _Throws

    c = result.config
    fitted = result.stages["parameters"].muscles
    inputs = _Inputs(None, muscles_for(result.muscles), None, None, [tuple(w) for w in c.trials.windows])
    from synergy_addon.character.skeleton import build_skeleton
    from synergy_addon.pipeline import read_pipeline_motion

    inputs.skeleton = build_skeleton(c.subject.height_m, c.subject.mass_kg)
    inputs.motion = read_pipeline_motion(c, inputs.skeleton)
    trials = type("T", (), {"rate_hz": result.envelope_rate_hz, "labels": result.trial_labels})()
    trials.coefficients_of_trial = lambda C, i: C[
        :, result.trial_boundaries[i] : result.trial_boundaries[i + 1]
    ]
    trial = _Throws(c, inputs, trials, result.C_all).trial(2)
    trial.sim.set_muscles(fitted)
    q = trial.sim.run(synergies=result.W, coefficients=trial.coefficients, rate_hz=trial.rate_hz).muscle_q
    from synergy_addon.metrics import r_squared

    again = r_squared(q, trial.sim.target, result.dofs)
    for d in result.dofs:
        assert result.r2_validation["parameters"][d][1] == pytest.approx(again[d], abs=1e-9)
        assert result.r2_validation["parameters"][d][1] != pytest.approx(result.r2["parameters"][d], abs=1e-6)
    assert result.stage_status["parameters"]["status"] in ("converged", "budget", "stalled", "diverged")
    data = json.loads((write_results(result, tmp_path / "res", plots=False) / "results.json").read_text())
    assert data["r2_validation"]["coefficients"]["wrist_flexion_r"] == pytest.approx(
        result.r2_validation["coefficients"]["wrist_flexion_r"]
    )
    assert data["validation"]["validated"] == ["2m_2", "2m_3"]
    assert set(data["joint_parameters"]["elbow_flexion_r"]) >= {
        "damping",
        "stiffness",
        "spring_angle",
        "initial",
    }


def test_a_validation_window_outside_the_motion_is_named():
    c = short_config()
    c.trials.motion_offset_s = 23.5  # window 3 then ends past the motion's last frame
    c.trials.validate = [3]
    with pytest.raises(ConfigError) as info:
        run_pipeline(c)
    assert info.value.field == "trials.validate" and "window 3" in str(info.value)
    assert "motion (" in str(info.value)


def test_results_folder(solved, tmp_path):
    result, _ = solved
    out = write_results(result, tmp_path / "res")
    data = json.loads((out / "results.json").read_text())
    assert set(data["r2"]) == {"raw", "parameters", "coefficients"}
    assert data["r2"]["coefficients"]["elbow_flexion_r"] == pytest.approx(
        result.stages["coefficients"].r2["elbow_flexion_r"]
    )
    assert data["paper_r2"]["2-synergy"]["parameters"]["shoulder_flexion_r"] == 0.8939
    assert data["paper_r2"]["2-synergy"]["coefficients"]["wrist_flexion_r"] == 0.6746
    assert data["synergies"]["muscles"] == result.muscles
    np.testing.assert_allclose(data["synergies"]["W"], result.W)
    p = data["parameters"]["biceps"]
    assert set(p) >= {"F_o", "l_mr", "r", "qr", "initial", "optimised"}
    assert p["initial"]["F_o"] == pytest.approx(624.3)  # Holzbaur 2005, BIClong
    assert set(data["timings_s"]) >= {"extraction", "raw", "parameters", "coefficients"}
    for name in (
        "q.csv",
        "coefficients.csv",
        "activations_raw.csv",
        "activations_coefficients.csv",
        "model.xml",
        "controls.csv",
        "config.toml",
        "fig05_synergies.png",
        "fig07_raw.png",
        "fig08_parameters.png",
        "fig09_coefficients_motion.png",
        "fig10_coefficients_before_after.png",
        "fig11_cross_correlation.png",
    ):
        assert (out / name).is_file(), name
    # the figures are drawn, not only written: each has ink, and two stages' figures differ
    from goldens import FAILED_PIXELS_ALLOWED, image_difference, ink, read_png

    figures = {p.name: read_png(p) for p in out.glob("fig*.png")}
    assert len(figures) >= 6
    assert min(ink(image) for image in figures.values()) > 0.01  # 0.04 to 0.15 when written
    assert image_difference(figures["fig07_raw.png"], figures["fig08_parameters.png"]) > FAILED_PIXELS_ALLOWED
    # negative control: a blank canvas of the same size has none
    assert ink(np.ones_like(figures["fig07_raw.png"])) == 0.0
    with open(out / "q.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:2] == ["time_s", "q_d:shoulder_flexion_r (deg)"]
    assert len(rows) - 1 == result.target.shape[1]
    assert float(rows[1][1]) == pytest.approx(np.rad2deg(result.target[0, 0]), rel=1e-8)
    # the written config loads back to the same config
    assert load_config(out / "config.toml").solve == result.config.solve
    # the MJCF loads in plain MuJoCo and replays the final stage from its controls
    import mujoco

    from synergy_addon.character.simulate import replay

    model = mujoco.MjModel.from_xml_path(str(out / "model.xml"))
    controls = np.loadtxt(out / "controls.csv", delimiter=",", skiprows=1)
    assert controls.shape[1] - 1 == model.nu
    state = np.genfromtxt(out / "initial_state.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert list(state["joint"]) == [model.joint(i).name for i in range(model.njnt)]
    qpos = replay(model, state["qpos"], state["qvel"], controls[:, 1:])
    last = result.stages["coefficients"]
    rows = [list(state["joint"]).index(d) for d in result.dofs]
    err = np.rad2deg(np.abs(qpos[:, rows].T - last.q[:, : qpos.shape[0]])).max()
    print(f"plain MuJoCo replay of model.xml: worst difference {err:.2e} deg")
    assert err < 1e-3
    # a second write into the same non-empty folder is refused unless asked
    with pytest.raises(InputError, match="not empty"):
        write_results(result, out)
    write_results(result, out, overwrite=True, plots=False)
    assert not (out / "fig05_synergies.png").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_same_seed_same_result_on_one_and_two_threads(monkeypatch):
    from synergy_addon.character.rollouts import default_threads

    results = []
    for cores in (1, 2):
        monkeypatch.setenv("SYNERGY_THREADS", str(cores))
        assert default_threads() == cores  # the solve below really runs on this many rollout threads
        c = short_config(stages=["raw", "parameters"], parameter_evaluations=60)
        c.trials.validate_stages = ["parameters"]
        results.append(run_pipeline(c))
    a, b = results
    for stage in a.r2:
        np.testing.assert_allclose(list(a.r2[stage].values()), list(b.r2[stage].values()), rtol=0, atol=1e-9)
    for d in a.dofs:
        np.testing.assert_allclose(
            a.r2_validation["parameters"][d], b.r2_validation["parameters"][d], atol=1e-9
        )
    np.testing.assert_array_equal(a.W, b.W)
    assert a.stages["parameters"].n_evaluations > 16  # the fit ran, so there was something to differ


def test_a_failing_write_leaves_no_output_folder(solved, tmp_path, monkeypatch):
    import synergy_addon.report as report

    result, _ = solved

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(report, "write_figures", broken)
    with pytest.raises(RuntimeError):
        write_results(result, tmp_path / "res")
    assert list(tmp_path.iterdir()) == []


def test_a_failing_solve_leaves_no_output_folder(tmp_path, capsys):
    c = short_config()
    c.emg.muscles = {**c.emg.muscles, "biceps": "Bicep"}
    cfg = tmp_path / "bad.toml"
    save_config(c, cfg)
    out = tmp_path / "out"
    assert main(["solve", str(cfg), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "Bicep" in err and "Did you mean 'Biceps'?" in err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.toml"]


def test_cancel_stops_between_steps():
    token = CancelToken()
    seen = []

    def progress(f, s):
        seen.append(s)
        if "stage 1" in s:
            token.cancel()

    with pytest.raises(Cancelled):
        run_pipeline(short_config(), progress=progress, cancel=token)
    assert not any("stage 3" in s for s in seen)


def test_windows_outside_the_recording():
    c = short_config()
    c.trials.windows = [(0.4, 2.0), (29.0, 31.0)]
    c.trials.names = []
    with pytest.raises(ConfigError) as info:
        run_pipeline(c)
    assert info.value.field == "trials.windows" and "29.6" in str(info.value)


def test_a_dof_the_file_lacks_is_named_with_candidates():
    c = short_config()
    c.motion.dofs = {"elbow_flexion_r": "elbow_flex"}
    with pytest.raises(InputError) as info:
        run_pipeline(c)
    assert "elbow_flex" in str(info.value) and "elbow_flexion_r" in str(info.value)


def test_a_dof_or_muscle_the_model_lacks():
    base = short_config()
    c = loads_config("[motion.dofs]\nelbw_flexion_r = 'x'\n")
    c.emg, c.trials, c.motion.file = base.emg, base.trials, base.motion.file
    with pytest.raises(ConfigError, match="Did you mean 'elbow_flexion_r'"):
        run_pipeline(c)


def test_solve_command_prints_the_table_beside_the_paper(tmp_path, capsys):
    c = short_config(stages=["raw"])
    cfg = tmp_path / "solve.toml"
    save_config(c, cfg)
    out = tmp_path / "out"
    assert main(["solve", str(cfg), "--out", str(out), "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "raw synergies" in text and str(out) in text
    assert (out / "results.json").is_file()
    assert PAPER_R2["2-synergy"]["coefficients"]["elbow_flexion_r"] == 0.9489


def test_a_second_synergy_model_is_solved_beside(tmp_path):
    c = short_config(parameter_evaluations=16, coefficient_iterations=1)
    c.synergies.compare_n = [3]
    result = run_pipeline(c)
    comp = result.comparisons[3]
    assert np.asarray(comp["W"]).shape == (6, 3)
    assert comp["vaf"] > result.vaf  # more synergies explain more
    assert set(comp["r2"]) == {"parameters", "coefficients"}
    assert set(comp["r2"]["coefficients"]) == set(result.dofs)
    assert len(comp["cross_correlation"]["synergies"]) == 3
    out = write_results(result, tmp_path / "res")
    data = json.loads((out / "results.json").read_text())
    assert set(data["comparisons"]["3"]["r2"]) == {"parameters", "coefficients"}
    from goldens import ink, read_png

    assert ink(read_png(out / "fig12_cross_correlation_3.png")) > 0.01  # drawn, not only written


def test_demo_command_replaces_its_previous_result_only(tmp_path, capsys):
    cfg = tmp_path / "short.toml"
    save_config(short_config(stages=["raw"]), cfg)
    out = tmp_path / "demo"
    for _ in range(2):  # the second run replaces the first
        assert main(["demo", "--out", str(out), "--config", str(cfg), "--no-plots"]) == 0
    assert (out / "results.json").is_file()
    other = tmp_path / "photos"
    other.mkdir()
    (other / "holiday.jpg").write_bytes(b"")
    assert main(["demo", "--out", str(other), "--config", str(cfg)]) == 1
    assert "does not hold a previous result" in capsys.readouterr().err
    assert [p.name for p in other.iterdir()] == ["holiday.jpg"]


def test_motion_from_the_bvh_equals_the_mot(solved):
    import warnings

    result, _ = solved
    c = short_config(stages=["raw"])
    c.motion.file = SAMPLES / "throwing" / "throwing.bvh"
    c.motion.format = "auto"
    # the Blender panel names each DoF's bone in [motion.dofs]; other bones are guessed
    c.motion.dofs = {
        "shoulder_flexion_r": "humerus_r",
        "elbow_flexion_r": "radius_r",
        "wrist_flexion_r": "hand_r",
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from_bvh = run_pipeline(c)
    np.testing.assert_allclose(np.rad2deg(from_bvh.target), np.rad2deg(result.target), atol=0.01)


def test_an_unstable_raw_stage_is_reported_and_the_adaptation_goes_on(monkeypatch):
    from synergy_addon.character.simulate import Simulator
    from synergy_addon.errors import SolverError

    original = Simulator.run
    calls = {"n": 0}

    def unstable_first(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 1:
            raise SolverError("the simulation became unstable at t = 0.812 s on 'shoulder_flexion_r'")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Simulator, "run", unstable_first)
    with pytest.raises(SolverError, match="0.812 s on 'shoulder_flexion_r'"):
        run_pipeline(short_config(stages=["raw"]))
    calls["n"] = 0
    with pytest.warns(UserWarning, match="stage 1"):
        result = run_pipeline(short_config(stages=["raw", "parameters"], parameter_evaluations=8))
    assert "raw" not in result.stages and "parameters" in result.stages
    assert any("0.812 s" in note for note in result.notes)


@pytest.fixture(scope="module")
def reference_config(tmp_path_factory):
    """A reference arm of the TEST seeds (never used to choose a constant), 3 throws."""
    from synergy_addon.testing.reference import TEST_SEED, reference_arm, write_reference

    arm = reference_arm(TEST_SEED, 0).with_throws(3)
    return write_reference(arm, tmp_path_factory.mktemp("reference") / arm.name)


def test_an_arm_never_tuned_on_is_reproduced_and_a_crippled_solve_is_not(reference_config):
    """An independent reference arm: r^2 >= 0.7 on every DoF after stage 2 and >= 0.8 after C(t)
    (the raw synergies are far below 0). The bounds are loose guards chosen on the TUNING arms
    (their worst DoF: 0.73 after stage 2, 0.98 after C(t)); the family's figures are
    bench_generalisation's. With 10 simulations in stage 2 and one C(t) iteration both fail."""
    import warnings

    def solve(**solve_options):
        c = load_config(reference_config)
        c.trials.validate_stages = []
        for key, value in solve_options.items():
            setattr(c.solve, key, value)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return run_pipeline(c)

    def worst(result, stage):
        return min(result.r2[stage].values())

    good = solve()
    assert worst(good, "parameters") >= 0.7 and worst(good, "coefficients") >= 0.8, good.r2
    assert good.stage_status["parameters"]["status"] in ("converged", "budget"), good.stage_status
    # negative control: 10 simulations in stage 2 and one C(t) iteration miss both bounds
    crippled = solve(parameter_evaluations=10, coefficient_iterations=1)
    assert worst(crippled, "parameters") < 0.7 and worst(crippled, "coefficients") < 0.8, crippled.r2
    assert crippled.stage_status["parameters"]["status"] == "budget"
