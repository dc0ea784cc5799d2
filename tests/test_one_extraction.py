"""One extraction: the command line, a solve and the Blender panel suggest the same N, W and VAF.

The three callers hand the same recording and settings to
``synergies.extraction.extract``; N is NOT fixed, so the VAF curve itself
decides. On the throwing sample the VAF with one synergy (0.898) lies just
below the 0.9 threshold, so any drift in processing or NMF settings between
the callers would show as another N.
"""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest
from conftest import SAMPLES

from synergy_addon import cli
from synergy_addon.config import load_config
from synergy_addon.errors import SynergyWarning
from synergy_addon.io import read_emg
from synergy_addon.synergies import extraction
from synergy_addon.synergies.emg import ProcessingSettings

CONFIG = SAMPLES / "configs" / "throwing.toml"


@pytest.fixture(scope="module")
def config():
    c = load_config(CONFIG)
    # N suggested (0), and only the replay of the raw synergies after the extraction.
    return dataclasses.replace(
        c,
        synergies=dataclasses.replace(c.synergies, n=0),
        solve=dataclasses.replace(c.solve, stages=["raw"]),
    )


def _cli_args(config, out) -> list[str]:
    p, s = config.processing, config.synergies
    windows = ",".join(f"{a:g}:{b:g}" for a, b in config.trials.windows)
    return ["extract", str(config.emg.file), "--muscles", *config.emg.muscles.values(), "--windows", windows,
            "--band", str(p["band_low_hz"]), str(p["band_high_hz"]), "--lowpass", str(p["lowpass_hz"]),
            "--rate", str(p["target_rate_hz"]), "--normalise", p["normalise"], "--threshold", str(s.threshold),
            "--restarts", str(s.restarts), "--seed", str(config.solve.seed), "--max-iter", str(s.max_iterations),
            "--out", str(out), "--no-plots", "--quiet"]  # fmt: skip


def _summary(n, suggested, W, vafs) -> dict:
    return {
        "n": int(n),
        "suggested": int(suggested),
        "W": np.asarray(W, dtype=float),
        "vafs": np.asarray(vafs),
    }


def assert_same_extraction(a: dict, b: dict) -> None:
    """Same N, same suggested N, same W and VAF curve (to 1e-12: one code path, one seed)."""
    assert (a["n"], a["suggested"]) == (b["n"], b["suggested"])
    assert a["W"].shape == b["W"].shape
    np.testing.assert_allclose(a["W"], b["W"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a["vafs"], b["vafs"], rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def by_cli(config, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "syn"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        assert cli.main(_cli_args(config, out)) == 0
    doc = json.loads((out / "synergies.json").read_text())
    assert doc["n_chosen_by"] == "suggested"
    return _summary(doc["n"], doc["suggested_n"], doc["W"], [c["vaf"] for c in doc["vaf_curve"]])


@pytest.fixture(scope="module")
def by_pipeline(config):
    from synergy_addon.pipeline import run_pipeline

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        r = run_pipeline(config)
    return _summary(r.n_synergies, r.n_suggested, r.W, r.vaf_curve)


def _operator_settings(config):
    """The operator's ExtractionSettings fields for the same inputs (as settings_from_scene fills them)."""
    p, s = config.processing, config.synergies
    return {
        "channels": list(config.emg.muscles.values()),
        "muscles": list(config.emg.muscles),
        "n": 0,
        "vaf_threshold": s.threshold,
        "restarts": s.restarts,
        "seed": config.solve.seed,
        "windows": [tuple(w) for w in config.trials.windows],
        "processing": {k: p[k] for k in ("band_low_hz", "band_high_hz", "lowpass_hz", "target_rate_hz")},
    }


def test_cli_and_solve_suggest_the_same_n_w_and_vaf(by_cli, by_pipeline):
    print("suggested N", by_cli["suggested"], "VAF curve", np.round(by_cli["vafs"], 4))
    assert by_cli["suggested"] == 2 and by_cli["n"] == 2
    # the first point sits just below the threshold: N is decided by the curve, not by a default
    assert 0.88 < by_cli["vafs"][0] < 0.9 <= by_cli["vafs"][1]
    assert_same_extraction(by_cli, by_pipeline)


def test_the_operators_settings_give_the_same_extraction(config, by_cli):
    # What operators/synergies.py::extract hands to the extraction, without bpy.
    s = _operator_settings(config)
    rec = read_emg(config.emg.file, channels=s["channels"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        ex = extraction.extract(
            rec,
            ProcessingSettings(**s["processing"]),
            n=None,
            threshold=s["vaf_threshold"],
            options=extraction.NmfOptions(restarts=s["restarts"], seed=s["seed"]),
            windows=s["windows"],
            muscles=s["muscles"],
        )
    assert ex.chosen.muscles == s["muscles"]
    assert_same_extraction(by_cli, _summary(ex.chosen.n, ex.suggested_n, ex.chosen.W, ex.vafs))


def test_a_drift_between_callers_is_caught(config, by_cli):
    """Negative controls: the comparison fails for the drifts the one extraction removed."""
    rec = read_emg(config.emg.file, channels=list(config.emg.muscles.values()))
    windows = [tuple(w) for w in config.trials.windows]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        # another envelope low-pass (a default that differs between callers)
        lowpass = extraction.extract(rec, ProcessingSettings(lowpass_hz=8.0), windows=windows)
        # another NMF stopping tolerance
        loose = extraction.extract(rec, windows=windows, options=extraction.NmfOptions(tol=1e-3))
    for drift in (lowpass, loose):
        with pytest.raises(AssertionError):
            assert_same_extraction(
                by_cli, _summary(drift.chosen.n, drift.suggested_n, drift.chosen.W, drift.vafs)
            )
    # and N really hangs on the curve: a threshold just below VAF(1) suggests one synergy
    assert extraction.suggest_n(by_cli["vafs"], by_cli["vafs"][0] - 1e-3) == 1


@pytest.mark.blender
def test_the_operator_function_in_blender_gives_the_same_extraction(config, by_cli, tmp_path):
    from test_blender_support import run_blender

    code = f"""
    from synergy_control.operators import synergies as S
    from synergy_control.synergy_addon.io import read_emg
    from synergy_control.synergy_addon.progress import no_progress
    s = S.ExtractionSettings(**{_operator_settings(config)!r})
    r = S.extract(read_emg({str(config.emg.file)!r}, channels=s.channels), s, no_progress, None)
    RESULT.update(n=int(r["n"]), W=r["W"].tolist(), vafs=[float(v) for v in r["vaf_curve"]])
    """
    r = run_blender(code, tmp_path)
    # the operator stores N as chosen = suggested (N not fixed)
    assert_same_extraction(by_cli, _summary(r["n"], r["n"], r["W"], r["vafs"]))
