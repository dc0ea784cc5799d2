"""``synergy report batch DIR``: figures across the sessions of a batch.

Reads ``DIR/batch.csv`` and each finished session's ``results.json`` and
writes, into ``DIR/report/`` (or another folder):

* ``r2_per_dof.png``: r^2 of every session per DoF, one panel per stage
  (the median as a bar; the paper's Tables 1 and 2 look at the same);
* ``vaf_curves.png``: the VAF curve of every session against N with the
  threshold;
* ``synergy_similarity.png`` and ``synergy_similarity.csv``: for sessions
  with the same N and muscles, the mean cosine between their synergies
  after optimal matching (Hungarian method,
  :func:`synergy_addon.synergies.nmf.match_synergies`), session against
  session. 1 means the same synergies; across subjects it measures how
  shared their synergies are.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..outputs import OutputFolder
from .table import read_table

STAGE_ORDER = ("raw", "parameters", "coefficients")
REPORT_FILES = ("r2_per_dof.png", "vaf_curves.png", "synergy_similarity.png", "synergy_similarity.csv")


def load_sessions(batch_dir: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The table rows and the results.json of each ok session (with its name under "session")."""
    table = batch_dir / "batch.csv"
    if not table.is_file():
        raise InputError("no batch.csv: this is not a batch folder (run synergy batch first)", path=batch_dir)
    rows = read_table(table)
    sessions = []
    for name in dict.fromkeys(r["session"] for r in rows if r["status"] == "ok"):
        path = batch_dir / "sessions" / name / "results.json"
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise InputError(
                "the session is in batch.csv but its results.json is missing or unreadable; run the batch again",
                path=path,
            ) from None
        sessions.append({"session": name, **doc})
    return rows, sessions


