"""The files of a throw, written like a solve's: atomically into one folder.

Contents (docs/throw.md):

* ``results.json``: ``target_m``, ``landing_point_m``, ``landing_error_m``,
  ``reached``, ``message``, ``release_time_s`` (recording time),
  ``release_time_in_throw_s``, ``release_speed_m_s``,
  ``release_point_m``, ``release_velocity_m_s``, ``synergy_gains``,
  ``synergy_modulation`` (knot times in the throw, s, and each synergy's factor at each knot),
  ``nearest_throw``, ``turn_deg``, ``coefficient_correlation``,
  ``max_activation``, ``angle_excess_deg``, ``recorded_range_deg``, ``plan``
  (for re-simulation), ``ball``, ``options``, ``timings_s``, ``n_rollouts``,
  ``search_log``, ``solve``, ``files``, ``figures``;
* ``motion.csv``: time (s) and every simulated coordinate (degrees for
  rotations, metres for translations, as the column names say);
* ``coefficients.csv``: C(t) of the throw beside the nearest recorded one;
* ``activations.csv``: muscle activations per step;
* ``ball.csv``: the ball centre (m) from the start until it lands, ``held`` 1 until release;
* ``model.xml``: the MuJoCo model with the ball (stepping it with the
  motion's controls replays the throw);
* ``ball_path.png``, ``coefficients.png``;
* ``solve/``: the solve it calibrated, when it calibrated one (the command line).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..report import _clean
from .replay import plan_of

THROW_FORMAT = "synergy-control/throw"


def results_dict(solution, character, solve: str = "") -> dict:
    """The content of a throw's results.json."""
    m = solution.motion
    from dataclasses import asdict

    return _clean(
        {
            "format": THROW_FORMAT,
            "version": 1,
            "target_m": solution.target,
            "landing_point_m": solution.landing_point,
            "landing_error_m": solution.landing_error_m,
            "reached": solution.reached,
            "message": solution.message,
            "release_time_s": solution.release_time_s,
            "release_time_in_throw_s": solution.release_time_s - float(m.time_s[0]),
            "release_speed_m_s": solution.release_speed_m_s,
            "release_point_m": m.release_pos,
            "release_velocity_m_s": m.release_vel,
            "synergy_gains": solution.gains,
            "synergy_modulation": {
                "knot_times_s": solution.knot_times_s,
                "factors": solution.modulation,
            },
            "nearest_throw": {"index": solution.nearest_index, "label": solution.nearest_label},
            "turn_deg": float(np.rad2deg(solution.yaw_rad)),
            "coefficient_correlation": solution.correlation,
            "max_activation": solution.max_activation,
            "angle_excess_deg": dict(zip(m.muscle_dofs, np.rad2deg(solution.angle_excess_rad))),
            "recorded_range_deg": dict(zip(m.muscle_dofs, np.rad2deg(solution.recorded_range_rad))),
            "plan": plan_of(solution).to_dict(),
            "ball": asdict(character.ball),
            "timings_s": solution.timings_s,
            "n_rollouts": solution.n_rollouts,
            "search_log": solution.log,
            "muscles": list(character.muscles.names),
            "solve": solve,
        }
    )


def _csv(path: Path, header: list[str], columns) -> None:
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(header) + "\n")
        np.savetxt(fh, np.column_stack(columns), delimiter=",", fmt="%.9g")


def write_csvs(solution, character, out: Path) -> None:
    """motion.csv, coefficients.csv, activations.csv and ball.csv of a throw."""
    m = solution.motion
    skel = character.skeleton
    header, cols = ["time_s"], [m.time_s]
    for k, d in enumerate(m.dof_names):
        rotation = skel.dof(d).type == "rotation"
        header.append(f"{d} ({'deg' if rotation else 'm'})")
        cols.append(np.rad2deg(m.q[k]) if rotation else m.q[k])
    _csv(out / "motion.csv", header, cols)
    n = m.coefficients.shape[1]
    tc = m.time_s[0] + np.arange(n) / character.rate_hz
    rec = solution.recorded_coefficients
    header = ["time_s"] + [f"recorded:c{i + 1}" for i in range(rec.shape[0])]
    header += [f"throw:c{i + 1}" for i in range(rec.shape[0])]
    _csv(out / "coefficients.csv", header, [tc, *rec, *m.coefficients])
    _csv(out / "activations.csv", ["time_s", *character.muscles.names], [m.time_s, *m.activations])
    t, path, held = ball_path(m)
    _csv(out / "ball.csv", ["time_s", "x_m", "y_m", "z_m", "held"], [t, *path.T, held])


