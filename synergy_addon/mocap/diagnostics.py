"""What a motion fit is worth: unobserved DoF, marker residuals, DoF at their limits.

A marker fit that leaves a muscle-driven DoF without any marker, fits a marker
tens of millimetres off, or parks a joint on its limit for much of the trial
still yields a trajectory; these checks say so instead of letting it pass:

* :func:`check_observed`: every required (muscle-driven) DoF must be observed
  (a marker on its segment or below it, or a mapped BVH bone); otherwise an
  :class:`InputError`, or with ``allow_missing`` a console warning;
* :func:`summarise_fit`: per-marker residuals above ``residual_mm`` (default
  20 mm RMS) and DoF on a joint limit in more than ``limit_fraction`` of the
  frames (default 10 %) become warnings, gathered in a :class:`FitSummary`
  that prints on one screen (:meth:`FitSummary.text`) and that the Blender
  panel shows (:meth:`FitSummary.as_dict`).

Units: radians in the trajectory, millimetres in residuals.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ..character.skeleton import MUSCLE_DOFS
from ..errors import InputError, SynergyWarning
from ..logs import get_logger

log = get_logger(__name__)

RESIDUAL_WARN_MM = 20.0
LIMIT_WARN_FRACTION = 0.10
# a DoF within this of a bound counts as sitting on it (rad, 0.5 deg)
_AT_LIMIT_RAD = np.deg2rad(0.5)


@dataclass
class FitSummary:
    """The diagnostics of one motion read, for the console and the Blender panel.

    Attributes:
        source: the motion file; kind: ``"markers"``, ``"bvh"`` or ``"coordinates"``.
        n_frames, rate_hz: the trial (Hz).
        marker_set: template name (marker input), or "".
        marker_rms_mm: RMS residual over the weighted markers and frames (mm, NaN if none).
        calibration_rms_mm: residual of the calibration (mm, NaN if none).
        residual_warnings: (marker, RMS mm) of markers above the threshold.
        limit_warnings: (DoF, fraction of frames, "lower"/"upper") of DoF on a limit.
        unobserved: required DoF no marker or bone observes (left at 0).
        undriven: other DoF held at 0.
        down_weighted: (marker, weight, why) of markers fitted below full weight (0 < weight < 1),
            e.g. the head and acromion markers of a segment welded to its parent (no neck or
            shoulder-girdle DoF in the model); their residuals are expected to be larger.
        notes: further sentences (gaps filled, markers left out, ...).
    """

    source: str
    kind: str
    n_frames: int
    rate_hz: float
    marker_set: str = ""
    marker_rms_mm: float = float("nan")
    calibration_rms_mm: float = float("nan")
    residual_warnings: list[tuple[str, float]] = field(default_factory=list)
    limit_warnings: list[tuple[str, float, str]] = field(default_factory=list)
    unobserved: list[str] = field(default_factory=list)
    undriven: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    down_weighted: list[tuple[str, float, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when no check raised a warning."""
        return not (self.residual_warnings or self.limit_warnings or self.unobserved)

    def warnings(self) -> list[str]:
        """One sentence per warning, as printed and as the panel lists them."""
        out = (
            [f"muscle-driven DoF not observed, left at 0: {', '.join(self.unobserved)}"]
            if self.unobserved
            else []
        )
        low = {m: (wt, why) for m, wt, why in self.down_weighted}
        out += [
            f"marker {m}: residual {rms:.0f} mm RMS (above {RESIDUAL_WARN_MM:.0f} mm); "
            + (
                f"it is fitted at weight {low[m][0]:g} ({low[m][1]}), check its label and template offset"
                if m in low
                else "check its label and template offset, or lower its weight"
            )
            for m, rms in self.residual_warnings
        ]
        out += [
            f"{d} sits on its {side} limit in {frac:.0%} of the frames; check the marker set or the joint range"
            for d, frac, side in self.limit_warnings
        ]
        return out

    def text(self) -> str:
        """The one-screen console summary."""
        head = f"{self.source}: {self.n_frames} frames at {self.rate_hz:.1f} Hz"
        if self.kind == "markers":
            head += (
                f", marker set '{self.marker_set}', marker RMS {self.marker_rms_mm:.1f} mm "
                f"(calibration {self.calibration_rms_mm:.1f} mm)"
            )
        lines = [head, "fit: OK" if self.ok else f"fit: {len(self.warnings())} warning(s)"]
        lines += [f"  warning: {w}" for w in self.warnings()[:12]]
        if len(self.warnings()) > 12:
            lines.append(f"  ... and {len(self.warnings()) - 12} more")
        if self.undriven:
            lines.append(f"  held at 0 (no marker or bone): {', '.join(self.undriven)}")
        if self.down_weighted:
            lines.append(
                "  down-weighted: " + "; ".join(f"{m} {wt:g} ({why})" for m, wt, why in self.down_weighted)
            )
        lines += [f"  note: {n}" for n in self.notes[:6]]
        if len(self.notes) > 6:
            lines.append(f"  ... and {len(self.notes) - 6} more notes")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        """Plain data (str, float, lists) for the Blender panel and results files."""
        return {
            "source": self.source,
            "kind": self.kind,
            "n_frames": self.n_frames,
            "rate_hz": self.rate_hz,
            "marker_set": self.marker_set,
            "marker_rms_mm": self.marker_rms_mm,
            "calibration_rms_mm": self.calibration_rms_mm,
            "ok": self.ok,
            "warnings": self.warnings(),
            "residual_warnings": [list(r) for r in self.residual_warnings],
            "limit_warnings": [list(r) for r in self.limit_warnings],
            "unobserved": list(self.unobserved),
            "undriven": list(self.undriven),
            "down_weighted": [list(r) for r in self.down_weighted],
            "notes": list(self.notes),
        }


