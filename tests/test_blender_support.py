"""Running the extension in the bpy module, in a fresh interpreter per test.

Each check runs a short script in a subprocess: bpy keeps global state
(registered classes, the open file) that must not leak between tests. The
repository is imported as the package ``synergy_control`` (through a link in
a temporary folder), the way Blender loads an extension, so relative imports
are exercised for real.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import REPO

MARK = "@@RESULT@@"
BPY45 = REPO / ".venv-bpy45" / "bin" / "python"


def pythons() -> list:
    """The interpreters with bpy to test against: bpy 5.0 (.venv) and bpy 4.5 (.venv-bpy45)."""
    out = [pytest.param(sys.executable, id="bpy5.0")]
    out.append(
        pytest.param(
            str(BPY45),
            id="bpy4.5",
            marks=pytest.mark.skipif(
                not BPY45.exists(), reason="no .venv-bpy45 (tools/bootstrap.sh makes it)"
            ),
        )
    )
    return out


PRELUDE = """
import json, os, sys
sys.path.insert(0, {pkgdir!r})
sys.path.insert(0, {tests!r})
import bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
import synergy_control as addon
addon.register()
RESULT = {{}}
def emit():
    print({mark!r} + json.dumps(RESULT), flush=True)
    sys.stderr.flush()
    # bpy 4.5 can hang while freeing memory at exit; the result is out already.
    os._exit(0)
"""


# Code for a bpy script: ``scene_hash()`` is a digest of every datablock an
# operator may touch (names, transforms, keys, modifiers, custom and scene
# properties, the stored results, frame range and markers), so "the scene is
# exactly as it was" is one comparison.
SCENE_HASH = """
import hashlib, json

def _rna_values(struct, depth=0):
    out = {}
    for prop in struct.bl_rna.properties:
        key = prop.identifier
        if key == "rna_type":
            continue
        value = getattr(struct, key, None)
        if prop.type == "COLLECTION":
            out[key] = [_rna_values(item, depth + 1) for item in value] if depth < 2 else len(value)
        elif prop.type == "POINTER":
            out[key] = getattr(value, "name", None) if value is not None else None
        elif getattr(prop, "is_array", False):
            out[key] = [round(float(v), 6) for v in value]
        else:
            out[key] = repr(value)
    return out

def _custom(id_block):
    return {k: repr(id_block[k].to_dict() if hasattr(id_block[k], "to_dict") else
                    (list(id_block[k]) if hasattr(id_block[k], "__len__") and not isinstance(id_block[k], str) else id_block[k]))
            for k in id_block.keys()}

