"""Benchmark of throws at targets from the bundled sample's calibrated character.

Calibrates the throwing sample once (samples/configs/throwing.toml, the whole
pipeline; the solve folder is cached in ``out/bench_throw_solve`` and reused
until ``--recalibrate``), then throws at targets every 0.5 m from 2 to 8 m on
the floor and at three heights 4 m away, along the recorded throws' direction.
Prints per target the landing error, the time, the recorded throw it started
from, the gains, the release speed, the correlation of each synergy's C(t)
with that recorded throw, the joint angles' excess over the recorded range
and the peak activation; then the synergy intensity (peak of C_i) against
distance beside the recorded 2, 4 and 7 m throws, and the time of
re-simulating an edited C(t).

    .venv/bin/python benchmarks/bench_throw.py [--recalibrate] [--quick]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from synergy_addon.errors import SynergyWarning  # noqa: E402
from synergy_addon.throw import ThrowCharacter, distance_target, plan_of, resimulate, throw_at  # noqa: E402
from synergy_addon.throw.character import recorded_distance_m  # noqa: E402

CACHE = ROOT / "out" / "bench_throw_solve"
CONFIG = ROOT / "samples" / "configs" / "throwing.toml"


def calibrated(recalibrate: bool) -> Path:
    """The cached solve folder of the throwing sample (solved once)."""
    if recalibrate or not (CACHE / "results.json").is_file():
        from synergy_addon.config import load_config
        from synergy_addon.pipeline import run_pipeline
        from synergy_addon.report import write_results

        t = time.perf_counter()
        result = run_pipeline(load_config(CONFIG))
        # the benchmark's own cache: replaced whole
        shutil.rmtree(CACHE, ignore_errors=True)
        write_results(result, CACHE, overwrite=True, plots=False)
        print(f"calibrated the throwing sample in {time.perf_counter() - t:.1f} s -> {CACHE}")
    return CACHE


def targets(character, quick: bool) -> list[tuple[str, np.ndarray]]:
    distances = [2.0, 4.0, 6.0, 8.0] if quick else list(np.arange(2.0, 8.01, 0.5))
    heights = [2.0] if quick else [1.0, 2.0, 3.0]
    out = [(f"{d:.1f} m floor", distance_target(character, d)) for d in distances]
    out += [(f"4.0 m, {h:.1f} m up", distance_target(character, 4.0, h)) for h in heights]
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recalibrate", action="store_true", help="solve the sample again")
    parser.add_argument("--quick", action="store_true", help="5 targets instead of 16")
    args = parser.parse_args()
    warnings.simplefilter("ignore", SynergyWarning)
    folder = calibrated(args.recalibrate)
    t = time.perf_counter()
    character = ThrowCharacter.from_folder(folder)
    print(
        f"character loaded from {folder} in {time.perf_counter() - t:.2f} s; nthread 2, {os.cpu_count()} cores"
    )
    rows, solutions = [], []
    header = (
        f"{'target':<18}{'error cm':>9}{'time s':>8}  {'from':<6}{'gains':>12}{'knots x':>12}{'v m/s':>7}"
        f"{'turn':>7}{'corr c1,c2':>15}{'excess deg':>16}{'act':>6}"
    )
    print(header)
    for name, target in targets(character, args.quick):
        t = time.perf_counter()
        s = throw_at(character, target)
        dt = time.perf_counter() - t
        solutions.append((name, target, s))
        rows.append(
            (
                s.landing_error_m,
                dt,
                s.correlation.min(),
                np.rad2deg(s.angle_excess_rad).max(),
                s.max_activation,
            )
        )
        print(
            f"{name:<18}{100 * s.landing_error_m:>9.2f}{dt:>8.1f}  {s.nearest_label:<6}"
            f"{' '.join(f'{g:.2f}' for g in s.gains):>12}{_knots(s):>12}{s.release_speed_m_s:>7.2f}"
            f"{np.rad2deg(s.yaw_rad):>+7.1f}{','.join(f'{r:.4f}' for r in s.correlation):>15}"
            f"{','.join(f'{e:.1f}' for e in np.rad2deg(s.angle_excess_rad)):>16}{s.max_activation:>6.2f}"
        )
    err = np.array([r[0] for r in rows])
    times = np.array([r[1] for r in rows])
    print(
        f"\nwithin 10 cm: {np.mean(err <= 0.10):.0%} of {err.size} (target >= 90 %); within 25 cm: {np.mean(err <= 0.25):.0%} "
        f"(target 100 %); worst {100 * err.max():.2f} cm"
    )
    print(f"time per throw: median {np.median(times):.1f} s, worst {times.max():.1f} s (target <= 30 s)")
    print(
        f"C(t) correlation with the nearest recorded throw: lowest {min(r[2] for r in rows):.4f} (target >= 0.8; "
        "gains and a smooth modulation at 4 knots per synergy, regularised towards 1)"
    )
    print(f"joint angles beyond the recorded range: worst {max(r[3] for r in rows):.1f} deg (target <= 10)")
    print(f"peak activation W C: highest {max(r[4] for r in rows):.3f} (target <= 1)")
    intensity_table(character, solutions)
    recorded_in_model(character)
    resimulation_time(folder, solutions)
    return 0


def intensity_table(character, solutions) -> None:
    """Peak of each C_i against distance: the throws found beside the recorded ones."""
    print("\nsynergy intensity (peak of C_i) against distance")
    print(f"{'throw':<22}{'distance m':>11}{'c1 peak':>9}{'c2 peak':>9}")
    groups: dict[float, list[np.ndarray]] = {}
    for th in character.throws:
        d = recorded_distance_m(th.label)
        if d is not None:
            groups.setdefault(d, []).append(th.coefficients.max(axis=1))
    for d, peaks in sorted(groups.items()):
        p = np.mean(peaks, axis=0)
        print(f"{f'recorded ({len(peaks)} throws)':<22}{d:>11.1f}{p[0]:>9.3f}{p[1]:>9.3f}")
    for name, target, s in solutions:
        if "up" in name:
            continue
        d = float(np.hypot(*(target[:2] - character.pivot(0)[:2])))
        p = s.motion.coefficients.max(axis=1)
        print(f"{'found from ' + s.nearest_label:<22}{d:>11.1f}{p[0]:>9.3f}{p[1]:>9.3f}")


def _knots(s) -> str:
    """The range of the modulation factors at the knots ('1.00' when flat)."""
    if not s.modulation.size:
        return "-"
    lo, hi = float(s.modulation.min()), float(s.modulation.max())
    return f"{lo:.2f}..{hi:.2f}"


def recorded_in_model(character) -> None:
    """Each recorded throw's ball in our model: released at the recorded event from the recorded
    motion (kinematics alone) and from the character driven by the recorded C(t), landing on the
    floor without drag and with drag (C_d 0.47), grouped by the distance the trials' names give."""
    from synergy_addon.throw import BallSpec
    from synergy_addon.throw.ball import flight

    drag = BallSpec(drag_coefficient=0.47)
    rows: dict[float, list[np.ndarray]] = {}
    for k, th in enumerate(character.throws):
        d = recorded_distance_m(th.label)
        if d is None or th.release_event_s is None:
            continue
        scene = character.scene(k)
        cand = scene.release_candidates()
        r = int(cand[len(cand) // 2])
        qpos, qvel = scene.roll(scene.recorded_C[None], r + 1)
        sim = scene.ball_states(qpos[0, r], qvel[0, r])
        row = []
        for pos, vel in (_recorded_release(scene, r), sim):
            for ball in (scene.ball, drag):
                f = flight(pos, vel, scene.dt, ball, ball.radius_m)
                row.append(np.hypot(*(f.landing[0, :2] - scene.pivot[:2])))
            row += [np.linalg.norm(vel), np.rad2deg(np.arctan2(vel[2], np.hypot(*vel[:2]))), pos[2]]
        rows.setdefault(d, []).append(np.array(row))
    print(
        "\nrecorded throws in the model, released at the recorded event (mean over the throws; landing m from"
    )
    print("the thrower without drag / with C_d 0.47; speed m/s, elevation deg, release height m)")
    print(
        f"{'recorded':<12}{'motion: land':>14}{'drag':>6}{'v':>6}{'elev':>6}{'z':>6}"
        f"{'C(t): land':>12}{'drag':>6}{'v':>6}{'elev':>6}{'z':>6}"
    )
    for d, values in sorted(rows.items()):
        m = np.mean(values, axis=0)
        print(
            f"{f'{d:g} m ({len(values)})':<12}{m[0]:>14.2f}{m[1]:>6.2f}{m[2]:>6.2f}{m[3]:>6.1f}{m[4]:>6.2f}"
            f"{m[5]:>12.2f}{m[6]:>6.2f}{m[7]:>6.2f}{m[8]:>6.1f}{m[9]:>6.2f}"
        )


def _recorded_release(scene, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Where the grip point is and how fast it moves at ``step`` in the recorded motion (kinematics)."""
    import mujoco

    m = scene.model
    d = mujoco.MjData(m)
    hand = m.body(scene.ball.hand).id
    points = []
    for s in (step - 1, step, step + 1):
        d.qpos[: scene.nq0] = scene.sim.q_desired[:, s]
        mujoco.mj_kinematics(m, d)
        points.append(d.xpos[hand] + d.xmat[hand].reshape(3, 3) @ scene.grip_offset)
    return points[1], (points[2] - points[0]) / (2 * scene.dt)


def resimulation_time(folder: Path, solutions) -> None:
    """An edited C(t) (a 20 % stronger agonist burst) re-simulated on a fresh character and a warm one."""
    name, target, s = solutions[len(solutions) // 3]
    plan = plan_of(s)
    C = s.motion.coefficients.copy()
    t = np.arange(C.shape[1])
    C[0] *= 1 + 0.2 * np.exp(-0.5 * ((t - C[0].argmax()) / 8.0) ** 2)
    t0 = time.perf_counter()
    fresh = ThrowCharacter.from_folder(folder)
    motion, landing = resimulate(fresh, plan, C)
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    resimulate(fresh, plan, C)
    warm = time.perf_counter() - t0
    span = motion.time_s[-1] - motion.time_s[0]
    moved = float(np.linalg.norm(landing - s.landing_point))
    print(
        f"\nre-simulation of an edited {span:.1f} s C(t) ({name}): {cold:.2f} s from the solve folder, "
        f"{warm:.2f} s warm (target < 2 s); the landing moved {moved:.2f} m"
    )


if __name__ == "__main__":
    sys.exit(main())