def check_observed(
    observed: set[str] | list[str],
    present: list[str],
    *,
    required: tuple[str, ...] = MUSCLE_DOFS,
    allow_missing: bool = False,
    path: str | None = None,
    what: str = "no marker of the set observes",
    remedy: str = "give a marker set whose markers cover them (--markers)",
) -> list[str]:
    """The ``required`` DoF of the model (``present``) missing from ``observed``.

    Raises :class:`InputError` naming them, the file and what to do, unless
    ``allow_missing`` (then a :class:`SynergyWarning`). Returns the missing ones.
    """
    missing = [d for d in required if d not in observed]
    if not missing:
        return []
    not_in_model = [d for d in missing if d not in present]
    detail = f" ({', '.join(not_in_model)} outside the template's model)" if not_in_model else ""
    msg = f"{what} the muscle-driven DoF {', '.join(missing)}{detail}"
    if not allow_missing:
        raise InputError(
            f"{msg}; {remedy}, or allow missing DoF (--allow-missing) to leave them at 0", path=path
        )
    warnings.warn(f"{path}: {msg}; they are left at 0 (allowed missing)", SynergyWarning, stacklevel=3)
    return missing


def limit_fractions(values: np.ndarray, names: list[str], lower: np.ndarray, upper: np.ndarray) -> list:
    """(DoF, fraction, side) of every DoF within 0.5 deg of a bound in more than 10 % of its frames.

    ``values`` ``(n_dofs, n_frames)`` rad; DoF whose range spans a full turn are skipped (no real limit).
    """
    out = []
    for k, name in enumerate(names):
        if upper[k] - lower[k] >= 2 * np.pi - 1e-6:
            continue
        v = values[k][np.isfinite(values[k])]
        if v.size == 0 or np.ptp(v) == 0 and v[0] == 0:
            continue
        for side, bound in (("lower", lower[k]), ("upper", upper[k])):
            frac = float(np.mean(np.abs(v - bound) <= _AT_LIMIT_RAD))
            if frac > LIMIT_WARN_FRACTION:
                out.append((name, frac, side))
    return out


