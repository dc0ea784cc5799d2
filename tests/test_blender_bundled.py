"""A solve whose bundled compiled modules (MuJoCo, SciPy) do not import: one
sentence that says to reinstall the platform's zip, not "unexpected ...",
and the scene left as it was."""

from __future__ import annotations

import pytest
from conftest import SAMPLES
from test_blender_support import run_blender

THROWING = SAMPLES / "configs" / "throwing.toml"

REINSTALL = (
    "is not installed with the extension; reinstall the zip for your platform "
    "(Edit > Preferences > Get Extensions)"
)


def _solve_without(module: str, tmp_path) -> dict:
    """Run the Solve operator on throwing.toml with ``import <module>`` failing."""
    return run_blender(
        f"""
        import sys
        RESULT["loaded_before"] = {module!r} in sys.modules
        sys.modules[{module!r}] = None  # what an extension zip for another platform gives
        s = bpy.context.scene.synergy
        s.config_path = {str(THROWING)!r}
        try:
            RESULT["solve"] = list(bpy.ops.synergy.solve())
        except RuntimeError as exc:
            RESULT["solve"] = ["CANCELLED"]
            RESULT["error"] = str(exc)
        RESULT["message"] = bpy.context.window_manager.synergy_job.message
        RESULT["results"] = "synergy_store" in bpy.context.scene
        """,
        tmp_path,
    )


@pytest.mark.blender
def test_missing_mujoco_is_one_sentence(tmp_path):
    result = _solve_without("mujoco", tmp_path)
    assert not result["loaded_before"]  # else the fake failure would not be reached
    assert result["solve"] == ["CANCELLED"]
    assert result["message"] == "MuJoCo " + REINSTALL
    assert "unexpected" not in result["message"] and not result["results"]


@pytest.mark.blender
def test_missing_bundled_and_other_modules(tmp_path):
    """The sentence is the bundled module's; any other ImportError stays "unexpected" (negative control)."""
    result = run_blender(
        """
        from synergy_control.operators import safety, solve
        for name in ("scipy", "scipy.optimize", "mujoco", "matplotlib", None):
            exc = ModuleNotFoundError(f"No module named {name!r}", name=name)
            error = solve.missing_bundled(exc)
            RESULT[str(name)] = safety.error_sentence(error or exc)
        try:
            with solve.bundled_imports():
                raise ImportError("cannot import name 'minimize'", name="scipy.optimize")
        except Exception as exc:
            RESULT["wrapped"] = [type(exc).__name__, type(exc.__cause__).__name__]
        """,
        tmp_path,
    )
    assert result["scipy"] == result["scipy.optimize"] == "SciPy " + REINSTALL
    assert result["mujoco"] == "MuJoCo " + REINSTALL
    for other in ("matplotlib", "None"):
        assert result[other].startswith("unexpected ModuleNotFoundError")
    assert result["wrapped"] == ["SynergyError", "ImportError"]
