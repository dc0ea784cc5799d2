"""House rules: the solver never imports bpy; the manifest is complete; functions and modules
stay short; every test file has a negative control."""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib

import pytest
from conftest import REPO

FORBIDDEN = {"bpy", "mathutils", "bmesh", "bgl", "gpu", "blf"}


def blender_imports(paths) -> list[str]:
    """``file:line imports name`` for each absolute import of a Blender module in ``paths``."""
    offenders = []
    for path in paths:
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            offenders += [
                f"{path.name}:{node.lineno} imports {n}" for n in names if n.split(".")[0] in FORBIDDEN
            ]
    return offenders


def test_solver_never_imports_blender_modules(tmp_path):
    assert not blender_imports(sorted((REPO / "synergy_addon").rglob("*.py")))
    # negative control: the scan finds each way of importing Blender, even inside a function
    bad = tmp_path / "bad.py"
    bad.write_text(
        "import numpy\ndef f():\n    import bpy\n    from mathutils.geometry import x\nimport bmesh as b\n"
    )
    assert sorted(blender_imports([bad])) == ["bad.py:3 imports bpy", "bad.py:4 imports mathutils.geometry",
                                      "bad.py:5 imports bmesh"]  # fmt: skip


def test_solver_imports_without_blender_in_a_fresh_interpreter():
    # Import every module of the solver with bpy made unimportable.
    code = (
        "import sys, importlib, pkgutil\n"
        "sys.modules['bpy'] = None\n"
        "import synergy_addon\n"
        "for m in pkgutil.walk_packages(synergy_addon.__path__, 'synergy_addon.'):\n"
        "    if not m.name.endswith('__main__'):\n"
        "        importlib.import_module(m.name)\n"
        "print(len(list(pkgutil.walk_packages(synergy_addon.__path__, 'synergy_addon.'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, capture_output=True, text=True)
    assert int(out.stdout.split()[-1]) > 30  # the walk really reached the subpackages


def manifest_problems(manifest: dict) -> list[str]:
    """What a Blender 4.2+ extension manifest lacks that this extension needs."""
    want = {"schema_version": "1.0.0", "blender_version_min": "4.2.0", "license": ["SPDX:GPL-3.0-or-later"]}
    problems = [f"{k} is {manifest.get(k)!r}, not {v!r}" for k, v in want.items() if manifest.get(k) != v]
    if not manifest.get("permissions", {}).get("files"):
        problems.append("no files permission")
    excluded = manifest.get("build", {}).get("paths_exclude_pattern", [])
    problems += [f"{p} not excluded from the zip" for p in ("/tests/", "/tools/", "/benchmarks/", "/samples/", "/.ci/")
                 if p not in excluded]  # fmt: skip
    return problems


def test_manifest_declares_what_blender_needs():
    manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text(encoding="utf-8"))
    assert manifest_problems(manifest) == []
    # negative control: a manifest that ships the tests and has no licence is refused
    broken = {**manifest, "license": [], "build": {"paths_exclude_pattern": ["/tools/"]}}
    assert len(manifest_problems(broken)) == 5


def test_cli_help_lists_every_command_with_its_help(capsys):
    from synergy_addon import cli

    modules = list(cli._command_modules())
    names = [m.NAME for m in modules]
    assert {"extract", "motion", "solve", "demo"} <= set(names)
    assert cli.main([]) == 2  # no command: the help, and a usage exit status
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps the help lines
    # each command is listed with the first words of its own HELP sentence
    missing = [m.NAME for m in modules if f"{m.NAME} {' '.join(m.HELP.split()[:4])}" not in text]
    assert not missing
    # negative control: a command that is not registered is not in the help, and is refused
    assert "nonsense Extract" not in text
    with pytest.raises(SystemExit) as exc:
        cli.main(["nonsense"])
    assert exc.value.code == 2 and "invalid choice: 'nonsense'" in capsys.readouterr().err


# The house's sizes (issue "One house"): no function over 80 lines, no module over
# about 500, and every test file with a marked negative control for its main claim.
MAX_FUNCTION_LINES = 80
MAX_MODULE_LINES = 500
CODE = ("synergy_addon", "operators", "panels", "samples", "benchmarks", "tools", "tests")


def _python_files() -> list:
    return sorted(p for folder in CODE for p in (REPO / folder).rglob("*.py"))


def long_functions(paths, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    """``file:line name (n lines)`` of each function or method longer than ``limit`` lines."""
    found = []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > limit:
                    found.append(f"{path.name}:{node.lineno} {node.name} ({n} lines)")
    return found


def long_modules(paths, limit: int = MAX_MODULE_LINES) -> list[str]:
    """``file (n lines)`` of each file longer than ``limit`` lines."""
    found = []
    for path in paths:
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > limit:
            found.append(f"{path.name} ({n} lines)")
    return found


def unmarked_test_files(paths) -> list[str]:
    """The test files whose text never says ``negative control``."""
    return [p.name for p in paths if "negative control" not in p.read_text(encoding="utf-8").lower()]


def test_no_function_over_80_lines_and_no_module_over_500(tmp_path):
    files = _python_files()
    assert len(files) > 150  # the scan sees the tree
    assert not long_functions(files)
    assert not long_modules(files)
    # negative control: an 81-line function in a 501-line module is found, and only over the limits
    long = tmp_path / "long.py"
    long.write_text("def f():\n" + "    x = 1\n" * 79 + "    return x\n" + "\n" * 420)
    assert long_functions([long]) == ["long.py:1 f (81 lines)"]
    assert long_functions([long], limit=81) == []
    assert long_modules([long]) == ["long.py (501 lines)"]
    assert long_modules([long], limit=501) == []


def test_every_test_file_has_a_marked_negative_control(tmp_path):
    unmarked = unmarked_test_files(sorted((REPO / "tests").glob("test_*.py")))
    assert not unmarked, f"test files without a '# negative control:' for their main claim: {unmarked}"
    # negative control: a test file without one is named
    bare = tmp_path / "test_bare.py"
    bare.write_text("def test_x():\n    assert 1 + 1 == 2\n")
    assert unmarked_test_files([bare]) == ["test_bare.py"]
