"""Synthetic raw EMG from chosen envelopes, for tests, benchmarks and generated samples.

:func:`raw_emg_from_envelopes` turns activation envelopes (for instance
``W @ C`` of synergies you chose) into signals that look like raw surface
EMG, in volts, so that the whole processing and extraction chain can be
checked against a known answer. The model, per channel d:

    emg_d(t) = amplitude_v * e_d(t) * n_d(t) + baseline_noise_v * b_d(t) + g_d * ecg(t)

* ``e_d(t)``: the envelope, linearly interpolated from ``envelope_rate_hz``
  to ``rate_hz`` (values are clipped at 0).
* ``n_d(t)``: zero-mean Gaussian noise band-limited to ``band_hz`` (20-450 Hz
  by default, the surface EMG band) and scaled to unit RMS, so the RMS of
  the EMG equals ``amplitude_v * e_d``. After full-wave rectification and a
  low-pass the envelope comes back as ``sqrt(2/pi) * amplitude_v * e_d(t)``
  (about 0.80 * amplitude_v * e_d), up to the estimation noise.
* ``b_d(t)``: white Gaussian baseline (amplifier) noise of unit RMS.
* ``ecg(t)``: an ECG-like artefact, a PQRST template (sums of Gaussians,
  R peak of height ``ecg_amplitude_v``) repeated at ``heart_rate_hz`` with a
  small seeded beat-to-beat jitter, mixed into each channel with gain
  ``g_d`` (``ecg_gains``, default 1 for every channel).

Everything random comes from ``numpy.random.default_rng(seed)``: the same
arguments give the same samples.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import InputError
from ..recording import Recording


def ecg_template(rate_hz: float) -> np.ndarray:
    """One PQRST beat (0.6 s) with an R peak of 1, sampled at ``rate_hz``.

    Gaussian bumps: P (+0.12, 0.10 s before R), Q (-0.15), R (+1, 10 ms
    wide), S (-0.25), T (+0.3, 0.25 s after R).
    """
    t = np.arange(int(round(0.6 * rate_hz))) / rate_hz - 0.25
    waves = [
        (-0.10, 0.020, 0.12),
        (-0.025, 0.008, -0.15),
        (0.0, 0.010, 1.0),
        (0.025, 0.008, -0.25),
        (0.25, 0.040, 0.3),
    ]
    beat = sum(a * np.exp(-0.5 * ((t - c) / w) ** 2) for c, w, a in waves)
    return beat / beat.max()


def ecg_signal(n_samples: int, rate_hz: float, heart_rate_hz: float, rng: np.random.Generator) -> np.ndarray:
    """An ECG-like artefact of unit R-peak height, ``n_samples`` long."""
    beat = ecg_template(rate_hz)
    out = np.zeros(n_samples + beat.size)
    period = 1.0 / heart_rate_hz
    t = rng.uniform(0, period)
    r_offset = int(round(0.25 * rate_hz))
    while t * rate_hz < n_samples:
        i = int(round(t * rate_hz)) - r_offset
        lo = max(i, 0)
        out[lo : i + beat.size] += beat[lo - i :]
        t += period * (1.0 + 0.03 * rng.standard_normal())
    return out[:n_samples]


def band_limited_noise(
    n_samples: int, rate_hz: float, band_hz: tuple[float, float], rng: np.random.Generator
) -> np.ndarray:
    """Zero-mean Gaussian noise band-limited to ``band_hz`` (ideal FFT mask), unit RMS."""
    x = rng.standard_normal(n_samples)
    spec = np.fft.rfft(x)
    f = np.fft.rfftfreq(n_samples, 1.0 / rate_hz)
    spec[(f < band_hz[0]) | (f > band_hz[1])] = 0.0
    y = np.fft.irfft(spec, n=n_samples)
    rms = float(np.sqrt(np.mean(y * y)))
    return y / rms if rms > 0 else y


def raw_emg_from_envelopes(
    envelopes,
    envelope_rate_hz: float,
    rate_hz: float = 1000.0,
    *,
    seed: int = 0,
    channels: Sequence[str] | None = None,
    amplitude_v: float = 5e-4,
    baseline_noise_v: float = 5e-6,
    band_hz: tuple[float, float] = (20.0, 450.0),
    ecg_amplitude_v: float = 0.0,
    heart_rate_hz: float = 1.2,
    ecg_gains: Sequence[float] | None = None,
    start_time_s: float = 0.0,
) -> Recording:
    """Raw-looking EMG (volts) whose envelopes are ``envelopes`` (D x T, >= 0).

    Args:
        envelopes: activation envelopes, shape (D, T), dimensionless, at
            ``envelope_rate_hz`` (Hz). 1 gives an EMG of RMS ``amplitude_v``.
        rate_hz: sampling rate of the EMG in Hz (1000, the paper's).
        seed: seed of every random draw.
        channels: channel names (default "m1".."mD").
        amplitude_v: RMS of the EMG for an envelope of 1, volts (0.5 mV).
        baseline_noise_v: RMS of the white baseline noise, volts (5 uV).
        band_hz: band of the EMG noise carrier in Hz (upper edge is capped
            at 0.95 of the Nyquist frequency).
        ecg_amplitude_v: R-peak height of the ECG artefact in volts (0: none).
        heart_rate_hz: heart rate in beats per second (1.2 = 72 bpm).
        ecg_gains: per-channel gain of the ECG artefact (default all 1).
        start_time_s: time of the first sample.

    The EMG lasts ``T / envelope_rate_hz`` seconds. See the module docstring
    for the model.
    """
    try:
        env = np.atleast_2d(np.asarray(envelopes, dtype=float))
    except (TypeError, ValueError):
        raise InputError("envelopes must be a numeric array of shape (channels, samples)") from None
    if env.ndim != 2 or env.shape[1] < 2 or not np.all(np.isfinite(env)):
        raise InputError(f"envelopes must be finite, of shape (channels, samples >= 2), got {env.shape}")
    if envelope_rate_hz <= 0 or rate_hz <= 0:
        raise InputError("rates must be positive")
    D, T = env.shape
    if channels is None:
        channels = [f"m{i + 1}" for i in range(D)]
    if len(channels) != D:
        raise InputError(f"{len(channels)} channel names for {D} envelopes")
    gains = np.ones(D) if ecg_gains is None else np.asarray(ecg_gains, dtype=float)
    if gains.shape != (D,):
        raise InputError(f"ecg_gains needs one gain per channel ({D}), got {gains.shape}")
    rng = np.random.default_rng(seed)
    n = int(round(T / envelope_rate_hz * rate_hz))
    t = np.arange(n) / rate_hz
    t_env = np.arange(T) / envelope_rate_hz
    band = (band_hz[0], min(band_hz[1], 0.95 * rate_hz / 2))
    data = np.empty((D, n))
    for d in range(D):
        e = np.maximum(np.interp(t, t_env, env[d]), 0.0)
        data[d] = amplitude_v * e * band_limited_noise(n, rate_hz, band, rng)
        data[d] += baseline_noise_v * rng.standard_normal(n)
    if ecg_amplitude_v:
        ecg = ecg_amplitude_v * ecg_signal(n, rate_hz, heart_rate_hz, rng)
        data += gains[:, None] * ecg[None, :]
    return Recording(
        channels=list(channels),
        rate_hz=rate_hz,
        data=data,
        start_time_s=start_time_s,
        source="",
        notes=[
            f"synthetic EMG (seed {seed}): band-limited noise {band[0]:g}-{band[1]:g} Hz shaped by envelopes, "
            f"amplitude {amplitude_v:g} V RMS, baseline noise {baseline_noise_v:g} V RMS, "
            f"ECG {ecg_amplitude_v:g} V at {heart_rate_hz:g} Hz"
        ],
    )


def bump_coefficients(
    n_samples: int,
    rate_hz: float,
    centres_s: Sequence[Sequence[float]],
    width_s: float = 0.15,
    heights: Sequence[Sequence[float]] | None = None,
) -> np.ndarray:
    """Smooth non-negative coefficients C (N x T): Gaussian bumps at ``centres_s[i]`` for synergy i."""
    t = np.arange(n_samples) / rate_hz
    C = np.zeros((len(centres_s), n_samples))
    for i, centres in enumerate(centres_s):
        for j, c in enumerate(centres):
            h = 1.0 if heights is None else heights[i][j]
            C[i] += h * np.exp(-0.5 * ((t - c) / width_s) ** 2)
    return C
