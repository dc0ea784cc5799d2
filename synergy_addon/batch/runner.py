"""Run a plan: skip what is up to date, solve the rest in workers, write the table.

Layout of the batch folder ``OUT``:

* ``batch.json``: the expanded plan (each session's config, overrides and
  content hash) of the last run;
* ``batch.csv`` (and ``batch.parquet``): :mod:`synergy_addon.batch.table`,
  rewritten as sessions finish;
* ``sessions/NAME/``: each session's normal solve folder (results.json,
  CSVs, model.xml, figures) plus ``batch_session.json`` (hash, rows, time,
  peak memory of its worker).

A session is skipped when its folder's ``batch_session.json`` says it
finished with the same content hash (config with overrides, input file
contents, solver version); ``force`` solves everything again.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..logs import get_logger
from ..outputs import reserve, write_text_atomic
from ..progress import TerminalProgress
from .plan import Plan, load_plan, session_hash
from .session import SessionSpec, failed_record, failed_row, read_record, run_session
from .table import write_table

BATCH_FILE = "batch.json"
BATCH_FORMAT = "synergy-control/batch"
log = get_logger(__name__)


@dataclass
class BatchResult:
    """What a batch run did; ``records`` are in plan order (one per session)."""

    out_dir: Path
    records: list[dict[str, Any]]
    files: list[Path] = field(default_factory=list)
    seconds: float = 0.0

    def names(self, status: str) -> list[str]:
        """Sessions with ``status`` "ok", "failed" or "skipped" (up to date, not run)."""
        if status == "skipped":
            return [r["name"] for r in self.records if r.get("skipped")]
        return [r["name"] for r in self.records if r["status"] == status]

    @property
    def rows(self) -> list[dict[str, Any]]:
        return [row for r in self.records for row in r["rows"]]


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise InputError("the batch output path is a file; choose a folder for --out", path=out)
    if out.is_dir() and any(out.iterdir()) and not (out / BATCH_FILE).is_file():
        raise InputError(
            "the folder exists and holds no batch (no batch.json); choose a new or empty folder for --out",
            path=out,
        )


def _clean_stale(sessions_dir: Path) -> None:
    """Temporary siblings and start counts left by an earlier, interrupted run."""
    for p in sessions_dir.glob(".*"):
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)


def prepare(plan: Plan, out: Path, *, force: bool, plots: bool | None) -> tuple[list, dict[str, dict]]:
    """Specs to run, and the records already known (up to date or unreadable config) by name."""
    cache: dict = {}
    specs, known = [], {}
    for s in plan.sessions:
        if s.config is None:
            known[s.name] = {"name": s.name, "status": "failed", "error": s.error, "hash": "",
                             "overrides": s.overrides, "rows": [failed_row(s.name, s.error)]}  # fmt: skip
            continue
        digest = session_hash(s.config, cache)
        spec = SessionSpec(s.name, s.config, out, digest, dict(s.overrides),
                           s.config.output.plots if plots is None else plots)  # fmt: skip
        previous = None if force else read_record(spec.folder)
        if previous and previous.get("status") == "ok" and previous.get("hash") == digest:
            known[s.name] = {**previous, "skipped": True}
        else:
            specs.append(spec)
    return specs, known


def _write_plan(plan: Plan, out: Path, specs: list[SessionSpec], known: dict) -> None:
    hashes = {s.name: s.hash for s in specs} | {k: r.get("hash", "") for k, r in known.items()}
    doc = {
        "format": BATCH_FORMAT,
        "plan": str(plan.path),
        "sweep": plan.sweep,
        "sessions": [
            {"name": s.name, "config": str(s.config_path), "overrides": s.overrides, "hash": hashes[s.name]}
            for s in plan.sessions
        ],
    }
    write_text_atomic(out / BATCH_FILE, json.dumps(doc, indent=1, default=str) + "\n")


class _Progress:
    """sessions done, running and failed, and the time left, on one terminal line."""

    def __init__(self, total: int, enabled: bool, stream=None) -> None:
        self.total, self.done, self.failed, self.running = total, 0, 0, 0
        self.t0 = time.perf_counter()
        stream = stream or sys.stderr
        self.bar = TerminalProgress(stream=stream) if enabled and total else None
        # a log (not a terminal) gets a line when a count changes, not each time the estimate does
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self._shown = None

    def show(self) -> None:
        counts = (self.done, self.running, self.failed)
        if self.bar is None or (not self.tty and counts == self._shown):
            return
        self._shown = counts
        elapsed = time.perf_counter() - self.t0
        left = "?" if not self.done else _clock(elapsed / self.done * (self.total - self.done))
        text = (
            f"{self.done}/{self.total} done {max(self.running, 0)} running {self.failed} failed ~{left} left"
        )
        self.bar(self.done / self.total, text)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _clock(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    return f"{m // 60}:{m % 60:02d}:{s:02d}" if m >= 60 else f"{m}:{s:02d}"


def run_batch(
    plan: Plan | str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    force: bool = False,
    plots: bool | None = None,
    task: Callable[[SessionSpec], dict[str, Any]] = run_session,
    progress: bool = True,
    stream=None,
) -> BatchResult:
    """Solve every session of ``plan`` that is not up to date; returns the records and files.

    Local by default (``workers`` processes, default: the usable cores);
    ``scheduler`` (``tcp://HOST:8786`` or a scheduler file) runs the
    sessions on a Dask cluster instead. ``plots`` overrides each config's
    ``[output] plots``. ``task`` is the per-session function (default
    :func:`session.run_session`). A failed session never stops the others;
    the table says which failed and why.
    """
    plan = plan if isinstance(plan, Plan) else load_plan(plan)
    out = Path(out_dir).expanduser().resolve()
    _check_out(out)
    # one batch per folder at a time: a second run on it is refused and says who holds it
    with reserve(out, command=f"synergy batch {plan.path} --out {out}"):
        return _run(plan, out, scheduler, workers, force, plots, task, progress, stream)


def _run(plan: Plan, out: Path, scheduler, workers, force, plots, task, progress, stream) -> BatchResult:
    from .local import default_workers

    t0 = time.perf_counter()
    (out / "sessions").mkdir(parents=True, exist_ok=True)
    _clean_stale(out / "sessions")
    specs, records = prepare(plan, out, force=force, plots=plots)
    _write_plan(plan, out, specs, records)
    bar = _Progress(len(specs), progress, stream)
    workers = min(workers or default_workers(), max(len(specs), 1))
    skipped = sum(bool(r.get("skipped")) for r in records.values())
    log.info("batch of %d sessions into %s: %d to solve, %d up to date, %d with an unreadable config",
             len(plan.sessions), out, len(specs), skipped, len(records) - skipped)  # fmt: skip

    def on_tick(running: int) -> None:
        bar.running = running
        bar.show()

    def ordered() -> list[dict]:
        return [records[s.name] for s in plan.sessions if s.name in records]

    files: list[Path] = []
    try:
        runs = _records(specs, task, scheduler, workers, on_tick)
        for record in runs:
            record["received_at"] = time.time()
            records[record["name"]] = record
            bar.done += 1
            bar.running = max(bar.running - 1, 0)
            bar.failed += record["status"] != "ok"
            _log_record(record, bar.done, bar.total)
            bar.show()
            files = write_table([row for r in ordered() for row in r["rows"]], out)
    finally:
        bar.close()
    for s in specs:  # a session the backend never answered for (interrupted) is failed
        records.setdefault(s.name, failed_record(s, "the batch stopped before this session finished"))
    files = write_table([row for r in ordered() for row in r["rows"]], out)
    return BatchResult(out_dir=out, records=ordered(), files=files, seconds=time.perf_counter() - t0)


def _log_record(record: dict, done: int, total: int) -> None:
    if record["status"] == "ok":
        log.info(
            "session '%s' solved in %.1f s (%d of %d)",
            record["name"],
            record.get("seconds", 0.0),
            done,
            total,
        )
    else:
        log.info("session '%s' failed (%d of %d): %s", record["name"], done, total, record.get("error", ""))


def _records(specs, task, scheduler, workers, on_tick):
    """The records of ``specs`` from the Dask cluster at ``scheduler``, or from the local pool.

    Sessions side by side share the cores: on the pool each gets the usable
    cores divided by the workers as rollout threads (1 for 2 workers on 2
    cores, where 2 threads each would oversubscribe them); on a cluster one,
    as each Dask worker thread stands for one core (the workers'
    ``SYNERGY_THREADS`` changes that).
    """
    if not specs:
        return iter(())
    if scheduler is not None:
        from .cluster import run_cluster

        return run_cluster([replace(s, threads=1) for s in specs], task, scheduler, on_tick=on_tick)
    from .local import pool_threads, run_local
    from .session import warm_up

    # one process forked per session: each starts with the solver imported
    warm_up(plots=any(s.plots for s in specs))
    threads = pool_threads(workers)
    log.info("local pool: %d worker processes, %d rollout thread(s) per session", workers, threads)
    return run_local([replace(s, threads=threads) for s in specs], task, workers, on_tick=on_tick)


def print_summary(result: BatchResult, stream=None) -> None:
    """Counts, failures with their messages, and where the table is."""
    stream = stream or sys.stdout
    ok, failed, skipped = result.names("ok"), result.names("failed"), result.names("skipped")
    print(
        f"{len(result.records)} sessions: {len(ok)} ok ({len(skipped)} up to date, not rerun), "
        f"{len(failed)} failed, in {result.seconds:.1f} s",
        file=stream,
    )
    for r in result.records:
        if r["status"] != "ok":
            print(f"  failed {r['name']}: {r['error']}", file=stream)
    for path in result.files:
        print(f"  {path}", file=stream)
