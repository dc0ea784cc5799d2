"""The small parts of the simulator and the stages, each against a hand-made reference, and the log.

Every check also runs on a broken input (a zero-padded C(t), drive columns
first, a shifted target, a log level that is off) and must fail there.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import replace

import numpy as np
import pytest

from synergy_addon.adaptation import optimise_parameters
from synergy_addon.adaptation.objectives import fit_length
from synergy_addon.adaptation.results import PerDof, StageResult, log_result
from synergy_addon.character.drives import check_motion, recorded_targets, replay_window
from synergy_addon.character.muscles import paper_arm_muscles
from synergy_addon.character.rollouts import (
    batch_activation,
    clear_warnings,
    default_threads,
    raised_warnings,
    rollout_controls,
    to_steps,
)
from synergy_addon.character.simulate import Character, Simulator
from synergy_addon.character.skeleton import build_skeleton
from synergy_addon.errors import InputError
from synergy_addon.recording import JointTrajectory
from synergy_addon.testing.generated import generated_throw

# ---- C(t) to a simulator's length ----------------------------------------------------------


def _edge_padded(out: np.ndarray, c: np.ndarray) -> bool:
    """``out`` starts with ``c`` and every later column repeats ``c``'s last one."""
    t = c.shape[1]
    return bool(np.array_equal(out[:, :t], c) and np.all(out[:, t:] == c[:, -1:]))


def test_fit_length_pads_with_the_edge_value_and_crops_a_copy():
    c = np.arange(1.0, 13.0).reshape(2, 6)
    padded = fit_length(c, 9)
    assert padded.shape == (2, 9) and _edge_padded(padded, c)
    # negative control: a zero-padded copy fails the same check
    zeros = np.concatenate([c, np.zeros((2, 3))], axis=1)
    assert not _edge_padded(zeros, c)
    cropped = fit_length(c, 4)
    assert np.array_equal(cropped, c[:, :4])
    assert not np.shares_memory(cropped, c)  # a new array: editing it leaves the recorded C(t)
    assert np.shares_memory(c[:, :4], c)  # negative control: a slice would share it
    assert np.array_equal(fit_length(c, 6), c) and not np.shares_memory(fit_length(c, 6), c)


# ---- rollout controls and their interpolation ------------------------------------------------


def _rollout_layout_ok(control, muscle_steps, drive_ctrl) -> bool:
    """Controls ``(B, n, nm + nd)``: rollout b's step h holds its muscles', then the drives' values."""
    b, nm, n = muscle_steps.shape
    for k in range(b):
        for h in range(n):
            if not (np.array_equal(control[k, h, :nm], muscle_steps[k, :, h])
                    and np.array_equal(control[k, h, nm:], drive_ctrl[h])):  # fmt: skip
                return False
    return control.shape == (b, n, nm + drive_ctrl.shape[1])


def test_rollout_controls_put_the_muscles_first_then_the_drives():
    rng = np.random.default_rng(7)
    muscle_steps, drive_ctrl = rng.random((3, 4, 5)), rng.normal(size=(5, 2))
    control = rollout_controls(muscle_steps, drive_ctrl)
    assert _rollout_layout_ok(control, muscle_steps, drive_ctrl)
    # negative control: the drives first fails the same check
    swapped = np.concatenate([control[:, :, 4:], control[:, :, :4]], axis=2)
    assert not _rollout_layout_ok(swapped, muscle_steps, drive_ctrl)


def test_to_steps_interpolates_linearly_and_refuses_too_few_samples():
    ramp = np.array([[0.0, 1.0, 2.0, 3.0]])  # 10 Hz from 0.5 s: value = 10 (t - 0.5)
    time_s = 0.5 + np.arange(31) * 0.01
    steps = to_steps(ramp, time_s, 0.5, 10.0)
    np.testing.assert_allclose(steps[0], 10 * (time_s - 0.5), atol=1e-12)
    # negative control: the same samples read from the wrong start are not the ramp
    assert not np.allclose(to_steps(ramp, time_s, 0.45, 10.0)[0], 10 * (time_s - 0.5), atol=1e-6)
    with pytest.raises(InputError, match="do not cover"):
        to_steps(ramp[:, :2], time_s, 0.5, 10.0)


