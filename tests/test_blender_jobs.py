"""The job runner: worker thread, typed messages, short main-thread slices,
cancellation, errors, and the synchronous path of background mode."""

from __future__ import annotations

import pytest
from conftest import ARM_LIFTING_C3D, needs_arm_lifting
from test_blender_support import run_blender

# The worker: 40 steps of CPU work holding the GIL in small pieces (like the
# solver's loops), a progress message each and one warning.
WORK = """
import time
import warnings
from synergy_control.operators import jobs
from synergy_control.synergy_addon.errors import InputError

def work(progress, cancel, check=True):
    total = 0.0
    for i in range(40):
        if check:
            cancel.check()
        progress(i / 40, f"step {i}")
        if i == 3:
            warnings.warn("band edge lowered")
        t = time.perf_counter()
        while time.perf_counter() - t < 0.005:
            total += 1.0
    return {"total": total}
"""

# Polled in short main-thread slices until done.
POLLED = """
job = jobs.Job("test", work).start()
slices, stages = [], set()
while True:
    t = time.perf_counter()
    done = job.poll(max_s=0.02)
    slices.append(time.perf_counter() - t)
    stages.add(job.stage)
    if done:
        break
    time.sleep(0.01)
job.join()
RESULT["ok"] = {"result": job.result is not None and job.result["total"] > 0, "error": repr(job.error),
                "max_slice": max(slices), "stages": len(stages), "warnings": job.warnings}
"""

# Cancelled early; errors and crashes become one sentence.
CANCEL_AND_ERRORS = """
def cancelled(work):
    job = jobs.Job("cancel", work).start()
    time.sleep(0.03)
    job.cancel()
    while not job.poll():
        time.sleep(0.005)
    return {"cancelled": job.cancelled, "result": job.result}
RESULT["cancel"] = cancelled(work)
# negative control: a worker that never checks the token runs to its end
RESULT["cancel_unchecked"] = cancelled(lambda p, c: work(p, c, check=False))

def bad(progress, cancel):
    raise InputError("gap too long", channel="Biceps", time_s=2.31)
job = jobs.Job("bad", bad).start()
job.join()
job.poll()
RESULT["error"] = {"sentence": jobs.error_sentence(job.error), "done": job.done}

def crash(progress, cancel):
    return 1 / 0
job = jobs.Job("crash", crash).run_sync()
RESULT["crash"] = jobs.error_sentence(job.error)
"""

# invoke() in background mode runs the same operator synchronously.
BACKGROUND = """
RESULT["background"] = bpy.app.background
bpy.ops.synergy.import_emg(filepath=@C3D@)
bpy.context.scene.synergy.n_synergies = 1
RESULT["invoke"] = list(bpy.ops.synergy.extract("INVOKE_DEFAULT"))
RESULT["stored"] = "synergies" in bpy.context.scene["synergy_store"]
RESULT["active_after"] = jobs.active_job() is None
try:
    RESULT["cancel_nothing"] = list(bpy.ops.synergy.cancel_job())
except RuntimeError as exc:  # greyed out: poll() says why
    RESULT["cancel_nothing"] = str(exc)
"""


@needs_arm_lifting
@pytest.mark.blender
def test_worker_thread_messages_cancel_and_errors(tmp_path):
    background = BACKGROUND.replace("@C3D@", repr(str(ARM_LIFTING_C3D)))
    result = run_blender(WORK + POLLED + CANCEL_AND_ERRORS + background, tmp_path)
    ok = result["ok"]
    assert ok["result"] and ok["error"] == "None"
    assert ok["max_slice"] < 0.1, ok["max_slice"]
    assert ok["stages"] > 5
    assert ok["warnings"] == ["band edge lowered"]
    assert result["cancel"] == {"cancelled": True, "result": None}
    # negative control: the same check fails on a worker that ignores the token
    unchecked = result["cancel_unchecked"]
    assert unchecked != {"cancelled": True, "result": None} and unchecked["result"]["total"] > 0
    assert result["error"]["sentence"] == "channel 'Biceps', t = 2.310 s: gap too long"
    assert "ZeroDivisionError" in result["crash"]
    assert result["background"] is True
    assert result["invoke"] == ["FINISHED"] and result["stored"] and result["active_after"]
    assert "nothing is running" in result["cancel_nothing"]


@pytest.mark.blender
def test_modal_path_with_timer_events_and_escape(tmp_path):
    # The UI path (invoke -> modal timer) driven by hand: background mode has
    # no event loop, so the window manager and events are stand-ins that
    # record what the operator asks of them.
    result = run_blender(
        """
        import time
        from types import SimpleNamespace
        from synergy_control.operators import jobs

        class WM:
            def __init__(self):
                self.calls = []
                self.synergy_job = SimpleNamespace(running=False, progress=0.0, stage="", operator="")
            def __getattr__(self, name):
                return lambda *a, **k: self.calls.append(name) or "timer"

        def work(progress, cancel):
            for i in range(30):
                cancel.check()
                progress(i / 30, "busy")
                time.sleep(0.01)
            return 42

        class Op(jobs.JobOperator):
            job_name = "modal test"
            def __init__(self):
                self.reports, self.applied = [], []
            def report(self, kind, text):
                self.reports.append((sorted(kind)[0], text))
            def prepare(self, context):
                return work
            def apply(self, context, value):
                self.applied.append(value)

        def run(escape_after=None):
            ctx = SimpleNamespace(window_manager=WM(), window="win", screen=None)
            op = Op()
            states = [op.start_modal(ctx)]
            seen_running, slices, n = False, [], 0
            while states[-1] & {"RUNNING_MODAL", "PASS_THROUGH"} and n < 2000:
                n += 1
                kind = "ESC" if escape_after is not None and n == escape_after else "TIMER"
                t = time.perf_counter()
                states.append(op.modal(ctx, SimpleNamespace(type=kind, value="PRESS")))
                slices.append(time.perf_counter() - t)
                seen_running |= ctx.window_manager.synergy_job.running
                time.sleep(0.005)
            return {"final": sorted(states[-1]), "applied": op.applied, "reports": op.reports,
                    "calls": sorted(set(ctx.window_manager.calls)), "max_slice": max(slices),
                    "running_seen": seen_running, "running_after": ctx.window_manager.synergy_job.running,
                    "active_after": jobs.active_job() is None}

        RESULT["done"] = run()
        RESULT["escaped"] = run(escape_after=3)
        """,
        tmp_path,
    )
    done, esc = result["done"], result["escaped"]
    assert done["final"] == ["FINISHED"] and done["applied"] == [42]
    assert {
        "event_timer_add",
        "event_timer_remove",
        "modal_handler_add",
        "progress_begin",
        "progress_end",
    } <= set(done["calls"])
    assert done["running_seen"] and not done["running_after"] and done["active_after"]
    assert done["max_slice"] < 0.1
    assert esc["final"] == ["CANCELLED"] and esc["applied"] == []
    assert any("cancelled" in text for _, text in esc["reports"])
    assert "event_timer_remove" in esc["calls"] and esc["active_after"]
