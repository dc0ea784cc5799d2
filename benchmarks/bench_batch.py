"""Benchmark of ``synergy batch``: one after another, the local pool, and a Dask LocalCluster.

12 sessions of the bundled (generated) throwing sample: N = 2 and 3 crossed
with seeds 0 to 5. The solve budget is cut so the whole benchmark takes a few
minutes (stages raw + parameters with at most ``--evaluations`` simulations
and ``--iterations`` iterations; the C(t) stage is left out), and stated in
the output.

Printed: the machine's load average before and after each part; the wall
time of the 12 solves

* one after another in this process (the reference for the results), with
  the solver's default rollout threads (up to 2) and again with 1, which
  shows how much of a second core one solve already uses;
* one after another as a lab runs them today without ``synergy batch``: a
  shell loop of ``python -m synergy_addon solve CONFIG`` processes, one per
  session (each pays the start-up and the imports), on configs written from
  the plan;
* on the local pool (``--workers``) and on a ``dask.distributed.LocalCluster``
  of as many single-threaded workers started here;

the speed-up of the pool and the cluster over both ways of one after
another, and the ceiling over the in-process one (workers x its time / the
1-thread time: what perfect packing of 1-thread sessions on the cores would
give); the largest difference of any r^2 or VAF from the serial run; the overhead
per session (time a worker spent outside the sessions' own solves: its
start, imports, dispatch and the return of the result, summed and divided
by the sessions; beside it workers x wall minus the solves, which adds the
idle tail when fewer sessions than workers are left); and the peak memory
(RSS) of each worker process.

    .venv/bin/python benchmarks/bench_batch.py [--evaluations 300] [--iterations 10] [--workers 2]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from dataclasses import replace  # noqa: E402

from synergy_addon.batch import load_plan, run_batch  # noqa: E402
from synergy_addon.batch.runner import prepare  # noqa: E402
from synergy_addon.batch.session import run_session  # noqa: E402
from synergy_addon.character.rollouts import THREADS_ENV  # noqa: E402
from synergy_addon.config import save_config  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
THROWING = REPO / "samples" / "configs" / "throwing.toml"


def solver_digest() -> str:
    """A hash of the solver's source files: processes started later import what is on disk then."""
    h = hashlib.sha256()
    for path in sorted((REPO / "synergy_addon").rglob("*.py")):
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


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


def serial(plan_path: Path, out: Path, threads: int | None = None) -> tuple[float, dict]:
    """The sessions one after another in this process (the same task, no pool).

    ``threads``: rollout threads of each session (None: the solver's default).
    """
    plan = load_plan(plan_path)
    (out / "sessions").mkdir(parents=True)
    specs, _ = prepare(plan, out, force=True, plots=False)
    t = time.perf_counter()
    records = {s.name: run_session(replace(s, threads=threads)) for s in specs}
    return time.perf_counter() - t, records


def shell_loop(plan_path: Path, out: Path) -> tuple[float, dict]:
    """The sessions as a lab runs them without the batch: one ``python -m synergy_addon solve`` after another.

    Each session's config (the plan's overrides applied) is written with
    ``save_config``; one shell runs the loop, in this machine's plain
    environment (no SYNERGY_THREADS, BLAS as it comes). Returns the wall
    time and ``{session: {"rows": [...]}}`` read back from each results.json.
    """
    plan = load_plan(plan_path)
    (out / "configs").mkdir(parents=True)
    for s in plan.sessions:
        save_config(s.config, out / "configs" / f"{s.name}.toml")
    loop = (
        'for c in "$1"/configs/*.toml; do n=$(basename "$c" .toml); '
        '"$2" -m synergy_addon solve "$c" --out "$1/sessions/$n" --no-plots --quiet || exit 1; done'
    )
    env = {k: v for k, v in os.environ.items() if k != THREADS_ENV}
    t = time.perf_counter()
    done = subprocess.run(["bash", "-c", loop, "loop", str(out), sys.executable], cwd=REPO, env=env,
                          capture_output=True, text=True)  # fmt: skip
    wall = time.perf_counter() - t
    if done.returncode:
        raise SystemExit(f"the shell loop failed:\n{done.stderr[-2000:]}")
    records = {}
    for s in plan.sessions:
        doc = json.loads((out / "sessions" / s.name / "results.json").read_text(encoding="utf-8"))
        records[s.name] = {"rows": [{"session": s.name, "stage": stage, "dof": dof, "r2": r2, "vaf": doc["vaf"]}
                                    for stage, by_dof in doc["r2"].items() for dof, r2 in by_dof.items()]}  # fmt: skip
    return wall, records


def values(records: dict) -> dict:
    return {(r["session"], r["stage"], r["dof"], k): r[k] for rec in records.values() for r in rec["rows"]
            for k in ("r2", "vaf")}  # fmt: skip


def max_difference(a: dict, b: dict) -> float:
    va, vb = values(a), values(b)
    if va.keys() != vb.keys():
        return float("inf")
    return max(abs(va[k] - vb[k]) for k in va)