def test_batch_activation_gives_each_rollout_its_own_time_constants():
    muscles = paper_arm_muscles()
    rng = np.random.default_rng(3)
    one = rng.random((len(muscles.muscles), 200))
    sets = [muscles, replace(muscles, tau_act=0.02, tau_deact=0.09), muscles]
    batch = np.broadcast_to(one, (3, *one.shape)).copy()  # one excitation: filtered once per pair
    out = batch_activation(batch, 0.001, muscles, sets)
    for k, ms in enumerate(sets):
        alone = batch_activation(one[None], 0.001, ms, None)[0]
        np.testing.assert_allclose(out[k], alone, rtol=0, atol=1e-12)
    # negative control: rollout 1 with the first set's time constants differs
    assert np.abs(out[1] - batch_activation(one[None], 0.001, muscles, None)[0]).max() > 1e-3


def test_default_threads_read_the_environment(monkeypatch):
    monkeypatch.setenv("SYNERGY_THREADS", "3")
    assert default_threads() == 3
    monkeypatch.setenv("SYNERGY_THREADS", "many")
    with pytest.raises(InputError, match="SYNERGY_THREADS='many'"):
        default_threads()
    monkeypatch.delenv("SYNERGY_THREADS")
    assert 1 <= default_threads() <= 2


def test_raised_warnings_name_what_went_wrong_and_clear_resets_them():
    import mujoco

    xml = "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    model = mujoco.MjModel.from_xml_string(xml)
    datas = [mujoco.MjData(model), mujoco.MjData(model)]
    assert raised_warnings(datas) == []
    datas[1].warning[4].number = 2  # mjWARN_BADQVEL
    assert raised_warnings(datas) == ["bad qvel"]
    clear_warnings(datas)
    assert raised_warnings(datas) == []


# ---- what the drives replay ------------------------------------------------------------------


def _motion(skeleton, dofs, slope_rad_s: float) -> JointTrajectory:
    """A 100 Hz motion of ``dofs``: each a ramp of ``slope_rad_s`` from its standing angle."""
    t = np.arange(50) / 100.0
    standing = skeleton.standing_pose()
    values = np.array([standing[skeleton.dof_index(d)] + slope_rad_s * t for d in dofs])
    return JointTrajectory(list(dofs), 100.0, values, start_time_s=0.2)


def _is_ramp(q, qdot, qacc, q0, slope, time_s) -> bool:
    return bool(np.allclose(q, q0 + slope * (time_s - 0.2), atol=1e-9)
                and np.allclose(qdot, slope, atol=1e-7) and np.allclose(qacc, 0.0, atol=1e-5))  # fmt: skip


def test_recorded_targets_follow_the_recording_and_hold_what_it_lacks():
    skeleton = build_skeleton()
    dofs = ["elbow_flexion_r", "shoulder_flexion_r"]
    motion = _motion(skeleton, dofs, 0.8)
    start, time_s = replay_window(motion, 0.002, 0.25, 0.55)
    assert start == 0.25 and time_s.size == 151 and time_s[-1] == pytest.approx(0.55)
    names = [*dofs, "wrist_flexion_r"]
    q, qdot, qacc, missing = recorded_targets(motion, names, skeleton, time_s)
    standing = skeleton.standing_pose()
    q0 = standing[skeleton.dof_index("elbow_flexion_r")]
    assert _is_ramp(q[0], qdot[0], qacc[0], q0, 0.8, time_s)
    # negative control: the other slope is not this ramp
    assert not _is_ramp(q[0], qdot[0], qacc[0], q0, 0.9, time_s)
    assert missing == ["wrist_flexion_r"]
    assert np.all(q[2] == standing[skeleton.dof_index("wrist_flexion_r")]) and not qdot[2].any()


