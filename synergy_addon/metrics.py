"""Quality figures: r^2 per DoF and the cross-correlation of coefficient curves.

* r^2 is the coefficient of determination ``1 - SSE / SST`` with ``SSE =
  sum (q - q_d)^2`` and ``SST = sum (q_d - mean(q_d))^2`` over the samples
  (the paper's Tables 1 and 2); it is negative when the fit is worse than
  the recording's mean, and NaN when the recording is constant.
* The cross-correlation of an original and an optimised coefficient curve
  (Figures 11 and 12) is, at each lag k (samples), Pearson's r of the
  samples the two curves share once ``c_b`` is shifted by k::

      x = c_a[t], y = c_b[t + k]   for the t where both exist (T - |k| samples)
      r(k) = sum (x - mean x)(y - mean y) / sqrt(sum (x - mean x)^2 sum (y - mean y)^2)

  so 1 means the same shape at that lag whatever the amplitude and offset,
  and r(0) is exactly ``numpy.corrcoef``. Means and norms are those of the
  overlap, not of the whole curves (unlike MATLAB's ``xcorr(..., 'coeff')``,
  which divides by the full-length norms and so shrinks towards 0 as the lag
  grows): a shape shifted by k samples scores 1 at lag k. Lags stop at
  ``max_lag_s`` (0.5 s), where the overlap is still most of the curve. This
  is the project's one cross-correlation; the solve stores it per synergy
  with :func:`cross_correlation_document`.

Public API: :func:`r_squared(q, q_target, names=None) -> {dof: r2}`,
:func:`normalised_cost(q, q_target)`, :func:`cross_correlation(c_a, c_b, rate_hz, max_lag_s=0.5) -> CrossCorrelation`,
:func:`cross_correlation_document(c_ref, c, rate_hz, max_lag_s=0.5) -> dict`
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError


def _pair(q: np.ndarray, q_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q, qt = np.atleast_2d(np.asarray(q, dtype=float)), np.atleast_2d(np.asarray(q_target, dtype=float))
    if q.shape != qt.shape:
        raise InputError(f"simulated shape {q.shape} differs from target shape {qt.shape}")
    return q, qt


def r_squared(q: np.ndarray, q_target: np.ndarray, names: list[str] | None = None) -> dict[str, float]:
    """r^2 = 1 - SSE/SST per row (DoF) of ``(n_dofs, n_samples)`` arrays, keyed by ``names``."""
    q, qt = _pair(q, q_target)
    names = names or [str(i) for i in range(q.shape[0])]
    sse = np.sum((q - qt) ** 2, axis=1)
    sst = np.sum((qt - qt.mean(axis=1, keepdims=True)) ** 2, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = np.where(sst > 0, 1.0 - sse / sst, np.nan)
    return {n: float(v) for n, v in zip(names, r2)}


def normalised_cost(q: np.ndarray, q_target: np.ndarray) -> float:
    """Sum over DoF of SSE/SST (= sum of 1 - r^2): each DoF weighs the same whatever its range."""
    q, qt = _pair(q, q_target)
    sse = np.sum((q - qt) ** 2, axis=-1)
    sst = np.maximum(np.sum((qt - qt.mean(axis=-1, keepdims=True)) ** 2, axis=-1), 1e-12)
    return float(np.sum(sse / sst))


@dataclass
class CrossCorrelation:
    """``lags_s`` (n_lags,), ``values`` (n_curves, n_lags); ``peak`` and ``peak_lag_s`` per curve,
    ``zero_lag`` the correlation without shift."""

    lags_s: np.ndarray
    values: np.ndarray
    peak: np.ndarray
    peak_lag_s: np.ndarray
    zero_lag: np.ndarray


def cross_correlation(
    c_a: np.ndarray, c_b: np.ndarray, rate_hz: float, max_lag_s: float = 0.5
) -> CrossCorrelation:
    """Pearson's r of rows of ``c_a`` and ``c_b`` (N x T) over their overlap at each lag up to ``max_lag_s``.

    ``rate_hz`` is the sample rate of the curves (Hz); lags are returned in
    seconds. A positive lag means ``c_b`` is late relative to ``c_a``. A
    constant overlap gives NaN at that lag. See the module docstring for the
    normalisation.
    """
    a, b = _pair(c_a, c_b)
    n = a.shape[1]
    if n < 2 or rate_hz <= 0 or max_lag_s < 0:
        raise InputError(
            f"a cross-correlation needs curves of 2 samples or more, a positive rate and a lag >= 0 "
            f"(got {n} samples, {rate_hz!r} Hz, {max_lag_s!r} s)",
            field="max_lag_s",
        )
    max_lag = min(int(round(max_lag_s * rate_hz)), n - 2)
    lags = np.arange(-max_lag, max_lag + 1)
    values = np.full((a.shape[0], lags.size), np.nan)
    for i in range(a.shape[0]):
        for j, lag in enumerate(lags):
            x = a[i, : n - lag] if lag >= 0 else a[i, -lag:]
            y = b[i, lag:] if lag >= 0 else b[i, : n + lag]
            x, y = x - x.mean(), y - y.mean()
            den = np.sqrt(np.sum(x * x) * np.sum(y * y))
            values[i, j] = np.sum(x * y) / den if den > 0 else np.nan
    best = np.nanargmax(np.where(np.isnan(values), -np.inf, values), axis=1)
    rows = np.arange(a.shape[0])
    return CrossCorrelation(
        lags_s=lags / rate_hz,
        values=values,
        peak=values[rows, best],
        peak_lag_s=lags[best] / rate_hz,
        zero_lag=values[:, max_lag],
    )


def cross_correlation_document(
    c_ref: np.ndarray, c: np.ndarray, rate_hz: float, max_lag_s: float = 0.5
) -> dict:
    """:func:`cross_correlation` of the first ``min(T_ref, T)`` samples, as JSON-ready lists per synergy.

    ``{"rate_hz", "synergies": [{"lags_s", "r", "peak_r", "peak_lag_s", "zero_lag_r"}, ...]}``.
    """
    n = min(np.shape(c_ref)[1], np.shape(c)[1])
    xc = cross_correlation(np.asarray(c_ref)[:, :n], np.asarray(c)[:, :n], rate_hz, max_lag_s=max_lag_s)
    return {
        "rate_hz": rate_hz,
        "synergies": [
            {
                "lags_s": np.asarray(xc.lags_s).tolist(),
                "r": np.asarray(xc.values[i]).tolist(),
                "peak_r": float(xc.peak[i]),
                "peak_lag_s": float(xc.peak_lag_s[i]),
                "zero_lag_r": float(xc.zero_lag[i]),
            }
            for i in range(xc.values.shape[0])
        ],
    }
