"""The second-order activation filter of Appendix C (eqs 9, 16-18).

Equation 9 models activation dynamics with equal activation and
deactivation constants as ``H(p) = 1 / ((1 + tau_act p)(1 + tau_ne p))``.
Its exact zero-order-hold discretisation at sampling period ``T_e`` is::

    H(z) = (b1 z + b0) / (z^2 + a1 z + a0),   p1 = exp(-T_e/tau_act), p2 = exp(-T_e/tau_ne)
    b1 = (tau_act (1 - p1) - tau_ne (1 - p2)) / (tau_act - tau_ne)
    b0 = p1 p2 - (tau_act p2 - tau_ne p1) / (tau_act - tau_ne)
    a1 = -(p1 + p2),  a0 = p1 p2

b1, a1 and a0 are the paper's. The paper prints ``b0 = p1 p2 - (p2 - p1) /
(tau_act - tau_ne)``, which divides a difference of exponentials by a time
(not dimensionless) and gives a static gain H(1) != 1; that is why the paper
divides by its static gain (eq. 18). With the exact b0, ``b1 + b0 = (1 - p1)(1
- p2)`` and the static gain is exactly 1; the division of eq. 18 is kept (it
is then a no-op up to rounding) so that ``paper_b0=True`` reproduces the
paper's filter as printed.

Public API:

* :func:`filter_coefficients(dt, tau_act=0.05, tau_ne=0.001, paper_b0=False) -> (b, a)`
* :func:`activation_filter(c_raw, dt, tau_act=0.05, tau_ne=0.001, initial="steady") -> c`
  (eq. 17 then 18, along the last axis)
* :func:`filter_matrix(n, dt, ...)`: the same linear map as an (n, n) matrix
* :func:`continuous_step_response(t, tau_act, tau_ne)`
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter, lfilter_zi

from ..errors import InputError

TAU_ACT = 0.050
TAU_NE = 0.001
T_E = 0.010


def filter_coefficients(
    dt: float = T_E, tau_act: float = TAU_ACT, tau_ne: float = TAU_NE, *, paper_b0: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Numerator ``[0, b1, b0]`` and denominator ``[1, a1, a0]`` of eq. 16, normalised by eq. 18.

    Args:
        dt: sampling period T_e, seconds.
        tau_act, tau_ne: time constants, seconds (must differ).
        paper_b0: use the paper's printed b0 instead of the exact one.
    """
    if not (dt > 0 and tau_act > 0 and tau_ne > 0):
        raise InputError(f"filter period and time constants must be positive (T_e = {dt!r} s)")
    if abs(tau_act - tau_ne) < 1e-12:
        raise InputError("tau_act and tau_ne must differ for the two-pole filter of eq. 9")
    p1, p2 = np.exp(-dt / tau_act), np.exp(-dt / tau_ne)
    b1 = (tau_act * (1.0 - p1) - tau_ne * (1.0 - p2)) / (tau_act - tau_ne)
    if paper_b0:
        b0 = p2 * p1 - (p2 - p1) / (tau_act - tau_ne)
    else:
        b0 = p1 * p2 - (tau_act * p2 - tau_ne * p1) / (tau_act - tau_ne)
    a1, a0 = -(p1 + p2), p1 * p2
    gain = (b1 + b0) / (1.0 + a1 + a0)
    return np.array([0.0, b1, b0]) / gain, np.array([1.0, a1, a0])


def activation_filter(
    c_raw: np.ndarray,
    dt: float = T_E,
    tau_act: float = TAU_ACT,
    tau_ne: float = TAU_NE,
    *,
    initial: str = "steady",
    paper_b0: bool = False,
) -> np.ndarray:
    """Filter coefficients (or activations) along the last axis (eqs 17, 18).

    Args:
        c_raw: shape ``(..., n_samples)``, sampled every ``dt`` seconds.
        initial: ``"steady"`` starts as if the first sample had always been
            applied (no start-up transient); ``"zero"`` starts from rest.
    """
    x = np.asarray(c_raw, dtype=float)
    b, a = filter_coefficients(dt, tau_act, tau_ne, paper_b0=paper_b0)
    if initial == "zero":
        return lfilter(b, a, x, axis=-1)
    if initial != "steady":
        raise InputError(f"initial must be 'steady' or 'zero', not {initial!r}", field="initial")
    zi = lfilter_zi(b, a)
    x2 = np.moveaxis(x, -1, 0)
    zi_full = zi.reshape((-1,) + (1,) * (x2.ndim - 1)) * x2[0][None, ...]
    y, _ = lfilter(b, a, x2, axis=0, zi=zi_full)
    return np.moveaxis(y, 0, -1)


def filter_matrix(
    n: int, dt: float = T_E, tau_act: float = TAU_ACT, tau_ne: float = TAU_NE, *, initial: str = "steady"
) -> np.ndarray:
    """The filter as a lower-triangular ``(n, n)`` matrix: ``c = c_raw @ F.T``."""
    return activation_filter(np.eye(n), dt, tau_act, tau_ne, initial=initial).T


def continuous_step_response(t: np.ndarray, tau_act: float = TAU_ACT, tau_ne: float = TAU_NE) -> np.ndarray:
    """Unit-step response of eq. 9, ``1 - (tau_act e^{-t/tau_act} - tau_ne e^{-t/tau_ne}) / (tau_act - tau_ne)``."""
    t = np.asarray(t, dtype=float)
    y = 1.0 - (tau_act * np.exp(-t / tau_act) - tau_ne * np.exp(-t / tau_ne)) / (tau_act - tau_ne)
    return np.where(t >= 0, y, 0.0)
