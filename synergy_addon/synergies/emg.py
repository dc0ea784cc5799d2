"""EMG processing (paper, Appendix A) and trials.

Raw EMG (volts) becomes dimensionless envelopes at the kinematic rate:

1. NaN gaps up to ``max_gap_s`` filled by linear interpolation (warned);
   longer gaps refused.
2. Flat channels refused; saturated channels warned about.
3. Optional ECG removal (FastICA with ECG components high-passed, or a
   plain high-pass; see :func:`remove_ecg`).
4. Zero-phase Butterworth band-pass, 10-450 Hz by default.
5. Full-wave rectification.
6. Zero-phase Butterworth low-pass, 6 Hz by default.
7. Resampling to the kinematic rate (100 Hz by default).
8. Normalisation per muscle: by its peak ("peak"), by the peak of a
   maximum-voluntary-contraction recording ("mvc"), or none.

Channels are processed one at a time so that memory stays bounded by a few
copies of one channel (one hour of 16 channels at 2 kHz stays far below
2 GB beyond the input itself).

Trials (:class:`TrialSet`) are cut from envelopes by C3D event pairs, time
windows or onset detection, and concatenated for extraction with their
boundaries kept, so one trial's coefficients can be taken back out.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from ..errors import ConfigError, InputError, SynergyWarning, unknown_name_message
from ..progress import CancelToken, ProgressCallback, no_progress, subrange
from ..recording import Recording

NORMALISATIONS = ("peak", "mvc", "none")
ECG_METHODS = ("none", "ica", "highpass")


@dataclass
class ProcessingSettings:
    """How raw EMG becomes envelopes. Defaults follow the paper's Appendix A.

    Attributes:
        band_low_hz, band_high_hz: band-pass edges in Hz (10-450).
        band_order: order of the Butterworth design passed to scipy for the
            band-pass (4: each edge rolls off like a 4th-order filter); run
            forward and backward, so the magnitude is squared (0.5 at the
            edges) and the phase is zero.
        lowpass_hz: low-pass cut-off of the envelope in Hz (6).
        lowpass_order: Butterworth order of the low-pass (4), zero-phase too.
        rectify: full-wave rectification (|x|); False only for signals that
            are envelopes already.
        target_rate_hz: rate of the envelopes in Hz (100, the kinematic
            rate); None keeps the EMG rate.
        normalise: "peak" (per muscle by its peak across all trials),
            "mvc" (by the peak envelope of an MVC recording) or "none".
        ecg: "none", "ica" (FastICA, ECG-like components high-passed) or
            "highpass" (every channel high-passed at ``ecg_highpass_hz``).
        ecg_highpass_hz: cut-off of the ECG high-pass in Hz (30, as in
            Willigenburg et al. 2012).
        max_gap_s: longest NaN gap filled by interpolation, in seconds.
        saturation_fraction: a channel with more than this fraction of its
            samples at its extreme value is reported as saturated (warning).
        envelope_input: the channels are envelopes or activations already
            (e.g. an OpenSim activation .sto): no ECG removal, band-pass,
            rectification or low-pass; only gaps, resampling and normalisation.
    """

    band_low_hz: float = 10.0
    band_high_hz: float = 450.0
    band_order: int = 4
    lowpass_hz: float = 6.0
    lowpass_order: int = 4
    rectify: bool = True
    target_rate_hz: float | None = 100.0
    normalise: str = "peak"
    ecg: str = "none"
    ecg_highpass_hz: float = 30.0
    max_gap_s: float = 0.05
    saturation_fraction: float = 0.01
    envelope_input: bool = False

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first invalid setting."""
        checks = [
            ("band_low_hz", self.band_low_hz > 0, "must be positive"),
            ("band_high_hz", self.band_high_hz > self.band_low_hz, "must be above band_low_hz"),
            (
                "band_order",
                int(self.band_order) == self.band_order and 1 <= self.band_order <= 10,
                "must be 1-10",
            ),
            ("lowpass_hz", self.lowpass_hz > 0, "must be positive"),
            (
                "lowpass_order",
                int(self.lowpass_order) == self.lowpass_order and 1 <= self.lowpass_order <= 10,
                "must be 1-10",
            ),
            (
                "target_rate_hz",
                self.target_rate_hz is None or self.target_rate_hz > 0,
                "must be positive or None",
            ),
            ("max_gap_s", self.max_gap_s >= 0, "must be zero or positive"),
            ("saturation_fraction", 0 < self.saturation_fraction <= 1, "must be in (0, 1]"),
            ("ecg_highpass_hz", self.ecg_highpass_hz > 0, "must be positive"),
        ]
        for name, ok, what in checks:
            if not ok:
                raise ConfigError(f"{what}, got {getattr(self, name)!r}", field=name)
        if self.normalise not in NORMALISATIONS:
            raise ConfigError(
                f"unknown normalisation '{self.normalise}'; use one of {', '.join(NORMALISATIONS)}",
                field="normalise",
            )
        if self.ecg not in ECG_METHODS:
            raise ConfigError(
                f"unknown ECG method '{self.ecg}'; use one of {', '.join(ECG_METHODS)}", field="ecg"
            )

    def to_dict(self) -> dict:
        return asdict(self)


