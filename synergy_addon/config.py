"""The TOML configuration of a solve.

One file says everything :func:`synergy_addon.pipeline.run_pipeline` needs:
who the subject is, where the motion and the EMG are and how their columns
map onto the model, how the EMG is processed, how many synergies, which
time windows are trials and which one is replayed, which solver stages run
with which settings, and where the results go. The full reference with a
complete example is ``docs/config.md``.

Public API:

* :func:`load_config(path) -> SolveConfig` reads and checks a file; relative
  paths are resolved against the file's folder. Every mistake is a
  :class:`~synergy_addon.errors.ConfigError` naming the field (unknown keys
  with the nearest valid name).
* :func:`loads_config(text, base_dir)` does the same from a string.
* :func:`dump_config(config, relative_to=None) -> str` writes TOML back;
  ``loads_config(dump_config(c), base_dir)`` equals ``c`` exactly (floats are
  written with ``repr``, which round-trips).
* :func:`default_config()` is the default :class:`SolveConfig`.

Units are SI (seconds, metres, kilograms, hertz); the motion file's own unit
(degrees or radians) is declared in ``[motion] units`` or read from the file.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ConfigError, nearest, unknown_name_message

MOTION_FORMATS = ("auto", "mot", "csv", "bvh", "c3d", "trc")
EMG_FORMATS = ("auto", "c3d", "csv", "nexus_csv", "sto", "mot", "mat")
ANGLE_UNITS = ("auto", "deg", "rad")
STAGES = ("raw", "parameters", "coefficients")
PARAMETER_MODES = ("joint", "per_dof")
COEFFICIENT_METHODS = ("horizon", "greedy")


@dataclass
class SubjectConfig:
    """The recorded person; the character is scaled to them (metres, kilograms)."""

    height_m: float = 1.86
    mass_kg: float = 72.0


@dataclass
class MotionConfig:
    """The recorded motion and how its columns (or bones) map onto model DoF.

    ``dofs`` maps a model DoF name to the file's column name (``.mot``/CSV);
    DoF left out of the table are read by their own name when the file has
    them, and held at the standing pose otherwise. ``bones`` maps model
    segments to BVH bones (guessed from the names when left out); ``markers``
    names the marker set (template or file) of a C3D/TRC marker recording. ``scale`` multiplies
    a column (use -1 where the file's sign convention is opposite); ``offset_deg``
    is added after the unit conversion (degrees, converted to radians).
    """

    file: Path | None = None
    format: str = "auto"
    units: str = "auto"
    rate_hz: float = 0.0
    markers: str = ""
    dofs: dict[str, str] = field(default_factory=dict)
    bones: dict[str, str] = field(default_factory=dict)
    scale: dict[str, float] = field(default_factory=dict)
    offset_deg: dict[str, float] = field(default_factory=dict)
    # read on with muscle-driven DoF or template markers missing (warned, left at 0) instead of stopping
    allow_missing: bool = False


@dataclass
class EMGConfig:
    """The EMG recording and which channel feeds which model muscle."""

    file: Path | None = None
    format: str = "auto"
    rate_hz: float = 0.0
    muscles: dict[str, str] = field(default_factory=dict)


@dataclass
class SynergiesConfig:
    """Synergy extraction: ``n = 0`` picks the smallest N whose VAF reaches ``threshold``."""

    n: int = 2
    threshold: float = 0.9
    restarts: int = 10
    max_iterations: int = 500
    compare_n: list[int] = field(default_factory=list)


@dataclass
class TrialsConfig:
    """Trials as time windows of the EMG recording (seconds from its first sample).

    All windows are concatenated for the extraction; ``replay`` (0-based
    index into ``windows``) is the one whose coefficients drive the character.
    No windows means the whole recording is one trial.
    """

    windows: list[tuple[float, float]] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    replay: int = 0
    motion_offset_s: float = 0.0
    # Stage 2 fits one parameter set to the ``calibrate`` windows (empty: the
    # replayed one, as in the paper); the ``validate`` windows (empty: every
    # window not calibrated) are simulated with those parameters and scored.
    calibrate: list[int] = field(default_factory=list)
    validate: list[int] = field(default_factory=list)
    # which stages are scored on the validation windows ([] for none)
    validate_stages: list[str] = field(default_factory=lambda: ["parameters", "coefficients"])


@dataclass
class SolverConfig:
    """Which stages run, and the optimisers' settings (seconds, radians).

    The one definition of the solver's defaults: the stage functions'
    keyword defaults, the command line and the Blender panel take theirs from
    here (tests/test_config.py checks it).
    """

    stages: list[str] = field(default_factory=lambda: list(STAGES))
    seed: int = 0
    timestep_s: float = 0.001
    parameter_mode: str = "joint"
    parameter_evaluations: int = 1500
    parameter_iterations: int = 40
    parameter_starts: int = 1
    parameter_design: int = 32
    parameter_ftol: float = 1e-3
    passive_joints: bool = True
    max_torque_ratio: float = 4.0
    search_timestep_s: float = 0.002
    coefficient_method: str = "horizon"
    knot_spacing_s: float = 0.1
    regularisation: float = 1e-4
    coefficient_iterations: int = 30
    coefficient_ftol: float = 1e-3
    lookahead_s: float = 0.03
    tau_act_s: float = 0.05
    tau_ne_s: float = 0.001


# Keys of older configs and what replaced them (a clear message instead of "unknown key").
RENAMED_KEYS = {
    "solve.polish_iterations": "the Levenberg-Marquardt stage 2 has no separate polish; use parameter_iterations",
}


@dataclass
class OutputConfig:
    """Where and what to write; ``dir`` defaults to ``results`` beside the config."""

    dir: Path | None = None
    plots: bool = True
    overwrite: bool = False


@dataclass
class SolveConfig:
    """Everything a solve needs; see ``docs/config.md``."""

    subject: SubjectConfig = field(default_factory=SubjectConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    emg: EMGConfig = field(default_factory=EMGConfig)
    processing: dict[str, Any] = field(default_factory=dict)
    # [muscles.<name>]: initial parameters replacing the literature's (N, m)
    muscles: dict[str, dict[str, float]] = field(default_factory=dict)
    synergies: SynergiesConfig = field(default_factory=SynergiesConfig)
    trials: TrialsConfig = field(default_factory=TrialsConfig)
    solve: SolverConfig = field(default_factory=SolverConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    source: Path | None = field(default=None, compare=False)


SECTIONS = {
    "subject": SubjectConfig,
    "motion": MotionConfig,
    "emg": EMGConfig,
    "synergies": SynergiesConfig,
    "trials": TrialsConfig,
    "solve": SolverConfig,
    "output": OutputConfig,
}
PATH_FIELDS = {("motion", "file"), ("emg", "file"), ("output", "dir")}
# Tables read by their own modules, passed over here ([throw]: synergy_addon.throw.settings).
EXTRA_TABLES = ("throw",)
# The initial muscle parameters a [muscles.<name>] table may set (N, m).
MUSCLE_FIELDS = ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length")


def default_config() -> SolveConfig:
    """The default configuration (paper subject, 2 synergies, all stages)."""
    return SolveConfig()


# ---------------------------------------------------------------- reading


def load_config(path: str | Path) -> SolveConfig:
    """Read and check the TOML config at ``path``; paths resolve against its folder."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("the config file does not exist; check the path", path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the config file ({exc})", path=path) from None
    config = loads_config(text, path.resolve().parent, source=path)
    return config


