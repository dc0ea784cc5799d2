"""The whole solve: EMG and motion in, synergies and an adapted character out.

:func:`run_pipeline` is the one entry point of the command line (``solve``,
``demo``) and of the Blender operators. It follows the paper's Figure 4:

1. read the EMG (the channels mapped to model muscles, in model order);
2. process it (Appendix A) and cut the trials of ``[trials]``;
3. extract the synergies W and coefficients C (NMF; N given or suggested
   from the VAF curve), and take the replayed trial's C(t);
4. read the motion (model DoF, radians) of the replayed window;
5. stage ``raw``: simulate with the literature muscle parameters (Fig. 7);
6. stage ``parameters``: muscle-parameter optimisation (eq. 7, Fig. 8);
7. stage ``coefficients``: C(t) optimisation and the activation filter
   (eq. 8 and Appendix C, Figs 9 and 10);
8. metrics: r^2 per DoF after each stage (Tables 1 and 2) and the
   cross-correlation of recorded and optimised C(t) (Figs 11 and 12).

Progress goes to ``progress(fraction, stage_name)``; ``cancel.check()`` is
called between steps (the stages check it inside too). The same config and
seed give the same result. Writing the files is :func:`synergy_addon.report.write_results`.

Public API:

* :func:`run_pipeline(config, progress=no_progress, cancel=None) -> PipelineResult`
* :func:`read_pipeline_emg(config) -> Recording`, :func:`read_pipeline_motion(config, skeleton) -> JointTrajectory`
* :class:`PipelineResult`, :class:`StageResult`
* ``PAPER_R2``: the paper's Tables 1 and 2.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .config import SolveConfig, check_model_names, processing_settings
from .errors import ConfigError, InputError, SolverError, SynergyWarning, unknown_name_message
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
class StageResult:
    """One stage's simulated motion.

    Attributes:
        name: "raw", "parameters" or "coefficients".
        time_s: simulation time of each step (recording time), seconds.
        q: muscle-driven DoF angles ``(n_dofs, n_steps)``, radians.
        activations: muscle activations ``(n_muscles, n_steps)``.
        coefficients: C(t) that drove it ``(N, n_ctrl)`` at ``coefficient_rate_hz``.
        r2: DoF -> coefficient of determination against the recording.
        seconds: wall-clock time of the stage.
        notes: what the stage said (non-convergence, kept best...).
        controls: actuator controls ``(n_steps, n_actuators)`` to replay the MJCF.
    """

    name: str
    time_s: np.ndarray
    q: np.ndarray
    activations: np.ndarray
    coefficients: np.ndarray
    r2: dict[str, float]
    seconds: float
    notes: list[str] = field(default_factory=list)
    controls: np.ndarray | None = None
    raw_coefficients: np.ndarray | None = None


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
    rec = read_emg(config.emg.file, channels=channels, rate_hz=rate)
    return replace(rec, channels=muscles, notes=list(rec.notes))


def _guess_degrees(values: np.ndarray, names: list[str], path) -> bool:
    from .io.opensim import is_rotational

    rot = [i for i, n in enumerate(names) if is_rotational(n)]
    big = bool(rot) and float(np.nanmax(np.abs(values[rot]))) > 2.0 * np.pi
    warnings.warn(
        f"{path}: the angle unit is not declared; the values look like {'degrees' if big else 'radians'}. "
        'Set [motion] units = "deg" or "rad" to be sure.',
        SynergyWarning,
        stacklevel=3,
    )
    return big


def _read_motion_table(config: SolveConfig) -> JointTrajectory:
    """A .mot/.sto/.csv motion with the file's own column names (radians for rotations)."""
    from .io.opensim import is_rotational, read_mot
    from .io.plain_csv import read_table_text

    m = config.motion
    path = Path(m.file)
    fmt = m.format if m.format != "auto" else path.suffix.lower().lstrip(".")
    if fmt in ("mot", "sto"):
        traj = read_mot(path, rate_hz=m.rate_hz or None)
        if m.units != "auto":
            # the reader converted by the file's inDegrees flag; the config overrides it
            in_file_deg = any("degrees" in note.lower() for note in traj.notes)
            if m.units == "rad" and in_file_deg:
                traj = _scale_rotations(traj, np.pi / 180.0, inverse=True)
            elif m.units == "deg" and not in_file_deg:
                traj = _scale_rotations(traj, np.pi / 180.0)
        return traj
    if fmt in ("csv", "txt", "tsv"):
        names, table = read_table_text(path)
        lowered = [n.strip().lower() for n in names]
        time_col = next(
            (i for i, n in enumerate(lowered) if n in ("time", "t", "time_s", "time (s)", "seconds")), None
        )
        if time_col is None:
            if not m.rate_hz:
                raise ConfigError(
                    "the motion CSV has no time column; set [motion] rate_hz",
                    path=config.source,
                    field="motion.rate_hz",
                )
            rate, t0 = m.rate_hz, 0.0
            cols = list(range(len(names)))
        else:
            t = table[:, time_col]
            if t.size < 2 or not np.all(np.diff(t) > 0):
                raise InputError("the time column must increase", path=path, field=names[time_col])
            rate = m.rate_hz or 1.0 / float(np.median(np.diff(t)))
            t0 = float(t[0])
            cols = [i for i in range(len(names)) if i != time_col]
        values = table[:, cols].T.copy()
        col_names = [names[i].strip() for i in cols]
        degrees = m.units == "deg" or (m.units == "auto" and _guess_degrees(values, col_names, path))
        if degrees:
            for k, n in enumerate(col_names):
                if is_rotational(n) or n in m.dofs.values():
                    values[k] = np.deg2rad(values[k])
        return JointTrajectory(col_names, rate, values, start_time_s=t0, source=str(path))
    raise ConfigError(
        f"cannot read motion of format '{fmt}' as a table", path=config.source, field="motion.format"
    )


