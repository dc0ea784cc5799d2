"""EMG channels as labs name and record them (synergy_addon.synergies.channels), on real recordings."""

import warnings

import numpy as np
import pytest
from conftest import SHARED_DATA

from synergy_addon.errors import InputError, SynergyWarning
from synergy_addon.io import read_emg
from synergy_addon.recording import Recording
from synergy_addon.synergies.channels import channel_quality, clinical_muscle, listed, relabel_units

# the real recordings are read in place; the generated-data tests below cover the same functions
needs_data = pytest.mark.skipif(
    not SHARED_DATA.is_dir(), reason=f"real recordings not found at {SHARED_DATA} (set SYNERGY_SHARED_DATA)"
)


def test_clinical_labels_with_side_prefixes():
    assert clinical_muscle("LREC") == ("left", "rectus femoris")
    assert clinical_muscle("RTIB") == ("right", "tibialis anterior")
    assert clinical_muscle("LSOL") == ("left", "soleus")
    assert clinical_muscle("R_DELA") == ("right", "deltoid anterior")
    for not_emg in ("Fx1", "EMG1", "LXYZ", "Mz2"):
        assert clinical_muscle(not_emg) is None


def test_messages_list_every_channel_or_say_how_many_more():
    names = [f"ch{i}" for i in range(28)]
    text = listed(names)
    assert "ch19" in text and "ch20" not in text and text.endswith("... and 8 more")
    assert listed(names[:5]) == "ch0, ch1, ch2, ch3, ch4"


@needs_data
def test_btk_gait_clinical_labels_read_as_emg():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)  # duplicate marker labels of the file
        rec = read_emg(SHARED_DATA / "btk_gait" / "Gait.c3d")
    assert len(rec.channels) == 16 and {"LREC", "RVAS", "LBIC", "RTIB", "LSOL"} <= set(rec.channels)
    assert not any(c.startswith(("F", "M")) and c[1:2].isdigit() for c in rec.channels)


@needs_data
def test_noise_only_slots_are_refused_not_extracted():
    with pytest.raises(
        InputError, match=r"PiG_Motion3_FF.c3d: no EMG channel has activity .*EMG16 hold noise"
    ):
        read_emg(SHARED_DATA / "btk_pig_motion" / "PiG_Motion3_FF.c3d")
    # named explicitly, they are the user's choice
    rec = read_emg(SHARED_DATA / "btk_pig_motion" / "PiG_Motion3_FF.c3d", channels=["EMG1", "EMG2"])
    assert rec.channels == ["EMG1", "EMG2"]


@needs_data
def test_near_silent_channels_of_biosiglive_are_flagged():
    with pytest.warns(SynergyWarning) as record:
        rec = read_emg(SHARED_DATA / "biosiglive_abduction" / "abd_emg.csv")
    flagged = sorted(str(w.message).split("'")[1] for w in record if "near-silent" in str(w.message))
    assert flagged == ["EMG1", "EMG10"]
    quality = {q.channel: q for q in channel_quality(rec.data, rec.channels, rec.rate_hz)}
    assert quality["EMG1"].rms_uv < 8 and quality["EMG10"].rms_uv < 8
    assert all(not quality[c].problem for c in rec.channels if c not in ("EMG1", "EMG10"))


def test_dead_saturated_and_noise_channels_are_left_out(rng=None):
    rng = np.random.default_rng(3)
    t = np.arange(4000) / 1000.0
    burst = (np.sin(2 * np.pi * 0.5 * t) > 0.5).astype(float)
    active = 3e-4 * burst * rng.standard_normal(t.size) + 5e-6 * rng.standard_normal(t.size)
    noise = 5e-6 * rng.standard_normal(t.size)
    clipped = np.clip(3e-4 * rng.standard_normal(t.size), -2e-4, 2e-4)
    data = np.vstack([active, active[::-1], noise, np.zeros(t.size) + 1e-9, clipped])
    names = ["Biceps", "Triceps", "noise", "dead", "clipped"]
    quality = {q.channel: q.problem for q in channel_quality(data, names, 1000.0)}
    assert quality == {
        "Biceps": "",
        "Triceps": "",
        "noise": "noise-only",
        "dead": "dead",
        "clipped": "saturated",
    }
    # negative controls: the same noise channel with bursts added is no longer noise-only; 1 uV is
    # not dead; bursts clipped are saturated, unclipped or with one spike at the extreme are not
    assert channel_quality(noise + active, ["x"], 1000.0)[0].problem == ""
    assert channel_quality(1e-6 * rng.standard_normal(t.size), ["x"], 1000.0)[0].problem != "dead"
    assert channel_quality(np.clip(active, -2e-4, 2e-4), ["x"], 1000.0)[0].problem == "saturated"
    spiked = active[:1000].copy()  # unclipped, the first second of "Biceps" above
    spiked[300:306] = 5e-3  # 0.6 % of the samples at the extreme, but 6: fewer than saturated_min_samples
    assert channel_quality(spiked, ["x"], 1000.0)[0].problem == ""
    spiked[300:330] = 5e-3
    assert channel_quality(spiked, ["x"], 1000.0)[0].problem == "saturated"


def _band_limited(rng, n: int, rate_hz: float, rms_v: float) -> np.ndarray:
    """Gaussian noise in the surface-EMG band (20-150 Hz): a steady contraction, volts."""
    spectrum = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1.0 / rate_hz)
    x = np.fft.irfft(np.where((f >= 20.0) & (f <= 150.0), spectrum, 0.0), n)
    return rms_v * x / np.sqrt(np.mean(x**2))


