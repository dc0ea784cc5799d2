"""Muscle synergies by non-negative matrix factorisation (paper, eq. 1-2).

The processed envelopes A (D muscles x T samples) are factorised as
A ~ W C with W (D x N) and C (N x T) non-negative, minimising the Frobenius
norm ||A - W C||_F (eq. 2). The solver is alternating non-negative least
squares (ANLS, Kim and Park 2008, the paper's ref. [36]): C is solved exactly
with W fixed, then W with C fixed, each by the block principal pivoting
method for many right-hand sides (Kim and Park 2011), written with numpy
(with at most 3 synergies, by enumerating the passive sets instead). The
iterates are extrapolated between the exact steps (Ang and Gillis 2019), and
seeded restarts stop once several have reached the same optimum.

VAF (variance accounted for) is the uncentred form used in the synergy
literature: ``1 - ||A - W C||^2 / ||A||^2`` (no mean is removed).

See docs/synergies.md for the stopping rules and the defaults.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, SolverError
from ..progress import CancelToken, ProgressCallback, no_progress, subrange

DEFAULT_RESTARTS = 10
DEFAULT_TOL = 1e-6
DEFAULT_MAX_ITER = 500
# Restarts stop once this many runs have ended at the best VAF (within AGREE_VAF):
# further random starts then almost never find a better optimum.
DEFAULT_AGREE = 3
AGREE_VAF = 1e-4


# --------------------------------------------------------------------------- NNLS


def _single_blas_thread():
    """Limit BLAS/LAPACK to one thread while factorising (if threadpoolctl is present).

    The matrices here are tiny (N x N with N <= D muscles); BLAS threads only
    add synchronisation, which costs ten times the work on a busy machine.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


_BATCH_K = 16  # up to this many unknowns, solve all columns in one batched call
_BATCH_COLS = 20000  # columns per batch: bounds memory at about 40 MB for k = 16


def _solve_grouped(AtA: np.ndarray, AtB: np.ndarray, passive: np.ndarray) -> np.ndarray:
    """Least squares on each column's passive set, one factorisation per distinct set."""
    k, r = AtB.shape
    X = np.zeros((k, r))
    uniq, first, inverse = np.unique(passive.T, axis=0, return_index=True, return_inverse=True)
    inverse = np.asarray(inverse).ravel()
    for g in range(len(uniq)):
        p = passive[:, first[g]]
        if not p.any():
            continue
        cols = np.flatnonzero(inverse == g)
        idx = np.flatnonzero(p)
        sub = AtA[np.ix_(idx, idx)]
        rhs = AtB[np.ix_(idx, cols)]
        try:
            sol = np.linalg.solve(sub, rhs)
        except np.linalg.LinAlgError:
            sol = np.linalg.lstsq(sub, rhs, rcond=None)[0]
        X[np.ix_(idx, cols)] = sol
    return X


def _inverse(M: np.ndarray) -> np.ndarray:
    """Inverse of a small symmetric positive semi-definite matrix; pseudo-inverse when singular."""
    if M.shape == (1, 1):
        return np.array([[1.0 / M[0, 0]]]) if M[0, 0] > 0 else np.zeros((1, 1))
    if M.shape == (2, 2):
        a, b, d = float(M[0, 0]), float(M[0, 1]), float(M[1, 1])
        det = a * d - b * b
        # Closed form unless nearly singular (then the eigen-decomposition below).
        if det > 1e-10 * a * d:
            return np.array([[d, -b], [-b, a]]) / det
    evals, evecs = np.linalg.eigh(M)
    top = float(evals[-1]) if evals.size else 0.0
    keep = evals > 1e-12 * max(top, 1e-300)
    return (evecs[:, keep] / evals[keep]) @ evecs[:, keep].T