def _scale_rotations(traj: JointTrajectory, factor: float, inverse: bool = False) -> JointTrajectory:
    from .io.opensim import is_rotational

    values = traj.values.copy()
    for i, n in enumerate(traj.names):
        if is_rotational(n):
            values[i] = values[i] / factor * np.pi / 180.0 if inverse else values[i] * factor
    return replace(traj, values=values)


def read_pipeline_motion(config: SolveConfig, skeleton) -> JointTrajectory:
    """The recorded motion as model DoF (radians / metres), mapped by ``[motion.dofs]``."""
    m = config.motion
    if m.file is None:
        raise ConfigError("no motion file: set [motion] file", path=config.source, field="motion.file")
    path = Path(m.file)
    if not path.is_file():
        raise InputError("the motion file does not exist; check [motion] file", path=path)
    fmt = m.format if m.format != "auto" else path.suffix.lower().lstrip(".")
    if fmt in ("mot", "sto", "csv", "txt", "tsv"):
        raw = _read_motion_table(config)
    elif fmt in ("bvh", "c3d", "trc"):
        # these come out as model DoF already: [motion.dofs] named bones (BVH) or nothing
        raw = _read_motion_capture(config, skeleton, fmt)
        m = replace(m, dofs={})
    else:
        raise ConfigError(
            f"unknown motion format '{fmt}'; use mot, csv, bvh, c3d or trc",
            path=config.source,
            field="motion.format",
        )
    names, rows = [], []
    for dof in skeleton.dof_names:
        column = m.dofs.get(dof, dof)
        if column in raw.names:
            values = raw.coordinate(column) * m.scale.get(dof, 1.0) + np.deg2rad(m.offset_deg.get(dof, 0.0))
            names.append(dof)
            rows.append(values)
        elif dof in m.dofs:
            raise InputError(
                f"[motion.dofs] maps '{dof}' to {unknown_name_message('column', column, raw.names)[3:]}",
                path=path,
                field=f"motion.dofs.{dof}",
            )
    if not names:
        raise InputError(
            "no column of the motion file is a model DoF; map them in [motion.dofs]. "
            + unknown_name_message("column", skeleton.dof_names[0], raw.names),
            path=path,
        )
    return JointTrajectory(
        names, raw.rate_hz, np.array(rows), start_time_s=raw.start_time_s, source=str(path)
    )


