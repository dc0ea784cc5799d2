"""The search: a new C(t) in synergy space that throws the ball onto a target.

The new coefficients are the nearest recorded throw's, each synergy scaled
by a gain: ``C_i(t) = g_i C_near,i(t)``, so the shape and timing of every
synergy (the recorded person's style) is kept, and the body outside the
muscle-driven arm replays that throw, turned about the vertical to face the
target (:mod:`.aim`). The unknowns are the gains ``g`` (two for the paper's
two synergies) and the release step, within 60 ms of the recorded release
(or of the hand's peak speed when the recording has no release event).

1. **Nearest throw**: among the throws recorded at the distance nearest the
   target's (from the trials' names, '7m_3'; all throws when the names say
   none), each simulated with its own C(t) and the ball, the one whose
   release gets closest to the target's distance (from the thrower's standing
   point, at the target's height) while moving the release the least. When
   the search from it cannot reach the target, it starts again from the next
   recorded distance's best throw (three at most) and keeps the closest.
2. **Grid**: gains on a log grid around 1, each rolled out in one batch
   (``mujoco.rollout``); every release step of the window is tried for each
   (the flight has a closed form, :func:`.ball.flight`). The cost is the
   squared miss plus penalties: activations ``W C`` above 1, muscle-driven
   angles outside the recorded range (less a 5 degree margin inside the
   allowed 10), release moved from the recorded one, gains away from 1.
3. **Refine**: with the release step fixed and the ball released there, the
   miss is zeroed along the log-gain direction of its (wide central
   difference) gradient by batched bisection, penalised gains excluded.
4. **Aim**: the body is turned so that the throw's azimuth meets the target's,
   at most ``max_turn_deg``; steps 3-4 repeat on the turned body (turning
   keeps the distance to a tenth of a millimetre).

A target out of reach gets the closest throw found and a message that says
by how much it missed; :attr:`ThrowSolution.reached` is False.

Public API: :class:`ThrowOptions`, :class:`ThrowSolution`,
:func:`throw_at(character, target, options, progress, cancel) -> ThrowSolution`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..progress import CancelToken, ProgressCallback, no_progress
from .aim import azimuth, wrap_angle
from .ball import flight
from .character import ThrowCharacter, ThrowMotion, ThrowScene, recorded_distance_m
from .replay import landing_of

RANGE_MARGIN_RAD = np.deg2rad(5.0)  # the search keeps 5 of the allowed 10 degrees in reserve


@dataclass
class ThrowOptions:
    """Settings of the search (the ``[throw]`` table; see docs/throw.md).

    Attributes:
        tolerance_m: a landing this close to the target counts as reached.
        grid: gains per synergy on the first grid (log-spaced).
        gain_range: (lowest, highest) gain of the grid.
        iterations: Gauss-Newton iterations of the refinement (0: grid only).
        aim_rounds: turn-and-refine rounds.
        max_turn_deg: the most the recorded body may be turned to face the target.
        release_weight_s: a release moved by this much costs as much as a 5 cm miss.
        freeze_gains: keep every gain at 1 (the recorded C(t); a control for tests).
        starts: recorded throws the search may start from in turn when one cannot reach.
    """

    tolerance_m: float = 0.05
    grid: int = 5
    gain_range: tuple[float, float] = (0.6, 1.4)
    iterations: int = 12
    aim_rounds: int = 4
    max_turn_deg: float = 60.0
    release_weight_s: float = 0.03
    freeze_gains: bool = False
    starts: int = 3


@dataclass
class ThrowSolution:
    """The throw found (SI units; positions in scene axes, metres)."""

    target: np.ndarray
    landing_point: np.ndarray
    landing_error_m: float
    reached: bool
    message: str
    nearest_index: int
    nearest_label: str
    gains: np.ndarray
    yaw_rad: float
    motion: ThrowMotion
    recorded_coefficients: np.ndarray
    correlation: np.ndarray
    max_activation: float
    angle_excess_rad: np.ndarray
    recorded_range_rad: np.ndarray
    n_rollouts: int
    timings_s: dict[str, float] = field(default_factory=dict)
    log: list[dict] = field(default_factory=list)

    @property
    def release_time_s(self) -> float:
        return self.motion.release_time_s

    @property
    def release_speed_m_s(self) -> float:
        return float(np.linalg.norm(self.motion.release_vel))


class _Problem:
    """Costs of gains and release steps on one scene for one target."""

    def __init__(self, scene: ThrowScene, target: np.ndarray, options: ThrowOptions, limits: np.ndarray):
        self.scene, self.target, self.options = scene, target, options
        self.plane_z = float(target[2]) + scene.ball.radius_m
        self.radius_t = float(np.hypot(*(target[:2] - scene.pivot[:2])))
        self.candidates = scene.release_candidates()
        ev = scene.throw.release_event_s
        self.centre = self.candidates[len(self.candidates) // 2] if ev is not None else None
        self.limits = limits
        self.rows = [scene.sim.dof_names.index(d) for d in scene.sim.muscle_dofs]
        self.W = scene.character.W
        self.peak_C = scene.recorded_C.max(axis=1)
        self.n_rollouts = 0

    def coefficients(self, log_gains: np.ndarray) -> np.ndarray:
        """C ``(B, N, n_ctrl)`` of log-gains ``(B, N)``."""
        return np.exp(log_gains)[:, :, None] * self.scene.recorded_C[None]

    def evaluate(self, log_gains: np.ndarray, release: int | None = None) -> dict:
        """Landing (B, n_release, 3), misses (B, n_release) and penalties (B,) of log-gains (B, N).

        ``release`` None: the ball stays in the hand all along (the grid: every
        release step at once, angles checked with a 5 degree margin); an index
        of the candidates: the ball is released there (angles with 1 degree).
        """
        sc = self.scene
        C = self.coefficients(log_gains)
        if release is None:
            # up to the last release step: what comes after depends on the release
            qpos, qvel = sc.roll(C, int(self.candidates[-1]) + 1)
            margin = RANGE_MARGIN_RAD
        else:
            qpos, qvel = sc.roll_released(C, int(self.candidates[release]))
            margin = np.deg2rad(1.0)
        self.n_rollouts += C.shape[0]
        pos, vel = sc.ball_states(qpos[:, self.candidates], qvel[:, self.candidates])
        b, n = pos.shape[:2]
        f = flight(pos.reshape(-1, 3), vel.reshape(-1, 3), sc.dt, sc.ball, self.plane_z)
        landing = f.landing.reshape(b, n, 3)
        radial = np.hypot(landing[..., 0] - sc.pivot[0], landing[..., 1] - sc.pivot[1])
        # a flight that never comes down to the plane misses by its distance from it, too
        short = np.where(f.landed, 0.0, self.plane_z - f.landing[:, 2]).reshape(b, n)
        miss = np.hypot(radial - self.radius_t, short)
        signed = np.where(short > 0, -miss, radial - self.radius_t)
        q = qpos[:, :, self.rows]
        allowed = np.deg2rad(10.0) - margin
        excess = np.maximum(q - (self.limits[:, 1] + allowed), 0) + np.maximum(
            (self.limits[:, 0] - allowed) - q, 0
        )
        angle_pen = np.nan_to_num(excess.max(axis=(1, 2)), nan=10.0)
        act_pen = np.maximum(np.einsum("mn,bnt->bmt", self.W, C).max(axis=(1, 2)) - 1.0, 0.0)
        unstable = ~np.isfinite(qpos).all(axis=(1, 2))
        return {
            "landing": landing,
            "miss": miss,
            "signed": signed,
            "angle": angle_pen,
            "activation": act_pen,
            "penalty": 10.0 * angle_pen + 10.0 * act_pen + np.where(unstable, 1e6, 0.0),
        }

    def release_cost(self) -> np.ndarray:
        """Cost (m^2) of each release candidate for moving away from the recorded release."""
        if self.centre is None:
            return np.zeros(len(self.candidates))
        dt = (self.candidates - self.centre) * self.scene.dt
        return (0.05 * dt / self.options.release_weight_s) ** 2

    def total(self, ev: dict, log_gains: np.ndarray) -> np.ndarray:
        """Scalar cost (B, n_release) in m^2."""
        gains_cost = (0.05 * log_gains / 0.5) ** 2
        return (
            ev["miss"] ** 2
            + self.release_cost()[None]
            + gains_cost.sum(axis=1)[:, None]
            + (ev["penalty"] ** 2 + ev["penalty"])[:, None]
        )


def _grid(options: ThrowOptions, n: int) -> np.ndarray:
    if options.freeze_gains:
        return np.zeros((1, n))
    axis = np.log(np.geomspace(*options.gain_range, options.grid))
    mesh = np.meshgrid(*([axis] * n), indexing="ij")
    return np.column_stack([m.ravel() for m in mesh])


def _line(
    problem: _Problem, log_g: np.ndarray, d: np.ndarray, a: np.ndarray, r: int
) -> tuple[np.ndarray, np.ndarray]:
    """Signed misses and validity (no penalty) at ``log_g + a d`` for the steps ``a`` (one batch)."""
    ev = problem.evaluate(log_g[None] + a[:, None] * d[None], r)
    return ev["signed"][:, r], ev["penalty"] == 0


def _refine(
    problem: _Problem, log_g: np.ndarray, r: int, options: ThrowOptions, cancel, log: list
) -> np.ndarray:
    """Zero the miss along one direction of the log-gains, the ball released at candidate ``r``.

    The landing is not smooth at the millimetre scale (a joint touching its
    limit for one step more or less shifts it), so the slope comes from wide
    central differences and the root from batched bisection, which only needs
    the sign of the miss: 7 evaluations per batch, each batch shrinking the
    bracket 6 times.
    """
    if options.freeze_gains or options.iterations == 0:
        return log_g
    n = log_g.size
    h = 0.02
    probes = np.concatenate([log_g[None] + h * np.eye(n), log_g[None] - h * np.eye(n)])
    ev = problem.evaluate(probes, r)
    grad = (ev["signed"][:n, r] - ev["signed"][n:, r]) / (2 * h)
    if not np.all(np.isfinite(grad)) or np.linalg.norm(grad) < 1e-9:
        return log_g
    d = -grad / np.linalg.norm(grad)
    a = np.linspace(-0.4, 0.4, 13)
    f, ok = _line(problem, log_g, d, a, r)
    lo, hi = _bracket(a, f, ok)
    if lo is None:
        # no sign change among the allowed gains: the closest allowed throw
        best = int(np.argmin(np.where(ok, np.abs(f), np.inf))) if ok.any() else a.size // 2
        log.append(
            {"line": "no root", "gains": np.exp(log_g + a[best] * d).tolist(), "miss_m": float(abs(f[best]))}
        )
        return log_g + a[best] * d
    for it in range(max(1, options.iterations // 3)):
        if cancel is not None:
            cancel.check()
        inner = np.linspace(lo, hi, 7)
        fi, oki = _line(problem, log_g, d, inner, r)
        nlo, nhi = _bracket(inner, fi, oki)
        k = int(np.argmin(np.where(oki, np.abs(fi), np.inf)))
        log.append(
            {"iteration": it + 1, "gains": np.exp(log_g + inner[k] * d).tolist(), "miss_m": float(abs(fi[k]))}
        )
        best_a = inner[k]
        if nlo is None or abs(fi[k]) < 1e-3:
            break
        lo, hi = nlo, nhi
    return log_g + best_a * d


def _bracket(a: np.ndarray, f: np.ndarray, ok: np.ndarray) -> tuple[float | None, float | None]:
    """The sign change of ``f`` between allowed neighbours nearest the middle of ``a``."""
    pairs = [i for i in range(a.size - 1) if ok[i] and ok[i + 1] and np.sign(f[i]) != np.sign(f[i + 1])]
    if not pairs:
        return None, None
    mid = (a.size - 1) / 2
    i = min(pairs, key=lambda j: abs(j + 0.5 - mid))
    return float(a[i]), float(a[i + 1])


def _starts(character: ThrowCharacter, target: np.ndarray, options: ThrowOptions, limits):
    """Recorded throws to start from, nearest first (at most three), each with the rollouts choosing it took.

    Where the trials' names give their target distance ('7m_3'), the throws
    are grouped by it, the group recorded nearest the target's distance
    first, and each group gives the throw whose recorded C(t) comes closest to
    the target while moving the release the least. When the names say
    nothing, the three such throws of all come in that order. A generator:
    a later group is simulated only when the search asks for it.
    """
    dist = float(np.hypot(*(target[:2] - character.pivot(0)[:2])))
    labelled = [recorded_distance_m(t.label) for t in character.throws]
    zero = np.zeros((1, character.W.shape[1]))

    def cost(k: int) -> float:
        problem = _Problem(character.scene(k), target, options, limits)
        return float(problem.total(problem.evaluate(zero), zero).min())

    if all(d is not None for d in labelled):
        for g in sorted(set(labelled), key=lambda d: (abs(d - dist), d))[:3]:
            group = [k for k, d in enumerate(labelled) if d == g]
            costs = {k: cost(k) for k in group}
            yield min(group, key=costs.get), len(group)
    else:
        costs = {k: cost(k) for k in range(len(labelled))}
        for j, k in enumerate(sorted(costs, key=costs.get)[:3]):
            yield k, len(costs) if j == 0 else 0


def _search_from(character, k, target, options, limits, progress, cancel):
    """Grid, refinement and aiming from recorded throw ``k``: (problem, log-gains, motion, rollouts, log, timings)."""
    n = character.W.shape[1]
    yaw, log_g, r, log, rolls, timings = 0.0, np.zeros(n), 0, [], 0, {}
    max_turn = np.deg2rad(options.max_turn_deg)
    for round_ in range(max(1, options.aim_rounds)):
        t = time.perf_counter()
        problem = _Problem(character.scene(k, yaw), target, options, limits)
        progress(round_ / max(1, options.aim_rounds), f"aiming, round {round_ + 1}")
        if round_ == 0:
            grid = _grid(options, n)
            ev = problem.evaluate(grid)
            cost = problem.total(ev, grid)
            i, r = np.unravel_index(int(np.argmin(cost)), cost.shape)
            log_g = grid[i]
            log.append(
                {
                    "grid": int(grid.shape[0]),
                    "gains": np.exp(log_g).tolist(),
                    "miss_m": float(ev["miss"][i, r]),
                }
            )
        if round_ == 0 or abs(float(problem.evaluate(log_g[None], int(r))["signed"][0, r])) > 1e-3:
            log_g = _refine(problem, log_g, int(r), options, cancel, log)
        rolls += problem.n_rollouts
        timings[f"round_{round_ + 1}"] = time.perf_counter() - t
        C = problem.coefficients(log_g[None])[0]
        motion = problem.scene.simulate(C, int(problem.candidates[r]), problem.plane_z)
        pivot = problem.scene.pivot
        turn = wrap_angle(azimuth(target - pivot) - azimuth(motion.ball_centre_at_landing - pivot))
        new_yaw = float(np.clip(yaw + turn, -max_turn, max_turn))
        landing = landing_of(motion, problem.scene.ball.radius_m)
        if np.linalg.norm(landing - target) < 1e-3 or abs(new_yaw - yaw) < 1e-7:
            break
        yaw = new_yaw
    return problem, log_g, motion, rolls, log, timings


def throw_at(
    character: ThrowCharacter,
    target,
    options: ThrowOptions | None = None,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> ThrowSolution:
    """The throw of ``character`` that lands nearest ``target`` (x, y, z in metres, scene axes).

    It starts from the nearest recorded throw; when that cannot reach the
    target, from the best throw of the next-nearest recorded distances (at
    most three in all), and keeps the closest landing.
    """
    from ..progress import subrange

    options = options or ThrowOptions()
    target = np.asarray(target, float).reshape(3)
    t0 = time.perf_counter()
    limits = character.recorded_range()
    progress(0.0, "nearest recorded throw")
    timings: dict[str, float] = {}
    best, rolls = None, 0
    for j, (k, used) in enumerate(_starts(character, target, options, limits)):
        rolls += used
        if j == 0:
            timings["nearest"] = time.perf_counter() - t0
        if cancel is not None:
            cancel.check()
        found = _search_from(
            character, k, target, options, limits, subrange(progress, 0.1 + 0.3 * j, 0.4 + 0.3 * j), cancel
        )
        rolls += found[3]
        timings.update({f"{character.throws[k].label}:{key}": v for key, v in found[5].items()})
        error = float(np.linalg.norm(landing_of(found[2], character.ball.radius_m) - target))
        if best is None or error < best[0]:
            best = (error, k, found)
        if error <= options.tolerance_m or j + 1 >= options.starts:
            break
    timings["total"] = time.perf_counter() - t0
    progress(1.0, "done")
    _, k, (problem, log_g, motion, _, log, _) = best
    return _solution(
        character, problem, target, k, log_g, problem.scene.yaw, motion, limits, rolls, timings, log, options
    )


def _solution(character, problem, target, k, log_g, yaw, motion, limits, rolls, timings, log, options):
    landing = landing_of(motion, problem.scene.ball.radius_m)
    error = float(np.linalg.norm(landing - target))
    recorded = problem.scene.recorded_C
    corr = np.array([_pearson(recorded[i], motion.coefficients[i]) for i in range(recorded.shape[0])])
    q = motion.muscle_q
    excess = np.maximum(np.maximum(q.max(axis=1) - limits[:, 1], limits[:, 0] - q.min(axis=1)), 0.0)
    reached = error <= options.tolerance_m
    message = ""
    if not reached:
        dist_t = float(np.hypot(*(target[:2] - problem.scene.pivot[:2])))
        dist_l = float(np.hypot(*(landing[:2] - problem.scene.pivot[:2])))
        message = (
            f"the target ({_fmt(target)} m, {dist_t:.2f} m from the thrower) is out of reach: the closest throw "
            f"found lands at {_fmt(landing)} m ({dist_l:.2f} m from the thrower), {error:.2f} m from the target"
        )
        if abs(yaw) >= np.deg2rad(options.max_turn_deg) - 1e-6:
            message += f"; the thrower was turned the most allowed ({options.max_turn_deg:g} degrees, [throw] max_turn_deg)"
    return ThrowSolution(
        target=target,
        landing_point=landing,
        landing_error_m=error,
        reached=reached,
        message=message,
        nearest_index=k,
        nearest_label=character.throws[k].label,
        gains=np.exp(log_g),
        yaw_rad=float(yaw),
        motion=motion,
        recorded_coefficients=recorded,
        correlation=corr,
        max_activation=float((character.W @ motion.coefficients).max()),
        angle_excess_rad=excess,
        recorded_range_rad=limits,
        n_rollouts=int(rolls),
        timings_s=timings,
        log=log,
    )


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a - a.mean(), b - b.mean()
    den = float(np.sqrt((a @ a) * (b @ b)))
    return float(a @ b / den) if den > 0 else float("nan")


def _fmt(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in p) + ")"


def throwing_direction(character: ThrowCharacter) -> np.ndarray:
    """Unit horizontal vector (x, y, 0) of the recorded throws: the median azimuth of their
    landings with the recorded C(t), released at the recorded release."""
    angles = []
    for k in range(len(character.throws)):
        scene = character.scene(k)
        cand = scene.release_candidates()
        step = int(cand[len(cand) // 2])
        qpos, qvel = scene.roll(scene.recorded_C[None], step + 1)
        pos, vel = scene.ball_states(qpos[0, step], qvel[0, step])
        f = flight(pos, vel, scene.dt, scene.ball, scene.ball.radius_m)
        angles.append(azimuth(f.landing[0] - scene.pivot))
    a = float(np.median(angles))
    return np.array([np.cos(a), np.sin(a), 0.0])


def distance_target(character: ThrowCharacter, distance_m: float, height_m: float = 0.0) -> np.ndarray:
    """The point ``distance_m`` from where the thrower stands, along :func:`throwing_direction`,
    ``height_m`` above the floor (metres, scene axes)."""
    return character.pivot(0) + distance_m * throwing_direction(character) + np.array([0.0, 0.0, height_m])
