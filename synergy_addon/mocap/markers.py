"""Marker sets: which marker sits on which segment, and where (local offset, metres).

A marker set is a small editable file (TOML or JSON) shipped in
``synergy_addon/mocap/markersets/`` (so the package and the extension carry
them) or written by a lab::

    name = "my_lab_arm"
    description = "..."
    [markers.RSHO]
    segment = "clavicle_r"
    offset = [0.0, 0.03, 0.16]   # metres, in the segment frame
    weight = 1.0                 # optional, relative weight in the fit
    optional = false             # optional: true = the fit goes on without it (a note says so)
    aliases = ["RSHL"]           # optional: other labels labs use for this marker

and optionally ``lab_frame = "y_up"`` (the file's vertical axis, default Z)
and a ``[model]`` table (``root``, ``dofs``, ``calibration_pose =
"neutral"``) restricting the fit to a sub-chain of the skeleton;
``hip_joint_centre = "davis"`` there places the pelvis and hip joint
centres as Plug-in Gait does (:mod:`synergy_addon.mocap.pelvis`).

Segment frames follow the model convention of docs/motion.md: origin at the
proximal joint centre, X anterior, Y to the subject's left, Z superior,
parallel to the global frame in the anatomical posture. Offsets are
starting values: :func:`synergy_addon.mocap.ik.calibrate` fits them per subject.

Labels in a recording are matched to the set exactly first, then without a
``Subject:`` prefix (Vicon Nexus writes ``Daphnee:STER``), then ignoring
case, then through the marker's ``aliases`` and the common variants of
:data:`LABEL_ALIASES` (``RFRM`` for ``RFRA`` and the like).
"""

from __future__ import annotations

import json
import tomllib
import warnings
from dataclasses import dataclass, field, replace
from os import PathLike
from pathlib import Path

import numpy as np

from ..errors import InputError, SynergyWarning, unknown_name_message
from ..recording import MarkerRecording

# the templates ship inside the package, so an installed solver and the extension zip carry them
TEMPLATE_DIR = Path(__file__).resolve().parent / "markersets"

# Label variants seen in labs' Plug-in Gait and similar files: template name -> other spellings.
# Left/right pairs are written once for the right side; the left one is derived.
LABEL_ALIASES: dict[str, tuple[str, ...]] = {
    "RFRA": ("RFRM", "RFAR", "RFORE"),
    "RUPA": ("RARM", "RUA", "RUPPERARM"),
    "RELB": ("RLEL", "RELBL", "RLHE"),
    "RWRA": ("RWRR", "RRSP", "RWRL"),
    "RWRB": ("RWRU", "RUSP", "RWRM"),
    "RFIN": ("RHND", "RMCP2", "RMH2", "RHAND"),
    "RSHO": ("RACR", "RAC", "RACRO", "RSHL"),
    "RBAK": ("RSCAP", "RSCA"),
    "RASI": ("RASIS",),
    "RPSI": ("RPSIS",),
    "RTHI": ("RTHL", "RTHIGH"),
    "RKNE": ("RKNEL", "RLFE", "RLKN"),
    "RTIB": ("RSHN", "RTIBL", "RSHANK"),
    "RANK": ("RLMAL", "RLAN", "RANKL"),
    "RHEE": ("RHEL", "RCAL"),
    "RTOE": ("RMT2", "RTOE2", "RMH2F"),
    "RFHD": ("RFH", "RFHE"),
    "RBHD": ("RBH", "RBHE"),
    "C7": ("CV7", "C07"),
    "T10": ("TV10", "T_10"),
    "CLAV": ("CLA", "IJ", "JN"),
    "STRN": ("STER", "STR", "PX"),
}


def label_aliases(name: str) -> tuple[str, ...]:
    """The common variants of the label ``name`` (``RFRA`` -> ``RFRM``, ...; left side mirrored)."""
    if name in LABEL_ALIASES:
        return LABEL_ALIASES[name]
    if name[:1] == "L" and "R" + name[1:] in LABEL_ALIASES:
        return tuple("L" + a[1:] for a in LABEL_ALIASES["R" + name[1:]])
    return ()


@dataclass
class MarkerDef:
    """One marker of a set: its segment, its offset in the segment frame (m) and its weight."""

    name: str
    segment: str
    offset: np.ndarray
    weight: float = 1.0
    optional: bool = False
    aliases: tuple[str, ...] = ()


