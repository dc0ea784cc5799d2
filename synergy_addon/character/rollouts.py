"""The rollout machinery under :class:`~.simulate.Simulator` and the throw scenes.

Rollouts run in MuJoCo's C threads (``mujoco.rollout``), many at once. What
they take and leave is made here:

* :func:`default_threads`: the rollout threads when none are given
* :func:`to_steps`: control samples at a control rate, interpolated linearly onto the steps
* :func:`batch_activation`: eq. 6 on per-step excitations, each rollout with its own time constants
* :func:`fit_length`: C(t) cropped or padded to a simulator's control samples
* :func:`rollout_controls`: the control array of a rollout (muscles first, then the drives)
* :func:`full_physics_state`: the state a rollout starts from
* :func:`clear_warnings` / :func:`raised_warnings`: MuJoCo's warnings that mean a run went wrong

Units: seconds; controls are activations in [0, 1] (muscles) and drive torques, N m.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import InputError
from .muscles import MuscleSet, activation_dynamics

# MuJoCo warnings (mjtWarning indices) that mean the integration went wrong;
# MuJoCo then resets the state, which the tracking check also catches.
WARNING_NAMES = {3: "bad qpos", 4: "bad qvel", 5: "bad qacc (MuJoCo reset the simulation)"}


THREADS_ENV = "SYNERGY_THREADS"  # rollout threads of every simulator, when set


def default_threads() -> int:
    """Rollout threads when none are given: ``SYNERGY_THREADS`` if set, else up to 2 of the usable cores.

    The usable cores are this process's CPU affinity where the platform has
    one (a batch worker, a SLURM job or ``taskset`` may be given fewer than
    the machine has). The results do not depend on the thread count.
    """
    text = os.environ.get(THREADS_ENV, "").strip()
    if text:
        try:
            return max(1, int(text))
        except ValueError:
            raise InputError(
                f"SYNERGY_THREADS='{text}' is not a whole number; set it to the rollout threads, e.g. 1",
                field="SYNERGY_THREADS",
            ) from None
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        cores = os.cpu_count() or 1
    return max(1, min(2, cores))


def to_steps(signal: np.ndarray, time_s: np.ndarray, start_s: float, rate_hz: float) -> np.ndarray:
    """Linear interpolation of ``(..., n_ctrl)`` samples (at ``rate_hz`` from ``start_s``) onto the steps ``time_s``."""
    n_ctrl = signal.shape[-1]
    pos = (time_s - start_s) * rate_hz
    if n_ctrl < int(np.floor(pos[-1] + 1e-9)) + 1:
        raise InputError(
            f"{n_ctrl} control samples at {rate_hz:g} Hz do not cover the {time_s[-1] - start_s:.3f} s window",
            field="activations",
        )
    i0 = np.clip(np.floor(pos).astype(int), 0, n_ctrl - 1)
    i1 = np.minimum(i0 + 1, n_ctrl - 1)
    w = pos - i0
    return signal[..., i0] * (1.0 - w) + signal[..., i1] * w


def batch_activation(
    steps: np.ndarray, timestep: float, muscles: MuscleSet, muscle_sets: list[MuscleSet] | None
) -> np.ndarray:
    """Eq. 6 on per-step excitations ``(..., n_muscles, n_steps)``.

    With ``muscle_sets``, rollout b of a batch takes the time constants of
    ``muscle_sets[b]`` (``tau_ne`` is ``muscles``'); a batch whose rows are
    one excitation (a parameter search) is filtered once per distinct pair of
    time constants.
    """
    ms = muscles
    if muscle_sets is None:
        return activation_dynamics(steps, timestep, ms.tau_ne, ms.tau_act, ms.tau_deact)
    taus = np.array([(m.tau_act, m.tau_deact) for m in muscle_sets], dtype=float)
    if steps.ndim == 3 and np.all(steps[:1] == steps):
        unique, inverse = np.unique(taus, axis=0, return_inverse=True)
        one = np.broadcast_to(steps[0], (len(unique), *steps.shape[1:]))
        return activation_dynamics(one, timestep, ms.tau_ne, unique[:, :1], unique[:, 1:])[inverse.ravel()]
    return activation_dynamics(steps, timestep, ms.tau_ne, taus[:, :1], taus[:, 1:])


def rollout_controls(muscle_steps: np.ndarray, drive_ctrl: np.ndarray) -> np.ndarray:
    """Controls ``(B, n, n_muscles + n_drives)`` of B rollouts of n steps.

    ``muscle_steps`` ``(B, n_muscles, n)`` are the muscles' per-step controls,
    ``drive_ctrl`` ``(n, n_drives)`` the drives', the same for every rollout.
    """
    b, nm, n = muscle_steps.shape
    control = np.empty((b, n, nm + drive_ctrl.shape[1]))
    control[:, :, :nm] = np.swapaxes(muscle_steps, 1, 2)
    control[:, :, nm:] = drive_ctrl[None]
    return control


def full_physics_state(model, data, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """The full-physics state of ``model`` at ``qpos``, ``qvel`` (``data`` is reset and left there)."""
    import mujoco

    mujoco.mj_resetData(model, data)
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return state


def clear_warnings(datas) -> None:
    """Zero the warning counters of each ``MjData`` before a rollout."""
    for d in datas:
        for w in d.warning:
            w.number = 0


def raised_warnings(datas) -> list[str]:
    """The names of the :data:`WARNING_NAMES` any ``MjData`` raised since :func:`clear_warnings`."""
    return sorted(
        {
            WARNING_NAMES[k]
            for d in datas
            for k, w in enumerate(d.warning)
            if w.number > 0 and k in WARNING_NAMES
        }
    )


def fit_length(C: np.ndarray, n: int) -> np.ndarray:
    """C ``(N, T)`` cropped or padded with its edge values to ``n`` columns (a new array).

    A trial's C(t) cut from the concatenated trials may be a sample longer or
    shorter than the control samples of the window its simulator replays.
    """
    C = np.asarray(C, float)
    if C.shape[1] >= n:
        return C[:, :n].copy()
    return np.concatenate([C, np.repeat(C[:, -1:], n - C.shape[1], axis=1)], axis=1)
