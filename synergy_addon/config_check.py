"""Checks of a parsed configuration: keys against the sections' fields (with
the nearest valid name), value types, ranges and choices, the trial lists,
``[processing]`` and ``[muscles.<name>]``. Every mistake is a
:class:`~synergy_addon.errors.ConfigError` naming the file and the field.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from .config_schema import (
    MUSCLE_FIELDS,
    RENAMED_KEYS,
    VALIDATED_STAGES,
    SolveConfig,
    SolverConfig,
    TrialsConfig,
    option_fields,
)
from .errors import ConfigError, nearest, unknown_name_message


def check_keys(table: dict, allowed, prefix: str, source) -> None:
    allowed = list(allowed)
    for key in table:
        if key not in allowed:
            where = f"{prefix}.{key}" if prefix else key
            if where in RENAMED_KEYS:
                raise ConfigError(
                    f"'{where}' is no longer used: {RENAMED_KEYS[where]}", path=source, field=where
                )
            raise ConfigError(
                f"unknown key '{where}'.{nearest(key, allowed)} Valid keys here: {', '.join(allowed)}.",
                path=source,
                field=where,
            )


def _type_name(value) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}.get(
        type(value), type(value).__name__
    )


def coerce(value, default, f: dataclasses.Field, where: str, source):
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


def parse_options(section, name: str, source) -> None:
    """The option fields of ``section`` (``[name]``) as their :class:`~.choices.Choice` members, in place.

    A misspelling is a :class:`ConfigError` naming the field, the choices and the nearest one;
    run after :func:`coerce` has checked that the values are strings (or lists of strings).
    """
    for key, kind in option_fields(type(section)).items():
        value, where = getattr(section, key), f"{name}.{key}"
        if isinstance(value, list):
            setattr(section, key, [kind.parse(v, where, path=source) for v in value])
        else:
            setattr(section, key, kind.parse(value, where, path=source))


def _positive(value: float, where: str, source, *, zero_ok: bool = False) -> None:
    if value < 0 or (value == 0 and not zero_ok):
        raise ConfigError(
            f"must be {'zero or ' if zero_ok else ''}positive, got {value!r}", path=source, field=where
        )


def check_values(c: SolveConfig, source) -> None:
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
    _positive(c.motion.rate_hz, "motion.rate_hz", source, zero_ok=True)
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
    """The optimisers' budgets, tolerances and time constants in ``[solve]`` (the modes are options)."""
    if v.parameter_evaluations < 1:
        raise ConfigError("must be at least 1", path=source, field="solve.parameter_evaluations")
    if v.coefficient_iterations < 1:
        raise ConfigError("must be at least 1", path=source, field="solve.coefficient_iterations")
    for name in ("parameter_iterations", "parameter_starts"):
        if getattr(v, name) < 1:
            raise ConfigError("must be at least 1", path=source, field=f"solve.{name}")
    if v.parameter_restarts < 0:
        raise ConfigError("must be zero or positive", path=source, field="solve.parameter_restarts")
    if v.parameter_design < 0:
        raise ConfigError("must be zero or positive", path=source, field="solve.parameter_design")
    for name in ("parameter_ftol", "coefficient_ftol"):
        if not 0.0 < getattr(v, name) < 1.0:
            raise ConfigError(
                f"must be a fraction between 0 and 1, got {getattr(v, name)}",
                path=source,
                field=f"solve.{name}",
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
        if stage not in VALIDATED_STAGES:
            raise ConfigError(
                f"the '{stage}' stage fits nothing, so it has no validation r^2; "
                f"use {' and/or '.join(VALIDATED_STAGES)} ([] for none)",
                path=source,
                field="trials.validate_stages",
            )


def calibration_windows(t: TrialsConfig) -> tuple[list[int], list[int]]:
    """The calibrated and the validated window indices (defaults: the replayed one; all the others)."""
    n_trials = max(len(t.windows), 1)
    calibrate = list(t.calibrate) or [t.replay]
    validate = list(t.validate) or [i for i in range(n_trials) if i not in calibrate]
    return calibrate, validate


def check_processing(table: dict, source) -> dict[str, Any]:
    """Check ``[processing]`` against the fields of ``emg.ProcessingSettings``."""
    try:
        from .synergies.emg import ProcessingSettings
    except ImportError:
        return dict(table)
    defaults = ProcessingSettings()
    fields = {f.name: f for f in dataclasses.fields(ProcessingSettings)}
    check_keys(table, fields, "processing", source)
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
            out[key] = coerce(value, default, fields[key], where, source)
    try:
        processing_settings(out).validate()
    except ConfigError as exc:
        # name the file and the section, not only the setting
        raise ConfigError(f"{exc.message} (section [processing])", path=source,
                          field=f"processing.{exc.field}" if exc.field else "processing") from None  # fmt: skip
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"invalid processing settings: {exc}", path=source, field="processing") from None
    return out


def check_muscles(table, source) -> dict[str, dict[str, float]]:
    """Check ``[muscles.<name>]`` tables: known fields, positive numbers (N, m)."""
    if not isinstance(table, dict):
        raise ConfigError("'muscles' must be a table ([muscles.<name>])", path=source, field="muscles")
    out: dict[str, dict[str, float]] = {}
    for name, values in table.items():
        where = f"muscles.{name}"
        if not isinstance(values, dict):
            raise ConfigError(f"must be a table ([{where}])", path=source, field=where)
        check_keys(values, MUSCLE_FIELDS, where, source)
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
    emg_muscles = list(config.emg.muscles)
    checks = (
        (config.motion.dofs, list(dof_names), "model DoF", "motion.dofs"),
        (config.emg.muscles, list(muscle_names), "model muscle", "emg.muscles"),
        (config.muscles, emg_muscles, "muscle of [emg.muscles]", "muscles"),
    )
    for names, known, what, table in checks:
        for name in names:
            if name not in known:
                raise ConfigError(
                    unknown_name_message(what, name, known), path=config.source, field=f"{table}.{name}"
                )
