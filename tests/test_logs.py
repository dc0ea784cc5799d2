"""The solver's log: one logger tree whatever the package is installed as, its level set by the flags."""

import json
import logging
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from test_cli import small_csv  # noqa: F401  (the fixture: two seconds of the sample's EMG)

from synergy_addon import cli, logs
from synergy_addon.errors import SynergyWarning

ROOT_DIR = Path(__file__).resolve().parents[1]
SAMPLES = ROOT_DIR / "samples" / "throwing"


@pytest.fixture
def tree():
    """The ``synergy_addon`` logger, its level, handlers and propagation restored after the test."""
    root = logging.getLogger(logs.ROOT)
    saved = root.level, list(root.handlers), root.propagate
    yield root
    root.setLevel(saved[0])
    root.handlers[:] = saved[1]
    root.propagate = saved[2]


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@pytest.mark.parametrize(
    "module",
    [
        "synergy_addon.mocap.reader",
        "bl_ext.user_default.synergy_control.synergy_addon.mocap.reader",
        "bl_ext.synergy_addon.synergy_control.synergy_addon.mocap.reader",  # a repository of that name
    ],
)
def test_logger_names_map_into_the_tree(module, tree):
    assert logs.logger_name(module) == "synergy_addon.mocap.reader"
    assert logs.get_logger(module) is logging.getLogger("synergy_addon.mocap.reader")
    records = _Records()
    logs.set_level("info", handler=records)
    logs.get_logger(module).info("marker set %s chosen", "pig")
    logs.get_logger(module).debug("an iteration")
    assert records.messages == ["marker set pig chosen"]
    if module.startswith("bl_ext."):
        # negative control: inside Blender the module's own name is outside the tree the level is set on
        logging.getLogger(module).warning("outside")
        assert records.messages == ["marker set pig chosen"]


def test_names_outside_the_package_go_below_the_root():
    assert logs.logger_name("__main__") == "synergy_addon.__main__"
    assert logs.logger_name("synergy_addon") == "synergy_addon"


def test_set_level_takes_the_enum_its_spelling_or_a_number(tree):
    assert logs.set_level(logs.LogLevel.DEBUG) == logging.DEBUG and tree.level == logging.DEBUG
    assert logs.set_level(" Info") == logging.INFO and tree.level == logging.INFO
    assert logs.set_level(logging.ERROR) == logging.ERROR and tree.level == logging.ERROR
    with pytest.raises(ValueError, match=r"unknown log level 'loud': use one of error, warning, info, debug"):
        logs.set_level("loud")
    for bad in (True, -1, 2.5, None):
        with pytest.raises(ValueError, match="error, warning, info, debug"):
            logs.set_level(bad)
    assert tree.level == logging.ERROR  # a refused level leaves the tree as it was


def test_the_flags_give_the_level():
    flags = {
        (0, False): "warning",
        (0, True): "error",
        (1, False): "info",
        (2, False): "debug",
        (1, True): "info",
    }
    assert {k: logs.level_from_flags(*k).value for k in flags} == flags
    assert logs.LogLevel("warning").number == logging.WARNING


@pytest.fixture(scope="module")
def small_c3d(tmp_path_factory) -> Path:
    """The first 60 frames of the throwing sample's markers."""
    from synergy_addon.io import read_c3d, write_c3d
    from synergy_addon.recording import MarkerRecording

    markers = read_c3d(SAMPLES / "throwing.c3d").markers
    path = tmp_path_factory.mktemp("c3d") / "small.c3d"
    write_c3d(path, MarkerRecording(markers.labels, markers.rate_hz, markers.positions[:60]))
    return path


def _command(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "synergy_addon", *args],
        cwd=ROOT_DIR,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_verbose_motion_says_its_steps_on_stderr(small_c3d, tmp_path):
    loud = _command("-v", "motion", str(small_c3d), "--out", str(tmp_path / "v"))
    assert loud.returncode == 0, loud.stderr
    for step in (
        r"INFO: .*small\.c3d: input kind markers",
        r"INFO: marker set '\w+' chosen: ",
        r"INFO: calibration: 20 frame\(s\) of 60, the posture solved",
        r"INFO: hip joint centre rule: \w+ \(",
        r"INFO: inverse kinematics: 60 frame\(s\), marker RMS [\d.]+ mm",
    ):
        assert re.search(step, loud.stderr), (step, loud.stderr)
    assert "DEBUG" not in loud.stderr and "INFO" not in loud.stdout  # the log is on stderr only
    plain = _command("motion", str(small_c3d), "--out", str(tmp_path / "p"))
    assert plain.returncode == 0, plain.stderr
    assert "INFO" not in plain.stderr  # negative control: no -v, no steps
    # the log changes nothing in the results
    assert (tmp_path / "v" / "small.mot").read_bytes() == (tmp_path / "p" / "small.mot").read_bytes()


def test_quiet_hides_warnings_and_debug_shows_the_nmf_restarts(small_csv, tmp_path, capsys, tree):  # noqa: F811
    err, docs = {}, {}
    for name, flags in (("plain", []), ("q", ["-q"]), ("v", ["-v"]), ("vv", ["-vv"])):
        out = tmp_path / name
        with warnings.catch_warnings():
            warnings.simplefilter("always", SynergyWarning)
            code = cli.main(
                [*flags, "extract", str(small_csv), "--out", str(out), "--no-plots", "--restarts", "2"]
            )
        assert code == 0
        err[name] = capsys.readouterr().err
        docs[name] = json.loads((out / "synergies.json").read_text())
    assert "warning: " in err["plain"] and "noise only" in err["plain"] and "INFO" not in err["plain"]
    assert "warning" not in err["q"] and "INFO" not in err["q"]  # -q: errors only
    for step in ("INFO: EMG channels picked: ", "INFO: input kind: emg (auto", "INFO: suggested N = "):
        assert step in err["v"] and step not in err["plain"], step
    assert "warning: " in err["v"] and "DEBUG" not in err["v"]
    assert "DEBUG: NMF N=1 restart 1/2 from NNDSVDa: VAF " in err["vv"]
    assert all(d == docs["plain"] for d in docs.values())  # the same synergies whatever is logged
