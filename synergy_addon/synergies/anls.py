"""The ANLS core of the synergy factorisation (paper, eq. 1-2): A ~ W C by
alternating non-negative least squares (Kim and Park 2008) with extrapolated
iterates (Ang and Gillis 2019) and seeded restarts, the options of the runs
(:class:`NmfOptions`), the result type :class:`SynergySet` and the VAF.
:mod:`synergy_addon.synergies.nmf` is the public face of this module, of
``nnls`` and of ``fitting``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import InputError
from ..logs import get_logger
from ..progress import CancelToken, ProgressCallback, no_progress
from .nnls import _single_blas_thread, nnls_bpp

log = get_logger(__name__)

DEFAULT_RESTARTS = 10
DEFAULT_TOL = 1e-6
DEFAULT_MAX_ITER = 500
# Restarts stop once this many runs have ended at the best VAF (within AGREE_VAF):
# further random starts then almost never find a better optimum.
DEFAULT_AGREE = 3
AGREE_VAF = 1e-4


@dataclass(frozen=True)
class NmfOptions:
    """The settings of every NMF run of an extraction (see :func:`extract_synergies`).

    Attributes:
        restarts: runs at most per N, the first from NNDSVDa, the others seeded random.
        agree: stop the restarts once this many reach the best VAF (0 runs all).
        seed: seed of the random restarts.
        tol: a run stops when one iteration gains less VAF than this (fraction).
        max_iter: iterations per run.
    """

    restarts: int = DEFAULT_RESTARTS
    agree: int = DEFAULT_AGREE
    seed: int = 0
    tol: float = DEFAULT_TOL
    max_iter: int = DEFAULT_MAX_ITER

    def to_dict(self) -> dict:
        return asdict(self)


# --------------------------------------------------------------------------- results


@dataclass
class SynergySet:
    """Synergies W and coefficients C of one factorisation A ~ W C.

    Attributes:
        muscles: muscle (channel) names, one per row of W.
        W: synergies, shape (D, N); each column has unit Euclidean norm.
        C: coefficients, shape (N, T), dimensionless (units of A).
        vaf: overall VAF, ``1 - ||A - WC||^2 / ||A||^2`` (uncentred).
        vaf_per_muscle: the same per row of A, shape (D,).
        converged: whether the stopping rule was met before ``max_iter``.
        iterations: ANLS iterations of the kept restart.
        objective: ``||A - WC||_F^2`` of the kept restart.
        restarts, seed: how it was computed (``restarts`` asked for).
        restarts_run: restarts actually run (fewer when they agreed early).
        rate_hz: sample rate of C in Hz (0 when unknown).
    """

    muscles: list[str]
    W: np.ndarray
    C: np.ndarray
    vaf: float
    vaf_per_muscle: np.ndarray
    converged: bool
    iterations: int
    objective: float
    restarts: int = DEFAULT_RESTARTS
    seed: int = 0
    rate_hz: float = 0.0
    notes: list[str] = field(default_factory=list)
    restarts_run: int = 0

    @property
    def n(self) -> int:
        """Number of synergies N."""
        return self.W.shape[1]

    def reconstruction(self) -> np.ndarray:
        """W C, shape (D, T)."""
        return self.W @ self.C


def vaf(A: np.ndarray, A_hat: np.ndarray) -> float:
    """Uncentred variance accounted for, ``1 - ||A - A_hat||^2 / ||A||^2``."""
    A = np.asarray(A, dtype=float)
    total = float(np.sum(A * A))
    if total == 0.0:
        return 1.0 if not np.any(A_hat) else 0.0
    return 1.0 - float(np.sum((A - A_hat) ** 2)) / total


def vaf_per_row(A: np.ndarray, A_hat: np.ndarray) -> np.ndarray:
    """Uncentred VAF of each row (muscle); 1 for an all-zero row fitted by zeros."""
    A = np.asarray(A, dtype=float)
    total = np.sum(A * A, axis=1)
    resid = np.sum((A - A_hat) ** 2, axis=1)
    out = np.ones(A.shape[0])
    nz = total > 0
    out[nz] = 1.0 - resid[nz] / total[nz]
    out[~nz & (resid > 0)] = 0.0
    return out


# --------------------------------------------------------------------------- checks


def _check_matrix(A, what: str = "envelope matrix A") -> np.ndarray:
    try:
        A = np.asarray(A, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"the {what} is not numeric; pass an array of shape (muscles, samples)") from None
    if A.ndim != 2 or A.shape[0] == 0 or A.shape[1] == 0:
        raise InputError(f"the {what} must be 2-D (muscles x samples), got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        r, c = np.argwhere(~np.isfinite(A))[0]
        raise InputError(
            f"the {what} has a NaN or infinite value at muscle row {r}, sample {c}; fill gaps first"
        )
    if A.min() < 0:
        r, c = np.unravel_index(np.argmin(A), A.shape)
        raise InputError(
            f"the {what} has a negative value ({A[r, c]:.3g}) at muscle row {r}, sample {c}; "
            "NMF needs non-negative envelopes (rectify and low-pass the EMG first)"
        )
    return A


def _check_n(n: int, D: int, T: int) -> int:
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"the number of synergies must be a positive integer, got {n!r}", field="n")
    if n > D:
        raise InputError(
            f"{n} synergies were asked for but there are only {D} muscles; "
            f"choose N between 1 and {D} (synergies cannot outnumber muscles)",
            field="n",
        )
    if n > T:
        raise InputError(f"{n} synergies need at least {n} samples, the envelopes have {T}", field="n")
    return int(n)


# --------------------------------------------------------------------------- ANLS


# Extrapolation weights of Ang and Gillis (2019): start, growth on success, the cap's
# growth, and the division on failure (their recommended values).
_BETA0, _BETA_GROW, _BETA_CAP_GROW, _BETA_SHRINK = 0.5, 1.05, 1.01, 1.5


def _anls(
    A: np.ndarray, W: np.ndarray, tol: float, max_iter: int, cancel: CancelToken | None
) -> tuple[np.ndarray, np.ndarray, bool, int, float]:
    """One ANLS run from the initial W. Returns W, C, converged, iterations, objective.

    Each iteration solves C exactly (NNLS) for W, extrapolates it,
    ``C + beta (C - C_prev)`` clipped at 0, and solves W exactly for that C,
    then extrapolates W the same way for the next iteration (Ang and Gillis
    2019, "Accelerating nonnegative matrix factorization algorithms using
    extrapolation"). A step that raises ||A - WC||^2 is undone and beta
    divided by 1.5; one that lowers it raises beta by 5 % (up to a cap).
    With beta = 0 this is plain ANLS, which never raises the objective, so
    the accepted objective decreases monotonically; on the synergy data it
    needs 2-6 times fewer iterations than plain ANLS for the same VAF.
    """
    normA2 = float(np.sum(A * A))
    C = nnls_bpp(W.T @ W, W.T @ A)
    f_acc = float(np.sum((A - W @ C) ** 2))
    W_acc, C_acc, Wy = W, C, W
    beta, beta_cap = _BETA0, 1.0
    converged = False
    iterations = 0
    Fw = None
    Fc = C > 0
    for it in range(1, max_iter + 1):
        iterations = it
        if cancel is not None:
            cancel.check()
        Cn = nnls_bpp(Wy.T @ Wy, Wy.T @ A, Fc)
        Fc = Cn > 0
        Cy = np.maximum(Cn + beta * (Cn - C_acc), 0.0)
        CCt = Cy @ Cy.T
        ACt = A @ Cy.T
        Wt = nnls_bpp(CCt, ACt.T, Fw)
        Fw = Wt > 0
        Wn = Wt.T
        # ||A - WC||^2 from the products the W step made: O(D N^2), A is not read again.
        f = max(normA2 - 2.0 * float(np.sum(Wn * ACt)) + float(np.sum((Wn.T @ Wn) * CCt)), 0.0)
        # Round-off allowance, so that a plain step at the optimum counts as accepted.
        if f <= f_acc + 1e-13 * normA2:
            gain = f_acc - f
            Wy = np.maximum(Wn + beta * (Wn - W_acc), 0.0)
            W_acc, C_acc, f_acc = Wn, Cy, f
            beta_cap = min(1.0, _BETA_CAP_GROW * beta_cap)
            beta = min(beta_cap, _BETA_GROW * beta)
            # Stopping rule: the VAF (1 - f / ||A||^2) gained in one iteration is below tol.
            if gain <= tol * normA2 or f <= 1e-14 * normA2:
                converged = True
                break
        else:
            beta_cap = beta
            beta /= _BETA_SHRINK
            Wy = W_acc
    # C solved exactly for the kept W (the accepted C was extrapolated): f only drops.
    W = W_acc
    C = nnls_bpp(W.T @ W, W.T @ A, Fc)
    f = float(np.sum((A - W @ C) ** 2))
    return W, C, converged, iterations, f


def nndsvda_synergies(A: np.ndarray, n: int) -> np.ndarray:
    """Initial W (D x n) by NNDSVDa (Boutsidis and Gallopoulos 2008), deterministic.

    Each singular pair of A is split into its positive and negative parts
    and the larger kept; zeros are replaced by the mean of A so that no
    muscle starts switched off (the 'a' variant).
    """
    # SVD through the D x D Gram matrix: cheap for long recordings (T >> D).
    evals, U = np.linalg.eigh(A @ A.T)
    order = np.argsort(evals)[::-1][:n]
    sv = np.sqrt(np.maximum(evals[order], 0.0))
    U = U[:, order]
    W = np.zeros((A.shape[0], n))
    for j in range(n):
        if sv[j] == 0:
            continue
        u = U[:, j]
        v = (A.T @ u) / sv[j]
        up, un = np.maximum(u, 0), np.maximum(-u, 0)
        vp, vn = np.maximum(v, 0), np.maximum(-v, 0)
        mp = np.linalg.norm(up) * np.linalg.norm(vp)
        mn = np.linalg.norm(un) * np.linalg.norm(vn)
        x, m = (up, mp) if mp >= mn else (un, mn)
        nx = np.linalg.norm(x)
        if nx > 0:
            W[:, j] = np.sqrt(sv[j] * m) * x / nx
    W[W == 0] = float(A.mean())
    return W


def _normalise(W: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scale each synergy to unit norm, C to match, and order by decreasing contribution."""
    norms = np.linalg.norm(W, axis=0)
    norms[norms == 0] = 1.0
    W = W / norms
    C = C * norms[:, None]
    # Order synergies by their share of ||WC||^2 (largest first) so runs are comparable.
    share = np.sum(C * C, axis=1)
    order = np.argsort(-share, kind="stable")
    return W[:, order], C[order]


def _check_extraction(A, n: int, restarts: int, muscles) -> tuple[np.ndarray, int, list[str]]:
    """A as floats, N and the muscle names, or InputError naming what is wrong."""
    A = _check_matrix(A)
    D, T = A.shape
    n = _check_n(n, D, T)
    if restarts < 1:  # checked before the N = D shortcut so bad input is refused alike
        raise InputError(f"restarts must be at least 1, got {restarts}", field="restarts")
    muscles = [f"muscle {i + 1}" for i in range(D)] if muscles is None else [str(m) for m in muscles]
    if len(muscles) != D:
        raise InputError(f"{len(muscles)} muscle names for {D} rows of the envelope matrix", field="muscles")
    if not np.any(A):
        raise InputError("the envelope matrix is all zeros; there is no activity to factorise")
    return A, n, muscles


def _log_restart(n: int, r: int, restarts: int, loss: float, iterations: int, converged: bool) -> None:
    """One NMF run, at debug level (``loss``: ||A - WC||^2 / ||A||^2, so VAF = 1 - loss)."""
    log.debug(
        "NMF N=%d restart %d/%d from %s: VAF %.6f after %d iteration(s)%s",
        n,
        r + 1,
        restarts,
        "NNDSVDa" if r == 0 else "random",
        1.0 - loss,
        iterations,
        "" if converged else " (max_iter, not converged)",
    )


def extract_synergies(
    A,
    n: int,
    *,
    muscles: Sequence[str] | None = None,
    restarts: int = DEFAULT_RESTARTS,
    seed: int = 0,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    rate_hz: float = 0.0,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
    agree: int = DEFAULT_AGREE,
) -> SynergySet:
    """Factorise the envelopes A (D x T, >= 0) into N synergies W and coefficients C.

    Runs ``restarts`` ANLS factorisations, the first from an NNDSVDa
    initial W, the others from seeded random W, and keeps the one with the
    smallest ||A - WC||_F. Each run stops when one iteration
    improves the VAF by less than ``tol``, i.e. ``f_prev - f <= tol ||A||^2``
    with ``f = ||A - WC||^2`` (converged), or after ``max_iter`` iterations
    (not converged).

    Restarts stop early once ``agree`` runs have ended with a VAF within
    ``AGREE_VAF`` (1e-4) of the best so far; ``agree=0`` runs them all.
    """
    A, n, muscles = _check_extraction(A, n, restarts, muscles)
    D = A.shape[0]
    rng = np.random.default_rng(seed)
    # Random W scaled so that W C starts at the magnitude of A.
    scale = np.sqrt(float(A.mean()) / n) if A.mean() > 0 else 1.0
    best = None
    asked = restarts
    if n == D:
        # As many synergies as muscles: W = I, C = A is exact, hence the global optimum.
        best = (np.eye(D), A.copy(), True, 0, 0.0)
        restarts = 0
    normA2 = float(np.sum(A * A))
    objectives = []
    with _single_blas_thread():
        for r in range(restarts):
            progress(r / restarts, f"NMF N={n}: restart {r + 1}/{restarts}")
            # The first run starts from NNDSVDa (deterministic, usually near the best
            # optimum); the others from seeded random W, to escape its basin if needed.
            W0 = nndsvda_synergies(A, n) if r == 0 else rng.random((D, n)) * scale + 1e-12
            W, C, conv, it, f = _anls(A, W0, tol, max_iter, cancel)
            _log_restart(n, r, restarts, f / normA2 if normA2 > 0 else float("nan"), it, conv)
            objectives.append(f)
            if best is None or f < best[4]:
                best = (W, C, conv, it, f)
            if agree > 0 and sum(o - best[4] <= AGREE_VAF * normA2 for o in objectives) >= agree:
                break
    runs = len(objectives)
    if runs < restarts:
        log.debug("NMF N=%d: %d of %d restarts run (%d agreed on the best VAF)", n, runs, restarts, agree)
    progress(1.0, f"NMF N={n}: done")
    W, C, conv, it, f = best
    W, C = _normalise(W, C)
    A_hat = W @ C
    return SynergySet(
        muscles=muscles,
        W=W,
        C=C,
        vaf=vaf(A, A_hat),
        vaf_per_muscle=vaf_per_row(A, A_hat),
        converged=bool(conv),
        iterations=int(it),
        objective=float(f),
        restarts=int(asked),
        seed=int(seed),
        rate_hz=float(rate_hz),
        restarts_run=int(runs),
    )
