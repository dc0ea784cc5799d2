"""The search: a new C(t) in synergy space that throws the ball onto a target.

The new coefficients are the nearest recorded throw's, each synergy scaled
by a gain and reshaped by a smooth modulation at a few knots, regularised
towards 1 (:mod:`.shape`): ``C_i(t) = C_near,i(t) exp(l_i + sum_k a_ik B_k(t))``,
so the timing of every synergy (the recorded person's style) is kept and its
shape stays close (a correlation of at least ``min_correlation`` with the
recorded one); the body outside the muscle-driven arm replays that throw,
turned about the vertical to face the target (:mod:`.aim`). The unknowns are
the gains, the knots and the release step, within 60 ms of the recorded
release (or of the hand's peak speed when the recording has no release event).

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
   allowed 10), release moved from the recorded one, gains and knots away
   from 1 (:class:`.problem.ThrowProblem`).
3. **Refine**: with the release step fixed and the ball released there, the
   miss is zeroed by batched bisection along its (wide central difference)
   gradient over gains and knots, scaled by their prior variances (the
   steepest direction of the regularised objective), penalised parameters
   excluded. For a target in the air the root is the ball's height at the
   target's distance, on its way down.
4. **Aim**: the body is turned so that the throw's azimuth meets the target's,
   at most ``max_turn_deg``; steps 3-4 repeat on the turned body (turning
   keeps the distance to a tenth of a millimetre).
5. **Shape search**: when no start reaches the target, the closest goes on
   with :func:`.shape.shape_search` (gains, knots and release together),
   then steps 3-4.

A target out of reach gets the closest throw found and a message that says
by how much it missed; :attr:`ThrowSolution.reached` is False.

Public API: :class:`ThrowOptions`, :class:`ThrowSolution`,
:func:`throw_at(character, target, options, progress, cancel) -> ThrowSolution`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from ..logs import get_logger
from ..progress import CancelToken, ProgressCallback, no_progress
from .aim import azimuth, wrap_angle
from .ball import flight
from .character import ThrowCharacter, recorded_distance_m
from .problem import ThrowProblem as _Problem
from .replay import landing_of
from .scene import ThrowMotion
from .shape import GAIN_SCALE, correlations, shape_search

log = get_logger(__name__)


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
        freeze_gains: keep every gain at 1 and the modulation flat (the recorded C(t); a control).
        starts: recorded throws the search may start from in turn when one cannot reach.
        knots: knots of each synergy's smooth modulation (0: gains only; :mod:`.shape`).
        knot_span_s: the knots span this long before and after the recorded release, s.
        knot_scale: a log-modulation this large costs as much as a 5 cm miss.
        min_correlation: the least correlation of each synergy's C(t) with the recorded one.
        shape_iterations: batches of the shape search when the miss cannot be zeroed within the limits.
        shape_population: candidates per batch of the shape search.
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
    knots: int = 4
    knot_span_s: tuple[float, float] = (0.6, 0.3)
    knot_scale: float = 0.25
    min_correlation: float = 0.85
    shape_iterations: int = 12
    shape_population: int = 16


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
    modulation: np.ndarray
    knot_times_s: np.ndarray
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


def _grid(options: ThrowOptions, n: int) -> np.ndarray:
    if options.freeze_gains:
        return np.zeros((1, n))
    axis = np.log(np.geomspace(*options.gain_range, options.grid))
    mesh = np.meshgrid(*([axis] * n), indexing="ij")
    return np.column_stack([m.ravel() for m in mesh])


def _line(problem: _Problem, p: np.ndarray, d: np.ndarray, a: np.ndarray, r: int):
    """Signed misses, validity (no penalty, on its way down), landing misses and whether
    allowed (no penalty) at ``p + a d`` for the steps ``a`` (one batch)."""
    ev = problem.evaluate(p[None] + a[:, None] * d[None], r)
    allowed = ev["penalty"] == 0
    return ev["signed"][:, r], allowed & ev["descending"][:, r], ev["miss"][:, r], allowed


def _refine(
    problem: _Problem, p: np.ndarray, r: int, options: ThrowOptions, cancel, trace: list
) -> tuple[np.ndarray, bool]:
    """Zero the miss along one direction of the parameters, the ball released at candidate ``r``.

    The direction is the steepest for the regularised objective: the miss's
    gradient scaled by each parameter's prior variance (gains and knots,
    :class:`.shape.Shape`). The landing is not smooth at the millimetre scale
    (a joint touching its limit for one step more or less shifts it), so the
    slope comes from wide central differences and the root from batched
    bisection, which only needs the sign of the miss: 7 evaluations per batch,
    each batch shrinking the bracket 6 times. Returns the parameters and
    whether a root was bracketed.
    """
    if options.freeze_gains or options.iterations == 0:
        return p, False
    n = p.size
    sigma = problem.shape.scales
    h = 0.04 * sigma
    probes = np.concatenate([p[None] + np.diag(h), p[None] - np.diag(h)])
    ev = problem.evaluate(probes, r)
    grad = (ev["signed"][:n, r] - ev["signed"][n:, r]) / (2 * h)
    if not np.all(np.isfinite(grad)) or np.linalg.norm(grad) < 1e-9:
        return p, False
    d = -(sigma**2) * grad
    d /= GAIN_SCALE * np.linalg.norm(d / sigma)
    a = np.linspace(-0.4, 0.4, 13)
    f, ok, miss, allowed = _line(problem, p, d, a, r)
    lo, hi = _bracket(a, f, ok)
    if lo is None:
        # no sign change among the allowed parameters: the closest allowed landing
        best, zero = int(np.argmin(np.where(allowed, miss, np.inf))), a.size // 2
        if not allowed[best] or (allowed[zero] and miss[zero] <= miss[best]):
            best = zero
        trace.append({"line": "no root", **_entry(problem, p + a[best] * d, miss[best])})
        return p + a[best] * d, False
    j = int(np.argmin(np.where(ok, np.abs(f), np.inf)))
    best_a, best_f = a[j], abs(f[j])
    for it in range(max(1, options.iterations // 3)):
        if cancel is not None:
            cancel.check()
        inner = np.linspace(lo, hi, 7)
        fi, oki, mi, _ = _line(problem, p, d, inner, r)
        nlo, nhi = _bracket(inner, fi, oki)
        k = int(np.argmin(np.where(oki, np.abs(fi), np.inf)))
        trace.append({"iteration": it + 1, **_entry(problem, p + inner[k] * d, mi[k])})
        if oki[k] and abs(fi[k]) < best_f:
            best_a, best_f = inner[k], abs(fi[k])
        if nlo is None or best_f < 1e-3:
            break
        lo, hi = nlo, nhi
    return p + best_a * d, True


def _entry(problem: _Problem, p: np.ndarray, miss: float) -> dict:
    """A search-log entry: gains, modulation at the knots and the miss."""
    log_g, a = problem.shape.split(p)
    return {
        "gains": np.exp(log_g[0]).tolist(),
        "modulation": np.exp(a[0]).tolist(),
        "miss_m": float(abs(miss)),
    }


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

    def cost(k: int) -> float:
        problem = _Problem(character.scene(k), target, options, limits)
        zero = problem.shape.from_gains(np.zeros(character.W.shape[1]))
        return float(problem.total(problem.evaluate(zero), zero).min())

    if all(d is not None for d in labelled):
        for g in sorted(set(labelled), key=lambda d: (abs(d - dist), d))[:3]:
            group = [k for k, d in enumerate(labelled) if d == g]
            costs = {k: cost(k) for k in group}
            _log_candidates(character, costs, f"the {g:g} m throws")
            yield min(group, key=costs.get), len(group)
    else:
        costs = {k: cost(k) for k in range(len(labelled))}
        _log_candidates(character, costs, "all throws (their names give no distance)")
        for j, k in enumerate(sorted(costs, key=costs.get)[:3]):
            yield k, len(costs) if j == 0 else 0


def _log_candidates(character: ThrowCharacter, costs: dict[int, float], group: str) -> None:
    """The recorded throws a start is chosen from, with the cost of their recorded C(t)."""
    if log.isEnabledFor(logging.INFO):
        text = ", ".join(
            f"{character.throws[k].label} {v:.4g}" for k, v in sorted(costs.items(), key=lambda i: i[1])
        )
        log.info("start candidates among %s (cost with the recorded C(t)): %s", group, text)


def _search_from(character, k, target, options, limits, progress, cancel, start=None):
    """Grid, refinement and aiming from recorded throw ``k``: (problem, parameters, motion, rollouts, log,
    timings). ``start``: a found throw's (parameters, release candidate, yaw, log) to go on from with the
    shape search (:func:`_aim_miss`) instead of the grid."""
    n = character.W.shape[1]
    yaw, p, r, trace, rolls, timings, rooted = 0.0, None, 0, [], 0, {}, False
    if start is not None:
        p, r, yaw, trace = start[0], start[1], start[2], list(start[3])
    max_turn = np.deg2rad(options.max_turn_deg)
    for round_ in range(max(1, options.aim_rounds)):
        t = time.perf_counter()
        problem = _Problem(character.scene(k, yaw), target, options, limits)
        progress(round_ / max(1, options.aim_rounds), f"aiming, round {round_ + 1}")
        if round_ == 0 and start is None:
            grid = problem.shape.from_gains(_grid(options, n))
            ev = problem.evaluate(grid)
            cost = problem.total(ev, grid)
            i, r = np.unravel_index(int(np.argmin(cost)), cost.shape)
            p = grid[i]
            trace.append({"grid": int(grid.shape[0]), **_entry(problem, p, ev["miss"][i, r])})
        # after turning, the miss is zeroed again only where a root was found (else it cannot be)
        if round_ == 0 or (rooted and abs(float(problem.evaluate(p[None], int(r))["signed"][0, r])) > 1e-3):
            reshape = round_ == 0 and start is not None
            p, r, rooted = _aim_miss(problem, p, int(r), options, cancel, trace, reshape=reshape)
        rolls += problem.n_rollouts
        timings[f"round_{round_ + 1}"] = time.perf_counter() - t
        C = problem.coefficients(p[None])[0]
        motion = problem.scene.simulate(C, int(problem.candidates[r]), problem.plane_z)
        pivot = problem.scene.pivot
        turn = wrap_angle(azimuth(target - pivot) - azimuth(motion.ball_centre_at_landing - pivot))
        new_yaw = float(np.clip(yaw + turn, -max_turn, max_turn))
        landing = landing_of(motion, problem.scene.ball.radius_m)
        log.info("throw '%s', aiming round %d: yaw %.2f degrees, lands %.3f m from the target, release at %.3f s",
                 character.throws[k].label, round_ + 1, np.rad2deg(yaw), np.linalg.norm(landing - target),
                 motion.release_time_s)  # fmt: skip
        if np.linalg.norm(landing - target) < 1e-3 or abs(new_yaw - yaw) < 1e-7:
            break
        yaw = new_yaw
    return problem, p, motion, rolls, trace, timings


def _aim_miss(problem: _Problem, p: np.ndarray, r: int, options: ThrowOptions, cancel, trace, reshape=True):
    """Zero the miss from ``p`` released at candidate ``r``: bisection along the gradient or, where
    the limits stopped it, the shape search over gains, knots and release (:func:`.shape.shape_search`),
    then bisection from there (``reshape``: once, on the best throw found without it; turning
    the body keeps the distance). Returns the parameters, the release candidate and whether a root was
    found."""
    if not (reshape and problem.shape.n_knots and options.shape_iterations):
        p, rooted = _refine(problem, p, r, options, cancel, trace)
        return p, r, rooted
    # reshaping goes on from a throw whose miss the bisection could not zero: straight to the search
    q, r2 = shape_search(problem, p, options, trace, cancel)
    q, rooted = _refine(problem, q, r2, options, cancel, trace)
    old, new = problem.evaluate(p[None], r), problem.evaluate(q[None], r2)
    # keep the shape search's throw only where it comes closer within the limits
    if new["penalty"][0] == 0 and new["miss"][0, r2] < old["miss"][0, r]:
        return q, r2, rooted
    return p, r, False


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
    most three in all), and keeps the closest landing. When none reaches
    it, the closest goes on with the shape search (gains, knots and release
    together, :func:`.shape.shape_search`).
    """
    from ..progress import subrange

    options = options or ThrowOptions()
    target = np.asarray(target, float).reshape(3)
    t0 = time.perf_counter()
    limits = character.recorded_range()
    progress(0.0, "nearest recorded throw")
    log.info("throw search: target %s m, %d recorded throws, tolerance %.3f m, at most %d start(s)",
             _fmt(target), len(character.throws), options.tolerance_m, options.starts)  # fmt: skip
    timings: dict[str, float] = {}
    best, rolls = None, 0
    for j, (k, used) in enumerate(_starts(character, target, options, limits)):
        rolls += used
        if j == 0:
            timings["nearest"] = time.perf_counter() - t0
        if cancel is not None:
            cancel.check()
        found = _search_from(
            character, k, target, options, limits, subrange(progress, 0.1 + 0.2 * j, 0.3 + 0.2 * j), cancel
        )
        rolls += found[3]
        timings.update({f"{character.throws[k].label}:{key}": v for key, v in found[5].items()})
        error = float(np.linalg.norm(landing_of(found[2], character.ball.radius_m) - target))
        if best is None or error < best[0]:
            best = (error, k, found)
        if error <= options.tolerance_m or j + 1 >= options.starts:
            break
    if best[0] > options.tolerance_m and best[2][0].shape.n_knots and options.shape_iterations:
        error, k, (problem, p, motion, _, trace, _) = best
        log.info("no start reached the target (closest %.3f m): the shape search goes on from throw '%s'",
                 error, character.throws[k].label)  # fmt: skip
        start = (p, int(np.searchsorted(problem.candidates, motion.release_step)), problem.scene.yaw, trace)
        found = _search_from(
            character, k, target, options, limits, subrange(progress, 0.7, 1.0), cancel, start=start
        )
        rolls += found[3]
        timings.update({f"{character.throws[k].label}:shape:{key}": v for key, v in found[5].items()})
        new_error = float(np.linalg.norm(landing_of(found[2], character.ball.radius_m) - target))
        if new_error < error:
            best = (new_error, k, found)
    timings["total"] = time.perf_counter() - t0
    progress(1.0, "done")
    _, k, (problem, p, motion, _, trace, _) = best
    return _solution(
        character, problem, target, k, p, problem.scene.yaw, motion, limits, rolls, timings, trace, options
    )


