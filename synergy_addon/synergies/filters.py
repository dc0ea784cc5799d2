"""The filters of EMG processing (paper, Appendix A): zero-phase Butterworth
band-pass and envelope low-pass designed for a recording's rate, the fewest
samples they need, and ECG removal (FastICA with the ECG components
high-passed, or a plain high-pass). Used by :mod:`synergy_addon.synergies.emg`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..errors import InputError, SynergyWarning
from .settings import EcgMethod, ProcessingSettings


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
    if settings.ecg != EcgMethod.NONE:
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
    data: np.ndarray, rate_hz: float, *, method: str = EcgMethod.ICA, highpass_hz: float = 30.0, seed: int = 0
) -> tuple[np.ndarray, list[str]]:
    """Remove ECG contamination from band-passed EMG (channels x samples, volts).

    ``method`` (:class:`EcgMethod`) ``"ica"``: FastICA on all channels; components that are spiky (kurtosis
    > 6) and carry more than 30 % of their power below ``highpass_hz`` are
    taken as ECG and high-passed at ``highpass_hz`` before mixing back (the
    ICA + high-pass procedure of Willigenburg et al. 2012, which keeps the
    EMG power such components carry above the ECG band). With fewer than two
    channels it falls back to ``"highpass"``. ``"highpass"``: every channel
    high-passed at ``highpass_hz`` (4th-order zero-phase Butterworth);
    ``"none"`` returns the data unchanged. Returns the cleaned data and sentences saying what was done.
    """
    method = EcgMethod.parse(method, "ecg", "ECG method", error=InputError)
    if method == EcgMethod.NONE:
        return data, []
    sos = _sos(4, highpass_hz, "highpass", rate_hz)
    if method == EcgMethod.ICA and data.shape[0] >= 2:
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
    if method == EcgMethod.ICA:
        notes.append("ECG removal: ICA needs two channels or more; a high-pass was used instead")
    out = np.empty_like(data)
    for i in range(data.shape[0]):
        out[i] = _filtfilt(sos, data[i])
    notes.append(f"ECG removal: every channel high-passed at {highpass_hz:g} Hz")
    return out, notes
