"""One session of a batch, run in a worker: the same solve as ``synergy solve``.

:func:`run_session` is the task a worker runs (a local pool process or a
Dask worker). It solves through :func:`synergy_addon.commands.solve.solve`
(the command's own code path) into a private temporary sibling of the
session folder, adds ``batch_session.json`` (the content hash, the table rows, the
time and memory it took) and moves the folder into place, so the session
folder is either absent, the previous complete one, or the new complete
one: a worker killed at any moment leaves no half-written session folder.
It never raises for a failed solve: the failure comes back as a record.

Each start is noted in ``OUT/sessions/.NAME.attempts`` before the solve; a
session that has already been started twice in this batch (its worker died
both times) is not started a third time, whatever the cluster's own retry
policy.

A session runs with BLAS on one thread and, when its spec says so, with a
given number of MuJoCo rollout threads (``SYNERGY_THREADS``, unless the
worker's environment sets it): sessions that run side by side share the
cores instead of each taking two. :func:`warm_up` imports what a solve needs,
so that processes forked afterwards start with it.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import importlib
import io
import json
import math
import os
import resource
import shutil
import socket
import statistics
import sys
import threading
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..character.rollouts import THREADS_ENV
from ..config import SolveConfig
from ..errors import SynergyError
from ..logs import get_logger
from ..outputs_files import replace_folder

RECORD_FILE = "batch_session.json"
RECORD_FORMAT = "synergy-control/batch-session"
MAX_STARTS = 2  # the first try and one retry
log = get_logger(__name__)

# What a solve imports on first use (about 700 modules, mostly scipy's; 1 to 2 s of CPU): imported
# before the local pool forks, every session process starts with them instead of importing them again.
SOLVE_MODULES = (
    "synergy_addon.commands.solve",
    "synergy_addon.pipeline",
    "synergy_addon.adaptation",
    "synergy_addon.adaptation.objectives",
    "synergy_addon.adaptation.parameters",
    "synergy_addon.adaptation.results",
    "synergy_addon.character.muscles",
    "synergy_addon.character.simulate",
    "synergy_addon.character.skeleton",
    "synergy_addon.io",
    "synergy_addon.io.limits",
    "synergy_addon.io.opensim",
    "synergy_addon.io.plain_csv",
    "synergy_addon.metrics",
    "synergy_addon.mocap.reader",
    "synergy_addon.report",
    "synergy_addon.synergies.channels",
    "synergy_addon.synergies.extraction",
    "synergy_addon.synergies.nmf",
    "mujoco.minimize",
    "mujoco.rollout",
    "scipy.linalg",
    "scipy.optimize",
    "threadpoolctl",
)
PLOT_MODULES = ("synergy_addon.plots", "matplotlib.figure", "matplotlib.backends.backend_agg")


@dataclass
class SessionSpec:
    """What a worker needs to solve one session (picklable, absolute paths).

    Attributes:
        name: the session's name (its folder under ``out_dir/sessions``).
        config: the solve config, overrides applied.
        out_dir: the batch folder (shared by every worker).
        hash: the session's content hash (:func:`plan.session_hash`).
        overrides: the plan's overrides (recorded beside the results).
        plots: write the PNG figures of each solve.
        threads: MuJoCo rollout threads of the session's simulators (None:
            the worker's ``SYNERGY_THREADS`` or the solver's default); a
            ``SYNERGY_THREADS`` in the worker's environment wins.
    """

    name: str
    config: SolveConfig
    out_dir: Path
    hash: str
    overrides: dict[str, Any]
    plots: bool = True
    threads: int | None = None

    @property
    def folder(self) -> Path:
        return Path(self.out_dir) / "sessions" / self.name


def _attempts_file(spec: SessionSpec) -> Path:
    return Path(spec.out_dir) / "sessions" / f".{spec.name}.attempts"


def starts(spec: SessionSpec) -> int:
    """How many times the session was started in this batch (0 when never)."""
    try:
        return len(_attempts_file(spec).read_text().splitlines())
    except OSError:
        return 0


def _note_start(spec: SessionSpec) -> int:
    path = _attempts_file(spec)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as fh:
        fh.write(f"{socket.gethostname()} {os.getpid()} {time.time():.3f}\n")
    return starts(spec)


def failed_record(spec: SessionSpec, message: str, seconds: float = float("nan"), **extra) -> dict[str, Any]:
    """The record of a session that did not finish (one row in the table)."""
    return {
        "format": RECORD_FORMAT,
        "name": spec.name,
        "status": "failed",
        "error": " ".join(str(message).split()),
        "hash": spec.hash,
        "seconds": seconds,
        "overrides": spec.overrides,
        "rows": [failed_row(spec.name, message, seconds, spec.config)],
        **extra,
    }


def failed_row(
    name: str, message: str, seconds: float = float("nan"), config: SolveConfig | None = None
) -> dict:
    n = config.synergies.n if config is not None else None
    return _row(
        name, "", "", math.nan, math.nan, math.nan, n, seconds, "failed", " ".join(str(message).split())
    )


def _row(session, stage, dof, r2, r2_val, vaf, n, seconds, status, error="") -> dict[str, Any]:
    return {
        "session": session,
        "stage": stage,
        "dof": dof,
        "r2": r2,
        "r2_validation_median": r2_val,
        "vaf": vaf,
        "n": n,
        "seconds": seconds,
        "status": status,
        "error": error,
    }


def result_rows(name: str, result, seconds: float) -> list[dict[str, Any]]:
    """Table rows of a solved session: one per stage and DoF, and per compared N.

    ``r2_validation_median`` is the median of ``result.r2_validation[stage][dof]``
    (r^2 on trials left out of the fit) where the result has it, else NaN.
    """
    validation = getattr(result, "r2_validation", None) or {}
    rows = []
    for stage, r2 in result.r2.items():
        for dof in result.dofs:
            val = validation.get(stage, {}).get(dof) or []
            finite = [float(v) for v in val if v is not None and math.isfinite(v)]
            med = float(statistics.median(finite)) if finite else math.nan
            rows.append(_row(name, stage, dof, float(r2.get(dof, math.nan)), med, float(result.vaf),
                             int(result.n_synergies), seconds, "ok"))  # fmt: skip
    for n_other, comp in sorted(getattr(result, "comparisons", {}).items()):
        for stage, r2 in comp.get("r2", {}).items():
            for dof in result.dofs:
                rows.append(_row(name, stage, dof, float(r2.get(dof, math.nan)), math.nan,
                                 float(comp.get("vaf", math.nan)), int(n_other), seconds, "ok"))  # fmt: skip
    return rows


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far, MB."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1 << 20) if sys.platform == "darwin" else peak / 1024.0


def _remove_stale(spec: SessionSpec) -> None:
    """Temporary siblings left by a worker that died while writing this session."""
    parent = spec.folder.parent
    for p in parent.glob(f".{spec.name}.partial-*"):
        shutil.rmtree(p, ignore_errors=True)


def _move_into_place(tmp: Path, final: Path) -> None:
    """Replace ``final`` by the complete folder ``tmp`` (two renames; never half a folder)."""
    replace_folder(tmp, final, final.with_name(f".{final.name}.partial-old-{os.getpid()}"))


def _solve(spec: SessionSpec, t0: float, where: dict[str, Any]) -> dict[str, Any]:
    from ..commands.solve import solve

    # A private parent for the solve's own temporaries and lock: on a shared file system,
    # workers of other hosts never clean up (or see) what this one is writing.
    private = spec.folder.with_name(f".{spec.name}.partial-{os.getpid()}")
    private.mkdir(parents=True)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result, tmp = solve(spec.config, private / "result", overwrite=True, plots=spec.plots,
                                stream=io.StringIO())  # fmt: skip
        seconds = time.perf_counter() - t0
        record = {
            "format": RECORD_FORMAT,
            "name": spec.name,
            "status": "ok",
            "error": "",
            "hash": spec.hash,
            "seconds": seconds,
            "overrides": spec.overrides,
            "config": str(spec.config.source or ""),
            "warnings": sorted({str(w.message) for w in caught}),
            "rows": result_rows(spec.name, result, seconds),
            **where,
            "peak_rss_mb": peak_rss_mb(),
        }
        _write_json(Path(tmp) / RECORD_FILE, record)
        _list_in_manifest(Path(tmp), RECORD_FILE)
        _move_into_place(Path(tmp), spec.folder)
        return record
    finally:
        shutil.rmtree(private, ignore_errors=True)


def _list_in_manifest(folder: Path, name: str) -> None:
    """Add ``name`` to the folder's list of files this tool wrote (outputs.MANIFEST)."""
    from ..outputs import MANIFEST, read_manifest

    doc = read_manifest(folder)
    if doc is not None:
        doc["files"] = sorted(set(doc["files"]) | {name})
        (folder / MANIFEST).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