# --------------------------------------------------------------------------- filters


def _sos(order: int, cutoff, btype: str, rate_hz: float):
    from scipy.signal import butter

    return butter(int(order), cutoff, btype=btype, fs=rate_hz, output="sos")


def _padlen(sos) -> int:
    # scipy.signal.sosfiltfilt's default padding, which the signal must exceed.
    return 3 * (2 * len(sos) + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum())))


def _filtfilt(sos, x: np.ndarray) -> np.ndarray:
    from scipy.signal import sosfiltfilt

    return sosfiltfilt(sos, x)


def design_filters(settings: ProcessingSettings, rate_hz: float, *, source: str = "") -> dict:
    """Second-order-section filters for a signal at ``rate_hz``.

    An upper band edge above 90 % of the Nyquist frequency is lowered to
    90 % of Nyquist (450 Hz at 1 kHz is kept) with a :class:`SynergyWarning`. Returns a dict with
    the band-pass and low-pass ``sos`` arrays and the edges actually used.
    """
    settings.validate()
    nyquist = rate_hz / 2.0
    high = float(settings.band_high_hz)
    if high > 0.9 * nyquist:
        new_high = 0.9 * nyquist
        warnings.warn(
            f"{source + ': ' if source else ''}band-pass upper edge {high:g} Hz is above 90 % of the Nyquist "
            f"frequency of a {rate_hz:g} Hz recording ({nyquist:g} Hz); lowered to {new_high:g} Hz",
            SynergyWarning,
            stacklevel=3,
        )
        high = new_high
    if settings.band_low_hz >= high:
        raise InputError(
            f"band-pass lower edge {settings.band_low_hz:g} Hz is not below the usable upper edge {high:g} Hz "
            f"of a {rate_hz:g} Hz recording; lower --band LOW or use a faster recording",
            path=source or None,
        )
    if settings.lowpass_hz >= nyquist:
        raise InputError(
            f"the envelope low-pass ({settings.lowpass_hz:g} Hz) is above the Nyquist frequency "
            f"({nyquist:g} Hz) of the recording",
            path=source or None,
        )
    band = _sos(settings.band_order, [settings.band_low_hz, high], "bandpass", rate_hz)
    low = _sos(settings.lowpass_order, settings.lowpass_hz, "lowpass", rate_hz)
    out = {"band_sos": band, "lowpass_sos": low, "band_hz": (float(settings.band_low_hz), high)}
    if settings.ecg != "none":
        out["ecg_sos"] = _sos(4, settings.ecg_highpass_hz, "highpass", rate_hz)
    return out


def _min_samples(filters: dict, settings: ProcessingSettings, rate_hz: float) -> int:
    # sosfiltfilt's padding, and one period of the envelope low-pass: a shorter
    # recording has no envelope to speak of (it is all filter transient).
    padding = max(_padlen(s) for k, s in filters.items() if k.endswith("_sos")) + 1
    return max(padding, int(math.ceil(rate_hz / settings.lowpass_hz)))