def loads_config(text: str, base_dir: str | Path = ".", source: str | Path | None = None) -> SolveConfig:
    """Parse and check config ``text``; relative paths resolve against ``base_dir``."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", path=source) from None
    base = Path(base_dir).resolve()
    config = SolveConfig(source=None if source is None else Path(source))
    _check_keys(raw, [*SECTIONS, "processing", "muscles", *EXTRA_TABLES], "", source)
    for name, cls in SECTIONS.items():
        table = raw.get(name, {})
        if not isinstance(table, dict):
            raise ConfigError(f"'{name}' must be a table ([{name}])", path=source, field=name)
        setattr(config, name, _read_section(name, cls, table, base, source))
    processing = raw.get("processing", {})
    if not isinstance(processing, dict):
        raise ConfigError("'processing' must be a table ([processing])", path=source, field="processing")
    config.processing = _check_processing(processing, source)
    config.muscles = _check_muscles(raw.get("muscles", {}), source)
    _check_values(config, source)
    return config


def _check_keys(table: dict, allowed, prefix: str, source) -> None:
    allowed = list(allowed)
    for key in table:
        if key not in allowed:
            where = f"{prefix}.{key}" if prefix else key
            if where in RENAMED_KEYS:
                raise ConfigError(f"'{where}' is no longer used: {RENAMED_KEYS[where]}", path=source, field=where)
            raise ConfigError(
                f"unknown key '{where}'.{nearest(key, allowed)} Valid keys here: {', '.join(allowed)}.",
                path=source,
                field=where,
            )


def _read_section(name: str, cls, table: dict, base: Path, source):
    fields = {f.name: f for f in dataclasses.fields(cls)}
    _check_keys(table, fields, name, source)
    section = cls()
    for key, value in table.items():
        where = f"{name}.{key}"
        default = getattr(section, key)
        if (name, key) in PATH_FIELDS:
            value = _as_path(value, base, where, source)
        else:
            value = _coerce(value, default, fields[key], where, source)
        setattr(section, key, value)
    return section


def _as_path(value, base: Path, where: str, source) -> Path:
    if not isinstance(value, str) or not value.strip():
        raise ConfigError("must be a non-empty path string", path=source, field=where)
    p = Path(value).expanduser()
    return p if p.is_absolute() else (base / p).resolve()


def _type_name(value) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}.get(
        type(value), type(value).__name__
    )


def _coerce(value, default, f: dataclasses.Field, where: str, source):
    """Check ``value`` against the type of the field's default."""

    def bad(expected: str):
        return ConfigError(f"must be {expected}, got {value!r}", path=source, field=where)

    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad("a number")
        value = float(value)
        if not math.isfinite(value):
            raise bad("a finite number")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise bad("a string")
        return value
    if isinstance(default, dict):
        if not isinstance(value, dict):
            raise bad("a table of name = value")
        out = {}
        numeric = f.name in ("scale", "offset_deg")
        for k, v in value.items():
            if numeric:
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                    raise ConfigError(f"must be a number, got {v!r}", path=source, field=f"{where}.{k}")
                out[k] = float(v)
            else:
                if not isinstance(v, str) or not v:
                    raise ConfigError(
                        f"must be a non-empty channel, column or bone name, got {v!r}",
                        path=source,
                        field=f"{where}.{k}",
                    )
                out[k] = v
        return out
    if isinstance(default, list):
        if not isinstance(value, list):
            raise bad("a list")
        if f.name == "windows":
            out = []
            for i, w in enumerate(value):
                ok = (
                    isinstance(w, list)
                    and len(w) == 2
                    and all(isinstance(t, int | float) and not isinstance(t, bool) for t in w)
                )
                if not ok:
                    raise ConfigError(
                        f"window {i} must be [start_s, stop_s], got {w!r}", path=source, field=where
                    )
                out.append((float(w[0]), float(w[1])))
            return out
        if f.name in ("compare_n", "calibrate", "validate"):
            if not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
                raise bad("a list of integers")
            return list(value)
        if not all(isinstance(v, str) for v in value):
            raise bad("a list of strings")
        return list(value)
    if default is None:  # only Path fields default to None, handled by the caller
        raise bad("a path")
    raise bad(_type_name(default))  # pragma: no cover - every field type is handled above