def test_steady_contraction_is_kept_while_white_or_floor_noise_is_not():
    rng = np.random.default_rng(5)
    n, rate = 4000, 1000.0
    tonic = _band_limited(rng, n, rate, 100e-6)  # unmodulated, like amplifier noise, but EMG-band
    q = channel_quality(tonic, ["Trap_sup"], rate)[0]
    assert q.peak_uv < 3 * q.baseline_uv and q.problem == ""  # no modulation, still kept
    # negative control of the spectral rule: the same level, white (flat to Nyquist)
    white = 100e-6 * rng.standard_normal(n)
    q = channel_quality(white, ["x"], rate)[0]
    assert q.problem == "noise-only" and q.median_hz > 200
    # the 150 Hz floor of that rule: white noise sampled at 300 Hz has its median near 75 Hz
    assert channel_quality(100e-6 * rng.standard_normal(1200), ["x"], 300.0)[0].problem == ""
    # the amplifier floor (5 uV): EMG-band noise at 2 uV is noise, at 8 uV it is kept
    assert channel_quality(_band_limited(rng, n, rate, 2e-6), ["x"], rate)[0].problem == "noise-only"
    assert channel_quality(_band_limited(rng, n, rate, 8e-6), ["x"], rate)[0].problem == ""


def test_short_or_enveloped_recordings_are_not_judged_against_a_baseline():
    rng = np.random.default_rng(11)
    white = 1e-3 * rng.standard_normal(2000)  # 1 mV of stationary white noise, 1000 Hz
    # too short to estimate a baseline (0.5 s): kept, with the reason
    q = channel_quality(white[:500], ["x"], 1000.0)[0]
    assert q.problem == "" and q.skipped.startswith("too short")
    # negative control: the same signal over 1 s (the limit) is judged, and is noise
    q = channel_quality(white[:1000], ["x"], 1000.0)[0]
    assert q.problem == "noise-only" and not q.skipped
    # an envelope (no negative sample) has no noise baseline: kept; control: the bipolar original
    q = channel_quality(white - white.min(), ["x"], 1000.0)[0]
    assert q.problem == "" and "envelope" in q.skipped
    assert channel_quality(white, ["x"], 1000.0)[0].problem == "noise-only"
    # dead is judged whatever the length or the sign
    assert channel_quality(np.full(50, 0.02), ["x"], 1000.0)[0].problem == "dead"
    assert channel_quality(np.linspace(0.0, 0.02, 50), ["x"], 1000.0)[0].problem == ""


def test_screening_never_refuses_a_single_active_channel():
    from synergy_addon.synergies.channels import screen_channels

    rng = np.random.default_rng(2)
    tonic = _band_limited(rng, 3000, 1000.0, 50e-6)[None]
    out, quality = screen_channels(Recording(["Biceps"], 1000.0, tonic, source="one.csv"))
    assert out.channels == ["Biceps"] and not quality[0].problem
    short = Recording(["Biceps"], 1000.0, 1e-3 * rng.standard_normal((1, 300)), source="short.csv")
    out, _ = screen_channels(short)
    assert out.channels == ["Biceps"] and "too short to estimate a baseline (0.30 s" in out.notes[-1]
    # negative control: one white noise channel at the same length as the first is refused
    noise = Recording(["Biceps"], 1000.0, 50e-6 * rng.standard_normal((1, 3000)), source="noise.csv")
    with pytest.raises(InputError, match="noise.csv: no EMG channel has activity"):
        screen_channels(noise)


@needs_data
def test_opensim_activations_are_read_and_constant_controls_left_out():
    folder = SHARED_DATA / "opensim_arm26"
    rec = read_emg(folder / "arm26_StaticOptimization_activation.sto")
    assert len(rec.channels) == 6 and "an envelope or activation" in rec.notes[-1]
    with pytest.warns(SynergyWarning) as record:
        rec = read_emg(folder / "arm26_controls.sto")
    dead = sorted(str(w.message).split("'")[1] for w in record if "carries no signal" in str(w.message))
    assert dead == ["BICshort", "BRA", "TRIlong"]  # held at 0.02 for the whole run
    assert not set(dead) & set(rec.channels) and "BIClong" in rec.channels


def test_units_say_volts_after_conversion():
    rec = Recording(["a", "b", "c"], 1000.0, np.zeros((3, 10)), units=["mV", "uV", "N"])
    out = relabel_units(rec)
    assert out.units == ["V", "V", "N"] and "converted from mV, uV to V" in out.notes[-1]


@needs_data
def test_bts_emg_in_millivolts_reads_with_units_volts():
    rec = read_emg(SHARED_DATA / "ezc3d_bts" / "BTS.c3d")
    assert set(rec.units) == {"V"} and len(rec.channels) == 8


@needs_data
def test_describe_channels_for_a_picker():
    import warnings

    from synergy_addon.io import read_c3d
    from synergy_addon.synergies.channels import describe_channels

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        c3d = read_c3d(SHARED_DATA / "btk_gait" / "Gait.c3d")
    rows = {r["channel"]: r for r in describe_channels(c3d.analogs, c3d.analog_descriptions)}
    assert len(rows) == 28
    assert (
        rows["LREC"]["emg"] and rows["LREC"]["muscle"] == "rectus femoris" and rows["LREC"]["side"] == "left"
    )
    assert not rows["F1X"]["emg"] and rows["RSOL"]["description"] == "R Sol"
