"""Throws at a target from a calibrated character (synergy_addon.throw), with negative controls.

The character is a small cached solve (``tests/throw_solve/``) of three
throws of the generated sample (2, 4 and 7 m) with a shortened stage 2
(r^2 about 0.97): a solve takes too long for the test budget, and a poorly
fitted arm leaves the recorded range whatever the search does. Regenerate it
with ``.venv/bin/python tests/test_throw.py`` after a change of the solve's
files.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import REPO, SAMPLES

from synergy_addon.cli import main
from synergy_addon.config import load_config
from synergy_addon.errors import ConfigError, InputError
from synergy_addon.throw import (
    BallSpec,
    ThrowCharacter,
    ThrowOptions,
    distance_target,
    plan_of,
    resimulate,
    throw_at,
)
from synergy_addon.throw.ball import flight
from synergy_addon.throw.settings import throw_settings
from synergy_addon.throw.shape import MAX_LOG_MODULATION, correlations, make_shape

THROWS = (0, 6, 12)  # 2m_1, 4m_1, 7m_1
CACHED = REPO / "tests" / "throw_solve"
# the cached solve's config: only what a throw reads, paths relative to this folder
CACHED_CONFIG = """\
# the solve cached for tests/test_throw.py (three throws of the generated sample); remade by
# .venv/bin/python tests/test_throw.py
[subject]
height_m = 1.86
mass_kg = 72.0

[motion]
file = "../../samples/throwing/throwing.mot"
format = "mot"

[motion.dofs]
shoulder_flexion_r = "shoulder_flexion_r"
elbow_flexion_r = "elbow_flexion_r"
wrist_flexion_r = "wrist_flexion_r"

[emg]
file = "../../samples/throwing/throwing.c3d"

[emg.muscles]
{muscles}

[trials]
windows = {windows}
names = {names}
replay = 0

[solve]
timestep_s = 0.001
"""


def cheap_config():
    """The throwing config cut to three throws, with a shortened stage 2."""
    c = load_config(SAMPLES / "configs" / "throwing.toml")
    c.trials.windows = [c.trials.windows[k] for k in THROWS]
    c.trials.names = [c.trials.names[k] for k in THROWS]
    c.trials.replay = 0
    c.synergies.restarts = 2
    c.solve.stages = ["raw", "parameters"]
    c.solve.parameter_evaluations = 400
    c.solve.parameter_iterations = 20
    return c


def regenerate_cached_solve() -> None:
    """Solve :func:`cheap_config` and keep what a throw reads in tests/throw_solve/."""
    import shutil
    import tempfile

    from synergy_addon.pipeline import run_pipeline
    from synergy_addon.report import write_results

    c = cheap_config()
    result = run_pipeline(c)
    with tempfile.TemporaryDirectory() as tmp:
        folder = write_results(result, f"{tmp}/solve", plots=False)
        CACHED.mkdir(exist_ok=True)
        payload = json.loads((folder / "results.json").read_text())
        keep = {
            k: payload[k] for k in ("format", "version", "r2", "synergies", "parameters", "trials", "dofs")
        }
        (CACHED / "results.json").write_text(json.dumps(keep, indent=1) + "\n")
        for name in ("coefficients_all.csv", "model.xml"):
            shutil.copy(folder / name, CACHED / name)
    muscles = "\n".join(f'{m} = "{ch}"' for m, ch in c.emg.muscles.items())
    text = CACHED_CONFIG.format(
        muscles=muscles, windows=json.dumps(c.trials.windows), names=json.dumps(c.trials.names)
    )
    (CACHED / "config.toml").write_text(text)
    print(f"r^2 after stage 2: {result.r2['parameters']}; written to {CACHED}")


@pytest.fixture(scope="module")
def calibrated():
    return None, ThrowCharacter.from_folder(CACHED)


@pytest.fixture(scope="module")
def side_target(calibrated):
    """4 m from the thrower, 25 degrees off the recorded throws' direction."""
    _, ch = calibrated
    ahead = distance_target(ch, 4.0) - ch.pivot(0)
    c, s = np.cos(0.44), np.sin(0.44)
    return ch.pivot(0) + np.array([c * ahead[0] - s * ahead[1], s * ahead[0] + c * ahead[1], 0.0])


