"""Adaptation stages against independent references, each threshold with a crippled control.

References: the generated throw (simulated from a known truth with passive
joints the literature character lacks) and a known least-squares problem.
Every threshold is also run on a crippled optimiser (a budget of 10
simulations, or the literature parameters kept) and must fail there.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from synergy_addon.adaptation import (
    ParameterSpace,
    Status,
    Trial,
    identifiable,
    inverse_activation_filter,
    optimise_coefficients,
    optimise_parameters,
)
from synergy_addon.adaptation.solver import least_squares
from synergy_addon.character.filters import activation_filter
from synergy_addon.character.muscles import paper_arm_muscles
from synergy_addon.character.simulate import Character, Simulator
from synergy_addon.errors import Cancelled, InputError, SynergyWarning
from synergy_addon.metrics import cross_correlation, normalised_cost, r_squared
from synergy_addon.progress import CancelToken
from synergy_addon.testing.generated import generated_throw

STOP_S = 0.9  # the generated throw's first 0.9 s: fewer steps to simulate


@pytest.fixture(scope="module")
def throw():
    g = generated_throw()
    # the truth has passive joints the literature character lacks
    truth = g.true_muscles.with_passive([0.4, 0.15, 0.02], [2.0, 0.5, 0.0], [0.6, 1.0, 0.0])
    sim = Simulator(Character(g.skeleton, truth), g.motion, stop_s=STOP_S)
    n = len(sim.control_time_s(g.rate_hz))
    c = g.coefficients[:, :n]
    q = sim.run(synergies=g.synergies, coefficients=c, rate_hz=g.rate_hz).q
    values = g.motion.values.copy()
    t = g.motion.time_s
    for k, d in enumerate(sim.dof_names):
        if d in sim.muscle_dofs:
            values[g.motion.names.index(d), : t.size] = np.interp(t, sim.time_s, q[k])
    g.motion = type(g.motion)(g.motion.names, g.motion.rate_hz, values, start_time_s=g.motion.start_time_s)
    g.true_muscles, g.coefficients = truth, c
    return g


def _sim(g, muscles, **kw) -> Simulator:
    return Simulator(Character(g.skeleton, muscles), g.motion, stop_s=kw.pop("stop_s", STOP_S), **kw)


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


def _rosenbrock(x: np.ndarray):
    r = np.stack([10 * (x[1] - x[0] ** 2), 1 - x[0]])
    return r, np.ones(x.shape[1], dtype=bool), [""] * x.shape[1]


def test_least_squares_converges_and_says_why_it_stops():
    lo, hi = np.array([-2.0, -2.0]), np.array([2.0, 2.0])
    out = least_squares(
        _rosenbrock, np.array([-1.2, 1.0]), lo, hi, max_iterations=200, ftol=1e-9, atol=1e-12, window=3
    )
    assert out.status is Status.CONVERGED, out.message
    np.testing.assert_allclose(out.x, [1.0, 1.0], atol=1e-3)
    costs = [e.cost for e in out.log]
    assert costs[0] == pytest.approx(out.start_cost) and all(b <= a + 1e-12 for a, b in zip(costs, costs[1:]))
    # negative control: 10 evaluations are not enough, and it says so
    short = least_squares(_rosenbrock, np.array([-1.2, 1.0]), lo, hi, max_evaluations=10)
    assert short.status is Status.BUDGET and np.abs(short.x - 1.0).max() > 1e-3

    def blown(x):
        r, ok, _ = _rosenbrock(x)
        return r, np.zeros_like(ok), ["throw 'a': unstable at t = 0.5 s on 'elbow_flexion_r'"] * x.shape[1]

    bad = least_squares(blown, np.array([0.0, 0.0]), lo, hi)
    assert bad.status is Status.DIVERGED and "elbow_flexion_r" in bad.message


def test_inverse_filter_round_trip(throw):
    c = throw.coefficients
    x = inverse_activation_filter(c, 0.01)
    assert np.all(x >= 0)
    assert np.abs(activation_filter(x, 0.01)[:, :-1] - c[:, :-1]).max() < 1e-3


def test_parameter_space_round_trip_and_bounds():
    ms = paper_arm_muscles().with_passive([0.5, 0.1, 0.0], [3.0, 0.0, 1.0], [0.3, 0.9, -0.2])
    ranges = {d: (-1.5, 2.5) for d in ms.dofs}
    space = ParameterSpace(ms, ranges, max_torque_ratio=4.0)
    back = space.decode(space.encode(ms))
    for name in ("max_isometric_force", "moment_arm", "rest_angle"):
        np.testing.assert_allclose(back.array(name), ms.array(name), rtol=1e-12)
    for d, values in ms.passive_table().items():
        assert back.passive_table()[d] == pytest.approx(values, abs=1e-12)
    top = space.decode(space.upper)  # strongest torque with the largest arm: 4 x and 2.5 x
    t0 = np.abs(ms.array("moment_arm")) * ms.array("max_isometric_force")
    np.testing.assert_allclose(np.abs(top.array("moment_arm")) * top.array("max_isometric_force") / t0, 4.0)
    assert np.all(np.sign(top.array("moment_arm")) == np.sign(ms.array("moment_arm")))
    assert space.n == 3 * 6 + 3 * 3 and ParameterSpace(ms, ranges, passive=False).n == 18


def _quiet(function, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        return function(*args, **kwargs)


def test_stage_2_recovers_a_known_arm_with_passive_joints(throw):
    """From the literature values, the fit reaches the truth's motion; 10 simulations do not."""
    sim = _sim(throw, throw.initial_muscles)
    args = (sim, throw.synergies, throw.coefficients, throw.rate_hz)
    seen = []
    res = _quiet(optimise_parameters, *args, progress=lambda f, s: seen.append(f))
    assert res.status is Status.CONVERGED, res.message
    assert min(res.r2.values()) >= 0.99, res.r2
    assert min(res.r2_before.values()) < 0.5  # negative control: the literature parameters fail it
    crippled = _quiet(optimise_parameters, *args, max_evaluations=10)
    assert crippled.status is Status.BUDGET and min(crippled.r2.values()) < 0.99
    found, truth = identifiable(res.muscles), identifiable(throw.true_muscles)
    worst = max(abs(found[m]["peak_torque"] / truth[m]["peak_torque"] - 1) for m in truth)
    assert worst < 0.5, found
    assert seen[0] == 0.0 and seen[-1] == 1.0 and all(0 <= f <= 1 for f in seen)
    assert sim.muscles == throw.initial_muscles  # the simulator is left as it was