def _read_motion_capture(config: SolveConfig, skeleton, fmt: str) -> JointTrajectory:
    """BVH bones (synergy_addon.mocap.motion) or markers (calibration + inverse kinematics, synergy_addon.mocap.ik)."""
    path = Path(config.motion.file)
    if fmt == "bvh":
        from .io.bvh import read_bvh
        from .mocap.motion import bvh_to_trajectory

        bones = dict(config.motion.bones)
        # [motion.dofs] may name the bone of a DoF (the Blender panel does): that bone drives its segment
        for dof, bone in config.motion.dofs.items():
            segment = skeleton.dof(dof).segment
            bones.setdefault(segment.replace("ulna_", "radius_"), bone)
        bones = bones or None
        for segment in bones or {}:
            if segment not in skeleton.segment_names:
                raise ConfigError(
                    unknown_name_message("model segment", segment, skeleton.segment_names),
                    path=config.source,
                    field=f"motion.bones.{segment}",
                )
        bvh = read_bvh(path)
        if bones:
            from .io.bvh import guess_bone_mapping

            # the bones named in the config, the rest guessed from the names
            bones = {**guess_bone_mapping(bvh, required=()), **bones}
        return bvh_to_trajectory(bvh, bones, skeleton)
    from .mocap.ik import calibrate, solve_ik
    from .mocap.markers import load_marker_set

    if fmt == "c3d":
        from .io import read_c3d

        markers = read_c3d(path).markers
        lab_frame = "z_up"
    else:
        from .io.opensim import read_trc

        markers = read_trc(path)
        lab_frame = "y_up"
    if markers is None or not markers.labels:
        raise InputError("the file holds no marker trajectories", path=path)
    marker_set = load_marker_set(config.motion.markers or "plug_in_gait_full_body")
    calib = calibrate(markers, marker_set, skeleton, lab_frame=lab_frame, allow_missing=True)
    ik = solve_ik(markers, calib.marker_set, calib.model, lab_frame=lab_frame, allow_missing=True)
    return ik.trajectory


# ------------------------------------------------------------------------------ checks


def _check_windows(config: SolveConfig, emg: Recording, motion: JointTrajectory) -> list[tuple[float, float]]:
    t0, t1 = emg.start_time_s, emg.start_time_s + emg.duration_s
    windows = list(config.trials.windows) or [(t0, t1)]
    for i, (a, b) in enumerate(windows):
        if a < t0 - 1e-9 or b > t1 + 1e-6:
            raise ConfigError(
                f"window {i} [{a:g}, {b:g}] s lies outside the EMG recording ({t0:g} to {t1:g} s)",
                path=config.source,
                field="trials.windows",
            )
    a, b = windows[config.trials.replay]
    off = config.trials.motion_offset_s
    m0, m1 = motion.time_s[0], motion.time_s[-1]
    if a + off < m0 - 1e-6 or b + off > m1 + 1.0 / motion.rate_hz + 1e-6:
        raise ConfigError(
            f"the replayed window [{a:g}, {b:g}] s (motion time [{a + off:g}, {b + off:g}] s) lies outside the "
            f"motion ({m0:g} to {m1:g} s); choose another [trials] replay or set motion_offset_s",
            path=config.source,
            field="trials.replay",
        )
    return windows


def _r2(q: np.ndarray, target: np.ndarray, dofs: list[str]) -> dict[str, float]:
    from .metrics import r_squared

    n = min(q.shape[1], target.shape[1])
    return r_squared(q[:, :n], target[:, :n], list(dofs))


# ------------------------------------------------------------------------------ the pipeline

