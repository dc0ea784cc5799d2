"""The generated MuJoCo model: kinematics, muscle geometry and force, file output."""

from __future__ import annotations

import datetime
import re

import mujoco
import numpy as np
import pytest
from goldens import GOLDEN, UPDATE

from synergy_addon.character.mjcf import (
    actuator_names,
    apply_muscle_parameters,
    build_mjcf,
    build_model,
    build_spec,
    compile_model,
    compile_spec,
    default_drive_gains,
    muscle_length_range,
    spec_to_mjcf,
    write_mjcf,
)
from synergy_addon.character.muscles import hill_force, muscles_for, paper_arm_muscles
from synergy_addon.character.simulate import reduced_skeleton
from synergy_addon.character.skeleton import build_skeleton, segment_poses
from synergy_addon.errors import InputError, SolverError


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


# ---- the MjSpec model against the golden models of the former f-string builder ----------

ARM4 = ["deltoid_anterior", "deltoid_posterior", "biceps", "triceps_long"]


def _golden_configs() -> dict:
    """name -> (skeleton, muscles, timestep) of tests/golden/mjcf_<name>.xml, each with its drive gains."""
    sk, ms = build_skeleton(), paper_arm_muscles()
    passive = ms.with_passive([0.8, 0.3, 0.05], [4.0, 1.0, 0.2], [0.5, 1.2, -0.1])
    lifting, four = build_skeleton(1.70, 65.0), muscles_for(ARM4)
    return {
        # build_model: full body, the paper's six muscles, drive gains
        "full_paper": (sk, ms, 0.001),
        # the simulator's reduced arm chain, passive joints, a 2 ms step
        "reduced_paper_passive": (reduced_skeleton(sk, ms.dofs), passive, 0.002),
        # the arm-lifting solve: 1.70 m / 65 kg, four muscles on two DoF, reduced
        "lifting_reduced_four": (reduced_skeleton(lifting, four.dofs), four, 0.001),
    }


def _spec_for(name: str):
    sk, ms, dt = _golden_configs()[name]
    return build_spec(sk, ms, timestep=dt, drive_gains=default_drive_gains(sk, ms))


def _model_arrays(model) -> dict[str, np.ndarray]:
    """Every array, count and name buffer of an MjModel, and of its opt/stat/vis structs."""
    out = {}
    for owner, prefix in ((model, ""), (model.opt, "opt."), (model.stat, "stat."), (model.vis, "vis.")):
        for name in dir(owner):
            if name.startswith("_") or (not prefix and name in ("opt", "stat", "vis")):
                continue
            try:
                value = getattr(owner, name)
            except Exception:  # accessors that need arguments
                continue
            if isinstance(value, bytes):
                out[prefix + name] = np.frombuffer(value, dtype=np.uint8)
            elif isinstance(value, (np.ndarray, int, float)):
                out[prefix + name] = np.asarray(value)
    return out


def _model_differences(a, b, rtol: float = 1e-12) -> list[str]:
    """What differs between two models: missing arrays, shapes, entries beyond ``rtol``."""
    aa, bb = _model_arrays(a), _model_arrays(b)
    out = [f"{k}: in one model only" for k in sorted(set(aa) ^ set(bb))]
    for k in sorted(set(aa) & set(bb)):
        x, y = aa[k], bb[k]
        if x.shape != y.shape:
            out.append(f"{k}: shape {x.shape} vs {y.shape}")
        elif x.dtype.kind in "fc":
            close = (x == y) | (np.abs(x - y) <= rtol * np.maximum(np.abs(x), np.abs(y)))
            bad = ~(close | (np.isnan(x) & np.isnan(y)))
            if bad.any():
                out.append(f"{k}: {int(bad.sum())} entries differ, by up to {np.nanmax(np.abs(x - y)):.3g}")
        elif not np.array_equal(x, y):
            out.append(f"{k}: differs")
    return out