def worst(a: dict, b: dict) -> str:
    """Where the largest difference is (session, stage, DoF, value), for a line that reports one."""
    va, vb = values(a), values(b)
    if va.keys() != vb.keys() or not va:
        return "different sessions or rows"
    key = max(va, key=lambda k: abs(va[k] - vb[k]))
    return f"{'/'.join(map(str, key))}: {va[key]!r} against {vb[key]!r}"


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


def report(name: str, wall: float, bases: dict[str, float], records: dict, reference: dict) -> None:
    rss = {}
    for r in records.values():
        rss[r["pid"]] = max(rss.get(r["pid"], 0.0), r["peak_rss_mb"])
    failed = [r["name"] for r in records.values() if r["status"] != "ok"]
    cpu = sum(r["cpu_s"] for r in records.values()) / len(records)
    threads = sorted({r.get("threads") for r in records.values()}, key=str)
    speedups = ", ".join(f"{base / wall:4.2f}x over {label}" for label, base in bases.items())
    print(f"{name:<34} {wall:7.1f} s   speed-up {speedups}")
    diff = max_difference(records, reference)
    print(f"{'':<34} max |d r^2, d VAF| vs in-process serial {diff:.1e}   "
          f"failed {len(failed)}   rollout threads per session {threads}")  # fmt: skip
    if diff > 1e-9:
        print(f"{'':<34} largest at {worst(records, reference)}")
    print(f"{'':<34} CPU {cpu:.2f} s per session; peak RSS per worker process: max {max(rss.values()):.0f} MB "
          f"over {len(rss)} processes")  # fmt: skip


def baselines(plan: Path, tmp: Path, n: int, workers: int) -> tuple[dict, dict]:
    """The three ways of one after another; returns ({label: wall}, the in-process records)."""
    base, ref = serial(plan, tmp / "serial")
    cpu = sum(r["cpu_s"] for r in ref.values()) / n
    threads = sorted({r["threads"] for r in ref.values()})
    print(f"{'one after another, in-process':<34} {base:7.1f} s   ({base / n:.2f} s, CPU {cpu:.2f} s per session: "
          f"{cpu * n / base:.2f} cores busy; rollout threads {threads})   after: {load()}")  # fmt: skip
    one, ref1 = serial(plan, tmp / "serial1", threads=1)
    cpu1 = sum(r["cpu_s"] for r in ref1.values()) / n
    print(f"{'  the same, 1 rollout thread':<34} {one:7.1f} s   ({one / n:.2f} s, CPU {cpu1:.2f} s per session)   "
          f"max |d| vs default threads {max_difference(ref1, ref):.1e}   after: {load()}")  # fmt: skip
    print(f"{'':<34} ceiling of {workers} 1-thread workers over in-process serial: "
          f"{workers} x {base:.1f} / {one:.1f} = {workers * base / one:.2f}x")  # fmt: skip
    loop, loop_recs = shell_loop(plan, tmp / "loop")
    diff = max_difference(loop_recs, ref)
    print(f"{'one after another, shell loop':<34} {loop:7.1f} s   ({loop / n:.2f} s per session: "
          f"python -m synergy_addon solve, start-up included)   max |d| vs in-process "
          f"{diff:.1e} (BLAS threads as they come)   after: {load()}")  # fmt: skip
    if diff > 1e-9:
        print(f"{'':<34} largest at {worst(loop_recs, ref)}")
    return {"in-process serial": base, "shell loop": loop}, ref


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
        digest = solver_digest()
        print(f"before: {load()}; solver source {digest}")
        bases, ref = baselines(plan, tmp, n, args.workers)
        t0 = time.time()
        pool = run_batch(plan, tmp / "pool", workers=args.workers, force=True, progress=False, plots=False)
        recs = {r["name"]: r for r in pool.records}
        report(f"local pool ({args.workers} processes)", pool.seconds, bases, recs, ref)
        print(f"{'':<34} workers x wall - solves: {idle(recs, t0, args.workers):.3f} s per session "
              f"(forks, results and the idle tail)   after: {load()}")  # fmt: skip
        t = time.perf_counter()
        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:  # fmt: skip
            started = time.perf_counter() - t
            t0 = time.time()
            dask = run_batch(plan, tmp / "dask", scheduler=cluster.scheduler_address, force=True, progress=False,
                             plots=False)  # fmt: skip
        recs = {r["name"]: r for r in dask.records}
        report(f"Dask LocalCluster ({args.workers} workers)", dask.seconds, bases, recs, ref)
        print(f"{'':<34} overhead per session {overhead(recs, t0):.3f} s (worker imports, dispatch, result; "
              f"target < 0.5 s); workers x wall - solves: {idle(recs, t0, args.workers):.3f} s per session; "
              f"cluster start {started:.1f} s (not counted)   after: {load()}")  # fmt: skip
    if solver_digest() != digest:
        print("the solver's source files changed during the benchmark: processes started after the change "
              "(the shell loop, the Dask workers) ran other code; run it again on a copy of the tree")  # fmt: skip
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