# Fractions of the progress bar given to each step (they sum to 1).
_SHARES = {
    "read": 0.03,
    "extract": 0.12,
    "motion": 0.03,
    "raw": 0.04,
    "parameters": 0.4,
    "coefficients": 0.35,
    "metrics": 0.03,
}


def run_pipeline(
    config: SolveConfig, progress: ProgressCallback = no_progress, cancel: CancelToken | None = None
) -> PipelineResult:
    """Run the whole solve of ``config``; see the module docstring.

    Raises:
        ConfigError / InputError: a bad config or input (names the field, file, channel).
        SolverError: an unstable simulation (time and DoF named).
        Cancelled: ``cancel`` was set.
    """
    from .character.muscles import muscles_for
    from .character.simulate import Character, Simulator
    from .character.skeleton import build_skeleton

    def check() -> None:
        if cancel is not None:
            cancel.check()

    bounds, acc = {}, 0.0
    for k, v in _SHARES.items():
        bounds[k] = (acc, acc + v)
        acc += v

    def part(name: str) -> ProgressCallback:
        return subrange(progress, *bounds[name])

    timings: dict[str, float] = {}
    notes: list[str] = []
    t_start = time.perf_counter()

    # -- the model the config names
    skeleton = build_skeleton(config.subject.height_m, config.subject.mass_kg)
    from .character.muscles import HOLZBAUR_2005

    check_model_names(config, skeleton.dof_names, list(HOLZBAUR_2005))
    muscles = muscles_for(list(config.emg.muscles)).with_initial(config.muscles)
    dofs = list(muscles.dofs)

    # -- EMG -> envelopes -> trials -> synergies
    part("read")(0.0, "reading EMG")
    t = time.perf_counter()
    emg = read_pipeline_emg(config)
    check()
    part("read")(0.5, "reading motion")
    motion = read_pipeline_motion(config, skeleton)
    for d in dofs:
        if d not in motion.names:
            raise ConfigError(
                f"the motion has no column for the muscle-driven DoF '{d}'; map it in [motion.dofs]",
                path=config.source,
                field=f"motion.dofs.{d}",
            )
    windows = _check_windows(config, emg, motion)
    timings["read"] = time.perf_counter() - t
    check()

    t = time.perf_counter()
    settings = processing_settings(config.processing)
    if settings.target_rate_hz is None:
        settings = replace(settings, target_rate_hz=motion.rate_hz)
    syn = config.synergies
    if syn.n > len(config.emg.muscles):
        raise ConfigError(
            f"{syn.n} synergies for {len(config.emg.muscles)} muscles",
            path=config.source,
            field="synergies.n",
        )
    ex = _extract(emg, settings, windows, config, part("extract"), cancel)
    trials = ex["trials"]
    if config.trials.names:
        trials = replace(trials, labels=list(config.trials.names))
    chosen = ex["chosen"]
    notes += ex["notes"]
    timings["extraction"] = time.perf_counter() - t
    check()

    C_replay = trials.coefficients_of_trial(chosen.C, config.trials.replay)
    rate = trials.rate_hz
    a, b = windows[config.trials.replay]
    off = config.trials.motion_offset_s
    start = max(a + off, motion.time_s[0])
    stop = min(b + off, motion.time_s[-1])

    # -- the character replaying the window
    part("motion")(0.0, "building the character")
    character = Character(skeleton, muscles)
    # The motion is shifted so its time equals the EMG's; the simulator then
    # works in recording time and the coefficients line up sample for sample.
    motion_rec = replace(motion, start_time_s=motion.start_time_s - off)
    sim = Simulator(
        character,
        motion_rec,
        timestep=config.solve.timestep_s,
        start_s=start - off,
        stop_s=stop - off,
        activation_dynamics=False,
    )
    n_ctrl = len(sim.control_time_s(rate))
    C_replay = _fit_length(C_replay, n_ctrl)
    check()

    stage_results: dict[str, StageResult] = {}
    initial = muscles.parameter_table()
    current = muscles
    st = _stages_module() if any(s in config.solve.stages for s in ("parameters", "coefficients")) else None

    if "raw" in config.solve.stages:
        part("raw")(0.0, "stage 1: " + STAGE_TITLES["raw"])
        t = time.perf_counter()
        try:
            res = sim.run(synergies=chosen.W, coefficients=C_replay, rate_hz=rate)
        except SolverError as exc:
            if "parameters" not in config.solve.stages:
                raise
            # The literature parameters may throw the arm out of reach; stage 2 starts from them anyway.
            msg = f"stage 1 (raw synergies) was stopped: {exc}"
            warnings.warn(msg, SynergyWarning, stacklevel=2)
            notes.append(msg)
            res = None
    if "raw" in config.solve.stages and res is not None:
        stage_results["raw"] = StageResult(
            "raw",
            res.time_s,
            res.muscle_q,
            res.activations,
            C_replay,
            _r2(res.muscle_q, res.muscle_target, dofs),
            time.perf_counter() - t,
            controls=res.controls,
        )
        timings["raw"] = stage_results["raw"].seconds
    if "raw" in config.solve.stages:
        part("raw")(1.0, "stage 1: " + STAGE_TITLES["raw"])
    check()

    if "parameters" in config.solve.stages:
        t = time.perf_counter()
        name = "stage 2: " + STAGE_TITLES["parameters"]
        part("parameters")(0.0, name)
        v = config.solve
        fitted = st.optimise_parameters(
            sim,
            chosen.W,
            C_replay,
            rate,
            mode=v.parameter_mode,
            seed=v.seed,
            max_evaluations=v.parameter_evaluations,
            polish_iterations=v.polish_iterations,
            max_torque_ratio=v.max_torque_ratio,
            progress=_named(part("parameters"), name),
            cancel=cancel,
        )
        current = fitted.muscles
        stage_notes = _stage_notes(fitted)
        sim.set_muscles(current)
        res = sim.run(synergies=chosen.W, coefficients=C_replay, rate_hz=rate)
        stage_results["parameters"] = StageResult(
            "parameters",
            res.time_s,
            res.muscle_q,
            res.activations,
            C_replay,
            _r2(res.muscle_q, res.muscle_target, dofs),
            time.perf_counter() - t,
            notes=stage_notes,
            controls=res.controls,
        )
        timings["parameters"] = stage_results["parameters"].seconds
    check()

    if "coefficients" in config.solve.stages:
        t = time.perf_counter()
        name = "stage 3: " + STAGE_TITLES["coefficients"]
        part("coefficients")(0.0, name)
        v = config.solve
        fitted_c = st.optimise_coefficients(
            sim,
            chosen.W,
            C_replay,
            rate,
            method=v.coefficient_method,
            seed=v.seed,
            knot_spacing_s=v.knot_spacing_s,
            regularisation=v.regularisation,
            max_iterations=v.coefficient_iterations,
            lookahead_s=v.lookahead_s,
            tau_act=v.tau_act_s,
            tau_ne=v.tau_ne_s,
            progress=_named(part("coefficients"), name),
            cancel=cancel,
        )
        res = sim.run(synergies=chosen.W, coefficients=fitted_c.coefficients, rate_hz=rate)
        stage_results["coefficients"] = StageResult(
            "coefficients",
            res.time_s,
            res.muscle_q,
            res.activations,
            fitted_c.coefficients,
            _r2(res.muscle_q, res.muscle_target, dofs),
            time.perf_counter() - t,
            notes=_stage_notes(fitted_c),
            controls=res.controls,
            raw_coefficients=fitted_c.raw,
        )
        timings["coefficients"] = stage_results["coefficients"].seconds
    check()

    part("metrics")(0.0, "metrics")
    xcorr = {}
    if "coefficients" in stage_results:
        xcorr = _cross_correlation(C_replay, stage_results["coefficients"].coefficients, rate)
    comparisons = {}
    for k, n_other in enumerate(config.synergies.compare_n):
        check()
        sub = subrange(
            part("metrics"), k / len(config.synergies.compare_n), (k + 1) / len(config.synergies.compare_n)
        )
        t = time.perf_counter()
        comparisons[n_other] = _compare(
            n_other,
            trials,
            config,
            sim,
            muscles,
            st,
            rate,
            n_ctrl,
            _named(sub, f"{n_other}-synergy model"),
            cancel,
        )
        timings[f"compare_{n_other}"] = time.perf_counter() - t
    if comparisons:
        sim.set_muscles(current)
    timings["total"] = time.perf_counter() - t_start
    part("metrics")(1.0, "done")
    target_q = sim.target
    return PipelineResult(
        config=config,
        muscles=list(muscles.names),
        channels=[config.emg.muscles[m] for m in muscles.names],
        dofs=dofs,
        W=chosen.W,
        C_all=chosen.C,
        vaf=float(chosen.vaf),
        vaf_per_muscle=np.asarray(chosen.vaf_per_muscle),
        vaf_curve=list(ex["curve"]),
        n_synergies=chosen.n,
        n_suggested=ex["suggested"],
        trial_labels=list(trials.labels),
        trial_boundaries=np.asarray(trials.boundaries),
        replay_window_s=(float(a), float(b)),
        envelope_rate_hz=float(rate),
        coefficients=C_replay,
        target_time_s=sim.time_s.copy(),
        target=target_q.copy(),
        initial_parameters=initial,
        parameters=current.parameter_table(),
        stages=stage_results,
        timings_s=timings,
        mjcf=sim.mjcf_text(),
        actuator_names=list(sim.actuator_names),
        model_dofs=list(sim.dof_names),
        initial_qpos=np.asarray(sim.q_desired[:, 0]).copy(),
        initial_qvel=np.asarray(sim.qdot_desired[:, 0]).copy(),
        cross_correlation=xcorr,
        comparisons=comparisons,
        notes=notes,
    )


