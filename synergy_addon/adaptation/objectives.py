"""The costs both stages minimise: tracking residuals of simulated throws.

The cost of one throw is the paper's squared joint error (eq. 7) with each
DoF normalised by its recorded variance, ``sum_k SSE_k / SST_k`` (= sum of
1 - r^2), so that the wrist's small range is not drowned by the shoulder's.
With several throws the cost is their mean. Residuals are sampled every
``RESIDUAL_SPACING_S`` (4 ms) and weighted so that their sum of squares
stands for every step's.

Public API:

* :class:`Trial` (a simulator replaying one throw, its recorded C(t), a label)
* :func:`costs(q, target, stable=None, per_dof=False)`: sum of 1 - r^2 per rollout
* :func:`tracking_residuals(trial, q, stable)`: ``(B, m)`` residuals of a batch
* :func:`r2_of(trial, q)`: r^2 per DoF of one rollout
* :func:`check_inputs(sim, W, C)`, :func:`poll(cancel)`
* :func:`fit_length(C, n)`: C(t) cropped or padded to a simulator's ``n`` control samples
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..character.rollouts import fit_length  # noqa: F401 - part of this module's API (Public API above)
from ..character.simulate import Simulator
from ..errors import InputError
from ..metrics import r_squared
from ..progress import CancelToken

UNSTABLE_COST = 1e3
RESIDUAL_SPACING_S = 0.004
# Residual of a rollout that blew up, per sample (its cost is then about this
# squared times the number of DoF: far above any stable fit's).
UNSTABLE_RESIDUAL = 3.0


@dataclass
class Trial:
    """One throw: ``sim`` replays its window, ``coefficients`` C (N, n_ctrl) at ``rate_hz``."""

    sim: Simulator
    coefficients: np.ndarray
    rate_hz: float
    label: str = "throw"

    @property
    def target(self) -> np.ndarray:
        """Recorded muscle-DoF angles ``(n_dofs, n_steps)``, radians."""
        return self.sim.target


def check_inputs(sim: Simulator, w: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """W ``(n_muscles, N)`` and C ``(N, n_ctrl)`` as float arrays, or an :class:`InputError`."""
    w, c = np.asarray(w, dtype=float), np.asarray(c, dtype=float)
    nm = len(sim.muscles.muscles)
    if w.ndim != 2 or w.shape[0] != nm:
        raise InputError(
            f"W has shape {w.shape}; expected ({nm}, N) for muscles {', '.join(sim.muscles.names)}",
            field="synergies",
        )
    if c.ndim != 2 or c.shape[0] != w.shape[1]:
        raise InputError(f"C has shape {c.shape}; expected ({w.shape[1]}, n_samples)", field="coefficients")
    if np.any(w < 0) or np.any(c < 0) or not (np.all(np.isfinite(w)) and np.all(np.isfinite(c))):
        raise InputError("W and C must be finite and non-negative", field="synergies")
    return w, c


def poll(cancel: CancelToken | None) -> None:
    """Raise :class:`~synergy_addon.errors.Cancelled` when the user asked to stop."""
    if cancel is not None:
        cancel.check()


def _sst(target: np.ndarray) -> np.ndarray:
    return np.maximum(np.sum((target - target.mean(axis=-1, keepdims=True)) ** 2, axis=-1), 1e-12)


def costs(
    q: np.ndarray, target: np.ndarray, stable: np.ndarray | None = None, per_dof: bool = False
) -> np.ndarray:
    """sum_k SSE_k/SST_k for each rollout of q ``(B, n_dofs, T)``; ``(B, n_dofs)`` with ``per_dof``."""
    sst = _sst(target)
    with np.errstate(invalid="ignore"):
        cost = np.sum((q - target[None]) ** 2, axis=-1) / sst[None]
    cost = np.where(np.isfinite(cost), cost, UNSTABLE_COST)
    if stable is not None:
        cost = np.where(stable[:, None], cost, UNSTABLE_COST)
    return cost if per_dof else cost.sum(axis=-1)


def residual_stride(sim: Simulator) -> int:
    """Steps between two residual samples (4 ms)."""
    return max(1, int(round(RESIDUAL_SPACING_S / sim.timestep)))


def tracking_residuals(
    trial: Trial, q: np.ndarray, stable: np.ndarray, dof_weight: np.ndarray | None = None
) -> np.ndarray:
    """Residuals ``(B, n_dofs * n_samples)`` of rollouts q ``(B, n_dofs, n_steps)``.

    Their sum of squares is about :func:`costs` (each DoF's error over its
    recorded variance); a rollout that blew up gets ``UNSTABLE_RESIDUAL``
    everywhere. ``dof_weight`` multiplies each DoF's residuals.
    """
    target = trial.sim.target
    stride = residual_stride(trial.sim)
    scale = np.sqrt(stride / _sst(target))[:, None]
    if dof_weight is not None:
        scale = scale * np.asarray(dof_weight, dtype=float)[:, None]
    with np.errstate(invalid="ignore"):
        r = (q[:, :, ::stride] - target[None, :, ::stride]) * scale[None]
    bad = ~np.isfinite(r) | ~np.asarray(stable, dtype=bool)[:, None, None]
    r = np.where(bad, UNSTABLE_RESIDUAL / np.sqrt(r.shape[-1]), r)
    return r.reshape(len(q), -1)


def r2_of(trial: Trial, q: np.ndarray | None) -> dict[str, float]:
    """r^2 per muscle DoF of one rollout ``(n_dofs, n_steps)`` (NaN when it blew up)."""
    dofs = trial.sim.muscle_dofs
    if q is None or not np.all(np.isfinite(q)):
        return {d: float("nan") for d in dofs}
    return r_squared(q, trial.sim.target, dofs)
