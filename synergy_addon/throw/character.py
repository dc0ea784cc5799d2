"""The calibrated character with its recorded throws, holding a ball.

A :class:`ThrowCharacter` is what a solve leaves behind (from a
:class:`~synergy_addon.pipeline.PipelineResult` or from a solve's output
folder: ``results.json``, ``coefficients_all.csv``, ``config.toml``,
``model.xml``): the skeleton, the calibrated muscles, the synergies W, and
every recorded throw (its window, its C(t), its ball-release event).

A :class:`ThrowScene` is one recorded throw's window made ready to throw:
the body outside the muscle-driven arm replays that throw, turned about the
vertical by ``yaw`` (the drives of :class:`~synergy_addon.character.simulate.Simulator`,
:mod:`.aim`), the ball (:mod:`.ball`) is welded to the hand, and candidate
C(t) run in batches through ``mujoco.rollout`` (:meth:`ThrowScene.roll`: the
ball held; :meth:`ThrowScene.roll_released`: released at a given step).
:meth:`ThrowScene.simulate` runs one throw with the release: the grip is
switched off at the release step.

Units: seconds, radians, metres; C(t) at the envelope rate (``rate_hz``).
"""

from __future__ import annotations

import copy
import json
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import InputError
from .aim import pelvis_position, turned_motion
from .ball import BALL_BODY, GRIP, BallSpec, add_ball, flight_path

RELEASE_WINDOW_S = 0.06  # the search may release this far either side of the recorded release


@dataclass(frozen=True)
class RecordedThrow:
    """One recorded throw: its window (recording time, s), C(t) ``(N, n)`` and release event (s or None)."""

    index: int
    label: str
    window_s: tuple[float, float]
    coefficients: np.ndarray
    release_event_s: float | None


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


class ThrowCharacter:
    """A calibrated character and its recorded throws (see the module docstring)."""

    def __init__(self, config, W, rate_hz, throws, parameters, reference_xml: str = "", ball=None,
                 activation: dict | None = None):  # fmt: skip
        from ..character.muscles import muscles_for
        from ..character.skeleton import build_skeleton
        from ..pipeline import read_pipeline_motion

        self.config = config
        self.W = np.asarray(W, float)
        self.rate_hz = float(rate_hz)
        self.throws: list[RecordedThrow] = list(throws)
        self.ball = ball or BallSpec()
        self.skeleton = build_skeleton(config.subject.height_m, config.subject.mass_kg)
        base = muscles_for(list(config.emg.muscles)).with_initial(config.muscles)
        names = base.names
        self.muscles = base.with_parameters(
            *[[parameters[m][k] for m in names] for k in ("F_o", "l_mr", "r", "qr")]
        )
        # the solve's calibrated activation dynamics (time constants, s); None or {}: none
        self.activation = {k: float(v) for k, v in (activation or {}).items() if k.endswith("_s")}
        if self.activation:
            self.muscles = replace(
                self.muscles,
                tau_ne=self.activation.get("tau_ne_s", self.muscles.tau_ne),
                tau_act=self.activation["tau_act_s"],
                tau_deact=self.activation["tau_deact_s"],
            )
        self.reference_xml = reference_xml
        motion = read_pipeline_motion(config, self.skeleton)
        # recording time (the EMG's), as the pipeline's simulator uses
        self.motion = replace(motion, start_time_s=motion.start_time_s - config.trials.motion_offset_s)
        self._scenes: dict[int, ThrowScene] = {}

    # ---- construction ---------------------------------------------------------------------

    @classmethod
    def from_result(cls, result, ball: BallSpec | None = None) -> ThrowCharacter:
        """From a :class:`~synergy_addon.pipeline.PipelineResult`."""
        throws = _recorded_throws(
            result.config, result.C_all, result.trial_boundaries, result.trial_labels, result.envelope_rate_hz
        )
        return cls(result.config, result.W, result.envelope_rate_hz, throws, result.parameters, result.mjcf,
                   ball, activation=getattr(result, "activation", None))  # fmt: skip

    @classmethod
    def from_folder(cls, folder: str | os.PathLike, ball: BallSpec | None = None) -> ThrowCharacter:
        """From a solve's output folder (``results.json``, ``coefficients_all.csv``, ``config.toml``, ``model.xml``)."""
        from ..config import loads_config

        folder = Path(folder)
        paths = {n: folder / n for n in ("results.json", "coefficients_all.csv", "config.toml")}
        for name, p in paths.items():
            if not p.is_file():
                raise InputError(
                    f"the folder holds no {name}; give the output folder of a finished solve "
                    "(python -m synergy_addon solve CONFIG --out DIR)",
                    path=folder,
                )
        try:
            res = json.loads(paths["results.json"].read_text(encoding="utf-8"))
            syn, trials, params = res["synergies"], res["trials"], res["parameters"]
        except (ValueError, KeyError) as exc:
            raise InputError(
                f"results.json is not a solve's result ({exc})", path=paths["results.json"]
            ) from None
        config = loads_config(paths["config.toml"].read_text(encoding="utf-8"), base_dir=folder)
        # the solve wrote its inputs' absolute paths; its config.toml is relative to the original config
        inputs = res.get("inputs", {})
        for section in ("emg", "motion"):
            recorded = inputs.get(section)
            if recorded and Path(recorded).is_file():
                getattr(config, section).file = Path(recorded)
        C_all = _read_csv_columns(paths["coefficients_all.csv"])[1:]
        throws = _recorded_throws(
            config,
            C_all,
            np.asarray(trials["boundaries"]),
            list(trials["labels"]),
            trials["envelope_rate_hz"],
        )
        model = folder / "model.xml"
        xml = model.read_text(encoding="utf-8") if model.is_file() else ""
        return cls(config, np.asarray(syn["W"]), trials["envelope_rate_hz"], throws, params, xml, ball,
                   activation=res.get("activation_dynamics"))  # fmt: skip

    # ---- queries --------------------------------------------------------------------------

    @property
    def muscle_dofs(self) -> list[str]:
        return list(self.muscles.dofs)

    def scene(self, index: int, yaw: float = 0.0) -> ThrowScene:
        """The ready-to-throw window of recorded throw ``index``, the body turned by ``yaw`` radians (built once)."""
        key = (index, round(float(yaw), 9))
        if key not in self._scenes:
            if len(self._scenes) > 24:
                self._scenes.pop(next(iter(self._scenes)))
            self._scenes[key] = ThrowScene(self, self.throws[index], yaw)
        return self._scenes[key]

    def pivot(self, index: int) -> np.ndarray:
        """Where the thrower stands at the start of throw ``index``: the pelvis over the floor (x, y, 0), m."""
        t = self.motion.time_s
        frame = int(np.clip(np.searchsorted(t, self.throws[index].window_s[0]), 0, t.size - 1))
        p = pelvis_position(self.motion, frame)
        return np.array([p[0], p[1], 0.0])

    def recorded_range(self) -> np.ndarray:
        """Range ``(n_muscle_dofs, 2)`` of the muscle-driven angles over the recorded throws, radians."""
        t = self.motion.time_s
        keep = np.zeros(t.size, bool)
        for th in self.throws:
            keep |= (t >= th.window_s[0]) & (t <= th.window_s[1])
        values = np.array([self.motion.coordinate(d)[keep] for d in self.muscle_dofs])
        return np.column_stack([values.min(axis=1), values.max(axis=1)])


