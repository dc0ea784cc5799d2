"""outputs.py: atomic files and folders, the manifest, the lock, cleanup after SIGTERM and kill -9."""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from synergy_addon import outputs
from synergy_addon.errors import InputError, OutputError

REPO = Path(__file__).resolve().parents[1]


def _stray(folder: Path) -> list[str]:
    marks = (".synergy-tmp-", ".synergy-old-", ".synergy-lock")
    return sorted(p.name for p in folder.iterdir() if any(m in p.name for m in marks))


def _write(out: Path, files: dict[str, str], **kw) -> Path:
    with outputs.OutputFolder(out, command="test", **kw) as f:
        for name, text in files.items():
            (f.tmp / name).write_text(text)
    return f.path


def test_atomic_file_and_failure_leaves_nothing(tmp_path, monkeypatch):
    target = tmp_path / "a.txt"
    outputs.write_text_atomic(target, "one")
    assert target.read_text() == "one" and _stray(tmp_path) == []
    real = os.replace

    def full_disk(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(OutputError, match="No space left on device.*nothing was written") as err:
        outputs.write_text_atomic(target, "two")
    assert str(tmp_path) in str(err.value)
    monkeypatch.setattr(os, "replace", real)
    assert target.read_text() == "one" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]
    with pytest.raises(OutputError, match="does not exist"):
        outputs.write_text_atomic(tmp_path / "no" / "b.txt", "x")


def test_folder_new_then_replaced_with_manifest(tmp_path):
    out = _write(tmp_path / "res", {"a.csv": "1", "b.csv": "2"})
    doc = outputs.read_manifest(out)
    assert doc["files"] == ["a.csv", "b.csv"] and doc["command"] == "test"
    # without permission a non-empty folder is refused before anything is written
    with pytest.raises(OutputError, match="not empty.*--overwrite"):
        _write(out, {"a.csv": "3"})
    # replacing: b.csv (ours, not written again) goes, a.csv is new
    _write(out, {"a.csv": "3"}, existing="replace")
    assert sorted(p.name for p in out.iterdir()) == [".synergy-outputs.json", "a.csv"]
    assert (out / "a.csv").read_text() == "3" and _stray(tmp_path) == []


def test_overwrite_keeps_files_this_tool_did_not_write(tmp_path):
    out = _write(tmp_path / "res", {"a.csv": "1", "old.png": "p"})
    (out / "notes.txt").write_text("mine")
    _write(out, {"a.csv": "2"}, existing="replace")
    assert (out / "notes.txt").read_text() == "mine"  # unrelated: untouched
    assert not (out / "old.png").exists()  # ours, not written again: removed
    assert (out / "a.csv").read_text() == "2"
    assert outputs.read_manifest(out)["files"] == ["a.csv"]
    # a new output named like a file this tool did not write is refused, the file kept
    with pytest.raises(OutputError, match="'notes.txt', which this tool did not write"):
        _write(out, {"a.csv": "3", "notes.txt": "new"}, existing="replace")
    assert (out / "notes.txt").read_text() == "mine" and (out / "a.csv").read_text() == "2"
    assert _stray(tmp_path) == [] and _stray(out) == []


def test_failure_inside_leaves_no_folder(tmp_path):
    out = tmp_path / "deep" / "er" / "res"
    with pytest.raises(RuntimeError):
        with outputs.OutputFolder(out, command="test") as f:
            (f.tmp / "a.csv").write_text("1")
            raise RuntimeError("computation failed")
    assert list(tmp_path.iterdir()) == []  # not even the parents it created


def test_writability_and_free_space_checked_first(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="is a file"):
        outputs.check_writable(blocker / "out")
    assert outputs.check_writable(tmp_path / "new", need_bytes=1) == (tmp_path / "new").resolve()
    # negative control: the same call with a crippled margin is refused with the figures
    monkeypatch.setattr(outputs, "SPACE_MARGIN", 10**18)
    with pytest.raises(OutputError, match=r"MiB free and this run writes about"):
        outputs.check_writable(tmp_path / "new", need_bytes=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.skipif(os.name == "nt" or not Path("/sys").is_dir(), reason="needs a read-only /sys")
def test_unwritable_folder_is_refused_before_the_work():
    with pytest.raises(OutputError, match="cannot write in '/sys'"):
        outputs.check_writable("/sys/synergy-test-out")


HOLDER = """
import sys, time
from synergy_addon import outputs
outputs.install_signal_handlers()
with outputs.OutputFolder(sys.argv[1], command="holder") as f:
    (f.tmp / "a.csv").write_text("partial")
    print("ready", flush=True)
    time.sleep(60)
"""


def _holder(out: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(out)], stdout=subprocess.PIPE, text=True, env=env
    )
    assert proc.stdout.readline().strip() == "ready"
    return proc