def _choice(value: str, choices, where: str, source) -> None:
    if value not in choices:
        raise ConfigError(
            f"'{value}' is not one of {', '.join(choices)}.{nearest(value, choices)}",
            path=source,
            field=where,
        )


def _positive(value: float, where: str, source, *, zero_ok: bool = False) -> None:
    if value < 0 or (value == 0 and not zero_ok):
        raise ConfigError(
            f"must be {'zero or ' if zero_ok else ''}positive, got {value!r}", path=source, field=where
        )


def _check_values(c: SolveConfig, source) -> None:
    if not 0.5 <= c.subject.height_m <= 2.5:
        raise ConfigError(
            f"height of {c.subject.height_m} m is outside 0.5 to 2.5 m (give metres, not centimetres)",
            path=source,
            field="subject.height_m",
        )
    if not 10.0 <= c.subject.mass_kg <= 300.0:
        raise ConfigError(
            f"mass of {c.subject.mass_kg} kg is outside 10 to 300 kg", path=source, field="subject.mass_kg"
        )
    _choice(c.motion.format, MOTION_FORMATS, "motion.format", source)
    _choice(c.motion.units, ANGLE_UNITS, "motion.units", source)
    _positive(c.motion.rate_hz, "motion.rate_hz", source, zero_ok=True)
    _choice(c.emg.format, EMG_FORMATS, "emg.format", source)
    _positive(c.emg.rate_hz, "emg.rate_hz", source, zero_ok=True)
    for section, table in (("motion.scale", c.motion.scale), ("motion.offset_deg", c.motion.offset_deg)):
        for dof in table:
            if c.motion.dofs and dof not in c.motion.dofs:
                raise ConfigError(
                    unknown_name_message("DoF in [motion.dofs]", dof, c.motion.dofs),
                    path=source,
                    field=f"{section}.{dof}",
                )
    channels = list(c.emg.muscles.values())
    for ch in set(channels):
        if channels.count(ch) > 1:
            raise ConfigError(
                f"channel '{ch}' is mapped to more than one muscle", path=source, field="emg.muscles"
            )
    s = c.synergies
    if s.n < 0:
        raise ConfigError(
            "must be 0 (suggest from the VAF threshold) or positive", path=source, field="synergies.n"
        )
    if c.emg.muscles and s.n > len(c.emg.muscles):
        raise ConfigError(
            f"{s.n} synergies for {len(c.emg.muscles)} muscles; N cannot exceed the number of muscles",
            path=source,
            field="synergies.n",
        )
    if not 0.0 < s.threshold <= 1.0:
        raise ConfigError(
            f"must be a fraction in (0, 1] (0.9 means 90%), got {s.threshold}",
            path=source,
            field="synergies.threshold",
        )
    if s.restarts < 1:
        raise ConfigError("must be at least 1", path=source, field="synergies.restarts")
    if s.max_iterations < 1:
        raise ConfigError("must be at least 1", path=source, field="synergies.max_iterations")
    for n in s.compare_n:
        if n < 1 or (c.emg.muscles and n > len(c.emg.muscles)):
            raise ConfigError(
                f"{n} synergies is not between 1 and the number of muscles",
                path=source,
                field="synergies.compare_n",
            )
    _check_trial_lists(c.trials, source)
    v = c.solve
    for stage in v.stages:
        _choice(stage, STAGES, "solve.stages", source)
    if len(set(v.stages)) != len(v.stages):
        raise ConfigError("a stage is listed twice", path=source, field="solve.stages")
    if "coefficients" in v.stages and "parameters" not in v.stages:
        raise ConfigError(
            "the 'coefficients' stage starts from the optimised parameters; add 'parameters'",
            path=source,
            field="solve.stages",
        )
    if not 1e-4 <= v.timestep_s <= 0.01:
        raise ConfigError(
            f"must be between 0.0001 and 0.01 s, got {v.timestep_s}", path=source, field="solve.timestep_s"
        )
    _check_solver_numbers(v, source)
    if v.seed < 0:
        raise ConfigError("must be zero or positive", path=source, field="solve.seed")