@pytest.fixture(scope="module")
def solved(calibrated, side_target):
    return throw_at(calibrated[1], side_target)


def test_throw_lands_on_target_and_a_crippled_search_does_not(calibrated, solved, side_target):
    _, ch = calibrated
    tol = ThrowOptions().tolerance_m
    assert solved.reached and solved.landing_error_m <= tol
    np.testing.assert_allclose(solved.landing_point, side_target, atol=tol)
    # human-like: activations within [0, 1], angles within the recorded range + 10 degrees
    assert solved.max_activation <= 1.0
    assert np.all(solved.angle_excess_rad <= np.deg2rad(10.0))
    assert np.all(solved.correlation >= 0.8)
    assert solved.release_speed_m_s > 3.0 and solved.message == ""
    # negative control: gains frozen at the recorded C(t) and the body not turned
    crippled = throw_at(
        ch, side_target, ThrowOptions(freeze_gains=True, max_turn_deg=0.0, aim_rounds=1, starts=1)
    )
    assert not crippled.reached and crippled.landing_error_m > tol
    assert "out of reach" in crippled.message


def test_knots_reach_closer_than_gains_alone_within_the_limits(calibrated):
    """3 m up at 4 m needs a steeper throw than the recorded ones: the knots get closer, human-like."""
    _, ch = calibrated
    high = distance_target(ch, 4.0, 3.0)
    quick = {"starts": 1, "aim_rounds": 2}
    gains_only = throw_at(ch, high, ThrowOptions(knots=0, **quick))
    shaped = throw_at(ch, high, ThrowOptions(shape_iterations=8, **quick))
    # negative control: without knots the closest throw is much farther
    assert gains_only.landing_error_m > shaped.landing_error_m + 0.1
    assert gains_only.modulation.size == 0 and np.allclose(gains_only.correlation, 1.0)
    assert any("shape_batch" in entry for entry in shaped.log)
    # the shape changed (the correlation is measured, not 1), within the limits
    assert shaped.modulation.shape == (2, 4) and np.abs(np.log(shaped.modulation)).max() > 0.05
    assert np.all(shaped.correlation >= ThrowOptions().min_correlation) and shaped.correlation.min() < 0.9999
    assert shaped.max_activation <= 1.0 and np.all(shaped.angle_excess_rad <= np.deg2rad(10.0))


def test_out_of_reach_targets_get_the_closest_throw_and_a_message(calibrated):
    _, ch = calibrated
    far = throw_at(ch, distance_target(ch, 40.0), ThrowOptions(grid=3, iterations=3, aim_rounds=1, starts=1))
    assert not far.reached and far.landing_error_m > 10.0
    assert "out of reach" in far.message and f"{far.landing_error_m:.2f} m from the target" in far.message
    behind = throw_at(
        ch, distance_target(ch, -4.0), ThrowOptions(grid=3, iterations=3, aim_rounds=2, starts=1)
    )
    assert not behind.reached and "turned the most allowed" in behind.message


def test_resimulate_reproduces_the_throw_and_follows_an_edit(calibrated, solved):
    _, ch = calibrated
    plan = plan_of(solved)
    motion, landing = resimulate(ch, plan, solved.motion.coefficients)
    np.testing.assert_allclose(motion.q, solved.motion.q, atol=1e-9)
    np.testing.assert_allclose(landing, solved.landing_point, atol=1e-6)
    edited = solved.motion.coefficients.copy()
    peak = int(edited[0].argmax())
    edited[0, peak - 10 : peak + 10] *= 1.25
    moved, moved_landing = resimulate(ch, plan, edited)
    assert np.abs(moved.muscle_q - motion.muscle_q).max() > np.deg2rad(1.0)
    assert np.linalg.norm(moved_landing - landing) > 0.1
    with pytest.raises(InputError, match="rows"):
        resimulate(ch, plan, edited[:1])


def test_turning_the_body_turns_the_landing(calibrated):
    _, ch = calibrated
    out = []
    for yaw in (0.0, 0.4):
        scene = ch.scene(1, yaw)
        step = int(scene.release_candidates()[60])
        m = scene.simulate(scene.recorded_C, step, scene.ball.radius_m)
        out.append(m.flight[-1] - scene.pivot)
    r0, r1 = (np.hypot(*p[:2]) for p in out)
    a0, a1 = (np.arctan2(p[1], p[0]) for p in out)
    assert abs(r1 - r0) < 2e-3
    assert abs((a1 - a0) - 0.4) < 1e-3


