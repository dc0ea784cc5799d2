"""The extract command and the real pyomeca recording: C3D = CSV envelopes, VAF curve, outputs, errors."""

from __future__ import annotations

import json
import warnings
from dataclasses import replace

import numpy as np
import pytest
from conftest import ARM_LIFTING_C3D
from goldens import assert_image_matches, golden_values

from synergy_addon import cli
from synergy_addon.commands import extract as X
from synergy_addon.errors import InputError, SynergyWarning
from synergy_addon.synergies.emg import ProcessingSettings, process_emg
from synergy_addon.synergies.nmf import extract_synergies, match_synergies, vaf_curve
from synergy_addon.testing.synthetic import bump_coefficients, raw_emg_from_envelopes

PYOMECA = "pyomeca_arm_lifting"
ARM = ARM_LIFTING_C3D
W_TRUE = np.array([[0.9, 0.1], [0.7, 0.2], [0.1, 0.8], [0.2, 0.9], [0.5, 0.5], [0.05, 0.6]])


def _read(path, channels=None):
    from synergy_addon.io import read_emg

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)  # the unused slots the reader reports
        return read_emg(path, channels=channels)


@pytest.fixture(scope="module")
def pyomeca_envelopes():
    if not ARM.is_file():
        pytest.skip(f"the real arm-lifting recording is not at {ARM} (set SYNERGY_SHARED_DATA)")
    rec = _read(ARM)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SynergyWarning)  # real EMG: nothing flat, saturated or gapped
        return process_emg(rec)


def test_c3d_and_csv_export_give_the_same_envelopes(shared_data):
    from synergy_addon.io import read_c3d

    folder = shared_data / PYOMECA
    csv = _read(folder / "analogs.csv")
    labels = read_c3d(folder / "markers_analogs.c3d").analogs.channels
    # the C3D labels are 'Muscle.EMGk'; the CSV export names the same slot 'EMGk'
    by_slot = {lab.split(".", 1)[1]: lab for lab in labels if "." in lab}
    c3d = _read(folder / "markers_analogs.c3d", channels=[by_slot[c] for c in csv.channels])
    assert len(csv.channels) == 13
    # The CSV export prints 7 decimal places of volts (e.g. -1.12E-05), so the raw samples
    # differ by up to 5e-8 V, which is up to 0.5 % of a sample of the weakest muscles.
    raw_diff = np.abs(c3d.data - csv.data).max()
    assert raw_diff <= 5.01e-8
    a = process_emg(c3d, ProcessingSettings(normalise="none")).data
    b = process_emg(csv, ProcessingSettings(normalise="none")).data
    assert a.shape == b.shape == (13, 580)
    rel = np.abs(a - b).max() / np.abs(a).max()
    print(f"C3D vs CSV: raw {raw_diff:.2e} V, envelopes {np.abs(a - b).max():.2e} V, relative {rel:.2e}")
    # the low-pass averages the rounding: the envelopes agree 5x better than the raw samples
    assert np.abs(a - b).max() < raw_diff / 4
    assert rel < 2e-5
    # and the processing itself adds nothing: the same samples give bit-identical envelopes
    same = process_emg(replace(csv, data=c3d.data.copy()), ProcessingSettings(normalise="none")).data
    np.testing.assert_array_equal(same, a)


def test_generated_c3d_and_csv_give_the_same_envelopes():
    # The same check on the generated sample's two files (written by this project), so it
    # runs without ../shared/data: the CSV holds the C3D's EMG in 0.1 uV steps.
    from conftest import SAMPLES

    c3d = _read(SAMPLES / "throwing" / "throwing.c3d")
    csv = _read(SAMPLES / "throwing" / "throwing_emg.csv")
    assert c3d.channels == csv.channels
    raw_diff = np.abs(c3d.data - csv.data).max()
    assert raw_diff <= 0.0501e-6  # half a 0.1 uV step
    none = ProcessingSettings(normalise="none")
    a, b = process_emg(c3d, none).data, process_emg(csv, none).data
    rel = np.abs(a - b).max() / np.abs(a).max()
    print(
        f"generated C3D vs CSV: raw {raw_diff:.2e} V, envelopes {np.abs(a - b).max():.2e} V, relative {rel:.2e}"
    )
    assert np.abs(a - b).max() < raw_diff / 3 and rel < 5e-5
    # negative control: a 0.1 % gain error in one file breaks the same bound
    scaled = process_emg(replace(csv, data=csv.data * 1.001), none).data
    assert not np.abs(a - scaled).max() / np.abs(a).max() < 5e-5


