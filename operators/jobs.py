"""The job runner: long solver work off Blender's main thread.

A :class:`Job` runs ``work(progress, cancel)`` in a worker thread. The worker
never touches bpy; it sends typed messages (progress, warning, result, error,
done) through a queue. The main thread drains that queue in short slices
(:meth:`Job.poll`, at most ``max_s`` seconds each) from a modal operator's
timer, writes to bpy there, and runs one cleanup on every exit path.

:class:`JobOperator` is the operator mixin: ``invoke`` (a button, a menu)
starts the worker and a modal timer, Esc or the Cancel button sets the
:class:`~synergy_addon.progress.CancelToken`; ``execute`` (scripts,
``blender --background``, where timers do not fire while a script blocks)
runs the same work synchronously to the end. Either way the scene is written
only by ``apply`` on the main thread, after the work succeeded, so a failed or
cancelled run changes nothing.

The solver's log records of the worker (at the preferences' Log level, see
``preferences``) go to the console as any others; while the job runs, the last
one of INFO or above is also the job's ``note``, shown under the progress bar.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import bpy

from ..synergy_addon.errors import Cancelled, SynergyError
from ..synergy_addon.logs import ROOT
from ..synergy_addon.outputs_process import route_mujoco_log
from ..synergy_addon.progress import CancelToken
from .safety import IdleOperator, error_sentence, refuse, set_message, transaction

__all__ = ["Job", "JobOperator", "Message", "active_job", "cancel_active", "error_sentence"]

Work = Callable[[Callable[[float, str], None], CancelToken], Any]


@dataclass
class Message:
    """One message from the worker: kind is progress, note, warning, result, error or done."""

    kind: str
    fraction: float = 0.0
    stage: str = ""
    value: Any = None


class _NoteHandler(logging.Handler):
    """Sends the log records of one thread (INFO and above) to its job's queue as notes."""

    def __init__(self, job: Job) -> None:
        super().__init__(logging.INFO)
        self.job, self.thread = job, threading.get_ident()

    def emit(self, record: logging.LogRecord) -> None:
        # MuJoCo's own warnings come from candidates a search rejects anyway: console only
        if record.thread != self.thread or record.name == "synergy_addon.mujoco":
            return
        try:
            self.job.queue.put(Message("note", stage=record.getMessage()))
        except Exception:  # a bad format in a record must not stop the work
            self.handleError(record)


class Job:
    """One piece of solver work running in a worker thread."""

    def __init__(self, name: str, work: Work) -> None:
        self.name = name
        self.work = work
        self.cancel_token = CancelToken()
        self.queue: queue.Queue[Message] = queue.Queue()
        self.fraction = 0.0
        self.stage = name
        self.note = ""
        self.result: Any = None
        self.error: BaseException | None = None
        self.warnings: list[str] = []
        self.done = False
        self._thread: threading.Thread | None = None

    # worker side -----------------------------------------------------------
    def _progress(self, fraction: float, stage: str) -> None:
        self.queue.put(Message("progress", float(fraction), str(stage)))

    def _run(self) -> None:
        # Only beside a front end's handler (the preferences'): a lone handler would stop
        # Python's last-resort one from showing warnings when none is set.
        route_mujoco_log()  # MuJoCo's warnings to the log, not a MUJOCO_LOG.TXT in Blender's folder
        tree, note = logging.getLogger(ROOT), _NoteHandler(self)
        if tree.handlers:
            tree.addHandler(note)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                value = self.work(self._progress, self.cancel_token)
            for w in caught:
                self.queue.put(Message("warning", value=str(w.message)))
            self.queue.put(Message("result", value=value))
        except BaseException as exc:  # every failure reaches the main thread as a message
            if not isinstance(exc, SynergyError):
                exc.traceback_text = traceback.format_exc()  # type: ignore[attr-defined]
            self.queue.put(Message("error", value=exc))
        finally:
            tree.removeHandler(note)
            self.queue.put(Message("done"))

    def start(self) -> Job:
        self._thread = threading.Thread(target=self._run, name=f"synergy-{self.name}", daemon=True)
        self._thread.start()
        return self

    def run_sync(self, progress: Callable[[float, str], None] | None = None) -> Job:
        """Run in the calling thread (background mode); messages are drained at the end."""
        if progress is not None:
            user_progress, queue_progress = progress, self._progress

            def forward(fraction: float, stage: str) -> None:
                user_progress(fraction, stage)
                queue_progress(fraction, stage)

            self._progress = forward  # type: ignore[method-assign]
        self._run()
        self.poll(max_s=float("inf"))
        return self

    # main-thread side ------------------------------------------------------
    def cancel(self) -> None:
        self.cancel_token.cancel()

    def poll(self, max_s: float = 0.02) -> bool:
        """Take messages for at most ``max_s`` seconds; True once the job is done."""
        t0 = time.perf_counter()
        while not self.done:
            try:
                msg = self.queue.get_nowait()
            except queue.Empty:
                break
            if msg.kind == "progress":
                self.fraction, self.stage = msg.fraction, msg.stage
            elif msg.kind == "note":
                self.note = msg.stage
            elif msg.kind == "warning":
                self.warnings.append(msg.value)
            elif msg.kind == "result":
                self.result = msg.value
            elif msg.kind == "error":
                self.error = msg.value
            elif msg.kind == "done":
                self.done = True
            if time.perf_counter() - t0 > max_s:
                break
        return self.done

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def cancelled(self) -> bool:
        return isinstance(self.error, Cancelled)