def scene_hash():
    from synergy_control.operators import animation
    data = {}
    for coll in ("objects", "meshes", "armatures", "actions", "materials", "node_groups", "images",
                 "cameras", "lights", "collections"):
        data[coll] = sorted(b.name for b in getattr(bpy.data, coll))
    for obj in bpy.data.objects:
        ad = obj.animation_data
        data["obj:" + obj.name] = {
            "matrix": [round(v, 6) for row in obj.matrix_world for v in row],
            "parent": obj.parent.name if obj.parent else None,
            "action": ad.action.name if ad and ad.action else None,
            "nla": [t.name for t in ad.nla_tracks] if ad else [],
            "modifiers": [(m.name, m.type, m.show_viewport, m.show_render) for m in obj.modifiers],
            "materials": [(sl.link, sl.material.name if sl.material else None) for sl in obj.material_slots],
            "custom": _custom(obj),
        }
    for action in bpy.data.actions:
        keys = []
        for obj in bpy.data.objects:
            for fc in animation.fcurves(action, obj):
                co = [0.0] * (2 * len(fc.keyframe_points))
                fc.keyframe_points.foreach_get("co", co)
                keys.append((obj.name, fc.data_path, fc.array_index, [round(v, 6) for v in co]))
        data["action:" + action.name] = sorted(keys)
    for mesh in bpy.data.meshes:
        data["mesh:" + mesh.name] = (len(mesh.vertices), sorted(a.name for a in mesh.attributes))
    scene = bpy.context.scene
    data["scene"] = {
        "frames": [scene.frame_start, scene.frame_end, scene.render.fps, scene.render.fps_base],
        "markers": [(m.name, m.frame) for m in scene.timeline_markers],
        "camera": scene.camera.name if scene.camera else None,
        "custom": _custom(scene),
        "synergy": _rna_values(scene.synergy),
    }
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=repr).encode()).hexdigest()
"""


def run_blender(code: str, tmp_path: Path, python: str | None = None, timeout: float = 240, env=None) -> dict:
    """Run ``code`` after registering the extension; return the dict it put in RESULT."""
    pkgdir = tmp_path / "pkg"
    pkgdir.mkdir(exist_ok=True)
    link = pkgdir / "synergy_control"
    if not link.exists():
        link.symlink_to(REPO, target_is_directory=True)
    script = PRELUDE.format(pkgdir=str(pkgdir), tests=str(REPO / "tests"), mark=MARK)
    script += textwrap.dedent(code) + "\nemit()\n"
    path = tmp_path / "script.py"
    path.write_text(script)
    full_env = dict(os.environ)
    full_env.setdefault("BLENDER_USER_EXTENSIONS", str(tmp_path / "extensions"))
    full_env.setdefault("BLENDER_USER_CONFIG", str(tmp_path / "config"))
    full_env.update(env or {})
    proc = subprocess.run(
        [python or sys.executable, str(path)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=full_env,
    )
    lines = [line for line in proc.stdout.splitlines() if line.startswith(MARK)]
    if proc.returncode != 0 or not lines:
        raise AssertionError(
            f"bpy script failed (exit {proc.returncode})\n--- stdout\n{proc.stdout[-4000:]}\n--- stderr\n{proc.stderr[-4000:]}"
        )
    return json.loads(lines[-1][len(MARK) :])


@pytest.mark.blender
@pytest.mark.parametrize("python", pythons())
def test_register_unregister_twice(tmp_path, python):
    result = run_blender(
        """
        names = [c.__name__ for c in addon.operators.CLASSES + addon.panels.CLASSES]
        addon.register()  # second register: replaces the first
        addon.unregister()
        gone = [n for n in names if hasattr(bpy.types, n)]
        addon.unregister()  # second unregister: a no-op
        addon.register()
        back = [n for n in names if hasattr(bpy.types, n)]
        RESULT.update(names=names, gone=gone, back=back, has_scene=hasattr(bpy.types.Scene, "synergy"),
                      ops=sorted(n for n in dir(bpy.ops.synergy)))
        addon.unregister()
        RESULT["scene_after"] = hasattr(bpy.types.Scene, "synergy")
        """,
        tmp_path,
        python,
    )
    assert result["gone"] == []
    assert sorted(result["back"]) == sorted(n for n in result["names"] if not n.startswith("SYNERGY_PG_"))
    assert result["has_scene"] and not result["scene_after"]
    for name in result["names"]:
        assert name.split("_")[0] == "SYNERGY"
    assert {"import_emg", "extract", "cancel_job"} <= set(result["ops"])


# A recording layout that checks every property, list and operator name
# against the real RNA (background mode has no region to draw in), and
# draw_all(), which draws every panel of panels.main with it.
RECORDING_LAYOUT = """
from synergy_control.panels import main
errors, drawn = [], []

class _Layout:
    # Records calls; validates property names against the real RNA.
    def __init__(self):
        self.calls = []
    def __getattr__(self, name):
        def call(*args, **kwargs):
            self.calls.append(name)
            if name in ("prop",) and len(args) >= 2:
                data, prop = args[0], args[1]
                if prop not in data.bl_rna.properties:
                    raise AttributeError(f"no property {prop} on {data}")
            if name == "prop_search":
                for data, prop in ((args[0], args[1]), (args[2], args[3])):
                    if prop not in data.bl_rna.properties:
                        raise AttributeError(f"no property {prop} on {data}")
            if name == "template_list":
                data, prop = args[2], args[3]
                if prop not in data.bl_rna.properties:
                    raise AttributeError(f"no collection {prop}")
            if name == "operator":
                module, _, opname = args[0].partition(".")
                if not hasattr(bpy.types, f"{module.upper()}_OT_{opname}"):
                    raise AttributeError(f"unknown operator {args[0]}")
            if name == "icon":
                return 0
            return _Layout() if name in ("row", "column", "box", "split") else None
        def __setattr__(self, name, value):
            object.__setattr__(self, name, value)
        return call