def down_weighted_markers(marker_set, model) -> list[tuple[str, float, str]]:
    """(marker, weight, why) of the markers of ``marker_set`` fitted at 0 < weight < 1.

    ``why`` names a segment without DoF of its own in ``model`` (welded to its parent:
    the head without a neck DoF, the clavicle without shoulder-girdle DoF), whose markers
    follow movements the model cannot make; else "weighted in the marker set".
    """
    out = []
    for md in marker_set.markers:
        if not 0.0 < md.weight < 1.0:
            continue
        why = "weighted in the marker set"
        if md.segment in model.bodies:
            b = model.body_index(md.segment)
            parent = int(model.parents[b])
            if parent >= 0 and not np.any(model.dof_body == b):
                why = f"'{md.segment}' has no DoF of its own: welded to '{model.bodies[parent]}'"
        out.append((md.name, float(md.weight), why))
    return out


def summarise_fit(
    ik,
    calibration=None,
    *,
    source: str = "",
    unobserved: list[str] | None = None,
    residual_mm: float = RESIDUAL_WARN_MM,
    emit: bool = True,
) -> FitSummary:
    """The :class:`FitSummary` of a marker fit (an :class:`~synergy_addon.mocap.ik.IKResult`).

    Markers of RMS residual above ``residual_mm`` and DoF on a limit (see
    :func:`limit_fractions`) are listed and, with ``emit``, warned on the console.
    """
    traj = ik.trajectory
    weighted = [r for r, md in zip(ik.residuals, ik.marker_set.markers) if md.weight > 0]
    rms = float(np.sqrt(np.nanmean([r.rms_mm**2 for r in weighted]))) if weighted else float("nan")
    model = ik.model
    fitted = traj.values[[traj.names.index(n) for n in model.dof_names if n in traj.names]]
    names = [n for n in model.dof_names if n in traj.names]
    lo = np.array([model.lower[model.dof_names.index(n)] for n in names])
    hi = np.array([model.upper[model.dof_names.index(n)] for n in names])
    summary = FitSummary(
        source=source or traj.source,
        kind="markers",
        n_frames=traj.n_frames,
        rate_hz=traj.rate_hz,
        marker_set=ik.marker_set.name,
        marker_rms_mm=rms,
        calibration_rms_mm=float(calibration.rms_mm) if calibration is not None else float("nan"),
        residual_warnings=[(r.marker, r.rms_mm) for r in weighted if r.rms_mm > residual_mm],
        limit_warnings=limit_fractions(fitted, names, lo, hi),
        unobserved=list(unobserved or []),
        undriven=[d for d in ik.undriven if d not in (unobserved or [])],
        notes=list(dict.fromkeys(ik.notes)),
        down_weighted=down_weighted_markers(ik.marker_set, model),
    )
    if emit:
        # the unobserved DoF were warned about when they were found (check_observed)
        for w in summary.warnings()[1 if summary.unobserved else 0 :]:
            warnings.warn(f"{summary.source}: {w}", SynergyWarning, stacklevel=2)
    return summary


def log_fit(res) -> None:
    """Log the quality of a marker fit (an IKResult with its ``summary``) in one line, the worst marker named."""
    weighted = [r for r, md in zip(res.residuals, res.marker_set.markers) if md.weight > 0 and r.n_frames]
    worst = max(weighted, key=lambda r: r.rms_mm, default=None)
    log.info(
        "inverse kinematics: %d frame(s), marker RMS %.1f mm, worst marker %s (%.1f mm RMS); "
        "%d DoF on a limit, %d with unsolved frames",
        res.trajectory.n_frames,
        res.summary.marker_rms_mm,
        worst.marker if worst else "none",
        worst.rms_mm if worst else float("nan"),
        len(res.summary.limit_warnings),
        len(res.unsolved),
    )