@pytest.mark.skipif(os.name == "nt", reason="POSIX signals")
def test_lock_then_kill_9_is_cleaned_at_the_next_run(tmp_path):
    out = tmp_path / "res"
    proc = _holder(out)
    try:
        # a second run is refused at once and says who holds the folder
        with pytest.raises(
            OutputError, match=rf"another run is writing this folder: pid {proc.pid} .*'holder'"
        ):
            _write(out, {"a.csv": "mine"})
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    left = _stray(tmp_path)
    assert any(".synergy-tmp-" in n for n in left) and any(n.endswith(".synergy-lock") for n in left)
    _write(out, {"a.csv": "next"})  # the next run takes the stale lock and removes the temporary
    assert _stray(tmp_path) == [] and (out / "a.csv").read_text() == "next"


@pytest.mark.skipif(os.name == "nt", reason="POSIX signals")
def test_sigterm_removes_the_temporaries(tmp_path):
    out = tmp_path / "res"
    proc = _holder(out)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(10) != 0
    assert list(tmp_path.iterdir()) == []  # no folder, no temporary, no lock
    # negative control: the same run killed without a chance to clean up leaves them
    proc = _holder(out)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    assert _stray(tmp_path) != []
    # the temporary carries the dead pid, the lock names it: both cleaned by the next run in the folder
    assert len(outputs.clean_stale(tmp_path)) == 2 and _stray(tmp_path) == []


def test_add_to_folder_never_replaces_foreign_files(tmp_path):
    (tmp_path / "take.mot").write_text("the input")
    with pytest.raises(OutputError, match="'take.mot' exists and was not written by this tool"):
        outputs.add_to_folder(tmp_path, {"take.csv": b"1", "take.mot": b"2"}, command="test")
    assert (tmp_path / "take.mot").read_text() == "the input" and not (tmp_path / "take.csv").exists()
    outputs.add_to_folder(tmp_path, {"take.csv": b"1"}, command="test")
    outputs.add_to_folder(tmp_path, {"take.csv": b"2", "other.csv": b"3"}, command="test")  # ours: replaced
    assert (tmp_path / "take.csv").read_bytes() == b"2"
    assert outputs.read_manifest(tmp_path)["files"] == ["other.csv", "take.csv"]
    assert isinstance(OutputError("x"), InputError)  # the command line says it in one sentence, exit 1


UNSTABLE = """
import mujoco, sys
from synergy_addon import outputs
if sys.argv[1] == "routed":
    outputs.route_mujoco_log()
m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/><geom size="1"/></body></worldbody></mujoco>')
d = mujoco.MjData(m)
d.qvel[:] = 1e300
mujoco.mj_step(m, d)
print(len(outputs.mujoco_messages))
"""


def test_mujoco_log_never_lands_in_the_working_directory(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    routed, plain = tmp_path / "routed", tmp_path / "plain"
    for folder in (routed, plain):
        folder.mkdir()
        done = subprocess.run([sys.executable, "-c", UNSTABLE, folder.name], cwd=folder, env=env,
                              capture_output=True, text=True, timeout=60)  # fmt: skip
        assert done.returncode == 0, done.stderr
        if folder is routed:
            assert done.stdout.strip() == "1" and "MuJoCo: Nan, Inf or huge value" in done.stderr
    assert not (routed / "MUJOCO_LOG.TXT").exists()
    assert (plain / "MUJOCO_LOG.TXT").exists()  # negative control: MuJoCo's default


def test_manifest_is_json_with_version(tmp_path):
    out = _write(tmp_path / "res", {"a.csv": "1"})
    doc = json.loads((out / outputs.MANIFEST).read_text())
    assert doc["tool"] == "synergy_addon" and doc["version"] and doc["files"] == ["a.csv"]


def test_add_to_folder_on_a_full_disk_leaves_no_folder(tmp_path, monkeypatch):
    real = os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OutputError, match="No space left on device"):
        outputs.add_to_folder(tmp_path / "motion_out", {"a.mot": b"1", "a.csv": b"2"}, command="test")
    monkeypatch.setattr(os, "fsync", real)
    assert list(tmp_path.iterdir()) == []  # no empty folder, no temporary, no lock


