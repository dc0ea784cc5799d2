"""The shoulder through its singular posture: a GENERATED overhead pitch at 360 Hz (testing/pitch.py)."""

import warnings
from dataclasses import replace

import numpy as np
import pytest

from synergy_addon.errors import SynergyWarning
from synergy_addon.mocap.ik import solve_ik
from synergy_addon.mocap.kinematics import model_from_skeleton
from synergy_addon.testing.pitch import GENERATED, generated_pitch


@pytest.fixture(scope="module")
def pitch():
    p = generated_pitch()
    noisy = p.markers.positions + np.random.default_rng(0).normal(0.0, 0.001, p.markers.positions.shape)
    return p, replace(p.markers, positions=noisy)  # 1 mm of noise per coordinate


def _flexion_errors(p, markers, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        res = solve_ik(markers, p.marker_set, model_from_skeleton(p.skeleton), **options)
    ours = np.degrees(res.trajectory.coordinate("shoulder_flexion_r"))
    truth = np.degrees(p.truth.coordinate("shoulder_flexion_r"))
    return float(np.max(np.abs(np.diff(ours)))), float(np.max(np.abs(ours - truth)))


def test_the_pitch_is_generated_and_passes_the_singular_posture(pitch):
    p, _ = pitch
    assert p.truth.source == GENERATED and p.markers.source == GENERATED and "GENERATED" in GENERATED
    assert p.markers.rate_hz == 360.0 and p.markers.n_frames == 216
    adduction = np.degrees(p.truth.coordinate("shoulder_adduction_r"))
    assert adduction.min() < -110 and adduction.max() > -70  # horizontal abduction to adduction
    assert np.min(np.abs(adduction + 90.0)) < 2.0  # within 2 deg of gimbal lock at some frame
    assert np.max(np.abs(np.diff(np.degrees(p.truth.coordinate("shoulder_flexion_r"))))) < 1.0


def test_shoulder_flexion_is_continuous_and_right_through_horizontal_abduction(pitch):
    p, noisy = pitch
    jump, err = _flexion_errors(p, noisy)
    assert jump <= 5.0 and err <= 2.0, (jump, err)
    # negative control: stepping in the Cardan angles, no continuity at the pole, fails the same bounds
    jump_c, err_c = _flexion_errors(p, noisy, gimbal_free=False)
    assert jump_c > 5.0 and err_c > 2.0, (jump_c, err_c)


def _pelvis_through(middle: np.ndarray):
    """A KinematicModel's DoF ``(n_dofs, n)`` with the pelvis's middle angle on ``middle`` (rad)."""
    from synergy_addon.character.skeleton import build_skeleton
    from synergy_addon.mocap.joints import singular_joints

    model = model_from_skeleton(build_skeleton())
    trip = [model.dof_names.index(n) for n in ("pelvis_tilt", "pelvis_list", "pelvis_rotation")]
    t = np.linspace(0.0, 1.0, middle.size)
    values = np.zeros((model.n_dofs, middle.size))
    jitter = 0.02 * np.random.default_rng(1).standard_normal(middle.size)  # a noisy fit's outer angles
    values[trip] = 0.3 + 0.2 * np.sin(5 * t) + jitter, middle, -2.8 + 0.3 * np.cos(4 * t) - jitter
    return model, singular_joints(model), values


def test_outer_angles_far_from_the_pole_are_kept_whatever_the_residual():
    """A noisy fit (10 mm) whose pelvis list crosses 0: nothing to refit, the angles stay as fitted.

    (The sign of the pole's combination flips where the middle angle crosses 0; refitting it
    there once turned the arm-lifting pelvis by 110 deg in 20 ms.)"""
    from synergy_addon.mocap.joints import continuous_near_poles

    residual = np.full(200, 0.010)
    model, balls, values = _pelvis_through(np.linspace(-0.3, 0.3, 200))
    out = continuous_near_poles(model, balls, values, residual)
    assert np.max(np.abs(out - values)) < 1e-12
    # negative control: near the pole (list at 84 to 88 deg) the same residual does refit them
    model, balls, values = _pelvis_through(np.linspace(1.47, 1.54, 200))
    out = continuous_near_poles(model, balls, values, residual)
    assert np.max(np.abs(out - values)) > 1e-2
