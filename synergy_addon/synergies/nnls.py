"""Non-negative least squares for many right-hand sides: ``min ||B X - Y||``
with ``X >= 0``, given ``AtA = B^T B`` and ``AtB = B^T Y``.

The block principal pivoting method (Kim and Park 2011), written with numpy:
columns that share a passive set are solved together, and with at most 3
unknowns the passive sets are enumerated instead. It is the exact step of
the ANLS factorisation in :mod:`synergy_addon.synergies.anls`.
"""

from __future__ import annotations

import contextlib

import numpy as np

from ..errors import SolverError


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
