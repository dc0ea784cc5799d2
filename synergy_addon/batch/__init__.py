"""Many sessions (subjects, trials, numbers of synergies, seeds) solved in parallel.

``synergy batch PLAN --out DIR`` (docs/batch.md): a plan lists sessions
(a solve config each, with optional overrides) and an optional sweep crossed
with every session; each session is solved in its own worker through the
same code path as ``synergy solve`` and written to ``DIR/sessions/NAME``;
one table ``DIR/batch.csv`` holds r^2 per session, stage and DoF. Workers
are a local process pool by default or a Dask distributed cluster.

Public API:

* :func:`load_plan(path) -> Plan` (:mod:`.plan`)
* :func:`run_batch(plan, out_dir, scheduler=None, workers=None, force=False) -> BatchResult` (:mod:`.runner`)
* :func:`run_session(spec) -> dict`, the per-session task (:mod:`.session`)
* :data:`COLUMNS`, :func:`read_table` (:mod:`.table`)
* :func:`write_batch_report(out_dir) -> list[Path]`, the summary figures (:mod:`.summary`)
"""

from .plan import Plan, Session, load_plan
from .runner import BatchResult, print_summary, run_batch
from .session import SessionSpec, run_session
from .table import COLUMNS, read_table

__all__ = [
    "COLUMNS",
    "BatchResult",
    "Plan",
    "Session",
    "SessionSpec",
    "load_plan",
    "print_summary",
    "read_table",
    "run_batch",
    "run_session",
]
