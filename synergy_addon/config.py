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

The fields and their defaults live in ``config_schema``, the checks in
``config_check`` and the TOML writer in ``config_write``; every public name
is importable from here.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

from .config_check import (
    calibration_windows,
    check_keys,
    check_model_names,
    check_muscles,
    check_processing,
    check_values,
    coerce,
    parse_options,
    processing_settings,
)
from .config_schema import (
    ANGLE_UNITS,
    COEFFICIENT_METHODS,
    EMG_FORMATS,
    EXTRA_TABLES,
    HIP_JOINT_CENTRES,
    MOTION_FORMATS,
    MUSCLE_FIELDS,
    PARAMETER_MODES,
    PATH_FIELDS,
    RENAMED_KEYS,
    SECTIONS,
    STAGES,
    VALIDATED_STAGES,
    AngleUnits,
    CoefficientMethod,
    EMGConfig,
    EMGFormat,
    HipJointCentre,
    MotionConfig,
    MotionFormat,
    OutputConfig,
    ParameterMode,
    SolveConfig,
    SolverConfig,
    Stage,
    SubjectConfig,
    SynergiesConfig,
    TrialsConfig,
    default_config,
)
from .config_write import _toml_key, _toml_value, dump_config, save_config
from .errors import ConfigError

__all__ = [
    "ANGLE_UNITS",
    "COEFFICIENT_METHODS",
    "EMG_FORMATS",
    "EXTRA_TABLES",
    "HIP_JOINT_CENTRES",
    "MOTION_FORMATS",
    "MUSCLE_FIELDS",
    "PARAMETER_MODES",
    "PATH_FIELDS",
    "RENAMED_KEYS",
    "SECTIONS",
    "STAGES",
    "VALIDATED_STAGES",
    "AngleUnits",
    "CoefficientMethod",
    "EMGConfig",
    "EMGFormat",
    "HipJointCentre",
    "MotionConfig",
    "MotionFormat",
    "OutputConfig",
    "ParameterMode",
    "SolveConfig",
    "SolverConfig",
    "Stage",
    "SubjectConfig",
    "SynergiesConfig",
    "TrialsConfig",
    "_toml_key",
    "_toml_value",
    "calibration_windows",
    "check_model_names",
    "default_config",
    "dump_config",
    "load_config",
    "loads_config",
    "processing_settings",
    "save_config",
]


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
    check_keys(raw, [*SECTIONS, "processing", "muscles", *EXTRA_TABLES], "", source)
    for name, cls in SECTIONS.items():
        table = raw.get(name, {})
        if not isinstance(table, dict):
            raise ConfigError(f"'{name}' must be a table ([{name}])", path=source, field=name)
        setattr(config, name, _read_section(name, cls, table, base, source))
    processing = raw.get("processing", {})
    if not isinstance(processing, dict):
        raise ConfigError("'processing' must be a table ([processing])", path=source, field="processing")
    config.processing = check_processing(processing, source)
    config.muscles = check_muscles(raw.get("muscles", {}), source)
    config.throw = _throw_table(raw, source)
    check_values(config, source)
    return config


def _throw_table(raw: dict, source) -> dict:
    """The ``[throw]`` table, checked now so a solve refuses a misspelling before any work."""
    table = raw.get("throw", {})
    if not isinstance(table, dict):
        raise ConfigError("'throw' must be a table ([throw])", path=source, field="throw")
    if table:
        from .throw.settings import throw_settings  # the throw package only for a config that has one

        throw_settings(table, source)
    return dict(table)


def _read_section(name: str, cls, table: dict, base: Path, source):
    fields = {f.name: f for f in dataclasses.fields(cls)}
    check_keys(table, fields, name, source)
    section = cls()
    for key, value in table.items():
        where = f"{name}.{key}"
        default = getattr(section, key)
        if (name, key) in PATH_FIELDS:
            value = _as_path(value, base, where, source)
        else:
            value = coerce(value, default, fields[key], where, source)
        setattr(section, key, value)
    parse_options(section, name, source)
    return section


def _as_path(value, base: Path, where: str, source) -> Path:
    if not isinstance(value, str) or not value.strip():
        raise ConfigError("must be a non-empty path string", path=source, field=where)
    p = Path(value).expanduser()
    return p if p.is_absolute() else (base / p).resolve()