def test_bad_motions_are_named():
    skeleton = build_skeleton()
    motion = _motion(skeleton, ["elbow_flexion_r"], 0.5)
    with pytest.raises(InputError, match="no coordinate 'wrist_flexion_r'"):
        check_motion(motion, ["elbow_flexion_r", "wrist_flexion_r"])
    with pytest.raises(InputError, match="outside the motion"):
        replay_window(motion, 0.001, 0.0, 0.5)
    motion.values[0, 17] = np.nan
    with pytest.raises(InputError, match="not finite") as err:
        recorded_targets(motion, ["elbow_flexion_r"], skeleton, np.array([0.3]))
    assert "frame 17" in str(err.value)


# ---- the log -----------------------------------------------------------------------------------


@pytest.fixture
def records(caplog):
    """The records of the ``synergy_addon`` tree, whatever a command line set up before."""
    tree = logging.getLogger("synergy_addon")
    level, propagate = tree.level, tree.propagate
    tree.addHandler(caplog.handler)
    tree.propagate = False  # each record once (not again through the root logger's capture)
    caplog.handler.setLevel(logging.DEBUG)
    yield caplog
    tree.removeHandler(caplog.handler)
    tree.setLevel(level)
    tree.propagate = propagate


def test_log_lines_are_formatted_only_when_written(records):
    calls = []

    class Counted(PerDof):
        def __str__(self) -> str:
            calls.append(1)
            return super().__str__()

    tree = logging.getLogger("synergy_addon")
    result = StageResult("parameters", np.zeros(1), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)),
                         {"elbow_flexion_r": 0.9}, 0.1)  # fmt: skip
    tree.setLevel(logging.WARNING)
    logging.getLogger("synergy_addon.test").info("%s", Counted({"a": 1.0}))
    log_result(2, "muscle parameters (joint)", result)
    assert calls == [] and records.records == []
    tree.setLevel(logging.INFO)  # negative control: a level that is on formats and writes them
    logging.getLogger("synergy_addon.test").info("%s", Counted({"a": 1.0}))
    log_result(2, "muscle parameters (joint)", result)
    assert calls and any("elbow_flexion_r 0.900" in r.getMessage() for r in records.records)


@pytest.fixture(scope="module")
def small_stage():
    g = generated_throw()
    sim = Simulator(Character(g.skeleton, g.initial_muscles), g.motion, stop_s=0.3)
    n = len(sim.control_time_s(g.rate_hz))
    return sim, g.synergies, g.coefficients[:, :n], g.rate_hz


def _stage_2(small_stage):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the tiny budget is warned about; not what this test checks
        return optimise_parameters(*small_stage, max_evaluations=30, max_iterations=2, design=8, restarts=1)


def test_stage_2_says_what_it_does_at_info_and_nothing_at_warning(records, small_stage):
    tree = logging.getLogger("synergy_addon")
    tree.setLevel(logging.INFO)
    at_info = _stage_2(small_stage)
    info = [r.getMessage() for r in records.records]
    assert all(r.levelno == logging.INFO for r in records.records)  # no iteration detail at INFO
    assert any(m.startswith("stage 2, muscle parameters (joint): ") and "parameters on 1 calibration" in m
               for m in info)  # fmt: skip
    assert any(m.startswith("restart 1 of 1 from the design: the worst DoF's r2") for m in info), info
    result = [m for m in info if "r2 per DoF" in m]
    assert len(result) == 1 and all(d in result[0] for d in small_stage[0].muscle_dofs)
    assert all(r.name.startswith("synergy_addon.adaptation.") for r in records.records)
    records.clear()
    tree.setLevel(logging.DEBUG)
    _stage_2(small_stage)
    assert any(r.levelno == logging.DEBUG and r.getMessage().startswith("iteration 1: cost")
               for r in records.records)  # fmt: skip
    records.clear()
    tree.setLevel(logging.WARNING)  # negative control: the same run at WARNING writes nothing
    at_warning = _stage_2(small_stage)
    assert records.records == []
    assert at_warning.r2 == at_info.r2  # the log changes no number
