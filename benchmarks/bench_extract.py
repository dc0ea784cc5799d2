"""Benchmark of EMG processing and synergy extraction (a script, not a test).

    .venv/bin/python benchmarks/bench_extract.py [--memory] [--repeat K]

Part 1: 18 trials x 6 muscles x 2 s of synthetic raw EMG at 1 kHz (the
paper's protocol: 18 throws, 6 arm muscles, Appendix A processing), made
from two known synergies with :mod:`synergy_addon.testing.synthetic`. Prints the
processing time, then VAF and time of our NMF (ANLS + block principal
pivoting, extrapolated) beside scikit-learn's NMF (solvers 'cd' and 'mu',
same N, same envelopes, its own default initialisation, one BLAS thread like
ours), and the cosine of each set to the synergies put in. Times (wall and
CPU) are the medians of ``--repeat`` rounds, every method run once per round
(so load from other processes hits all alike).

Part 2 (``--memory``): peak memory of processing one hour of 16 channels at
2 kHz (tracemalloc, allocations made during processing, beyond the input
array), and the process's maximum resident size.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
import tracemalloc
import warnings

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from synergy_addon.recording import Recording  # noqa: E402
from synergy_addon.synergies.emg import ProcessingSettings, TrialSet, process_trials  # noqa: E402
from synergy_addon.synergies.nmf import extract_synergies, match_synergies, vaf  # noqa: E402
from synergy_addon.testing.synthetic import bump_coefficients, raw_emg_from_envelopes  # noqa: E402

MUSCLES = ["Delt_ant", "Delt_post", "Biceps", "Triceps", "Wrist_flex", "Wrist_ext"]
# agonist (deltoid anterior, triceps, wrist flexors) and antagonist synergies, as in the paper's Fig. 5
W_TRUE = np.array([[0.8, 0.15], [0.1, 0.8], [0.2, 0.7], [0.7, 0.1], [0.6, 0.3], [0.25, 0.5]])


def make_trials(n_trials: int = 18, duration_s: float = 2.0, rate_hz: float = 1000.0, seed: int = 0):
    rng = np.random.default_rng(seed)
    recordings = []
    for k in range(n_trials):
        # antagonist, agonist, antagonist bursts with trial-to-trial jitter and amplitude (2, 4, 7 m)
        jitter = rng.normal(0, 0.05, 3)
        gain = 0.6 + 0.2 * (k // 6)
        C = bump_coefficients(
            int(duration_s * 100), 100.0, [[1.0 + jitter[1]], [0.5 + jitter[0], 1.5 + jitter[2]]], 0.12,
            heights=[[gain], [0.7 * gain, 0.9 * gain]],
        )  # fmt: skip
        A = W_TRUE @ C + 0.02
        recordings.append(raw_emg_from_envelopes(A, 100.0, rate_hz, seed=seed + k + 1, channels=MUSCLES))
    return recordings


def median_times(methods: dict, rounds: int) -> dict:
    """Median wall and CPU time of each method over ``rounds`` rounds, the methods
    interleaved in every round so that load from other processes hits all of them alike."""
    wall = {name: [] for name in methods}
    cpu = {name: [] for name in methods}
    results = {}
    for _ in range(rounds):
        for name, fn in methods.items():
            t, c = time.perf_counter(), time.process_time()
            results[name] = fn()
            cpu[name].append(time.process_time() - c)
            wall[name].append(time.perf_counter() - t)
    return {
        name: (float(np.median(wall[name])), float(np.median(cpu[name])), results[name]) for name in methods
    }


def part_extraction(repeat: int, n: int = 2) -> None:
    from sklearn.decomposition import NMF
    from threadpoolctl import threadpool_limits

    recordings = make_trials()
    ((t_proc, c_proc, envs),) = median_times(
        {"p": lambda: process_trials(recordings, ProcessingSettings())}, repeat
    ).values()
    trials = TrialSet.from_recordings(envs)
    A = trials.data
    print(f"data: {len(recordings)} trials x {len(MUSCLES)} muscles x 2 s at 1 kHz -> A {A.shape} at 100 Hz")
    print(
        "processing (band-pass, rectify, low-pass, resample, peak across trials): "
        f"{1000 * t_proc:.1f} ms wall, {1000 * c_proc:.1f} ms CPU"
    )
    print()
    methods = {}
    for restarts, agree, tol in ((10, 3, 1e-6), (10, 0, 1e-6), (1, 0, 1e-6), (1, 0, 1e-5)):
        methods[f"ours restarts={restarts} agree={agree} tol={tol:g}"] = lambda r=restarts, a=agree, tl=tol: (
            extract_synergies(A, n, restarts=r, agree=a, tol=tl)
        )

    def sk(solver, tol, max_iter):
        def fit():
            m = NMF(n, solver=solver, tol=tol, max_iter=max_iter, random_state=0)
            # One thread, like ours: on a shared machine its threads only wait for cores.
            with warnings.catch_warnings(), threadpool_limits(1):
                warnings.simplefilter("ignore")  # ConvergenceWarning at max_iter: n_iter_ shows it
                Wm = m.fit_transform(A)
            return Wm, m

        return fit

    for solver in ("cd", "mu"):
        for tol, max_iter in ((1e-4, 200), (1e-6, 2000)):
            methods[f"sklearn {solver} tol={tol:g} max_iter={max_iter}"] = sk(solver, tol, max_iter)
    timed = median_times(methods, repeat)
    print(f"{'method':<40} {'VAF':>9} {'wall':>9} {'CPU':>9}  cosines to W put in")
    for name, (t, c, out) in timed.items():
        if name.startswith("ours"):
            v, Wx, extra = out.vaf, out.W, f"iter {out.iterations}, runs {out.restarts_run}"
        else:
            Wm, m = out
            v, Wx, extra = vaf(A, Wm @ m.components_), Wm, f"iter {m.n_iter_}"
        cos = match_synergies(W_TRUE, Wx)[1]
        print(
            f"{name:<40} {100 * v:8.4f}% {1000 * t:6.1f} ms {1000 * c:6.1f} ms  {np.round(cos, 4)}  {extra}"
        )


def part_memory(hours: float = 1.0, channels: int = 16, rate_hz: float = 2000.0) -> None:
    n = int(hours * 3600 * rate_hz)
    print()
    print(f"memory: {hours:g} h x {channels} channels at {rate_hz:g} Hz = {channels * n / 1e6:.1f} M samples")
    data = np.empty((channels, n))
    rng = np.random.default_rng(0)
    for i in range(channels):
        data[i] = rng.standard_normal(n)
        data[i] *= 1e-4
    rec = Recording([f"m{i + 1}" for i in range(channels)], rate_hz, data)
    del data
    print(f"input array: {rec.data.nbytes / 2**30:.2f} GiB (float64, held by the caller)")
    from synergy_addon.synergies.emg import process_emg

    tracemalloc.start()
    t = time.perf_counter()
    env = process_emg(rec)
    dt = time.perf_counter() - t
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux
    print(f"processing: {dt:.1f} s, envelopes {env.data.shape}")
    print(f"peak allocated during processing (tracemalloc): {peak / 2**30:.3f} GiB")
    print(f"process maximum resident size (input included): {rss:.2f} GiB  (target < 2 GB)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--memory", action="store_true", help="also process 1 h of 16 channels at 2 kHz (about a minute)"
    )
    ap.add_argument("--repeat", type=int, default=9, help="rounds of timing, the median is printed (9)")
    args = ap.parse_args()
    part_extraction(args.repeat)
    if args.memory:
        part_memory()


if __name__ == "__main__":
    main()
