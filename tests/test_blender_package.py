"""The extension zip: built per platform with Blender's own tool, validated,
installed into a fresh user extension repository of the bpy module, enabled,
and used (an operator of the installed copy runs).

The zip alone is also tried the way a user's Blender has it: in a Python
that refuses every package of the development environment (``.venv``) except
what Blender itself ships (the bpy module and its numpy), so scipy and MuJoCo
can only come from the zip's wheels; there the bundled sample is loaded and
solved. The same run with the MuJoCo wheel taken out of the zip must fail.

Wheels are downloaded once into wheels/ (gitignored) and reused."""

from __future__ import annotations

import fcntl
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest
from conftest import ARM_LIFTING_C3D, REPO, needs_arm_lifting

C3D = ARM_LIFTING_C3D


def _shared_dir(tmp_path_factory) -> Path:
    """A folder every worker of this test run sees (under xdist: the parent of the workers' own)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@pytest.fixture(scope="module")
def linux_zip(tmp_path_factory):
    """The linux-x64 zip, built once per test run: this file and test_blender_42 share it (a lock
    keeps a second worker waiting for the first one's build)."""
    shared = _shared_dir(tmp_path_factory)
    out = shared / "linux_zip"
    with open(shared / "linux_zip.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        zips = sorted(out.glob("synergy_control-*-linux_x64.zip"))
        if not zips:
            # built beside, moved into place only when the build succeeded: a failed or killed
            # build never leaves a zip that the other file's tests would take for a good one
            building = shared / f"linux_zip.building-{os.getpid()}"
            shutil.rmtree(building, ignore_errors=True)
            building.mkdir()
            command = [sys.executable, str(REPO / "tools" / "build_extension.py"), "--platforms", "linux-x64"]
            proc = subprocess.run(
                [*command, "--out", str(building)], cwd=REPO, capture_output=True, text=True, timeout=400
            )
            assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
            shutil.rmtree(out, ignore_errors=True)
            os.replace(building, out)
            zips = sorted(out.glob("synergy_control-*-linux_x64.zip"))
    assert len(zips) == 1, zips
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
    # the sample for Load Sample, within its budget of the zip
    sample = {n: z.getinfo(n).compress_size for n in names if n.startswith("sample/")}
    assert sorted(sample) == [
        "sample/README.md",
        "sample/throwing_sample.c3d",
        "sample/throwing_sample.mot",
        "sample/throwing_sample.toml",
    ]
    assert sum(sample.values()) < 2_000_000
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
prefs = bpy.context.preferences.addons["bl_ext.user_default.synergy_control"].preferences
out["log_level"] = prefs.log_level
sys.stderr.write("@@steps on\\n")
sys.stderr.flush()
prefs.log_level = "info"
bpy.context.scene.synergy.n_synergies = 2
out["extract"] = list(bpy.ops.synergy.extract())
sys.stderr.flush()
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
    out = json.loads(lines[-1][2:])
    assert out["install"] == ["FINISHED"] and out["enabled"]
    installed = str(tmp_path / "ext" / "user_default" / "synergy_control")
    assert out["file"].startswith(installed) and out["operator_file"].startswith(installed)
    assert out["import"] == ["FINISHED"] and out["extract"] == ["FINISHED"]
    assert "scipy" in out["site"] and "mujoco" in out["site"]
    # the installed extension's Log level reaches the solver's modules (bl_ext....synergy_addon.*):
    # at Steps the extraction says its N on the console
    assert out["log_level"] == "warning"
    before, _, after = proc.stderr.partition("@@steps on")
    assert "Synergy INFO: N = 2 chosen" in after, proc.stderr[-3000:]
    # negative control: at the default (Warnings) the EMG import logged no step
    assert "Synergy INFO" not in before, before[-3000:]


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


# ----------------------------------------------------------------------------- the zip alone

DEV_SITE = sysconfig.get_paths()["purelib"]  # the development environment's site-packages
# What a Blender installation brings itself: the bpy module (Blender's own
# scripts live inside it) and what its wheel depends on, as Blender bundles them.
BLENDER_SHIPS = ("bpy", "numpy", "requests", "certifi", "idna", "urllib3", "charset_normalizer", "zstandard")

# Runs before ``import bpy``: a meta-path finder that refuses every top-level
# package found in DEV_SITE (other than Blender's own) and looks for it on the
# rest of sys.path instead (the extension's site-packages, once installed).
BLOCKER = """
import importlib.machinery, os, sys
DEV = os.path.abspath(@DEV@) + os.sep
OWN = os.path.join(DEV, "bpy") + os.sep
SHIPS = set(@SHIPS@)
REDIRECTED = []
STARTUP = set(sys.modules)  # loaded by the interpreter's start (.pth files), before the finder

def _dev(path):
    path = os.path.abspath(path) + os.sep
    return path.startswith(DEV) and not path.startswith(OWN)

class DevBlocker:
    @classmethod
    def find_spec(cls, name, path=None, target=None):
        if "." in name or name in SHIPS:
            return None  # submodules follow their package
        spec = importlib.machinery.PathFinder.find_spec(name, sys.path)
        places = [] if spec is None else [*(spec.submodule_search_locations or []), spec.origin or ""]
        if not any(_dev(p) for p in places if p):
            return None
        REDIRECTED.append(name)
        spec = importlib.machinery.PathFinder.find_spec(name, [p for p in sys.path if p and not _dev(p)])
        if spec is None:
            raise ModuleNotFoundError(f"No module named {name!r} outside the development environment", name=name)
        return spec

sys.meta_path.insert(0, DevBlocker)
"""

SAMPLE_RUN = """
import json, os, sys, time
import bpy
out = {"errors": []}
def run(key, op, **kw):
    try:
        out[key] = list(op(**kw))
    except Exception as exc:
        out[key] = f"{type(exc).__name__}: {exc}"
        out["errors"].append(out[key])
out["install"] = None
run("install", bpy.ops.extensions.package_install_files, filepath=@ZIP@, repo="user_default",
    enable_on_install=True)
name = "bl_ext.user_default.synergy_control"
out["enabled"] = name in bpy.context.preferences.addons
if out["enabled"]:
    run("load", bpy.ops.synergy.load_sample)
    s = bpy.context.scene.synergy
    s.stage_parameters = s.stage_coefficients = @FULL@
    t0 = time.perf_counter()
    run("solve", bpy.ops.synergy.solve)
    out["solve_s"] = time.perf_counter() - t0
    out["message"] = bpy.context.window_manager.synergy_job.message
    store = sys.modules.get(name + ".operators.store")
    meta = store.meta(bpy.context.scene, "results") if store else {}
    out["r2"] = meta.get("summary", {}).get("r2", {})
    out["config_path"] = s.config_path
out["files"] = {m: getattr(sys.modules.get(m), "__file__", None) for m in ("numpy", "scipy", "mujoco")}
out["addon_file"] = getattr(sys.modules.get(name), "__file__", None)
out["from_dev"] = sorted({m.split(".")[0] for m, mod in list(sys.modules.items())
                          if m not in STARTUP and _dev(getattr(mod, "__file__", None) or "/")
                          and m.split(".")[0] not in SHIPS})
out["redirected"] = sorted(set(REDIRECTED))
out["site"] = os.path.join(bpy.utils.user_resource("EXTENSIONS"), ".local", "lib", "python3.11", "site-packages")
print("@@" + json.dumps(out), flush=True)
os._exit(0)
"""


def run_blocked(zip_path: Path, tmp_path: Path, full: bool, python: str = sys.executable) -> dict:
    """Install ``zip_path`` into a fresh user repository and solve its sample, ``python``'s own packages refused."""
    script = tmp_path / "blocked.py"
    where = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    dev = (
        DEV_SITE
        if python == sys.executable
        else subprocess.check_output([python, "-c", where], text=True).strip()
    )
    blocker = BLOCKER.replace("@DEV@", repr(dev)).replace("@SHIPS@", repr(BLENDER_SHIPS))
    run = SAMPLE_RUN.replace("@ZIP@", repr(str(zip_path))).replace("@FULL@", repr(full))
    script.write_text(blocker + run)
    env = dict(
        os.environ,
        BLENDER_USER_EXTENSIONS=str(tmp_path / "ext"),
        BLENDER_USER_CONFIG=str(tmp_path / "cfg"),
        PYTHONNOUSERSITE="1",
    )
    env.pop("PYTHONPATH", None)
    proc = subprocess.run(
        [python, "-I", str(script)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=tmp_path,
    )
    lines = [line for line in proc.stdout.splitlines() if line.startswith("@@")]
    assert lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = json.loads(lines[-1][2:])
    out["stderr"] = proc.stderr[-3000:]
    return out


def without_wheel(src: Path, dst: Path, package: str) -> Path:
    """A copy of the zip without ``package``'s wheel (file and manifest entry)."""
    removed = []
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename.startswith("wheels/") and Path(item.filename).name.startswith(package + "-"):
                removed.append(item.filename)
                continue
            data = zin.read(item)
            if item.filename == "blender_manifest.toml":
                text = re.sub(rf'(?m)^\s*"\./wheels/{re.escape(package)}-[^"]*",?\n', "", data.decode())
                tomllib.loads(text)
                data = text.encode()
            zout.writestr(item, data)
    assert len(removed) == 1, removed
    return dst


@pytest.mark.blender
@pytest.mark.slow
def test_the_zip_alone_solves_its_sample(linux_zip, tmp_path):
    out = run_blocked(linux_zip, tmp_path, full=True)
    assert out["install"] == ["FINISHED"] and out["enabled"], out
    assert out["load"] == ["FINISHED"] and out["solve"] == ["FINISHED"], (out["errors"], out["stderr"])
    installed = str(tmp_path / "ext" / "user_default" / "synergy_control")
    assert out["addon_file"].startswith(installed)
    assert out["config_path"].startswith(installed + "/sample/")
    # scipy and MuJoCo are the zip's wheels; .venv had them first on sys.path and was refused
    for module in ("scipy", "mujoco"):
        assert out["files"][module].startswith(out["site"] + os.sep), out["files"]
        assert module in out["redirected"]
    assert out["from_dev"] == []
    assert not out["files"]["numpy"].startswith(out["site"])  # Blender's own numpy
    assert min(out["r2"]["coefficients"].values()) > 0.9
    # the same threshold fails on the raw synergies (literature muscle parameters)
    assert min(v if v is not None else -1.0 for v in out["r2"]["raw"].values()) < 0.9
    print(f"solve of the bundled sample from the installed zip: {out['solve_s']:.1f} s (shared machine)")


@pytest.mark.blender
@pytest.mark.slow
def test_a_zip_missing_a_wheel_fails_when_blocked(linux_zip, tmp_path):
    """Negative control: without the MuJoCo wheel the same run fails (.venv's MuJoCo is not taken)."""
    broken = without_wheel(linux_zip, tmp_path / "no_mujoco.zip", "mujoco_core")
    out = run_blocked(broken, tmp_path, full=False)
    assert out.get("solve") != ["FINISHED"]
    assert "mujoco" in json.dumps([out["errors"], out.get("message", "")]).lower()
    assert out["files"]["mujoco"] is None and "mujoco" in out["redirected"]
