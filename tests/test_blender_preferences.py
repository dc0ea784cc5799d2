"""The extension's preferences: the Log level sets the solver's log, shown on stderr.

One bpy subprocess: the preference's choices; enabled the way Blender enables an add-on
(an entry in the preferences, ``register()`` in a restricted context); records from the
main thread and a job's worker thread on stderr at Steps (INFO) and not at Warnings (the
negative control), the worker's last one the job's note; the saved level back after
unregister/register twice, with one console handler (a stale second handler is seen as
a doubled line, and register removes it).
"""

from __future__ import annotations

import pytest
from test_blender_support import run_blender

SCRIPT = """
import io, logging
import addon_utils
from synergy_control.operators import jobs, preferences
from synergy_control.synergy_addon import logs

tree = logging.getLogger("synergy_addon")
log = logs.get_logger("synergy_control.synergy_addon.probe")  # a solver module's name inside the extension

def ours():
    return [type(h).__name__ for h in tree.handlers if getattr(h, "synergy_console", False)]

def console(fn):
    buf, old = io.StringIO(), sys.stderr
    sys.stderr = buf
    try:
        fn()
    finally:
        sys.stderr = old
    return buf.getvalue()

def main_and_worker(tag):
    def work(progress, cancel):
        log.warning("a warning at %s", tag)
        log.info("from the worker at %s", tag)
    job = jobs.Job("probe", work)
    def both():
        log.info("from the main thread at %s", tag)
        job.start().join(10)
        job.poll(max_s=1.0)
    # the job's note: its last record at the level; the note handler gone after the job
    return [console(both), job.note, len(tree.handlers)]

rna = preferences.SynergyPreferences.bl_rna.properties["log_level"]
RESULT["items"] = [[i.identifier, i.name] for i in rna.enum_items]
RESULT["default"] = rna.default
RESULT["ids"] = [preferences.SynergyPreferences.bl_idname, addon.__package__]
RESULT["direct"] = [tree.level, ours(), preferences.saved_level()]

addon.unregister()  # the prelude registered it directly; Blender's enable imports it afresh
addon_utils.enable("synergy_control", default_set=True)
def prefs():  # fetched afresh: unregistering the class frees the old instance
    return bpy.context.preferences.addons["synergy_control"].preferences

RESULT["enabled"] = [prefs().log_level, tree.level, ours()]
RESULT["at_warning"] = main_and_worker("warning")
prefs().log_level = "info"
RESULT["at_info"] = main_and_worker("info")
RESULT["cycles"] = []
for _ in range(2):
    addon.unregister()
    gone = [ours(), tree.level, tree.propagate, len(tree.handlers)]
    addon.register()
    RESULT["cycles"].append(gone + [ours(), tree.level, prefs().log_level])
RESULT["once"] = console(lambda: log.info("after the cycles"))
tree.addHandler(preferences.ConsoleHandler())  # a stale handler (an old copy of the module)
RESULT["twice"] = console(lambda: log.info("with a stale handler"))
addon.register()
RESULT["cleaned"] = console(lambda: log.info("registered again"))
addon.unregister()
RESULT["released"] = [ours(), tree.level, tree.propagate, console(lambda: log.warning("unregistered"))]
"""


@pytest.mark.blender
def test_log_level_preference(tmp_path):
    r = run_blender(SCRIPT, tmp_path)
    assert r["items"] == [["error", "Errors"], ["warning", "Warnings"], ["info", "Steps"], ["debug", "Debug"]]
    assert r["default"] == "warning"
    assert r["ids"] == ["synergy_control", "synergy_control"]  # bl_idname is the extension's package
    assert r["direct"] == [30, ["ConsoleHandler"], "warning"]  # no preferences entry: the default
    assert r["enabled"] == ["warning", 30, ["ConsoleHandler"]]
    # negative control: at Warnings no INFO record from either thread, the warning shown
    text, note, handlers = r["at_warning"]
    assert "Synergy INFO" not in text and note == "a warning at warning" and handlers == 1, r["at_warning"]
    assert "Synergy WARNING: a warning at warning" in text, text
    text, note, handlers = r["at_info"]
    for line in ("from the main thread at info", "from the worker at info", "a warning at info"):
        level = "WARNING" if line.startswith("a warning") else "INFO"
        assert text.count(f"Synergy {level}: {line}\n") == 1, text
    assert note == "from the worker at info" and handlers == 1  # the status line's note
    for cycle in r["cycles"]:  # unregistered: the tree as it was; registered: the saved level, one handler
        assert cycle == [[], 0, True, 0, ["ConsoleHandler"], 20, "info"], r["cycles"]
    assert r["once"] == "Synergy INFO: after the cycles\n"
    # negative control of the count: a second console handler doubles the line; register removes it
    assert r["twice"] == "Synergy INFO: with a stale handler\n" * 2
    assert r["cleaned"] == "Synergy INFO: registered again\n"
    ours, level, propagate, after = r["released"]
    assert [ours, level, propagate] == [[], 0, True] and "Synergy" not in after and "unregistered" in after