def min_samples(settings: ProcessingSettings, rate_hz: float) -> int:
    """Fewest samples a recording at ``rate_hz`` needs: the zero-phase filters' padding
    and one period of the envelope low-pass (1 / lowpass_hz seconds), whichever is more."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        f = design_filters(settings, rate_hz)
    return _min_samples(f, settings, rate_hz)


# --------------------------------------------------------------------------- checks on raw data


def fill_gaps(
    x: np.ndarray,
    rate_hz: float,
    max_gap_s: float,
    *,
    channel: str,
    start_time_s: float = 0.0,
    source: str = "",
) -> np.ndarray:
    """Fill NaN runs of at most ``max_gap_s`` by linear interpolation (warned).

    A longer run raises :class:`InputError` naming the channel, its time and
    length. Runs touching either end are filled with the nearest value.
    """
    bad = ~np.isfinite(x)
    if not bad.any():
        return x
    if bad.all():
        raise InputError("the channel has no valid samples", path=source or None, channel=channel)
    edges = np.diff(np.concatenate(([0], bad.view(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    lengths = stops - starts
    longest = int(np.argmax(lengths))
    if lengths[longest] / rate_hz > max_gap_s + 0.5 / rate_hz:
        raise InputError(
            f"a gap of {1000 * lengths[longest] / rate_hz:.0f} ms; the longest gap filled is "
            f"{1000 * max_gap_s:.0f} ms (max_gap_s). Leave the channel out, choose trials that avoid it, "
            "or raise max_gap_s",
            path=source or None,
            channel=channel,
            time_s=start_time_s + starts[longest] / rate_hz,
        )
    x = x.copy()
    good = np.flatnonzero(~bad)
    x[bad] = np.interp(np.flatnonzero(bad), good, x[good])
    warnings.warn(
        f"{source + ': ' if source else ''}channel '{channel}': {len(starts)} gap(s) of up to "
        f"{1000 * lengths[longest] / rate_hz:.0f} ms filled by linear interpolation "
        f"(first at t = {start_time_s + starts[0] / rate_hz:.3f} s)",
        SynergyWarning,
        stacklevel=3,
    )
    return x


def check_channel(x: np.ndarray, *, channel: str, saturation_fraction: float, source: str = "") -> None:
    """Refuse a flat channel (InputError); warn about a saturated one (SynergyWarning).

    Saturation is a warning, not an error: clipped EMG still says when a
    muscle is active, but its amplitude (and so W) is underestimated.
    """
    lo, hi = float(np.min(x)), float(np.max(x))
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        raise InputError(
            f"the channel is flat (every sample is {hi:.6g}); it is unplugged or unused. "
            "Leave it out of the muscle list",
            path=source or None,
            channel=channel,
        )
    n = x.size
    at_hi = int(np.count_nonzero(x == hi))
    at_lo = int(np.count_nonzero(x == lo))
    worst = max(at_hi, at_lo)
    if worst > max(saturation_fraction * n, 3):
        warnings.warn(
            f"{source + ': ' if source else ''}channel '{channel}' looks saturated: {worst} samples "
            f"({100 * worst / n:.1f} %) sit at its {'maximum' if at_hi >= at_lo else 'minimum'} "
            f"({hi if at_hi >= at_lo else lo:.6g} V); its amplitude will be underestimated",
            SynergyWarning,
            stacklevel=3,
        )


# --------------------------------------------------------------------------- ECG removal


def fastica(
    X: np.ndarray, *, seed: int = 0, max_iter: int = 200, tol: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric FastICA with the log-cosh contrast (Hyvarinen 1999), numpy only.

    X: (channels, samples), zero-mean rows. Returns ``(S, A)`` with the
    sources S (components x samples) and the mixing matrix A so that
    ``X ~ A @ S``. Components of negligible variance are dropped.
    """
    X = np.asarray(X, dtype=float)
    cov = X @ X.T / X.shape[1]
    evals, evecs = np.linalg.eigh(cov)
    keep = evals > 1e-12 * evals.max()
    evals, evecs = evals[keep], evecs[:, keep]
    whitening = (evecs / np.sqrt(evals)).T  # (m, D)
    dewhitening = evecs * np.sqrt(evals)  # (D, m)
    Z = whitening @ X
    m = Z.shape[0]
    rng = np.random.default_rng(seed)
    Wi = np.linalg.qr(rng.standard_normal((m, m)))[0]
    for _ in range(max_iter):
        G = np.tanh(Wi @ Z)
        W_new = G @ Z.T / Z.shape[1] - np.mean(1.0 - G * G, axis=1)[:, None] * Wi
        # Symmetric decorrelation: W <- (W W^T)^(-1/2) W.
        u, _, vt = np.linalg.svd(W_new, full_matrices=False)
        W_new = u @ vt
        change = np.max(np.abs(np.abs(np.sum(W_new * Wi, axis=1)) - 1.0))
        Wi = W_new
        if change < tol:
            break
    S = Wi @ Z
    A = dewhitening @ Wi.T
    return S, A


