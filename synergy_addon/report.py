"""The files of a solve: results.json, CSVs, the MJCF and figures like the paper's.

:func:`write_results(result, out_dir)` writes everything into a temporary
folder beside ``out_dir`` and renames it into place at the end, so a failure
leaves either the previous folder or nothing, never half a folder.

Contents of ``out_dir``:

* ``results.json``: ``r2`` (stage -> DoF -> r^2), ``paper_r2`` (Tables 1 and
  2), ``vaf``, ``vaf_curve``, ``synergies`` (``muscles``, ``channels``,
  ``W``), ``parameters`` (muscle -> ``F_o``, ``l_mr``, ``r``, ``qr``: the
  optimised values, with ``initial`` and ``optimised`` tables beside),
  ``timings_s`` (stage -> seconds), ``cross_correlation`` (peak r and lag
  per synergy), the trials, notes and the config; ``r2_validation`` (stage ->
  DoF -> one r^2 per validation throw) with ``validation`` (the calibrated
  and validated throws' labels and a min/median summary), ``stage_status``
  (stage -> status "converged"/"budget"/"stalled"/"diverged", message,
  simulations, seconds, cost per iteration) and ``joint_parameters`` (DoF ->
  passive damping, stiffness, spring angle with their initial values);
* ``q.csv``: time (s), the recorded q_d and each stage's q of the muscle DoF
  (degrees, as the column names say);
* ``coefficients.csv``: C(t) before (recorded) and after stage 3;
* ``activations_<stage>.csv``: muscle activations of each stage;
* ``coefficients_all.csv``: C over the concatenated trials;
* ``model.xml`` (MJCF with the final parameters), ``controls.csv`` (its
  actuator controls per step) and ``initial_state.csv`` (its joints' qpos and
  qvel at the start): stepping plain MuJoCo from that state with those
  controls replays the last stage;
* ``config.toml``: the config of the solve;
* PNG figures: ``fig05_synergies.png`` ... ``fig11_cross_correlation.png``
  and ``vaf_curve.png`` (matplotlib, imported only here, Agg canvas).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .config import dump_config
from .logs import get_logger
from .outputs import OutputFolder

log = get_logger(__name__)

RESULTS_FORMAT = "synergy-control/results"
RESULTS_VERSION = 1


def _clean(value: Any) -> Any:
    """JSON-safe copy: arrays to lists, NaN/inf to None."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, np.generic):
        return _clean(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Path):
        return value.as_posix()
    return value


def results_dict(result) -> dict[str, Any]:
    """The content of results.json as a dictionary."""
    from .solve.result import PAPER_R2

    params = {}
    for m in result.muscles:
        ini = result.initial_parameters[m]
        opt = result.parameters[m]
        params[m] = {
            **{k: float(v) for k, v in opt.items()},
            "initial": {k: float(v) for k, v in ini.items()},
            "optimised": {k: float(v) for k, v in opt.items()},
            "units": {"F_o": "N", "l_mr": "m", "r": "m", "qr": "rad"},
        }
    xc = {}
    for i, s in enumerate(result.cross_correlation.get("synergies", [])):
        xc[f"c{i + 1}"] = {"peak_r": s["peak_r"], "peak_lag_s": s["peak_lag_s"]}
    stage_notes = {name: list(s.notes) for name, s in result.stages.items() if s.notes}
    return _clean(
        {
            "format": RESULTS_FORMAT,
            "version": RESULTS_VERSION,
            "r2": result.r2,
            "paper_r2": PAPER_R2,
            "vaf": result.vaf,
            "vaf_per_muscle": dict(zip(result.muscles, np.asarray(result.vaf_per_muscle).tolist())),
            "vaf_curve": result.vaf_curve,
            "n_synergies": result.n_synergies,
            "n_suggested": result.n_suggested,
            "synergies": {"muscles": result.muscles, "channels": result.channels, "W": result.W},
            "parameters": params,
            "timings_s": result.timings_s,
            "dofs": result.dofs,
            "trials": {
                "labels": result.trial_labels,
                "boundaries": result.trial_boundaries,
                "replayed": result.config.trials.replay,
                "replay_window_s": list(result.replay_window_s),
                "envelope_rate_hz": result.envelope_rate_hz,
            },
            "r2_validation": result.r2_validation,
            "validation": {
                "calibrated": result.calibration_labels,
                "validated": result.validation_labels,
                "summary": validation_summary(result.r2_validation),
            },
            "stage_status": result.stage_status,
            "joint_parameters": {
                d: {
                    **{k: float(v) for k, v in values.items()},
                    "initial": dict(result.initial_joint_parameters.get(d, {})),
                    "units": {"damping": "N m s/rad", "stiffness": "N m/rad", "spring_angle": "rad"},
                }
                for d, values in result.joint_parameters.items()
            },
            "activation_dynamics": {
                **{k: float(v) for k, v in result.activation.items()},
                "initial": {k: float(v) for k, v in result.initial_activation.items()},
                "model": "eq. 6 (first order, activation and deactivation) between W C(t) and the muscles",
            }
            if result.activation
            else None,
            "cross_correlation": xc,
            "comparisons": result.comparisons,
            "notes": result.notes,
            "stage_notes": stage_notes,
            "inputs": {
                "emg": result.config.emg.file,
                "motion": result.config.motion.file,
                "config": result.config.source,
            },
        }
    )