def ball_path(motion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time (s), ball centre (n, 3) m and held flag (n,) from the start until the landing."""
    r = motion.release_step
    t = np.concatenate([motion.time_s[: r + 1], motion.time_s[r] + motion.flight_time_s[1:]])
    path = np.vstack([motion.ball[: r + 1], motion.flight[1:]])
    held = np.concatenate([np.ones(r + 1), np.zeros(motion.flight.shape[0] - 1)])
    return t, path, held


def write_figures(solution, character, out: Path) -> list[str]:
    """ball_path.png (side and top views) and coefficients.png (C(t) beside the recorded ones)."""
    from ..plots import _figure

    m = solution.motion
    _, path, held = ball_path(m)
    pivot = character.pivot(solution.nearest_index)
    fig = _figure(9.0, 3.6)
    side, top = fig.subplots(1, 2)
    horiz = np.hypot(path[:, 0] - pivot[0], path[:, 1] - pivot[1])
    tgt = solution.target
    side.plot(horiz[held > 0], path[held > 0, 2], color="0.5", label="in the hand")
    side.plot(horiz[held == 0], path[held == 0, 2], color="C0", label="flight")
    side.plot([np.hypot(*(tgt[:2] - pivot[:2]))], [tgt[2]], "rx", ms=10, label="target")
    side.set_xlabel("distance from the thrower (m)")
    side.set_ylabel("height (m)")
    side.set_aspect("equal", adjustable="datalim")
    side.legend(fontsize=8)
    top.plot(path[:, 0], path[:, 1], color="C0")
    top.plot([tgt[0]], [tgt[1]], "rx", ms=10)
    top.plot([solution.landing_point[0]], [solution.landing_point[1]], "o", mfc="none", color="C1")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_aspect("equal", adjustable="datalim")
    fig.suptitle(f"Ball path: lands {100 * solution.landing_error_m:.1f} cm from the target")
    fig.tight_layout()
    fig.savefig(os.fspath(out / "ball_path.png"))

    fig = _figure(7.0, 4.0)
    n_syn = m.coefficients.shape[0]
    axes = fig.subplots(n_syn, 1, sharex=True, squeeze=False)[:, 0]
    rate = character.rate_hz
    for i, ax in enumerate(axes):
        for th in character.throws:
            c = th.coefficients[i]
            ax.plot(np.arange(c.size) / rate, c, color="0.85", lw=0.8)
        rec = solution.recorded_coefficients[i]
        ax.plot(np.arange(rec.size) / rate, rec, color="0.3", label=f"recorded ({solution.nearest_label})")
        ax.plot(np.arange(rec.size) / rate, m.coefficients[i], color=f"C{i}", label="throw")
        ax.set_ylabel(f"c{i + 1}")
        ax.legend(fontsize=8)
    axes[-1].set_xlabel("time in the throw (s)")
    fig.suptitle("C(t) of the throw beside the recorded throws (grey)")
    fig.tight_layout()
    fig.savefig(os.fspath(out / "coefficients.png"))
    return ["ball_path.png", "coefficients.png"]


def write_throw(
    solution, character, out_dir, *, overwrite: bool = False, plots: bool = True, solve: str = "", extra=None
) -> Path:
    """Write a throw's files into ``out_dir`` atomically (:class:`~synergy_addon.outputs.OutputFolder`).

    ``extra(folder)``, when given, writes more into the temporary folder
    before it is moved into place (the command line's ``solve/``).
    """
    from ..outputs import OutputFolder

    with OutputFolder(out_dir, existing="replace" if overwrite else "refuse") as folder:
        tmp = folder.tmp
        payload = results_dict(solution, character, solve)
        write_csvs(solution, character, tmp)
        (tmp / "model.xml").write_text(
            character.scene(solution.nearest_index, solution.yaw_rad).xml, encoding="utf-8"
        )
        if plots:
            payload["figures"] = write_figures(solution, character, tmp)
        if extra is not None:
            extra(tmp)
        payload["files"] = sorted(p.name for p in tmp.iterdir()) + ["results.json"]
        (tmp / "results.json").write_text(json.dumps(payload, indent=1) + "\n", encoding="utf-8")
    return folder.path


def read_throw(folder) -> tuple[dict, np.ndarray]:
    """A throw folder's results.json and its C(t) ``(N, n)`` (the ``throw:`` columns of coefficients.csv)."""
    folder = Path(folder)
    res_path, coef_path = folder / "results.json", folder / "coefficients.csv"
    if not res_path.is_file() or not coef_path.is_file():
        raise InputError("not a throw's folder (results.json and coefficients.csv are needed)", path=folder)
    res = json.loads(res_path.read_text(encoding="utf-8"))
    if res.get("format") != THROW_FORMAT:
        raise InputError("results.json is not a throw's (format)", path=res_path)
    header = coef_path.read_text(encoding="utf-8").splitlines()[0].split(",")
    table = np.loadtxt(coef_path, delimiter=",", skiprows=1, ndmin=2).T
    rows = [i for i, h in enumerate(header) if h.startswith("throw:")]
    return res, table[rows]
