"""The whole solve: EMG and motion in, synergies and an adapted character out.

:func:`run_pipeline` is the one entry point of the command line (``solve``,
``demo``) and of the Blender operators. It follows the paper's Figure 4:

1. read the EMG (the channels mapped to model muscles, in model order);
2. process it (Appendix A) and cut the trials of ``[trials]``;
3. extract the synergies W and coefficients C (NMF; N given or suggested
   from the VAF curve), and take the replayed trial's C(t);
4. read the motion (model DoF, radians) of the replayed window;
5. stage ``raw``: simulate with the literature muscle parameters (Fig. 7);
6. stage ``parameters``: muscle-parameter optimisation (eq. 7, Fig. 8) on
   the ``[trials] calibrate`` throws (default: the replayed one);
7. stage ``coefficients``: C(t) optimisation and the activation filter
   (eq. 8 and Appendix C, Figs 9 and 10) on the replayed throw;
8. validation: every ``[trials] validate`` throw (default: all the others)
   with the calibrated parameters, with its recorded C(t) and with its C(t)
   re-optimised (``r2_validation``);
9. metrics: r^2 per DoF after each stage (Tables 1 and 2) and the
   cross-correlation of recorded and optimised C(t) (Figs 11 and 12).

Progress goes to ``progress(fraction, stage_name)``; ``cancel.check()`` is
called between steps (the stages check it inside too). The same config and
seed give the same result. Writing the files is :func:`synergy_addon.report.write_results`.

Public API:

* :func:`run_pipeline(config, progress=no_progress, cancel=None) -> PipelineResult`
* :func:`read_pipeline_emg(config) -> Recording`, :func:`read_pipeline_motion(config, skeleton) -> JointTrajectory`
* :class:`PipelineResult`, :class:`StageResult` (the stages' own, :mod:`.adaptation.results`)
* :func:`stage_options(solver_config)`: the stage functions' keyword arguments from ``[solve]``
* ``PAPER_R2``: the paper's Tables 1 and 2.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .adaptation.results import StageResult
from .config import SolveConfig, SolverConfig, calibration_windows, check_model_names, processing_settings
from .errors import ConfigError, SolverError, SynergyWarning
from .progress import CancelToken, ProgressCallback, no_progress, subrange
from .recording import JointTrajectory, Recording

# The paper's Tables 1 (after parameter optimisation) and 2 (after C(t)
# optimisation and filtering); None where the paper prints "negative".
PAPER_R2: dict[str, dict[str, dict[str, float | None]]] = {
    "2-synergy": {
        "parameters": {"shoulder_flexion_r": 0.8939, "elbow_flexion_r": 0.8843, "wrist_flexion_r": 0.2732},
        "coefficients": {"shoulder_flexion_r": 0.8859, "elbow_flexion_r": 0.9489, "wrist_flexion_r": 0.6746},
    },
    "5-synergy": {
        "parameters": {"shoulder_flexion_r": 0.8971, "elbow_flexion_r": 0.8904, "wrist_flexion_r": None},
        "coefficients": {"shoulder_flexion_r": 0.9268, "elbow_flexion_r": 0.9420, "wrist_flexion_r": 0.8136},
    },
}

STAGE_TITLES = {
    "raw": "raw synergies, literature parameters",
    "parameters": "muscle-parameter optimisation",
    "coefficients": "C(t) optimisation and filter",
}


@dataclass
class PipelineResult:
    """Everything a solve computed (SI units, arrays channels/DoF first)."""

    config: SolveConfig
    muscles: list[str]
    channels: list[str]
    dofs: list[str]
    W: np.ndarray
    C_all: np.ndarray
    vaf: float
    vaf_per_muscle: np.ndarray
    vaf_curve: list[float]
    n_synergies: int
    n_suggested: int
    trial_labels: list[str]
    trial_boundaries: np.ndarray
    replay_window_s: tuple[float, float]
    envelope_rate_hz: float
    coefficients: np.ndarray
    target_time_s: np.ndarray
    target: np.ndarray
    initial_parameters: dict[str, dict[str, float]]
    parameters: dict[str, dict[str, float]]
    stages: dict[str, StageResult]
    timings_s: dict[str, float]
    mjcf: str = ""
    actuator_names: list[str] = field(default_factory=list)
    model_dofs: list[str] = field(default_factory=list)
    initial_qpos: np.ndarray | None = None
    initial_qvel: np.ndarray | None = None
    cross_correlation: dict[str, Any] = field(default_factory=dict)
    comparisons: dict[int, dict[str, Any]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    # stage -> DoF -> one r^2 per validation throw (recorded C(t) after stage 2,
    # re-optimised C(t) after stage 3), in the order of ``validation_labels``
    r2_validation: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    validation_labels: list[str] = field(default_factory=list)
    calibration_labels: list[str] = field(default_factory=list)
    # DoF -> {damping N m s/rad, stiffness N m/rad, spring_angle rad}: the passive joints
    joint_parameters: dict[str, dict[str, float]] = field(default_factory=dict)
    initial_joint_parameters: dict[str, dict[str, float]] = field(default_factory=dict)
    # activation dynamics between W C(t) and the muscles (eq. 6): time constants, s;
    # empty where the character has none ([solve] activation_dynamics = false)
    activation: dict[str, float] = field(default_factory=dict)
    initial_activation: dict[str, float] = field(default_factory=dict)
    # stage -> {status, message, evaluations, seconds, cost_before, cost, iterations}
    stage_status: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def r2(self) -> dict[str, dict[str, float]]:
        """stage -> DoF -> r^2."""
        return {name: dict(s.r2) for name, s in self.stages.items()}


# ------------------------------------------------------------------------------ inputs


def read_pipeline_emg(config: SolveConfig) -> Recording:
    """The raw EMG of the channels mapped in ``[emg.muscles]``, renamed to model muscles."""
    from .io import read_emg

    if config.emg.file is None:
        raise ConfigError("no EMG file: set [emg] file", path=config.source, field="emg.file")
    if not config.emg.muscles:
        raise ConfigError(
            'no muscles: map model muscles to EMG channels in [emg.muscles], e.g. deltoid_anterior = "Delt_ant"',
            path=config.source,
            field="emg.muscles",
        )
    muscles = list(config.emg.muscles)
    channels = [config.emg.muscles[m] for m in muscles]
    rate = config.emg.rate_hz or None
    rec = read_emg(config.emg.file, channels=channels, rate_hz=rate, format=config.emg.format)
    return replace(rec, channels=muscles, notes=list(rec.notes))


def read_pipeline_motion(config: SolveConfig, skeleton) -> JointTrajectory:
    """The recorded motion as model DoF (radians / metres), mapped by ``[motion.dofs]``.

    The one motion reader of :mod:`synergy_addon.mocap.reader` (the ``motion`` command's),
    then ``[motion.dofs]``, ``scale`` and ``offset_deg``.
    """
    from .mocap.reader import read_configured_motion

    return read_configured_motion(config.motion, skeleton, source=config.source)


# ------------------------------------------------------------------------------ checks


def _check_windows(config: SolveConfig, emg: Recording, motion: JointTrajectory) -> list[tuple[float, float]]:
    """The trial windows; every one that is simulated (replayed, calibrated, validated) must lie in the motion."""
    t0, t1 = emg.start_time_s, emg.start_time_s + emg.duration_s
    windows = list(config.trials.windows) or [(t0, t1)]
    for i, (a, b) in enumerate(windows):
        if a < t0 - 1e-9 or b > t1 + 1e-6:
            raise ConfigError(
                f"window {i} [{a:g}, {b:g}] s lies outside the EMG recording ({t0:g} to {t1:g} s)",
                path=config.source,
                field="trials.windows",
            )
    calibrate, validate = calibration_windows(config.trials)
    off = config.trials.motion_offset_s
    m0, m1 = motion.time_s[0], motion.time_s[-1]
    roles = {config.trials.replay: "replay"}
    for i in calibrate + validate:
        roles.setdefault(i, "calibrate" if i in calibrate else "validate")
    for i, role in roles.items():
        a, b = windows[i]
        if a + off < m0 - 1e-6 or b + off > m1 + 1.0 / motion.rate_hz + 1e-6:
            raise ConfigError(
                f"window {i} [{a:g}, {b:g}] s ({role}; motion time [{a + off:g}, {b + off:g}] s) lies outside the "
                f"motion ({m0:g} to {m1:g} s); change [trials] {role} or set motion_offset_s",
                path=config.source,
                field=f"trials.{role}",
            )
    return windows


# ------------------------------------------------------------------------------ the pipeline

# Fractions of the progress bar given to each step (they sum to 1).
_SHARES = {
    "read": 0.03,
    "extract": 0.1,
    "motion": 0.02,
    "raw": 0.02,
    "parameters": 0.35,
    "coefficients": 0.15,
    "validation": 0.3,
    "metrics": 0.03,
}


class _Steps:
    """Progress shares, cancellation and timings of the pipeline's steps."""

    def __init__(self, progress: ProgressCallback, cancel: CancelToken | None) -> None:
        self.progress, self.cancel, self.timings = progress, cancel, {}
        self.bounds, acc = {}, 0.0
        for k, v in _SHARES.items():
            self.bounds[k] = (acc, acc + v)
            acc += v

    def part(self, name: str, title: str | None = None) -> ProgressCallback:
        bar = subrange(self.progress, *self.bounds[name])
        return bar if title is None else _named(bar, title)

    def check(self) -> None:
        if self.cancel is not None:
            self.cancel.check()


@dataclass
class _Inputs:
    skeleton: Any
    muscles: Any
    emg: Recording
    motion: JointTrajectory
    windows: list[tuple[float, float]]


def _read_inputs(config: SolveConfig, steps: _Steps) -> _Inputs:
    """The character the config names, the EMG, the motion and the checked windows."""
    from .character.muscles import HOLZBAUR_2005, muscles_for
    from .character.skeleton import build_skeleton

    skeleton = build_skeleton(config.subject.height_m, config.subject.mass_kg)
    check_model_names(config, skeleton.dof_names, list(HOLZBAUR_2005))
    muscles = muscles_for(list(config.emg.muscles)).with_initial(config.muscles)
    steps.part("read")(0.0, "reading EMG")
    emg = read_pipeline_emg(config)
    steps.check()
    steps.part("read")(0.5, "reading motion")
    motion = read_pipeline_motion(config, skeleton)
    for d in muscles.dofs:
        if d not in motion.names:
            raise ConfigError(
                f"the motion has no column for the muscle-driven DoF '{d}'; map it in [motion.dofs]",
                path=config.source,
                field=f"motion.dofs.{d}",
            )
    return _Inputs(skeleton, muscles, emg, motion, _check_windows(config, emg, motion))


def _extraction(config: SolveConfig, inputs: _Inputs, steps: _Steps) -> dict:
    """Envelopes, trials and synergies (:func:`_extract`) at the motion's rate by default."""
    settings = processing_settings(config.processing)
    if settings.target_rate_hz is None:
        settings = replace(settings, target_rate_hz=inputs.motion.rate_hz)
    if config.synergies.n > len(config.emg.muscles):
        raise ConfigError(
            f"{config.synergies.n} synergies for {len(config.emg.muscles)} muscles",
            path=config.source,
            field="synergies.n",
        )
    ex = _extract(inputs.emg, settings, inputs.windows, config, steps.part("extract"), steps.cancel)
    if config.trials.names:
        ex["trials"] = replace(ex["trials"], labels=list(config.trials.names))
    return ex


class _Throws:
    """One simulator per window that is simulated, built on first use (recording time)."""

    def __init__(self, config: SolveConfig, inputs: _Inputs, trials, C_all: np.ndarray) -> None:
        from .character.simulate import Character

        self.config, self.inputs, self.trials, self.C_all = config, inputs, trials, C_all
        self.character = Character(inputs.skeleton, inputs.muscles)
        self.muscles = None  # stage 2's result once there is one
        self._cache: dict[tuple[int, int], Any] = {}

    def label(self, i: int) -> str:
        labels = self.trials.labels
        return labels[i] if i < len(labels) and labels[i] else f"window {i}"

    def trial(self, i: int, C_all: np.ndarray | None = None, W: np.ndarray | None = None):
        """The :class:`~.adaptation.objectives.Trial` of window ``i`` (C from ``C_all``, default the chosen N's)."""
        from .adaptation.objectives import Trial
        from .character.simulate import Simulator

        C = self.C_all if C_all is None else C_all
        key = (i, id(C))
        if key not in self._cache:
            a, b = self.inputs.windows[i]
            off, motion = self.config.trials.motion_offset_s, self.inputs.motion
            start, stop = max(a + off, motion.time_s[0]), min(b + off, motion.time_s[-1])
            # The motion is shifted so its time equals the EMG's; the simulator then
            # works in recording time and the coefficients line up sample for sample.
            shifted = replace(motion, start_time_s=motion.start_time_s - off)
            from .io.limits import check_simulation_budget  # refused up front, with the step count

            check_simulation_budget(stop - start, self.config.solve.timestep_s, path=self.config.source)
            sim = Simulator(self.character, shifted, timestep=self.config.solve.timestep_s,
                            start_s=start - off, stop_s=stop - off,
                            activation_dynamics=self.config.solve.activation_dynamics)  # fmt: skip
            n_ctrl = len(sim.control_time_s(self.trials.rate_hz))
            c = _fit_length(self.trials.coefficients_of_trial(C, i), n_ctrl)
            if self.muscles is not None and C_all is None:
                sim.set_muscles(self.muscles)
            self._cache[key] = Trial(sim, c, self.trials.rate_hz, self.label(i))
        return self._cache[key]

    def set_muscles(self, muscles) -> None:
        """Use stage 2's muscles on every simulator of the chosen N's throws, now and later."""
        self.muscles = muscles
        for (_, c_id), trial in self._cache.items():
            if c_id == id(self.C_all):
                trial.sim.set_muscles(muscles)


# Keyword of optimise_parameters / optimise_coefficients -> its field of ``[solve]`` (SolverConfig).
PARAMETER_OPTIONS = {
    "mode": "parameter_mode",
    "max_evaluations": "parameter_evaluations",
    "max_iterations": "parameter_iterations",
    "starts": "parameter_starts",
    "restarts": "parameter_restarts",
    "design": "parameter_design",
    "passive": "passive_joints",
    "ftol": "parameter_ftol",
    "search_timestep_s": "search_timestep_s",
    "max_torque_ratio": "max_torque_ratio",
}
COEFFICIENT_OPTIONS = {
    "method": "coefficient_method",
    "knot_spacing_s": "knot_spacing_s",
    "regularisation": "regularisation",
    "max_iterations": "coefficient_iterations",
    "ftol": "coefficient_ftol",
    "lookahead_s": "lookahead_s",
    "tau_act": "tau_act_s",
    "tau_ne": "tau_ne_s",
    "search_timestep_s": "search_timestep_s",
}


def stage_options(v: SolverConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """Keyword arguments of :func:`optimise_parameters` and :func:`optimise_coefficients` from ``[solve]``."""
    parameters = {key: getattr(v, field) for key, field in PARAMETER_OPTIONS.items()}
    coefficients = {key: getattr(v, field) for key, field in COEFFICIENT_OPTIONS.items()}
    return parameters, coefficients


def _raw_stage(config: SolveConfig, replay, W: np.ndarray, steps: _Steps, notes: list[str]):
    """Stage 1, or None when the literature parameters blow up and stage 2 follows (noted)."""
    from .adaptation.results import simulated_stage

    bar = steps.part("raw", "stage 1: " + STAGE_TITLES["raw"])
    bar(0.0, "")
    t = time.perf_counter()
    try:
        res = simulated_stage("raw", replay, W, replay.coefficients, t)
    except SolverError as exc:
        if "parameters" not in config.solve.stages:
            raise
        # The literature parameters may throw the arm out of reach; stage 2 starts from them anyway.
        msg = f"stage 1 (raw synergies) was stopped: {exc}"
        warnings.warn(msg, SynergyWarning, stacklevel=3)
        notes.append(msg)
        res = None
    bar(1.0, "")
    return res


def _parameter_stage(config: SolveConfig, throws: _Throws, replay, W: np.ndarray, steps: _Steps):
    """Stage 2 on the calibration throws; every later simulation uses its muscles."""
    from .adaptation.parameters import optimise_parameters

    calibrate, _ = calibration_windows(config.trials)
    options, _ = stage_options(config.solve)
    fitted = optimise_parameters(
        replay.sim, W, replay.coefficients, replay.rate_hz,
        calibration=[throws.trial(i) for i in calibrate], label=replay.label,
        progress=steps.part("parameters", "stage 2: " + STAGE_TITLES["parameters"]),
        cancel=steps.cancel, **options,
    )  # fmt: skip
    fitted.notes = _stage_notes(fitted) + fitted.notes
    throws.set_muscles(fitted.muscles)
    return fitted


def _coefficient_stage(config: SolveConfig, replay, W: np.ndarray, steps: _Steps):
    """Stage 3 on the replayed throw."""
    from .adaptation.coefficients import optimise_coefficients

    _, options = stage_options(config.solve)
    fitted = optimise_coefficients(
        replay.sim, W, replay.coefficients, replay.rate_hz, label=replay.label,
        progress=steps.part("coefficients", "stage 3: " + STAGE_TITLES["coefficients"]),
        cancel=steps.cancel, **options,
    )  # fmt: skip
    fitted.notes = _stage_notes(fitted) + fitted.notes
    return fitted


def _validate(
    config: SolveConfig, throws: _Throws, W: np.ndarray, stages: dict, steps: _Steps, notes: list[str]
):
    """r^2 per stage, DoF and validation throw (recorded C(t) after stage 2, re-optimised after stage 3)."""
    from .adaptation.coefficients import optimise_coefficients
    from .adaptation.objectives import r2_of

    _, validate = calibration_windows(config.trials)
    wanted = [s for s in config.trials.validate_stages if s in stages]
    out: dict[str, dict[str, list[float]]] = {s: {d: [] for d in throws.inputs.muscles.dofs} for s in wanted}
    _, options = stage_options(config.solve)
    for k, i in enumerate(validate if wanted else []):
        steps.check()
        bar = subrange(steps.part("validation"), k / len(validate), (k + 1) / len(validate))
        bar(0.0, f"validation: {throws.label(i)}")
        trial = throws.trial(i)
        r2 = {}
        if "parameters" in wanted:
            try:
                r2["parameters"] = r2_of(trial, trial.sim.run(synergies=W, coefficients=trial.coefficients,
                                                              rate_hz=trial.rate_hz).muscle_q)  # fmt: skip
            except SolverError as exc:
                notes.append(f"validation throw '{trial.label}' after stage 2: {exc}")
                r2["parameters"] = r2_of(trial, None)
        if "coefficients" in wanted:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", SynergyWarning)  # one per throw would drown the others
                fit = optimise_coefficients(trial.sim, W, trial.coefficients, trial.rate_hz, label=trial.label,
                                            cancel=steps.cancel, **options)  # fmt: skip
            r2["coefficients"] = fit.r2
        for stage, values in r2.items():
            for d, v in values.items():
                out[stage][d].append(float(v))
    return out, [throws.label(i) for i in validate] if wanted else []


def _stage_notes(fit) -> list[str]:
    """Sentences about an optimiser's outcome (status, simulations, cost)."""
    status = fit.status.value if fit.status is not None else "done"
    return [
        f"{status}: {fit.message}",
        f"{fit.n_evaluations} simulations, cost {fit.cost_before:.4g} -> {fit.cost:.4g}",
    ]


def run_pipeline(
    config: SolveConfig, progress: ProgressCallback = no_progress, cancel: CancelToken | None = None
) -> PipelineResult:
    """Run the whole solve of ``config``; see the module docstring.

    Raises:
        ConfigError / InputError: a bad config or input (names the field, file, channel).
        SolverError: an unstable simulation (time and DoF named).
        Cancelled: ``cancel`` was set.
    """
    steps, t_start = _Steps(progress, cancel), time.perf_counter()
    inputs = _timed(steps, "read", lambda: _read_inputs(config, steps))
    ex = _timed(steps, "extraction", lambda: _extraction(config, inputs, steps))
    chosen, notes = ex["chosen"], list(ex["notes"])
    steps.part("motion")(0.0, "building the character")
    throws = _Throws(config, inputs, ex["trials"], chosen.C)
    replay = throws.trial(config.trials.replay)
    stages: dict[str, StageResult] = {}
    wanted = config.solve.stages
    if "raw" in wanted:
        raw = _timed(steps, "raw", lambda: _raw_stage(config, replay, chosen.W, steps, notes))
        stages.update({"raw": raw} if raw is not None else {})
    if "parameters" in wanted:
        stages["parameters"] = _timed(
            steps, "parameters", lambda: _parameter_stage(config, throws, replay, chosen.W, steps)
        )
    if "coefficients" in wanted:
        stages["coefficients"] = _timed(
            steps, "coefficients", lambda: _coefficient_stage(config, replay, chosen.W, steps)
        )
    validation, labels = _timed(
        steps, "validation", lambda: _validate(config, throws, chosen.W, stages, steps, notes)
    )
    comparisons = _comparisons(config, throws, ex["trials"], steps)
    steps.timings["total"] = time.perf_counter() - t_start
    steps.part("metrics")(1.0, "done")
    return _result(config, inputs, ex, throws, replay, stages, validation, labels, comparisons, steps, notes)


def _timed(steps: _Steps, name: str, work):
    """Run ``work()``, record its wall-clock seconds under ``name`` and check for a cancel."""
    t = time.perf_counter()
    out = work()
    steps.timings[name] = time.perf_counter() - t
    steps.check()
    return out


def _comparisons(config: SolveConfig, throws: _Throws, trials, steps: _Steps) -> dict[int, dict[str, Any]]:
    """Stages 2 and 3 for each other number of synergies in ``compare_n``."""
    out = {}
    for k, n_other in enumerate(config.synergies.compare_n):
        steps.check()
        bar = subrange(steps.part("metrics"), k / len(config.synergies.compare_n),
                       (k + 1) / len(config.synergies.compare_n))  # fmt: skip
        t = time.perf_counter()
        out[n_other] = _compare(
            n_other, config, throws, trials, _named(bar, f"{n_other}-synergy model"), steps.cancel
        )
        steps.timings[f"compare_{n_other}"] = time.perf_counter() - t
    return out


def _compare(n: int, config: SolveConfig, throws: _Throws, trials, progress, cancel) -> dict[str, Any]:
    """Stages 2 and 3 for another number of synergies (the paper's 5-synergy model beside the 2)."""
    from .adaptation.coefficients import optimise_coefficients
    from .adaptation.parameters import optimise_parameters
    from .synergies.nmf import extract_synergies

    syn, v = config.synergies, config.solve
    s = extract_synergies(trials.data, n, muscles=trials.channels, restarts=syn.restarts, seed=v.seed,
                          max_iter=syn.max_iterations, rate_hz=trials.rate_hz)  # fmt: skip
    trial = throws.trial(config.trials.replay, C_all=s.C)
    out: dict[str, Any] = {"vaf": float(s.vaf), "W": s.W.tolist(), "r2": {}}
    par, coef = stage_options(v)
    if "parameters" in v.stages:
        progress(0.0, "parameters")
        fit = optimise_parameters(trial.sim, s.W, trial.coefficients, trial.rate_hz,
                                  progress=subrange(progress, 0.0, 0.5), cancel=cancel, **par)  # fmt: skip
        out["r2"]["parameters"] = dict(fit.r2)
        out["parameters"] = fit.muscles.parameter_table()
        trial.sim.set_muscles(fit.muscles)
    if "coefficients" in v.stages:
        progress(0.5, "coefficients")
        fit_c = optimise_coefficients(trial.sim, s.W, trial.coefficients, trial.rate_hz,
                                      progress=subrange(progress, 0.5, 1.0), cancel=cancel, **coef)  # fmt: skip
        out["r2"]["coefficients"] = dict(fit_c.r2)
        out["cross_correlation"] = _cross_correlation(trial.coefficients, fit_c.coefficients, trial.rate_hz)
    progress(1.0, "done")
    return out


def _result(
    config, inputs, ex, throws, replay, stages, validation, labels, comparisons, steps, notes
) -> PipelineResult:
    """Gather everything into a :class:`PipelineResult`."""
    chosen, trials, sim = ex["chosen"], ex["trials"], replay.sim
    muscles = inputs.muscles
    final = throws.muscles or muscles
    calibrate, _ = calibration_windows(config.trials)
    xcorr = {}
    if "coefficients" in stages:
        xcorr = _cross_correlation(replay.coefficients, stages["coefficients"].coefficients, replay.rate_hz)
    a, b = inputs.windows[config.trials.replay]
    return PipelineResult(
        config=config, muscles=list(muscles.names), channels=[config.emg.muscles[m] for m in muscles.names],
        dofs=list(muscles.dofs), W=chosen.W, C_all=chosen.C, vaf=float(chosen.vaf),
        vaf_per_muscle=np.asarray(chosen.vaf_per_muscle), vaf_curve=list(ex["curve"]), n_synergies=chosen.n,
        n_suggested=ex["suggested"], trial_labels=list(trials.labels), trial_boundaries=np.asarray(trials.boundaries),
        replay_window_s=(float(a), float(b)), envelope_rate_hz=float(replay.rate_hz),
        coefficients=replay.coefficients, target_time_s=sim.time_s.copy(), target=sim.target.copy(),
        initial_parameters=muscles.parameter_table(), parameters=final.parameter_table(), stages=stages,
        timings_s=steps.timings, mjcf=sim.mjcf_text(), actuator_names=list(sim.actuator_names),
        model_dofs=list(sim.dof_names), initial_qpos=np.asarray(sim.q_desired[:, 0]).copy(),
        initial_qvel=np.asarray(sim.qdot_desired[:, 0]).copy(), cross_correlation=xcorr, comparisons=comparisons,
        notes=notes, r2_validation=validation, validation_labels=labels,
        calibration_labels=[throws.label(i) for i in calibrate], joint_parameters=final.passive_table(),
        initial_joint_parameters=muscles.passive_table(),
        activation=final.activation_table() if config.solve.activation_dynamics else {},
        initial_activation=muscles.activation_table() if config.solve.activation_dynamics else {},
        stage_status={name: s.status_dict() for name, s in stages.items() if s.status is not None},
    )  # fmt: skip


def _extract(
    emg: Recording, settings, windows, config: SolveConfig, progress: ProgressCallback, cancel
) -> dict:
    """The synergies of the trials by the one extraction of the CLI and the panel (synergies.extraction)."""
    from .synergies.extraction import NmfOptions, extract

    syn = config.synergies
    options = NmfOptions(restarts=syn.restarts, seed=config.solve.seed, max_iter=syn.max_iterations)
    ex = extract(emg, settings, n=syn.n or None, threshold=syn.threshold, options=options,
                 windows=windows, progress=progress, cancel=cancel)  # fmt: skip
    return {"trials": ex.trials, "chosen": ex.chosen, "curve": ex.vafs, "suggested": ex.suggested_n,
            "notes": ex.notes, "envelopes": ex.envelopes}  # fmt: skip


def _named(progress: ProgressCallback, name: str) -> ProgressCallback:
    """Keep the stage name on the bar, whatever sub-step name the stage reports."""

    def report(fraction: float, stage: str) -> None:
        progress(fraction, name if not stage or stage == name else f"{name}: {stage}")

    return report


def _fit_length(C: np.ndarray, n: int) -> np.ndarray:
    """C cropped or padded (edge values) to ``n`` columns."""
    if C.shape[1] >= n:
        return C[:, :n].copy()
    return np.concatenate([C, np.repeat(C[:, -1:], n - C.shape[1], axis=1)], axis=1)


def _cross_correlation(
    c_ref: np.ndarray, c: np.ndarray, rate_hz: float, max_lag_s: float = 0.5
) -> dict[str, Any]:
    from .metrics import cross_correlation_document

    return cross_correlation_document(c_ref, c, rate_hz, max_lag_s)


__all__ = [
    "PAPER_R2",
    "PipelineResult",
    "StageResult",
    "read_pipeline_emg",
    "read_pipeline_motion",
    "run_pipeline",
    "SolverError",
]