def validation_summary(r2_validation: dict[str, dict[str, list[float]]]) -> dict[str, dict[str, dict]]:
    """stage -> DoF -> {min, median, n} of the validation r^2 (NaN where a throw blew up)."""
    out: dict[str, dict[str, dict]] = {}
    for stage, per_dof in r2_validation.items():
        out[stage] = {}
        for d, values in per_dof.items():
            v = np.asarray(values, dtype=float)
            finite = v[np.isfinite(v)]
            out[stage][d] = {
                "min": float(v.min()) if v.size and finite.size == v.size else float("nan"),
                "median": float(np.median(finite)) if finite.size else float("nan"),
                "n": int(v.size),
            }
    return out


def _csv(path: Path, header: list[str], columns: list[np.ndarray]) -> None:
    table = np.column_stack(columns)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(header) + "\n")
        np.savetxt(fh, table, delimiter=",", fmt="%.9g")


def _write_csvs(result, out: Path) -> None:
    t = result.target_time_s
    header, cols = ["time_s"], [t]
    for k, d in enumerate(result.dofs):
        header.append(f"q_d:{d} (deg)")
        cols.append(np.rad2deg(result.target[k]))
    for name, s in result.stages.items():
        for k, d in enumerate(result.dofs):
            header.append(f"{name}:{d} (deg)")
            cols.append(np.rad2deg(s.q[k, : t.size]))
    _csv(out / "q.csv", header, cols)

    rate = result.envelope_rate_hz
    n = result.coefficients.shape[1]
    tc = result.replay_window_s[0] + np.arange(n) / rate
    header, cols = ["time_s"], [tc]
    for i in range(result.coefficients.shape[0]):
        header.append(f"recorded:c{i + 1}")
        cols.append(result.coefficients[i])
    if "coefficients" in result.stages:
        s = result.stages["coefficients"]
        if s.raw_coefficients is not None:
            for i in range(s.raw_coefficients.shape[0]):
                header.append(f"optimised_unfiltered:c{i + 1}")
                cols.append(_fit(s.raw_coefficients[i], n))
        for i in range(s.coefficients.shape[0]):
            header.append(f"optimised:c{i + 1}")
            cols.append(_fit(s.coefficients[i], n))
    _csv(out / "coefficients.csv", header, cols)

    T = result.C_all.shape[1]
    _csv(
        out / "coefficients_all.csv",
        ["time_s"] + [f"c{i + 1}" for i in range(result.C_all.shape[0])],
        [np.arange(T) / rate] + list(result.C_all),
    )
    for name, s in result.stages.items():
        _csv(out / f"activations_{name}.csv", ["time_s", *result.muscles], [s.time_s, *s.activations])


def _fit(x: np.ndarray, n: int) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.size >= n:
        return x[:n]
    return np.concatenate([x, np.full(n - x.size, x[-1])])


def _write_model(result, out: Path) -> None:
    if result.mjcf:
        (out / "model.xml").write_text(result.mjcf, encoding="utf-8")
    last = None
    for name in ("coefficients", "parameters", "raw"):
        if name in result.stages and result.stages[name].controls is not None:
            last = result.stages[name]
            break
    if result.initial_qpos is not None and result.model_dofs:
        # the joints of model.xml in order, with the state every stage starts from
        with open(out / "initial_state.csv", "w", encoding="utf-8", newline="\n") as fh:
            fh.write("joint,qpos,qvel\n")
            for name, p, v in zip(result.model_dofs, result.initial_qpos, result.initial_qvel):
                fh.write(f"{name},{p:.17g},{v:.17g}\n")
    if last is not None and result.actuator_names:
        c = np.asarray(last.controls)
        t = last.time_s[: c.shape[0]]
        _csv(out / "controls.csv", ["time_s", *result.actuator_names], [t, *c[: t.size].T])


# ------------------------------------------------------------------------------ figures