def test_pyomeca_vaf_curve_close_to_the_readme(pyomeca_envelopes):
    A = pyomeca_envelopes.data
    assert A.shape == (13, 580)
    curve = vaf_curve(A, 4, restarts=3)
    vafs = np.array([s.vaf for s in curve])
    print("pyomeca VAF N=1..4:", np.round(vafs, 4))
    # The pyomeca README quotes about 0.86, 0.91, 0.94, 0.955 for its own processing.
    np.testing.assert_allclose(vafs, [0.86, 0.91, 0.94, 0.955], atol=0.02)
    golden = golden_values(
        "pyomeca_vaf_curve",
        {"vaf": [round(float(v), 4) for v in vafs], "atol": 0.002},
        "tests/test_extract.py::test_pyomeca_vaf_curve_close_to_the_readme",
        "VAF for N = 1..4 of the 13 EMG channels of pyomeca's arm-lifting markers_analogs.c3d, default "
        "processing (Appendix A), 3 restarts; atol covers other BLAS and NMF restarts",
    )
    np.testing.assert_allclose(vafs, golden["vaf"], atol=golden["atol"])
    # negative control: the same bound refuses the curve of another processing (20 Hz envelope low-pass)
    other = vaf_curve(process_emg(_read(ARM), ProcessingSettings(lowpass_hz=20.0)).data, 4, restarts=1)
    assert not np.allclose([s.vaf for s in other], golden["vaf"], atol=golden["atol"])
    assert np.all(np.diff(vafs) > 0)
    assert all(s.converged for s in curve)


def _vaf_at_least_scikit_learn(A: np.ndarray) -> None:
    from sklearn.decomposition import NMF

    for n in (2, 3):
        ours = extract_synergies(A, n, restarts=3).vaf
        m = NMF(n, init="nndsvda", solver="cd", max_iter=1000, tol=1e-6, random_state=0)
        Wm = m.fit_transform(A)
        ref = 1 - np.sum((A - Wm @ m.components_) ** 2) / np.sum(A**2)
        assert ours >= ref - 1e-4, (n, ours, ref)
        # negative control: one synergy fewer does not reach scikit-learn's N
        assert extract_synergies(A, n - 1, restarts=1).vaf < ref - 1e-4, n


def test_pyomeca_vaf_at_least_scikit_learn(pyomeca_envelopes):
    _vaf_at_least_scikit_learn(pyomeca_envelopes.data)


def test_generated_sample_vaf_at_least_scikit_learn():
    # The same comparison on the generated throwing sample, so it runs without ../shared/data.
    from conftest import SAMPLES

    rec = _read(SAMPLES / "throwing" / "throwing.c3d")
    _vaf_at_least_scikit_learn(process_emg(rec).data)


def _synthetic_recording(seed=21):
    C = bump_coefficients(1000, 100.0, [[1.0, 4.0, 7.0], [2.2, 5.3, 8.3]], 0.25)
    rec = raw_emg_from_envelopes(
        W_TRUE @ C, 100.0, 1000.0, seed=seed, channels=["DA", "DP", "BI", "TR", "WF", "WE"]
    )
    rec.source = "synthetic.c3d"
    return rec