def _is_ecg_component(s: np.ndarray, rate_hz: float, highpass_hz: float) -> bool:
    """An ECG-like source: spiky (high kurtosis) with most power below the high-pass."""
    s = s - s.mean()
    var = float(np.mean(s * s))
    if var == 0:
        return False
    kurtosis = float(np.mean(s**4)) / var**2
    spectrum = np.abs(np.fft.rfft(s)) ** 2
    freqs = np.fft.rfftfreq(s.size, 1.0 / rate_hz)
    low_fraction = spectrum[freqs < highpass_hz].sum() / max(spectrum.sum(), 1e-300)
    return kurtosis > 6.0 and low_fraction > 0.3


def remove_ecg(
    data: np.ndarray, rate_hz: float, *, method: str = "ica", highpass_hz: float = 30.0, seed: int = 0
) -> tuple[np.ndarray, list[str]]:
    """Remove ECG contamination from band-passed EMG (channels x samples, volts).

    ``"ica"``: FastICA on all channels; components that are spiky (kurtosis
    > 6) and carry more than 30 % of their power below ``highpass_hz`` are
    taken as ECG and high-passed at ``highpass_hz`` before mixing back (the
    ICA + high-pass procedure of Willigenburg et al. 2012, which keeps the
    EMG power such components carry above the ECG band). With fewer than two
    channels it falls back to ``"highpass"``. ``"highpass"``: every channel
    high-passed at ``highpass_hz`` (4th-order zero-phase Butterworth).
    Returns the cleaned data and sentences saying what was done.
    """
    sos = _sos(4, highpass_hz, "highpass", rate_hz)
    if method == "ica" and data.shape[0] >= 2:
        means = data.mean(axis=1, keepdims=True)
        S, A = fastica(data - means, seed=seed)
        flagged = [i for i in range(S.shape[0]) if _is_ecg_component(S[i], rate_hz, highpass_hz)]
        if not flagged:
            return data, ["ECG removal (ICA): no ECG-like component found; data left unchanged"]
        for i in flagged:
            S[i] = _filtfilt(sos, S[i])
        cleaned = A @ S + means
        return cleaned, [
            f"ECG removal (ICA): {len(flagged)} of {S.shape[0]} components looked like ECG and were "
            f"high-passed at {highpass_hz:g} Hz"
        ]
    notes = []
    if method == "ica":
        notes.append("ECG removal: ICA needs two channels or more; a high-pass was used instead")
    out = np.empty_like(data)
    for i in range(data.shape[0]):
        out[i] = _filtfilt(sos, data[i])
    notes.append(f"ECG removal: every channel high-passed at {highpass_hz:g} Hz")
    return out, notes


# --------------------------------------------------------------------------- processing


def _resample(x: np.ndarray, rate_hz: float, target_hz: float) -> np.ndarray:
    """Envelope at ``target_hz`` by linear interpolation (safe: it is low-passed far below both Nyquists)."""
    n_out = int(math.floor((x.size - 1) * target_hz / rate_hz + 1e-9)) + 1
    if n_out == x.size and target_hz == rate_hz:
        return x
    t_out = np.arange(n_out) * (rate_hz / target_hz)
    return np.interp(t_out, np.arange(x.size), x)


def envelope_channel(
    x: np.ndarray, rate_hz: float, filters: dict, settings: ProcessingSettings
) -> np.ndarray:
    """Band-pass, rectify, low-pass and resample one channel (no normalisation)."""
    return _envelope_of_band(_filtfilt(filters["band_sos"], x), rate_hz, filters, settings)


def _envelope_of_band(
    y: np.ndarray, rate_hz: float, filters: dict, settings: ProcessingSettings
) -> np.ndarray:
    """Rectify (in place), low-pass and resample one band-passed channel."""
    if settings.rectify:
        np.abs(y, out=y)
    y = _filtfilt(filters["lowpass_sos"], y)
    y = _resample(y, rate_hz, settings.target_rate_hz or rate_hz)
    # The low-pass of a rectified signal can undershoot zero slightly; NMF needs A >= 0.
    np.maximum(y, 0.0, out=y)
    return y


