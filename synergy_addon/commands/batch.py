"""``synergy batch PLAN --out DIR``: many solves, in parallel, into one table.

PLAN (TOML or CSV, docs/batch.md) lists sessions, each a solve config with
optional overrides, and an optional sweep crossed with every session. Each
session is solved by a worker exactly as ``synergy solve`` would, into
``DIR/sessions/NAME``; ``DIR/batch.csv`` (and ``batch.parquet`` with pyarrow)
has a row per session, stage and DoF. Sessions already solved with the same
config and inputs are skipped (``--force`` solves them again). Local process
pool by default; ``--scheduler`` runs on a Dask cluster. The exit status is
1 when a session failed (the table and the summary say which and why).
"""

from __future__ import annotations

import argparse

NAME = "batch"
HELP = "Solve many sessions (subjects, trials, N, seeds) in parallel from a plan; one table of r^2."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plan", help="the plan: TOML with [[session]] tables and an optional [sweep], or CSV")
    parser.add_argument("--out", required=True, help="the batch folder (sessions/, batch.csv)")
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS|FILE",
        help="run on a Dask cluster: its scheduler address (tcp://HOST:8786) or scheduler file "
        "(default: a local process pool)",
    )
    parser.add_argument("--workers", type=int, help="local processes at a time (default: the usable cores)")
    parser.add_argument("--force", action="store_true", help="solve every session again, even if up to date")
    parser.add_argument("--no-plots", action="store_true", help="skip each session's PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from ..batch import print_summary, run_batch
    from ..errors import InputError

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}", field="--workers")
    if args.scheduler and args.workers:
        raise InputError(
            "--workers is for the local pool; a Dask cluster has its own workers", field="--workers"
        )
    result = run_batch(
        args.plan,
        args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        force=args.force,
        plots=False if args.no_plots else None,
        progress=not args.quiet,
    )
    print_summary(result)
    return 1 if result.names("failed") else 0
