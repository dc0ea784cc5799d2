"""The generated MuJoCo model: kinematics, muscle geometry and force, file output."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from synergy_addon.character.mjcf import (
    actuator_names,
    apply_muscle_parameters,
    build_mjcf,
    build_model,
    compile_model,
    muscle_length_range,
    write_mjcf,
)
from synergy_addon.character.muscles import hill_force, muscles_for, paper_arm_muscles
from synergy_addon.character.skeleton import build_skeleton, segment_poses
from synergy_addon.errors import InputError


@pytest.fixture(scope="module")
def character():
    sk, ms = build_skeleton(), paper_arm_muscles()
    model, xml = build_model(sk, ms)
    return sk, ms, model, xml


def test_structure(character):
    sk, ms, model, _ = character
    assert model.nbody == 22  # world + 21 segments
    assert model.nv == 33 and model.ntendon == 6
    assert model.nu == 6 + 30
    names = [model.actuator(i).name for i in range(model.nu)]
    assert names == actuator_names(sk, ms)
    assert names[:6] == ms.names and names[6] == "drive_pelvis_tx"
    assert model.opt.timestep == pytest.approx(0.001)
    # only the muscle DoF are limited
    limited = {model.joint(i).name for i in range(model.njnt) if model.jnt_limited[i]}
    assert limited == set(ms.dofs)


def test_kinematics_agree_with_numpy(character):
    sk, _, model, _ = character
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, sk.n_dofs)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        poses = segment_poses(sk, q)
        for name, (origin, rot) in poses.items():
            assert np.abs(data.body(name).xpos - origin).max() < 1e-9
            assert np.abs(data.body(name).xmat.reshape(3, 3) - rot).max() < 1e-9
    # the model's total mass is the subject's
    assert model.body_subtreemass[0] == pytest.approx(72.0)


def test_muscle_geometry_and_force_match_equations(character):
    sk, ms, model, _ = character
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-0.3, 1.5, sk.n_dofs)
        qdot = rng.uniform(-3, 3, sk.n_dofs)
        act = rng.uniform(0, 1, 6)
        data.qpos[:], data.qvel[:] = q, qdot
        data.ctrl[:] = 0
        data.ctrl[:6] = act
        mujoco.mj_forward(model, data)
        for i, m in enumerate(ms.muscles):
            j = sk.dof_index(m.dof)
            assert data.ten_length[i] == pytest.approx(-m.moment_arm * q[j])  # eq. 10 up to a constant
            assert data.ten_velocity[i] == pytest.approx(-m.moment_arm * qdot[j])  # eq. 13
            expected = hill_force(ms, i, act[i], q[j], qdot[j])
            assert -data.actuator_force[i] == pytest.approx(float(expected), rel=1e-9, abs=1e-9)
        # eq. 5: the generalised muscle force on each DoF is sum r F
        for dof in ms.dofs:
            j = sk.dof_index(dof)
            torque = sum(ms.muscles[i].moment_arm * -data.actuator_force[i] for i in ms.on(dof))
            assert data.qfrc_actuator[model.joint(dof).dofadr[0]] == pytest.approx(torque, rel=1e-9, abs=1e-9)


def test_length_range_is_explicit(character):
    _, ms, model, _ = character
    for i, m in enumerate(ms.muscles):
        lr = muscle_length_range(m)
        assert model.actuator_lengthrange[i] == pytest.approx(lr)
        # L0 = l_o: the range spans (1.6 - 0.5) optimal fibre lengths
        assert lr[1] - lr[0] == pytest.approx(1.1 * m.optimal_fiber_length)


def _at_pose(model, activation: float = 0.0):
    """MjData after mj_forward at q = 0.4, qdot = -0.7 with the muscles at ``activation``."""
    d = mujoco.MjData(model)
    d.qpos[:] = 0.4
    d.qvel[:] = -0.7
    d.ctrl[:6] = activation
    mujoco.mj_forward(model, d)
    return d


def test_parameters_in_place_equal_rebuild(character):
    sk, ms, model, _ = character
    new = ms.with_parameters(
        ms.array("max_isometric_force") * 1.3,
        ms.array("optimal_fiber_length") * 0.9,
        ms.array("moment_arm") * 1.2,
        ms.array("rest_angle") + 0.2,
    )
    edited = compile_model(build_mjcf(sk, ms))
    apply_muscle_parameters(edited, new)
    rebuilt = compile_model(build_mjcf(sk, new))
    forces = [_at_pose(m, activation=0.5).qfrc_actuator.copy() for m in (edited, rebuilt)]
    assert forces[0] == pytest.approx(forces[1], rel=1e-13, abs=1e-12)
    assert np.abs(forces[0]).max() > 1.0


def test_passive_joints_in_place_equal_rebuild(character):
    """Damping, stiffness and spring angle: written into the MJCF, or set in place, act the same."""
    sk, ms, _, _ = character
    passive = ms.with_passive([0.8, 0.3, 0.05], [4.0, 1.0, 0.2], [0.5, 1.2, -0.1])
    edited = compile_model(build_mjcf(sk, ms))
    apply_muscle_parameters(edited, passive)
    rebuilt = compile_model(build_mjcf(sk, passive))
    torques = [_at_pose(m).qfrc_passive.copy() for m in (edited, rebuilt)]
    assert torques[0] == pytest.approx(torques[1], rel=1e-13, abs=1e-12)
    dof = rebuilt.joint("elbow_flexion_r").dofadr[0]
    # -d qdot - k (q - q_s) on the elbow: 0.3 * 0.7 - 1.0 * (0.4 - 1.2)
    assert torques[1][dof] == pytest.approx(0.3 * 0.7 + 0.8, rel=1e-12)
    # negative control: the literature character has none
    assert _at_pose(compile_model(build_mjcf(sk, ms))).qfrc_passive[dof] == 0.0


def test_written_file_loads_in_plain_mujoco(tmp_path, character):
    sk, ms, model, _ = character
    path = write_mjcf(tmp_path / "character.xml", sk, ms)
    loaded = mujoco.MjModel.from_xml_path(str(path))
    assert (loaded.nq, loaded.nu, loaded.ntendon) == (model.nq, model.nu, model.ntendon)
    assert loaded.actuator_biasprm == pytest.approx(model.actuator_biasprm)
    assert not list(tmp_path.glob("*.tmp"))


def test_four_muscles_on_two_dofs_and_bad_tables():
    sk = build_skeleton()
    four = muscles_for(["deltoid_anterior", "deltoid_posterior", "biceps", "triceps_long"])
    model, _ = build_model(sk, four)
    assert model.nu == 4 + 31
    with pytest.raises(InputError, match="elbow_flex_r"):
        build_mjcf(sk, muscles_for(["biceps"], dofs={"biceps": "elbow_flex_r"}))
    with pytest.raises(InputError, match="rotational"):
        build_mjcf(sk, muscles_for(["biceps"], dofs={"biceps": "pelvis_tx"}))