def _envelopes(
    recording: Recording, settings: ProcessingSettings, progress: ProgressCallback, cancel: CancelToken | None
) -> tuple[np.ndarray, list[str]]:
    settings.validate()
    src = recording.source
    rate = recording.rate_hz
    D, n = recording.data.shape
    if D == 0:
        raise InputError("the recording has no channels; choose EMG channels to process", path=src or None)
    if settings.envelope_input:
        return _resampled_envelopes(recording, settings, progress, cancel)
    filters = design_filters(settings, rate, source=src)
    need = _min_samples(filters, settings, rate)
    if n < need:
        raise InputError(
            f"the recording is {n / rate:.3f} s long ({n} samples) but the filters need at least "
            f"{need} samples ({need / rate:.3f} s: the zero-phase padding, and one period of the "
            f"{settings.lowpass_hz:g} Hz envelope low-pass); use a longer recording",
            path=src or None,
        )
    notes = []
    if filters["band_hz"][1] != settings.band_high_hz:
        notes.append(f"band-pass upper edge lowered to {filters['band_hz'][1]:g} Hz (Nyquist)")
    target = settings.target_rate_hz or rate
    if target < 2 * settings.lowpass_hz:
        warnings.warn(
            f"{src + ': ' if src else ''}the envelope rate {target:g} Hz is below twice the low-pass "
            f"cut-off ({settings.lowpass_hz:g} Hz): the envelopes will alias",
            SynergyWarning,
            stacklevel=3,
        )
    raw = recording.data
    cleaned = []
    for i, name in enumerate(recording.channels):
        x = fill_gaps(
            raw[i], rate, settings.max_gap_s, channel=name, start_time_s=recording.start_time_s, source=src
        )
        check_channel(x, channel=name, saturation_fraction=settings.saturation_fraction, source=src)
        cleaned.append(x)
    if settings.ecg == "ica" and D >= 2:
        # ICA needs every channel at once: band-pass them all first (one copy of the data).
        band = np.empty((D, n))
        for i, x in enumerate(cleaned):
            band[i] = _filtfilt(filters["band_sos"], x)
        cleaned = None
        band, ecg_notes = remove_ecg(band, rate, method="ica", highpass_hz=settings.ecg_highpass_hz)
        notes += ecg_notes
        out = []
        for i in range(D):
            if cancel is not None:
                cancel.check()
            out.append(_envelope_of_band(band[i], rate, filters, settings))
            progress((i + 1) / D, f"envelope of {recording.channels[i]}")
        return np.vstack(out), notes
    if settings.ecg != "none":
        notes.append(f"ECG removal: every channel high-passed at {settings.ecg_highpass_hz:g} Hz")
    out = []
    for i in range(D):
        if cancel is not None:
            cancel.check()
        x = cleaned[i]
        if settings.ecg != "none":
            x = _filtfilt(filters["ecg_sos"], x)
        out.append(envelope_channel(x, rate, filters, settings))
        cleaned[i] = None  # free the raw copy as soon as it is used
        progress((i + 1) / D, f"envelope of {recording.channels[i]}")
    return np.vstack(out), notes


def _resampled_envelopes(
    recording: Recording, settings: ProcessingSettings, progress: ProgressCallback, cancel: CancelToken | None
) -> tuple[np.ndarray, list[str]]:
    """Envelopes or activations given as input: gaps filled, resampled, clipped at 0; nothing filtered."""
    src = recording.source
    rate = recording.rate_hz
    if recording.n_samples < 2:
        raise InputError(
            f"the recording has {recording.n_samples} sample; an envelope needs at least 2", path=src or None
        )
    target = settings.target_rate_hz or rate
    out = []
    for i, name in enumerate(recording.channels):
        if cancel is not None:
            cancel.check()
        x = fill_gaps(
            recording.data[i],
            rate,
            settings.max_gap_s,
            channel=name,
            start_time_s=recording.start_time_s,
            source=src,
        )
        # Flat channels only: envelopes resting at 0 (or activations at 1) are not clipped EMG.
        check_channel(x, channel=name, saturation_fraction=1.0, source=src)
        # Linear interpolation without an anti-alias filter: envelopes and activations
        # are smooth, unlike raw EMG, so downsampling them needs no low-pass first.
        out.append(np.maximum(_resample(x, rate, target), 0.0))
        progress((i + 1) / len(recording.channels), f"envelope of {name}")
    notes = ["input taken as envelopes: no band-pass, rectification or low-pass"]
    return np.vstack(out), notes


def looks_like_envelopes(recording: Recording) -> bool:
    """Whether every channel is declared dimensionless (unit "1"): activations, excitations
    or envelopes (the OpenSim reader's .sto), to process with ``envelope_input=True``."""
    units = list(recording.units or [])
    return bool(units) and len(units) == len(recording.channels) and all(u in ("1", "") for u in units)