def _check_solver_numbers(v: SolverConfig, source) -> None:
    """The optimisers' modes, budgets, tolerances and time constants in ``[solve]``."""
    _choice(v.parameter_mode, PARAMETER_MODES, "solve.parameter_mode", source)
    _choice(v.coefficient_method, COEFFICIENT_METHODS, "solve.coefficient_method", source)
    if v.parameter_evaluations < 1:
        raise ConfigError("must be at least 1", path=source, field="solve.parameter_evaluations")
    if v.coefficient_iterations < 1:
        raise ConfigError("must be at least 1", path=source, field="solve.coefficient_iterations")
    for name in ("parameter_iterations", "parameter_starts"):
        if getattr(v, name) < 1:
            raise ConfigError("must be at least 1", path=source, field=f"solve.{name}")
    if v.parameter_design < 0:
        raise ConfigError("must be zero or positive", path=source, field="solve.parameter_design")
    for name in ("parameter_ftol", "coefficient_ftol"):
        if not 0.0 < getattr(v, name) < 1.0:
            raise ConfigError(
                f"must be a fraction between 0 and 1, got {getattr(v, name)}", path=source, field=f"solve.{name}"
            )
    if not v.timestep_s <= v.search_timestep_s <= 0.01:
        raise ConfigError(
            f"must be between timestep_s ({v.timestep_s} s) and 0.01 s, got {v.search_timestep_s}",
            path=source,
            field="solve.search_timestep_s",
        )
    for name in ("knot_spacing_s", "lookahead_s", "tau_act_s", "tau_ne_s"):
        _positive(getattr(v, name), f"solve.{name}", source)
    _positive(v.regularisation, "solve.regularisation", source, zero_ok=True)
    if not 0.05 < v.max_torque_ratio <= 1000:
        raise ConfigError(
            f"must be between 0.05 and 1000 (times the literature peak torque), got {v.max_torque_ratio}",
            path=source,
            field="solve.max_torque_ratio",
        )
    if v.tau_ne_s >= v.tau_act_s:
        raise ConfigError(
            f"tau_ne_s ({v.tau_ne_s} s) must be shorter than tau_act_s ({v.tau_act_s} s)",
            path=source,
            field="solve.tau_ne_s",
        )


