"""Generalisation benchmark: the whole solve on a family of reference arms it was never tuned on.

Each arm of ``synergy_addon.testing.reference`` (family seed ``--seed``,
default the EVALUATION seeds) is a 3-DoF arm with its own hidden physics
(GENERATED, see that package); its 18 throws are written like the bundled
sample and solved with ``run_pipeline(load_config(config.toml))`` and the
default settings. Printed per arm and stage: r^2 per DoF on the replayed
throw, the median r^2 over the validation throws (``r2_validation`` where
the pipeline gives it, else n/a), the stage's seconds and status; then per
stage and DoF the minimum, 5th percentile and median over the family
(validation: over every validation throw of every arm), the timings, and the
real arm-lifting recording (``samples/configs/arm_lifting.toml``, read in
place from ../shared/data) beside them.

    nice .venv/bin/python benchmarks/bench_generalisation.py [--count 24] [--seed 1000] [--jobs 2]
        [--out docs/generalisation] [--no-arm-lifting] [--keep DIR]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one process per core: the pool is the parallelism

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from concurrent.futures import ProcessPoolExecutor, as_completed  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from synergy_addon.config import STAGES  # noqa: E402
from synergy_addon.testing.reference import EVALUATION_SEED, reference_arm, write_reference  # noqa: E402

ARM_LIFTING = REPO / "samples" / "configs" / "arm_lifting.toml"
ARM_LIFTING_DATA = Path(os.environ.get("SYNERGY_SHARED_DATA", REPO.parent / "shared" / "data"))


def _status(stage) -> str:
    """The stage's stopping status where the pipeline reports one, else what its notes say."""
    status = getattr(stage, "status", None)
    if status is not None:
        return str(getattr(status, "name", status))
    notes = " ".join(getattr(stage, "notes", []) or [])
    if "budget" in notes:
        return "budget"
    return "n/a"


def summarise(result, label: str, generate_s: float = 0.0) -> dict:
    """Plain data of one solve: r^2 per stage and DoF, validation r^2 lists, timings, status."""
    validation = getattr(result, "r2_validation", None)
    return {
        "label": label,
        "dofs": list(result.dofs),
        "r2": {s: {d: float(v) for d, v in r.items()} for s, r in result.r2.items()},
        "r2_validation": None
        if validation is None
        else {s: {d: [float(x) for x in v] for d, v in r.items()} for s, r in validation.items()},
        "timings_s": {k: float(v) for k, v in result.timings_s.items()},
        "status": {s: _status(st) for s, st in result.stages.items()},
        "message": {s: str(getattr(st, "message", "") or "") for s, st in result.stages.items()},
        "generate_s": generate_s,
    }


def _configured(path, calibrate: str, validate_stages: list[str]):
    """The arm's config, calibrated on its own ``calibrate`` windows or (``"replay"``) the replayed throw only."""
    from dataclasses import replace

    from synergy_addon.config import load_config

    config = load_config(path)
    trials = replace(config.trials, validate_stages=list(validate_stages))
    if calibrate == "replay":
        trials = replace(trials, calibrate=[])
    return replace(config, trials=trials)


def run_arm(seed: int, index: int, keep: str | None, calibrate: str = "config",
            validate_stages: tuple[str, ...] = ("parameters", "coefficients")) -> dict:  # fmt: skip
    """Generate, write and solve arm ``index`` of family ``seed`` (in a worker process)."""
    from synergy_addon.pipeline import run_pipeline

    arm = reference_arm(seed, index)
    t = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(keep) / arm.name if keep else Path(tmp) / arm.name
        config = write_reference(arm, folder)
        generate_s = time.perf_counter() - t
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = run_pipeline(_configured(config, calibrate, list(validate_stages)))
    out = summarise(result, arm.name, generate_s)
    out["calibrated"] = list(result.calibration_labels)
    out["design_scale"] = arm.recording["scale"]
    return out


def run_arm_lifting() -> dict | str:
    """The real recording through its config, or the reason it is skipped."""
    if not (ARM_LIFTING_DATA / "pyomeca_arm_lifting" / "markers_analogs.c3d").is_file():
        return f"skipped: the real arm-lifting recording is not under {ARM_LIFTING_DATA}"
    from synergy_addon.config import load_config
    from synergy_addon.pipeline import run_pipeline

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return summarise(run_pipeline(load_config(ARM_LIFTING)), "arm_lifting (real)")


def _f(x) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{x:.3f}"


def _validation_median(row: dict, stage: str, dof: str):
    v = (row.get("r2_validation") or {}).get(stage, {}).get(dof)
    return float(np.median(v)) if v else None


