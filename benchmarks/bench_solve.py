"""Benchmark of the solve stages on a generated throw and on the bundled throwing sample.

Prints the time of each stage, the r^2 table (stage -> DoF; the paper's
per-DoF mode and greedy C(t) beside the defaults) and simulated steps per
second beside plain MuJoCo stepping of the same skeleton without muscles,
then, for the bundled throwing sample through the whole pipeline, per-stage
times and the r^2 of the 2- and 5-synergy models beside the paper's Tables 1
and 2 for several seeds, with the cross-correlation of C(t).

The generated throw: driven DoF follow chosen curves, the muscle DoF are
simulated from chosen true W, C(t) and muscle parameters
(``synergy_addon/generated.py``). The "recorded" coefficients given to the
stages are the true ones distorted by slow gain errors of 20-25 %, and the
stages start from the literature (Holzbaur 2005) parameters, so neither stage
can be perfect alone.

    .venv/bin/python benchmarks/bench_solve.py [--seed 0] [--seeds 0,1,2] [--no-sample] [--no-compare]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from synergy_addon.adaptation import optimise_coefficients, optimise_parameters  # noqa: E402
from synergy_addon.adaptation.objectives import Trial  # noqa: E402
from synergy_addon.adaptation.results import simulated_stage  # noqa: E402
from synergy_addon.character.mjcf import build_mjcf, compile_model  # noqa: E402
from synergy_addon.character.simulate import Character, Simulator  # noqa: E402
from synergy_addon.errors import SynergyWarning  # noqa: E402
from synergy_addon.testing.generated import generated_throw  # noqa: E402


def distorted(c: np.ndarray, rate_hz: float) -> np.ndarray:
    t = np.arange(c.shape[1]) / rate_hz
    return c * np.vstack([1 + 0.25 * np.sin(2 * np.pi * t / 1.3), 1 - 0.2 * np.cos(2 * np.pi * t / 0.9)])


def steps_per_second(model, n_steps: int, n_rollouts: int, nthread: int = 2) -> float:
    import mujoco
    from mujoco import rollout

    datas = [mujoco.MjData(model) for _ in range(nthread)]
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state0 = np.zeros((n_rollouts, nstate))
    mujoco.mj_getState(model, datas[0], state0[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state0[:] = state0[0]
    control = np.zeros((n_rollouts, n_steps, model.nu))
    with rollout.Rollout(nthread=nthread) as r:
        r.rollout(model, datas, state0, control)  # warm-up
        t0 = time.perf_counter()
        r.rollout(model, datas, state0, control)
        dt = time.perf_counter() - t0
    return n_rollouts * n_steps / dt


def _row(label: str, seconds: float, r2: dict, dofs: list[str], paper: dict | None = None) -> str:
    cells = []
    for d in dofs:
        ref = (paper or {}).get(d)
        ref_text = (
            "   neg." if paper is not None and ref is None else (f" {ref:6.3f}" if ref is not None else "")
        )
        cells.append(f"{r2[d]:8.4f}{ref_text:7s}")
    return f"{label:34s} {seconds:8.2f} " + " ".join(cells)


def bundled_sample(seeds: list[int], compare: bool = True) -> None:
    """The bundled (generated) throwing sample through the whole pipeline, one run per seed.

    Prints each stage's time, the r^2 table beside the paper's Tables 1 and 2
    (2 synergies; 5 synergies for the first seed) and the cross-correlation of
    the optimised with the recorded C(t) (zero lag and peak lag).
    """
    import dataclasses
    from pathlib import Path

    config_path = Path(__file__).resolve().parents[1] / "samples" / "configs" / "throwing.toml"
    if not config_path.is_file():
        print("\n(no bundled throwing sample yet: samples/configs/throwing.toml)")
        return
    from synergy_addon.config import load_config
    from synergy_addon.pipeline import PAPER_R2, run_pipeline

    base = load_config(config_path)
    print(
        f"\nbundled throwing sample ({config_path.name}, replayed trial; r^2, then the paper's value where it has one)"
    )
    for k, seed in enumerate(seeds):
        config = dataclasses.replace(
            base,
            solve=dataclasses.replace(base.solve, seed=seed),
            synergies=dataclasses.replace(base.synergies, compare_n=[5] if compare and k == 0 else []),
            # validation after stage 2 only: stage 3 on every validation throw is bench_generalisation's job
            trials=dataclasses.replace(base.trials, validate_stages=["parameters"]),
        )
        result = run_pipeline(config)
        dofs = result.dofs
        print(f"\nseed {seed}: {result.n_synergies} synergies, VAF {result.vaf:.3f}")
        print(f"{'stage':34s} {'time (s)':>8s} " + " ".join(f"{d[:-2]:>15s}" for d in dofs))
        for stage, r2 in result.r2.items():
            paper = PAPER_R2["2-synergy"].get(stage)
            print(_row(f"2 syn: {stage}", result.timings_s.get(stage, float("nan")), r2, dofs, paper))
        for n, comp in result.comparisons.items():
            for stage, r2 in comp["r2"].items():
                paper = PAPER_R2.get(f"{n}-synergy", {}).get(stage)
                print(_row(f"{n} syn: {stage}", float("nan"), r2, dofs, paper))
            print(f"{n} syn: both stages {result.timings_s.get(f'compare_{n}', float('nan')):.2f} s")
        for label, xc in [("2 syn", result.cross_correlation)] + [
            (f"{n} syn", comp.get("cross_correlation", {})) for n, comp in result.comparisons.items()
        ]:
            syn = xc.get("synergies", [])
            if syn:
                print(
                    f"{label}: C(t) vs recorded, r at zero lag "
                    + ", ".join(f"{s['zero_lag_r']:.3f}" for s in syn)
                    + "; peak lag (s) "
                    + ", ".join(f"{s['peak_lag_s']:+.2f}" for s in syn)
                )
        for stage, per_dof in result.r2_validation.items():
            medians = ", ".join(f"{np.nanmedian(v):.3f}" for v in per_dof.values())
            print(f"validation ({len(result.validation_labels)} throws) after {stage}: median r^2 {medians}")
        print("status: " + ", ".join(f"{k} {v['status']}" for k, v in result.stage_status.items()))
        print(f"total {result.timings_s['total']:.1f} s")
    print("targets: parameters < 20 s, coefficients < 20 s, r^2 after C(t) >= 0.95 on each DoF, for any seed")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-sample", action="store_true", help="skip the bundled throwing sample")
    parser.add_argument("--seeds", default="0,1,2", help="seeds of the bundled-sample runs (comma-separated)")
    parser.add_argument("--no-compare", action="store_true", help="skip the 5-synergy model")
    args = parser.parse_args()
    warnings.simplefilter("ignore", SynergyWarning)

    g = generated_throw()
    rate = g.rate_hz
    c_rec = distorted(g.coefficients, rate)
    sim = Simulator(Character(g.skeleton, g.initial_muscles), g.motion)
    print(
        f"generated throw: {sim.time_s[-1] - sim.time_s[0]:.2f} s, {sim.n_steps} steps of {sim.timestep * 1e3:.0f} ms, "
        f"{len(sim.muscles.muscles)} muscles on {len(sim.muscle_dofs)} DoF, model of {sim.model.nv} DoF (reduced)"
    )

    timings, table = {}, {}
    t0 = time.perf_counter()
    table["1 raw"] = simulated_stage("raw", Trial(sim, c_rec, rate), g.synergies, c_rec, t0).r2
    timings["1 raw"] = time.perf_counter() - t0
    # The paper's per-DoF procedure, for comparison.
    per = optimise_parameters(sim, g.synergies, c_rec, rate, mode="per_dof", max_evaluations=700)
    timings["2 parameters (per DoF, paper)"] = per.seconds
    table["2 parameters (per DoF, paper)"] = per.r2
    par = optimise_parameters(sim, g.synergies, c_rec, rate, mode="joint")
    timings["2 parameters (joint)"] = par.seconds
    table["2 parameters (joint)"] = par.r2
    print(f"stage 2 (joint): {par.status.value}, {par.n_evaluations} simulations; {par.message}")
    sim2 = sim.with_muscles(par.muscles)
    for method in ("horizon", "greedy"):
        co = optimise_coefficients(sim2, g.synergies, c_rec, rate, method=method)
        key = f"3 coefficients ({method})"
        timings[key] = co.seconds
        table[key] = dict(co.r2)
        table[key]["corr C"] = float(np.mean(co.correlation.zero_lag))
        table[key]["kept"] = f"optimised, {co.status.value}" if co.improved else "recorded (worse)"

    dofs = sim.muscle_dofs
    print(
        f"\n{'stage':28s} {'time (s)':>9s} " + " ".join(f"{d[:-2]:>15s}" for d in dofs) + "  corr C / result"
    )
    for key, r2 in table.items():
        extra = f"  {r2['corr C']:.3f} {r2['kept']}" if "corr C" in r2 else ""
        print(f"{key:28s} {timings[key]:9.2f} " + " ".join(f"{r2[d]:15.4f}" for d in dofs) + extra)
    print("targets: parameters < 20 s, coefficients < 20 s, r^2 after stage 3 >= 0.95 on each DoF")

    n_steps, n_roll = 2000, 16
    plain = compile_model(build_mjcf(g.skeleton, None))
    full = Simulator(Character(g.skeleton, par.muscles), g.motion, reduced=False)
    # Interleaved repeats, best of three: the machine is shared, ratios are steadier than rates.
    rates = {"plain": [], "full": [], "reduced": []}
    for _ in range(3):
        rates["plain"].append(steps_per_second(plain, n_steps, n_roll))
        rates["full"].append(steps_per_second(full.model, n_steps, n_roll))
        rates["reduced"].append(steps_per_second(sim2.model, n_steps, n_roll))
    plain_sps, full_sps, red_sps = (max(rates[k]) for k in ("plain", "full", "reduced"))
    print(
        f"\nsteps/s (mujoco.rollout, 2 threads, {n_roll} x {n_steps} steps, best of 3; noisy on a shared machine):"
    )
    print(f"  plain skeleton, no muscles or drives ({plain.nv} DoF): {plain_sps:10.0f}")
    print(
        f"  full body with muscles + drives     ({full.model.nv} DoF): {full_sps:10.0f}  ({full_sps / plain_sps:.2f} of plain)"
    )
    print(
        f"  reduced arm chain with muscles      ({sim2.model.nv} DoF): {red_sps:10.0f}  ({red_sps / plain_sps:.2f} of plain)"
    )
    if not args.no_sample:
        bundled_sample([int(x) for x in args.seeds.split(",") if x.strip()], compare=not args.no_compare)


if __name__ == "__main__":
    main()
