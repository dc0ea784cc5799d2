"""Stage 2, the paper's muscle-parameter optimisation (eq. 7), on one or more throws.

The paper's parameters F_o, l_mr, r per muscle and qr per DoF are searched
as the combinations a fit can tell apart, plus what a real limb has and the
paper's character lacked (docs/character.md lists every bound):

* per muscle: the peak isometric torque ``|r| F_o`` (F_o and r trade almost
  exactly in eq. 5), the moment arm ``|r|`` (its fibre excursion per radian,
  eq. 12, sign fixed by the muscle's action) and its own *optimal angle*, the
  joint angle at which its fibres are at l_o (``qr + (l_mr - l_o) / r``: a
  per-muscle operating range; with one qr per DoF both units of a pair
  were forced to peak at the same angle);
* per DoF: passive joint damping, stiffness and the stiffness's rest angle
  (MuJoCo joint ``damping``, ``stiffness``, ``springref``).

The solver is MuJoCo's bounded Levenberg-Marquardt
(:func:`.solver.least_squares`) on the tracking residuals of all calibration
throws, its finite differences in one batched rollout per Jacobian, on a 2 ms
step (``search_timestep_s``; the result is evaluated at the simulator's own
step). ``starts > 1`` runs it from the best points of an unscrambled Sobol
design as well (the same for every seed) and keeps the best (:mod:`.starts`: the
starts and the restarts).

``mode="per_dof"`` is the paper's procedure: each DoF alone with only its
muscles (the others driven by the recording) and no passive joint terms.

Public API:

* :class:`ParameterSpace` (``decode``, ``encode``, ``lower``, ``upper``, ``scale``)
* :func:`optimise_parameters(sim_or_trials, W, C, rate_hz, ...) -> StageResult`
* :func:`identifiable(muscles)`
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import replace

import numpy as np

from ..character.muscles import MuscleSet
from ..character.simulate import Simulator
from ..errors import InputError, SolverError, SynergyWarning
from ..logs import get_logger
from ..progress import CancelToken, ProgressCallback, no_progress
from .objectives import Trial, check_inputs, costs, r2_of
from .results import StageResult, log_result, simulated_stage
from .starts import fit_parameters
from .status import Outcome, Status

# Search bounds beyond the paper's (F_o > 0, moment-arm sign, |qr| <= 180 deg).
MIN_TORQUE_RATIO = 0.02  # peak torque |r| F_o, times the literature value (upper: max_torque_ratio)
MOMENT_ARM_RATIO = (0.4, 2.5)  # |r| times the literature value
OPTIMAL_ANGLE_MARGIN = 0.5  # rad beyond the DoF's range
MAX_DAMPING = 5.0  # N m s/rad
MAX_STIFFNESS = 20.0  # N m/rad
STIFFNESS_UNIT = 10.0  # the stiffness variable is in units of 10 N m/rad (x_scale near 1)
TAU_RANGE_S = (0.005, 0.150)  # activation and deactivation time constants (log-scaled variables)
log = get_logger(__name__)


class ParameterSpace:
    """Box-bounded variables <-> a :class:`MuscleSet` (see the module docstring).

    Layout: log torque ratio, log moment-arm ratio and optimal angle (rad) per
    muscle, then damping (N m s/rad), stiffness / 10 (N m/rad) and spring
    angle (rad) per DoF (only with ``passive``), then the log activation and
    deactivation time constants (s) shared by the muscles (only with ``activation``).
    """

    def __init__(self, muscles: MuscleSet, ranges: dict[str, tuple[float, float]], *,
                 max_torque_ratio: float = 4.0, passive: bool = True, activation: bool = False) -> None:  # fmt: skip
        self.muscles, self.dofs, self.passive, self.activation = (
            muscles,
            list(muscles.dofs),
            passive,
            activation,
        )
        self.r0 = muscles.array("moment_arm")
        if np.any(self.r0 == 0):
            raise InputError("every muscle needs a non-zero initial moment arm (its sign says its action)")
        self.t0 = np.abs(self.r0) * muscles.array("max_isometric_force")
        self.lo_fibre = muscles.array("optimal_fiber_length")
        self.nm, self.nd = len(muscles.muscles), len(self.dofs)
        self.n = 3 * self.nm + (3 * self.nd if passive else 0) + (2 if activation else 0)
        dof_range = np.array([ranges[m.dof] for m in muscles.muscles])
        j_range = np.array([ranges[d] for d in self.dofs])
        ratio = max(max_torque_ratio, 2 * MIN_TORQUE_RATIO)
        lower = [np.full(self.nm, np.log(MIN_TORQUE_RATIO)), np.full(self.nm, np.log(MOMENT_ARM_RATIO[0])),
                 dof_range[:, 0] - OPTIMAL_ANGLE_MARGIN]  # fmt: skip
        upper = [np.full(self.nm, np.log(ratio)), np.full(self.nm, np.log(MOMENT_ARM_RATIO[1])),
                 dof_range[:, 1] + OPTIMAL_ANGLE_MARGIN]  # fmt: skip
        scale = [np.full(self.nm, 0.5), np.full(self.nm, 0.3), np.full(self.nm, 0.3)]
        if passive:
            lower += [np.zeros(self.nd), np.zeros(self.nd), j_range[:, 0]]
            upper += [np.full(self.nd, MAX_DAMPING), np.full(self.nd, MAX_STIFFNESS / STIFFNESS_UNIT),
                      j_range[:, 1]]  # fmt: skip
            scale += [np.full(self.nd, 0.3), np.full(self.nd, 0.3), np.full(self.nd, 0.3)]
        if activation:
            lower.append(np.log(np.full(2, TAU_RANGE_S[0])))
            upper.append(np.log(np.full(2, TAU_RANGE_S[1])))
            scale.append(np.full(2, 0.5))
        self.lower, self.upper, self.scale = (
            np.concatenate(lower),
            np.concatenate(upper),
            np.concatenate(scale),
        )

    def decode(self, x: np.ndarray) -> MuscleSet:
        """The muscle set of variables ``x`` (n,)."""
        x = np.clip(np.asarray(x, dtype=float), self.lower, self.upper)
        nm = self.nm
        r = self.r0 * np.exp(x[nm : 2 * nm])
        torque = self.t0 * np.exp(x[:nm])
        out = self.muscles.with_parameters(torque / np.abs(r), self.lo_fibre, r, x[2 * nm : 3 * nm])
        if self.passive:
            p = x[3 * nm : 3 * nm + 3 * self.nd].reshape(3, self.nd)
            out = out.with_passive(p[0], p[1] * STIFFNESS_UNIT, p[2])
        if self.activation:
            out = replace(out, tau_act=float(np.exp(x[-2])), tau_deact=float(np.exp(x[-1])))
        return out

    def encode(self, muscles: MuscleSet) -> np.ndarray:
        """Variables of ``muscles`` (same units as :meth:`decode`), clipped into the box."""
        r = muscles.array("moment_arm")
        torque = np.abs(r) * muscles.array("max_isometric_force")
        optimal = muscles.array("rest_angle") + (muscles.array("rest_length") - self.lo_fibre) / r
        parts = [np.log(torque / self.t0), np.log(r / self.r0), optimal]
        if self.passive:
            joints = [muscles.joint(d) for d in self.dofs]
            parts += [[j.damping for j in joints], [j.stiffness / STIFFNESS_UNIT for j in joints],
                      [j.spring_angle for j in joints]]  # fmt: skip
        if self.activation:
            parts.append(np.log([muscles.tau_act, muscles.tau_deact]))
        return np.clip(np.concatenate([np.asarray(p, dtype=float) for p in parts]), self.lower, self.upper)

    def design(self, n_points: int) -> np.ndarray:
        """``n_points`` of an unscrambled Sobol sequence in the box ``(n_points, n)``."""
        from scipy.stats import qmc

        m = int(np.ceil(np.log2(n_points + 1)))
        unit = qmc.Sobol(self.n, scramble=False).random_base2(m)[1 : n_points + 1]
        return self.lower + unit * (self.upper - self.lower)


def identifiable(muscles: MuscleSet) -> dict[str, dict[str, float]]:
    """Per muscle: peak isometric torque ``|r| F_o`` (N m) and optimal angle
    ``qr + (l_mr - l_o) / r`` (rad): what a fit can recover (eq. 12 holds l_mr
    and qr only through ``l_mr + r qr``)."""
    return {
        m.name: {
            "peak_torque": abs(m.moment_arm) * m.max_isometric_force,
            "optimal_angle": m.rest_angle + (m.rest_length - m.optimal_fiber_length) / m.moment_arm,
        }
        for m in muscles.muscles
    }


def _coarse_trials(trials: list[Trial], timestep_s: float | None) -> list[Trial]:
    """The same throws on a coarser step for the search (unchanged when not coarser)."""
    if timestep_s is None or timestep_s <= trials[0].sim.timestep * (1 + 1e-9):
        return trials
    return [replace(t, sim=t.sim.with_muscles(t.sim.muscles, timestep=float(timestep_s))) for t in trials]


def _sub_trials(trials: list[Trial], muscles: MuscleSet, rows: list[int]) -> list[Trial]:
    """The throws with only the muscles ``rows`` (the paper's per-DoF procedure)."""
    sub = replace(muscles, muscles=tuple(muscles.muscles[i] for i in rows), passive=())
    return [replace(t, sim=t.sim.with_muscles(sub)) for t in trials]


def _fine_cost(trials: list[Trial], w, cs, muscles: MuscleSet) -> tuple[float, str]:
    """Mean cost over the throws at their own step, and the first failure ('' if none)."""
    total = 0.0
    for trial, c in zip(trials, cs):
        res = trial.sim.run_batch((w @ c)[None], muscle_sets=[muscles], rate_hz=trial.rate_hz)
        if not res.stable[0]:
            return np.inf, f"throw '{trial.label}': {res.failure[0]}"
        total += float(costs(res.q, trial.target)[0])
    return total / len(trials), ""


def _ranges(sim: Simulator) -> dict[str, tuple[float, float]]:
    return {d: tuple(sim.skeleton.dof(d).range_rad) for d in sim.muscle_dofs}


def _per_dof(
    trials, w, cs, initial: MuscleSet, options: dict, ratio: float, progress
) -> tuple[MuscleSet, Outcome]:
    """The paper's eq. 7 one DoF at a time; returns the combined muscles and a summary outcome."""
    out, n_eval, worst, messages = list(initial.muscles), 0, Status.CONVERGED, []
    dofs = initial.dofs
    for k, dof in enumerate(dofs):
        rows = initial.on(dof)
        sub_trials = _sub_trials(trials, initial, rows)
        space = ParameterSpace(
            sub_trials[0].sim.muscles, _ranges(trials[0].sim), max_torque_ratio=ratio, passive=False
        )
        log.info("DoF %s (%d of %d): %d muscles, %d parameters", dof, k + 1, len(dofs), len(rows), space.n)
        fit = fit_parameters(
            sub_trials,
            w[rows],
            cs,
            space,
            progress=lambda f, k=k: progress((k + f) / len(dofs)),
            **{**options, "restarts": 0},  # the paper's procedure: one run per DoF
        )
        for j, i in enumerate(rows):
            out[i] = space.decode(fit.x).muscles[j]
        n_eval += fit.evaluations
        messages.append(f"{dof}: {fit.message}")
        if not fit.status.ok:
            worst = fit.status
    muscles = replace(initial, muscles=tuple(out))
    return muscles, Outcome(np.zeros(0), np.nan, worst, "; ".join(messages), n_eval)


def optimise_parameters(
    sim: Simulator,
    synergies: np.ndarray,
    coefficients: np.ndarray,
    rate_hz: float,
    *,
    calibration: list[Trial] | None = None,
    mode: str = "joint",
    max_evaluations: int = 1500,
    max_iterations: int = 40,
    starts: int = 1,
    design: int = 32,
    restarts: int = 2,
    passive: bool = True,
    activation: bool = True,
    ftol: float = 1e-3,
    search_timestep_s: float | None = 0.002,
    max_torque_ratio: float = 4.0,
    label: str = "replayed throw",
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> StageResult:
    """Stage 2, equation 7 (see the module docstring); ``sim`` is left unchanged.

    Args:
        sim: simulator of the replayed throw with the initial muscles.
        synergies, coefficients: W (n_muscles, N) and its recorded C (N, n_ctrl) at ``rate_hz``.
        calibration: the throws fitted (default: the replayed one), one
            parameter set for all; their simulators carry the same muscles.
        mode: ``"joint"`` (all muscle DoF at once) or ``"per_dof"`` (the paper's).
        max_evaluations: simulations allowed (a 2 ms one counts as one; per DoF in ``per_dof``).
        max_iterations: Levenberg-Marquardt iterations per start.
        starts: Levenberg-Marquardt runs: from the literature values and from
            the best ``starts - 1`` of ``design`` Sobol points.
        restarts: at most this many further runs (the full budget each, from the best
            points of the design) while the worst DoF's r^2 on the calibration throws
            stays below :data:`.starts.RESTART_BELOW_R2`.
        passive: calibrate the joints' damping, stiffness and spring angle too.
        activation: calibrate the activation and deactivation time constants too
            (only where ``sim`` has activation dynamics).
        ftol: converged when the cost fell by less than this fraction over 2 iterations.
        search_timestep_s: step of the search (None: ``sim``'s own).
        max_torque_ratio: upper bound of each muscle's peak torque, times its initial value.

    Returns a :class:`StageResult` simulated on the replayed throw, with its status.
    """
    if mode not in ("joint", "per_dof"):
        raise InputError(f"mode must be 'joint' or 'per_dof', not {mode!r}", field="solve.parameter_mode")
    w, c = check_inputs(sim, synergies, coefficients)
    t0 = time.perf_counter()
    stage = f"muscle parameters ({mode})"
    progress(0.0, stage)
    trials = calibration or [Trial(sim, c, rate_hz, label)]
    cs = [check_inputs(t.sim, w, t.coefficients)[1] for t in trials]
    initial = sim.muscles
    cost0, failure0 = _fine_cost(trials, w, cs, initial)
    coarse = _coarse_trials(trials, search_timestep_s)
    options = dict(starts=starts, design=design, restarts=restarts, max_evaluations=max_evaluations,
                   max_iterations=max_iterations, ftol=ftol, cancel=cancel)  # fmt: skip
    report = lambda f: progress(0.95 * f, stage)  # noqa: E731
    space = None  # per DoF: one space per DoF (_per_dof)
    if mode == "joint":
        space = ParameterSpace(initial, _ranges(sim), max_torque_ratio=max_torque_ratio, passive=passive,
                               activation=activation and sim.activation_dynamics)  # fmt: skip
    _log_start(stage, space, trials, cost0, coarse[0].sim.timestep, options)
    if space is not None:
        outcome = fit_parameters(coarse, w, cs, space, progress=report, **options)
        fitted = space.decode(outcome.x) if outcome.status is not Status.DIVERGED else initial
    else:
        fitted, outcome = _per_dof(coarse, w, cs, initial, options, max_torque_ratio, report)
    judged = _judge(stage, trials, w, cs, fitted, initial, cost0, outcome)
    replay = trials[0] if calibration is None else Trial(sim, c, rate_hz, label)
    result = _replayed_stage(stage, replay, w, c, t0, judged, n_evaluations=outcome.evaluations, log=outcome.log,
                             initial_muscles=initial, method=mode, cost_before=cost0,
                             r2_before=_r2_start(sim, w, c, rate_hz, initial, failure0))  # fmt: skip
    _log_end(stage, result, activation=space is not None and space.activation)
    progress(1.0, stage)
    return result


def _log_end(stage: str, result: StageResult, activation: bool) -> None:
    log_result(2, stage, result)
    if activation:
        log.info("stage 2, %s: calibrated tau_act %.1f ms, tau_deact %.1f ms (start %.1f ms, %.1f ms)", stage,
                 1e3 * result.muscles.tau_act, 1e3 * result.muscles.tau_deact,
                 1e3 * result.initial_muscles.tau_act, 1e3 * result.initial_muscles.tau_deact)  # fmt: skip


def _log_start(stage: str, space: ParameterSpace | None, trials: list[Trial], cost0: float, step_s, options):
    if log.isEnabledFor(logging.INFO):
        log.info("stage 2, %s: %s parameters on %d calibration throw(s) (%s), start cost %.4g; budget %d simulations, "
                 "%d iterations per run, %d start(s), up to %d restart(s), search step %g s", stage,
                 "per-DoF" if space is None else space.n, len(trials), ", ".join(t.label for t in trials), cost0,
                 options["max_evaluations"], options["max_iterations"], options["starts"], options["restarts"],
                 step_s)  # fmt: skip


def _replayed_stage(stage: str, replay: Trial, w, c, t0: float, judged: tuple, **fields) -> StageResult:
    """The stage simulated on the replayed throw with the ``judged`` fit (:func:`_judge`).

    Where the replayed throw blows up with the fit, the last good parameters
    (the start, ``fields["initial_muscles"]``) are kept and the status is
    DIVERGED. ``replay.sim`` is left with the start's muscles either way.
    """
    fitted, cost, status, message, notes = judged
    sim, initial = replay.sim, fields["initial_muscles"]
    try:
        sim.set_muscles(fitted)
        return simulated_stage("parameters", replay, w, c, t0, status=status, message=message, notes=notes,
                               cost=cost, muscles=fitted, **fields)  # fmt: skip
    except SolverError as exc:
        message = f"diverged on throw '{replay.label}' with the fitted parameters ({exc}); the start is kept"
        warnings.warn(f"{stage}: {message}", SynergyWarning, stacklevel=3)
        sim.set_muscles(initial)
        return simulated_stage("parameters", replay, w, c, t0, status=Status.DIVERGED, message=message,
                               notes=notes, cost=fields["cost_before"], muscles=initial, **fields)  # fmt: skip
    finally:
        sim.set_muscles(initial)


def _judge(stage: str, trials, w, cs, fitted: MuscleSet, initial: MuscleSet, cost0: float, outcome: Outcome):
    """The fit at the simulators' own step: kept only if better than the start; status and notes."""
    cost, failure = _fine_cost(trials, w, cs, fitted)
    status, message, notes = outcome.status, outcome.message, []
    if failure:
        status, message = (
            Status.DIVERGED,
            f"the fitted parameters blew up at the simulator's step ({failure})",
        )
    if not cost < cost0:
        notes.append(
            f"found nothing better than its start (cost {cost:.4g} vs {cost0:.4g}); the start is kept"
        )
        warnings.warn(f"{stage} {notes[-1]}", SynergyWarning, stacklevel=3)
        fitted, cost = initial, cost0
    if not status.ok:
        warnings.warn(f"{stage}: {message}", SynergyWarning, stacklevel=3)
    return fitted, cost, status, message, notes


def _r2_start(sim: Simulator, w, c, rate_hz, initial: MuscleSet, failure: str) -> dict[str, float]:
    res = sim.run_batch((w @ c)[None], muscle_sets=[initial], rate_hz=rate_hz)
    trial = Trial(sim, c, rate_hz)
    return r2_of(trial, res.q[0] if res.stable[0] else None)
