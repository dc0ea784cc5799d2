"""The command line's exit statuses, messages, logging levels and output-folder checks."""

from __future__ import annotations

import json
import logging
import os
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
from mutate import set_c3d_number

from synergy_addon import cli
from synergy_addon.errors import InputError, SynergyWarning

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "samples" / "throwing"


@pytest.fixture
def small_csv(tmp_path) -> Path:
    """Two seconds of the throwing sample's EMG (six channels at 1 kHz)."""
    lines = (SAMPLES / "throwing_emg.csv").read_text().splitlines()[:2001]
    path = tmp_path / "emg.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def _extract(path, out, *extra) -> int:
    args = ["extract", str(path), "--out", str(out), "--no-plots", "--quiet", "--restarts", "1", *extra]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        return cli.main(args)


def test_exit_0_1_2(small_csv, tmp_path, capsys):
    assert _extract(small_csv, tmp_path / "out") == 0
    assert (tmp_path / "out" / "synergies.json").is_file()
    capsys.readouterr()
    assert _extract(tmp_path / "missing.csv", tmp_path / "out2") == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "missing.csv" in err and "Traceback" not in err
    assert cli.main([]) == 2  # no command
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done = subprocess.run([sys.executable, "-m", "synergy_addon", "extract"], capture_output=True, text=True,
                          env=env, timeout=60)  # fmt: skip
    assert done.returncode == 2 and "required: FILE" in done.stderr


def test_internal_error_is_exit_3_with_a_saved_traceback(small_csv, tmp_path, monkeypatch, capsys):
    from synergy_addon.commands import extract

    monkeypatch.setenv("SYNERGY_CRASH_DIR", str(tmp_path / "crashes"))

    def broken(args):
        return 1 / 0

    monkeypatch.setattr(extract, "run", broken)
    assert cli.main(["extract", str(small_csv)]) == 3
    err = capsys.readouterr().err
    assert "internal error: ZeroDivisionError" in err and "Traceback" not in err
    assert "synergy_addon 0." in err and "command: python -m synergy_addon extract" in err
    saved = list((tmp_path / "crashes").iterdir())
    assert len(saved) == 1 and str(saved[0]) in err
    text = saved[0].read_text()
    assert "Traceback (most recent call last)" in text and "1 / 0" in text
    # negative control: a refusal is not an internal error
    monkeypatch.setattr(extract, "run", lambda args: (_ for _ in ()).throw(InputError("bad", path="x.csv")))
    assert cli.main(["extract", str(small_csv)]) == 1
    assert len(list((tmp_path / "crashes").iterdir())) == 1


def test_verbose_and_quiet_set_the_log_level(small_csv, monkeypatch, capsys):
    from synergy_addon.commands import motion

    def talk(args):
        logging.getLogger("synergy_addon.test").info("a step")
        warnings.warn("something changed", SynergyWarning, stacklevel=2)
        return 0

    monkeypatch.setattr(motion, "run", talk)
    outputs = {}
    for flags in ([], ["-v"], ["-q"]):
        assert cli.main([*flags, "motion", str(small_csv)]) == 0
        outputs[" ".join(flags)] = capsys.readouterr().err
    assert "INFO: a step" in outputs["-v"] and "INFO" not in outputs[""]
    assert "warning: something changed" in outputs[""] and "warning" not in outputs["-q"]
    assert cli.main(["motion", str(small_csv), "--verbose"]) == 0  # after the command too
    assert "INFO: a step" in capsys.readouterr().err


def test_damaged_c3d_is_refused_at_once_by_motion(tmp_path, capsys):
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(set_c3d_number((SAMPLES / "throwing.c3d").read_bytes(), "POINT:USED", 32767))
    t = time.perf_counter()
    assert cli.main(["motion", str(bad), "--out", str(tmp_path / "o")]) == 1
    assert time.perf_counter() - t < 10  # it ran past 60 s before
    err = capsys.readouterr().err
    assert "POINT:USED" in err and "32767" in err and "cut short" not in err  # not blamed on truncation
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.c3d"]