def _read_csv_columns(path: Path) -> np.ndarray:
    """A numeric CSV with one header line as columns ``(n_columns, n_rows)``."""
    try:
        return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).T
    except ValueError as exc:
        raise InputError(f"cannot read the table ({exc})", path=path) from None


def _release_events(config) -> list[float]:
    """Times of the 'release' events of the EMG (or motion) C3D, recording time, s."""
    from ..io import read_c3d

    times: list[float] = []
    for section in ("emg", "motion"):
        path = getattr(config, section).file
        if path is None or Path(path).suffix.lower() != ".c3d" or not Path(path).is_file():
            continue
        offset = config.trials.motion_offset_s if section == "motion" else 0.0
        times = [e.time_s - offset for e in read_c3d(path).events if "release" in e.label.lower()]
        if times:
            break
    return sorted(times)


def _recorded_throws(config, C_all, boundaries, labels, rate_hz) -> list[RecordedThrow]:
    """The recorded throws of a solve: windows of ``[trials]``, C(t) cut at ``boundaries``."""
    C_all = np.asarray(C_all, float)
    windows = list(config.trials.windows)
    if not windows:
        n = C_all.shape[1] / float(rate_hz)
        windows = [(0.0, n)]
    events = _release_events(config)
    out = []
    for k, (a, b) in enumerate(windows):
        inside = [t for t in events if a <= t <= b]
        label = labels[k] if k < len(labels) else f"trial {k + 1}"
        C = C_all[:, int(boundaries[k]) : int(boundaries[k + 1])]
        out.append(RecordedThrow(k, label, (float(a), float(b)), C, inside[0] if inside else None))
    return out


def recorded_distance_m(label: str) -> float | None:
    """The target distance a trial's name gives ('7m_3' -> 7.0), or None."""
    m = re.search(r"(\d+(?:\.\d+)?)\s*m(?![a-z])", label.lower())
    return float(m.group(1)) if m else None


class ThrowScene:
    """One recorded throw's window with the ball in the hand (see the module docstring)."""

    def __init__(self, character: ThrowCharacter, throw: RecordedThrow, yaw: float = 0.0) -> None:
        import mujoco
        from mujoco import rollout

        from ..character.simulate import Character, Simulator

        self.character, self.throw, self.yaw = character, throw, float(yaw)
        self.pivot = character.pivot(throw.index)
        cfg = character.config
        a, b = throw.window_s
        t_motion = character.motion.time_s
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
        control = np.empty((b, max(n - 1, 0), m.nu))
        control[:, :, : self.n_muscles] = np.swapaxes(steps[:, :, start : start + n - 1], 1, 2)
        control[:, :, self.n_muscles :] = self._drive[None, start : start + n - 1]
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
        control = np.empty((b, n, m.nu))
        control[:, :, : self.n_muscles] = np.swapaxes(steps[:, :, r : r + n], 1, 2)
        control[:, :, self.n_muscles :] = self._drive[None, r : r + n]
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


def fit_length(C: np.ndarray, n: int) -> np.ndarray:
    """C ``(N, T)`` cropped or padded with its edge values to ``n`` columns."""
    C = np.asarray(C, float)
    if C.shape[1] >= n:
        return C[:, :n].copy()
    return np.concatenate([C, np.repeat(C[:, -1:], n - C.shape[1], axis=1)], axis=1)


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
