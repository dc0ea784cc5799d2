"""Inverse kinematics speed on a 45-marker full-body trial: prints frames per second.

The trial is generated from the skeleton's own forward kinematics (Plug-in
Gait full body plus six medial markers, 10 s at 100 Hz, a smooth whole-body
movement, 1 mm marker noise), so it also prints the joint-angle error. The
target is 500 frames/s or more (a 10 s trial in about 2 s). Timings are of
the machine at the time: run it on a quiet machine to compare; the CPU time
it also prints (with the load average) is steadier on a shared one.

    .venv/bin/python benchmarks/bench_ik.py [--frames 1000] [--repeat 3] [--figures docs/figures]

With ``--figures DIR`` it also fits the two real checks of docs/motion.md
(OpenSim Arm26, pyomeca arm lifting) and draws them into DIR/motion_checks.png.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_ik import arm26_elbow_flexion, full_body_set, smooth_motion, synthetic_markers  # noqa: E402

from synergy_addon.character.skeleton import build_skeleton  # noqa: E402
from synergy_addon.mocap.ik import model_from_skeleton, solve_ik  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--block", type=int, default=8, help="frames solved together per batch")
    parser.add_argument("--figures", help="folder for motion_checks.png (real-data checks)")
    parser.add_argument(
        "--cardan", action="store_true", help="step the shoulders in their Cardan angles (gimbal_free=False)"
    )
    args = parser.parse_args()
    skeleton = build_skeleton()
    model = model_from_skeleton(skeleton)
    marker_set = full_body_set()
    q = smooth_motion(skeleton, args.frames, seed=11)
    rec = synthetic_markers(model, marker_set, q, noise_m=0.001)
    best = best_cpu = np.inf
    for _ in range(args.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        res = solve_ik(rec, marker_set, model, block=args.block, gimbal_free=not args.cardan)
        best, best_cpu = min(best, time.perf_counter() - t0), min(best_cpu, time.process_time() - c0)
    err = np.degrees(np.sqrt(np.mean((res.trajectory.values - q)[model.dof_is_rotation] ** 2)))
    rms = np.mean([r.rms_mm for r in res.residuals])
    print(f"IK: {len(marker_set.markers)} markers, {model.n_dofs} DoF, {args.frames} frames")
    print(f"best of {args.repeat}: {best:.3f} s = {args.frames / best:.0f} frames/s (target >= 500)")
    # on a shared machine the wall time measures the load too: the CPU time of this process is steadier
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"CPU time {best_cpu:.3f} s = {args.frames / best_cpu:.0f} frames per CPU-second "
        f"(load average {load:.1f} on {os.cpu_count()} cores)"
    )
    print(f"joint-angle RMS error {err:.2f} deg, marker residual {rms:.2f} mm (1 mm noise per coordinate)")
    pitch_figures(not args.cardan)
    if args.figures:
        real_data_figure(Path(args.figures))
    return 0


def pitch_figures(gimbal_free: bool) -> None:
    """The GENERATED overhead pitch at 360 Hz (1 mm noise): shoulder flexion's largest jump and error."""
    import warnings
    from dataclasses import replace

    from synergy_addon.errors import SynergyWarning
    from synergy_addon.testing.pitch import generated_pitch

    p = generated_pitch()
    noisy = p.markers.positions + np.random.default_rng(0).normal(0.0, 0.001, p.markers.positions.shape)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        res = solve_ik(
            replace(p.markers, positions=noisy),
            p.marker_set,
            model_from_skeleton(p.skeleton),
            gimbal_free=gimbal_free,
        )
    took = time.perf_counter() - t0
    ours = np.degrees(res.trajectory.coordinate("shoulder_flexion_r"))
    truth = np.degrees(p.truth.coordinate("shoulder_flexion_r"))
    print(
        f"pitch (GENERATED, {p.markers.n_frames} frames at 360 Hz, {p.markers.n_frames / took:.0f} frames/s): "
        f"shoulder flexion max jump {np.max(np.abs(np.diff(ours))):.2f} deg/frame (truth "
        f"{np.max(np.abs(np.diff(truth))):.2f}), max error {np.max(np.abs(ours - truth)):.2f} deg (targets 5, 2)"
    )


def real_data_figure(folder: Path) -> None:
    """Arm26 elbow flexion against OpenSim's IK, and the pyomeca wrist height against the box."""
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from synergy_addon.errors import SynergyWarning
    from synergy_addon.io.c3d import read_c3d
    from synergy_addon.mocap.ik import calibrate
    from synergy_addon.mocap.markers import load_marker_set

    data = Path(__file__).resolve().parents[2] / "shared" / "data"
    res, ref, ours, theirs = arm26_elbow_flexion(data / "opensim_arm26")
    r = np.corrcoef(ours, theirs)[0, 1]
    e = np.sqrt(np.mean((ours - theirs) ** 2))
    print(f"arm26: elbow flexion r = {r:.5f}, RMS error {e:.2f} deg")

    lift = read_c3d(data / "pyomeca_arm_lifting" / "markers_analogs.c3d").markers
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        cal2 = calibrate(lift, load_marker_set("pyomeca_upper_body"))
        res2 = solve_ik(lift, cal2.marker_set, cal2.model)
    wrist = cal2.model.forward(res2.trajectory.values.T)[1][:, cal2.model.body_index("hand_r")]
    box = np.nanmean(
        lift.positions[:, [i for i, n in enumerate(lift.labels) if n.startswith("boite")], 2], axis=1
    )
    arm_res = [x for x in res2.residuals if x.segment in ("humerus_r", "ulna_r", "radius_r", "hand_r")]
    rms2 = float(np.sqrt(np.mean([x.rms_mm**2 for x in arm_res])))
    print(f"pyomeca: arm-marker residual RMS {rms2:.1f} mm (worst {max(x.rms_mm for x in arm_res):.1f} mm)")

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].plot(ref.time_s, theirs, "k-", lw=2, label="OpenSim IK (arm26_InverseKinematics.mot)")
    ax[0].plot(res.trajectory.time_s, ours, "C1--", lw=2, label="this IK (3 markers, arm chain)")
    ax[0].set(xlabel="time (s)", ylabel="elbow flexion (deg)", title=f"Arm26: r = {r:.4f}, RMS {e:.1f} deg")
    ax[0].legend(fontsize=8)
    ax[1].plot(lift.time_s, box, "k-", lw=2, label="box markers (mean height)")
    ax[1].plot(res2.trajectory.time_s, wrist[:, 2], "C0-", lw=2, label="model wrist centre (IK)")
    ax[1].set(xlabel="time (s)", ylabel="height (m)", title=f"pyomeca lift: arm residual RMS {rms2:.1f} mm")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    folder.mkdir(parents=True, exist_ok=True)
    fig.savefig(folder / "motion_checks.png", dpi=110)
    print(f"wrote {folder / 'motion_checks.png'}")


if __name__ == "__main__":
    raise SystemExit(main())