def _check_trial_lists(t: TrialsConfig, source) -> None:
    """Windows, names and replay; ``calibrate`` and ``validate`` index existing windows (overlaps warned)."""
    import warnings

    from .errors import SynergyWarning

    for i, (a, b) in enumerate(t.windows):
        if a < 0 or b <= a:
            raise ConfigError(
                f"window {i} [{a}, {b}] must have 0 <= start < stop (seconds)",
                path=source,
                field="trials.windows",
            )
    if t.names and len(t.names) != len(t.windows):
        raise ConfigError(
            f"{len(t.names)} names for {len(t.windows)} windows", path=source, field="trials.names"
        )
    n_trials = max(len(t.windows), 1)
    if not 0 <= t.replay < n_trials:
        raise ConfigError(
            f"replay = {t.replay} but there are {n_trials} trial(s) (0-based index)",
            path=source,
            field="trials.replay",
        )
    for key in ("calibrate", "validate"):
        values = getattr(t, key)
        for i in values:
            if not 0 <= i < n_trials:
                raise ConfigError(
                    f"{key} lists window {i}, but [trials] has {n_trials} window(s) (0-based: 0 to {n_trials - 1}); "
                    "add the window to 'windows' or remove it from the list",
                    path=source,
                    field=f"trials.{key}",
                )
        if len(set(values)) != len(values):
            raise ConfigError(f"a window is listed twice in {key}", path=source, field=f"trials.{key}")
    both = sorted(set(t.calibrate) & set(t.validate))
    if both:
        warnings.warn(
            f"{source or 'config'}: window(s) {', '.join(map(str, both))} are both calibrated and validated; "
            "their validation r^2 is not independent of the fit",
            SynergyWarning,
            stacklevel=4,
        )
    for stage in t.validate_stages:
        _choice(stage, ("parameters", "coefficients"), "trials.validate_stages", source)


def calibration_windows(t: TrialsConfig) -> tuple[list[int], list[int]]:
    """The calibrated and the validated window indices (defaults: the replayed one; all the others)."""
    n_trials = max(len(t.windows), 1)
    calibrate = list(t.calibrate) or [t.replay]
    validate = list(t.validate) or [i for i in range(n_trials) if i not in calibrate]
    return calibrate, validate


def _check_processing(table: dict, source) -> dict[str, Any]:
    """Check ``[processing]`` against the fields of ``emg.ProcessingSettings``."""
    try:
        from .synergies.emg import ProcessingSettings
    except ImportError:
        return dict(table)
    defaults = ProcessingSettings()
    fields = {f.name: f for f in dataclasses.fields(ProcessingSettings)}
    _check_keys(table, fields, "processing", source)
    out = {}
    for key, value in table.items():
        default = getattr(defaults, key)
        where = f"processing.{key}"
        if default is None:
            if isinstance(value, bool) or not isinstance(value, int | float | str):
                raise ConfigError(f"must be a number or a string, got {value!r}", path=source, field=where)
            out[key] = float(value) if isinstance(value, int | float) else value
        elif isinstance(default, tuple | list):
            if not isinstance(value, list):
                raise ConfigError(f"must be a list, got {value!r}", path=source, field=where)
            out[key] = list(value)
        else:
            out[key] = _coerce(value, default, fields[key], where, source)
    try:
        processing_settings(out).validate()
    except ConfigError as exc:
        # name the file and the section, not only the setting
        raise ConfigError(f"{exc.message} (section [processing])", path=source,
                          field=f"processing.{exc.field}" if exc.field else "processing") from None  # fmt: skip
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"invalid processing settings: {exc}", path=source, field="processing") from None
    return out


def _check_muscles(table, source) -> dict[str, dict[str, float]]:
    """Check ``[muscles.<name>]`` tables: known fields, positive numbers (N, m)."""
    if not isinstance(table, dict):
        raise ConfigError("'muscles' must be a table ([muscles.<name>])", path=source, field="muscles")
    out: dict[str, dict[str, float]] = {}
    for name, values in table.items():
        where = f"muscles.{name}"
        if not isinstance(values, dict):
            raise ConfigError(f"must be a table ([{where}])", path=source, field=where)
        _check_keys(values, MUSCLE_FIELDS, where, source)
        out[name] = {}
        for key, value in values.items():
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"must be a number, got {value!r}", path=source, field=f"{where}.{key}")
            _positive(value, f"{where}.{key}", source)
            out[name][key] = float(value)
    return out