def per_arm_table(rows: list[dict]) -> list[str]:
    """Markdown rows: arm, stage, replay r^2 per DoF, validation median r^2 per DoF, seconds, status."""
    out = [
        "| arm | stage | r² replayed (shoulder / elbow / wrist) | r² validation, median | s | status |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        for stage in STAGES:
            if stage not in row["r2"]:
                continue
            dofs = row["dofs"]
            rep = " / ".join(_f(row["r2"][stage].get(d)) for d in dofs)
            val = " / ".join(_f(_validation_median(row, stage, d)) for d in dofs)
            secs = row["timings_s"].get(stage)
            out.append(
                f"| {row['label']} | {stage} | {rep} | {val} | {_f(secs)[:-1]} | {row['status'].get(stage, 'n/a')} |"
            )
    return out


def distribution_table(rows: list[dict]) -> list[str]:
    """Markdown rows: per stage and DoF, min / 5th percentile / median of replay and validation r^2."""
    dofs = rows[0]["dofs"]
    out = [
        "| stage | DoF | replayed: min / p5 / median | validation: min / p5 / median (n) | r² ≥ 0.95 (replayed) |",
        "|---|---|---|---|---|",
    ]
    for stage in STAGES:
        for d in dofs:
            rep = np.array([r["r2"][stage][d] for r in rows if stage in r["r2"]])
            val = np.array(
                [x for r in rows for x in ((r.get("r2_validation") or {}).get(stage, {}).get(d) or [])]
            )
            if rep.size == 0:
                continue
            a = f"{_f(rep.min())} / {_f(np.percentile(rep, 5))} / {_f(np.median(rep))}"
            b = "n/a"
            if val.size:
                b = f"{_f(val.min())} / {_f(np.percentile(val, 5))} / {_f(np.median(val))} ({val.size})"
            out.append(f"| {stage} | {d} | {a} | {b} | {np.mean(rep >= 0.95) * 100:.0f} % |")
    return out


def timing_table(rows: list[dict]) -> list[str]:
    keys = ["generate"] + sorted({k for r in rows for k in r["timings_s"]})
    out = ["| step | median s | max s |", "|---|---|---|"]
    for k in keys:
        v = np.array([r["generate_s"] if k == "generate" else r["timings_s"].get(k, np.nan) for r in rows])
        v = v[np.isfinite(v)]
        if v.size:
            out.append(f"| {k} | {np.median(v):.1f} | {v.max():.1f} |")
    statuses = {}
    for r in rows:
        for s, st in r["status"].items():
            statuses.setdefault(s, {}).setdefault(st, 0)
            statuses[s][st] += 1
    out += ["", "| stage | status counts |", "|---|---|"]
    out += [f"| {s} | {', '.join(f'{k}: {n}' for k, n in sorted(c.items()))} |" for s, c in statuses.items()]
    return out


def render(rows: list[dict], lifting, args, wall_s: float) -> str:
    """The whole report as markdown (rows in arm order; lifting a summary or a reason)."""
    rows = sorted(rows, key=lambda r: r["label"])
    lines = [f"## Reference family seed {args.seed}: {len(rows)} of {args.count} arms", ""]
    if rows and rows[0].get("calibrated"):
        lines += [f"Stage 2 calibrated on: {', '.join(rows[0]['calibrated'])} (`--calibrate {args.calibrate}`); "
                  f"validation stages: {args.validate_stages or 'none'}.", ""]  # fmt: skip
    lines += per_arm_table(rows) + ["", "### Distribution over the family", ""]
    lines += distribution_table(rows) if rows else ["(no arm finished)"]
    lines += (
        ["", "### Timings", ""]
        + (timing_table(rows) if rows else [])
        + ["", "### Real arm-lifting recording", ""]
    )
    lines += per_arm_table([lifting]) if isinstance(lifting, dict) else [str(lifting)]
    lines += ["", f"wall time {wall_s:.0f} s with {args.jobs} worker(s)"]
    return "\n".join(lines)


def write_out(out: str, text: str, rows: list[dict], lifting, args) -> None:
    Path(out + ".md").write_text(text + "\n", encoding="utf-8")
    payload = {
        "seed": args.seed,
        "count": args.count,
        "arms": sorted(rows, key=lambda r: r["label"]),
        "arm_lifting": lifting,
    }
    Path(out + ".json").write_text(json.dumps(payload, indent=1) + "\n", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=24, help="arms of the family (default 24)")
    parser.add_argument(
        "--seed", type=int, default=EVALUATION_SEED, help="family seed (default the evaluation seeds)"
    )
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument(
        "--out",
        default="",
        help="write the tables to OUT.md and the figures to OUT.json "
        "(rewritten as each arm finishes, so a run cut short still leaves its arms)",
    )
    parser.add_argument("--keep", default="", help="keep each arm's files under this folder")
    parser.add_argument(
        "--no-arm-lifting", action="store_true", help="leave out the real arm-lifting recording"
    )
    parser.add_argument(
        "--calibrate",
        choices=("config", "replay"),
        default="config",
        help="stage 2 fits the arm config's calibration throws (the first to each distance; default) "
        "or only the replayed throw, as in the paper",
    )
    parser.add_argument(
        "--validate-stages",
        default="parameters,coefficients",
        help="stages scored on the validation throws, comma-separated ('' for none; default both)",
    )
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    rows: list[dict] = []
    lifting = "skipped: --no-arm-lifting" if args.no_arm_lifting else "not finished"
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        # the real recording first: it is the longest, and a run cut short keeps it
        jobs = {} if args.no_arm_lifting else {pool.submit(run_arm_lifting): None}
        stages = tuple(s for s in args.validate_stages.split(",") if s)
        jobs |= {
            pool.submit(run_arm, args.seed, i, args.keep or None, args.calibrate, stages): i
            for i in range(args.count)
        }
        for f in as_completed(jobs):
            if jobs[f] is None:
                lifting = f.result()
                label = "arm_lifting"
            else:
                rows.append(f.result())
                label = rows[-1]["label"]
            print(f"{label}: done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
            if args.out:
                write_out(
                    args.out, render(rows, lifting, args, time.perf_counter() - t0), rows, lifting, args
                )
    text = render(rows, lifting, args, time.perf_counter() - t0)
    print(text)
    if args.out:
        write_out(args.out, text, rows, lifting, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
