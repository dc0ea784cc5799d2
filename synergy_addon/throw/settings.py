"""The ``[throw]`` table of a config: the ball and the search's settings.

Every key is optional (docs/throw.md)::

    [throw]
    ball_mass_kg = 0.15          # the ball
    ball_radius_m = 0.037
    drag_coefficient = 0.0       # 0: no air drag; 0.47 a smooth sphere
    air_density_kg_m3 = 1.204
    tolerance_m = 0.05           # a landing this close counts as reached
    grid = 5                     # gains per synergy on the first grid
    gain_range = [0.6, 1.4]
    iterations = 12              # Gauss-Newton iterations
    max_turn_deg = 60.0          # how far the recorded body may turn to face the target
    starts = 3                   # recorded throws to start from in turn when one cannot reach
    knots = 4                    # knots of each synergy's smooth modulation (0: gains only)
    knot_scale = 0.25            # a log-modulation this large costs as much as a 5 cm miss
    min_correlation = 0.85       # least correlation of each synergy's C(t) with the recorded one
    shape_iterations = 12        # batches of the shape search when no start reaches (0: none)
    shape_population = 16        # candidates per batch

The solve's own loader passes the table over (``config.EXTRA_TABLES``); it is
read here from the same file.
"""

from __future__ import annotations

import tomllib
from dataclasses import replace
from pathlib import Path

from ..errors import ConfigError, unknown_name_message
from .ball import BallSpec
from .search import ThrowOptions

_BALL_KEYS = {
    "ball_mass_kg": ("mass_kg", 0.001, 10.0),
    "ball_radius_m": ("radius_m", 0.005, 0.5),
    "drag_coefficient": ("drag_coefficient", 0.0, 2.0),
    "air_density_kg_m3": ("air_density_kg_m3", 0.0, 10.0),
}
_OPTION_KEYS = {
    "tolerance_m": ("tolerance_m", 1e-4, 10.0),
    "grid": ("grid", 1, 15),
    "iterations": ("iterations", 0, 100),
    "aim_rounds": ("aim_rounds", 1, 10),
    "starts": ("starts", 1, 10),
    "max_turn_deg": ("max_turn_deg", 0.0, 180.0),
    "release_weight_s": ("release_weight_s", 1e-3, 1.0),
    "knots": ("knots", 0, 8),
    "knot_scale": ("knot_scale", 0.01, 2.0),
    "min_correlation": ("min_correlation", 0.0, 1.0),
    "shape_iterations": ("shape_iterations", 0, 100),
    "shape_population": ("shape_population", 4, 128),
}
_INTEGER_KEYS = (
    "grid",
    "iterations",
    "aim_rounds",
    "starts",
    "knots",
    "shape_iterations",
    "shape_population",
)


def read_throw_table(path: str | Path | None) -> dict:
    """The ``[throw]`` table of the TOML file at ``path`` ({} when there is none)."""
    if path is None or not Path(path).is_file():
        return {}
    try:
        raw = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read the config ({exc})", path=path) from None
    table = raw.get("throw", {})
    if not isinstance(table, dict):
        raise ConfigError("'throw' must be a table ([throw])", path=path, field="throw")
    return table


def throw_settings(table: dict, source=None) -> tuple[BallSpec, ThrowOptions]:
    """The ball and the search options of a ``[throw]`` table, checked."""
    ball, options = BallSpec(), ThrowOptions()
    known = [*_BALL_KEYS, *_OPTION_KEYS, "gain_range"]
    for key, value in table.items():
        if key not in known:
            raise ConfigError(
                unknown_name_message("[throw] key", key, known), path=source, field=f"throw.{key}"
            )
        if key == "gain_range":
            ok = isinstance(value, list) and len(value) == 2 and all(_number(v) for v in value)
            if not ok or not 0.05 <= value[0] < value[1] <= 5.0:
                raise ConfigError(
                    f"must be two gains [lowest, highest] with 0.05 <= lowest < highest <= 5, got {value!r}",
                    path=source,
                    field="throw.gain_range",
                )
            options = replace(options, gain_range=(float(value[0]), float(value[1])))
            continue
        name, lo, hi = _BALL_KEYS.get(key) or _OPTION_KEYS[key]
        integer = key in _INTEGER_KEYS
        if not _number(value) or (integer and int(value) != value) or not lo <= value <= hi:
            kind = "a whole number" if integer else "a number"
            raise ConfigError(
                f"must be {kind} between {lo:g} and {hi:g}, got {value!r}", path=source, field=f"throw.{key}"
            )
        value = int(value) if integer else float(value)
        if key in _BALL_KEYS:
            ball = replace(ball, **{name: value})
        else:
            options = replace(options, **{name: value})
    return ball, options


def _number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)
