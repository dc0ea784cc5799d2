"""The reference-arm family (synergy_addon.testing.reference): deterministic, varied, readable,
physically consistent, in range, and solvable through the pipeline (TEST seeds only).

Every threshold has a negative control run beside it: a crippled arm (wrong
activation time constants), a parameter pushed out of its range, a motion
shifted out of the joint ranges, and a solve whose stage-2 budget is 10
simulations.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from synergy_addon.testing.reference import (
    EVALUATION_SEED,
    TEST_SEED,
    TUNING_SEED,
    reference_arm,
    reference_family,
    write_reference,
)
from synergy_addon.testing.reference.physics import DOFS, parameter_violations

# Short arms keep the suite fast: the first two throws of an arm (both 2 m).
N_SHORT = 2
REPLAY_S = 2.0  # the replays cover the lead-in and the first throw
# Tolerances (degrees): the arm replaying its own coefficients from the files at
# 2 kHz instead of 1 kHz, against the .mot (10 significant digits).
REPLAY_TOL_DEG = 0.05


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> tuple:
    arm = reference_arm(TEST_SEED, 0).with_throws(N_SHORT)
    folder = tmp_path_factory.mktemp("ref") / arm.name
    return arm, write_reference(arm, folder)


def test_seed_sets_are_distinct_and_documented():
    assert len({TUNING_SEED, EVALUATION_SEED, TEST_SEED}) == 3
    a, b = reference_arm(TUNING_SEED, 0), reference_arm(TEST_SEED, 0)
    assert a.parameters != b.parameters


def test_family_varies_within_its_ranges():
    family = reference_family(6, seed=TEST_SEED)
    assert [arm.index for arm in family] == list(range(6))
    for arm in family:
        assert parameter_violations(arm.parameters) == [], arm.name
    forces = np.array([arm.parameters.max_isometric_force for arm in family])
    assert np.all(np.ptp(forces, axis=0) > 0), "every muscle's force differs between arms"
    assert len({arm.parameters.tau_act for arm in family}) == 6
    # negative control: a force 3x the literature's is named
    bad = replace(
        family[0].parameters, max_isometric_force=(3 * 1142.6, *family[0].parameters.max_isometric_force[1:])
    )
    assert any("deltoid_anterior max_isometric_force" in s for s in parameter_violations(bad))
    bad = replace(family[0].parameters, tau_act=0.2)
    assert parameter_violations(bad)


def test_same_seed_same_bytes(tmp_path, written):
    arm, config = written
    again = write_reference(reference_arm(TEST_SEED, 0).with_throws(N_SHORT), tmp_path / "again")
    for path in config.parent.iterdir():
        assert path.read_bytes() == (again.parent / path.name).read_bytes(), path.name
    other = reference_arm(TEST_SEED, 1)
    assert other.parameters != arm.parameters


def test_files_are_generated_and_accepted_by_the_readers(written):
    from synergy_addon.character.skeleton import build_skeleton
    from synergy_addon.config import load_config
    from synergy_addon.pipeline import read_pipeline_emg, read_pipeline_motion

    arm, path = written
    for f in path.parent.iterdir():
        assert "GENERATED" in f.read_text(encoding="utf-8")[:400], f.name
    config = load_config(path)
    assert len(config.trials.windows) == N_SHORT and len(config.trials.names) == N_SHORT
    emg = read_pipeline_emg(config)
    assert emg.rate_hz == pytest.approx(1000.0) and emg.channels == list(config.emg.muscles)
    assert emg.duration_s == pytest.approx(arm.duration_s, abs=0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        motion = read_pipeline_motion(config, build_skeleton())
    assert set(DOFS) <= set(motion.names) and motion.rate_hz == pytest.approx(100.0)
    truth = json.loads((path.parent / "ground_truth.json").read_text())
    assert truth["generated"] is True and truth["parameters"]["tau_act"] == arm.parameters.tau_act


def _replay_from_files(arm, folder: Path, **time_constants) -> tuple[np.ndarray, np.ndarray]:
    """The arm driven by the C(t) and W of its files at 2 kHz, and the .mot's angles (degrees, 100 Hz)."""
    from synergy_addon.io.opensim import read_opensim_table

    truth = json.loads((folder / "ground_truth.json").read_text())
    table = np.loadtxt(folder / "ground_truth_coefficients.csv", delimiter=",", comments="#", skiprows=2)
    u = np.asarray(truth["synergies"]["W"]) @ table[: int(REPLAY_S * 100), 1:3].T
    q = np.rad2deg(arm.replay(u, sim_rate_hz=2000.0, **time_constants)[:, ::20])
    _, _, values, _ = read_opensim_table(folder / "motion.mot")
    n = min(q.shape[1], values.shape[0])
    return q[:, :n], values[:n].T


def test_replaying_its_coefficients_reproduces_the_motion(written):
    arm, path = written
    q, recorded = _replay_from_files(arm, path.parent)
    assert np.abs(q - recorded).max() < REPLAY_TOL_DEG
    assert np.ptp(recorded, axis=1).min() > 5.0, "every DoF moves"
    # negative control: the same arm with other activation time constants does not
    p = arm.parameters
    q_bad, _ = _replay_from_files(arm, path.parent, tau_act=3 * p.tau_act, tau_deact=3 * p.tau_deact)
    assert np.abs(q_bad - recorded).max() > REPLAY_TOL_DEG * 20


