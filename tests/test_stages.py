"""Adaptation stages (recovery of a known truth), metrics, progress, cancel, determinism."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from synergy_addon.adaptation.stages import (
    cma_es,
    identifiable,
    inverse_activation_filter,
    optimise_coefficients,
    optimise_parameters,
    raw_stage,
)
from synergy_addon.character.filters import activation_filter
from synergy_addon.character.simulate import Character, Simulator
from synergy_addon.errors import Cancelled, InputError, SynergyWarning
from synergy_addon.metrics import cross_correlation, normalised_cost, r_squared
from synergy_addon.progress import CancelToken
from synergy_addon.testing.generated import generated_throw


@pytest.fixture(scope="module")
def throw():
    return generated_throw()


def distorted(c, rate_hz):
    t = np.arange(c.shape[1]) / rate_hz
    return c * np.vstack([1 + 0.25 * np.sin(2 * np.pi * t / 1.3), 1 - 0.2 * np.cos(2 * np.pi * t / 0.9)])


def test_r_squared_and_cross_correlation_by_hand():
    target = np.array([[0.0, 1.0, 2.0, 3.0]])
    q = np.array([[0.0, 1.0, 2.0, 2.0]])
    # SSE = 1, SST = 5
    assert r_squared(q, target, ["x"]) == {"x": pytest.approx(0.8)}
    assert normalised_cost(q, target) == pytest.approx(0.2)
    assert np.isnan(r_squared(q, np.ones((1, 4)))["0"])
    t = np.arange(200) / 100.0
    a = np.exp(-0.5 * ((t - 1.0) / 0.1) ** 2)[None]
    b = np.exp(-0.5 * ((t - 1.05) / 0.1) ** 2)[None]
    xc = cross_correlation(a, b, 100.0, max_lag_s=0.2)
    assert xc.peak[0] == pytest.approx(1.0, abs=1e-3)
    assert xc.peak_lag_s[0] == pytest.approx(0.05)
    assert xc.zero_lag[0] < xc.peak[0]


def test_cma_es_on_a_quadratic_is_deterministic():
    centre = np.linspace(0.2, 0.8, 6)

    def cost(x):
        return np.sum((x - centre) ** 2, axis=1)

    a = cma_es(cost, np.full(6, 0.5), 0.2, max_evaluations=1500, seed=3)
    b = cma_es(cost, np.full(6, 0.5), 0.2, max_evaluations=1500, seed=3)
    assert a[1] < 1e-6 and a[3]
    assert np.array_equal(a[0], b[0])


def test_inverse_filter_round_trip(throw):
    c = throw.coefficients
    x = inverse_activation_filter(c, 0.01)
    assert np.all(x >= 0)
    assert np.abs(activation_filter(x, 0.01)[:, :-1] - c[:, :-1]).max() < 1e-3


def test_recovery_of_the_true_parameters(throw):
    """Stage 2 (joint) from the literature values refits the generated throw."""
    sim = Simulator(Character(throw.skeleton, throw.initial_muscles), throw.motion)
    raw = raw_stage(sim, throw.synergies, throw.coefficients, throw.rate_hz)
    assert raw.r2["wrist_flexion_r"] < 0.5  # literature parameters are far off
    seen = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        res = optimise_parameters(
            sim,
            throw.synergies,
            throw.coefficients,
            throw.rate_hz,
            mode="joint",
            seed=0,
            progress=lambda f, s: seen.append((f, s)),
        )
    assert res.improved and res.cost < res.cost_before
    assert min(res.r2_after.values()) >= 0.99, res.r2_after
    assert res.r2_before == pytest.approx(raw.r2)
    found, truth = identifiable(res.muscles), identifiable(throw.true_muscles)
    for name in truth:
        assert found[name]["peak_torque"] == pytest.approx(truth[name]["peak_torque"], rel=0.2)
        assert abs(found[name]["optimal_angle"] - truth[name]["optimal_angle"]) < 0.3
    # the paper's bounds hold
    for m, m0 in zip(res.muscles.muscles, throw.initial_muscles.muscles):
        assert m.max_isometric_force > 0 and np.sign(m.moment_arm) == np.sign(m0.moment_arm)
        assert 0.8 - 1e-9 <= m.rest_length / m.optimal_fiber_length <= 1.2 + 1e-9
        assert abs(m.rest_angle) <= np.pi
    fractions = [f for f, _ in seen]
    assert fractions[0] == 0.0 and fractions[-1] == 1.0 and all(0 <= f <= 1 for f in fractions)


def test_per_dof_mode_budget_warning_and_determinism(throw):
    sim = Simulator(Character(throw.skeleton, throw.initial_muscles), throw.motion, stop_s=0.8)
    kwargs = dict(mode="per_dof", seed=5, max_evaluations=40, polish_iterations=1)
    with pytest.warns(SynergyWarning, match="budget"):
        a = optimise_parameters(sim, throw.synergies, throw.coefficients, throw.rate_hz, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        b = optimise_parameters(sim, throw.synergies, throw.coefficients, throw.rate_hz, **kwargs)
    assert a.muscles == b.muscles and a.cost == b.cost
    assert a.cost <= a.cost_before


def test_cancel_stops_cleanly(throw):
    sim = Simulator(Character(throw.skeleton, throw.initial_muscles), throw.motion, stop_s=0.5)
    token = CancelToken()
    token.cancel()
    with pytest.raises(Cancelled):
        optimise_parameters(sim, throw.synergies, throw.coefficients, throw.rate_hz, cancel=token)
    with pytest.raises(Cancelled):
        optimise_coefficients(sim, throw.synergies, throw.coefficients, throw.rate_hz, cancel=token)


def test_horizon_fit_recovers_distorted_coefficients(throw):
    sim = Simulator(Character(throw.skeleton, throw.true_muscles), throw.motion)
    c_rec = distorted(throw.coefficients, throw.rate_hz)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        res = optimise_coefficients(
            sim, throw.synergies, c_rec, throw.rate_hz, method="horizon", max_iterations=8
        )
    assert res.improved and res.cost < res.cost_before
    assert min(res.r2_after.values()) >= 0.99, res.r2_after
    assert min(res.r2_after.values()) > min(res.r2_before.values())
    # the shape survives: correlation with the recorded coefficients
    assert np.all(res.correlation.zero_lag > 0.95)
    assert np.all(res.coefficients >= 0)
    # the result is what the filter makes of the unfiltered coefficients
    assert np.abs(activation_filter(res.raw, 1 / throw.rate_hz) - res.coefficients).max() < 1e-12


def test_greedy_is_never_reported_better_than_it_is(throw):
    sim = Simulator(Character(throw.skeleton, throw.true_muscles), throw.motion, stop_s=0.8)
    c_rec = distorted(throw.coefficients, throw.rate_hz)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SynergyWarning)
        res = optimise_coefficients(sim, throw.synergies, c_rec, throw.rate_hz, method="greedy")
    assert res.improved == (res.cost < res.cost_before)
    if not res.improved:
        assert np.array_equal(res.coefficients, c_rec)
        assert any("worse" in str(w.message) for w in caught)
    assert set(res.r2_after) == set(sim.muscle_dofs)


def test_bad_stage_inputs(throw):
    sim = Simulator(Character(throw.skeleton, throw.true_muscles), throw.motion, stop_s=0.3)
    with pytest.raises(InputError, match="W has shape"):
        optimise_parameters(sim, throw.synergies[:4], throw.coefficients, throw.rate_hz)
    with pytest.raises(InputError, match="non-negative"):
        optimise_coefficients(sim, throw.synergies, -throw.coefficients, throw.rate_hz)
    with pytest.raises(InputError, match="mode"):
        optimise_parameters(sim, throw.synergies, throw.coefficients, throw.rate_hz, mode="both")


def test_five_synergy_model_runs_through_both_stages(throw):
    """Any N: a 5-synergy split of the same activations gives the same motion and fits."""
    sim = Simulator(Character(throw.skeleton, throw.true_muscles), throw.motion, stop_s=0.8)
    # synergy 1 split in three equal parts, synergy 2 in two
    c5 = np.vstack([throw.coefficients[0]] * 3 + [throw.coefficients[1]] * 2)
    w5 = np.hstack(
        [np.repeat(throw.synergies[:, :1], 3, axis=1) / 3, np.repeat(throw.synergies[:, 1:], 2, axis=1) / 2]
    )
    assert np.allclose(w5 @ c5, throw.synergies @ throw.coefficients)
    raw = raw_stage(sim, w5, c5, throw.rate_hz)
    assert min(raw.r2.values()) > 0.99
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        res = optimise_coefficients(
            sim, w5, distorted(c5[[0, 3]], throw.rate_hz)[[0, 0, 0, 1, 1]], throw.rate_hz, max_iterations=4
        )
    assert res.coefficients.shape == c5.shape
    assert res.cost <= res.cost_before


def test_search_space_is_peak_torque_moment_arm_and_rest_lengths():
    """The unit box maps onto |r| F_o, r, l_mr and qr within the documented bounds, and back."""
    from synergy_addon.adaptation.stages import _ParameterSpace
    from synergy_addon.character.muscles import paper_arm_muscles

    ms = paper_arm_muscles()
    space = _ParameterSpace(ms, ms.dofs, max_torque_ratio=4.0)
    u = space.encode(ms)
    back = space.decode(u)
    for a, b in zip(ms.muscles, back.muscles):
        assert a.max_isometric_force == pytest.approx(b.max_isometric_force, rel=1e-12)
        assert a.moment_arm == pytest.approx(b.moment_arm, rel=1e-12)
        assert a.rest_length == pytest.approx(b.rest_length, rel=1e-12)
        assert a.rest_angle == pytest.approx(b.rest_angle, abs=1e-12)
    nm = len(ms.muscles)
    top = u.copy()
    top[:nm] = 1.0  # strongest: 4 times the literature peak torque whatever the moment arm
    top[2 * nm : 3 * nm] = 0.0  # smallest moment arm: a quarter of the literature one
    strong = space.decode(top)
    t0 = np.abs(ms.array("moment_arm")) * ms.array("max_isometric_force")
    t1 = np.abs(strong.array("moment_arm")) * strong.array("max_isometric_force")
    np.testing.assert_allclose(t1 / t0, 4.0, rtol=1e-12)
    np.testing.assert_allclose(strong.array("moment_arm") / ms.array("moment_arm"), 0.25, rtol=1e-12)
    # changing the moment arm alone keeps the peak torque: the two are separate search variables
    moved = u.copy()
    moved[2 * nm : 3 * nm] = 0.9
    t2 = np.abs(space.decode(moved).array("moment_arm")) * space.decode(moved).array("max_isometric_force")
    np.testing.assert_allclose(t2, t0, rtol=1e-12)


def test_design_start_takes_the_best_point_per_dof_block():
    from synergy_addon.adaptation.stages import _design_start, _ParameterSpace
    from synergy_addon.character.muscles import paper_arm_muscles

    ms = paper_arm_muscles()
    space = _ParameterSpace(ms, ms.dofs)
    blocks = space.blocks()
    goal = np.linspace(0.1, 0.9, space.n)

    def cost(u):  # one quadratic term per DoF block, minimum at goal
        return np.stack([np.sum((u[:, b] - goal[b]) ** 2, axis=1) for b in blocks], axis=1)

    u0 = np.full(space.n, 0.5)
    start = _design_start(space, u0, cost(u0[None])[0], cost, 64)
    f_start, f0 = cost(start[None])[0], cost(u0[None])[0]
    assert np.all(f_start <= f0 + 1e-15)  # no block got worse
    assert f_start.sum() < 0.8 * f0.sum()
    # deterministic and seed-free: the same call gives the same start
    np.testing.assert_array_equal(start, _design_start(space, u0, f0, cost, 64))


def test_coarse_to_fine_pass_balances_the_worst_dof(throw):
    """The fine, re-weighted pass and the single coarse pass (refine_iterations=0) both fit;
    on this well-posed case (as many synergies as needed) they agree within 1e-4."""
    sim = Simulator(Character(throw.skeleton, throw.true_muscles), throw.motion)
    c_rec = distorted(throw.coefficients, throw.rate_hz)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        kw = dict(method="horizon", max_iterations=3)
        single = optimise_coefficients(sim, throw.synergies, c_rec, throw.rate_hz, refine_iterations=0, **kw)
        fine = optimise_coefficients(sim, throw.synergies, c_rec, throw.rate_hz, refine_iterations=3, **kw)
    # the fine pass ran (more simulations) and its worst DoF is as good
    assert fine.n_evaluations > single.n_evaluations
    assert min(single.r2_after.values()) >= 0.999, single.r2_after
    assert min(fine.r2_after.values()) >= min(single.r2_after.values()) - 1e-4, fine.r2_after
    assert np.all(fine.correlation.zero_lag > 0.95)
    assert np.all(fine.coefficients >= 0)