def process_emg(
    recording: Recording,
    settings: ProcessingSettings | None = None,
    mvc: Recording | None = None,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> Recording:
    """Raw EMG (volts) to envelopes (dimensionless) at ``settings.target_rate_hz``.

    With ``normalise="peak"`` each channel is divided by its peak over the
    whole recording (cut trials first, or use :func:`process_trials`, to take
    the peak across trials only). With ``"mvc"`` each channel is divided by
    the peak envelope of the same channel in ``mvc``, processed the same way.
    The settings used are in the result's ``notes`` (and returned unchanged
    by :meth:`ProcessingSettings.to_dict` for files).
    """
    settings = settings or ProcessingSettings()
    env, notes = _envelopes(recording, settings, progress, cancel)
    result = _as_envelope_recording(recording, env, settings, notes)
    return normalise_envelopes([result], settings, mvc)[0]


def _as_envelope_recording(recording: Recording, env: np.ndarray, settings, notes) -> Recording:
    return Recording(
        channels=list(recording.channels),
        rate_hz=settings.target_rate_hz or recording.rate_hz,
        data=env,
        start_time_s=recording.start_time_s,
        events=list(recording.events),
        source=recording.source,
        units=["1"] * len(recording.channels),
        notes=list(recording.notes) + notes + [f"processing settings: {settings.to_dict()}"],
    )


def normalise_envelopes(
    envelopes: Sequence[Recording], settings: ProcessingSettings, mvc: Recording | None = None
) -> list[Recording]:
    """Normalise envelope recordings together: by the common per-channel peak, an MVC, or not at all."""
    envelopes = list(envelopes)
    if settings.normalise == "none":
        return envelopes
    channels = envelopes[0].channels
    if settings.normalise == "peak":
        peak = np.max(np.hstack([e.data for e in envelopes]), axis=1)
        what = "its peak across all trials"
    else:
        if mvc is None:
            raise ConfigError(
                "normalisation 'mvc' needs a maximum-voluntary-contraction recording (--mvc FILE)",
                field="normalise",
            )
        mvc_sel = mvc.select(channels)
        mvc_env = process_emg(mvc_sel, replace(settings, normalise="none"))
        peak = mvc_env.data.max(axis=1)
        what = f"its MVC peak ({mvc.source or 'MVC recording'})"
    for name, p in zip(channels, peak):
        if not p > 0:
            raise InputError(
                "the envelope used for normalisation is zero everywhere; the muscle shows no activity",
                path=(mvc.source if settings.normalise == "mvc" and mvc is not None else envelopes[0].source)
                or None,
                channel=name,
            )
    out = []
    for e in envelopes:
        out.append(
            replace(
                e,
                data=e.data / peak[:, None],
                notes=list(e.notes) + [f"each channel divided by {what}"],
                events=list(e.events),
            )
        )
    return out


def process_trials(
    recordings: Sequence[Recording],
    settings: ProcessingSettings | None = None,
    mvc: Recording | None = None,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> list[Recording]:
    """Process several trial recordings (e.g. 18 throws) with one common normalisation."""
    settings = settings or ProcessingSettings()
    envs = []
    for k, rec in enumerate(recordings):
        sub = subrange(progress, k / len(recordings), (k + 1) / len(recordings))
        env, notes = _envelopes(rec, settings, sub, cancel)
        envs.append(_as_envelope_recording(rec, env, settings, notes))
    if len({tuple(e.channels) for e in envs}) > 1:
        raise InputError("the trial recordings do not have the same channels in the same order")
    return normalise_envelopes(envs, settings, mvc)


# --------------------------------------------------------------------------- trials


@dataclass
class TrialSet:
    """Trials cut from envelopes and concatenated (the paper's matrix A).

    Attributes:
        channels: muscle names (rows of ``data``).
        rate_hz: sample rate of the envelopes in Hz.
        data: concatenated envelopes, shape (D, T).
        boundaries: sample index where each trial starts, plus T at the end
            (length n_trials + 1).
        labels: one label per trial.
        windows_s: (start, stop) of each trial in the recording's time, s.
        source: the file the trials came from.
    """

    channels: list[str]
    rate_hz: float
    data: np.ndarray
    boundaries: np.ndarray
    labels: list[str]
    windows_s: list[tuple[float, float]] = field(default_factory=list)
    source: str = ""

    @property
    def n_trials(self) -> int:
        return len(self.labels)

    def _check_index(self, i: int) -> int:
        if not -self.n_trials <= i < self.n_trials:
            raise InputError(
                f"trial {i} does not exist; there are {self.n_trials} trials", path=self.source or None
            )
        return i % self.n_trials

    def trial(self, i: int) -> Recording:
        """The envelopes of trial ``i`` alone."""
        i = self._check_index(i)
        a, b = self.boundaries[i], self.boundaries[i + 1]
        start = self.windows_s[i][0] if self.windows_s else a / self.rate_hz
        return Recording(
            channels=list(self.channels),
            rate_hz=self.rate_hz,
            data=self.data[:, a:b].copy(),
            start_time_s=start,
            source=self.source,
            units=["1"] * len(self.channels),
            notes=[f"trial {self.labels[i]}"],
        )

    def coefficients_of_trial(self, C: np.ndarray, i: int) -> np.ndarray:
        """The columns of C (N x T, over the concatenated trials) that belong to trial ``i``."""
        C = np.asarray(C)
        if C.ndim != 2 or C.shape[1] != self.data.shape[1]:
            raise InputError(
                f"coefficients of shape {C.shape} do not span the {self.data.shape[1]} samples of the trials"
            )
        i = self._check_index(i)
        return C[:, self.boundaries[i] : self.boundaries[i + 1]]

    def time_s(self) -> np.ndarray:
        """Time over the concatenation, s (continuous, starting at 0)."""
        return np.arange(self.data.shape[1]) / self.rate_hz

    def normalised_by_peak(self) -> TrialSet:
        """The same trials with each muscle divided by its peak across all of them."""
        peak = self.data.max(axis=1)
        for name, p in zip(self.channels, peak):
            if not p > 0:
                raise InputError("no activity in any trial", path=self.source or None, channel=name)
        return replace(self, data=self.data / peak[:, None])

    # ----------------------------------------------------------- constructors

    @classmethod
    def whole(cls, envelopes: Recording) -> TrialSet:
        """The whole recording as a single trial."""
        end = envelopes.start_time_s + envelopes.n_samples / envelopes.rate_hz
        return cls.from_windows(envelopes, [(envelopes.start_time_s, end)], labels=["all"])

    @classmethod
    def from_recordings(cls, envelopes: Sequence[Recording], labels: Sequence[str] | None = None) -> TrialSet:
        """One trial per envelope recording (all at the same rate, same channels)."""
        envelopes = list(envelopes)
        if not envelopes:
            raise InputError("no trial recordings were given")
        first = envelopes[0]
        for e in envelopes[1:]:
            if e.channels != first.channels:
                raise InputError(
                    "the trials do not have the same channels in the same order", path=e.source or None
                )
            if e.rate_hz != first.rate_hz:
                raise InputError(
                    f"rate {e.rate_hz:g} Hz differs from the first trial's {first.rate_hz:g} Hz; "
                    "process all trials to the same target rate",
                    path=e.source or None,
                )
        lengths = [e.n_samples for e in envelopes]
        bounds = np.concatenate(([0], np.cumsum(lengths))).astype(int)
        labels = (
            list(labels)
            if labels is not None
            else [e.source or f"trial {k + 1}" for k, e in enumerate(envelopes)]
        )
        windows = [(e.start_time_s, e.start_time_s + e.n_samples / e.rate_hz) for e in envelopes]
        return cls(
            channels=list(first.channels),
            rate_hz=first.rate_hz,
            data=np.hstack([e.data for e in envelopes]),
            boundaries=bounds,
            labels=labels,
            windows_s=windows,
            source=first.source,
        )

    @classmethod
    def from_windows(
        cls, envelopes: Recording, windows: Sequence[tuple[float, float]], labels: Sequence[str] | None = None
    ) -> TrialSet:
        """Trials between the given (start, stop) times in seconds (recording time)."""
        windows = [(float(a), float(b)) for a, b in windows]
        if not windows:
            raise InputError("no trial windows were given", path=envelopes.source or None)
        rate = envelopes.rate_hz
        t0 = envelopes.start_time_s
        t_end = t0 + envelopes.n_samples / rate
        pieces, bounds = [], [0]
        for k, (a, b) in enumerate(windows):
            name = f"window {k + 1} ({a:g}-{b:g} s)"
            if not b > a:
                raise InputError(
                    f"{name} does not end after it starts", path=envelopes.source or None, field="windows"
                )
            if a < t0 - 0.5 / rate or b > t_end + 0.5 / rate:
                raise InputError(
                    f"{name} lies outside the recording ({t0:g}-{t_end:g} s); choose windows inside it",
                    path=envelopes.source or None,
                    field="windows",
                )
            i0 = max(0, int(math.ceil((a - t0) * rate - 1e-6)))
            i1 = min(envelopes.n_samples, int(math.ceil((b - t0) * rate - 1e-6)))
            if i1 - i0 < 2:
                raise InputError(
                    f"{name} holds fewer than 2 samples at {rate:g} Hz",
                    path=envelopes.source or None,
                    field="windows",
                )
            pieces.append(envelopes.data[:, i0:i1])
            bounds.append(bounds[-1] + i1 - i0)
        labels = list(labels) if labels is not None else [f"trial {k + 1}" for k in range(len(windows))]
        if len(labels) != len(windows):
            raise InputError(f"{len(labels)} labels for {len(windows)} trial windows")
        return cls(
            channels=list(envelopes.channels),
            rate_hz=rate,
            data=np.hstack(pieces),
            boundaries=np.asarray(bounds, dtype=int),
            labels=labels,
            windows_s=windows,
            source=envelopes.source,
        )

    @classmethod
    def from_events(cls, envelopes: Recording, start_label: str, stop_label: str) -> TrialSet:
        """Trials from pairs of events: each ``start_label`` to the next ``stop_label``.

        Event times are in the recording's time base (as ``Recording.time_s``).
        """
        events = sorted(envelopes.events, key=lambda e: e.time_s)
        labels_present = sorted({e.label for e in events})
        for lab in (start_label, stop_label):
            if lab not in labels_present:
                raise InputError(
                    unknown_name_message("event", lab, labels_present), path=envelopes.source or None
                )
        windows = []
        open_t = None
        for e in events:
            if e.label == start_label and open_t is None:
                open_t = e.time_s
            elif e.label == stop_label and open_t is not None:
                if e.time_s > open_t:
                    windows.append((open_t, e.time_s))
                open_t = None
        if not windows:
            raise InputError(
                f"no '{start_label}' event is followed by a '{stop_label}' event",
                path=envelopes.source or None,
            )
        return cls.from_windows(envelopes, windows)

    @classmethod
    def from_onsets(
        cls,
        envelopes: Recording,
        *,
        threshold: float = 0.2,
        min_duration_s: float = 0.2,
        merge_gap_s: float = 0.2,
        pad_s: float = 0.1,
    ) -> TrialSet:
        """Trials found by onset detection on the envelopes.

        The activity signal is the mean over muscles of each envelope divided
        by its own peak. A trial is a stretch where it stays above
        ``baseline + threshold * (peak - baseline)`` (baseline: its 5th
        percentile); stretches closer than ``merge_gap_s`` are merged, those
        shorter than ``min_duration_s`` dropped, and each is widened by
        ``pad_s`` on both sides (within the recording).
        """
        if not 0 < threshold < 1:
            raise ConfigError(f"onset threshold is a fraction in (0, 1), got {threshold}", field="threshold")
        data = envelopes.data
        peak = data.max(axis=1, keepdims=True)
        peak[peak == 0] = 1.0
        activity = np.mean(data / peak, axis=0)
        base = float(np.percentile(activity, 5))
        level = base + threshold * (float(activity.max()) - base)
        above = activity > level
        edges = np.diff(np.concatenate(([0], above.view(np.int8), [0])))
        starts = list(np.flatnonzero(edges == 1))
        stops = list(np.flatnonzero(edges == -1))
        rate = envelopes.rate_hz
        merged = []
        for a, b in zip(starts, stops):
            if merged and (a - merged[-1][1]) / rate < merge_gap_s:
                merged[-1][1] = b
            else:
                merged.append([a, b])
        merged = [(a, b) for a, b in merged if (b - a) / rate >= min_duration_s]
        if not merged:
            raise InputError(
                f"onset detection found no burst above {threshold:.0%} of the activity range lasting "
                f"{min_duration_s:g} s; give trial windows instead",
                path=envelopes.source or None,
            )
        pad = int(round(pad_s * rate))
        t0 = envelopes.start_time_s
        windows = [
            (t0 + max(0, a - pad) / rate, t0 + min(envelopes.n_samples, b + pad) / rate) for a, b in merged
        ]
        return cls.from_windows(envelopes, windows)


def parse_windows(text: str) -> list[tuple[float, float]]:
    """Parse ``"0.5:2.0,3:4.5"`` into [(0.5, 2.0), (3.0, 4.5)] (seconds)."""
    out = []
    for k, part in enumerate(p for p in text.split(",") if p.strip()):
        try:
            a, b = part.split(":")
            out.append((float(a), float(b)))
        except ValueError:
            raise InputError(
                f"trial window {k + 1} ('{part.strip()}') is not START:STOP in seconds, e.g. 0.5:2.0",
                field="windows",
            ) from None
    if not out:
        raise InputError(f"no trial windows in '{text}'; write them as 0.5:2.0,3:4.5", field="windows")
    return out
