"""A GENERATED overhead pitch at 360 Hz, for the shoulder's singular posture (not a recording).

Near ball release a thrower's arm is abducted to about the horizontal and
swings from horizontal abduction (behind the frontal plane) to horizontal
adduction: in the skeleton's shoulder sequence (flexion, adduction, rotation)
the adduction passes through -90 deg, where flexion and axial rotation turn
about the same axis (gimbal lock). :func:`generated_pitch` makes such a
movement with a known truth: smooth joint coordinates (flexion near 90 deg,
adduction from -125 to -55 deg, external to internal rotation, elbow
extension, trunk rotation) and the Plug-in Gait full-body markers the model
carries for them. Every output says it is GENERATED.

Public API: :func:`generated_pitch(skeleton=None, *, rate_hz=360.0, duration_s=0.6) -> GeneratedPitch`
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..character.skeleton import Skeleton, build_skeleton
from ..recording import JointTrajectory, MarkerRecording

GENERATED = "GENERATED overhead pitch (synergy_addon.testing.pitch), not a recording"


@dataclass
class GeneratedPitch:
    """The truth (every skeleton DoF, rad / m), the markers it gives (m, model frame Z up) and their set."""

    skeleton: Skeleton
    truth: JointTrajectory
    markers: MarkerRecording
    marker_set: object
    release_s: float


def _ramp(t: np.ndarray, centre: float, width: float) -> np.ndarray:
    """A smooth step from 0 to 1 centred at ``centre`` (s), of time constant ``width`` (s)."""
    return 0.5 * (1.0 + np.tanh((t - centre) / width))


def _pitch_curves(t: np.ndarray, release: float) -> dict[str, np.ndarray]:
    """The pitch's joint coordinates (deg, except pelvis translations in m) against time ``t`` (s)."""
    arm = _ramp(t, release - 0.04, 0.035)  # the acceleration phase, about 100 ms
    trunk = _ramp(t, release - 0.09, 0.05)
    return {
        "pelvis_tx": 0.3 * t,
        "pelvis_ty": 1.0 + 0.01 * np.sin(3 * t),
        "pelvis_rotation": -30.0 + 60.0 * trunk,
        "lumbar_rotation": -25.0 + 45.0 * trunk,
        "lumbar_extension": 10.0 - 25.0 * trunk,
        "lumbar_bending": -10.0 + 5.0 * trunk,
        # the shoulder: flexion near 90 deg while the adduction crosses -90 deg (the singular posture)
        "shoulder_flexion_r": 92.0 + 6.0 * arm + 2.0 * np.sin(5 * t),
        "shoulder_adduction_r": -125.0 + 70.0 * arm,
        "shoulder_rotation_r": -150.0 + 120.0 * arm,
        "elbow_flexion_r": 100.0 - 75.0 * _ramp(t, release - 0.03, 0.03),
        "pro_sup_r": 20.0 + 60.0 * arm,
        "wrist_flexion_r": -30.0 + 50.0 * _ramp(t, release - 0.01, 0.02),
        "wrist_deviation_r": 5.0 * np.sin(4 * t),
        "shoulder_flexion_l": 30.0 - 20.0 * trunk,
        "shoulder_adduction_l": -40.0 + 25.0 * trunk,
        "elbow_flexion_l": 70.0,
        "hip_flexion_r": 20.0 + 10.0 * trunk,
        "hip_flexion_l": 35.0 - 25.0 * trunk,
        "knee_angle_r": 25.0,
        "knee_angle_l": 40.0 - 25.0 * trunk,
        "ankle_angle_r": 5.0,
        "ankle_angle_l": 0.0,
    }


def generated_pitch(
    skeleton: Skeleton | None = None, *, rate_hz: float = 360.0, duration_s: float = 0.6
) -> GeneratedPitch:
    """An overhead pitch through horizontal abduction: truth and Plug-in Gait markers (GENERATED).

    ``rate_hz`` (Hz) and ``duration_s`` (s) set the sampling; ball release is at
    two thirds of the trial. The markers are those of the
    ``plug_in_gait_full_body`` template at its offsets on the uncalibrated skeleton.
    """
    from ..mocap.kinematics import MarkerProblem, model_from_skeleton
    from ..mocap.markers import load_marker_set

    skeleton = skeleton or build_skeleton()
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    release = 2.0 * duration_s / 3.0
    q = np.zeros((skeleton.n_dofs, n))
    for name, curve in _pitch_curves(t, release).items():
        scale = 1.0 if name.startswith("pelvis_t") else np.pi / 180.0
        q[skeleton.dof_index(name)] = curve * scale
    truth = JointTrajectory(list(skeleton.dof_names), rate_hz, q, source=GENERATED, notes=[GENERATED])
    marker_set = load_marker_set("plug_in_gait_full_body")
    x = MarkerProblem(model_from_skeleton(skeleton), marker_set).markers(q.T)[0]
    markers = MarkerRecording(marker_set.names, rate_hz, x, source=GENERATED)
    return GeneratedPitch(skeleton, truth, markers, marker_set, release)
