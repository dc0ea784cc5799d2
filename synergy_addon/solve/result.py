"""The result of a solve, :class:`PipelineResult`, gathered from its parts, and the paper's tables.

* :class:`PipelineResult`: everything a solve computed (SI units, arrays channels/DoF first);
* :func:`build_result`: the result of the read inputs, the extraction, the stages, the validation and
  the comparisons;
* ``PAPER_R2``: the paper's Tables 1 and 2, beside which the report prints the r^2.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..adaptation.results import StageResult
from ..config import SolveConfig, calibration_windows
from ..metrics import cross_correlation_document

# The paper's Tables 1 (after parameter optimisation) and 2 (after C(t)
# optimisation and filtering); None where the paper prints "negative".
PAPER_R2: dict[str, dict[str, dict[str, float | None]]] = {
    "2-synergy": {
        "parameters": {"shoulder_flexion_r": 0.8939, "elbow_flexion_r": 0.8843, "wrist_flexion_r": 0.2732},
        "coefficients": {"shoulder_flexion_r": 0.8859, "elbow_flexion_r": 0.9489, "wrist_flexion_r": 0.6746},
    },
    "5-synergy": {
        "parameters": {"shoulder_flexion_r": 0.8971, "elbow_flexion_r": 0.8904, "wrist_flexion_r": None},
        "coefficients": {"shoulder_flexion_r": 0.9268, "elbow_flexion_r": 0.9420, "wrist_flexion_r": 0.8136},
    },
}


@dataclass
class PipelineResult:
    """Everything a solve computed (SI units, arrays channels/DoF first)."""

    config: SolveConfig
    muscles: list[str]
    channels: list[str]
    dofs: list[str]
    W: np.ndarray
    C_all: np.ndarray
    vaf: float
    vaf_per_muscle: np.ndarray
    vaf_curve: list[float]
    n_synergies: int
    n_suggested: int
    trial_labels: list[str]
    trial_boundaries: np.ndarray
    replay_window_s: tuple[float, float]
    envelope_rate_hz: float
    coefficients: np.ndarray
    target_time_s: np.ndarray
    target: np.ndarray
    initial_parameters: dict[str, dict[str, float]]
    parameters: dict[str, dict[str, float]]
    stages: dict[str, StageResult]
    timings_s: dict[str, float]
    mjcf: str = ""
    actuator_names: list[str] = field(default_factory=list)
    model_dofs: list[str] = field(default_factory=list)
    initial_qpos: np.ndarray | None = None
    initial_qvel: np.ndarray | None = None
    cross_correlation: dict[str, Any] = field(default_factory=dict)
    comparisons: dict[int, dict[str, Any]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    # stage -> DoF -> one r^2 per validation throw (recorded C(t) after stage 2,
    # re-optimised C(t) after stage 3), in the order of ``validation_labels``
    r2_validation: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    validation_labels: list[str] = field(default_factory=list)
    calibration_labels: list[str] = field(default_factory=list)
    # DoF -> {damping N m s/rad, stiffness N m/rad, spring_angle rad}: the passive joints
    joint_parameters: dict[str, dict[str, float]] = field(default_factory=dict)
    initial_joint_parameters: dict[str, dict[str, float]] = field(default_factory=dict)
    # activation dynamics between W C(t) and the muscles (eq. 6): time constants, s;
    # empty where the character has none ([solve] activation_dynamics = false)
    activation: dict[str, float] = field(default_factory=dict)
    initial_activation: dict[str, float] = field(default_factory=dict)
    # stage -> {status, message, evaluations, seconds, cost_before, cost, iterations}
    stage_status: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def r2(self) -> dict[str, dict[str, float]]:
        """stage -> DoF -> r^2."""
        return {name: dict(s.r2) for name, s in self.stages.items()}


def build_result(
    config, inputs, ex, throws, replay, stages, validation, labels, comparisons, steps, notes
) -> PipelineResult:
    """Gather everything into a :class:`PipelineResult`."""
    chosen, trials, sim = ex["chosen"], ex["trials"], replay.sim
    muscles = inputs.muscles
    final = throws.muscles or muscles
    calibrate, _ = calibration_windows(config.trials)
    xcorr = {}
    if "coefficients" in stages:
        xcorr = cross_correlation_document(
            replay.coefficients, stages["coefficients"].coefficients, replay.rate_hz
        )
    a, b = inputs.windows[config.trials.replay]
    return PipelineResult(
        config=config, muscles=list(muscles.names), channels=[config.emg.muscles[m] for m in muscles.names],
        dofs=list(muscles.dofs), W=chosen.W, C_all=chosen.C, vaf=float(chosen.vaf),
        vaf_per_muscle=np.asarray(chosen.vaf_per_muscle), vaf_curve=list(ex["curve"]), n_synergies=chosen.n,
        n_suggested=ex["suggested"], trial_labels=list(trials.labels), trial_boundaries=np.asarray(trials.boundaries),
        replay_window_s=(float(a), float(b)), envelope_rate_hz=float(replay.rate_hz),
        coefficients=replay.coefficients, target_time_s=sim.time_s.copy(), target=sim.target.copy(),
        initial_parameters=muscles.parameter_table(), parameters=final.parameter_table(), stages=stages,
        timings_s=steps.timings, mjcf=sim.mjcf_text(), actuator_names=list(sim.actuator_names),
        model_dofs=list(sim.dof_names), initial_qpos=np.asarray(sim.q_desired[:, 0]).copy(),
        initial_qvel=np.asarray(sim.qdot_desired[:, 0]).copy(), cross_correlation=xcorr, comparisons=comparisons,
        notes=notes, r2_validation=validation, validation_labels=labels,
        calibration_labels=[throws.label(i) for i in calibrate], joint_parameters=final.passive_table(),
        initial_joint_parameters=muscles.passive_table(),
        activation=final.activation_table() if config.solve.activation_dynamics else {},
        initial_activation=muscles.activation_table() if config.solve.activation_dynamics else {},
        stage_status={name: s.status_dict() for name, s in stages.items() if s.status is not None},
    )  # fmt: skip