def test_the_ball_flies_as_mujoco_integrates_it(calibrated):
    _, ch = calibrated
    scene = ch.scene(2)
    step = int(scene.release_candidates()[60])
    m = scene.simulate(scene.recorded_C, step, scene.ball.radius_m)
    n = min(scene.n_steps - step, m.flight.shape[0] - 1)
    assert n > 200
    # MuJoCo stepping the released ball inside the window == the flight used by the search
    np.testing.assert_allclose(m.ball[step : step + n], m.flight[:n], atol=1e-9)
    closed = flight(m.release_pos, m.release_vel, scene.dt, scene.ball, scene.ball.radius_m)
    np.testing.assert_allclose(closed.landing[0], m.flight[-1], atol=1e-3)
    # a target higher than the ball rises: the nearest the ball came is its highest point
    high = scene.simulate(scene.recorded_C, step, m.flight[:, 2].max() + 0.5)
    assert high.landing_row == int(np.argmax(high.flight[:, 2])) < high.flight.shape[0] - 1
    assert abs(high.flight[-1, 2] - scene.ball.radius_m) < 1e-9
    assert not flight(m.release_pos, m.release_vel, scene.dt, scene.ball, m.flight[:, 2].max() + 0.5).landed[
        0
    ]
    # held, the ball moves with the hand; drag shortens the throw
    assert np.linalg.norm(m.ball[step] - m.ball[0]) > 0.3
    drag = flight(
        m.release_pos, m.release_vel, scene.dt, BallSpec(drag_coefficient=0.47), scene.ball.radius_m
    )
    d0 = np.hypot(*(closed.landing[0, :2] - m.release_pos[:2]))
    d1 = np.hypot(*(drag.landing[0, :2] - m.release_pos[:2]))
    assert 0.9 * d0 < d1 < 0.999 * d0


def test_throw_command_from_a_solve_folder(solved, tmp_path, side_target):
    solve = CACHED
    out = tmp_path / "throw"
    quick = tmp_path / "quick.toml"
    quick.write_text("[throw]\ngrid = 3\niterations = 6\naim_rounds = 2\nstarts = 1\n")
    where = ["--target", *map(str, side_target), "--out", str(out)]
    code = main(["throw", str(quick), "--from", str(solve), *where, "--no-plots"])
    assert code == 0
    res = json.loads((out / "results.json").read_text())
    for key in (
        "landing_point_m",
        "landing_error_m",
        "release_time_s",
        "release_speed_m_s",
        "synergy_gains",
        "timings_s",
    ):
        assert key in res
    assert res["landing_error_m"] <= ThrowOptions().tolerance_m
    for name in ("motion.csv", "coefficients.csv", "activations.csv", "ball.csv", "model.xml"):
        assert (out / name).is_file()
    # the written model loads in plain MuJoCo, ball and grip included
    import mujoco

    written = mujoco.MjModel.from_xml_path(str(out / "model.xml"))
    assert written.body("ball").mass[0] == pytest.approx(BallSpec().mass_kg) and written.neq >= 1
    # the character read back from the folder throws as the one in memory
    back = ThrowCharacter.from_folder(solve)
    _, landing = resimulate(back, plan_of(solved), solved.motion.coefficients)
    np.testing.assert_allclose(landing, solved.landing_point, atol=1e-3)
    # 40 m is out of reach whatever the search does: the cheapest search of the test below
    coarse = tmp_path / "coarse.toml"
    coarse.write_text("[throw]\ngrid = 3\niterations = 3\naim_rounds = 1\nstarts = 1\n")
    far = [
        "throw",
        str(coarse),
        "--from",
        str(solve),
        "--target",
        "40",
        "0",
        "0",
        "--out",
        str(tmp_path / "far"),
    ]
    assert main([*far, "--no-plots"]) == 4
    assert json.loads((tmp_path / "far" / "results.json").read_text())["reached"] is False
    assert main(["throw", "--from", str(tmp_path), "--distance", "4", "--out", str(tmp_path / "x")]) == 1
    assert not (tmp_path / "x").exists()


