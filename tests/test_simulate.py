"""Synergy-driven forward dynamics: tracking, coupling, replay, instability, batches."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from synergy_addon.character.muscles import activation_dynamics, muscles_for
from synergy_addon.character.simulate import Character, Simulator, reduced_skeleton, replay
from synergy_addon.character.skeleton import build_skeleton
from synergy_addon.errors import InputError, SolverError
from synergy_addon.metrics import r_squared
from synergy_addon.recording import JointTrajectory
from synergy_addon.testing.generated import generated_throw


@pytest.fixture(scope="module")
def throw():
    return generated_throw()


@pytest.fixture(scope="module")
def sim(throw):
    return Simulator(Character(throw.skeleton, throw.true_muscles), throw.motion)


def test_reduced_skeleton_keeps_the_arm_chain():
    sk = build_skeleton()
    red = reduced_skeleton(sk, ["shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r"])
    assert red.segment_names == ["pelvis", "torso", "clavicle_r", "humerus_r", "ulna_r", "radius_r", "hand_r"]
    assert red.n_dofs == 16


def test_driven_dofs_track_and_truth_reproduces(throw, sim):
    res = sim.run(synergies=throw.synergies, coefficients=throw.coefficients, rate_hz=throw.rate_hz)
    assert np.rad2deg(res.max_tracking_error) < 0.1
    driven = [
        i
        for i, d in enumerate(res.dof_names)
        if d not in res.muscle_dofs and d.startswith(("lumbar", "shoulder", "pro"))
    ]
    err = np.abs(res.q[driven] - res.target[driven]).max()
    assert np.rad2deg(err) < 0.1
    r2 = r_squared(res.muscle_q, res.muscle_target, res.muscle_dofs)
    assert min(r2.values()) > 0.999
    # the muscle DoF really move (more than 20 degrees each)
    assert np.all(np.ptp(res.muscle_q, axis=1) > np.deg2rad(20))
    # negative control: the literature muscles, not the ones that made the throw, miss the bound
    # (wrist r^2 about -3)
    other = Simulator(Character(throw.skeleton, throw.initial_muscles), throw.motion)
    res = other.run(synergies=throw.synergies, coefficients=throw.coefficients, rate_hz=throw.rate_hz)
    assert min(r_squared(res.muscle_q, res.muscle_target, res.muscle_dofs).values()) < 0.999


def test_reduced_equals_full_body(throw, sim):
    full = Simulator(Character(throw.skeleton, throw.true_muscles), throw.motion, reduced=False)
    assert full.model.nv == 33 and sim.model.nv == 16
    a = sim.run(synergies=throw.synergies, coefficients=throw.coefficients, rate_hz=throw.rate_hz)
    b = full.run(synergies=throw.synergies, coefficients=throw.coefficients, rate_hz=throw.rate_hz)
    assert np.rad2deg(np.abs(a.muscle_q - b.muscle_q).max()) < 0.05


def test_written_mjcf_replays_the_run(tmp_path, throw, sim):
    res = sim.run(synergies=throw.synergies, coefficients=throw.coefficients, rate_hz=throw.rate_hz)
    xml = sim.write_mjcf(tmp_path / "model.xml")
    csv = res.write_controls(tmp_path / "controls.csv")
    model = mujoco.MjModel.from_xml_path(str(xml))
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    header = csv.read_text().splitlines()[0].split(",")
    assert header[1:] == [model.actuator(i).name for i in range(model.nu)]
    qpos = replay(model, res.q[:, 0], res.qdot[:, 0], table[:, 1:])
    assert np.abs(qpos.T - res.q).max() < 1e-6


def test_batch_equals_single_runs(throw, sim):
    a = throw.synergies @ throw.coefficients
    batch = sim.run_batch(np.stack([a, 0.5 * a]), rate_hz=throw.rate_hz)
    assert batch.stable.all()
    single = sim.run(a * 0.5, rate_hz=throw.rate_hz)
    assert np.abs(batch.q[1] - single.muscle_q).max() < 1e-12
    models = sim.models_for([throw.true_muscles, throw.initial_muscles])
    by_model = sim.run_batch(a, models=models, rate_hz=throw.rate_hz)
    assert np.abs(by_model.q[0] - batch.q[0]).max() < 1e-12
    assert np.abs(by_model.q[1] - by_model.q[0]).max() > 0.05


def test_arm_feels_gravity_and_the_trunk():
    sk = build_skeleton()
    ms = muscles_for(["deltoid_anterior", "deltoid_posterior", "biceps", "triceps_long"])
    t = np.arange(51) / 100.0
    values = np.zeros((sk.n_dofs, t.size))
    values[sk.dof_index("pelvis_ty")] = sk.standing_pelvis_height
    values[sk.dof_index("shoulder_flexion_r")] = np.pi / 2
    values[sk.dof_index("elbow_flexion_r")] = 0.3
    still = JointTrajectory(sk.dof_names, 100.0, values)
    sim = Simulator(Character(sk, ms), still)
    res = sim.run(np.zeros((4, t.size)), rate_hz=100.0)
    shoulder = res.q[res.dof_names.index("shoulder_flexion_r")]
    # passive muscles cannot hold the arm out: gravity swings it down
    assert shoulder[-1] < np.pi / 2 - 0.3
    turning = values.copy()
    turning[sk.dof_index("lumbar_rotation")] = 1.2 * np.sin(2 * np.pi * t)
    res2 = Simulator(Character(sk, ms), JointTrajectory(sk.dof_names, 100.0, turning)).run(
        np.zeros((4, t.size)), rate_hz=100.0
    )
    # the same activations give another arm motion when the trunk turns
    assert np.abs(res2.muscle_q - res.muscle_q).max() > np.deg2rad(2)


def test_activation_dynamics_inside_the_simulation(throw):
    sim = Simulator(Character(throw.skeleton, throw.true_muscles), throw.motion, activation_dynamics=True)
    a = throw.synergies @ throw.coefficients
    steps = sim.muscle_controls(a, throw.rate_hz)
    plain = Simulator(Character(throw.skeleton, throw.true_muscles), throw.motion)
    manual = activation_dynamics(plain.muscle_controls(a, throw.rate_hz), 0.001, 0.001, 0.05, 0.05)
    assert np.abs(steps - manual).max() < 1e-12
    q1 = sim.run(a, rate_hz=throw.rate_hz).muscle_q
    q2 = plain.run(manual).muscle_q
    assert np.abs(q1 - q2).max() < 1e-12


def test_instability_names_time_and_dof(throw):
    strong = throw.true_muscles.with_parameters(max_isometric_force=np.full(6, 5e6))
    sim = Simulator(Character(throw.skeleton, strong), throw.motion, stop_s=0.5)
    a = np.zeros((6, 51))
    a[4] = 1.0  # wrist flexors alone, 5 MN
    with pytest.raises(SolverError, match=r"t = \d+\.\d{3} s.*'\w+'"):
        sim.run(a, rate_hz=100.0)
    batch = sim.run_batch(a[None], rate_hz=100.0)
    assert not batch.stable[0] and "t =" in batch.failure[0]


def test_bad_inputs(throw, sim):
    names = [n for n in throw.motion.names if n != "elbow_flexion_r"]
    rows = [throw.motion.names.index(n) for n in names]
    motion = JointTrajectory(names, throw.motion.rate_hz, throw.motion.values[rows], source="m.mot")
    with pytest.raises(InputError, match="elbow_flexion_r"):
        Simulator(Character(throw.skeleton, throw.true_muscles), motion)
    with pytest.raises(InputError, match="outside"):
        Simulator(Character(throw.skeleton, throw.true_muscles), throw.motion, stop_s=9.0)
    with pytest.raises(InputError, match="rows"):
        sim.run(np.zeros((5, 201)), rate_hz=100.0)
    with pytest.raises(InputError, match="cover"):
        sim.run(np.zeros((6, 50)), rate_hz=100.0)
    with pytest.raises(InputError, match="NaN"):
        sim.run(np.full((6, 201), np.nan), rate_hz=100.0)


def test_the_search_step_of_2_ms_agrees_with_1_ms(throw):
    """Stage 2's global search and stage 3's Jacobian simulate at 2 ms: checked against 1 ms here."""
    fine = Simulator(Character(throw.skeleton, throw.true_muscles), throw.motion, timestep=0.001)
    coarse = fine.with_muscles(throw.true_muscles, timestep=0.002)
    a = throw.synergies @ throw.coefficients
    q1 = fine.run(a, rate_hz=throw.rate_hz).muscle_q
    res2 = coarse.run(a, rate_hz=throw.rate_hz)
    q2 = res2.muscle_q
    assert res2.max_tracking_error < np.deg2rad(0.1)
    # every other 1 ms sample is a 2 ms sample
    n = min(q1[:, ::2].shape[1], q2.shape[1])
    dev = np.rad2deg(np.abs(q1[:, ::2][:, :n] - q2[:, :n])).max(axis=1)
    r2_fine = r_squared(q1, fine.target, fine.muscle_dofs)
    r2_coarse = r_squared(q2, coarse.target, coarse.muscle_dofs)
    print("2 ms vs 1 ms: max deviation (deg)", np.round(dev, 3), "r^2", r2_fine, r2_coarse)
    assert np.all(dev < 1.0)
    for d in fine.muscle_dofs:
        assert abs(r2_fine[d] - r2_coarse[d]) < 0.005
