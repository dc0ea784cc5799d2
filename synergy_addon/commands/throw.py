"""``python -m synergy_addon throw CONFIG.toml --target X Y Z``: a new throw at a target.

Calibrates the character as ``solve`` does (:func:`synergy_addon.pipeline.run_pipeline`,
its files kept in ``OUT/solve``) unless ``--from DIR`` names an earlier
solve's output folder, then searches C(t) in synergy space for a throw
landing on the target (:mod:`synergy_addon.throw`) and writes the result
folder (:mod:`synergy_addon.throw.output`). ``--distance D [--height H]``
puts the target D metres from where the thrower stands, along the recorded
throws' direction, H metres up.

Exit status 0: the ball lands within the tolerance; 4: the target is out of
reach (the closest throw found is written, and the message says by how much
it missed); 1: bad input (one sentence).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

NAME = "throw"
HELP = "Throw the ball at a target with the calibrated character (new C(t) found in synergy space)."
# 3 is an internal error (docs/errors.md); 4 says "done, but the target was not reached"
OUT_OF_REACH = 4


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "config", nargs="?", help="the solve's TOML config (its [throw] table sets the ball and search)"
    )
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "--target",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="target point, metres (scene axes, Z up)",
    )
    where.add_argument("--distance", type=float, metavar="D", help="target distance from the thrower, metres")
    parser.add_argument(
        "--height", type=float, default=0.0, metavar="H", help="target height with --distance, metres"
    )
    parser.add_argument(
        "--from", dest="from_dir", metavar="DIR", help="an earlier solve's output folder (skip calibrating)"
    )
    parser.add_argument("--out", help="output folder (default: ./throw)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")


def character_for(config_path: str | None, from_dir: str | None, progress=None):
    """The calibrated character and where it came from: ``--from DIR`` or a new solve of the config.

    Returns ``(character, pipeline_result_or_None, ball, options)``.
    """
    from ..config import load_config
    from ..errors import ConfigError
    from ..throw import ThrowCharacter
    from ..throw.settings import read_throw_table, throw_settings

    if config_path is None and from_dir is None:
        raise ConfigError(
            "give the config to calibrate from, or --from a solve's output folder", field="config"
        )
    table_source = Path(config_path) if config_path else Path(from_dir) / "config.toml"
    ball, options = throw_settings(read_throw_table(table_source), source=table_source)
    if from_dir:
        return ThrowCharacter.from_folder(from_dir, ball), None, ball, options
    from ..pipeline import run_pipeline
    from ..progress import TerminalProgress

    config = load_config(config_path)
    bar = progress or TerminalProgress()
    try:
        result = run_pipeline(config, progress=bar)
    finally:
        if progress is None:
            bar.close()
    return ThrowCharacter.from_result(result, ball), result, ball, options


def _check_target(args) -> None:
    from ..errors import InputError

    values = args.target if args.target is not None else [args.distance, args.height]
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"the target must be finite numbers of metres, got {values}", field="target")
    if args.distance is not None and args.distance <= 0:
        raise InputError(f"--distance must be positive metres, got {args.distance:g}", field="distance")


def run(args: argparse.Namespace) -> int:
    import time

    from ..report import write_results
    from ..throw import distance_target, throw_at
    from ..throw.output import write_throw

    _check_target(args)
    out = Path(args.out) if args.out else Path.cwd() / "throw"
    t0 = time.perf_counter()
    character, result, _, options = character_for(args.config, args.from_dir)
    calibration_s = time.perf_counter() - t0
    target = (
        args.target if args.target is not None else distance_target(character, args.distance, args.height)
    )
    solution = throw_at(character, target, options)
    solution.timings_s["calibration"] = calibration_s
    solve = str(Path(args.from_dir).resolve()) if args.from_dir else "solve"
    extra = None if result is None else (lambda tmp: write_results(result, tmp / "solve", plots=False))
    folder = write_throw(
        solution, character, out, overwrite=args.overwrite, plots=not args.no_plots, solve=solve, extra=extra
    )
    print_summary(solution, folder)
    return 0 if solution.reached else OUT_OF_REACH


def print_summary(solution, folder: Path, stream=None) -> None:
    stream = stream or sys.stdout
    p, t = solution.landing_point, solution.target
    print(
        f"target ({t[0]:.2f}, {t[1]:.2f}, {t[2]:.2f}) m; lands at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m, "
        f"{100 * solution.landing_error_m:.1f} cm away",
        file=stream,
    )
    gains = ", ".join(f"c{i + 1} x{g:.3f}" for i, g in enumerate(solution.gains))
    print(
        f"from recorded throw {solution.nearest_label}: gains {gains}, turned {math.degrees(solution.yaw_rad):+.1f} deg, "
        f"release at {solution.release_time_s:.3f} s, {solution.release_speed_m_s:.2f} m/s",
        file=stream,
    )
    if solution.modulation.size:
        spans = ", ".join(
            f"c{i + 1} x{m.min():.2f}..{m.max():.2f}" for i, m in enumerate(solution.modulation)
        )
        print(f"modulation at the {solution.modulation.shape[1]} knots: {spans}", file=stream)
    print(
        "C(t) correlation with the recorded throw: "
        + ", ".join(f"{r:.4f}" for r in solution.correlation)
        + f"; peak activation {solution.max_activation:.2f}",
        file=stream,
    )
    print("timings: " + ", ".join(f"{k} {v:.1f} s" for k, v in solution.timings_s.items()), file=stream)
    if solution.message:
        print(f"warning: {solution.message}", file=sys.stderr)
    print(f"results written to {folder}", file=stream)
