"""The extension zip: built per platform with Blender's own tool, validated,
installed into a fresh user extension repository of the bpy module, enabled,
and used (an operator of the installed copy runs).

Wheels are downloaded once into wheels/ (gitignored) and reused."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from conftest import ARM_LIFTING_C3D, REPO, needs_arm_lifting

C3D = ARM_LIFTING_C3D


@pytest.fixture(scope="module")
def linux_zip(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run(
        [
            sys.executable,
            str(REPO / "tools" / "build_extension.py"),
            "--platforms",
            "linux-x64",
            "--out",
            str(out),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=400,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    zips = sorted(out.glob("synergy_control-*-linux_x64.zip"))
    assert len(zips) == 1, proc.stdout
    return zips[0]


@pytest.mark.blender
@pytest.mark.slow
def test_zip_holds_the_extension_and_its_wheels(linux_zip):
    with zipfile.ZipFile(linux_zip) as z:
        names = z.namelist()
        manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
    assert (
        "__init__.py" in names and "operators/jobs.py" in names and "synergy_addon/synergies/nmf.py" in names
    )
    assert not [n for n in names if n.startswith(("tests/", "tools/", "samples/", ".venv"))]
    wheels = [n for n in names if n.endswith(".whl")]
    assert any("scipy-" in w for w in wheels) and any("mujoco_core-" in w for w in wheels)
    assert not any("numpy" in w for w in wheels)  # Blender ships numpy
    assert all("x86_64" in w for w in wheels)
    assert manifest["platforms"] == ["linux-x64"]
    assert sorted(manifest["wheels"]) == sorted(f"./{w}" for w in wheels)
    assert len(manifest["permissions"]["files"]) <= 64
    # The repository's own manifest is left as it is.
    assert tomllib.loads((REPO / "blender_manifest.toml").read_text())["wheels"] == []


@needs_arm_lifting
@pytest.mark.blender
@pytest.mark.slow
def test_install_enable_and_run_from_the_zip(linux_zip, tmp_path):
    script = tmp_path / "install.py"
    script.write_text(
        f"""
import json, os, sys
import bpy
r = bpy.ops.extensions.package_install_files(filepath={str(linux_zip)!r}, repo="user_default", enable_on_install=True)
mod = sys.modules.get("bl_ext.user_default.synergy_control")
out = {{"install": list(r), "enabled": "bl_ext.user_default.synergy_control" in bpy.context.preferences.addons,
       "file": mod.__file__ if mod else None}}
out["import"] = list(bpy.ops.synergy.import_emg(filepath={str(C3D)!r}))
bpy.context.scene.synergy.n_synergies = 2
out["extract"] = list(bpy.ops.synergy.extract())
ops_module = sys.modules[bpy.types.SYNERGY_OT_extract.__module__].__file__
out["operator_file"] = ops_module
site = os.path.join(bpy.utils.user_resource("EXTENSIONS"), ".local", "lib", "python3.11", "site-packages")
out["site"] = sorted(os.listdir(site)) if os.path.isdir(site) else []
print("@@" + json.dumps(out), flush=True)
os._exit(0)
"""
    )
    env = dict(
        os.environ, BLENDER_USER_EXTENSIONS=str(tmp_path / "ext"), BLENDER_USER_CONFIG=str(tmp_path / "cfg")
    )
    proc = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path
    )
    lines = [line for line in proc.stdout.splitlines() if line.startswith("@@")]
    assert lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    import json

    out = json.loads(lines[-1][2:])
    assert out["install"] == ["FINISHED"] and out["enabled"]
    installed = str(tmp_path / "ext" / "user_default" / "synergy_control")
    assert out["file"].startswith(installed) and out["operator_file"].startswith(installed)
    assert out["import"] == ["FINISHED"] and out["extract"] == ["FINISHED"]
    assert "scipy" in out["site"] and "mujoco" in out["site"]


def test_macos_zip_takes_wheels_for_macos_12():
    """The macOS zip bundles wheels that load on macOS 12 (scipy has a macOS 12 arm64 wheel beside its 14 one)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("build_extension", REPO / "tools" / "build_extension.py")
    build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build)
    assert build.PLATFORM_TAGS["macos-arm64"] == ["macosx_12_0_arm64"]
    assert build._old_enough(Path("scipy-1.17.1-cp311-cp311-macosx_12_0_arm64.whl"))
    assert build._old_enough(Path("mujoco_core-4.0.1-cp311-cp311-macosx_11_0_arm64.whl"))
    # a cached macOS 14 wheel (what the earlier tags picked) is not reused
    assert not build._old_enough(Path("scipy-1.17.1-cp311-cp311-macosx_14_0_arm64.whl"))