def _solve_passive(AtA: np.ndarray, AtB: np.ndarray, passive: np.ndarray) -> np.ndarray:
    """Unconstrained least squares restricted to each column's passive set.

    Columns sharing a passive set share one factorisation (Kim and Park's
    grouping). When there are many distinct passive sets and at most 16
    unknowns, every column instead gets its own masked k x k system, solved
    in one batched LAPACK call.
    """
    k, r = AtB.shape
    if r == 0:
        return np.zeros((k, r))
    if k > _BATCH_K:
        return _solve_grouped(AtA, AtB, passive)
    X = np.empty((k, r))
    eye = np.eye(k, dtype=bool)
    for c0 in range(0, r, _BATCH_COLS):
        P = passive[:, c0 : c0 + _BATCH_COLS].T  # (m, k)
        both = P[:, :, None] & P[:, None, :]
        # Active variables get an identity row with a zero right-hand side, so they solve to 0.
        M = np.where(both, AtA, 0.0) + (eye & ~P[:, :, None])
        rhs = np.where(P, AtB[:, c0 : c0 + _BATCH_COLS].T, 0.0)[:, :, None]
        try:
            X[:, c0 : c0 + _BATCH_COLS] = np.linalg.solve(M, rhs)[:, :, 0].T
        except np.linalg.LinAlgError:
            X[:, c0 : c0 + _BATCH_COLS] = _solve_grouped(
                AtA, AtB[:, c0 : c0 + _BATCH_COLS], passive[:, c0 : c0 + _BATCH_COLS]
            )
    return X


_ENUM_K = 3  # up to this many unknowns, NNLS enumerates the passive sets instead of pivoting