def test_motion_stays_in_the_characters_joint_ranges(written):
    from synergy_addon.character.skeleton import build_skeleton

    arm, _ = written
    sk = build_skeleton()
    ranges = np.array([sk.dof(d).range_rad for d in DOFS])

    def inside(q: np.ndarray) -> bool:
        return bool(np.all((q.min(axis=1) >= ranges[:, 0]) & (q.max(axis=1) <= ranges[:, 1])))

    q = arm.recording["q"]
    assert inside(q)
    assert not inside(q + np.deg2rad([0.0, -60.0, 0.0])[:, None])  # negative control: elbow hyperextended


def _solve(path: Path, **solve):
    from synergy_addon.config import load_config
    from synergy_addon.pipeline import run_pipeline

    config = load_config(path)
    config = replace(config, solve=replace(config.solve, **solve))
    if hasattr(config.trials, "validate_stages"):  # the validation throws are not what this checks
        config = replace(config, trials=replace(config.trials, validate_stages=[]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_pipeline(config)


# The cheap budget of the end-to-end check, and what it must reach after C(t): mean r^2 over
# the three DoF. The budget was chosen on the short TUNING arms 00 to 07 (family seed 0, their
# first two throws) with `tests/budget_sweep.py short`, solved exactly as here (17 December
# 2026): the cheapest budget tried whose worst mean after C(t) stays 0.1 above the bound.
# 200 simulations, 3 C(t) iterations, no restarts: 0.990, 0.999, 0.884, 0.993, 0.999, 0.995,
# 0.934, 0.999; with the 2 restarts 0.930 at worst, but arms 00, 02 and 06 then take 3 times as
# long; 150 without restarts: 0.801 at worst; 100 and 3 with restarts: 0.615 at worst; 400 and
# 6 (the budget before, chosen on this TEST arm): 0.995 or more.
CHEAP = {"parameter_evaluations": 200, "coefficient_iterations": 3, "parameter_restarts": 0}
END_TO_END_MEAN_R2 = 0.75


def test_a_test_arm_solves_through_the_pipeline(written):
    _, path = written
    res = _solve(path, **CHEAP)
    mean = {s: float(np.mean(list(r.values()))) for s, r in res.r2.items()}
    assert mean["coefficients"] >= END_TO_END_MEAN_R2
    assert mean["coefficients"] > mean["raw"]
    # negative control: a stage-2 budget of 10 simulations does not reach it
    crippled = _solve(path, **{**CHEAP, "parameter_evaluations": 10, "coefficient_iterations": 1})
    crippled_mean = float(np.mean(list(crippled.r2["coefficients"].values())))
    assert crippled_mean < END_TO_END_MEAN_R2
    print("end to end, mean r^2:", mean, "crippled, after C(t):", crippled_mean)


# Stage 2 calibrated on the first throw to each distance (the arm config's
# `calibrate`) must hold on throws it never saw: the target, median
# r^2 >= 0.90 per DoF with the recorded C(t), checked here on a TEST arm.
VALIDATION_MEDIAN_R2 = 0.90
VALIDATE = [1, 7, 13]  # the second throw to each distance
# Stage 2's budget here is the released default (1500 simulations, 2 restarts), whose figures
# are the benchmark's on the EVALUATION arms. A smaller one was looked for on the TUNING arms
# (family seed 0) with `tests/budget_sweep.py whole`, solved exactly as below (loaded machine,
# 17 December 2026). At 300 simulations every tuning arm passes; worst validation medians of
# arms 00 to 15: 0.980, 0.933, 0.955, 0.988, 0.955, 0.989, 0.991, 0.975, 0.994, 0.981, 0.980,
# 0.990, 0.928, 0.973, 0.961, 0.948 (arm 13 by a restart from the design; arm 01 converges at
# 0.933 with 450). At 200 arms 02 and 04 fall to 0.925 and 0.926. This TEST arm does not hold
# at 300 (shoulder 0.20, elbow 0.88), so 300 is not enough for every arm and the test keeps
# the default.


@pytest.fixture(scope="module")
def whole_arm(tmp_path_factory) -> Path:
    arm = reference_arm(TEST_SEED, 0)
    return write_reference(arm, tmp_path_factory.mktemp("whole") / arm.name)


def _validated(path: Path, **solve) -> dict[str, float]:
    from synergy_addon.config import load_config
    from synergy_addon.pipeline import run_pipeline

    config = load_config(path)
    assert config.trials.calibrate == [0, 6, 12], "the generated config calibrates on one throw per distance"
    config = replace(
        config,
        solve=replace(config.solve, stages=["raw", "parameters"], **solve),
        trials=replace(config.trials, validate=VALIDATE, validate_stages=["parameters"]),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_pipeline(config)
    assert len(res.validation_labels) == len(VALIDATE)
    return {d: float(np.median(v)) for d, v in res.r2_validation["parameters"].items()}


def test_calibrated_parameters_hold_on_throws_not_fitted(whole_arm):
    median = _validated(whole_arm)
    assert min(median.values()) >= VALIDATION_MEDIAN_R2, median
    # negative controls: the literature parameters (a stage-2 budget of 10 simulations) do not,
    crippled = _validated(whole_arm, parameter_evaluations=10)
    assert min(crippled.values()) < VALIDATION_MEDIAN_R2, crippled
    # and without its restarts from the design this arm's fit stays in a local minimum
    # (shoulder r^2 0.75 on the calibration throws)
    one_run = _validated(whole_arm, parameter_restarts=0)
    assert min(one_run.values()) < VALIDATION_MEDIAN_R2, one_run
    print("validation medians:", median, "crippled:", crippled, "no restarts:", one_run)
