"""The oldest Blender the manifest accepts (``blender_version_min = "4.2.0"``):
the checks that run on bpy 4.5 run again on bpy 4.2.0 (``.venv-bpy42``, made
by tools/bootstrap.sh).

Blender 4.2 has only the legacy ``Action.fcurves`` (no layered Actions), the
4.2-era extension platform and an older Python API elsewhere; these are the
same scripts as the 4.5 runs, so a call that 4.2 lacks fails here. Each test
calls the 4.5 test's own function with the 4.2 interpreter, so the checks
stay one copy. The built zip is also installed with 4.2's own extension
manager and its sample solved. Skipped when the environment is absent
(``SYNERGY_SKIP_BPY42=1 tools/bootstrap.sh`` leaves it out).
"""

from __future__ import annotations

import subprocess
import sys

import pytest
import test_blender_character as character
import test_blender_keys as keys
import test_blender_package as package
import test_blender_retarget as retarget
import test_blender_support as support
from conftest import REPO
from test_blender_package import linux_zip  # noqa: F401  (the fixture: the built zip)

BPY42 = REPO / ".venv-bpy42" / "bin" / "python"

pytestmark = [
    pytest.mark.blender,
    pytest.mark.skipif(not BPY42.exists(), reason="no .venv-bpy42 (tools/bootstrap.sh makes it)"),
]


def _version(python: str) -> str:
    """``bpy.app.version_string`` of the bpy that ``python`` imports."""
    code = "import bpy, os, sys; print(bpy.app.version_string); sys.stdout.flush(); os._exit(0)"
    out = subprocess.run([python, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.split()[-1]


def test_it_is_blender_4_2():
    """The environment holds the manifest's minimum version, not a newer one."""
    assert _version(str(BPY42)).startswith("4.2.")
    # negative control: the same check refuses the newer bpy of .venv
    assert not _version(sys.executable).startswith("4.2.")


# The keying, colour and retargeting checks below are the 4.5 tests' own
# functions, their negative controls included (a wrong action's elbow, a zero
# activation's colours, the recording's angles where the solve's belong).


def test_register_unregister_twice(tmp_path):
    support.test_register_unregister_twice(tmp_path, str(BPY42))


def test_keying_and_activation_colours(tmp_path):
    # on 4.2 "auto" is the legacy Action.fcurves path: the only one there
    character.test_keying_and_activation_colours(tmp_path, str(BPY42))


def test_whole_frames_nla_markers_and_ball(tmp_path):
    keys.test_whole_frames_nla_markers_and_ball(tmp_path, str(BPY42))


def test_apply_on_imported_bvh_armature(tmp_path):
    retarget.test_apply_on_imported_bvh_armature(tmp_path, str(BPY42), retarget.CMU_NAMES, False)


@pytest.mark.slow
def test_the_zip_installs_and_solves_on_4_2(linux_zip, tmp_path):  # noqa: F811
    """Blender 4.2.0's extension manager takes the zip and its wheels; the sample solves (raw stage).

    As in test_blender_package: every package of .venv-bpy42 but Blender's
    own is refused, so scipy and MuJoCo come from the zip.
    """
    out = package.run_blocked(linux_zip, tmp_path, full=False, python=str(BPY42))
    assert out["install"] == ["FINISHED"] and out["enabled"], out
    assert out["load"] == ["FINISHED"] and out["solve"] == ["FINISHED"], (out["errors"], out["stderr"])
    for module in ("scipy", "mujoco"):
        assert out["files"][module].startswith(out["site"]), out["files"]
    assert "scipy" in out["redirected"] and out["from_dev"] == []  # .venv-bpy42's scipy was refused
    assert set(out["r2"]) == {"raw"}