def _extract(
    emg: Recording, settings, windows, config: SolveConfig, progress: ProgressCallback, cancel
) -> dict:
    """Envelopes, trials (peak across trials) and the synergies of the chosen N, plus the VAF curve.

    The VAF curve runs N = 1..D-1 with at most 3 restarts (N = D explains
    everything: VAF 1); the chosen N runs with the configured restarts.
    """
    from .synergies.emg import TrialSet, process_emg
    from .synergies.nmf import extract_synergies, suggest_n

    syn = config.synergies
    seed = config.solve.seed
    peak = settings.normalise == "peak"
    env = process_emg(
        emg,
        replace(settings, normalise="none") if peak else settings,
        progress=subrange(progress, 0.0, 0.3),
        cancel=cancel,
    )
    trials = TrialSet.from_windows(env, windows)
    if peak:
        trials = trials.normalised_by_peak()
    D = trials.data.shape[0]
    curve = []
    for n in range(1, D):
        if cancel is not None:
            cancel.check()
        progress(0.3 + 0.3 * n / D, f"VAF curve, N = {n}")
        s = extract_synergies(
            trials.data,
            n,
            restarts=min(3, syn.restarts),
            seed=seed,
            max_iter=syn.max_iterations,
            rate_hz=trials.rate_hz,
        )
        curve.append(float(s.vaf))
    curve.append(1.0)
    suggested = suggest_n(curve, syn.threshold)
    n = syn.n or suggested
    progress(0.6, f"synergies, N = {n}")
    chosen = extract_synergies(
        trials.data,
        n,
        muscles=trials.channels,
        restarts=syn.restarts,
        seed=seed,
        max_iter=syn.max_iterations,
        rate_hz=trials.rate_hz,
        progress=subrange(progress, 0.6, 1.0),
        cancel=cancel,
    )
    notes = [s for s in env.notes if not s.startswith("processing settings:")]
    if not chosen.converged:
        notes.append(
            f"NMF with N = {n} stopped after {chosen.iterations} iterations without converging; the best run is kept"
        )
    return {
        "trials": trials,
        "chosen": chosen,
        "curve": curve,
        "suggested": suggested,
        "notes": notes,
        "envelopes": env,
    }