def _write_json(path: Path, doc: dict) -> None:
    from ..report import _clean

    path.write_text(json.dumps(_clean(doc), indent=1) + "\n", encoding="utf-8")


def one_blas_thread():
    """Limit every loaded BLAS/LAPACK to one thread for the session (a no-op without threadpoolctl).

    The number of BLAS threads changes the rounding of matrix products, which
    the optimisers carry into r^2 (up to 1e-5): pinned to one, a session gives
    the same numbers in a forked pool process, on a Dask worker (whose nanny
    starts it with one BLAS thread) and one after another; one thread per
    session is also what a pool of one session per core wants.
    """
    try:
        import scipy.linalg  # noqa: F401 - load scipy's own OpenBLAS now, so the limit reaches it too
        import scipy.optimize  # noqa: F401
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def warm_up(plots: bool = False) -> list[str]:
    """Import the modules a solve needs (:data:`SOLVE_MODULES`, and the plots'); returns those missing.

    Only an optimisation: a module that cannot be imported here (no
    matplotlib, say) is left to the session, which reports what it lacks.
    """
    missing = []
    for name in SOLVE_MODULES + (PLOT_MODULES if plots else ()):
        try:
            importlib.import_module(name)
        except ImportError:
            missing.append(name)
    return missing


_threads_lock = threading.Lock()
_threads_users = 0