class _Fake:
    def __init__(self, layout):
        self.layout = _Layout()

def draw_all(classes=None):
    for cls in main.CLASSES if classes is None else classes:
        if not issubclass(cls, bpy.types.Panel):
            continue
        panel = _Fake(None)
        try:
            cls.draw(panel, bpy.context)
            drawn.append(cls.__name__)
        except Exception as exc:
            errors.append(f"{cls.__name__}: {type(exc).__name__}: {exc}")
"""

# Stored data and a running job: the panels take their other branches.
FULL_SCENE = """
import numpy as np
from synergy_control.operators import activation, character, store, synergies
from synergy_control.synergy_addon.character.skeleton import build_skeleton
scene = bpy.context.scene
store.put(scene, "recording", {"channels": ["a"], "rate_hz": 2000.0, "n_samples": 4000,
                               "source": "/x/emg.c3d"})
res = {"W": np.eye(2), "C": np.ones((2, 5)), "envelopes": np.ones((2, 5)), "vaf_curve": np.array([0.8, 1.0]),
       "n": 2, "vaf": 1.0, "vaf_per_muscle": np.ones(2), "rate_hz": 100.0, "boundaries": np.array([0, 5]),
       "muscles": ["a", "b"], "channels": ["a", "b"], "settings": {}}
synergies.store_synergies(scene, res)
synergies.plot_image(res)
store.put(scene, "results", {"stages": ["raw"], "summary": {}})
bpy.context.window_manager.synergy_job.message = "a refusal that the main panel shows on two lines or more"
scene.synergy.armature = character.build_armature(build_skeleton(1.8, 75.0))
row = scene.synergy.r2.add()
row.name, row.stage, row.r2, row.paper_r2 = "elbow_flexion_r", "raw", 0.5, 0.9
m = scene.synergy.muscles.add()
m.name, m.optimised = "biceps", True
scene.synergy.dofs.add().name = "elbow_flexion_r"
scene.synergy.config_path = "/x/solve.toml"
activation.legend_image("HEAT")
job = bpy.context.window_manager.synergy_job
job.running, job.progress, job.stage = True, 0.4, "NMF"
"""

# negative control: a panel drawing a property that does not exist is reported
BROKEN_PANEL = """
class SYNERGY_PT_broken(bpy.types.Panel):
    bl_label, bl_space_type, bl_region_type = "Broken", "VIEW_3D", "UI"
    def draw(self, context):
        self.layout.prop(context.scene.synergy, "no_such_setting")
draw_all([SYNERGY_PT_broken])
RESULT["broken"] = {"errors": list(errors), "drawn": list(drawn)}
"""


@pytest.mark.blender
def test_panels_draw_in_background(tmp_path):
    script = (
        RECORDING_LAYOUT
        + "draw_all()\n"
        + 'RESULT["empty"] = {"errors": list(errors), "drawn": list(drawn)}\n'
        + "errors.clear(); drawn.clear()\n"
        + FULL_SCENE
        + "draw_all()\n"
        + 'RESULT["full"] = {"errors": list(errors), "drawn": list(drawn)}\n'
        + "errors.clear(); drawn.clear()\n"
        + BROKEN_PANEL
    )
    result = run_blender(script, tmp_path)
    for case in ("empty", "full"):
        assert result[case]["errors"] == [], result[case]["errors"]
        assert len(result[case]["drawn"]) == 10
    broken = result["broken"]
    assert broken["drawn"] == [] and "no_such_setting" in " ".join(broken["errors"]), broken