def _subsets(k: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every non-empty subset of range(k) with its complement, largest first."""
    keys = sorted(range(1, 1 << k), key=lambda key: -bin(key).count("1"))
    out = []
    for key in keys:
        bits = (key >> np.arange(k)) & 1
        out.append((np.flatnonzero(bits), np.flatnonzero(bits == 0)))
    return out


_SUBSETS = {k: _subsets(k) for k in range(1, _ENUM_K + 1)}


def _nnls_enumerate(AtA: np.ndarray, AtB: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact NNLS for a few unknowns by trying every passive set (2^k - 1 of them).

    With AtA positive definite exactly one passive set satisfies the KKT
    conditions (x_P >= 0, gradient on the rest >= 0). Each set costs one
    k' x k' inverse and one product over all columns, with no per-column
    Python work, which for k <= 3 is several times cheaper than pivoting.
    Returns X and a mask of the columns solved (all of them unless round-off
    hides the KKT point; the caller then falls back to pivoting).
    """
    k, r = AtB.shape
    X = np.zeros((k, r))
    # X = 0 is optimal where no gradient component (-AtB) is negative.
    todo = ~np.all(AtB <= eps, axis=0)
    for idx, rest in _SUBSETS[k]:
        if not todo.any():
            break
        Xs = _inverse(AtA[idx][:, idx]) @ AtB[idx]
        ok = todo & np.all(Xs >= -eps, axis=0)
        if rest.size:
            ok &= np.all(AtA[rest][:, idx] @ Xs - AtB[rest] >= -eps, axis=0)
        if ok.all():
            X[idx] = Xs
        elif ok.any():
            X[idx] += Xs * ok  # unsolved columns of X are still zero
        todo &= ~ok
    return X, ~todo


def nnls_bpp(
    AtA: np.ndarray, AtB: np.ndarray, passive: np.ndarray | None = None, max_iter: int | None = None
) -> np.ndarray:
    """Solve min ||B X - Y||_F with X >= 0 for many right-hand sides at once.

    Block principal pivoting (Kim and Park 2011, Algorithm 2). Takes the
    normal-equation matrices ``AtA = B^T B`` (k x k) and ``AtB = B^T Y``
    (k x r) and returns X (k x r). ``passive`` (k x r, bool) is an optional
    warm start (the previous solution's support). Exact up to round-off: the
    result satisfies the KKT conditions X >= 0, grad >= 0, X * grad = 0.
    """
    AtA = np.asarray(AtA, dtype=float)
    AtB = np.asarray(AtB, dtype=float)
    if AtB.ndim == 1:
        return nnls_bpp(AtA, AtB[:, None], None if passive is None else passive.reshape(-1, 1))[:, 0]
    k, r = AtB.shape
    # Tolerances scaled to the problem so round-off is not taken for infeasibility.
    eps = 1e-12 * max(1.0, float(np.abs(AtB).max(initial=0.0)), float(np.abs(AtA).max(initial=0.0)))
    if k <= _ENUM_K:
        X, solved = _nnls_enumerate(AtA, AtB, eps)
        if solved.all():
            np.maximum(X, 0.0, out=X)
            return X
        # Round-off hid the KKT point of some columns: pivoting finishes those.
        cols = np.flatnonzero(~solved)
        sub = None if passive is None else np.asarray(passive, dtype=bool)[:, cols]
        X[:, cols] = _bpp(AtA, AtB[:, cols], sub, max_iter, eps)
        np.maximum(X, 0.0, out=X)
        return X
    return _bpp(AtA, AtB, passive, max_iter, eps)


def _bpp(AtA, AtB, passive, max_iter, eps) -> np.ndarray:
    """Block principal pivoting proper (see :func:`nnls_bpp`)."""
    k, r = AtB.shape
    if max_iter is None:
        max_iter = 5 * k + 50
    F = np.zeros((k, r), dtype=bool) if passive is None else np.array(passive, dtype=bool)
    X = _solve_passive(AtA, AtB, F)
    Y = AtA @ X - AtB
    X *= F
    Y *= ~F
    # passive variables must be >= 0, active ones need a gradient >= 0
    infeasible = np.where(F, X, Y) < -eps
    if not infeasible.any():  # the usual case with a warm start inside ANLS
        np.maximum(X, 0.0, out=X)
        return X
    n_inf = infeasible.sum(axis=0)
    alpha = np.full(r, 3)
    beta = np.full(r, k + 1)
    todo = np.flatnonzero(n_inf > 0)
    it = 0
    while todo.size:
        it += 1
        if it > max_iter:
            raise SolverError(f"block principal pivoting did not converge in {max_iter} iterations")
        ninf = n_inf[todo]
        better = ninf < beta[todo]
        beta[todo[better]] = ninf[better]
        alpha[todo[better]] = 3
        worse = ~better
        full = better | (worse & (alpha[todo] >= 1))
        alpha[todo[worse & (alpha[todo] >= 1)]] -= 1
        cols_full = todo[full]
        cols_single = todo[~full]
        if cols_full.size:
            F[:, cols_full] ^= infeasible[:, cols_full]
        if cols_single.size:
            # Backup rule: exchange only the largest infeasible index (finite termination).
            last = k - 1 - np.argmax(infeasible[::-1, cols_single], axis=0)
            F[last, cols_single] ^= True
        Xs = _solve_passive(AtA, AtB[:, todo], F[:, todo])
        Ys = AtA @ Xs - AtB[:, todo]
        Ft = F[:, todo]
        Xs *= Ft
        Ys *= ~Ft
        X[:, todo] = Xs
        Y[:, todo] = Ys
        inf_t = np.where(Ft, Xs, Ys) < -eps
        infeasible[:, todo] = inf_t
        n_inf[todo] = inf_t.sum(axis=0)
        todo = todo[n_inf[todo] > 0]
    np.maximum(X, 0.0, out=X)
    return X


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
            objectives.append(f)
            if best is None or f < best[4]:
                best = (W, C, conv, it, f)
            if agree > 0 and sum(o - best[4] <= AGREE_VAF * normA2 for o in objectives) >= agree:
                break
    runs = len(objectives)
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


def vaf_curve(
    A,
    n_max: int | None = None,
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
    threshold: float | None = None,
    margin: int = 2,
) -> list[SynergySet]:
    """Synergy sets for N = 1..n_max (default: the number of muscles D).

    ``[s.vaf for s in result]`` is the VAF curve; pass it to :func:`suggest_n`.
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
        out.append(
            extract_synergies(
                A,
                n,
                muscles=muscles,
                restarts=1 if tail else restarts,
                agree=agree,
                seed=seed,
                tol=tol,
                max_iter=max_iter,
                rate_hz=rate_hz,
                progress=sub,
                cancel=cancel,
            )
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