def processing_settings(processing: dict[str, Any]):
    """Build an ``emg.ProcessingSettings`` from the ``[processing]`` table."""
    from .synergies.emg import ProcessingSettings

    kwargs = {}
    defaults = ProcessingSettings()
    for key, value in processing.items():
        default = getattr(defaults, key, None)
        kwargs[key] = tuple(value) if isinstance(default, tuple) and isinstance(value, list) else value
    return ProcessingSettings(**kwargs)


def check_model_names(config: SolveConfig, dof_names, muscle_names) -> None:
    """Raise a :class:`ConfigError` for a DoF or muscle of the config that the model lacks."""
    dof_names = list(dof_names)
    muscle_names = list(muscle_names)
    for dof in config.motion.dofs:
        if dof not in dof_names:
            raise ConfigError(
                unknown_name_message("model DoF", dof, dof_names),
                path=config.source,
                field=f"motion.dofs.{dof}",
            )
    for muscle in config.emg.muscles:
        if muscle not in muscle_names:
            raise ConfigError(
                unknown_name_message("model muscle", muscle, muscle_names),
                path=config.source,
                field=f"emg.muscles.{muscle}",
            )
    for muscle in config.muscles:
        if muscle not in config.emg.muscles:
            raise ConfigError(
                unknown_name_message("muscle of [emg.muscles]", muscle, list(config.emg.muscles)),
                path=config.source,
                field=f"muscles.{muscle}",
            )


# ---------------------------------------------------------------- writing


def _toml_key(key: str) -> str:
    if key and all(ch.isalnum() or ch in "_-" for ch in key):
        return key
    return _toml_str(key)


def _toml_str(value: str) -> str:
    out = ['"']
    for ch in value:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        text = repr(value)
        return text if any(ch in text for ch in ".eE") else text + ".0"
    if isinstance(value, str):
        return _toml_str(value)
    if isinstance(value, Path):
        return _toml_str(value.as_posix())
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def _path_text(path: Path, relative_to: Path | None) -> str:
    if relative_to is not None:
        try:
            return Path(_relpath(path, relative_to)).as_posix()
        except ValueError:  # another drive on Windows
            pass
    return path.as_posix()


def _relpath(path: Path, start: Path) -> str:
    import os

    return os.path.relpath(path, start)


def dump_config(config: SolveConfig, relative_to: str | Path | None = None) -> str:
    """Write ``config`` as TOML text.

    Paths are written relative to ``relative_to`` (the folder the file will be
    saved in) when given, absolute otherwise, so that loading the text from
    that folder gives back an equal config.
    """
    rel = None if relative_to is None else Path(relative_to).resolve()
    lines: list[str] = []
    for name in (
        "subject",
        "motion",
        "emg",
        "processing",
        "muscles",
        "synergies",
        "trials",
        "solve",
        "output",
    ):
        if name == "muscles":
            for muscle, values in config.muscles.items():
                lines += ["", f"[muscles.{_toml_key(muscle)}]"]
                lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in values.items()]
            continue
        if name == "processing":
            section = config.processing
            scalars = {k: v for k, v in section.items() if not isinstance(v, dict)}
            tables = {}
        else:
            obj = getattr(config, name)
            scalars, tables = {}, {}
            for f in dataclasses.fields(obj):
                value = getattr(obj, f.name)
                if value is None:
                    continue
                (tables if isinstance(value, dict) else scalars)[f.name] = value
        if lines:
            lines.append("")
        lines.append(f"[{name}]")
        for key, value in scalars.items():
            if (name, key) in PATH_FIELDS:
                text = _toml_str(_path_text(Path(value), rel))
            else:
                text = _toml_value(value)
            lines.append(f"{_toml_key(key)} = {text}")
        for key, table in tables.items():
            lines.append("")
            lines.append(f"[{name}.{key}]")
            for k, v in table.items():
                lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def save_config(config: SolveConfig, path: str | Path) -> None:
    """Write ``config`` to ``path`` with paths relative to its folder."""
    from .outputs import write_text_atomic

    path = Path(path)
    write_text_atomic(path, dump_config(config, relative_to=path.resolve().parent))