def test_processing_errors_name_the_config_and_the_section(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[emg]\nfile = "x.csv"\n[processing]\nband_low_hz = -3.0\n')
    assert cli.main(["solve", str(cfg), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert str(cfg) in err and "processing.band_low_hz" in err and "[processing]" in err


def test_target_rate_above_the_signal_is_refused_with_the_size(small_csv, tmp_path, capsys):
    assert _extract(small_csv, tmp_path / "o", "--rate", "1e5") == 1
    err = capsys.readouterr().err
    assert "100000 Hz is above the recording's 1000 Hz" in err and "MiB" in err
    assert _extract(small_csv, tmp_path / "o", "--rate", "1000") == 0  # negative control: at the rate itself


def test_locked_folder_says_who_holds_it(small_csv, tmp_path, capsys):
    out = tmp_path / "out"
    lock = tmp_path / ".out.synergy-lock"
    # pid 1 always runs: a live holder
    info = {
        "pid": 1,
        "host": socket.gethostname(),
        "command": "solve a.toml",
        "started": "2026-01-01T10:00:00",
    }
    lock.write_text(json.dumps(info))
    assert _extract(small_csv, out) == 1
    err = capsys.readouterr().err
    assert (
        "another run is writing this folder: pid 1" in err and "'solve a.toml'" in err and "10:00:00" in err
    )
    assert not out.exists()
    info["pid"] = 2**22 + 12345  # a pid that does not run: a stale lock, taken over
    lock.write_text(json.dumps(info))
    assert _extract(small_csv, out) == 0 and not lock.exists()


def test_solve_refuses_a_non_empty_folder_before_the_work(tmp_path, capsys):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "thesis.tex").write_text("keep")
    cfg = REPO / "samples" / "configs" / "throwing.toml"
    t = time.perf_counter()
    assert cli.main(["solve", str(cfg), "--out", str(out)]) == 1
    assert time.perf_counter() - t < 10
    assert "not empty" in capsys.readouterr().err and [p.name for p in out.iterdir()] == ["thesis.tex"]


@pytest.mark.skipif(os.name == "nt" or not Path("/sys").is_dir(), reason="needs a read-only /sys")
def test_unwritable_output_is_refused_before_reading(small_csv, capsys):
    assert _extract(small_csv, "/sys/synergy-out") == 1
    assert "cannot write in '/sys'" in capsys.readouterr().err


def _throwing_config(tmp_path, **replace) -> Path:
    text = (REPO / "samples" / "configs" / "throwing.toml").read_text()
    text = text.replace('"../throwing/', f'"{SAMPLES}/')
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "throwing.toml"
    path.write_text(text)
    return path


def test_solve_with_an_envelope_rate_above_the_emg_is_refused_up_front(tmp_path, capsys):
    cfg = _throwing_config(tmp_path, **{"target_rate_hz = 100.0": "target_rate_hz = 1e5"})
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        assert cli.main(["solve", str(cfg), "--out", str(tmp_path / "o"), "--no-plots"]) == 1
    assert time.perf_counter() - t < 30  # it ran past 60 s before
    err = capsys.readouterr().err
    assert "100000 Hz is above the recording's 1000 Hz" in err and "MiB" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["throwing.toml"]  # nothing written


def test_emg_format_of_the_config_reaches_the_reader(tmp_path):
    from synergy_addon.config import load_config
    from synergy_addon.pipeline import read_pipeline_emg

    (tmp_path / "emg.bin").write_bytes((SAMPLES / "throwing.c3d").read_bytes())
    cfg = _throwing_config(
        tmp_path, **{f'file = "{SAMPLES}/throwing.c3d"': 'file = "emg.bin"\nformat = "c3d"'}
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        rec = read_pipeline_emg(load_config(cfg))
        assert rec.rate_hz == 1000.0 and len(rec.channels) == 6
        # negative control: without the format the extension decides, and .bin is no EMG file
        cfg.write_text(cfg.read_text().replace('format = "c3d"\n', ""))
        with pytest.raises(InputError, match="unknown file type '.bin'"):
            read_pipeline_emg(load_config(cfg))


@pytest.mark.skipif(os.name == "nt" or not Path("/sys").is_dir(), reason="needs a read-only /sys")
def test_motion_to_an_unwritable_folder_is_refused_before_the_work(tmp_path, capsys):
    mot = tmp_path / "take.mot"
    mot.write_text((SAMPLES / "throwing.mot").read_text())
    assert cli.main(["motion", str(mot), "--out", "/sys/synergy-out"]) == 1
    assert "cannot write in '/sys'" in capsys.readouterr().err


def test_size_budgets_refuse_with_the_estimate():
    import numpy as np

    from synergy_addon.io.limits import check_array_size, check_envelope_rate, check_simulation_budget
    from synergy_addon.recording import Recording

    check_simulation_budget(2.0, 1e-3)  # the throwing window: 2000 steps
    with pytest.raises(InputError, match=r"30 s at a time step of 0.0001 s takes 3e\+05 simulation steps"):
        check_simulation_budget(30.0, 1e-4)
    rec = Recording(["a"], 1000.0, np.zeros((1, 1000)), source="emg.csv")
    check_envelope_rate(rec, 100.0)
    check_envelope_rate(rec, 1000.0)
    with pytest.raises(InputError, match=r"2000 Hz is above the recording's 1000 Hz.*2e\+03 samples"):
        check_envelope_rate(rec, 2000.0)
    check_array_size(1e6, path="x", what="a grid")
    with pytest.raises(InputError, match=r"a grid would hold 1e\+12 values \(7.45e\+03 GiB\)"):
        check_array_size(1e12, path="x", what="a grid")