@contextlib.contextmanager
def rollout_threads(threads: int | None):
    """``SYNERGY_THREADS=threads`` while a session runs, unless the environment sets it already.

    Counted, so that sessions running in threads of one Dask worker leave it
    set until the last of them ends.
    """
    global _threads_users
    with _threads_lock:
        own = bool(threads) and (_threads_users > 0 or not os.environ.get(THREADS_ENV, "").strip())
        if own:
            _threads_users += 1
            os.environ[THREADS_ENV] = str(int(threads))
    try:
        yield
    finally:
        if own:
            with _threads_lock:
                _threads_users -= 1
                if _threads_users == 0:
                    os.environ.pop(THREADS_ENV, None)


# glibc's mallopt parameters (malloc.h)
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
ROOMY_MMAP, ROOMY_TRIM = 32 << 20, 256 << 20  # the largest mmap threshold glibc takes on 64 bits
_malloc_lock = threading.Lock()
_malloc_users = 0


def _glibc():
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return libc if hasattr(libc, "mallopt") and hasattr(libc, "malloc_trim") else None
    except OSError:
        return None


@contextlib.contextmanager
def roomy_malloc():
    """Let glibc reuse freed memory during a session where the environment told it to trim early.

    A Dask nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``,
    which also turns off glibc's sliding mmap threshold: every array over
    128 KiB is then mapped and unmapped afresh and its pages faulted in again
    (about three times the system CPU time of a solve, seen on the sample).
    For the session both thresholds are raised; after the last session of
    the process they are set back and the freed memory returned to the
    system (``malloc_trim``). Elsewhere (no such variable, not glibc) a no-op.
    """
    global _malloc_users
    trim = os.environ.get("MALLOC_TRIM_THRESHOLD_", "").strip()
    libc = _glibc() if trim.isdigit() else None
    if libc is not None:
        with _malloc_lock:
            _malloc_users += 1
            libc.mallopt(M_MMAP_THRESHOLD, ROOMY_MMAP)
            libc.mallopt(M_TRIM_THRESHOLD, ROOMY_TRIM)
    try:
        yield
    finally:
        if libc is not None:
            with _malloc_lock:
                _malloc_users -= 1
                if _malloc_users == 0:
                    mmap = os.environ.get("MALLOC_MMAP_THRESHOLD_", "").strip()
                    libc.mallopt(M_MMAP_THRESHOLD, int(mmap) if mmap.isdigit() else 128 << 10)
                    libc.mallopt(M_TRIM_THRESHOLD, int(trim))
                    libc.malloc_trim(0)


def session_threads() -> int:
    """The rollout threads a simulator made now would use."""
    from ..character.rollouts import default_threads

    return default_threads()


def run_session(spec: SessionSpec, fault: Callable[[SessionSpec, int], None] | None = None) -> dict[str, Any]:
    """Solve one session and return its record (never raises for a failed solve).

    ``fault(spec, attempt)``, when given, is called after the start is noted
    and before the solve (the tests use it to kill the worker).
    """
    started_at = time.time()
    t0 = time.perf_counter()
    attempt = _note_start(spec)
    where = {"host": socket.gethostname(), "pid": os.getpid(), "attempt": attempt, "started_at": started_at}
    if attempt > MAX_STARTS:
        return failed_record(
            spec,
            f"its worker died on both of its {MAX_STARTS} starts (killed, out of memory or crashed); "
            "the session was not started again",
            **where,
        )
    _remove_stale(spec)
    cpu0 = time.process_time()
    try:
        if fault is not None:
            fault(spec, attempt)
        with one_blas_thread(), rollout_threads(spec.threads), roomy_malloc():
            where["threads"] = session_threads()
            log.debug("session '%s' starts on %s (process %d, start %d, %d rollout threads)", spec.name,
                      where["host"], where["pid"], attempt, where["threads"])  # fmt: skip
            record = _solve(spec, t0, where)
    except SynergyError as exc:
        record = failed_record(spec, str(exc), time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - any failure is this session's, the batch goes on
        frame = traceback.extract_tb(exc.__traceback__)[-1]
        where_txt = f" (at {Path(frame.filename).name}:{frame.lineno})"
        record = failed_record(
            spec, f"internal error {type(exc).__name__}: {exc}{where_txt}", time.perf_counter() - t0
        )
    record.update(where, finished_at=time.time(), cpu_s=time.process_time() - cpu0, peak_rss_mb=peak_rss_mb())
    return record


def read_record(folder: Path) -> dict[str, Any] | None:
    """The ``batch_session.json`` of a finished session folder, or None."""
    try:
        doc = json.loads((Path(folder) / RECORD_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and doc.get("format") == RECORD_FORMAT else None
