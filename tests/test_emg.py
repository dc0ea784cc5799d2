"""EMG processing (Appendix A): filters, Nyquist, gaps, bad channels, normalisation, ECG, trials, memory."""

from __future__ import annotations

import tracemalloc
import warnings

import numpy as np
import pytest

from synergy_addon.errors import ConfigError, InputError, SynergyWarning
from synergy_addon.recording import Event, Recording
from synergy_addon.synergies.emg import (
    EcgMethod,
    Normalisation,
    ProcessingSettings,
    TrialSet,
    design_filters,
    fill_gaps,
    min_samples,
    parse_windows,
    process_emg,
    process_trials,
    remove_ecg,
)
from synergy_addon.testing.synthetic import bump_coefficients, ecg_template, raw_emg_from_envelopes


def _sine_gain(sos, rate_hz: float, freq_hz: float) -> float:
    from scipy.signal import sosfiltfilt

    t = np.arange(int(20 * rate_hz)) / rate_hz
    x = np.sin(2 * np.pi * freq_hz * t)
    y = sosfiltfilt(sos, x)
    mid = slice(len(t) // 4, 3 * len(t) // 4)  # away from the edges
    return float(np.sqrt(np.mean(y[mid] ** 2)) / np.sqrt(np.mean(x[mid] ** 2)))


def test_band_pass_magnitude_response():
    f = design_filters(ProcessingSettings(), 2000.0)
    band = f["band_sos"]
    # zero-phase: the magnitude is |H|^2, 0.5 at both edges, 1 in the band
    assert _sine_gain(band, 2000.0, 100.0) == pytest.approx(1.0, abs=0.01)
    assert _sine_gain(band, 2000.0, 10.0) == pytest.approx(0.5, abs=0.02)
    assert _sine_gain(band, 2000.0, 450.0) == pytest.approx(0.5, abs=0.02)
    assert _sine_gain(band, 2000.0, 2.0) < 0.01
    assert _sine_gain(band, 2000.0, 900.0) < 0.01

    # Butterworth band-pass of order 4: |H|^2 = 1 / (1 + W^8), W = (f^2 - f_l f_h) / (f (f_h - f_l))
    # on pre-warped frequencies (bilinear transform)
    def warp(f):
        return 2000.0 / np.pi * np.tan(np.pi * f / 2000.0)

    for freq in (5.0, 20.0, 300.0, 600.0):
        w = (warp(freq) ** 2 - warp(10.0) * warp(450.0)) / (warp(freq) * (warp(450.0) - warp(10.0)))
        assert _sine_gain(band, 2000.0, freq) == pytest.approx(1 / (1 + w**8), rel=0.03), freq
    low = f["lowpass_sos"]
    assert _sine_gain(low, 2000.0, 6.0) == pytest.approx(0.5, abs=0.02)
    assert _sine_gain(low, 2000.0, 1.0) == pytest.approx(1.0, abs=0.01)
    assert _sine_gain(low, 2000.0, 24.0) < 1e-4


def test_upper_edge_above_nyquist_is_lowered_with_a_warning():
    with pytest.warns(SynergyWarning, match=r"450 Hz.*lowered to 225 Hz"):
        f = design_filters(ProcessingSettings(), 500.0, source="slow.c3d")
    assert f["band_hz"] == (10.0, 225.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert design_filters(ProcessingSettings(), 1000.0)["band_hz"] == (10.0, 450.0)
    rec = raw_emg_from_envelopes(np.ones((2, 300)), 100.0, 500.0, seed=0)
    with pytest.warns(SynergyWarning, match="lowered"):
        env = process_emg(rec)
    assert any("lowered to 225 Hz" in n for n in env.notes)


def test_recording_shorter_than_the_filters_is_refused():
    rec = Recording(["Biceps"], 1000.0, np.random.default_rng(0).standard_normal((1, 20)), source="short.c3d")
    need = min_samples(ProcessingSettings(), 1000.0)
    assert need > 20
    with pytest.raises(InputError, match=r"short\.c3d.*0\.020 s long.*at least") as e:
        process_emg(rec)
    assert f"{need} samples" in str(e.value)
    # longer than the padding but shorter than one period of the 6 Hz low-pass: all transient
    assert need == 167
    rec = Recording(["Biceps"], 1000.0, np.random.default_rng(0).standard_normal((1, 80)), source="cut.c3d")
    with pytest.raises(InputError, match=r"cut\.c3d.*0\.080 s long.*167 samples.*6 Hz envelope low-pass"):
        process_emg(rec)


def test_short_gap_filled_long_gap_refused():
    rate = 1000.0
    x = np.sin(np.arange(3000) / 50.0)
    y = x.copy()
    y[1000:1020] = np.nan  # 20 ms
    with pytest.warns(SynergyWarning, match="Biceps.*20 ms filled by linear interpolation"):
        z = fill_gaps(y, rate, 0.05, channel="Biceps")
    # linear between the samples either side
    np.testing.assert_allclose(z[1000:1020], np.interp(np.arange(1000, 1020), [999, 1020], [x[999], x[1020]]))
    y[2000:2100] = np.nan  # 100 ms
    with pytest.raises(
        InputError, match=r"channel 'Biceps'.*t = 2\.000 s.*gap of 100 ms.*longest gap filled is 50 ms"
    ):
        fill_gaps(y, rate, 0.05, channel="Biceps")
    data = np.random.default_rng(1).standard_normal((2, 4000)) * 1e-4
    data[1, 1500:1700] = np.nan
    rec = Recording(["Delt_ant", "Triceps"], rate, data, start_time_s=1.0, source="trial.c3d")
    with pytest.raises(InputError, match=r"trial\.c3d, channel 'Triceps', t = 2\.500 s"):
        process_emg(rec)
    # a longer max_gap_s fills it
    with pytest.warns(SynergyWarning):
        env = process_emg(rec, ProcessingSettings(max_gap_s=0.25))
    assert np.all(np.isfinite(env.data))


def test_flat_channel_refused_saturated_channel_warned():
    rng = np.random.default_rng(2)
    data = rng.standard_normal((3, 3000)) * 1e-4
    data[1] = 0.002
    rec = Recording(["a", "flat", "c"], 1000.0, data, source="f.c3d")
    with pytest.raises(InputError, match=r"f\.c3d, channel 'flat'.*flat"):
        process_emg(rec)
    data[1] = np.clip(rng.standard_normal(3000) * 1e-3, -1e-3, 1e-3)  # ~32 % of samples clipped
    with pytest.warns(SynergyWarning, match="channel 'flat' looks saturated"):
        process_emg(Recording(["a", "flat", "c"], 1000.0, data))


def test_envelope_of_constant_noise_has_the_expected_level_and_rate():
    amp = 1e-3
    # carrier well inside the pass band, so the band-pass keeps all of its power
    rec = raw_emg_from_envelopes(
        np.ones((2, 500)), 100.0, 2000.0, seed=3, amplitude_v=amp, baseline_noise_v=0.0, band_hz=(40.0, 300.0)
    )
    env = process_emg(rec, ProcessingSettings(normalise="none"))
    assert env.rate_hz == 100.0
    assert env.data.shape == (2, 500)
    assert env.data.min() >= 0.0
    # rectified Gaussian noise: mean |x| = sqrt(2/pi) * RMS
    core = env.data[:, 50:-50]
    assert np.mean(core) == pytest.approx(np.sqrt(2 / np.pi) * amp, rel=0.03)
    # negative control: without the full-wave rectification the same bound fails (the mean is ~0)
    unrectified = process_emg(rec, ProcessingSettings(normalise="none", rectify=False)).data[:, 50:-50]
    assert np.mean(unrectified) != pytest.approx(np.sqrt(2 / np.pi) * amp, rel=0.03)
    peak = process_emg(rec)
    np.testing.assert_allclose(peak.data.max(axis=1), 1.0)
    np.testing.assert_allclose(peak.data, env.data / env.data.max(axis=1, keepdims=True))
    assert any("processing settings" in n for n in peak.notes)
    kept = process_emg(rec, ProcessingSettings(target_rate_hz=None, normalise="none"))
    assert kept.rate_hz == 2000.0 and kept.n_samples == rec.n_samples


def test_mvc_normalisation_and_peak_across_trials():
    C = bump_coefficients(400, 100.0, [[2.0]], 0.3)
    trial = raw_emg_from_envelopes(np.vstack([C[0], 0.5 * C[0]]), 100.0, 1000.0, seed=4, channels=["x", "y"])
    mvc = raw_emg_from_envelopes(np.full((2, 300), 2.0), 100.0, 1000.0, seed=5, channels=["y", "x"])
    s = ProcessingSettings(normalise="mvc")
    env = process_emg(trial, s, mvc=mvc)
    raw = process_emg(trial, ProcessingSettings(normalise="none"))
    mvc_env = process_emg(mvc.select(["x", "y"]), ProcessingSettings(normalise="none"))
    np.testing.assert_allclose(env.data, raw.data / mvc_env.data.max(axis=1, keepdims=True))
    assert 0.3 < env.data.max() < 0.7  # the trial peaks at about half the MVC
    with pytest.raises(ConfigError, match="mvc"):
        process_emg(trial, s)
    with pytest.raises(InputError, match="no channel named 'x'"):
        process_emg(trial, s, mvc=mvc.select(["y"]))
    # two trials share one peak: the weaker one stays below 1
    weak = raw_emg_from_envelopes(
        np.vstack([0.5 * C[0], 0.25 * C[0]]), 100.0, 1000.0, seed=6, channels=["x", "y"]
    )
    a, b = process_trials([trial, weak])
    np.testing.assert_allclose(np.maximum(a.data.max(1), b.data.max(1)), 1.0)
    assert b.data.max() < 0.6


def test_settings_are_validated():
    with pytest.raises(ConfigError, match="band_high_hz"):
        ProcessingSettings(band_low_hz=100, band_high_hz=50).validate()
    # options are enums spelled as in the TOML and on the command line; a misspelling is one sentence
    with pytest.raises(ConfigError) as err:
        ProcessingSettings(normalise="peek").validate()
    assert err.value.field == "normalise"
    assert "unknown normalisation 'peek'; use one of peak, mvc, none. Did you mean 'peak'?" in str(err.value)
    with pytest.raises(ConfigError, match="unknown ECG method 'template'; use one of none, ica, highpass"):
        ProcessingSettings(ecg="template").validate()
    s = ProcessingSettings(normalise="mvc", ecg="ica")
    assert s.normalise is Normalisation.MVC and s.ecg is EcgMethod.ICA and s.normalise == "mvc"
    assert s.to_dict()["normalise"] == "mvc" and type(s.to_dict()["ecg"]) is str
    with pytest.raises(InputError, match="unknown ECG method 'wavelet'"):
        remove_ecg(np.zeros((2, 100)), 1000.0, method="wavelet")
    with pytest.raises(ConfigError, match="lowpass_order"):
        ProcessingSettings(lowpass_order=0).validate()
    with pytest.raises(InputError, match="no channels"):
        process_emg(Recording([], 1000.0, np.zeros((0, 100))))


def test_ecg_removal_on_synthetic_emg_with_ecg():
    W = np.array([[0.9, 0.1], [0.7, 0.2], [0.1, 0.8], [0.2, 0.9], [0.5, 0.5], [0.05, 0.6]])
    C = bump_coefficients(800, 100.0, [[1, 3.5, 6], [2, 4.5, 7]], 0.2)
    A = W @ C + 0.05
    gains = [1.0, 0.8, 0.6, 0.5, 0.3, 1.2]
    clean = raw_emg_from_envelopes(A, 100.0, 1000.0, seed=5)
    dirty = raw_emg_from_envelopes(A, 100.0, 1000.0, seed=5, ecg_amplitude_v=1e-3, ecg_gains=gains)
    from scipy.signal import sosfiltfilt

    band = design_filters(ProcessingSettings(), 1000.0)["band_sos"]
    cb = sosfiltfilt(band, clean.data, axis=1)
    db = sosfiltfilt(band, dirty.data, axis=1)
    artefact_before = np.sum((db - cb) ** 2)
    for method in ("ica", "highpass"):
        out, notes = remove_ecg(db, 1000.0, method=method)
        assert np.sum((out - cb) ** 2) < artefact_before / 5, method
        assert notes
    assert "1 of 6 components" in remove_ecg(db, 1000.0, method="ica")[1][0]
    e0 = process_emg(clean, ProcessingSettings(normalise="none")).data
    worst = {}
    for method in ("none", "ica", "highpass"):
        e = process_emg(dirty, ProcessingSettings(normalise="none", ecg=method)).data
        worst[method] = min(np.corrcoef(e[i], e0[i])[0, 1] for i in range(6))
    assert worst["none"] < 0.8
    assert worst["ica"] > 0.98
    assert worst["highpass"] > 0.98
    # the template: R peak 1 at 0.25 s
    beat = ecg_template(1000.0)
    assert beat.max() == pytest.approx(1.0) and np.argmax(beat) == 250


def _envelopes(T=600, rate=100.0):
    data = np.abs(np.sin(np.arange(T) / 30.0))[None, :] * np.array([[1.0], [0.5]])
    return Recording(["a", "b"], rate, data, start_time_s=1.0, source="env.c3d")


def test_trials_by_windows_round_trip():
    env = _envelopes()
    ts = TrialSet.from_windows(env, [(1.5, 2.5), (3.0, 4.2)])
    assert list(ts.boundaries) == [0, 100, 220]
    np.testing.assert_array_equal(ts.trial(1).data, env.data[:, 200:320])
    assert ts.trial(1).start_time_s == 3.0
    C = np.vstack([np.arange(220), -np.arange(220)])
    np.testing.assert_array_equal(ts.coefficients_of_trial(C, 0), C[:, :100])
    np.testing.assert_array_equal(ts.coefficients_of_trial(C, -1), C[:, 100:])
    with pytest.raises(
        InputError, match=r"env\.c3d.*window 2 \(3-7.5 s\) lies outside the recording \(1-7 s\)"
    ):
        TrialSet.from_windows(env, [(1.5, 2.5), (3.0, 7.5)])
    with pytest.raises(InputError, match="trial 2 does not exist"):
        ts.trial(2)
    with pytest.raises(InputError, match="span"):
        ts.coefficients_of_trial(C[:, :10], 0)
    assert parse_windows("0.5:2.0, 3:4.5") == [(0.5, 2.0), (3.0, 4.5)]
    with pytest.raises(InputError, match="START:STOP"):
        parse_windows("0.5-2.0")
    peak = ts.normalised_by_peak()
    np.testing.assert_allclose(peak.data.max(axis=1), 1.0)


def test_trials_by_events_and_onsets():
    env = _envelopes()
    env.events = [Event("start", 1.5), Event("stop", 2.0), Event("start", 4.0), Event("stop", 5.0)]
    ts = TrialSet.from_events(env, "start", "stop")
    assert ts.windows_s == [(1.5, 2.0), (4.0, 5.0)]
    assert list(ts.boundaries) == [0, 50, 150]
    with pytest.raises(InputError, match="no event named 'strat'"):
        TrialSet.from_events(env, "strat", "stop")
    # three bursts separated by rest
    C = bump_coefficients(1000, 100.0, [[2.0, 5.0, 8.0]], 0.2)
    bursts = Recording(["a", "b"], 100.0, np.vstack([C[0], 0.6 * C[0]]) + 0.01)
    found = TrialSet.from_onsets(bursts, threshold=0.2)
    assert found.n_trials == 3
    centres = [(a + b) / 2 for a, b in found.windows_s]
    np.testing.assert_allclose(centres, [2.0, 5.0, 8.0], atol=0.05)
    with pytest.raises(InputError, match="onset detection found no burst"):
        TrialSet.from_onsets(bursts, min_duration_s=5.0)


def test_memory_stays_per_channel():
    # 16 channels x 60 s at 2 kHz: the working memory must not scale with the channel count.
    rng = np.random.default_rng(0)
    data = rng.standard_normal((16, 120_000)) * 1e-4
    rec = Recording([f"m{i}" for i in range(16)], 2000.0, data)
    one_channel = data[0].nbytes
    tracemalloc.start()
    env = process_emg(rec)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert env.data.shape == (16, 6000)
    print(f"peak {peak / 1e6:.1f} MB for {data.nbytes / 1e6:.1f} MB of input")
    assert peak < 8 * one_channel + 2 * env.data.nbytes
