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

The filters and the ECG removal live in ``filters``, the settings in
``settings``, the trials in ``trials``; all are importable from here.

Trials (:class:`TrialSet`) are cut from envelopes by C3D event pairs, time
windows or onset detection, and concatenated for extraction with their
boundaries kept, so one trial's coefficients can be taken back out.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ..errors import ConfigError, InputError, SynergyWarning
from ..logs import get_logger
from ..progress import CancelToken, ProgressCallback, no_progress, subrange
from ..recording import Recording
from .filters import _filtfilt, _min_samples, design_filters, fastica, min_samples, remove_ecg
from .settings import ECG_METHODS, NORMALISATIONS, Choice, EcgMethod, Normalisation, ProcessingSettings
from .trials import TrialSet, parse_windows

__all__ = [
    "ECG_METHODS",
    "NORMALISATIONS",
    "Choice",
    "EcgMethod",
    "Normalisation",
    "ProcessingSettings",
    "TrialSet",
    "design_filters",
    "fastica",
    "fill_gaps",
    "looks_like_envelopes",
    "min_samples",
    "normalise_envelopes",
    "parse_windows",
    "process_emg",
    "process_trials",
    "remove_ecg",
]


log = get_logger(__name__)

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
    from ..io.limits import check_envelope_rate

    check_envelope_rate(recording, settings.target_rate_hz)  # refused up front, with the size it would make
    src = recording.source
    rate = recording.rate_hz
    D, n = recording.data.shape
    if D == 0:
        raise InputError("the recording has no channels; choose EMG channels to process", path=src or None)
    target = settings.target_rate_hz or rate
    if settings.envelope_input:
        log.info("envelopes of %d channel(s): resampled to %g Hz, not filtered", D, target)
        return _resampled_envelopes(recording, settings, progress, cancel)
    filters = design_filters(settings, rate, source=src)
    _log_filters(D, filters, settings, target)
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
    if settings.ecg == EcgMethod.ICA and D >= 2:
        # ICA needs every channel at once: band-pass them all first (one copy of the data).
        band = np.empty((D, n))
        for i, x in enumerate(cleaned):
            band[i] = _filtfilt(filters["band_sos"], x)
        cleaned = None
        band, ecg_notes = remove_ecg(band, rate, method=EcgMethod.ICA, highpass_hz=settings.ecg_highpass_hz)
        notes += ecg_notes
        out = []
        for i in range(D):
            if cancel is not None:
                cancel.check()
            out.append(_envelope_of_band(band[i], rate, filters, settings))
            progress((i + 1) / D, f"envelope of {recording.channels[i]}")
        return np.vstack(out), notes
    if settings.ecg != EcgMethod.NONE:
        notes.append(f"ECG removal: every channel high-passed at {settings.ecg_highpass_hz:g} Hz")
    out = []
    for i in range(D):
        if cancel is not None:
            cancel.check()
        x = cleaned[i]
        if settings.ecg != EcgMethod.NONE:
            x = _filtfilt(filters["ecg_sos"], x)
        out.append(envelope_channel(x, rate, filters, settings))
        cleaned[i] = None  # free the raw copy as soon as it is used
        progress((i + 1) / D, f"envelope of {recording.channels[i]}")
    return np.vstack(out), notes


def _log_filters(n_channels: int, filters: dict, settings: ProcessingSettings, target_hz: float) -> None:
    low, high = filters["band_hz"]
    log.info(
        "envelopes of %d channel(s): band-pass %g-%g Hz, rectified, low-pass %g Hz, at %g Hz; ECG removal: %s",
        n_channels,
        low,
        high,
        settings.lowpass_hz,
        target_hz,
        settings.ecg,
    )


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
    if settings.normalise == Normalisation.NONE:
        return envelopes
    channels = envelopes[0].channels
    if settings.normalise == Normalisation.PEAK:
        peak = np.max(np.hstack([e.data for e in envelopes]), axis=1)
        what = "its peak across all trials"
    else:
        if mvc is None:
            raise ConfigError(
                "normalisation 'mvc' needs a maximum-voluntary-contraction recording (--mvc FILE)",
                field="normalise",
            )
        mvc_sel = mvc.select(channels)
        mvc_env = process_emg(mvc_sel, replace(settings, normalise=Normalisation.NONE))
        peak = mvc_env.data.max(axis=1)
        what = f"its MVC peak ({mvc.source or 'MVC recording'})"
    for name, p in zip(channels, peak):
        if not p > 0:
            raise InputError(
                "the envelope used for normalisation is zero everywhere; the muscle shows no activity",
                path=(
                    mvc.source
                    if settings.normalise == Normalisation.MVC and mvc is not None
                    else envelopes[0].source
                )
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