# One job at a time: solver work is CPU-bound and the panels show one bar.
_active: Job | None = None


def active_job() -> Job | None:
    return _active


def cancel_active() -> bool:
    """Ask the running job to stop; False when nothing runs."""
    if _active is None:
        return False
    _active.cancel()
    return True


def _set_job_state(context, job: Job | None) -> None:
    state = getattr(context.window_manager, "synergy_job", None)
    if state is None:
        return
    if job is None:
        state.running, state.progress, state.stage, state.operator = False, 0.0, "", ""
        state.note = ""
    else:
        state.running, state.progress, state.stage, state.operator = True, job.fraction, job.stage, job.name
        state.note = job.note


class JobOperator(IdleOperator):
    """Mixin for operators whose work is long (waiting, like any IdleOperator, for a running job).

    Subclasses implement:
      * ``prepare(context) -> work`` on the main thread: read properties,
        build the plain settings object, return ``work(progress, cancel)``
        (which must not touch bpy). Raise SynergyError for bad settings.
      * ``apply(context, result)`` on the main thread: write the result into
        the scene. Called only when the work succeeded.
    """

    job_name = "Synergy"
    _job: Job | None = None
    _timer = None

    def prepare(self, context) -> Work:  # pragma: no cover - abstract
        raise NotImplementedError

    def apply(self, context, result: Any) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _finish(self, context, job: Job) -> set[str]:
        """Report and apply; the one place both paths end (main thread).

        ``apply`` runs in a :func:`~.safety.transaction`: if it fails, the scene
        is put back as it was and the failure is one report sentence.
        """
        for text in job.warnings:
            self.report({"WARNING"}, text)
        if job.error is not None:
            if job.cancelled:
                return refuse(self, context, f"{self.job_name}: cancelled; the scene is unchanged", "WARNING")
            if not isinstance(job.error, SynergyError):
                print(getattr(job.error, "traceback_text", ""))
            return refuse(self, context, error_sentence(job.error))
        try:
            with transaction(getattr(context, "scene", None)):
                self.apply(context, job.result)
        except Exception as exc:  # the scene is back as it was; the user reads one sentence
            if not isinstance(exc, SynergyError):
                traceback.print_exc()
            return refuse(self, context, error_sentence(exc))
        return {"FINISHED"}

    def _prepare_or_report(self, context) -> Work | None:
        set_message(context, "")
        if _active is not None and not _active.done:
            refuse(self, context, f"'{_active.name}' is still running; wait for it or press Cancel")
            return None
        try:
            return self.prepare(context)
        except Exception as exc:  # bad settings: one sentence, nothing started
            if not isinstance(exc, SynergyError):
                traceback.print_exc()
            refuse(self, context, error_sentence(exc))
            return None

    def execute(self, context) -> set[str]:
        global _active
        work = self._prepare_or_report(context)
        if work is None:
            return {"CANCELLED"}
        job = Job(self.job_name, work)
        wm = context.window_manager
        _active = job
        wm.progress_begin(0.0, 1.0)
        try:
            job.run_sync(progress=lambda f, s: wm.progress_update(f))
            return self._finish(context, job)
        finally:
            wm.progress_end()
            _active = None
            _set_job_state(context, None)

    def invoke(self, context, event) -> set[str]:
        if bpy.app.background or context.window is None:
            return self.execute(context)
        return self.start_modal(context)

    def start_modal(self, context) -> set[str]:
        """Start the worker and the modal timer that drains its queue (UI path)."""
        global _active
        work = self._prepare_or_report(context)
        if work is None:
            return {"CANCELLED"}
        self._job = _active = Job(self.job_name, work).start()
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        self._timer = wm.event_timer_add(0.05, window=context.window)
        wm.modal_handler_add(self)
        _set_job_state(context, self._job)
        return {"RUNNING_MODAL"}

    def _cleanup(self, context) -> None:
        global _active
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        if _active is self._job:
            _active = None
        _set_job_state(context, None)
        for area in context.screen.areas if context.screen else ():
            area.tag_redraw()

    def modal(self, context, event) -> set[str]:
        job = self._job
        if job is None:
            return {"CANCELLED"}
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel()
            return {"RUNNING_MODAL"}  # consumed; the next timer tick finishes the cleanup
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        finished = False
        try:
            done = job.poll(max_s=0.02)
            context.window_manager.progress_update(job.fraction)
            _set_job_state(context, job)
            for area in context.screen.areas if context.screen else ():
                if area.type == "VIEW_3D":
                    area.tag_redraw()
            if not done:
                return {"RUNNING_MODAL"}
            finished = True
            return self._finish(context, job)
        except BaseException:
            finished = True
            job.cancel()
            raise
        finally:
            if finished:
                self._cleanup(context)
