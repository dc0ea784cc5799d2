"""What is built on one factorisation: the VAF curve over N and the N it
suggests, coefficients fitted to fixed synergies, and the pairing of two
synergy sets by cosine similarity."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import InputError
from ..logs import get_logger
from ..progress import ProgressCallback, no_progress, subrange
from .anls import (
    DEFAULT_RESTARTS,
    SynergySet,
    _check_matrix,
    _check_n,
    extract_synergies,
)
from .nnls import _single_blas_thread, nnls_bpp

log = get_logger(__name__)


def vaf_curve(
    A,
    n_max: int | None = None,
    *,
    restarts: int = DEFAULT_RESTARTS,
    progress: ProgressCallback = no_progress,
    threshold: float | None = None,
    margin: int = 2,
    **options,
) -> list[SynergySet]:
    """Synergy sets for N = 1..n_max (default: the number of muscles D).

    ``[s.vaf for s in result]`` is the VAF curve; pass it to :func:`suggest_n`.
    ``options`` are the other keywords of :func:`extract_synergies` (``muscles``,
    ``agree``, ``seed``, ``tol``, ``max_iter``, ``rate_hz``, ``cancel``), the same for every N.
    With a ``threshold`` (VAF fraction), the points more than ``margin``
    beyond the first N reaching it are computed with one restart only (the
    deterministic NNDSVDa start): they only draw the tail of the curve, and
    with many synergies each run is long. Recompute one with
    :func:`extract_synergies` if it is to be used.
    """
    A = _check_matrix(A)
    D = A.shape[0]
    n_max = D if n_max is None else n_max
    _check_n(n_max, D, A.shape[1])
    # Work grows with N, so progress is weighted by N.
    total = n_max * (n_max + 1) / 2
    done = 0.0
    out = []
    reached = None
    for n in range(1, n_max + 1):
        sub = subrange(progress, done / total, (done + n) / total)
        tail = reached is not None and n > reached + margin
        out.append(extract_synergies(A, n, restarts=1 if tail else restarts, progress=sub, **options))
        log.debug(
            "VAF curve N=%d: %.1f %% (%d restart(s) run%s)",
            n,
            100 * out[-1].vaf,
            out[-1].restarts_run,
            ", a tail point" if tail else "",
        )
        if threshold is not None and reached is None and out[-1].vaf >= threshold:
            reached = n
        done += n
    return out


def suggest_n(vafs: Sequence[float], threshold: float = 0.9) -> int:
    """Smallest N (1-based) whose VAF reaches ``threshold`` (a fraction, 0.9 = 90 %).

    ``vafs[i]`` is the VAF with i + 1 synergies. When no N reaches the
    threshold, the largest N tried is returned.
    """
    vafs = list(vafs)
    if not vafs:
        raise InputError("the VAF curve is empty; compute it for at least N = 1")
    if not 0.0 < threshold <= 1.0:
        raise InputError(f"the VAF threshold is a fraction in (0, 1], got {threshold}", field="threshold")
    for i, v in enumerate(vafs):
        if v >= threshold:
            return i + 1
    return len(vafs)


def fit_coefficients(A, W) -> np.ndarray:
    """Coefficients C (N x T) >= 0 that best fit A (D x T) with the synergies W (D x N) fixed."""
    A = _check_matrix(A)
    try:
        W = np.asarray(W, dtype=float)
    except (TypeError, ValueError):
        raise InputError("the synergy matrix W is not numeric") from None
    if W.ndim != 2 or W.shape[0] != A.shape[0]:
        raise InputError(
            f"W has shape {W.shape} but A has {A.shape[0]} muscles; W must be (muscles, synergies) "
            "with the muscles in the same order as A"
        )
    if not np.all(np.isfinite(W)) or W.min() < 0:
        raise InputError("W must be finite and non-negative")
    with _single_blas_thread():
        return nnls_bpp(W.T @ W, W.T @ A)


def match_synergies(W_ref, W) -> tuple[np.ndarray, np.ndarray]:
    """Pair the synergies of W with those of W_ref by cosine similarity.

    Optimal assignment (Hungarian method) maximising the summed cosine.
    Returns ``(permutation, cosines)`` with ``W[:, permutation[i]]`` the
    match of ``W_ref[:, i]`` and ``cosines[i]`` their cosine similarity.
    W may have more synergies than W_ref; W_ref may not have more than W.
    """
    from scipy.optimize import linear_sum_assignment

    W_ref = np.asarray(W_ref, dtype=float)
    W = np.asarray(W, dtype=float)
    if W_ref.ndim != 2 or W.ndim != 2 or W_ref.shape[0] != W.shape[0]:
        raise InputError(
            f"synergy sets of shapes {W_ref.shape} and {W.shape} cannot be matched: "
            "both must be (muscles, synergies) over the same muscles"
        )
    if W_ref.shape[1] > W.shape[1]:
        raise InputError(
            f"the reference has {W_ref.shape[1]} synergies but the other set only {W.shape[1]}; "
            "swap the arguments or extract more synergies"
        )
    a = W_ref / np.maximum(np.linalg.norm(W_ref, axis=0), 1e-300)
    b = W / np.maximum(np.linalg.norm(W, axis=0), 1e-300)
    cos = a.T @ b
    rows, cols = linear_sum_assignment(-cos)
    perm = np.empty(W_ref.shape[1], dtype=int)
    perm[rows] = cols
    return perm, cos[np.arange(W_ref.shape[1]), perm]
