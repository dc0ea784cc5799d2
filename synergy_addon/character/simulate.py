"""Synergy-driven forward dynamics: muscles move their DoF, the recording drives the rest.

The muscle-driven DoF (those of the muscle table) are free: they move under
the muscle torques (eq. 5), gravity and the dynamic coupling of the moving
body. Every other DoF follows the recording through a drive actuator:
``tau = tau_ff + kp (q_d - q) + kv (qdot_d - qdot)``, whose feed-forward
``tau_ff`` is MuJoCo's inverse dynamics (``mj_inverse``) of the recorded
motion and whose PD loop (critically damped, 1000 rad/s) removes the drift;
the driven DoF stay within a few thousandths of a degree (checked on every
run). Overwriting qpos/qvel instead would cut the coupling.

Activations ``A(t) = W C(t)`` (clipped to [0, 1]) are given at a control rate
(by default the motion's frame rate), interpolated linearly onto the steps,
optionally passed through the activation dynamics of eq. 6 (``activation_dynamics=True``),
and applied as the muscles' controls. Rollouts run in MuJoCo's C threads
(``mujoco.rollout``), many at once: one per parameter set or per C(t).

``reduced=True`` (default) simulates only the segments that matter to the
muscle DoF: their ancestors (pelvis, torso, clavicle) and descendants (the
rest of the arm). Given the ancestors' motion, the arm's dynamics do not
depend on the other branches (legs, head, left arm): those only change the
torques the drives supply. Results equal the full body's up to the drives'
tracking error (tests/test_simulate.py compares both: < 0.05 degree).

Public API:

* :class:`Character(skeleton, muscles)`
* :class:`Simulator(character, motion, *, timestep=0.001, reduced=True, activation_dynamics=False, ...)`
  with ``.run(activations=None, *, synergies=None, coefficients=None, rate_hz=None) -> SimulationResult``,
  ``.run_batch(activations (B, n_muscles, n_ctrl), models=None) -> BatchResult``,
  ``.models_for(muscle_sets)``, ``.set_muscles(muscles)``, ``.target`` (recorded muscle-DoF q),
  ``.control_time_s(rate_hz)``, ``.mjcf_text()``, ``.write_mjcf(path)``
* :class:`SimulationResult` (time_s, dof_names, q, qdot, target, muscle_dofs,
  activations, controls, actuator_names; ``muscle_q``, ``write_controls(path)``)
* :func:`reduced_skeleton(skeleton, dofs)`, :func:`replay(model, initial_qpos, initial_qvel, controls)`
* :func:`derived_simulators()`: simulators built inside announce themselves at DEBUG, not INFO
  (each simulator logs its model, DoF, muscles and step when built)

Those types and functions live in :mod:`.runs` (and are importable from here);
the recorded targets and the drives' feed-forward in :mod:`.drives`; the
rollout machinery (threads, control interpolation, eq. 6 per rollout) in
:mod:`.rollouts`.
"""

from __future__ import annotations

import contextlib
import contextvars
import copy
import logging
import os
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError, SolverError, SynergyWarning
from ..logs import get_logger
from ..recording import JointTrajectory
from .drives import check_motion, feed_forward, missing_message, recorded_targets, replay_window
from .mjcf import (
    actuator_names,
    apply_muscle_parameters,
    build_mjcf,
    build_spec,
    compile_spec,
    default_drive_gains,
    driven_dofs,
)
from .muscles import MuscleSet
from .rollouts import (
    batch_activation,
    clear_warnings,
    default_threads,
    full_physics_state,
    raised_warnings,
    rollout_controls,
    to_steps,
)
from .runs import BatchResult, Character, SimulationResult, reduced_skeleton, replay

__all__ = [
    "BatchResult",
    "Character",
    "SimulationResult",
    "Simulator",
    "derived_simulators",
    "reduced_skeleton",
    "replay",
]

