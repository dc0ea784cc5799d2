"""One recorded throw's window made ready to throw, and the throw it gives.

A :class:`ThrowScene` is one recorded throw of a
:class:`~.character.ThrowCharacter`: the body outside the muscle-driven arm
replays that throw, turned about the vertical by ``yaw`` (the drives of
:class:`~synergy_addon.character.simulate.Simulator`, :mod:`.aim`), the ball
(:mod:`.ball`) is welded to the hand, and candidate C(t) run in batches
through ``mujoco.rollout`` (:meth:`ThrowScene.roll`: the ball held;
:meth:`ThrowScene.roll_released`: released at a given step).
:meth:`ThrowScene.simulate` runs one throw with the release: the grip is
switched off at the release step, and gives a :class:`ThrowMotion`.

:func:`adopt_muscles` copies a solve's calibrated muscle values from its
``model.xml`` into the scene's model.

Units: seconds, radians, metres; C(t) at the envelope rate (``rate_hz``).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..character.rollouts import fit_length, rollout_controls
from ..logs import get_logger
from .aim import turned_motion
from .ball import BALL_BODY, GRIP, BallSpec, add_ball, flight_path

if TYPE_CHECKING:
    from .character import RecordedThrow, ThrowCharacter

RELEASE_WINDOW_S = 0.06  # the search may release this far either side of the recorded release
log = get_logger(__name__)


@dataclass
class ThrowMotion:
    """One simulated throw (``time_s`` per simulation step, seconds).

    ``q`` ``(n_dofs, n_steps)`` over ``dof_names`` (radians / metres);
    ``activations`` ``(n_muscles, n_steps)``; ``ball`` ``(n_steps, 3)`` the
    ball centre while the window lasts; ``flight`` ``(n, 3)`` the ball centre
    from release until it lands, one row per step (``flight_time_s``), and
    ``landing_row`` the row where it lands (its highest point when it never
    rose to the target's height: then the flight goes on to the floor).
    """

    time_s: np.ndarray
    dof_names: list[str]
    muscle_dofs: list[str]
    q: np.ndarray
    activations: np.ndarray
    coefficients: np.ndarray
    ball: np.ndarray
    release_step: int
    release_pos: np.ndarray
    release_vel: np.ndarray
    flight: np.ndarray
    flight_time_s: np.ndarray
    landing_row: int = -1

    @property
    def ball_centre_at_landing(self) -> np.ndarray:
        """The ball centre where it lands (row ``landing_row`` of ``flight``), metres."""
        return self.flight[self.landing_row]

    @property
    def release_time_s(self) -> float:
        return float(self.time_s[self.release_step])

    @property
    def muscle_q(self) -> np.ndarray:
        return self.q[[self.dof_names.index(d) for d in self.muscle_dofs]]


class ThrowScene:
    """One recorded throw's window with the ball in the hand (see the module docstring)."""

    def __init__(self, character: ThrowCharacter, throw: RecordedThrow, yaw: float = 0.0) -> None:
        import mujoco
        from mujoco import rollout

        from ..character.simulate import Character, Simulator, derived_simulators

        self.character, self.throw, self.yaw = character, throw, float(yaw)
        self.pivot = character.pivot(throw.index)
        cfg = character.config
        a, b = throw.window_s
        t_motion = character.motion.time_s
        with derived_simulators():  # one per recorded throw and yaw: the character was announced
            self.sim = Simulator(
                Character(character.skeleton, character.muscles),
                turned_motion(character.motion, self.yaw, self.pivot),
                timestep=cfg.solve.timestep_s,
                start_s=max(a, float(t_motion[0])),
                stop_s=min(b, float(t_motion[-1])),
                activation_dynamics=bool(character.activation),
            )
        sim = self.sim
        self.rate_hz = character.rate_hz
        self.n_ctrl = len(sim.control_time_s(self.rate_hz))
        self.recorded_C = fit_length(throw.coefficients, self.n_ctrl)
        self.ball = character.ball
        hand = character.skeleton.segment(self.ball.hand)
        # the ball at the fingers, in front of the palm (palms face forward in the rest pose)
        self.grip_offset = np.array([self.ball.radius_m + 0.01, 0.0, -0.55 * hand.length])
        self.model, self.xml = add_ball(sim.mjcf_text(), self.ball, self.grip_offset)
        if character.reference_xml:
            adopt_muscles(self.model, character.reference_xml, character.muscles)
        self.nq0, self.nv0 = sim.model.nq, sim.model.nv
        self.n_muscles = len(character.muscles.muscles)
        self.dt = sim.timestep
        self.time_s = sim.time_s
        self.n_steps = sim.n_steps
        self._drive = self._drive_controls()
        self._state0 = self._initial_state()
        self._datas = [mujoco.MjData(self.model) for _ in range(sim.nthread)]
        self._rollout = rollout.Rollout(nthread=sim.nthread)
        self.grip_id = self.model.equality(GRIP).id
        self.ball_id = self.model.body(BALL_BODY).id
        # rollouts start from the model's equality flags, so the released ball has its own model copy
        self.released_model = copy.copy(self.model)
        self.released_model.eq_active0[self.grip_id] = 0
        log.debug("scene of throw '%s': turned %.2f degrees, %.3f to %.3f s (%d steps), ball held by '%s'",
                  throw.label, np.rad2deg(self.yaw), self.time_s[0], self.time_s[-1], self.n_steps,
                  self.ball.hand)  # fmt: skip

    def _drive_controls(self) -> np.ndarray:
        """Controls of the drives replaying the recorded body ``(n_steps, n_drives)``."""
        from ..errors import SolverError

        W = self.character.W
        try:
            res = self.sim.run(synergies=W, coefficients=self.recorded_C, rate_hz=self.rate_hz)
        except SolverError:
            # the drives' controls do not depend on the muscles; any stable run gives them
            res = self.sim.run(activations=np.zeros((self.n_muscles, self.n_ctrl)), rate_hz=self.rate_hz)
        return np.asarray(res.controls[:, self.n_muscles :])

    def _initial_state(self) -> np.ndarray:
        """Full-physics state at the window's start: recorded pose, ball in the hand moving with it."""
        import mujoco

        m = self.model
        d = mujoco.MjData(m)
        d.qpos[: self.nq0] = self.sim.q_desired[:, 0]
        d.qvel[: self.nv0] = self.sim.qdot_desired[:, 0]
        mujoco.mj_kinematics(m, d)
        hand = m.body(self.ball.hand).id
        rot = d.xmat[hand].reshape(3, 3)
        d.qpos[self.nq0 : self.nq0 + 3] = d.xpos[hand] + rot @ self.grip_offset
        d.qpos[self.nq0 + 3 : self.nq0 + 7] = d.xquat[hand]
        mujoco.mj_forward(m, d)
        vel = np.zeros(6)
        # velocity (angular, linear) of the hand frame, in world axes, at the ball centre
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, hand, vel, 0)
        lin = vel[3:] + np.cross(vel[:3], rot @ self.grip_offset)
        d.qvel[self.nv0 : self.nv0 + 3] = lin
        d.qvel[self.nv0 + 3 : self.nv0 + 6] = rot.T @ vel[:3]
        state = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(m, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        return state

    # ---- batches ---------------------------------------------------------------------------

    def muscle_steps(self, C: np.ndarray) -> np.ndarray:
        """Per-step muscle controls ``(B, n_muscles, n_steps)`` of C ``(B, N, n_ctrl)``, clipped to [0, 1]."""
        A = np.einsum("mn,bnt->bmt", self.character.W, np.asarray(C, float))
        return self.sim.muscle_controls(A, self.rate_hz)

    def roll(self, C: np.ndarray, n_steps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Ball held throughout: qpos ``(B, n, nq)`` and qvel ``(B, n, nv)`` of the first n steps."""
        steps = self.muscle_steps(C)
        return self.roll_steps(steps, n_steps)

    def roll_steps(self, steps: np.ndarray, n_steps: int | None = None, state=None, start: int = 0):
        """:meth:`roll` from per-step controls ``(B, n_muscles, >= start + n)``; row 0 is ``state``."""
        n = (self.n_steps - start) if n_steps is None else int(n_steps)
        b = steps.shape[0]
        m = self.model
        state0 = self._state0 if state is None else state
        k = max(n - 1, 0)
        control = rollout_controls(steps[:, :, start : start + k], self._drive[start : start + k])
        s0 = np.ascontiguousarray(np.broadcast_to(state0, (b, state0.size)))
        if n > 1:
            states, _ = self._rollout.rollout(m, self._datas, s0, control)
            states = np.concatenate([s0[:, None], states], axis=1)
        else:
            states = s0[:, None]
        qpos = states[:, :, 1 : 1 + m.nq]
        qvel = states[:, :, 1 + m.nq : 1 + m.nq + m.nv]
        return qpos, qvel

    def roll_released(self, C: np.ndarray, release_step: int) -> tuple[np.ndarray, np.ndarray]:
        """Like :meth:`roll` over the whole window, the ball released at ``release_step`` (no drag)."""
        steps = self.muscle_steps(C)
        r = int(release_step)
        qpos1, qvel1 = self.roll_steps(steps, r + 1)
        m = self.released_model
        b = steps.shape[0]
        n = self.n_steps - 1 - r
        state = np.empty((b, self._state0.size))
        state[:, 0] = r * self.dt
        state[:, 1 : 1 + m.nq] = qpos1[:, -1]
        state[:, 1 + m.nq : 1 + m.nq + m.nv] = qvel1[:, -1]
        state[:, 1 + m.nq + m.nv :] = self._state0[1 + m.nq + m.nv :]
        control = rollout_controls(steps[:, :, r : r + n], self._drive[r : r + n])
        states, _ = self._rollout.rollout(m, self._datas, state, control)
        qpos = np.concatenate([qpos1, states[:, :, 1 : 1 + m.nq]], axis=1)
        qvel = np.concatenate([qvel1, states[:, :, 1 + m.nq : 1 + m.nq + m.nv]], axis=1)
        return qpos, qvel

    def ball_states(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ball centre and velocity ``(..., 3)`` from qpos / qvel."""
        return qpos[..., self.nq0 : self.nq0 + 3], qvel[..., self.nv0 : self.nv0 + 3]

    def release_candidates(self, reference_steps: int | None = None) -> np.ndarray:
        """Steps the release may happen at: the recorded event +- 60 ms (or around ``reference_steps``)."""
        ev = self.throw.release_event_s
        centre = reference_steps if ev is None else int(round((ev - self.time_s[0]) / self.dt))
        if centre is None:
            centre = self.peak_speed_step()
        half = int(round(RELEASE_WINDOW_S / self.dt))
        return np.arange(max(1, centre - half), min(self.n_steps - 2, centre + half) + 1)

    def peak_speed_step(self) -> int:
        """Step of the hand's (ball's) peak speed with the recorded C(t): the release when no event says."""
        qpos, qvel = self.roll(self.recorded_C[None])
        _, vel = self.ball_states(qpos[0], qvel[0])
        return int(np.argmax(np.linalg.norm(vel, axis=1)))

    # ---- one throw ----------------------------------------------------------------------------

    def simulate(self, C: np.ndarray, release_step: int, plane_z: float = 0.0) -> ThrowMotion:
        """Run C ``(N, n_ctrl)``, the grip released at ``release_step``; the ball flies until it falls to ``plane_z``."""
        import mujoco

        C = fit_length(np.asarray(C, float), self.n_ctrl)
        steps = self.muscle_steps(C[None])
        r = int(np.clip(release_step, 1, self.n_steps - 1))
        qpos1, qvel1 = self.roll_steps(steps, r + 1)
        m = self.model
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = qpos1[0, -1], qvel1[0, -1]
        d.time = float(r * self.dt)
        d.eq_active[self.grip_id] = 0
        k = self.ball.drag_factor if self.ball.drag_coefficient > 0 else 0.0
        n_after = self.n_steps - 1 - r
        qpos = np.empty((self.n_steps, m.nq))
        qpos[: r + 1] = qpos1[0]
        for h in range(n_after):
            d.ctrl[: self.n_muscles] = steps[0, :, r + h]
            d.ctrl[self.n_muscles :] = self._drive[r + h]
            if k:
                v = d.qvel[self.nv0 : self.nv0 + 3]
                d.xfrc_applied[self.ball_id, :3] = -k * self.ball.mass_kg * np.linalg.norm(v) * v
            mujoco.mj_step(m, d)
            qpos[r + 1 + h] = d.qpos
        release_pos = qpos1[0, -1, self.nq0 : self.nq0 + 3].copy()
        release_vel = qvel1[0, -1, self.nv0 : self.nv0 + 3].copy()
        path, landing_row = _flight_until(release_pos, release_vel, self.dt, self.ball, plane_z)
        return ThrowMotion(
            time_s=self.time_s.copy(),
            dof_names=list(self.sim.dof_names),
            muscle_dofs=list(self.sim.muscle_dofs),
            q=qpos[:, : self.nq0].T.copy(),
            activations=steps[0],
            coefficients=C,
            ball=qpos[:, self.nq0 : self.nq0 + 3].copy(),
            release_step=r,
            release_pos=release_pos,
            release_vel=release_vel,
            flight=path,
            flight_time_s=np.arange(path.shape[0]) * self.dt,
            landing_row=landing_row,
        )


def _flight_until(
    pos, vel, dt, ball: BallSpec, plane_z: float, max_time_s: float = 6.0
) -> tuple[np.ndarray, int]:
    """The ball centre per step from release until it falls to ``plane_z`` (the last row on the plane),
    and the row where it lands. A ball that never comes down through the plane (it does not rise that
    high) flies on to the floor; its landing row is then its highest point, the nearest it came."""
    xs, _ = flight_path(pos, vel, dt, ball, int(max_time_s / dt))
    for level in (plane_z, ball.radius_m):
        # from above the level to on or below it: the descending crossing
        below = np.flatnonzero((xs[:-1, 2] > level) & (xs[1:, 2] <= level))
        if below.size:
            h = int(below[0]) + 1
            w = (xs[h - 1, 2] - level) / (xs[h - 1, 2] - xs[h, 2])
            path = np.vstack([xs[:h], xs[h - 1] + w * (xs[h] - xs[h - 1])])
            if level == plane_z:
                return path, path.shape[0] - 1
            return path, int(np.argmax(path[:, 2]))
    return xs, int(np.argmax(xs[:, 2]))


def adopt_muscles(model, reference_xml: str, muscles) -> None:
    """Copy the muscles' actuator, tendon and passive-joint values of a solve's ``model.xml`` into ``model``.

    The solve's model is the authority on the calibrated muscles; the body and
    the ball come from the rebuilt model. Names that the reference lacks are left.
    """
    import mujoco

    ref = mujoco.MjModel.from_xml_string(reference_xml)
    for m in muscles.muscles:
        for kind, fields in (
            ("actuator", ("actuator_gainprm", "actuator_biasprm", "actuator_lengthrange", "actuator_gear")),
        ):
            try:
                i, j = getattr(model, kind)(m.name).id, getattr(ref, kind)(m.name).id
            except KeyError:
                continue
            for f in fields:
                getattr(model, f)[i] = getattr(ref, f)[j]
        try:
            ti, tj = model.tendon(m.name + "_tendon").id, ref.tendon(m.name + "_tendon").id
        except KeyError:
            continue
        a, b = model.tendon_adr[ti], ref.tendon_adr[tj]
        n = model.tendon_num[ti]
        model.wrap_prm[a : a + n] = ref.wrap_prm[b : b + n]
    for dof in muscles.dofs:
        try:
            ji, jj = model.joint(dof).id, ref.joint(dof).id
        except KeyError:
            continue
        model.jnt_stiffness[ji] = ref.jnt_stiffness[jj]
        model.dof_damping[model.jnt_dofadr[ji]] = ref.dof_damping[ref.jnt_dofadr[jj]]
        model.qpos_spring[model.jnt_qposadr[ji]] = ref.qpos_spring[ref.jnt_qposadr[jj]]
