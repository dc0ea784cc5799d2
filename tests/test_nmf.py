"""NMF (paper, eq. 2): BPP NNLS, ANLS with restarts, VAF, matching, cross-correlation, recovery."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import nnls

from synergy_addon.errors import InputError
from synergy_addon.metrics import cross_correlation
from synergy_addon.synergies.emg import ProcessingSettings, process_emg
from synergy_addon.synergies.nmf import (
    extract_synergies,
    fit_coefficients,
    match_synergies,
    nnls_bpp,
    suggest_n,
    vaf,
    vaf_curve,
    vaf_per_row,
)
from synergy_addon.testing.synthetic import bump_coefficients, raw_emg_from_envelopes

W_TRUE = np.array([[0.9, 0.1], [0.7, 0.2], [0.1, 0.8], [0.2, 0.9], [0.5, 0.5], [0.05, 0.6]])


def test_bpp_equals_scipy_nnls_on_random_problems():
    rng = np.random.default_rng(7)
    for _ in range(40):
        k = int(rng.integers(1, 14))
        m, r = int(rng.integers(k + 1, 50)), int(rng.integers(1, 40))
        B = rng.standard_normal((m, k))
        Y = rng.standard_normal((m, r))
        X = nnls_bpp(B.T @ B, B.T @ Y)
        ref = np.column_stack([nnls(B, Y[:, j])[0] for j in range(r)])
        np.testing.assert_allclose(X, ref, atol=1e-9)


def test_bpp_many_unknowns_uses_grouped_path_and_is_exact():
    # k > 16 takes the grouped solver instead of the batched one.
    rng = np.random.default_rng(8)
    B = rng.standard_normal((60, 20))
    Y = rng.standard_normal((60, 15))
    X = nnls_bpp(B.T @ B, B.T @ Y)
    ref = np.column_stack([nnls(B, Y[:, j])[0] for j in range(15)])
    np.testing.assert_allclose(X, ref, atol=1e-9)


def test_bpp_warm_start_and_rank_deficient_kkt():
    rng = np.random.default_rng(9)
    B = rng.random((4, 8))  # fewer rows than unknowns: solution not unique, KKT must hold
    Y = rng.random((4, 30))
    AtA, AtB = B.T @ B, B.T @ Y
    X = nnls_bpp(AtA, AtB)
    grad = AtA @ X - AtB
    assert X.min() >= 0
    assert grad.min() > -1e-9
    assert np.abs(X * grad).max() < 1e-9
    # objective equals scipy's (the minimiser may differ, the minimum not)
    ref = np.column_stack([nnls(B, Y[:, j])[0] for j in range(30)])
    np.testing.assert_allclose(
        np.sum((B @ X - Y) ** 2, 0), np.sum((B @ ref - Y) ** 2, 0), rtol=1e-8, atol=1e-12
    )
    X2 = nnls_bpp(AtA, AtB, passive=X > 0)
    np.testing.assert_allclose(
        np.sum((B @ X2 - Y) ** 2, 0), np.sum((B @ X - Y) ** 2, 0), rtol=1e-10, atol=1e-14
    )


def test_vaf_by_hand():
    A = np.array([[1.0, 2.0], [3.0, 4.0]])
    A_hat = np.array([[1.0, 2.0], [3.0, 3.0]])
    assert vaf(A, A_hat) == pytest.approx(1 - 1 / 30)
    np.testing.assert_allclose(vaf_per_row(A, A_hat), [1.0, 1 - 1 / 25])


def test_exact_factorisation_recovered_and_normalised():
    rng = np.random.default_rng(1)
    C = rng.random((2, 400))
    # Zeros in both W and C (a muscle outside a synergy, stretches where one synergy
    # alone is active) make the factorisation unique; dense W and C are not.
    C[0, :50] = 0.0
    C[1, 50:100] = 0.0
    W = W_TRUE.copy()
    W[0, 1] = W[3, 0] = 0.0
    A = W @ C
    s = extract_synergies(A, 2, muscles=list("abcdef"), restarts=3, seed=2, tol=1e-12, max_iter=3000)
    assert s.vaf > 0.9999
    assert s.converged
    np.testing.assert_allclose(np.linalg.norm(s.W, axis=0), 1.0)
    np.testing.assert_allclose(s.W @ s.C, A, atol=1e-3 * A.max())
    perm, cos = match_synergies(W, s.W)
    assert cos.min() > 0.9999
    assert sorted(perm) == [0, 1]
    assert s.muscles == list("abcdef")
    assert s.vaf_per_muscle.shape == (6,)


def test_restarts_are_seeded_and_best_is_kept():
    rng = np.random.default_rng(3)
    A = rng.random((8, 300))
    a = extract_synergies(A, 3, restarts=4, seed=11)
    b = extract_synergies(A, 3, restarts=4, seed=11)
    np.testing.assert_array_equal(a.W, b.W)
    # the first restart of a seed is the single run of that seed, so more restarts never do worse
    many = extract_synergies(A, 3, restarts=8, seed=0)
    assert many.objective <= extract_synergies(A, 3, restarts=1, seed=0).objective + 1e-12


def test_not_converged_is_reported():
    A = np.random.default_rng(4).random((6, 200))
    s = extract_synergies(A, 3, restarts=1, max_iter=1)
    assert not s.converged and s.iterations == 1


def test_vaf_curve_and_suggest_n():
    rng = np.random.default_rng(5)
    A = W_TRUE @ rng.random((2, 300)) + 0.01 * rng.random((6, 300))
    curve = vaf_curve(A, restarts=2)
    vafs = [s.vaf for s in curve]
    assert [s.n for s in curve] == [1, 2, 3, 4, 5, 6]
    assert all(b >= a - 1e-6 for a, b in zip(vafs, vafs[1:]))
    assert vafs[1] > 0.999 and vafs[0] < 0.97
    # N = D is exact: W a permutation of the identity, VAF 1
    full = curve[-1]
    assert full.vaf == pytest.approx(1.0) and full.converged
    np.testing.assert_array_equal(np.sort(full.W, axis=0)[-1], 1.0)
    np.testing.assert_allclose(full.W @ full.C, A)
    assert suggest_n(vafs, 0.99) == 2
    assert suggest_n([0.5, 0.7, 0.8], 0.9) == 3
    assert suggest_n([0.95, 0.99], 0.9) == 1
    with pytest.raises(InputError):
        suggest_n([], 0.9)


def test_fit_coefficients_with_w_fixed():
    rng = np.random.default_rng(6)
    C = rng.random((2, 100))
    C[0, :10] = 0.0
    np.testing.assert_allclose(fit_coefficients(W_TRUE @ C, W_TRUE), C, atol=1e-10)
    with pytest.raises(InputError, match="muscles"):
        fit_coefficients(np.ones((5, 10)), W_TRUE)


def test_match_synergies_permutation_and_rectangular():
    W = np.column_stack([W_TRUE[:, 1], np.ones(6), W_TRUE[:, 0] * 3])
    perm, cos = match_synergies(W_TRUE, W)
    assert list(perm) == [2, 0]
    np.testing.assert_allclose(cos, 1.0)
    with pytest.raises(InputError, match="reference has 3"):
        match_synergies(W, W_TRUE)


def test_cross_correlation_identical_shifted_and_by_hand():
    # The one cross-correlation (metrics): Pearson's r over the overlap at each lag.
    t = np.arange(500) / 100.0
    x = np.exp(-0.5 * ((t - 2.0) / 0.2) ** 2)
    xc = cross_correlation(x, x, 100.0, max_lag_s=0.5)
    assert xc.lags_s.size == 101 and xc.zero_lag[0] == pytest.approx(1.0)
    assert xc.peak[0] == pytest.approx(1.0) and xc.peak_lag_s[0] == 0.0
    y = np.roll(x, 7)
    xc = cross_correlation(x, y, 100.0, max_lag_s=0.5)
    assert xc.peak_lag_s[0] == pytest.approx(0.07)
    # a shifted shape scores 1 at its lag (overlap normalisation, not the full-length one)
    assert xc.peak[0] == pytest.approx(1.0, abs=1e-12)
    # by hand at lag 7 and -3, and Pearson's r at lag 0
    z = np.random.default_rng(0).random(500)
    xc = cross_correlation(x, z, 100.0, max_lag_s=0.1)
    lags = np.round(xc.lags_s * 100).astype(int)
    for k in (7, -3, 0):
        a, b = (x[: 500 - k], z[k:]) if k >= 0 else (x[-k:], z[: 500 + k])
        assert xc.values[0][lags == k][0] == pytest.approx(np.corrcoef(a, b)[0, 1], abs=1e-12)
    # negative control: an unrelated curve is far from 1 at every lag
    assert np.nanmax(np.abs(xc.values)) < 0.2
    with pytest.raises(InputError, match="differs from target shape"):
        cross_correlation(x, x[:-1], 100.0)


def test_bad_inputs_raise_input_error_with_sentences():
    A = np.random.default_rng(0).random((4, 50))
    with pytest.raises(InputError, match="only 4 muscles"):
        extract_synergies(A, 5)
    with pytest.raises(InputError, match="negative"):
        extract_synergies(A - 0.5, 2)
    B = A.copy()
    B[1, 3] = np.nan
    with pytest.raises(InputError, match="NaN"):
        extract_synergies(B, 2)
    with pytest.raises(InputError, match="all zeros"):
        extract_synergies(np.zeros((3, 10)), 1)
    with pytest.raises(InputError, match="positive integer"):
        extract_synergies(A, 0)
    with pytest.raises(InputError, match="muscle names"):
        extract_synergies(A, 2, muscles=["a"])


def test_recovery_from_synthetic_raw_emg():
    # W and C chosen, turned into raw-looking EMG, processed, extracted again.
    rate_env = 100.0
    C = bump_coefficients(1200, rate_env, [[1.0, 4.0, 7.0, 10.0], [2.2, 5.3, 8.1, 11.0]], 0.25)
    A_true = W_TRUE @ C
    rec = raw_emg_from_envelopes(A_true, rate_env, 1000.0, seed=12)
    env = process_emg(rec, ProcessingSettings(normalise="none"))
    assert env.data.shape == (6, 1200)
    s = extract_synergies(env.data, 2, restarts=5, seed=0)
    perm, cos = match_synergies(W_TRUE, s.W)
    print("recovery cosines", cos, "VAF", s.vaf)
    assert cos.min() >= 0.98
    assert s.vaf >= 0.95
    # negative controls: the same bounds refuse one synergy too few and the truth's muscles shuffled
    assert extract_synergies(env.data, 1, restarts=1).vaf < 0.95
    assert match_synergies(W_TRUE[[2, 0, 4, 1, 5, 3]], s.W)[1].min() < 0.98
    # the coefficients come back too (up to the sqrt(2/pi) * amplitude scale)
    for i in range(2):
        assert np.corrcoef(C[i], s.C[perm[i]])[0, 1] > 0.95


def test_progress_and_cancel():
    from synergy_addon.errors import Cancelled
    from synergy_addon.progress import CancelToken

    A = np.random.default_rng(0).random((5, 100))
    seen = []
    vaf_curve(A, 3, restarts=2, progress=lambda f, s: seen.append(f))
    assert seen[-1] == pytest.approx(1.0) and min(seen) >= 0.0
    assert all(b >= a - 1e-12 for a, b in zip(seen, seen[1:]))
    token = CancelToken()
    token.cancel()
    with pytest.raises(Cancelled):
        extract_synergies(A, 2, cancel=token)
    rec = raw_emg_from_envelopes(np.ones((2, 200)), 100.0, 1000.0, seed=0)
    with pytest.raises(Cancelled):
        process_emg(rec, cancel=token)


def test_small_nnls_by_enumeration_handles_zero_and_singular_systems():
    # k <= 3 takes the enumeration path: check it against scipy on awkward cases.
    rng = np.random.default_rng(12)
    for k in (1, 2, 3):
        B = rng.standard_normal((10, k))
        B[:, -1] = B[:, 0]  # duplicate columns (k >= 2): B^T B singular, the minimum still unique
        Y = rng.standard_normal((10, 25))
        Y[:, 0] = -B[:, 0]  # a column whose optimum is X = 0
        X = nnls_bpp(B.T @ B, B.T @ Y)
        ref = np.column_stack([nnls(B, Y[:, j])[0] for j in range(25)])
        np.testing.assert_allclose(np.sum((B @ X - Y) ** 2, 0), np.sum((B @ ref - Y) ** 2, 0), rtol=1e-9)
        assert X.min() >= 0 and not X[:, 0].any()


def test_restarts_stop_once_they_agree():
    rng = np.random.default_rng(13)
    A = W_TRUE @ rng.random((2, 400)) + 0.05 * rng.random((6, 400))
    every = extract_synergies(A, 2, restarts=10, agree=0)
    early = extract_synergies(A, 2, restarts=10, agree=3)
    assert every.restarts_run == 10 and early.restarts_run == 3  # one clear optimum: the first three agree
    assert early.restarts == 10
    assert early.vaf >= every.vaf - 1e-4  # AGREE_VAF
    # the kept run is never worse than the deterministic first run alone
    assert early.objective <= extract_synergies(A, 2, restarts=1).objective + 1e-12


def test_vaf_curve_tail_past_the_threshold_uses_one_restart():
    rng = np.random.default_rng(14)
    A = W_TRUE @ rng.random((2, 300)) + 0.01 * rng.random((6, 300))
    curve = vaf_curve(A, restarts=4, threshold=0.9, margin=1)
    # full restarts up to the first N reaching 0.9 plus the margin, one restart after
    first = next(s.n for s in curve if s.vaf >= 0.9)
    assert [s.restarts for s in curve[: first + 1]] == [4] * (first + 1)
    assert all(s.restarts == 1 for s in curve[first + 1 : -1])
    assert curve[-1].restarts_run == 0  # N = D is exact without iterating


def test_pivoting_fallback_of_the_small_systems_is_exact():
    # Columns whose KKT point round-off hides from the enumeration go to pivoting: check it alone.
    from synergy_addon.synergies.nmf import _bpp

    rng = np.random.default_rng(15)
    for k in (1, 2, 3):
        B = rng.standard_normal((12, k))
        Y = rng.standard_normal((12, 30))
        X = _bpp(B.T @ B, B.T @ Y, None, None, 1e-12)
        ref = np.column_stack([nnls(B, Y[:, j])[0] for j in range(30)])
        np.testing.assert_allclose(X, ref, atol=1e-9)