@dataclass
class MarkerSet:
    """A marker set (template or lab mapping)."""

    name: str
    markers: list[MarkerDef]
    description: str = ""
    source: str = ""
    notes: list[str] = field(default_factory=list)
    model: dict = field(default_factory=dict)
    lab_frame: str = ""

    @property
    def names(self) -> list[str]:
        return [m.name for m in self.markers]

    @property
    def segments(self) -> list[str]:
        return list(dict.fromkeys(m.segment for m in self.markers))

    def offsets(self) -> np.ndarray:
        """Offsets of all markers, ``(n_markers, 3)``, metres."""
        return np.array([m.offset for m in self.markers], dtype=float).reshape(-1, 3)

    def weights(self) -> np.ndarray:
        return np.array([m.weight for m in self.markers], dtype=float)

    def subset(self, names: list[str]) -> MarkerSet:
        """The set restricted to ``names`` (in that order)."""
        by_name = {m.name: m for m in self.markers}
        return replace(self, markers=[by_name[n] for n in names], notes=list(self.notes))

    def with_offsets(self, offsets: np.ndarray) -> MarkerSet:
        """A copy with new offsets ``(n_markers, 3)`` (metres), e.g. after calibration."""
        return replace(
            self,
            markers=[replace(m, offset=np.asarray(o, dtype=float)) for m, o in zip(self.markers, offsets)],
            notes=list(self.notes),
        )

    def match(self, recording: MarkerRecording, allow_missing: bool = False) -> tuple[MarkerSet, np.ndarray]:
        """Pair the set's markers with the recording's labels.

        Returns the set restricted to the markers found (renamed to the set's
        names when an alias matched) and the positions ``(n_frames, n_found, 3)``
        in metres, in the set's order. Duplicate labels in the recording raise
        :class:`InputError`; required markers of the set missing from the file
        raise too, listing them, unless ``allow_missing`` (then they are dropped
        with a warning). Optional markers that are missing are dropped with a note.
        """
        labels = recording.labels
        dupes = sorted({lab for lab in labels if labels.count(lab) > 1})
        if dupes:
            raise InputError(
                f"duplicate marker labels {', '.join(dupes)}; rename them so each marker is unique",
                path=recording.source or None,
            )
        found, cols, missing, optional = [], [], [], []
        for m in self.markers:
            col = find_label(m, labels, recording.source)
            if col in cols:  # an alias must not take a label another marker of the set already holds
                col = None
            if col is not None:
                found.append(m.name)
                cols.append(col)
            elif m.optional:
                optional.append(m.name)
            else:
                missing.append(m.name)
        notes = list(self.notes)
        if optional:
            notes.append(f"optional marker(s) not in the file, left out: {', '.join(optional)}")
        if missing:
            stripped = [lab.split(":")[-1] for lab in labels]
            hints = "; ".join(unknown_name_message("marker", n, stripped) for n in missing[:3])
            msg = f"{len(missing)} marker(s) of set '{self.name}' are not in the file: {', '.join(missing)}. {hints}"
            if not allow_missing:
                raise InputError(
                    msg + " Use a marker set that matches the file, or allow missing markers.",
                    path=recording.source or None,
                )
            warnings.warn(f"{msg} They are left out of the fit.", SynergyWarning, stacklevel=2)
            notes.append(f"markers not in the file, left out: {', '.join(missing)}")
        if not found:
            raise InputError(f"no marker of set '{self.name}' is in the file", path=recording.source or None)
        used = self.subset(found)
        used.notes = notes
        return used, recording.positions[:, cols, :]


def find_label(marker: MarkerDef, labels: list[str], source: str = "") -> int | None:
    """The column of ``labels`` holding ``marker`` (exact, prefix-free, any case, then aliases), or None."""
    stripped = [lab.split(":")[-1] for lab in labels]
    lowered = [s.lower() for s in stripped]
    for key in (marker.name, *marker.aliases, *label_aliases(marker.name.split(":")[-1])):
        for candidates, k in (
            (labels, key),
            (stripped, key.split(":")[-1]),
            (lowered, key.split(":")[-1].lower()),
        ):
            hits = [i for i, c in enumerate(candidates) if c == k]
            if len(hits) > 1:
                raise InputError(
                    f"marker '{marker.name}' matches several labels of the file ({', '.join(labels[i] for i in hits)}); "
                    "keep one subject per file",
                    path=source or None,
                )
            if hits:
                return hits[0]
    return None


def template_coverage(marker_set: MarkerSet, recording: MarkerRecording, dofs: tuple[str, ...]) -> tuple:
    """How well ``marker_set`` suits ``recording``: (``dofs`` observed, fraction of markers found, found).

    A DoF is observed when a found marker of nonzero weight sits on its segment
    or below it in the skeleton. Used to rank templates, muscle-driven DoF first.
    """
    from ..character.skeleton import build_skeleton

    skeleton = build_skeleton()
    found = [m for m in marker_set.markers if m.weight > 0 and find_label(m, recording.labels) is not None]
    observed = observed_dofs([m.segment for m in found], skeleton, marker_set.model.get("dofs"))
    n_dofs = sum(d in observed for d in dofs)
    return n_dofs, len(found) / max(len(marker_set.markers), 1), len(found)


