"""``synergy batch --scheduler``: the same sessions on a Dask distributed cluster.

The scheduler is given by its address (``tcp://HOST:8786``) or by a
scheduler file (``dask scheduler --scheduler-file FILE``, the usual way on
SLURM). Every session is one task running :func:`session.run_session`; the
workers must import ``synergy_addon`` (install the wheel in their
environment) and see the plan's inputs and the output folder at the same
paths (a shared file system).

A worker that dies mid-session is replaced by the cluster and the task
rescheduled; the session's own start count (``.NAME.attempts``) stops it
after two starts whatever ``distributed.scheduler.allowed-failures`` says,
and a :class:`KilledWorker` (the scheduler giving up first) is answered by
one more submission while the session has been started only once.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..logs import get_logger
from .session import MAX_STARTS, SessionSpec, failed_record, starts

log = get_logger(__name__)
ADDRESS_SCHEMES = ("tcp://", "tls://", "inproc://", "ucx://", "ws://", "wss://")


def _distributed():
    try:
        import distributed
    except ImportError:
        raise InputError(
            "--scheduler needs Dask: pip install 'synergy-control[batch]' (dask[distributed]); "
            "without --scheduler the batch runs on a local process pool"
        ) from None
    return distributed


def connect(scheduler: str, timeout_s: float = 30.0):
    """A ``distributed.Client`` for a scheduler address or scheduler file."""
    distributed = _distributed()
    try:
        if scheduler.startswith(ADDRESS_SCHEMES):
            return distributed.Client(scheduler, timeout=timeout_s)
        if Path(scheduler).is_file():
            return distributed.Client(scheduler_file=scheduler, timeout=timeout_s)
    except (OSError, TimeoutError) as exc:
        raise InputError(
            f"cannot reach the Dask scheduler ({exc}); check that it runs and the address is right",
            field="--scheduler",
        ) from None
    raise InputError(
        f"'{scheduler}' is neither a scheduler address (tcp://HOST:8786) nor an existing scheduler file",
        field="--scheduler",
    )


def _submit(client, task, spec: SessionSpec):
    # pure=False and a fresh key: a long-lived scheduler must not hand back an earlier run's result
    key = f"synergy-session-{spec.name}-{uuid.uuid4().hex[:8]}"
    return client.submit(task, spec, key=key, pure=False)


def _running(client, keys: set[str]) -> int:
    try:
        return sum(1 for ks in client.processing().values() for k in ks if k in keys)
    except Exception:  # noqa: BLE001 - the count is cosmetic; a busy scheduler may not answer
        return -1


def run_cluster(
    specs: list[SessionSpec],
    task: Callable[[SessionSpec], dict[str, Any]],
    scheduler: str,
    on_tick: Callable[[int], None] | None = None,
) -> Iterator[dict[str, Any]]:
    """Submit every session to the cluster; yield records as they finish.

    ``on_tick(running)`` is called about twice a second with the number of
    our sessions the workers are running (-1 when unknown).
    """
    distributed = _distributed()
    from distributed.scheduler import KilledWorker

    client = connect(scheduler)
    log.info("Dask scheduler %s: %d sessions submitted, one rollout thread each", scheduler, len(specs))
    try:
        futures = {_submit(client, task, s): s for s in specs}
        last_tick = 0.0
        while futures:
            try:
                done = distributed.wait(list(futures), timeout=0.5, return_when="FIRST_COMPLETED").done
            except TimeoutError:
                done = set()
            for fut in done:
                spec = futures.pop(fut)
                try:
                    yield fut.result()
                except KilledWorker as exc:
                    if starts(spec) < MAX_STARTS:
                        log.info("session '%s': the scheduler gave up on its worker (%s); submitted again",
                                 spec.name, exc)  # fmt: skip
                        futures[_submit(client, task, spec)] = spec
                    else:
                        yield failed_record(
                            spec, f"its worker died on each start ({exc})", finished_at=time.time()
                        )
                except Exception as exc:  # noqa: BLE001 - a lost task is that session's failure only
                    yield failed_record(spec, f"the cluster lost the task: {type(exc).__name__}: {exc}",
                                        finished_at=time.time())  # fmt: skip
                finally:
                    fut.release()
            now = time.monotonic()
            if on_tick is not None and now - last_tick > 0.5:
                last_tick = now
                on_tick(_running(client, {f.key for f in futures}))
    finally:
        for fut in list(futures):
            fut.cancel()
        client.close()