def _stages_module():
    try:
        from .adaptation import stages
    except ImportError as exc:
        raise SolverError(
            f'the adaptation stages are not available ({exc}); run with [solve] stages = ["raw"]'
        ) from None
    return stages


def _compare(
    n: int, trials, config: SolveConfig, sim, muscles, st, rate, n_ctrl, progress, cancel
) -> dict[str, Any]:
    """Stages 2 and 3 for another number of synergies (the paper's 5-synergy model beside the 2)."""
    from .synergies.nmf import extract_synergies

    syn = config.synergies
    v = config.solve
    s = extract_synergies(
        trials.data,
        n,
        muscles=trials.channels,
        restarts=syn.restarts,
        seed=v.seed,
        max_iter=syn.max_iterations,
        rate_hz=trials.rate_hz,
    )
    C = _fit_length(trials.coefficients_of_trial(s.C, config.trials.replay), n_ctrl)
    out: dict[str, Any] = {"vaf": float(s.vaf), "W": s.W.tolist(), "r2": {}}
    sim.set_muscles(muscles)
    if st is None:
        return out
    if "parameters" in v.stages:
        progress(0.0, "parameters")
        fit = st.optimise_parameters(
            sim,
            s.W,
            C,
            rate,
            mode=v.parameter_mode,
            seed=v.seed,
            max_evaluations=v.parameter_evaluations,
            polish_iterations=v.polish_iterations,
            max_torque_ratio=v.max_torque_ratio,
            progress=subrange(progress, 0.0, 0.5),
            cancel=cancel,
        )
        out["r2"]["parameters"] = dict(fit.r2_after)
        out["parameters"] = fit.muscles.parameter_table()
        sim.set_muscles(fit.muscles)
    if "coefficients" in v.stages:
        progress(0.5, "coefficients")
        fit_c = st.optimise_coefficients(
            sim,
            s.W,
            C,
            rate,
            method=v.coefficient_method,
            seed=v.seed,
            knot_spacing_s=v.knot_spacing_s,
            regularisation=v.regularisation,
            max_iterations=v.coefficient_iterations,
            lookahead_s=v.lookahead_s,
            tau_act=v.tau_act_s,
            tau_ne=v.tau_ne_s,
            progress=subrange(progress, 0.5, 1.0),
            cancel=cancel,
        )
        out["r2"]["coefficients"] = dict(fit_c.r2_after)
        out["cross_correlation"] = _cross_correlation(C, fit_c.coefficients, rate)
    progress(1.0, "done")
    return out