def observed_dofs(segments: list[str], skeleton, allowed: list[str] | None = None) -> set[str]:
    """The skeleton DoF moved by a marker on any of ``segments`` (restricted to ``allowed`` if given)."""
    out: set[str] = set()
    by_name = {s.name: s for s in skeleton.segments}
    for seg in set(segments):
        node = by_name.get(seg)
        while node is not None:
            out.update(d for d in node.dofs if allowed is None or d in allowed)
            node = by_name.get(node.parent) if node.parent else None
    return out


def available_marker_sets() -> list[str]:
    """Names of the shipped templates (files of ``synergy_addon/mocap/markersets``)."""
    if not TEMPLATE_DIR.is_dir():
        return []
    return sorted(p.stem for p in TEMPLATE_DIR.iterdir() if p.suffix in (".toml", ".json"))


def load_marker_set(name_or_path: str | PathLike) -> MarkerSet:
    """Load a marker set by template name (see :func:`available_marker_sets`) or file path (TOML/JSON)."""
    path = Path(name_or_path)
    if not path.is_file():
        for suffix in (".toml", ".json"):
            candidate = TEMPLATE_DIR / f"{name_or_path}{suffix}"
            if candidate.is_file():
                path = candidate
                break
        else:
            raise InputError(
                unknown_name_message(
                    "marker set file or template", str(name_or_path), available_marker_sets()
                )
                + " Give a TOML/JSON file path or a template name."
            )
    try:
        text = path.read_text(encoding="utf-8")
        data = (
            json.loads(text, object_pairs_hook=_no_duplicates)
            if path.suffix.lower() == ".json"
            else tomllib.loads(text)
        )
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the marker set ({exc})", path=path) from None
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, _DuplicateKey) as exc:
        raise InputError(f"not valid {path.suffix[1:].upper()}: {exc}", path=path) from None
    return marker_set_from_dict(data, source=str(path), default_name=path.stem)


class _DuplicateKey(ValueError):
    pass


def _no_duplicates(pairs: list) -> dict:
    keys = [k for k, _ in pairs]
    dupes = sorted({k for k in keys if keys.count(k) > 1})
    if dupes:
        raise _DuplicateKey(f"duplicate marker or key {', '.join(dupes)}")
    return dict(pairs)


def marker_set_from_dict(data: dict, source: str = "", default_name: str = "markers") -> MarkerSet:
    """Build a :class:`MarkerSet` from the parsed TOML/JSON structure (see the module docstring)."""
    table = data.get("markers")
    if not isinstance(table, dict) or not table:
        raise InputError(
            "a marker set needs a [markers] table of marker -> {segment, offset}", path=source or None
        )
    scale = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}.get(str(data.get("units", "m")).lower())
    if scale is None:
        raise InputError(
            f"unknown units '{data.get('units')}'; use m, cm or mm", path=source or None, field="units"
        )
    markers = []
    for name, spec in table.items():
        if not isinstance(spec, dict) or "segment" not in spec:
            raise InputError("each marker needs a 'segment'", path=source or None, field=f"markers.{name}")
        offset = spec.get("offset", [0.0, 0.0, 0.0])
        try:
            offset = np.asarray(offset, dtype=float) * scale
        except (TypeError, ValueError):
            offset = np.zeros(0)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise InputError(
                "offset must be three numbers", path=source or None, field=f"markers.{name}.offset"
            )
        weight = spec.get("weight", 1.0)
        if not isinstance(weight, int | float) or weight < 0:
            raise InputError(
                "weight must be a number >= 0", path=source or None, field=f"markers.{name}.weight"
            )
        optional = spec.get("optional", False)
        aliases = spec.get("aliases", [])
        if not isinstance(optional, bool):
            raise InputError(
                "optional must be true or false", path=source or None, field=f"markers.{name}.optional"
            )
        if not isinstance(aliases, list) or not all(isinstance(a, str) for a in aliases):
            raise InputError(
                "aliases must be a list of labels", path=source or None, field=f"markers.{name}.aliases"
            )
        markers.append(
            MarkerDef(str(name), str(spec["segment"]), offset, float(weight), optional, tuple(aliases))
        )
    model = data.get("model", {})
    if not isinstance(model, dict) or set(model) - {"root", "dofs", "calibration_pose", "hip_joint_centre"}:
        raise InputError(
            "the [model] table takes root, dofs, calibration_pose and hip_joint_centre only",
            path=source or None,
            field="model",
        )
    if model.get("hip_joint_centre", "template") not in ("template", "davis"):
        raise InputError(
            "hip_joint_centre must be 'davis' or 'template'",
            path=source or None,
            field="model.hip_joint_centre",
        )
    lab = str(data.get("lab_frame", ""))
    if lab not in ("", "z_up", "y_up"):
        raise InputError(f"lab_frame '{lab}' must be z_up or y_up", path=source or None, field="lab_frame")
    return MarkerSet(
        name=str(data.get("name", default_name)),
        markers=markers,
        description=str(data.get("description", "")),
        source=source,
        model=dict(model),
        lab_frame=lab,
    )
