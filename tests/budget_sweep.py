"""The budgets of tests/test_generalisation.py, chosen on the TUNING reference arms (family seed 0).

A test's budget may be chosen on the tuning arms only, never on the TEST arms
the test then draws (docs/generalisation.md, seed sets). This script solves
the tuning arms at the budgets asked for, the way each test does, and prints
one JSON line per arm and budget:

* ``whole``: all 18 throws, stage 2 calibrated on the config's first throw to
  each distance and scored on throws 1, 7 and 13 (the validation test);
  a budget is ``EVALUATIONS`` or ``EVALUATIONS:RESTARTS``;
* ``short``: the first two throws, stages raw, parameters and coefficients
  (the end-to-end test); a budget is ``EVALUATIONS:COEFFICIENT_ITERATIONS[:RESTARTS]``.

    nice .venv/bin/python tests/budget_sweep.py whole --arms 0-7 300 200
    nice .venv/bin/python tests/budget_sweep.py short --arms 0-7 150:4
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synergy_addon.testing.reference import TUNING_SEED, reference_arm, write_reference  # noqa: E402

VALIDATE = [1, 7, 13]  # the second throw to each distance, as in the test
N_SHORT = 2


def configured(mode: str, path: Path, budget: str):
    """The arm's config as the test of ``mode`` solves it, with ``budget``."""
    from synergy_addon.config import load_config

    parts = [int(x) for x in budget.split(":")]
    config = load_config(path)
    if mode == "whole":
        solve = {"parameter_evaluations": parts[0]} | (
            {"parameter_restarts": parts[1]} if len(parts) > 1 else {}
        )
        return replace(config, solve=replace(config.solve, stages=["raw", "parameters"], **solve),
                       trials=replace(config.trials, validate=VALIDATE, validate_stages=["parameters"]))  # fmt: skip
    solve = {"parameter_evaluations": parts[0], "coefficient_iterations": parts[1]}
    solve |= {"parameter_restarts": parts[2]} if len(parts) > 2 else {}
    return replace(
        config, solve=replace(config.solve, **solve), trials=replace(config.trials, validate_stages=[])
    )


def score(mode: str, result) -> dict:
    """What the test of ``mode`` asserts on: validation medians per DoF, or the mean r^2 per stage."""
    if mode == "whole":
        median = {d: round(float(np.median(v)), 4) for d, v in result.r2_validation["parameters"].items()}
        return {"median": median, "min_median": min(median.values())}
    return {"mean": {s: round(float(np.mean(list(r.values()))), 4) for s, r in result.r2.items()}}


def sweep(mode: str, seed: int, arms: list[int], budgets: list[str], folder: Path) -> None:
    from synergy_addon.pipeline import run_pipeline

    for index in arms:
        arm = reference_arm(seed, index)
        arm = arm.with_throws(N_SHORT) if mode == "short" else arm
        path = write_reference(arm, folder / f"{mode}_{arm.name}")
        for budget in budgets:
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                result = run_pipeline(configured(mode, path, budget))
            status = result.stage_status["parameters"]
            row = {"arm": arm.name, "budget": budget, "s": round(time.perf_counter() - t, 1),
                   "stage_2": status.get("status"), "evaluations": status.get("evaluations")}  # fmt: skip
            print(json.dumps(row | score(mode, result)), flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("whole", "short"))
    parser.add_argument("budgets", nargs="+")
    parser.add_argument("--arms", default="0-7", help="arm indices, FIRST-LAST (default 0-7)")
    parser.add_argument(
        "--seed", type=int, default=TUNING_SEED, help="family seed (default the tuning seeds)"
    )
    args = parser.parse_args(argv)
    first, last = (int(x) for x in args.arms.split("-"))
    with tempfile.TemporaryDirectory() as tmp:
        sweep(args.mode, args.seed, list(range(first, last + 1)), args.budgets, Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
