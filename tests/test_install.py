"""The solver installs as a package: the wheel of tools/build_wheel.sh in a fresh environment.

The wheel goes into a new virtual environment (no pip, no repository on the
path) that sees only numpy, scipy and MuJoCo from the development
environment; ``synergy`` must then run from outside the repository, with its
package data (the marker templates) and without the Blender extension.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

RUNTIME = ("numpy", "numpy.libs", "scipy", "scipy.libs", "mujoco")


def _run(cmd, cwd, **kw):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=120, **kw)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    proc = _run(["bash", str(REPO / "tools" / "build_wheel.sh"), str(out)], cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    (path,) = out.glob("synergy_control-*.whl")
    return path


def test_the_wheel_holds_the_solver_and_its_data_but_not_the_extension(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "synergy_addon/__init__.py" in names
    assert "synergy_addon/batch/runner.py" in names
    templates = sorted(
        n for n in names if n.startswith("synergy_addon/mocap/markersets/") and n.endswith(".toml")
    )
    on_disk = sorted(p.relative_to(REPO).as_posix() for p in (REPO / "synergy_addon").rglob("*.toml"))
    assert templates and set(on_disk) <= set(names)
    dist_info = "-".join(wheel.name.split("-")[:2]) + ".dist-info"
    # only the solver: the extension's __init__.py, operators/ and panels/ stay out
    assert {n.split("/")[0] for n in names} == {"synergy_addon", dist_info}
    assert not any("__pycache__" in n or n.endswith(".pyc") for n in names)
    entry_points = zipfile.ZipFile(wheel).read(f"{dist_info}/entry_points.txt").decode()
    assert "synergy=synergy_addon.cli:main" in entry_points.replace(" ", "")


def _fresh_env(root: Path) -> Path:
    """A venv without pip whose only borrowed packages are numpy, scipy and MuJoCo."""
    venv.EnvBuilder(with_pip=False).create(root)
    py = root / "bin" / "python"
    site = Path(
        _run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=root
        ).stdout.strip()
    )
    borrowed = root / "borrowed"
    borrowed.mkdir()
    dev_site = Path(sysconfig.get_paths()["purelib"])
    for name in RUNTIME:
        if (dev_site / name).exists():
            (borrowed / name).symlink_to(dev_site / name)
    (site / "borrowed.pth").write_text(str(borrowed) + "\n")
    return py


def _tiny_emg(path: Path) -> None:
    """3 channels of EMG-like noise, 2 s at 1000 Hz, two bursts patterns mixed."""
    rng = np.random.default_rng(0)
    t = np.arange(2000) / 1000.0
    drive = np.vstack([np.sin(np.pi * t) ** 2, np.cos(np.pi * t) ** 2])
    env = np.array([[1.0, 0.1], [0.5, 0.5], [0.1, 1.0]]) @ drive
    emg = 1e-4 * env * rng.standard_normal(env.shape)
    rows = ["time,m1,m2,m3"] + [f"{ti:.4f},{a:.6e},{b:.6e},{c:.6e}" for ti, (a, b, c) in zip(t, emg.T)]
    path.write_text("\n".join(rows) + "\n")


def test_the_installed_command_runs_outside_the_repository(wheel, tmp_path):
    py = _fresh_env(tmp_path / "env")
    work = tmp_path / "work"
    work.mkdir()
    # negative control: before the install the fresh environment cannot import the solver
    before = _run([str(py), "-c", "import synergy_addon"], cwd=work)
    assert before.returncode != 0 and "No module named 'synergy_addon'" in before.stderr
    assert _run([str(py), "-c", "import numpy, scipy, mujoco"], cwd=work).returncode == 0
    install = _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--quiet", "--no-deps", "--no-index",
                    str(wheel)], cwd=work)  # fmt: skip
    assert install.returncode == 0, install.stderr
    synergy = tmp_path / "env" / "bin" / "synergy"
    helped = _run([str(synergy), "--help"], cwd=work)
    assert helped.returncode == 0, helped.stderr
    assert helped.stdout.startswith("usage: synergy ")
    for command in ("batch", "extract", "motion", "report", "solve"):
        assert command in helped.stdout
    where = _run([str(py), "-c", "import synergy_addon, operators; print(synergy_addon.__file__)"], cwd=work)
    assert "No module named 'operators'" in where.stderr  # the extension's operators are not installed
    located = _run([str(py), "-c", "import synergy_addon as s; from synergy_addon.mocap.markers import "
                    "load_marker_set as m; m('plug_in_gait_full_body'); print(s.__file__)"], cwd=work)  # fmt: skip
    assert located.returncode == 0, located.stderr
    assert str(tmp_path / "env") in located.stdout and str(REPO) not in located.stdout
    _tiny_emg(work / "tiny_emg.csv")
    extracted = _run([str(synergy), "extract", "tiny_emg.csv", "--out", "syn", "--n", "2", "--restarts", "1",
                      "--no-plots", "--quiet"], cwd=work)  # fmt: skip
    assert extracted.returncode == 0, extracted.stderr
    assert (work / "syn" / "synergies.json").is_file() and (work / "syn" / "coefficients.csv").is_file()
