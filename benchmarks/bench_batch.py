"""Benchmark of ``synergy batch``: one after another, the local pool, and a Dask LocalCluster.

12 sessions of the bundled (generated) throwing sample: N = 2 and 3 crossed
with seeds 0 to 5. The solve budget is cut so the whole benchmark takes a few
minutes (stages raw + parameters with at most ``--evaluations`` simulations
and ``--iterations`` iterations; the C(t) stage is left out), and stated in
the output.

Printed: the machine's load average before and after each part; the wall
time of the 12 solves one after another in this process, on the local pool
(``--workers``) and on a ``dask.distributed.LocalCluster`` of as many
single-threaded workers started here; the speed-up over one after another;
the largest difference of any r^2 or VAF from the serial run; the overhead
per session (time a worker spent outside the sessions' own solves: its
start, imports, dispatch and the return of the result, summed and divided
by the sessions; beside it workers x wall minus the solves, which adds the
idle tail when fewer sessions than workers are left); and the peak memory
(RSS) of each worker process.

    .venv/bin/python benchmarks/bench_batch.py [--evaluations 300] [--iterations 10] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from synergy_addon.batch import load_plan, run_batch  # noqa: E402
from synergy_addon.batch.runner import prepare  # noqa: E402
from synergy_addon.batch.session import run_session  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
THROWING = REPO / "samples" / "configs" / "throwing.toml"


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load {one:.2f} (1 min), {five:.2f} (5 min)"


def write_plan(folder: Path, evaluations: int, iterations: int) -> Path:
    path = folder / "plan.toml"
    path.write_text(
        f"""[overrides]
"solve.stages" = ["raw", "parameters"]
"solve.parameter_evaluations" = {evaluations}
"solve.parameter_iterations" = {iterations}
"trials.validate" = [6, 12]             # r^2 on a 4 m and a 7 m throw left out of the fit

[[session]]
name = "throw"
config = "{THROWING}"

[sweep]
"synergies.n" = [2, 3]
"solve.seed" = [0, 1, 2, 3, 4, 5]
"""
    )
    return path


def serial(plan_path: Path, out: Path) -> tuple[float, dict]:
    """The sessions one after another in this process (the same task, no pool)."""
    plan = load_plan(plan_path)
    (out / "sessions").mkdir(parents=True)
    specs, _ = prepare(plan, out, force=True, plots=False)
    t = time.perf_counter()
    records = {s.name: run_session(s) for s in specs}
    return time.perf_counter() - t, records


def values(records: dict) -> dict:
    return {(r["session"], r["stage"], r["dof"], k): r[k] for rec in records.values() for r in rec["rows"]
            for k in ("r2", "vaf")}  # fmt: skip


def max_difference(a: dict, b: dict) -> float:
    va, vb = values(a), values(b)
    if va.keys() != vb.keys():
        return float("inf")
    return max(abs(va[k] - vb[k]) for k in va)


def overhead(records: dict, t0: float) -> float:
    """Per session: time the workers spent outside the solves (start, imports, dispatch, return).

    Each worker process is followed through its sessions (start and end
    stamped inside it): a session's dispatch gap runs from the previous
    session's end on that worker (or the start of the batch) to its own
    start, its return from its end to its record reaching the driver.
    """
    by_worker: dict[int, list[dict]] = {}
    for r in records.values():
        by_worker.setdefault(r["pid"], []).append(r)
    spent = 0.0
    for tasks in by_worker.values():
        tasks.sort(key=lambda r: r["started_at"])
        previous = t0
        for r in tasks:
            spent += (r["started_at"] - previous) + (r["received_at"] - r["finished_at"])
            previous = r["finished_at"]
    return spent / len(records)


def idle(records: dict, t0: float, workers: int) -> float:
    """Per session: workers x wall minus the solves (overhead plus the idle tail of the last sessions)."""
    last = max(r["received_at"] for r in records.values())
    busy = sum(r["finished_at"] - r["started_at"] for r in records.values())
    return ((last - t0) * workers - busy) / len(records)


def report(name: str, wall: float, base: float, records: dict, reference: dict) -> None:
    rss = {}
    for r in records.values():
        rss[r["pid"]] = max(rss.get(r["pid"], 0.0), r["peak_rss_mb"])
    failed = [r["name"] for r in records.values() if r["status"] != "ok"]
    cpu = sum(r["cpu_s"] for r in records.values()) / len(records)
    print(f"{name:<28} {wall:7.1f} s   speed-up {base / wall:4.2f}x   max |d r^2, d VAF| vs serial "
          f"{max_difference(records, reference):.1e}   failed {len(failed)}")  # fmt: skip
    print(f"{'':<28} CPU {cpu:.2f} s per session; peak RSS per worker process: max {max(rss.values()):.0f} MB "
          f"over {len(rss)} processes")  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--evaluations", type=int, default=300, help="parameter-stage simulations per session")
    ap.add_argument("--iterations", type=int, default=10, help="parameter-stage iterations per session")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from distributed import LocalCluster

    with tempfile.TemporaryDirectory(prefix="bench_batch-") as tmp:
        tmp = Path(tmp)
        plan = write_plan(tmp, args.evaluations, args.iterations)
        n = len(load_plan(plan).sessions)
        print(f"{n} sessions of samples/configs/throwing.toml (N = 2, 3 x seeds 0-5), cheaper budget: "
              f"stages raw + parameters, at most {args.evaluations} simulations and {args.iterations} iterations; "
              f"{os.cpu_count()} cores, {args.workers} workers")  # fmt: skip
        print(f"before: {load()}")
        base, ref = serial(plan, tmp / "serial")
        cpu = sum(r["cpu_s"] for r in ref.values()) / n
        print(f"{'one after another':<28} {base:7.1f} s   ({base / n:.2f} s, CPU {cpu:.2f} s per session)   "
              f"after: {load()}")  # fmt: skip
        t0 = time.time()
        pool = run_batch(plan, tmp / "pool", workers=args.workers, force=True, progress=False, plots=False)
        recs = {r["name"]: r for r in pool.records}
        report(f"local pool ({args.workers} processes)", pool.seconds, base, recs, ref)
        print(f"{'':<28} workers x wall - solves: {idle(recs, t0, args.workers):.3f} s per session "
              f"(forks, results and the idle tail)   after: {load()}")  # fmt: skip
        t = time.perf_counter()
        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:  # fmt: skip
            started = time.perf_counter() - t
            t0 = time.time()
            dask = run_batch(plan, tmp / "dask", scheduler=cluster.scheduler_address, force=True, progress=False,
                             plots=False)  # fmt: skip
        recs = {r["name"]: r for r in dask.records}
        report(f"Dask LocalCluster ({args.workers} workers)", dask.seconds, base, recs, ref)
        print(f"{'':<28} overhead per session {overhead(recs, t0):.3f} s (worker imports, dispatch, result; "
              f"target < 0.5 s); workers x wall - solves: {idle(recs, t0, args.workers):.3f} s per session; "
              f"cluster start {started:.1f} s (not counted)   after: {load()}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