def test_extract_and_write_outputs(tmp_path):
    rec = _synthetic_recording()
    result = X.extract(rec, windows=[(0.2, 3.0), (3.0, 6.0), (6.0, 9.8)], restarts=3)
    assert result.suggested_n == 2  # two synergies were put in
    assert result.chosen.n == 2 and not result.n_given
    assert result.trials.n_trials == 3
    np.testing.assert_allclose(result.trials.data.max(axis=1), 1.0)  # peak across the trials
    # the synergies put in come back: peak normalisation scales each muscle's row by its peak
    truth = W_TRUE / W_TRUE.max(0)
    _, cos = match_synergies(truth, result.chosen.W)
    print("recovery cosines", np.round(cos, 4))
    assert np.all(cos >= 0.95)
    # negative control: the same bound refuses the truth with its muscles in the wrong order
    assert not np.all(match_synergies(truth[::-1], result.chosen.W)[1] >= 0.95)
    out = X.write_outputs(result, tmp_path / "out", input_file="synthetic.c3d")
    names = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))  # the manifest is hidden
    assert names == sorted(X.OUTPUT_FILES)
    doc = json.loads((out / "synergies.json").read_text())
    assert doc["muscles"] == rec.channels
    assert doc["n"] == 2 and doc["suggested_n"] == 2
    assert np.array(doc["W"]).shape == (6, 2)
    np.testing.assert_allclose(np.linalg.norm(np.array(doc["W"]), axis=0), 1.0)
    assert [c["n"] for c in doc["vaf_curve"]] == [1, 2, 3, 4, 5, 6]
    assert doc["vaf"] == pytest.approx(result.chosen.vaf)
    assert set(doc["vaf_per_muscle"]) == set(rec.channels)
    assert doc["processing"] == ProcessingSettings().to_dict()
    assert doc["input_file"] == "synthetic.c3d"
    assert doc["trials"]["boundaries"] == [int(b) for b in result.trials.boundaries]
    coef = np.genfromtxt(out / "coefficients.csv", delimiter=",", names=True)
    assert coef.dtype.names == ("time_s", "c1", "c2")
    assert len(coef) == result.trials.data.shape[1]
    np.testing.assert_allclose(coef["c1"], result.chosen.C[0], rtol=1e-8, atol=1e-12)
    env = np.genfromtxt(out / "envelopes.csv", delimiter=",", names=True)
    assert env.dtype.names == ("time_s", *rec.channels)
    # the figures look as they did when they were checked by eye (tests/golden/README.md)
    for name in ("synergies", "coefficients", "vaf_curve"):
        assert_image_matches(out / f"{name}.png", f"extract_{name}", PRODUCED_BY)
    # one trial's coefficients back out
    assert result.trials.coefficients_of_trial(result.chosen.C, 1).shape == (2, 300)
    # writing again replaces the folder, leaving nothing beside it
    X.write_outputs(result, tmp_path / "out", plots=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert not (tmp_path / "out" / "synergies.png").exists()


PRODUCED_BY = "tests/test_extract.py::test_extract_and_write_outputs"


def test_a_figure_of_other_data_differs_from_the_golden_one(tmp_path):
    """Negative control of the figure comparison: other data, or another N marked, fails it."""
    from goldens import FAILED_PIXELS_ALLOWED, GOLDEN, image_difference, read_png

    from synergy_addon import plots

    rec = _synthetic_recording()
    result = X.extract(rec, windows=[(0.2, 3.0), (3.0, 6.0), (6.0, 9.8)], restarts=1)
    s, tr = result.chosen, result.trials
    plots.plot_synergies(s.W[:, ::-1], s.muscles, tmp_path / "swapped.png")
    plots.plot_coefficients(s.C[::-1], tr.rate_hz, tmp_path / "coef.png", tr.boundaries, tr.labels)
    vafs = [c.vaf for c in result.curve]
    plots.plot_vaf_curve(list(range(1, 7)), vafs, tmp_path / "vaf.png", 0.9, 3)
    for drawn, golden in (("swapped", "synergies"), ("coef", "coefficients"), ("vaf", "vaf_curve")):
        diff = image_difference(
            read_png(tmp_path / f"{drawn}.png"), read_png(GOLDEN / f"extract_{golden}.png")
        )
        print(drawn, f"{100 * diff:.2f} % of the pixels differ")
        assert diff > FAILED_PIXELS_ALLOWED, drawn


def test_failed_write_leaves_nothing_half_written(tmp_path, monkeypatch):
    result = X.extract(_synthetic_recording(), n=2, restarts=1)
    from synergy_addon import plots

    def broken(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(plots, "plot_vaf_curve", broken)
    with pytest.raises(RuntimeError):
        X.write_outputs(result, tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


def test_cli_end_to_end_on_the_real_c3d(shared_data, tmp_path, capsys):
    path = shared_data / PYOMECA / "markers_analogs.c3d"
    muscles = ["Delt_ant", "Delt_post", "Biceps", "Triceps"]
    rc = cli.main(["extract", str(path), "--muscles", *muscles, "--out", str(tmp_path / "res"), "--restarts", "2",
                   "--quiet"])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0
    assert "suggested" in out and "Biceps" in out
    doc = json.loads((tmp_path / "res" / "synergies.json").read_text())
    assert doc["muscles"] == muscles
    assert doc["input_file"] == str(path)
    assert doc["envelope_rate_hz"] == 100.0
    assert doc["vaf_curve"][-1]["vaf"] > 0.999


def test_cli_options_reach_the_settings(monkeypatch, tmp_path, capsys):
    rec = _synthetic_recording()
    seen = {}

    def fake_read_emg(path, channels=None, **kw):
        seen["path"] = path
        return rec.select(channels) if channels else rec

    import synergy_addon.io as io

    monkeypatch.setattr(io, "read_emg", fake_read_emg)
    rc = cli.main(["extract", "x.c3d", "--n", "3", "--band", "20", "400", "--lowpass", "8", "--rate", "50",
                   "--normalise", "none", "--windows", "0.5:4,4:9", "--out", str(tmp_path / "o"), "--quiet",
                   "--restarts", "1", "--no-plots"])  # fmt: skip
    assert rc == 0
    doc = json.loads((tmp_path / "o" / "synergies.json").read_text())
    assert doc["n"] == 3 and doc["n_chosen_by"] == "given"
    p = doc["processing"]
    assert (p["band_low_hz"], p["band_high_hz"], p["lowpass_hz"], p["target_rate_hz"], p["normalise"]) == (
        20.0, 400.0, 8.0, 50.0, "none",
    )  # fmt: skip
    assert doc["trials"]["boundaries"] == [0, 175, 425]
    capsys.readouterr()
    # errors are one line naming the field
    rc = cli.main(["extract", "x.c3d", "--n", "7", "--out", str(tmp_path / "p"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert len(err) == 1 and err[0].startswith("error: ") and "only 6 muscles" in err[0]
    assert not (tmp_path / "p").exists()
    rc = cli.main(["extract", "x.c3d", "--windows", "0.5:20", "--out", str(tmp_path / "q"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1 and "window 1 (0.5-20 s) lies outside the recording" in err


@pytest.mark.parametrize("recording", ["pyomeca", "generated"])
def test_unknown_muscle_is_one_clear_error(recording, tmp_path, capsys):
    from conftest import SAMPLES

    if recording == "pyomeca":
        if not ARM.is_file():
            pytest.skip(f"the real arm-lifting recording is not at {ARM} (set SYNERGY_SHARED_DATA)")
        path = ARM
    else:
        path = SAMPLES / "throwing" / "throwing.c3d"  # the generated sample has a 'Biceps' channel too
    rc = cli.main(["extract", str(path), "--muscles", "Bicep", "--out", str(tmp_path / "r"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "Bicep" in err and "Did you mean 'Biceps'?" in err
    assert not (tmp_path / "r").exists()


def test_n_larger_than_muscles_in_extract():
    with pytest.raises(InputError, match="only 6 muscles"):
        X.extract(_synthetic_recording(), n=9)


def _check_activations_are_not_filtered_again(path, lowered_to: str) -> None:
    from synergy_addon.io import read_emg

    rec = read_emg(path)
    with pytest.warns(
        SynergyWarning, match="dimensionless.*band-pass, rectification and low-pass were skipped"
    ):
        result = X.extract(rec, restarts=2)
    assert result.settings.envelope_input
    # by hand: the activations at 100 Hz by linear interpolation, each divided by its peak
    t = rec.start_time_s + np.arange(result.trials.data.shape[1]) / 100.0
    by_hand = np.vstack([np.interp(t, rec.time_s, x) for x in rec.data])
    by_hand /= by_hand.max(axis=1, keepdims=True)
    np.testing.assert_allclose(result.trials.data, by_hand, rtol=1e-9, atol=1e-12)
    doc = X.synergies_document(result, str(path))
    assert doc["processing"]["envelope_input"] is True
    assert any("dimensionless" in n for n in doc["notes"])
    # negative control: --input emg forces the EMG chain (whose band edge then has to come
    # down below the file's Nyquist frequency), and the by-hand envelopes no longer match
    with pytest.warns(SynergyWarning, match=f"lowered to {lowered_to}"):
        filtered = X.extract(rec, restarts=1, input_kind="emg")
    assert not filtered.settings.envelope_input
    assert np.abs(filtered.trials.data - by_hand).max() > 0.1


def test_activations_are_not_filtered_again(shared_data):
    # OpenSim's own static-optimisation output
    path = shared_data / "opensim_arm26" / "arm26_StaticOptimization_activation.sto"
    _check_activations_are_not_filtered_again(path, "54 Hz")


def test_generated_activations_are_not_filtered_again(tmp_path):
    # The same check on an activation .sto this project writes, so it runs without ../shared/data.
    from synergy_addon.io.opensim import write_sto
    from synergy_addon.recording import Recording

    rate = 120.0  # not the envelope rate: resampling has work to do
    C = bump_coefficients(600, rate, [[1.0, 3.0], [2.0, 4.2]], 0.3)
    act = np.clip(0.02 + W_TRUE[:3] @ C, 0.0, 1.0)
    write_sto(tmp_path / "act.sto", Recording(["a", "b", "c"], rate, act, start_time_s=0.25))
    _check_activations_are_not_filtered_again(tmp_path / "act.sto", "54 Hz")


def test_output_folder_with_other_files_is_refused(tmp_path, capsys):
    result = X.extract(_synthetic_recording(), n=2, restarts=1)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("keep me")
    with pytest.raises(InputError, match="not synergy outputs \\(thesis.tex\\)"):
        X.write_outputs(result, mine, plots=False)
    assert (mine / "thesis.tex").read_text() == "keep me"
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="existing file"):
        X.write_outputs(result, tmp_path / "file", plots=False)
    # an empty folder and a previous output are fine
    empty = tmp_path / "empty"
    empty.mkdir()
    X.write_outputs(result, empty, plots=False)
    X.write_outputs(result, empty, plots=False)
    assert sorted(p.name for p in empty.iterdir() if not p.name.startswith(".")) == [
        "coefficients.csv", "envelopes.csv", "synergies.json"
    ]  # fmt: skip
    # the command checks --out (and the NMF options) before reading anything
    rc = cli.main(["extract", "missing.c3d", "--out", str(mine), "--quiet"])
    assert rc == 1 and "not synergy outputs" in capsys.readouterr().err
    rc = cli.main(["extract", "missing.c3d", "--threshold", "90", "--quiet"])
    assert rc == 1 and "--threshold is a VAF fraction" in capsys.readouterr().err


def test_trials_by_events_and_the_tail_of_the_curve(tmp_path):
    from synergy_addon.recording import Event

    rec = _synthetic_recording()
    rec.events = [Event("on", 0.5), Event("off", 3.5), Event("on", 4.0), Event("off", 9.0)]
    result = X.extract(rec, events=("on", "off"), n=5, restarts=3)
    assert result.trials.windows_s == [(0.5, 3.5), (4.0, 9.0)]
    assert list(result.trials.boundaries) == [0, 300, 800]
    np.testing.assert_allclose(result.trials.data.max(axis=1), 1.0)  # peak across the two trials
    # the threshold is reached at N = 2, so full restarts up to N = 4 and one for N = 5 (the
    # tail), unless N = 5 is the one chosen: then it is recomputed with every restart
    assert result.suggested_n == 2
    assert result.chosen.n == 5 and result.chosen.restarts == 3 and result.curve[4] is result.chosen
    suggested = X.extract(rec, events=("on", "off"), restarts=3)
    assert [c.restarts for c in suggested.curve[:5]] == [3, 3, 3, 3, 1]
    assert result.trials.coefficients_of_trial(result.chosen.C, 1).shape == (5, 500)


def test_unknown_muscle_lists_the_emg_in_use(shared_data):
    from synergy_addon.io import read_emg

    with pytest.raises(InputError) as err:
        read_emg(shared_data / PYOMECA / "markers_analogs.c3d", channels=["Bicep"])
    msg = str(err.value)
    assert "Did you mean 'Biceps'?" in msg
    # the 13 muscles by name, not the force-plate voltages or the 19 empty slots
    listed = msg.split("EMG channels in the file: ")[1].split(" (")[0].split(", ")
    assert len(listed) == 13 and "Gd_dors" in listed
    assert "Voltage.1" not in msg and "EMG12" not in msg


def test_cli_mvc_normalisation(monkeypatch, tmp_path):
    rec = _synthetic_recording()
    # the MVC: the same muscles twice as active as in the trial, in another channel order
    mvc = replace(rec.select(rec.channels[::-1]), source="mvc.c3d")
    mvc.data = 2.0 * mvc.data
    import synergy_addon.io as io

    monkeypatch.setattr(
        io,
        "read_emg",
        lambda path, channels=None, **kw: (
            (mvc if "mvc" in str(path) else rec).select(channels) if channels else rec
        ),
    )
    rc = cli.main(["extract", "trial.c3d", "--mvc", "mvc.c3d", "--n", "2", "--restarts", "1", "--no-plots",
                   "--quiet", "--out", str(tmp_path / "o")])  # fmt: skip
    assert rc == 0
    doc = json.loads((tmp_path / "o" / "synergies.json").read_text())
    assert doc["processing"]["normalise"] == "mvc"
    assert any("MVC peak (mvc.c3d)" in n for n in doc["notes"])
    env = np.genfromtxt(tmp_path / "o" / "envelopes.csv", delimiter=",", names=True)
    # envelopes scale with the EMG amplitude: the trial peaks at half its MVC
    peaks = np.array([env[m].max() for m in rec.channels])
    np.testing.assert_allclose(peaks, 0.5, rtol=1e-9)
