"""The one result type of a stage (raw synergies, muscle parameters, C(t)).

``time_s`` is always the simulation time of each step (recording time,
seconds) and ``seconds`` always the wall-clock time the stage took.

Public API: :class:`StageResult`, :func:`simulated_stage(name, trial, W, C, ...)`,
:func:`log_result(number, stage, result)` (the stage's outcome at INFO), :class:`PerDof` (a value per
DoF, formatted only when a record is written).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..character.muscles import MuscleSet
from ..logs import get_logger
from ..metrics import CrossCorrelation
from .objectives import Trial, r2_of
from .status import IterationLog, Status

log = get_logger(__name__)


@dataclass
class StageResult:
    """One stage's simulated motion and, for the optimising stages, how the optimiser fared.

    Attributes:
        name: "raw", "parameters" or "coefficients".
        time_s: simulation time of each step (recording time), seconds ``(n_steps,)``.
        q: muscle-driven DoF angles ``(n_dofs, n_steps)``, radians.
        activations: muscle activations ``(n_muscles, n_steps)``.
        coefficients: C(t) that drove it ``(N, n_ctrl)`` (filtered, for stage 3).
        r2: DoF -> coefficient of determination against the recording.
        seconds: wall-clock time of the stage.
        notes: what the stage said (status, kept start, rejected steps).
        controls: actuator controls ``(n_steps, n_actuators)`` to replay the MJCF.
        raw_coefficients: stage 3's unfiltered C(t).
        status: why the optimiser stopped (None for the raw stage).
        message: the optimiser's own sentence about it.
        r2_before, cost_before, cost: before and after (sum of 1 - r^2 over DoF).
        n_evaluations: simulations run.
        log: one entry per optimiser iteration.
        muscles, initial_muscles: stage 2's parameters and its start.
        correlation: stage 3's cross-correlation with the recorded C(t).
        method: the stage's mode (stage 2) or method (stage 3).
    """

    name: str
    time_s: np.ndarray
    q: np.ndarray
    activations: np.ndarray
    coefficients: np.ndarray
    r2: dict[str, float]
    seconds: float
    notes: list[str] = field(default_factory=list)
    controls: np.ndarray | None = None
    raw_coefficients: np.ndarray | None = None
    status: Status | None = None
    message: str = ""
    r2_before: dict[str, float] = field(default_factory=dict)
    cost_before: float = float("nan")
    cost: float = float("nan")
    n_evaluations: int = 0
    log: list[IterationLog] = field(default_factory=list)
    muscles: MuscleSet | None = None
    initial_muscles: MuscleSet | None = None
    correlation: CrossCorrelation | None = None
    method: str = ""

    @property
    def r2_after(self) -> dict[str, float]:
        """The same as :attr:`r2` (the fit after the stage)."""
        return self.r2

    @property
    def converged(self) -> bool:
        return self.status is Status.CONVERGED

    @property
    def improved(self) -> bool:
        """The stage lowered the cost (False: its start was kept)."""
        return bool(self.cost < self.cost_before)

    def status_dict(self) -> dict:
        """JSON-friendly status: value, message, simulations, cost per iteration."""
        return {
            "status": self.status.value if self.status is not None else "none",
            "message": self.message,
            "evaluations": int(self.n_evaluations),
            "seconds": float(self.seconds),
            "cost_before": float(self.cost_before),
            "cost": float(self.cost),
            "iterations": [float(e.cost) for e in self.log],
        }


def simulated_stage(
    name: str, trial: Trial, w: np.ndarray, c: np.ndarray, started: float, **fields
) -> StageResult:
    """Simulate ``W C`` on ``trial`` with its simulator's current muscles and wrap it.

    Raises :class:`~synergy_addon.errors.SolverError` naming time and DoF when it blows up.
    """
    res = trial.sim.run(synergies=w, coefficients=c, rate_hz=trial.rate_hz)
    return StageResult(
        name=name,
        time_s=res.time_s,
        q=res.muscle_q,
        activations=res.activations,
        coefficients=np.asarray(c),
        r2=r2_of(trial, res.muscle_q),
        seconds=time.perf_counter() - started,
        controls=res.controls,
        **fields,
    )


class PerDof:
    """DoF -> value as ``shoulder_flex 0.972, elbow_flex 0.910`` for a log record (formatted only when written)."""

    __slots__ = ("values",)

    def __init__(self, values: dict[str, float]) -> None:
        self.values = values

    def __str__(self) -> str:
        return ", ".join(f"{dof} {value:.3f}" for dof, value in self.values.items()) or "none"


def log_result(number: int, stage: str, result: StageResult) -> None:
    """Stage ``number``'s outcome at INFO: status and its sentence, cost before and after, r^2 per DoF."""
    status = result.status.value if result.status is not None else "none"
    log.info("stage %d, %s: %s (%s); cost %.4g -> %.4g (sum of 1 - r2 over the DoF), %d simulations, %.1f s",
             number, stage, status, result.message, result.cost_before, result.cost, result.n_evaluations,
             result.seconds)  # fmt: skip
    log.info("stage %d, %s: r2 per DoF %s (before: %s)", number, stage, PerDof(result.r2),
             PerDof(result.r2_before))  # fmt: skip