def test_paper_per_dof_mode_is_available_and_honest(throw):
    sim = _sim(throw, throw.initial_muscles, stop_s=0.8)
    with pytest.warns(SynergyWarning, match="budget"):
        res = optimise_parameters(sim, throw.synergies, throw.coefficients, throw.rate_hz, mode="per_dof",
                                  max_evaluations=40, search_timestep_s=None)  # fmt: skip
    assert res.method == "per_dof" and res.status is Status.BUDGET
    assert res.muscles.passive == ()  # the paper's parameters only


def test_a_diverging_calibration_throw_is_named_and_the_start_kept(throw):
    """A calibration throw whose motion the arm cannot follow: the stage names it and keeps its start."""
    sim = _sim(throw, throw.initial_muscles, stop_s=0.6)
    n = len(sim.control_time_s(throw.rate_hz))
    wild = Simulator(
        Character(throw.skeleton, throw.initial_muscles), throw.motion, stop_s=0.6, timestep=0.01
    )
    calibration = [Trial(wild, np.full((2, n), 1.0), throw.rate_hz, "wild throw")]
    res = _quiet(optimise_parameters, sim, throw.synergies, throw.coefficients[:, :n], throw.rate_hz,
                 calibration=calibration, search_timestep_s=None)  # fmt: skip
    assert res.status is Status.DIVERGED
    assert "wild throw" in res.message and " s" in res.message and "_r'" in res.message
    assert res.muscles == throw.initial_muscles


def test_horizon_fit_recovers_distorted_coefficients(throw):
    sim = _sim(throw, throw.true_muscles)
    c_rec = distorted(throw.coefficients, throw.rate_hz)
    args = (sim, throw.synergies, c_rec, throw.rate_hz)
    res = _quiet(optimise_coefficients, *args)
    assert res.status is Status.CONVERGED, res.message
    assert min(res.r2.values()) >= 0.99, res.r2
    assert min(res.r2_before.values()) < 0.99  # negative control: the recorded C(t) fails it
    crippled = _quiet(optimise_coefficients, *args, max_iterations=1)
    assert min(crippled.r2.values()) < min(res.r2.values())
    # the shape survives: as correlated with the recorded C(t) as the truth is (within 0.05)
    truth = cross_correlation(c_rec, throw.coefficients, throw.rate_hz, max_lag_s=0.5)
    assert np.all(res.correlation.zero_lag > truth.zero_lag - 0.05), (
        res.correlation.zero_lag,
        truth.zero_lag,
    )
    assert np.all(res.coefficients >= 0)
    # the result is what the filter makes of the unfiltered coefficients
    assert np.abs(activation_filter(res.raw_coefficients, 1 / throw.rate_hz) - res.coefficients).max() < 1e-12


def test_greedy_is_never_reported_better_than_it_is(throw):
    sim = _sim(throw, throw.true_muscles, stop_s=0.25)
    c_rec = distorted(throw.coefficients, throw.rate_hz)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SynergyWarning)
        res = optimise_coefficients(sim, throw.synergies, c_rec, throw.rate_hz, method="greedy")
    if not res.improved:
        assert np.array_equal(res.coefficients, c_rec)
        assert any("worse" in str(w.message) for w in caught)
    assert res.method == "greedy" and set(res.r2) == set(sim.muscle_dofs)


def test_bad_stage_inputs_and_cancel(throw):
    sim = _sim(throw, throw.true_muscles, stop_s=0.3)
    with pytest.raises(InputError, match="W has shape"):
        optimise_parameters(sim, throw.synergies[:4], throw.coefficients, throw.rate_hz)
    with pytest.raises(InputError, match="non-negative"):
        optimise_coefficients(sim, throw.synergies, -throw.coefficients, throw.rate_hz)
    with pytest.raises(InputError, match="mode"):
        optimise_parameters(sim, throw.synergies, throw.coefficients, throw.rate_hz, mode="both")
    token = CancelToken()
    token.cancel()
    with pytest.raises(Cancelled):
        optimise_parameters(sim, throw.synergies, throw.coefficients, throw.rate_hz, cancel=token)
    with pytest.raises(Cancelled):
        optimise_coefficients(sim, throw.synergies, throw.coefficients, throw.rate_hz, cancel=token)


def test_same_result_on_one_and_two_threads(throw):
    """Determinism: the rollouts' thread count does not change the fit (to 1e-9)."""
    r2 = []
    for nthread in (1, 2):
        sim = _sim(throw, throw.initial_muscles, stop_s=0.5, nthread=nthread)
        res = _quiet(optimise_parameters, sim, throw.synergies, throw.coefficients, throw.rate_hz,
                     max_evaluations=120)  # fmt: skip
        r2.append(np.array(list(res.r2.values())))
    np.testing.assert_allclose(r2[0], r2[1], rtol=0, atol=1e-9)
