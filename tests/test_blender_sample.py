"""The sample inside the extension zip and the Load Sample button.

``tools/build_extension.py`` cuts the generated throwing sample to its first
three throws (``write_sample``); ``operators/sample.py`` loads the cut into
the scene. Here the cut is made into a temporary folder and the operator is
pointed at it (a source checkout has no ``sample/`` folder); the installed
zip's own copy is loaded and solved in test_blender_package.py.
"""

from __future__ import annotations

import importlib.util
import io
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, SAMPLES
from test_blender_42 import BPY42
from test_blender_support import SCENE_HASH, pythons, run_blender

from synergy_addon.io import read_c3d, read_mot

SOURCE = SAMPLES / "throwing"
BUDGET_BYTES = 2_000_000  # what the sample may add to the zip


def pythons_with_42() -> list:
    """bpy 5.0 and 4.5 (as the other tests) and 4.2.0 (the manifest's minimum) when its environment exists."""
    mark = pytest.mark.skipif(not BPY42.exists(), reason="no .venv-bpy42 (tools/bootstrap.sh makes it)")
    return [*pythons(), pytest.param(str(BPY42), id="bpy4.2", marks=mark)]


def _build_module():
    spec = importlib.util.spec_from_file_location("build_extension", REPO / "tools" / "build_extension.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def cut(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("sample")
    _build_module().write_sample(folder)
    return folder


def zipped_size(paths) -> int:
    """Bytes the files take in a zip (deflated, as Blender's build writes them)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for p in paths:
            z.write(p, p.name)
    return len(buf.getvalue())


def test_cut_is_small_reproducible_and_the_sample_itself(cut, tmp_path):
    files = sorted(p.name for p in cut.iterdir())
    assert files == ["README.md", "throwing_sample.c3d", "throwing_sample.mot", "throwing_sample.toml"]
    assert "GENERATED, NOT A RECORDING" in (cut / "README.md").read_text()
    size = zipped_size(sorted(cut.iterdir()))
    assert size < BUDGET_BYTES
    # negative control: the whole sample's EMG and motion would not fit the budget
    assert zipped_size([SOURCE / "throwing.c3d", SOURCE / "throwing.mot"]) > BUDGET_BYTES
    # the same input gives the same bytes
    again = tmp_path / "again"
    _build_module().write_sample(again)
    for name in files:
        assert (again / name).read_bytes() == (cut / name).read_bytes(), name
    # the cut is the sample's own data: its first samples and its first three throws' events
    full, part = read_c3d(SOURCE / "throwing.c3d"), read_c3d(cut / "throwing_sample.c3d")
    n = part.analogs.n_samples
    assert part.analogs.channels == full.analogs.channels and part.analogs.rate_hz == full.analogs.rate_hz
    np.testing.assert_allclose(part.analogs.data, full.analogs.data[:, :n], rtol=1e-6, atol=1e-9)
    labels = [e.label for e in part.events]
    assert labels.count("Throw Start") == 3 and labels.count("Throw End") == 3
    assert labels.count("Ball Release") == 3
    assert max(e.time_s for e in part.events) < n / part.analogs.rate_hz
    mot_full, mot_part = read_mot(SOURCE / "throwing.mot"), read_mot(cut / "throwing_sample.mot")
    assert mot_part.names == mot_full.names
    np.testing.assert_allclose(mot_part.values, mot_full.values[:, : mot_part.n_frames], atol=1e-5)
    assert abs(mot_part.n_frames / mot_part.rate_hz - n / part.analogs.rate_hz) < 0.02


LOAD = (
    SCENE_HASH
    + """
import json
from pathlib import Path
from synergy_control.operators import sample, store
from synergy_control.panels import main as panels_main
scene = bpy.context.scene
s = scene.synergy
# the first panel's buttons (a layout that records what is drawn) and the operator's tooltip
calls = []
class _Layout:
    def __getattr__(self, name):
        def call(*args, **kwargs):
            calls.append((name, args[0] if args else None))
            return _Layout()
        return call
class _Panel:
    layout = _Layout()
panels_main.SYNERGY_PT_main.draw(_Panel(), bpy.context)
RESULT["main_ops"] = [arg for name, arg in calls if name == "operator"]
RESULT["tooltip"] = bpy.ops.synergy.load_sample.get_rna_type().description
def attempt(config):
    # Load Sample with ``config`` as the bundled one: its result or error, and whether the scene is as before
    sample.SAMPLE_CONFIGS[:] = [Path(config)]
    before = scene_hash()
    try:
        out = list(bpy.ops.synergy.load_sample())
    except RuntimeError as exc:
        out = str(exc)
    return out, scene_hash() == before
sample.SAMPLE_CONFIGS[:] = [Path(@MISSING@)]
RESULT["poll_without"] = bpy.ops.synergy.load_sample.poll()
RESULT["without"], RESULT["unchanged_without"] = attempt(@MISSING@)
# a config whose EMG file is gone: refused, and the scene stays as it was
RESULT["broken"], RESULT["unchanged_broken"] = attempt(@BROKEN@)
sample.SAMPLE_CONFIGS[:] = [Path(@CONFIG@)]
RESULT["poll"] = bpy.ops.synergy.load_sample.poll()
RESULT["load"] = list(bpy.ops.synergy.load_sample())
meta = store.meta(scene, "recording")
RESULT["channels"] = {c.name: [c.muscle, c.use] for c in s.channels}
RESULT["windows"] = [[w.name, round(w.start_s, 4), round(w.stop_s, 4)] for w in s.windows]
RESULT["replay"] = s.replay_window
RESULT["config_path"] = s.config_path
RESULT["emg_path"] = s.emg_path
RESULT["subject"] = [round(s.height_m, 4), round(s.mass_kg, 3)]
RESULT["events"] = [e[0] for e in meta["events"]]
RESULT["rate"] = meta["rate_hz"]
s.n_synergies = 2
RESULT["extract"] = list(bpy.ops.synergy.extract())
RESULT["vaf"] = store.meta(scene, "synergies").get("vaf")
"""
)


@pytest.mark.blender
def test_load_sample_fills_the_recording(cut, tmp_path):
    from synergy_addon.config import load_config

    broken = tmp_path / "broken"
    broken.mkdir()
    for p in cut.iterdir():
        if p.name != "throwing_sample.c3d":
            (broken / p.name).write_bytes(p.read_bytes())
    config = cut / "throwing_sample.toml"
    r = run_blender(
        LOAD.replace("@MISSING@", repr(str(tmp_path / "none.toml")))
        .replace("@BROKEN@", repr(str(broken / "throwing_sample.toml")))
        .replace("@CONFIG@", repr(str(config))),
        tmp_path,
    )
    assert "synergy.load_sample" in r["main_ops"] and r["tooltip"].startswith("Load the generated")
    assert r["poll_without"] is False and "poll" in r["without"] and r["unchanged_without"]
    assert "throwing_sample.c3d" in r["broken"] and r["unchanged_broken"]
    assert r["poll"] is True and r["load"] == ["FINISHED"]
    expected = load_config(config)
    mapped = {muscle: label for label, (muscle, use) in r["channels"].items() if use}
    assert {m: lab.split(".")[0] for m, lab in mapped.items()} == expected.emg.muscles
    assert [tuple(w[1:]) for w in r["windows"]] == [tuple(w) for w in expected.trials.windows]
    assert [w[0] for w in r["windows"]] == expected.trials.names and r["replay"] == "0"
    assert Path(r["config_path"]) == config and Path(r["emg_path"]) == expected.emg.file
    assert r["subject"] == [expected.subject.height_m, expected.subject.mass_kg]
    assert r["events"].count("Ball Release") == 3 and r["rate"] == 1000.0
    assert r["extract"] == ["FINISHED"] and r["vaf"] > 0.9


SAVE = """
import json, os
from pathlib import Path
from synergy_control.operators import properties, sample
sample.SAMPLE_CONFIGS[:] = [Path(@CONFIG@)]
if not @HANDLER@:  # the control: without the save handler the paths stay absolute
    bpy.app.handlers.save_pre.remove(properties.relative_paths)
RESULT["load"] = list(bpy.ops.synergy.load_sample())
s = bpy.context.scene.synergy
RESULT["before"] = [s.emg_path, s.config_path]
bpy.ops.wm.save_as_mainfile(filepath=@BLEND@)
bpy.ops.wm.open_mainfile(filepath=@BLEND@)
s = bpy.context.scene.synergy
RESULT["saved"] = {name: getattr(s, name) for name in properties.PATH_PROPERTIES}
RESULT["resolved"] = {name: os.path.normpath(bpy.path.abspath(value)) for name, value in RESULT["saved"].items() if value}
"""


@pytest.mark.blender
@pytest.mark.parametrize("python", pythons_with_42())
def test_saved_scene_keeps_paths_relative(cut, tmp_path, python):
    """A saved .blend stores the EMG and config paths relative to itself (``//...``), on every bpy."""
    folder = tmp_path / "shot"
    folder.mkdir()
    config = cut / "throwing_sample.toml"

    def run(handler: bool, name: str) -> dict:
        code = SAVE.replace("@CONFIG@", repr(str(config))).replace("@HANDLER@", repr(handler))
        work = tmp_path / name
        work.mkdir()
        return run_blender(code.replace("@BLEND@", repr(str(folder / f"{name}.blend"))), work, python)

    r = run(True, "scene")
    assert r["load"] == ["FINISHED"]
    saved = {k: v for k, v in r["saved"].items() if v}
    assert set(saved) == {"emg_path", "config_path"}
    assert all(v.startswith("//") for v in saved.values()), saved
    assert r["resolved"]["config_path"] == str(config)
    assert r["resolved"]["emg_path"] == str(cut / "throwing_sample.c3d")
    # negative control: the same check fails when the paths are saved as they were set
    control = run(False, "control")
    assert not any(v.startswith("//") for v in control["saved"].values() if v)