log = get_logger(__name__)
TRACKING_LIMIT_RAD = np.deg2rad(5.0)  # a driven DoF further than this from the recording: unstable
TRACKING_LIMIT_M = 0.05
_DERIVED = contextvars.ContextVar("synergy_derived_simulators", default=False)


@contextlib.contextmanager
def derived_simulators():
    """Simulators built inside say so at DEBUG instead of INFO: copies of a model already
    announced (another step or muscle table for a search, a turned body for a throw)."""
    token = _DERIVED.set(True)
    try:
        yield
    finally:
        _DERIVED.reset(token)


class Simulator:
    """Forward dynamics of a character replaying a recorded motion.

    Args:
        character: skeleton and muscles.
        motion: joint trajectories with model DoF names (radians / metres);
            it must hold every muscle-driven DoF. Driven DoF it lacks are held
            at the standing pose (with a warning).
        timestep: MuJoCo step, seconds.
        start_s, stop_s: the window replayed (default: the whole motion).
        reduced: simulate only the muscle DoF's ancestors and descendants.
        activation_dynamics: pass the activations through eq. 6 (the inputs
            are then excitations).
        drive_frequency: natural frequency of the drive PD loops, rad/s.
        nthread: rollout threads (default: ``default_threads()``: SYNERGY_THREADS, else up
            to 2 of the usable cores; results do not depend on it).
    """

    def __init__(
        self,
        character: Character,
        motion: JointTrajectory,
        *,
        timestep: float = 0.001,
        start_s: float | None = None,
        stop_s: float | None = None,
        reduced: bool = True,
        activation_dynamics: bool = False,
        drive_frequency: float = 1000.0,
        nthread: int | None = None,
    ) -> None:
        self.character = character
        self.motion = motion
        self._options = dict(
            timestep=timestep,
            start_s=start_s,
            stop_s=stop_s,
            reduced=reduced,
            activation_dynamics=activation_dynamics,
            drive_frequency=drive_frequency,
            nthread=nthread,
        )
        self.muscles = character.muscles
        self.muscle_dofs = list(self.muscles.dofs)
        full = character.skeleton
        for d in self.muscle_dofs:
            full.dof(d)  # a muscle on a DoF the skeleton lacks is refused here, naming it
        self.skeleton = reduced_skeleton(full, self.muscle_dofs) if reduced else full
        self.dof_names = self.skeleton.dof_names
        self.timestep = float(timestep)
        self.activation_dynamics = activation_dynamics
        self.nthread = nthread or default_threads()
        check_motion(motion, self.muscle_dofs)
        self.start_s, self.time_s = replay_window(motion, self.timestep, start_s, stop_s)
        self.n_steps = self.time_s.size
        targets = recorded_targets(motion, self.dof_names, full, self.time_s)
        self.q_desired, self.qdot_desired, self.qacc_desired, missing = targets
        if missing:
            warnings.warn(missing_message(missing), SynergyWarning, stacklevel=2)
        self._muscle_rows = [self.dof_names.index(d) for d in self.muscle_dofs]
        self.target = self.q_desired[self._muscle_rows]
        self._build_model(drive_frequency)
        self._prepare_rollouts()
        self._log_built()

    # ---- set-up -------------------------------------------------------------------------

    def _build_model(self, drive_frequency: float) -> None:
        """The MuJoCo model of the simulated body: the muscles, then a drive on every other DoF."""
        self.drive_gains = default_drive_gains(self.skeleton, self.muscles, drive_frequency)
        spec = build_spec(self.skeleton, self.muscles, timestep=self.timestep, drive_gains=self.drive_gains)
        self.model = compile_spec(spec)
        self.actuator_names = actuator_names(self.skeleton, self.muscles)
        self._driven = driven_dofs(self.skeleton, self.muscles)
        self._driven_rows = np.array([self.dof_names.index(d) for d in self._driven], dtype=int)
        self._rotational = np.array([self.skeleton.dof(d).type == "rotation" for d in self._driven])

    def _prepare_rollouts(self) -> None:
        """The rollouts' per-thread data, the drives' controls and the state every run starts from."""
        import mujoco

        self._datas = [mujoco.MjData(self.model) for _ in range(self.nthread)]
        self._drive_ctrl = feed_forward(self.model, self.drive_gains, self._driven, self._driven_rows,
                                        self.q_desired, self.qdot_desired, self.qacc_desired)  # fmt: skip
        q0, qdot0 = self.q_desired[:, 0], self.qdot_desired[:, 0]
        self._initial_state = full_physics_state(self.model, self._datas[0], q0, qdot0)
        self._rollout = None
        self._warned: list[str] = []
        # Every rollout starts the constraint solver (joint limits) from the same
        # warm start: otherwise it starts from whatever the thread's MjData last
        # held, and the result depends on the run's history and thread count.
        self._warmstart = np.zeros((1, self.model.nv))

    def _log_built(self) -> None:
        level = logging.DEBUG if _DERIVED.get() else logging.INFO
        if not log.isEnabledFor(level):
            return
        log.log(
            level,
            "model built: %d DoF (%d driven by muscles: %s), %d muscles, timestep %g s, "
            "window %.3f to %.3f s (%d steps), %s, %d rollout thread(s)",
            len(self.dof_names), len(self.muscle_dofs), ", ".join(self.muscle_dofs),
            len(self.muscles.muscles), self.timestep, self.start_s, self.time_s[-1], self.n_steps,
            "activation dynamics" if self.activation_dynamics else "no activation dynamics", self.nthread,
        )  # fmt: skip

    def control_time_s(self, rate_hz: float) -> np.ndarray:
        """Times of control samples at ``rate_hz`` covering the replayed window."""
        n = int(np.floor((self.time_s[-1] - self.start_s) * rate_hz + 1e-9)) + 1
        return self.start_s + np.arange(n) / rate_hz

    # ---- models ---------------------------------------------------------------------------

    def set_muscles(self, muscles: MuscleSet) -> None:
        """Use new muscle parameters (same muscles) for later runs."""
        apply_muscle_parameters(self.model, muscles)
        self.muscles = muscles

    def with_muscles(self, muscles: MuscleSet, **options) -> Simulator:
        """A simulator of the same motion and window with another muscle table (or options)."""
        with derived_simulators():
            return Simulator(
                Character(self.character.skeleton, muscles), self.motion, **{**self._options, **options}
            )

    def models_for(self, muscle_sets: list[MuscleSet]) -> list:
        """One model copy per parameter set (for :meth:`run_batch`)."""
        out = []
        for ms in muscle_sets:
            m = copy.copy(self.model)
            apply_muscle_parameters(m, ms)
            out.append(m)
        return out

    def mjcf_text(self) -> str:
        """MJCF of the simulated model with the current muscle parameters and drive gains."""
        return build_mjcf(self.skeleton, self.muscles, timestep=self.timestep, drive_gains=self.drive_gains)

    def write_mjcf(self, path: str | os.PathLike) -> Path:
        """Write :meth:`mjcf_text` atomically."""
        from ..outputs_files import write_text_atomic

        path = Path(path)
        write_text_atomic(path, self.mjcf_text())
        return path

    # ---- running --------------------------------------------------------------------------

    def muscle_controls(
        self,
        activations: np.ndarray,
        rate_hz: float | None = None,
        muscle_sets: list[MuscleSet] | None = None,
    ) -> np.ndarray:
        """Per-step muscle controls ``(..., n_muscles, n_steps)`` from activations at ``rate_hz``
        (None: already one column per step). With activation dynamics, each rollout of a batch
        ``(B, n_muscles, n)`` takes the time constants of its own ``muscle_sets[b]`` (default: the
        simulator's muscles)."""
        a = np.asarray(activations, dtype=float)
        if a.shape[-2] != len(self.muscles.muscles):
            raise InputError(
                f"activations have {a.shape[-2]} rows for {len(self.muscles.muscles)} muscles ({', '.join(self.muscles.names)})",
                field="activations",
            )
        if not np.all(np.isfinite(a)):
            raise InputError("activations contain NaN or infinite values", field="activations")
        steps = a if rate_hz is None else to_steps(a, self.time_s, self.start_s, rate_hz)
        if steps.shape[-1] < self.n_steps:
            raise InputError(
                f"{steps.shape[-1]} activation columns for {self.n_steps} steps", field="activations"
            )
        steps = np.clip(steps[..., : self.n_steps], 0.0, 1.0)
        if self.activation_dynamics:
            steps = batch_activation(steps, self.timestep, self.muscles, muscle_sets)
        return steps

    def _rollout_obj(self):
        from mujoco import rollout

        if self._rollout is None:
            self._rollout = rollout.Rollout(nthread=self.nthread)
        return self._rollout

    def _roll(self, models, muscle_ctrl: np.ndarray) -> np.ndarray:
        """States ``(B, n_steps, nstate)``: row 0 the initial state, row h after h steps."""
        b = muscle_ctrl.shape[0]
        n = self.n_steps - 1
        control = rollout_controls(muscle_ctrl[:, :, :n], self._drive_ctrl[:n])
        state0 = np.broadcast_to(self._initial_state, (b, self._initial_state.size))
        self._warned = []
        if self.n_steps > 1:
            clear_warnings(self._datas)
            states, _ = self._rollout_obj().rollout(
                models, self._datas, np.ascontiguousarray(state0), control, initial_warmstart=self._warmstart
            )
            self._warned = raised_warnings(self._datas)
        else:
            states = np.empty((b, 0, state0.shape[1]))
        return np.concatenate([state0[:, None, :], states], axis=1), control

    def states_from(self, state: np.ndarray, start_step: int, muscle_ctrl: np.ndarray) -> np.ndarray:
        """Roll B candidates from one full-physics ``state`` at step ``start_step``.

        ``muscle_ctrl`` is ``(B, n_muscles, n)`` per-step controls; returns the
        states after each of the n steps, ``(B, n, nstate)``.
        """
        b, _, n = muscle_ctrl.shape
        control = rollout_controls(muscle_ctrl, self._drive_ctrl[start_step : start_step + n])
        state0 = np.ascontiguousarray(np.broadcast_to(state, (b, state.size)))
        states, _ = self._rollout_obj().rollout(
            self.model, self._datas, state0, control, initial_warmstart=self._warmstart
        )
        return states

    @property
    def initial_state(self) -> np.ndarray:
        """The full-physics state at the window's start (recorded q and qdot)."""
        return self._initial_state.copy()

    def qpos_of(self, states: np.ndarray) -> np.ndarray:
        """qpos part of full-physics states ``(..., nstate) -> (..., nq)``."""
        return states[..., 1 : 1 + self.model.nq]

    def _check(self, qpos: np.ndarray) -> str:
        """'' if a rollout (qpos (n_steps, nq)) is sound, else a sentence naming time and DoF."""
        bad = ~np.isfinite(qpos)
        if bad.any():
            h, j = np.argwhere(bad)[0]
            return (
                f"the simulation became unstable (NaN) at t = {self.time_s[h]:.3f} s on '{self.dof_names[j]}'"
            )
        err = np.abs(qpos[:, self._driven_rows] - self.q_desired[self._driven_rows].T)
        limit = np.where(self._rotational, TRACKING_LIMIT_RAD, TRACKING_LIMIT_M)
        over = err > limit
        if over.any():
            h, j = np.argwhere(over)[0]
            return f"the simulation became unstable at t = {self.time_s[h]:.3f} s: '{self._driven[j]}' left the recording by {err[h, j]:.3g}"
        for d in self.muscle_dofs:
            lo, hi = self.skeleton.dof(d).range_rad
            col = qpos[:, self.dof_names.index(d)]
            out = (col < lo - 1.5) | (col > hi + 1.5)
            if out.any():
                h = int(np.flatnonzero(out)[0])
                return f"the simulation blew up at t = {self.time_s[h]:.3f} s: '{d}' reached {np.rad2deg(col[h]):.0f} degrees"
        return ""

    def run(
        self,
        activations: np.ndarray | None = None,
        *,
        synergies: np.ndarray | None = None,
        coefficients: np.ndarray | None = None,
        rate_hz: float | None = None,
    ) -> SimulationResult:
        """Simulate once.

        Args:
            activations: A ``(n_muscles, n_ctrl)`` in [0, 1], or give
            synergies: W ``(n_muscles, N)`` and coefficients: C ``(N, n_ctrl)``.
            rate_hz: control rate of A or C (None: one column per step).

        Raises:
            SolverError: the simulation became unstable (names time and DoF).
        """
        a = self._activations(activations, synergies, coefficients)
        steps = self.muscle_controls(a, rate_hz)
        states, control = self._roll(self.model, steps[None])
        nq = self.model.nq
        qpos, qvel = states[0, :, 1 : 1 + nq], states[0, :, 1 + nq : 1 + nq + self.model.nv]
        problem = self._check(qpos)
        if not problem and self._warned:
            problem = f"MuJoCo reported {', '.join(self._warned)} during the simulation"
        if problem:
            raise SolverError(problem + "; lower the time step or check the muscle parameters")
        err = np.abs(qpos[:, self._driven_rows] - self.q_desired[self._driven_rows].T)
        max_err = float(err[:, self._rotational].max()) if self._rotational.any() else 0.0
        full_control = (
            np.concatenate([control[0], control[0, -1:]], axis=0)
            if control.shape[1]
            else np.zeros((1, self.model.nu))
        )
        return SimulationResult(
            time_s=self.time_s.copy(),
            dof_names=list(self.dof_names),
            q=qpos.T.copy(),
            qdot=qvel.T.copy(),
            target=self.q_desired.copy(),
            muscle_dofs=list(self.muscle_dofs),
            activations=steps,
            controls=full_control,
            actuator_names=list(self.actuator_names),
            max_tracking_error=max_err,
        )

    @staticmethod
    def _activations(activations, synergies, coefficients) -> np.ndarray:
        if activations is not None:
            return np.asarray(activations, dtype=float)
        if synergies is None or coefficients is None:
            raise InputError(
                "give activations, or both synergies (W) and coefficients (C)", field="activations"
            )
        w, c = np.asarray(synergies, dtype=float), np.asarray(coefficients, dtype=float)
        if w.ndim != 2 or c.shape[-2] != w.shape[1]:
            raise InputError(
                f"W of shape {w.shape} and C of shape {c.shape} do not multiply", field="synergies"
            )
        return w @ c

    def run_batch(
        self,
        activations: np.ndarray,
        models=None,
        rate_hz: float | None = None,
        muscle_sets: list[MuscleSet] | None = None,
    ) -> BatchResult:
        """Many rollouts at once (C threads).

        Args:
            activations: ``(B, n_muscles, n_ctrl)`` (or ``(n_muscles, n_ctrl)``
                shared by all models).
            models: None (the current model) or a list of B models from
                :meth:`models_for`.
            muscle_sets: B parameter sets, one per rollout (their models are
                made here, and their activation time constants used).
        """
        a = np.asarray(activations, dtype=float)
        if muscle_sets is not None:
            models = self.models_for(muscle_sets)
        b = len(models) if models is not None else a.shape[0]
        if a.ndim == 2:
            a = np.broadcast_to(a, (b, *a.shape))
        steps = self.muscle_controls(a, rate_hz, muscle_sets)
        states, _ = self._roll(self.model if models is None else list(models), np.ascontiguousarray(steps))
        qpos = states[:, :, 1 : 1 + self.model.nq]
        stable = np.ones(b, dtype=bool)
        failure = []
        for k in range(b):
            problem = self._check(qpos[k])
            failure.append(problem)
            stable[k] = not problem
        q = np.swapaxes(qpos[:, :, self._muscle_rows], 1, 2).copy()
        q[~stable] = np.nan
        return BatchResult(q=q, stable=stable, failure=failure)