def test_register_outputs_adds_to_the_manifest(tmp_path):
    out = _write(tmp_path / "res", {"a.csv": "1"})
    (out / "summary.csv").write_text("2")
    outputs.register_outputs(out, ["summary.csv"])
    assert outputs.read_manifest(out)["files"] == ["a.csv", "summary.csv"]
    _write(out, {"a.csv": "3"}, existing="replace")  # now ours: removed when not written again
    assert not (out / "summary.csv").exists()


def test_a_refused_folder_releases_its_lock(tmp_path):
    out = _write(tmp_path / "res", {"a.csv": "1"})
    with pytest.raises(OutputError, match="not empty"):
        _write(out, {"a.csv": "2"})
    assert _stray(tmp_path) == [] and not outputs._held


def test_results_of_an_earlier_version_count_as_ours(tmp_path):
    old = tmp_path / "res"
    old.mkdir()
    (old / "results.json").write_text(json.dumps({"files": ["q.csv", "results.json"]}))
    (old / "q.csv").write_text("old")
    (old / "thesis.tex").write_text("mine")
    _write(old, {"q.csv": "new", "results.json": "{}"}, existing="replace")
    assert (old / "q.csv").read_text() == "new" and (old / "thesis.tex").read_text() == "mine"
    # negative control: a folder without either file has nothing of ours
    other = tmp_path / "other"
    other.mkdir()
    (other / "q.csv").write_text("theirs")
    with pytest.raises(OutputError, match="'q.csv', which this tool did not write"):
        _write(other, {"q.csv": "new"}, existing="replace")


def test_replace_folder_swaps_whole_folders_and_puts_the_old_one_back_on_failure(tmp_path, monkeypatch):
    from synergy_addon import outputs_files

    final, old = tmp_path / "out", tmp_path / ".out.old"
    for name, text in (("new", "2"), ("out", "1")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "a.txt").write_text(text)
    outputs_files.replace_folder(tmp_path / "new", final, old)
    assert (final / "a.txt").read_text() == "2" and not old.exists() and not (tmp_path / "new").exists()
    # the second rename fails: the old folder is back where it was, whole
    (tmp_path / "newer").mkdir()
    (tmp_path / "newer" / "a.txt").write_text("3")
    real, calls = os.replace, []

    def failing(src, dst):
        calls.append(src)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        real(src, dst)

    monkeypatch.setattr(outputs_files.os, "replace", failing)
    with pytest.raises(OSError):
        outputs_files.replace_folder(tmp_path / "newer", final, old)
    assert (final / "a.txt").read_text() == "2" and not old.exists()
    # when the put-back fails too, the earlier results are kept whole under a name that no
    # stale-file clean-up removes, and the error says where
    calls.clear()

    def failing_twice(src, dst):
        calls.append(src)
        if len(calls) in (2, 3):
            raise OSError(28, "No space left on device")
        real(src, dst)

    monkeypatch.setattr(outputs_files.os, "replace", failing_twice)
    with pytest.raises(OutputError, match="kept whole in") as err:
        outputs_files.replace_folder(tmp_path / "newer", final, old)
    monkeypatch.setattr(outputs_files.os, "replace", real)
    kept = tmp_path / f"out.previous-{os.getpid()}"
    assert str(kept) in str(err.value) and (kept / "a.txt").read_text() == "2"
    outputs_files.clean_stale(tmp_path)
    assert kept.is_dir() and kept not in outputs_files._live
    # negative control: a temporary of a dead run, named as the swap names its old folder, is removed
    stale = outputs_files._temp_name(final, outputs_files._OLD)
    stale.mkdir()
    dead = stale.with_name(re.sub(r"-\d+-", "-999999999-", stale.name))
    stale.rename(dead)
    outputs_files.clean_stale(tmp_path)
    assert not dead.exists()