def _figure(width_in: float, height_in: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _plot_motion(result, stage: str, path: Path, title: str) -> None:
    s = result.stages[stage]
    n = len(result.dofs)
    fig = _figure(7.0, 2.0 * n + 0.6)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    t = result.target_time_s - result.target_time_s[0]
    for k, (ax, d) in enumerate(zip(axes, result.dofs)):
        ax.plot(t, np.rad2deg(result.target[k]), "k", lw=1.5, label="recorded q_d")
        ax.plot(
            t,
            np.rad2deg(s.q[k, : t.size]),
            "C3",
            lw=1.2,
            label=f"simulated q (r² = {s.r2.get(d, float('nan')):.3f})",
        )
        ax.set_ylabel(f"{d}\n(deg)")
        ax.legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("time in the replayed throw (s)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(os.fspath(path))


def _plot_coefficients_before_after(result, path: Path) -> None:
    s = result.stages["coefficients"]
    N = result.coefficients.shape[0]
    rate = result.envelope_rate_hz
    fig = _figure(7.0, 1.8 * N + 0.6)
    axes = fig.subplots(N, 1, sharex=True, squeeze=False)[:, 0]
    for i, ax in enumerate(axes):
        t = np.arange(result.coefficients.shape[1]) / rate
        ax.plot(t, result.coefficients[i], "k", lw=1.5, label="recorded")
        t2 = np.arange(s.coefficients.shape[1]) / rate
        ax.plot(t2, s.coefficients[i], f"C{i}", lw=1.2, label="optimised and filtered")
        ax.set_ylabel(f"c{i + 1}")
        ax.legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("time in the replayed throw (s)")
    fig.suptitle("C(t) before and after optimisation and filtering (paper, Fig. 10)")
    fig.tight_layout()
    fig.savefig(os.fspath(path))


def _plot_cross_correlation(xcorr: dict, path: Path, title: str) -> None:
    syn = xcorr.get("synergies", [])
    fig = _figure(6.0, 3.0)
    ax = fig.subplots()
    for i, s in enumerate(syn):
        ax.plot(
            s["lags_s"],
            s["r"],
            f"C{i}",
            label=f"c{i + 1} (peak {s['peak_r']:.2f} at {s['peak_lag_s']:+.2f} s)",
        )
    ax.axvline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("lag (s)")
    ax.set_ylabel("normalised cross-correlation")
    ax.legend(loc="best", fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(os.fspath(path))


def _plot_vaf(curve: list[float], n: int, path: Path, threshold: float) -> None:
    fig = _figure(5.0, 3.0)
    ax = fig.subplots()
    x = np.arange(1, len(curve) + 1)
    ax.plot(x, 100 * np.asarray(curve), "o-k")
    ax.axhline(100 * threshold, color="C3", lw=0.8, ls="--", label=f"threshold {100 * threshold:g}%")
    ax.plot([n], [100 * curve[n - 1]], "o", color="C0", ms=10, mfc="none", label=f"N = {n}")
    ax.set_xlabel("number of synergies N")
    ax.set_ylabel("VAF (%)")
    ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    fig.savefig(os.fspath(path))


def write_figures(result, out: Path) -> list[str]:
    """PNG figures like the paper's Figures 5 to 11 (12 when a 5-synergy comparison ran)."""
    from .plots import plot_coefficients, plot_synergies

    written = []
    plot_synergies(
        result.W, result.muscles, out / "fig05_synergies.png", title="Extracted synergies W (paper, Fig. 5)"
    )
    written.append("fig05_synergies.png")
    plot_coefficients(
        result.C_all,
        result.envelope_rate_hz,
        out / "fig06_coefficients.png",
        boundaries=list(result.trial_boundaries),
        title="Combination coefficients C(t) of the concatenated trials (paper, Fig. 6)",
    )
    written.append("fig06_coefficients.png")
    figs = {
        "raw": ("fig07_raw.png", "Synergy-driven motion with uncertain muscle parameters (paper, Fig. 7)"),
        "parameters": (
            "fig08_parameters.png",
            "Synergy-driven motion with optimised muscle parameters (paper, Fig. 8)",
        ),
        "coefficients": (
            "fig09_coefficients_motion.png",
            "Motion after C(t) optimisation and filtering (paper, Fig. 9)",
        ),
    }
    for stage, (name, title) in figs.items():
        if stage in result.stages:
            _plot_motion(result, stage, out / name, title)
            written.append(name)
    if "coefficients" in result.stages:
        _plot_coefficients_before_after(result, out / "fig10_coefficients_before_after.png")
        written.append("fig10_coefficients_before_after.png")
    if result.cross_correlation:
        _plot_cross_correlation(
            result.cross_correlation,
            out / "fig11_cross_correlation.png",
            f"Recorded vs optimised C(t), {result.n_synergies}-synergy model (paper, Fig. 11)",
        )
        written.append("fig11_cross_correlation.png")
    for n, comp in sorted(result.comparisons.items()):
        if comp.get("cross_correlation"):
            _plot_cross_correlation(
                comp["cross_correlation"],
                out / f"fig12_cross_correlation_{n}.png",
                f"Recorded vs optimised C(t), {n}-synergy model (paper, Fig. 12)",
            )
            written.append(f"fig12_cross_correlation_{n}.png")
    _plot_vaf(result.vaf_curve, result.n_synergies, out / "vaf_curve.png", result.config.synergies.threshold)
    written.append("vaf_curve.png")
    return written


# ------------------------------------------------------------------------------ writing


# What a solve writes, at most (CSVs, model, figures), for the free-space check, bytes.
RESULT_BYTES = 32 * 1024**2


def write_results(
    result, out_dir: str | os.PathLike, *, overwrite: bool | None = None, plots: bool | None = None
) -> Path:
    """Write the result files into ``out_dir`` atomically; returns the folder.

    An existing non-empty ``out_dir`` is replaced only with ``overwrite``
    (default: the config's ``[output] overwrite``), and then only the files
    this tool wrote there are replaced; otherwise an :class:`OutputError`
    says so before anything is written.
    """
    overwrite = result.config.output.overwrite if overwrite is None else overwrite
    plots = result.config.output.plots if plots is None else plots
    # files this tool wrote there before are replaced; any other file is left alone (outputs.OutputFolder)
    with OutputFolder(
        out_dir, existing="replace" if overwrite else "refuse", need_bytes=RESULT_BYTES
    ) as folder:
        tmp = folder.tmp
        payload = results_dict(result)
        payload["files"] = []
        _write_csvs(result, tmp)
        _write_model(result, tmp)
        base = result.config.source.parent if result.config.source is not None else None
        (tmp / "config.toml").write_text(dump_config(result.config, relative_to=base), encoding="utf-8")
        if plots:
            payload["figures"] = write_figures(result, tmp)
        payload["files"] = sorted(p.name for p in tmp.iterdir()) + ["results.json"]
        (tmp / "results.json").write_text(json.dumps(payload, indent=1) + "\n", encoding="utf-8")
    log.info("results written to %s (%d files)", folder.path, len(payload["files"]))
    return folder.path


def r2_table(result) -> str:
    """The r^2 table of a solve beside the paper's (2-synergy model), as text."""
    from .solve.result import PAPER_R2

    paper = PAPER_R2["2-synergy"]
    names = {"parameters": "after parameters", "coefficients": "after C(t)", "raw": "raw synergies"}
    lines = [f"{'stage':<18}{'DoF':<22}{'r^2':>9}{'paper':>9}"]
    for stage, s in result.stages.items():
        for d in result.dofs:
            value = s.r2.get(d, float("nan"))
            ref = paper.get(stage, {}).get(d)
            ref_txt = "" if stage not in paper else ("neg." if ref is None else f"{ref:.4f}")
            lines.append(f"{names.get(stage, stage):<18}{d:<22}{value:>9.4f}{ref_txt:>9}")
    for n, comp in getattr(result, "comparisons", {}).items():
        ref_model = PAPER_R2.get(f"{n}-synergy", {})
        for stage, r2 in comp.get("r2", {}).items():
            for d in result.dofs:
                ref = ref_model.get(stage, {}).get(d)
                ref_txt = "" if stage not in ref_model else ("neg." if ref is None else f"{ref:.4f}")
                label = f"{n} syn: {names.get(stage, stage).replace('after ', '')}"
                lines.append(f"{label:<18}{d:<22}{r2.get(d, float('nan')):>9.4f}{ref_txt:>9}")
    lines += _validation_lines(result, names)
    return "\n".join(lines)


def _validation_lines(result, names: dict[str, str]) -> list[str]:
    """Median and minimum r^2 over the validation throws, per stage and DoF, and each stage's status."""
    validation = getattr(result, "r2_validation", {}) or {}
    n = len(getattr(result, "validation_labels", []))
    if not validation or not n:
        lines = ["validation: none (no window is left out of the calibration)"] if validation else []
    else:
        lines = [f"validation on {n} throw(s) not calibrated (median / min):"]
        for stage, row in validation_summary(validation).items():
            for d, v in row.items():
                lines.append(f"{names.get(stage, stage):<18}{d:<22}{v['median']:>9.4f}{v['min']:>9.4f}")
    for stage, status in getattr(result, "stage_status", {}).items():
        lines.append(f"{stage}: {status['status']} ({status['message']})")
    return lines
