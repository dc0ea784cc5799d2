"""Why an optimiser stopped, and what it did on the way (after ``mujoco.minimize``).

Public API:

* :class:`Status` (``CONVERGED``, ``BUDGET``, ``STALLED``, ``DIVERGED``) with
  :meth:`Status.describe`; ``status.ok`` is True only for ``CONVERGED``.
* :class:`IterationLog`: one frozen entry per iteration (cost, simulations
  so far, regularisation, seconds since the start).
* :class:`Outcome`: the best point, its cost, the status with its message,
  the log and the number of simulations.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class Status(enum.Enum):
    """Why an optimiser stopped."""

    CONVERGED = "converged"
    BUDGET = "budget"
    STALLED = "stalled"
    DIVERGED = "diverged"

    @property
    def ok(self) -> bool:
        return self is Status.CONVERGED

    def describe(self) -> str:
        """A short sentence for reports."""
        return {
            Status.CONVERGED: "converged: the cost stopped falling",
            Status.BUDGET: "stopped on its budget before converging; the best point found is kept",
            Status.STALLED: "stalled: no step lowered the cost any more; the best point found is kept",
            Status.DIVERGED: "diverged: the simulation became unstable; the last good parameters are kept",
        }[self]


@dataclass(frozen=True)
class IterationLog:
    """One optimiser iteration.

    Attributes:
        iteration: 0-based.
        cost: objective at the start of the iteration (sum of 1 - r^2 plus penalties).
        evaluations: simulations run so far.
        regularizer: Levenberg-Marquardt damping mu (0 for other methods).
        seconds: wall-clock time since the optimiser started.
    """

    iteration: int
    cost: float
    evaluations: int
    regularizer: float = 0.0
    seconds: float = 0.0


@dataclass
class Outcome:
    """An optimiser's result: best point ``x``, its ``cost``, why it stopped."""

    x: np.ndarray
    cost: float
    status: Status
    message: str
    evaluations: int
    log: list[IterationLog] = field(default_factory=list)
    start_cost: float = float("nan")

    def as_dict(self) -> dict:
        """JSON-friendly summary (status value, message, evaluations, cost per iteration)."""
        return {
            "status": self.status.value,
            "message": self.message,
            "evaluations": int(self.evaluations),
            "cost": float(self.cost),
            "start_cost": float(self.start_cost),
            "iterations": [float(entry.cost) for entry in self.log],
        }
