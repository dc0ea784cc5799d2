"""The stored EMG recording names its file relative to the .blend, so a
project folder that moves (with its .blend and its data) still finds it."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import SAMPLES
from test_blender_support import run_blender

EMG = SAMPLES / "throwing" / "throwing.c3d"

IMPORT_AND_SAVE = """
from synergy_control.operators import recording, store
recording.MAX_STORED_SAMPLES = 0  # keep the path only: the reload must read the file
if @BROKEN@:  # the control: paths kept as given (absolute)
    recording.blend_relative = lambda path, start=None: path
blend = @BLEND@
bpy.ops.wm.save_as_mainfile(filepath=blend)
RESULT["import"] = list(bpy.ops.synergy.import_emg(filepath=@EMG@))
RESULT["source"] = store.meta(bpy.context.scene, "recording")["source"]
RESULT["data"] = recording.load_recording(bpy.context.scene).data[:, :50].tolist()
bpy.ops.wm.save_as_mainfile(filepath=blend)
"""

RELOAD = """
from synergy_control.operators import recording
bpy.ops.wm.open_mainfile(filepath=@BLEND@)
try:
    rec = recording.load_recording(bpy.context.scene)
    RESULT["source"], RESULT["data"] = rec.source, rec.data[:, :50].tolist()
except Exception as exc:
    RESULT["error"] = str(exc)
"""


def _import_move_reload(tmp_path, broken: bool) -> tuple[dict, dict, object]:
    """Import the EMG into project/shot.blend, move project/ to moved/, reload there."""
    project = tmp_path / "project"
    (project / "data").mkdir(parents=True)
    (tmp_path / "first").mkdir()
    (tmp_path / "second").mkdir()
    shutil.copy(EMG, project / "data" / "emg.c3d")
    saved = run_blender(
        IMPORT_AND_SAVE.replace("@BLEND@", repr(str(project / "shot.blend")))
        .replace("@EMG@", repr(str(project / "data" / "emg.c3d")))
        .replace("@BROKEN@", repr(broken)),
        tmp_path / "first",
    )
    moved = tmp_path / "moved"
    project.rename(moved)
    reloaded = run_blender(RELOAD.replace("@BLEND@", repr(str(moved / "shot.blend"))), tmp_path / "second")
    return saved, reloaded, moved


@pytest.mark.blender
def test_moved_project_folder_finds_its_emg(tmp_path):
    saved, reloaded, moved = _import_move_reload(tmp_path, broken=False)
    assert saved["import"] == ["FINISHED"]
    assert saved["source"] == "//data/emg.c3d"
    assert "error" not in reloaded, reloaded.get("error")
    assert reloaded["source"] == str(moved / "data" / "emg.c3d")
    assert np.array_equal(reloaded["data"], saved["data"])


@pytest.mark.blender
def test_absolute_paths_do_not_survive_a_move(tmp_path):
    """Negative control: with the path kept absolute, the moved project loses its EMG."""
    saved, reloaded, _moved = _import_move_reload(tmp_path, broken=True)
    assert saved["source"] == str(tmp_path / "project" / "data" / "emg.c3d")
    assert "data/emg.c3d" in reloaded["error"] and "project" in reloaded["error"]


@pytest.mark.blender
def test_unsaved_import_becomes_relative_on_save(tmp_path):
    """Imported before the .blend is saved: absolute, then relative to the folder it is saved in."""
    project = tmp_path / "project"
    (project / "data").mkdir(parents=True)
    shutil.copy(EMG, project / "data" / "emg.c3d")
    result = run_blender(
        f"""
        from synergy_control.operators import recording, store
        scene = bpy.context.scene
        bpy.ops.synergy.import_emg(filepath={str(project / "data" / "emg.c3d")!r})
        RESULT["unsaved"] = store.meta(scene, "recording")["source"]
        recording.relative_recording_source(scene, {str(project)!r})
        RESULT["relative"] = store.meta(scene, "recording")["source"]
        RESULT["channels"] = store.meta(scene, "recording")["channels"]
        RESULT["data_kept"] = store.array(scene, "recording", "data").shape
        """,
        tmp_path,
    )
    assert result["unsaved"] == str(project / "data" / "emg.c3d")
    assert result["relative"] == "//data/emg.c3d"
    assert result["channels"] and result["data_kept"][0] == len(result["channels"])