def test_shape_is_a_smooth_positive_modulation_regularised_towards_one():
    rate, n = 100.0, 160
    shape = make_shape(2, n, rate, release_s=0.78, n_knots=4)
    assert shape.size == 2 * (1 + 4)
    np.testing.assert_allclose(shape.basis.sum(axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(shape.knot_times_s, [0.18, 0.48, 0.78, 1.08], atol=1e-9)
    t = np.arange(n) / rate
    recorded = np.vstack(
        [0.2 + np.exp(-0.5 * ((t - 0.72) / 0.065) ** 2), 0.2 + np.exp(-0.5 * ((t - 0.32) / 0.11) ** 2)]
    )
    flat = shape.from_gains(np.log([[1.3, 0.8]]))
    # equal log-modulations at every knot are a gain: the same C(t)
    as_knots = np.zeros_like(flat)
    as_knots[0, 2:6], as_knots[0, 6:] = np.log(1.3), np.log(0.8)
    np.testing.assert_allclose(
        shape.coefficients(recorded, as_knots), shape.coefficients(recorded, flat), rtol=1e-12
    )
    np.testing.assert_allclose(correlations(recorded, shape.coefficients(recorded, flat)), 1.0, atol=1e-12)
    assert shape.regularisation(np.zeros((1, shape.size)))[0] == 0.0
    # a mild modulation keeps the shape (correlation above 0.8) and is smooth; a strong one does not
    mild = np.zeros((1, shape.size))
    mild[0, 2:6] = [0.2, -0.2, 0.2, -0.2]
    strong = np.zeros((1, shape.size))
    strong[0, 2:6] = [2.0, -2.0, 2.0, -2.0]
    C_mild, C_strong = shape.coefficients(recorded, mild), shape.coefficients(recorded, strong)
    assert np.all(C_mild > 0) and np.all(C_strong > 0)
    r_mild, r_strong = correlations(recorded, C_mild)[0, 0], correlations(recorded, C_strong)[0, 0]
    assert 0.8 < r_mild < 1.0 and r_strong < r_mild
    factor = np.log(C_mild[0, 0] / recorded[0])
    assert np.abs(np.diff(factor)).max() < 0.05  # no step between samples: smooth
    assert shape.regularisation(mild)[0] > 0 and shape.out_of_bounds(mild)[0] == 0
    assert shape.out_of_bounds(strong)[0] == pytest.approx(2.0 - MAX_LOG_MODULATION)
    # no knots: gains only
    assert make_shape(2, n, rate, 0.78, n_knots=0).size == 2


def test_the_held_ball_moves_with_the_fingers(calibrated):
    """At the release the ball's velocity is the grip point's (the point the ball is welded at)."""
    import mujoco

    _, ch = calibrated
    scene = ch.scene(2)
    r = int(scene.release_candidates()[60])
    qpos, qvel = scene.roll(scene.recorded_C[None], r + 2)
    m, d = scene.model, mujoco.MjData(scene.model)
    hand = m.body(scene.ball.hand).id

    def point_velocity(offset):
        pts = []
        for s in (r - 1, r + 1):
            d.qpos[:] = qpos[0, s]
            mujoco.mj_kinematics(m, d)
            pts.append(d.xpos[hand] + d.xmat[hand].reshape(3, 3) @ offset)
        return (pts[1] - pts[0]) / (2 * scene.dt)

    ball_v = qvel[0, r, scene.nv0 : scene.nv0 + 3]
    assert np.linalg.norm(ball_v) > 5.0
    np.testing.assert_allclose(ball_v, point_velocity(scene.grip_offset), atol=0.15)
    # negative control: a point 10 cm up the hand moves otherwise
    off = scene.grip_offset + np.array([0.0, 0.0, 0.1])
    assert np.linalg.norm(ball_v - point_velocity(off)) > 0.3


def test_throw_table_is_checked():
    ball, options = throw_settings({"ball_mass_kg": 0.4, "grid": 3, "gain_range": [0.5, 2.0]})
    assert ball.mass_kg == 0.4 and options.grid == 3 and options.gain_range == (0.5, 2.0)
    with pytest.raises(ConfigError, match="ball_mass_kg"):
        throw_settings({"ball_mass": 0.4})
    with pytest.raises(ConfigError, match="between"):
        throw_settings({"grid": 0})


if __name__ == "__main__":
    regenerate_cached_solve()
