"""The Appendix C activation filter: coefficients, exact step response, normalisation."""

from __future__ import annotations

import numpy as np
import pytest

from synergy_addon.character.filters import (
    activation_filter,
    continuous_step_response,
    filter_coefficients,
    filter_matrix,
)
from synergy_addon.errors import InputError


def test_coefficients_match_the_paper_where_it_is_right():
    te, ta, tn = 0.01, 0.05, 0.001
    p1, p2 = np.exp(-te / ta), np.exp(-te / tn)
    b, a = filter_coefficients(te, ta, tn)
    # the paper's b1, a1, a0 (eq. 16), hand-evaluated
    assert b[1] == pytest.approx((tn * (1 - p2) - ta * (1 - p1)) / (tn - ta))
    assert a == pytest.approx([1.0, -(p2 + p1), p2 * p1])
    assert b[1] == pytest.approx(0.164561, abs=1e-6)
    assert a[1] == pytest.approx(-0.818776, abs=1e-6)
    # exact b0 and a static gain of one without the eq. 18 division
    assert b[2] == pytest.approx(p1 * p2 - (ta * p2 - tn * p1) / (ta - tn))
    assert b[1] + b[2] == pytest.approx((1 - p1) * (1 - p2))
    assert b.sum() / a.sum() == pytest.approx(1.0, abs=1e-14)


def test_paper_b0_is_not_dimensionless():
    # the same filter in milliseconds instead of seconds: the exact b0 is
    # unchanged, the printed one changes (a time in its denominator)
    exact_s = filter_coefficients(0.01, 0.05, 0.001)[0][2]
    exact_ms = filter_coefficients(10.0, 50.0, 1.0)[0][2]
    assert exact_ms == pytest.approx(exact_s, rel=1e-12)

    def printed(te, ta, tn):
        p1, p2 = np.exp(-te / ta), np.exp(-te / tn)
        return p2 * p1 - (p2 - p1) / (ta - tn)

    assert abs(printed(10.0, 50.0, 1.0) - printed(0.01, 0.05, 0.001)) > 0.1
    # eq. 18 normalises the printed filter to unit gain all the same
    b, a = filter_coefficients(0.01, paper_b0=True)
    assert b.sum() / a.sum() == pytest.approx(1.0)


def test_step_response_equals_the_continuous_one():
    for te in (0.01, 0.001, 0.004):
        n = int(0.4 / te)
        t = np.arange(n) * te
        y = activation_filter(np.ones(n), te, initial="zero")
        assert np.abs(y - continuous_step_response(t)).max() < 1e-12
    # negative control: the printed b0 does not (about 0.16 off right after the step)
    t = np.arange(40) * 0.01
    y = activation_filter(np.ones(40), 0.01, initial="zero", paper_b0=True)
    assert np.abs(y - continuous_step_response(t)).max() > 0.1
    # 50 ms time constant: 63 % after about 51 ms
    assert continuous_step_response(np.array([0.051]))[0] == pytest.approx(0.63, abs=0.01)


def test_steady_start_shapes_and_matrix():
    rng = np.random.default_rng(0)
    x = 0.3 + rng.random((2, 3, 50))
    y = activation_filter(x, 0.01)
    assert y.shape == x.shape
    const = activation_filter(np.full(30, 0.7), 0.01)
    assert const == pytest.approx(np.full(30, 0.7), abs=1e-12)
    f = filter_matrix(50, 0.01)
    assert np.allclose(np.triu(f, 1), 0)
    assert x[1, 2] @ f.T == pytest.approx(y[1, 2], abs=1e-12)


def test_bad_parameters():
    with pytest.raises(InputError):
        filter_coefficients(0.01, 0.05, 0.05)
    with pytest.raises(InputError):
        filter_coefficients(-0.01)
    with pytest.raises(InputError, match="initial"):
        activation_filter(np.ones(5), 0.01, initial="warm")