def _solution(character, problem, target, k, p, yaw, motion, limits, rolls, timings, trace, options):
    landing = landing_of(motion, problem.scene.ball.radius_m)
    error = float(np.linalg.norm(landing - target))
    log.info("throw found from '%s': lands %.3f m from the target (%s), yaw %.2f degrees, release at %.3f s "
             "at %.2f m/s; %d rollouts in %.1f s", character.throws[k].label, error,
             "reached" if error <= options.tolerance_m else "out of reach", np.rad2deg(yaw),
             motion.release_time_s, np.linalg.norm(motion.release_vel), rolls, timings.get("total", 0.0))  # fmt: skip
    recorded = problem.scene.recorded_C
    corr = correlations(recorded, np.asarray(motion.coefficients)[None])[0]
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
        gains=np.exp(problem.shape.split(p)[0][0]),
        modulation=np.exp(problem.shape.split(p)[1][0]),
        knot_times_s=problem.shape.knot_times_s.copy(),
        yaw_rad=float(yaw),
        motion=motion,
        recorded_coefficients=recorded,
        correlation=corr,
        max_activation=float((character.W @ motion.coefficients).max()),
        angle_excess_rad=excess,
        recorded_range_rad=limits,
        n_rollouts=int(rolls),
        timings_s=timings,
        log=trace,
    )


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