def _stage_notes(fit) -> list[str]:
    """Sentences about an optimiser's outcome (kept start, budget reached)."""
    notes = [f"{fit.n_evaluations} simulations, cost {fit.cost_before:.4g} -> {fit.cost:.4g}"]
    if not fit.improved:
        notes.append("found nothing better than its starting point, which is kept")
    if not fit.converged:
        notes.append("stopped on its budget before converging; the best point found is kept")
    return notes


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
    from .metrics import cross_correlation

    n = min(c_ref.shape[1], c.shape[1])
    xc = cross_correlation(c_ref[:, :n], c[:, :n], rate_hz, max_lag_s=max_lag_s)
    return {
        "rate_hz": rate_hz,
        "synergies": [
            {
                "lags_s": np.asarray(xc.lags_s).tolist(),
                "r": np.asarray(xc.values[i]).tolist(),
                "peak_r": float(xc.peak[i]),
                "peak_lag_s": float(xc.peak_lag_s[i]),
                "zero_lag_r": float(xc.zero_lag[i]),
            }
            for i in range(c_ref.shape[0])
        ],
    }


__all__ = [
    "PAPER_R2",
    "PipelineResult",
    "StageResult",
    "read_pipeline_emg",
    "read_pipeline_motion",
    "run_pipeline",
    "SolverError",
]