def similarity(sessions: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Groups of sessions with the same N and muscles, each with its matrix of mean matched cosines.

    Returns ``[{"n", "muscles", "names", "cosine" (k x k), "pairs": [(a, b, cosines)]}]``.
    """
    from ..synergies.nmf import match_synergies

    groups: dict[tuple, list[dict]] = {}
    for s in sessions:
        syn = s.get("synergies") or {}
        W = np.asarray(syn.get("W") or [], dtype=float)
        if W.ndim == 2 and W.size:
            groups.setdefault((W.shape[1], tuple(syn.get("muscles") or [])), []).append(
                {"name": s["session"], "W": W}
            )
    out = []
    for (n, muscles), members in sorted(groups.items()):
        k = len(members)
        cos = np.eye(k)
        pairs = []
        for i in range(k):
            for j in range(i + 1, k):
                _, c = match_synergies(members[i]["W"], members[j]["W"])
                cos[i, j] = cos[j, i] = float(np.mean(c))
                pairs.append((members[i]["name"], members[j]["name"], [float(x) for x in c]))
        out.append({"n": n, "muscles": list(muscles), "names": [m["name"] for m in members], "cosine": cos,
                    "pairs": pairs})  # fmt: skip
    return out


def _write_similarity_csv(groups: list[dict], path: Path) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["n", "session_a", "session_b", "mean_cosine", "min_cosine", "cosines"])
        for g in groups:
            for a, b, c in g["pairs"]:
                w.writerow(
                    [
                        g["n"],
                        a,
                        b,
                        repr(float(np.mean(c))),
                        repr(float(np.min(c))),
                        " ".join(f"{x:.6f}" for x in c),
                    ]
                )


def _plot_r2(rows: list[dict], path: Path) -> None:
    from ..plots import _figure

    ok = [r for r in rows if r["status"] == "ok" and math.isfinite(r["r2"])]
    stages = sorted({r["stage"] for r in ok}, key=lambda s: (STAGE_ORDER + (s,)).index(s))
    dofs = list(dict.fromkeys(r["dof"] for r in ok))
    fig = _figure(max(4.5, 1.6 * len(dofs) + 1.5), 2.6 * max(len(stages), 1) + 0.6)
    axes = fig.subplots(max(len(stages), 1), 1, squeeze=False)[:, 0]
    rng = np.random.default_rng(0)  # jitter only, seeded so the figure is the same each time
    for ax, stage in zip(axes, stages):
        for i, dof in enumerate(dofs):
            v = np.array([r["r2"] for r in ok if r["stage"] == stage and r["dof"] == dof])
            if v.size:
                ax.bar(i, np.median(v), width=0.6, color="0.85", edgecolor="0.5")
                ax.plot(i + rng.uniform(-0.2, 0.2, v.size), v, "o", ms=3, color=f"C{i}")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_ylim(min(-0.1, min((r["r2"] for r in ok if r["stage"] == stage), default=0) - 0.05), 1.0)
        ax.set_ylabel("r$^2$")
        ax.set_title(f"{stage}: r$^2$ per DoF across sessions (bar: median)", fontsize=9)
        ax.set_xticks(range(len(dofs)))
        ax.set_xticklabels(dofs, fontsize=8)
    fig.tight_layout()
    fig.savefig(os.fspath(path))


def _plot_vaf(sessions: list[dict], path: Path) -> None:
    from ..plots import _figure

    fig = _figure(6.0, 4.0)
    ax = fig.subplots()
    thresholds = set()
    for i, s in enumerate(sessions):
        curve = [v for v in (s.get("vaf_curve") or []) if v is not None]
        ax.plot(np.arange(1, len(curve) + 1), 100 * np.asarray(curve), "-o", ms=3, lw=1, color=f"C{i % 10}",
                label=s["session"] if len(sessions) <= 12 else None)  # fmt: skip
        thresholds.add(float((s.get("config") or {}).get("synergies", {}).get("threshold", 0.9)))
    for t in sorted(thresholds):
        ax.axhline(100 * t, color="0.5", ls="--", lw=0.8)
    ax.set_xlabel("number of synergies N")
    ax.set_ylabel("VAF (%)")
    ax.set_title(f"VAF curves of {len(sessions)} sessions (dashed: threshold)", fontsize=9)
    if 0 < len(sessions) <= 12:
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(os.fspath(path))


def _plot_similarity(groups: list[dict], path: Path) -> None:
    from ..plots import _figure

    shown = [g for g in groups if len(g["names"]) > 1] or groups
    fig = _figure(4.2 * max(len(shown), 1), 4.0)
    axes = fig.subplots(1, max(len(shown), 1), squeeze=False)[0]
    for ax, g in zip(axes, shown):
        k = len(g["names"])
        im = ax.imshow(g["cosine"], vmin=0.0, vmax=1.0, cmap="viridis")
        ax.set_xticks(range(k))
        ax.set_yticks(range(k))
        ax.set_xticklabels(g["names"], rotation=90, fontsize=6)
        ax.set_yticklabels(g["names"], fontsize=6)
        if k <= 10:
            for i in range(k):
                for j in range(k):
                    ax.text(j, i, f"{g['cosine'][i, j]:.2f}", ha="center", va="center", fontsize=6,
                            color="k" if g["cosine"][i, j] > 0.6 else "w")  # fmt: skip
        ax.set_title(f"N = {g['n']}: mean cosine after matching", fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.tight_layout()
    fig.savefig(os.fspath(path))


def write_batch_report(batch_dir: str | os.PathLike, out_dir: str | os.PathLike | None = None) -> list[Path]:
    """Write the batch figures and the similarity table into ``out_dir`` (default ``DIR/report``); returns them."""
    batch_dir = Path(batch_dir).expanduser().resolve()
    out = Path(out_dir).expanduser().resolve() if out_dir else batch_dir / "report"
    rows, sessions = load_sessions(batch_dir)
    if not sessions:
        raise InputError(
            "no session of the batch finished; there is nothing to summarise", path=batch_dir / "batch.csv"
        )
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise InputError("the batch figures need matplotlib: pip install 'synergy-control[plots]'") from None
    groups = similarity(sessions)
    # files of an earlier report are replaced, anything else in the folder is left alone
    with OutputFolder(out, existing="replace", command=f"synergy report batch {batch_dir}") as folder:
        _plot_r2(rows, folder.tmp / "r2_per_dof.png")
        _plot_vaf(sessions, folder.tmp / "vaf_curves.png")
        _plot_similarity(groups, folder.tmp / "synergy_similarity.png")
        _write_similarity_csv(groups, folder.tmp / "synergy_similarity.csv")
    return sorted(out / name for name in REPORT_FILES)
