"""Pulley geometry, Hill force and activation dynamics against hand computations."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from synergy_addon.character.muscles import (
    activation_dynamics,
    fiber_length,
    fiber_velocity,
    force_length,
    force_velocity,
    hill_force,
    joint_torque,
    muscles_for,
    paper_arm_muscles,
    passive_force,
)
from synergy_addon.errors import InputError


def test_paper_table_and_subsets():
    ms = paper_arm_muscles()
    assert ms.names == [
        "deltoid_anterior",
        "deltoid_posterior",
        "biceps",
        "triceps_long",
        "wrist_flexors",
        "wrist_extensors",
    ]
    assert ms.dofs == ["shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r"]
    biceps = ms.muscles[ms.index("biceps")]
    assert (biceps.max_isometric_force, biceps.optimal_fiber_length, biceps.tendon_slack_length) == (
        624.3,
        0.1157,
        0.2723,
    )
    assert biceps.moment_arm > 0 > ms.muscles[ms.index("triceps_long")].moment_arm
    four = muscles_for(["deltoid_anterior", "deltoid_posterior", "biceps", "triceps_long"])
    assert four.dofs == ["shoulder_flexion_r", "elbow_flexion_r"]
    assert four.on("elbow_flexion_r") == [2, 3]
    with pytest.raises(InputError, match="biceps"):
        muscles_for(["bicep"])


def test_pulley_geometry_hand_values():
    ms = paper_arm_muscles()
    m = ms.muscles[ms.index("biceps")]  # r = 0.04, qr = 60 deg, l_mr = l_o = 0.1157
    q = np.deg2rad(90.0)
    # eq. 12: l_m = l_mr - r (q - qr) = 0.1157 - 0.04 * (pi/6)
    assert fiber_length(m, q) == pytest.approx(0.1157 - 0.04 * np.pi / 6, abs=1e-15)
    # eq. 10: l_mt = l_mtr - r (q - qr)
    assert m.rest_mt_length - m.moment_arm * (q - m.rest_angle) == pytest.approx(
        0.1157 + 0.2723 - 0.04 * np.pi / 6
    )
    # eq. 13: flexing at 2 rad/s shortens the biceps at 0.08 m/s
    assert fiber_velocity(m, 2.0) == pytest.approx(-0.08)


def test_curve_values():
    # f_l: 1 at optimum, 0.5 at the midpoints (0.75 and 1.3), 0 outside [0.5, 1.6]
    assert force_length(np.array([1.0, 0.75, 1.3, 0.5, 1.6, 0.4, 1.7])) == pytest.approx(
        [1, 0.5, 0.5, 0, 0, 0, 0]
    )
    # 0.625: first quadratic piece, 0.5 * ((0.625 - 0.5) / 0.25)^2 = 0.125
    assert force_length(np.array([0.625]))[0] == pytest.approx(0.125)
    # f_v: (v + 1)^2 when shortening; fvmax - (0.4 - v)^2 / 0.4 when lengthening
    assert force_velocity(np.array([-1.0, -0.5, 0.0, 0.2, 1.0])) == pytest.approx(
        [0, 0.25, 1.0, 1.4 - 0.04 / 0.4, 1.4]
    )
    # f_p: 0 below 1, 1.3 * 0.5 at l~ = 1.3, then linear
    assert passive_force(np.array([0.9, 1.15, 1.3, 1.6])) == pytest.approx(
        [0, 1.3 * 0.5 * 0.25, 0.65, 1.3 * 1.5]
    )


def test_hill_force_hand_computed():
    ms = paper_arm_muscles()
    i = ms.index("triceps_long")  # r = -0.022, qr = 60 deg, l_o = l_mr = 0.134
    m = ms.muscles[i]
    # at q = qr, at rest, fully active: F = F_o
    assert hill_force(ms, i, 1.0, m.rest_angle, 0.0) == pytest.approx(798.52)
    # flex the elbow so l_m = 1.15 l_o: f_l = 1 - 0.5 (0.15/0.3)^2 = 0.875, f_p = 1.3 * 0.5 * 0.25 = 0.1625
    q = m.rest_angle + 0.15 * 0.134 / 0.022
    assert hill_force(ms, i, 0.6, q, 0.0) == pytest.approx((0.1625 + 0.6 * 0.875) * 798.52)
    # extending at qdot shortens the triceps: v~ = -r qdot... qdot = -1 rad/s gives v = -0.022 m/s
    v_norm = -0.022 / (0.134 * 10.0)
    assert hill_force(ms, i, 1.0, m.rest_angle, -1.0) == pytest.approx(798.52 * (v_norm + 1) ** 2)
    # eq. 5: torque r F, extension (negative) for the triceps
    act = np.zeros(6)
    act[i] = 1.0
    assert joint_torque(ms, "elbow_flexion_r", act, m.rest_angle, 0.0) == pytest.approx(-0.022 * 798.52)


def test_curves_match_mujoco():
    ms = paper_arm_muscles()
    prm = np.array([0.5, 1.6, 1.0, 1.0, ms.lmin, ms.lmax, ms.vmax, ms.fpmax, ms.fvmax])
    lr = np.array([0.5, 1.6])  # L0 = 1: the actuator length is l~ itself
    for length in np.linspace(0.45, 1.75, 27):
        for vel in (-12.0, -3.0, 0.0, 2.0, 8.0):
            gain = mujoco.mju_muscleGain(length, vel, lr, 1.0, prm)
            bias = mujoco.mju_muscleBias(length, lr, 1.0, prm)
            mine_active = force_length(np.array([length]))[0] * force_velocity(np.array([vel / 10.0]))[0]
            assert -gain == pytest.approx(mine_active, abs=1e-12)
            assert -bias == pytest.approx(passive_force(np.array([length]))[0], abs=1e-12)
    # negative control: MuJoCo's curve with another lengthening force (fvmax 1.8) is told apart
    other = prm.copy()
    other[8] = 1.8
    gain = mujoco.mju_muscleGain(1.0, 8.0, lr, 1.0, other)
    assert -gain != pytest.approx(force_velocity(np.array([0.8]))[0], abs=0.1)


def test_activation_dynamics():
    dt = 0.001
    t = np.arange(300) * dt
    u = np.where(t < 0.15, 1.0, 0.0)[None]
    a = activation_dynamics(u, dt, tau_ne=0.0, tau_act=0.05, tau_deact=0.02, initial=0.0)
    # rise: a = 1 - exp(-t / tau_act) exactly at the samples (tau_ne = 0)
    assert a[0, 100] == pytest.approx(1 - np.exp(-0.1 / 0.05), abs=1e-12)
    a150 = a[0, 150]
    # decay with tau_deact
    assert a[0, 200] == pytest.approx(a150 * np.exp(-0.05 / 0.02), abs=1e-12)
    # with tau_ne the rise is delayed (second order) but reaches the same level
    b = activation_dynamics(u, dt, tau_ne=0.005, tau_act=0.05, tau_deact=0.02, initial=0.0)
    assert b[0, 20] < a[0, 20]
    assert b[0, 149] == pytest.approx(a[0, 149], abs=0.1)
    with pytest.raises(InputError):
        activation_dynamics(u, 0.0)


def test_holzbaur_table_matches_the_published_values():
    from synergy_addon.character.muscles import HOLZBAUR_2005

    # Holzbaur, Murray & Delp 2005 (OpenSim arm26.osim for BIClong/TRIlong, the model's SIMM
    # muscle file for DELT1): F_o N, l_o m, l_t m, pennation deg.
    published = {
        "DELT1": (1142.6, 0.0976, 0.0930, 22.0),
        "DELT3": (259.9, 0.1367, 0.0380, 18.0),
        "BIClong": (624.3, 0.1157, 0.2723, 0.0),
        "TRIlong": (798.52, 0.1340, 0.1430, 12.0),
        "FCR": (407.9, 0.0628, 0.2440, 3.0),
        "ECU": (192.9, 0.0622, 0.2285, 4.0),
    }
    rows = {row["source"]: row for row in HOLZBAUR_2005.values()}
    assert set(rows) == set(published)
    for source, (force, fiber, slack, pennation) in published.items():
        row = rows[source]
        assert (row["F_o"], row["l_o"], row["l_t"], row["pennation_deg"]) == (force, fiber, slack, pennation)
    ms = paper_arm_muscles()
    tri = ms.muscles[ms.index("triceps_long")]
    assert (tri.max_isometric_force, tri.optimal_fiber_length, tri.tendon_slack_length) == (
        798.52,
        0.134,
        0.143,
    )
