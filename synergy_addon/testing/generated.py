"""A generated (not recorded) overhead throw, for tests and benchmarks.

:func:`generated_throw` returns a motion whose driven DoF follow smooth
chosen curves (trunk rotation, shoulder abduction and external rotation,
pronation) and whose muscle-driven DoF are *simulated* from chosen true
synergies W, coefficients C(t) and muscle parameters, so that a fit can be
checked against a known truth. Everything here is made up and says so.

Public API: :func:`generated_throw(skeleton=None, *, duration_s=2.0, rate_hz=100.0) -> GeneratedThrow`
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..character.muscles import MuscleSet, paper_arm_muscles
from ..character.skeleton import Skeleton, build_skeleton
from ..recording import JointTrajectory


@dataclass
class GeneratedThrow:
    """motion (all DoF, rad / m), the true W (n_muscles, N), C (N, n_frames) at
    ``rate_hz``, the true muscles, and the initial (literature) muscles."""

    skeleton: Skeleton
    motion: JointTrajectory
    synergies: np.ndarray
    coefficients: np.ndarray
    rate_hz: float
    true_muscles: MuscleSet
    initial_muscles: MuscleSet


def _bump(t: np.ndarray, centre: float, width: float) -> np.ndarray:
    return np.exp(-0.5 * ((t - centre) / width) ** 2)


def _smoothstep(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    x = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return x * x * x * (10 - 15 * x + 6 * x * x)


def true_coefficients(t: np.ndarray) -> np.ndarray:
    """Two chosen coefficient curves: a cocking burst then a throwing burst, plus tone."""
    c1 = 0.10 + 0.55 * _bump(t, 0.60, 0.16) + 0.15 * _bump(t, 1.45, 0.10)
    c2 = 0.12 + 0.75 * _bump(t, 1.10, 0.12) + 0.10 * _bump(t, 0.35, 0.10)
    return np.vstack([c1, c2])


TRUE_W = np.array(
    [
        [0.30, 0.95],  # deltoid_anterior
        [0.85, 0.20],  # deltoid_posterior
        [0.35, 0.60],  # biceps
        [0.80, 0.45],  # triceps_long
        [0.25, 0.80],  # wrist_flexors
        [0.75, 0.30],  # wrist_extensors
    ]
)


def true_muscles(initial: MuscleSet) -> MuscleSet:
    """Chosen 'true' parameters, within the paper's bounds but away from the literature ones."""
    f = initial.array("max_isometric_force") * np.array([0.8, 1.5, 1.2, 0.9, 0.7, 1.6])
    l_mr = initial.array("optimal_fiber_length") * np.array([1.05, 0.95, 1.1, 0.92, 1.0, 1.08])
    r = initial.array("moment_arm") * np.array([1.1, 0.9, 0.85, 1.15, 1.2, 1.3])
    qr = initial.array("rest_angle") + np.deg2rad([10.0, 10.0, -15.0, -15.0, 8.0, 8.0])
    return initial.with_parameters(f, l_mr, r, qr)


def generated_throw(
    skeleton: Skeleton | None = None, *, duration_s: float = 2.0, rate_hz: float = 100.0, reduced: bool = True
) -> GeneratedThrow:
    """Build the generated throw (about a second of simulation)."""
    from ..character.simulate import Character, Simulator

    skeleton = skeleton or build_skeleton()
    t = np.arange(int(round(duration_s * rate_hz)) + 1) / rate_hz
    q = {name: np.zeros_like(t) for name in skeleton.dof_names}
    q["pelvis_ty"] = skeleton.standing_pelvis_height + 0.03 * _bump(t, 1.0, 0.3)
    q["pelvis_tx"] = 0.25 * _smoothstep(t, 0.5, 1.4)
    q["pelvis_rotation"] = 0.5 - 0.9 * _smoothstep(t, 0.6, 1.3)
    q["lumbar_rotation"] = 0.3 - 0.6 * _smoothstep(t, 0.7, 1.35)
    q["lumbar_extension"] = 0.15 * _bump(t, 0.8, 0.2) - 0.35 * _smoothstep(t, 1.0, 1.5)
    q["shoulder_adduction_r"] = -1.3 * _smoothstep(t, 0.2, 0.8) + 0.5 * _smoothstep(t, 1.2, 1.7)
    q["shoulder_rotation_r"] = -0.9 * _bump(t, 0.95, 0.18) + 0.4 * _smoothstep(t, 1.1, 1.5)
    q["pro_sup_r"] = 0.4 + 0.8 * _smoothstep(t, 1.05, 1.4)
    q["hip_flexion_r"] = 0.3 * _bump(t, 1.2, 0.25)
    q["knee_angle_r"] = 0.4 * _bump(t, 1.2, 0.25)
    q["hip_flexion_l"] = -0.2 * _bump(t, 1.2, 0.25)
    q["shoulder_adduction_l"] = -0.4 * _smoothstep(t, 0.5, 1.0)
    q["elbow_flexion_l"] = 0.8 + 0.3 * _bump(t, 1.0, 0.2)
    initial = paper_arm_muscles()
    truth = true_muscles(initial)
    # Muscle DoF start where the chosen activations hold them; placeholder curves,
    # replaced by the simulated ones below.
    q["shoulder_flexion_r"] = np.full_like(t, 0.6)
    q["elbow_flexion_r"] = np.full_like(t, 1.0)
    q["wrist_flexion_r"] = np.full_like(t, 0.0)
    c = true_coefficients(t)
    names = skeleton.dof_names
    motion = JointTrajectory(names, rate_hz, np.vstack([q[n] for n in names]), source="generated throw")
    character = Character(skeleton, truth)
    # Twice: the second pass's feed-forward sees the simulated arm, so the
    # returned motion is the fixed point the truth reproduces.
    for _ in range(2):
        sim = Simulator(character, motion, reduced=reduced)
        res = sim.run(synergies=TRUE_W, coefficients=c, rate_hz=rate_hz)
        values = motion.values.copy()
        for dof in sim.muscle_dofs:
            values[names.index(dof)] = np.interp(t, res.time_s, res.q[res.dof_names.index(dof)])
        motion = JointTrajectory(names, rate_hz, values, source="generated throw")
    return GeneratedThrow(skeleton, motion, TRUE_W.copy(), c, rate_hz, truth, initial)