def _golden_model(name: str, produced_by: str):
    path = GOLDEN / f"mjcf_{name}.xml"
    if UPDATE:
        header = f"<!-- golden MJCF for {produced_by}, written {datetime.date.today()}, MuJoCo {mujoco.__version__}; "
        header += "update on purpose with SYNERGY_UPDATE_GOLDEN=1 .venv/bin/python -m pytest tests/test_mjcf.py -->\n"
        path.write_text(header + spec_to_mjcf(_spec_for(name)), encoding="utf-8")
        pytest.skip(f"{path.name} rewritten from this run; review the diff and commit it")
    if not path.is_file():
        pytest.fail(f"no golden model {path}; create it with SYNERGY_UPDATE_GOLDEN=1 and commit it")
    return mujoco.MjModel.from_xml_path(str(path)), path.read_text(encoding="utf-8")


@pytest.mark.parametrize("name", list(_golden_configs()))
def test_model_equals_the_golden_model(name):
    """The spec, compiled directly or through its MJCF text, is the golden model: every array within 1e-12."""
    golden, _ = _golden_model(name, f"tests/test_mjcf.py::test_model_equals_the_golden_model[{name}]")
    spec = _spec_for(name)
    arrays = _model_arrays(golden)
    # the comparison covers the whole model, names included, not a handful of fields
    assert len(arrays) > 400
    assert {"body_mass", "body_inertia", "jnt_stiffness", "dof_damping", "wrap_prm", "names"} <= set(arrays)
    assert {"actuator_gainprm", "actuator_biasprm", "actuator_lengthrange", "opt.timestep"} <= set(arrays)
    assert _model_differences(golden, compile_spec(spec)) == []
    assert _model_differences(golden, compile_model(spec_to_mjcf(spec))) == []


def test_a_changed_model_differs_from_the_golden_one():
    """Negative controls: one muscle's peak force 1e-9 larger, in the text or in the table, fails."""
    golden, text = _golden_model(
        "full_paper", "tests/test_mjcf.py::test_model_equals_the_golden_model[full_paper]"
    )
    match = re.search(r'name="biceps" [^>]*gainprm="0\.5 1\.6 ([0-9.]+) ', text)
    force = float(match.group(1))
    changed = text.replace(
        f'gainprm="0.5 1.6 {match.group(1)} ', f'gainprm="0.5 1.6 {force * (1 + 1e-9)!r} ', 1
    )
    differences = _model_differences(golden, compile_model(changed))
    assert differences and differences[0].startswith("actuator_gainprm: 1 entries differ")
    sk, ms, _ = _golden_configs()["full_paper"]
    stronger = ms.with_parameters(
        ms.array("max_isometric_force") * np.where(np.array(ms.names) == "biceps", 1 + 1e-9, 1.0),
        ms.array("optimal_fiber_length"),
        ms.array("moment_arm"),
        ms.array("rest_angle"),
    )
    rebuilt = compile_spec(build_spec(sk, stronger, drive_gains=default_drive_gains(sk, stronger)))
    assert [d.split(":")[0] for d in _model_differences(golden, rebuilt)] == [
        "actuator_biasprm",
        "actuator_gainprm",
    ]


def test_ball_on_the_spec_text_equals_the_ball_on_the_golden_text():
    """throw.ball adds the ball to the MJCF text: the same model on the golden text and on the new one."""
    from synergy_addon.throw.ball import BallSpec, add_ball

    _, text = _golden_model("lifting_reduced_four", "tests/test_mjcf.py::test_model_equals_the_golden_model")
    grip = np.array([0.047, 0.0, -0.1])
    on_golden, _ = add_ball(text, BallSpec(), grip)
    on_spec, _ = add_ball(spec_to_mjcf(_spec_for("lifting_reduced_four")), BallSpec(), grip)
    assert on_golden.nbody == 9 and on_golden.neq == 1
    assert _model_differences(on_golden, on_spec) == []


def test_spec_to_mjcf_refuses_what_it_cannot_write():
    spec = _spec_for("lifting_reduced_four")
    spec.add_tendon(name="spatial").wrap_site("nowhere")
    with pytest.raises(SolverError, match="spatial"):
        spec_to_mjcf(spec)
    spec = _spec_for("lifting_reduced_four")
    spec.add_equality(name="grip")
    with pytest.raises(SolverError, match="equalities"):
        spec_to_mjcf(spec)
