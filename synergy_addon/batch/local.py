"""The local process pool of ``synergy batch``: one process per session, N at a time.

A fresh process per session (forked where the platform allows, so it starts
with the solver already imported) keeps sessions apart: one that crashes or
is killed takes nothing else with it, and we know which one it was. A
session whose process dies is started once more; dying again, it is recorded
as failed with the way it died.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator
from multiprocessing.connection import wait
from typing import Any

from ..errors import Terminated
from ..logs import get_logger
from .session import MAX_STARTS, SessionSpec, failed_record

log = get_logger(__name__)


def default_workers() -> int:
    """The cores this process may use (its CPU affinity where the platform has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # macOS, Windows
        return max(1, os.cpu_count() or 1)


def pool_threads(workers: int, cores: int | None = None) -> int:
    """Rollout threads per session when ``workers`` sessions share ``cores`` (default: the usable ones)."""
    return max(1, (cores or default_workers()) // max(1, workers))


def _context():
    # fork: the child has numpy, scipy and MuJoCo imported already (about a second per session saved)
    method = "fork" if sys.platform.startswith("linux") else "spawn"
    return mp.get_context(method)


def _child(conn, task: Callable[[SessionSpec], dict], spec: SessionSpec) -> None:
    try:
        conn.send(task(spec))
    except (KeyboardInterrupt, Terminated):
        sys.exit(130)  # the batch is stopping (Ctrl-C, SIGTERM): cleanup ran, no traceback per worker
    finally:
        conn.close()


def describe_exit(exitcode: int | None) -> str:
    """How a worker process ended, in words ("killed by SIGKILL", "exit code 3")."""
    if exitcode is None:
        return "still running"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


class _Running:
    def __init__(self, ctx, task, spec: SessionSpec, attempt: int) -> None:
        self.spec = spec
        self.attempt = attempt
        self.conn, child_conn = ctx.Pipe(duplex=False)
        self.process = ctx.Process(target=_child, args=(child_conn, task, spec), name=f"synergy-{spec.name}")
        self.process.start()
        child_conn.close()  # so a dead child shows as EOF here
        self.record: dict | None = None

    def collect(self) -> None:
        try:
            if self.record is None and self.conn.poll():
                self.record = self.conn.recv()
        except (EOFError, OSError):
            pass


def run_local(
    specs: list[SessionSpec],
    task: Callable[[SessionSpec], dict[str, Any]],
    workers: int,
    on_tick: Callable[[int], None] | None = None,
) -> Iterator[dict[str, Any]]:
    """Run ``task(spec)`` for every spec, ``workers`` processes at a time; yield records as they finish.

    A process that dies without a record is started once more
    (:data:`session.MAX_STARTS`); after the last start its session gets a
    failed record saying how the process ended. ``on_tick(running)`` gets
    the number of running processes when it changes. Interrupting the
    generator terminates the running processes.
    """
    ctx = _context()
    queue = deque((s, 1) for s in specs)
    running: dict[Any, _Running] = {}
    try:
        while queue or running:
            while queue and len(running) < max(1, workers):
                spec, attempt = queue.popleft()
                job = _Running(ctx, task, spec, attempt)
                log.debug(
                    "session '%s': worker process %d started (start %d)", spec.name, job.process.pid, attempt
                )
                running[job.process.sentinel] = job
            if on_tick is not None:
                on_tick(len(running))
            ready = wait(list(running) + [j.conn for j in running.values()], timeout=0.5)
            for job in list(running.values()):
                if job.conn in ready:
                    job.collect()
            for sentinel in [s for s in ready if s in running]:
                job = running.pop(sentinel)
                job.collect()
                job.process.join()
                job.conn.close()
                if job.record is not None:
                    yield job.record
                elif job.attempt < MAX_STARTS:
                    log.info("session '%s': its worker process ended without a result (%s); starting it again",
                             job.spec.name, describe_exit(job.process.exitcode))  # fmt: skip
                    queue.appendleft((job.spec, job.attempt + 1))
                else:
                    how = describe_exit(job.process.exitcode)
                    yield failed_record(
                        job.spec, f"its worker process died on both of its {MAX_STARTS} starts ({how})",
                        finished_at=time.time(),
                    )  # fmt: skip
    finally:
        for job in running.values():
            if job.process.is_alive():
                job.process.terminate()
            job.process.join()
            job.conn.close()
