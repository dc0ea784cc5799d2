"""Which channels of a recording are EMG, and picking the ones asked for.

:func:`pick_emg_channels` is what :func:`synergy_addon.io.read_emg` applies
to every reader's channels: the labels that look like EMG
(:func:`is_emg_label`: "EMG" or a muscle name, never a force plate), or the
ones named, with unused (all-zero) slots skipped and Vicon's ``Name.EMG1``
labels shortened to the muscle's name. The rule is in ``docs/formats.md``.
"""

from __future__ import annotations

import re
import warnings

import numpy as np

from ..errors import InputError, SynergyWarning, nearest, unknown_name_message
from ..logs import get_logger
from ..recording import Recording
from .c3d import unit_to_volts

log = get_logger(__name__)

# Stems of muscle names (full or abbreviated) that mark a channel as EMG when
# a word of its label starts with one of them.
MUSCLE_STEMS = (
    "delt",
    "bicep",
    "tricep",
    "trap",
    "dent",
    "serrat",
    "supra",
    "infra",
    "subscap",
    "pec",
    "dors",
    "latiss",
    "rhomb",
    "teres",
    "brachi",
    "brachio",
    "flex",
    "exten",
    "carpi",
    "digit",
    "pronat",
    "supinat",
    "anconeus",
    "coracobr",
    "rectus",
    "femor",
    "vast",
    "semiten",
    "semimem",
    "tibial",
    "gastro",
    "gastroc",
    "soleus",
    "glut",
    "sartor",
    "gracil",
    "adduct",
    "abduct",
    "perone",
    "fibular",
    "tensor",
    "erector",
    "spinae",
    "multifid",
    "obliq",
    "abdomin",
    "sternoc",
    "scm",
    "masset",
    "tempor",
    "splen",
    "levator",
    "iliop",
    "psoas",
    "hamstr",
    "quadri",
    "plantar",
    "poplit",
    "palmaris",
    "thenar",
    "inteross",
    "lumbric",
    "frontal",
    "orbicul",
    "zygomat",
    "omohy",
)
# Common abbreviations, matched as whole words only.
MUSCLE_ABBREVIATIONS = {
    "vl",
    "vm",
    "vmo",
    "vi",
    "rf",
    "bf",
    "bfl",
    "bfs",
    "st",
    "sm",
    "ta",
    "tib",
    "gm",
    "gl",
    "gas",
    "gasm",
    "gasl",
    "mg",
    "lg",
    "sol",
    "tfl",
    "gmed",
    "gmax",
    "gmaxs",
    "gmaxi",
    "gmin",
    "add",
    "pl",
    "es",
    "eo",
    "io",
    "ra",
    "ld",
    "pm",
    "ad",
    "md",
    "pd",
    "ut",
    "mt",
    "lt",
    "bb",
    "tb",
    "br",
    "fcr",
    "fcu",
    "ecr",
    "ecu",
    "ecrl",
    "ecrb",
    "fds",
    "fdp",
    "edc",
    "apl",
    "sa",
    "ssp",
    "isp",
    "ssc",
    "tmaj",
    "tmin",
    "pec",
    "trap",
    "delt",
    "bic",
    "tri",
    "emg",
}
# Force plates and other non-EMG devices.
_FORCE_LABEL = re.compile(r"^(f|m|c|cop)[xyz]\d*$", re.IGNORECASE)
_FORCE_WORDS = ("force", "moment", "platform", "plate", "torque", "cop", "accel", "gyro", "trigger", "sync")
# Vicon's default names of an unnamed sensor ("Sensor 12.EMG12", "Voltage.1").
_DEFAULT_PREFIX = re.compile(r"^(sensor\s*\d+|voltage|channel\s*\d*|analog\s*\d*)$", re.IGNORECASE)


def _words(text: str) -> list[str]:
    return [w for w in re.split(r"[^0-9a-zA-Z]+|_", text.lower()) if w]


def _is_force_like(label: str, description: str = "") -> bool:
    words = _words(label)
    if any(_FORCE_LABEL.match(w) for w in words) or _FORCE_LABEL.match(label.strip()):
        return True
    text = f"{label} {description}".lower()
    return any(w in text for w in _FORCE_WORDS) and "emg" not in label.lower()


def is_emg_label(label: str, description: str = "") -> bool:
    """True when a channel label looks like EMG: it contains "EMG" or a muscle name.

    Force-plate and other device channels (Fx, Fy, Fz, Mx, My, Mz, Cx..., any
    label or description with "force", "moment", "platform"...) never count.
    The description is used only to exclude, not to include.
    """
    if _is_force_like(label, description):
        return False
    if "emg" in label.lower():
        return True
    from ..synergies.channels import clinical_muscle

    if clinical_muscle(label) is not None:  # LREC, RVAS, R_DELA ...
        return True
    for w in _words(label):
        w_alpha = re.sub(r"\d+$", "", w)
        if w in MUSCLE_ABBREVIATIONS or w_alpha in MUSCLE_ABBREVIATIONS:
            return True
        if any(w.startswith(stem) for stem in MUSCLE_STEMS):
            return True
    return False


def short_name(label: str) -> str:
    """The user's muscle name of a Vicon ``Name.Channel`` label ('Delt_ant.EMG1' -> 'Delt_ant')."""
    if "." in label:
        prefix = label.split(".", 1)[0].strip()
        if prefix and not _DEFAULT_PREFIX.match(prefix):
            return prefix
    return label


def _is_unused(row: np.ndarray) -> bool:
    finite = row[np.isfinite(row)]
    return finite.size == 0 or bool(np.all(finite == finite[0]) and finite[0] == 0.0)


def _requested_rows(rec: Recording, channels, descriptions: list[str], shorts: list[str]) -> list[int]:
    """Rows of the channels asked for by name (an InputError for an unknown, repeated or unused one)."""
    path = rec.source or None
    rows: list[int] = []
    for name in channels:
        row = _find(name, rec.channels, shorts)
        if row is None:
            raise InputError(_unknown_channel_message(name, rec, descriptions, shorts), path=path)
        if row in rows:
            raise InputError(f"channel '{name}' is requested twice; list each muscle once", path=path)
        if _is_unused(rec.data[row]):
            raise InputError(
                "the channel holds only zeros (an unused slot); choose another channel",
                path=path,
                channel=name,
            )
        rows.append(row)
    return rows


def _emg_rows(rec: Recording, descriptions: list[str], by_label: bool, notes: list[str]) -> list[int]:
    """Rows of the channels that look like EMG (all with ``by_label`` False), unused slots skipped."""
    rule = "every column of the file"
    if by_label:
        rule = "their labels ('EMG' or a muscle name)"
        rows = [i for i, c in enumerate(rec.channels) if is_emg_label(c, descriptions[i])]
        if not rows:
            rule = "their descriptions ('EMG'; no label looks like EMG)"
            rows = [
                i
                for i, c in enumerate(rec.channels)
                if "emg" in descriptions[i].lower() and not _is_force_like(c, "")
            ]
    else:
        rows = list(range(len(rec.channels)))
    taken = set(rows)
    others = [c for i, c in enumerate(rec.channels) if i not in taken]
    log.info("EMG channels: %d of %d channel(s), by %s", len(rows), len(rec.channels), rule)
    if others:
        log.info("channels not taken as EMG: %s", _listed_names(others))
    unused = [i for i in rows if _is_unused(rec.data[i])]
    if unused:
        names = ", ".join(rec.channels[i] for i in unused)
        msg = f"{rec.source or 'recording'}: {len(unused)} unused EMG slot(s) (all zeros or empty) skipped: {names}"
        notes.append(msg)
        # stacklevel: the caller of pick_emg_channels's caller (a reader's caller), as before
        warnings.warn(msg, SynergyWarning, stacklevel=4)
    rows = [i for i in rows if i not in unused]
    if not rows:
        raise InputError(
            f"no EMG channel found (labels with 'EMG' or a muscle name, not all zeros); channels in the "
            f"file: {_listed_names(rec.channels)}. Name the channels to use explicitly",
            path=rec.source or None,
        )
    return rows


def pick_emg_channels(
    rec: Recording,
    descriptions: list[str] | None = None,
    channels: list[str] | tuple[str, ...] | None = None,
    *,
    by_label: bool = True,
    copy: bool = True,
) -> Recording:
    """Select the EMG channels of ``rec``; see ``docs/formats.md`` for the rule.

    With ``channels`` given, each name must match a channel label or its
    short name (the part before the dot of Vicon's ``Name.EMG1``), exactly or
    else ignoring case; a name that matches nothing raises an
    :class:`InputError` naming the file and the nearest label. With
    ``channels`` None and ``by_label`` True, the channels whose label passes
    :func:`is_emg_label` are taken (if none does, those whose description
    contains "EMG" and that are not force-like); with ``by_label`` False all
    channels are candidates. In both cases all-zero (unused) slots are
    skipped, said in ``notes`` and as a :class:`SynergyWarning`. Channels get
    their short names when those are unique. With ``copy`` False and every
    channel taken in order, the samples array is shared with ``rec`` (saves
    memory on long recordings).
    """
    descriptions = list(descriptions or [])
    descriptions += [""] * (len(rec.channels) - len(descriptions))
    shorts = [short_name(c) for c in rec.channels]
    notes = list(rec.notes)
    if channels is not None:
        rows = _requested_rows(
            rec, [channels] if isinstance(channels, str) else channels, descriptions, shorts
        )
        log.info("EMG channels as named: %s", ", ".join(rec.channels[i] for i in rows))
    else:
        rows = _emg_rows(rec, descriptions, by_label, notes)
    names = [rec.channels[i] for i in rows]
    picked_shorts = [shorts[i] for i in rows]
    if len(set(picked_shorts)) == len(picked_shorts) and picked_shorts != names:
        renamed = [f"'{a}' -> '{b}'" for a, b in zip(names, picked_shorts) if a != b]
        notes.append(f"channels named by their muscle: {', '.join(renamed)}")
        names = picked_shorts
    out = Recording(
        names,
        rec.rate_hz,
        rec.data if not copy and rows == list(range(len(rec.channels))) else rec.data[rows],
        start_time_s=rec.start_time_s,
        events=list(rec.events),
        source=rec.source,
        units=[rec.units[i] for i in rows],
        notes=notes,
    )
    _check_channels(out, [rec.units[i] for i in rows])
    log.info("EMG channels picked: %s", _listed_names(out.channels))
    return out


def _listed_names(names: list[str], n: int = 20) -> str:
    from ..synergies.channels import listed

    return listed(list(names), n)


def _unknown_channel_message(name: str, rec: Recording, descriptions: list[str], shorts: list[str]) -> str:
    """Nearest label among all channels; the list shows the EMG channels in use, by short name."""
    used_emg = [
        shorts[i] if shorts.count(shorts[i]) == 1 else c
        for i, c in enumerate(rec.channels)
        if is_emg_label(c, descriptions[i]) and not _is_unused(rec.data[i])
    ]
    if not used_emg:
        return unknown_name_message("EMG channel", name, _unique_names(rec.channels, shorts))
    listed = ", ".join(used_emg[:20]) + (" ..." if len(used_emg) > 20 else "")
    return (
        f"no EMG channel named '{name}'.{nearest(name, _unique_names(rec.channels, shorts))} "
        f"EMG channels in the file: {listed} (any other channel label is accepted too)."
    )


def _unique_names(labels: list[str], shorts: list[str]) -> list[str]:
    out = []
    for a, b in zip(labels, shorts):
        out.append(a)
        if b != a:
            out.append(b)
    return out


def _find(name: str, labels: list[str], shorts: list[str]) -> int | None:
    for pool in (labels, shorts):
        if name in pool:
            return pool.index(name)
    lowered = name.strip().lower()
    for pool in (labels, shorts):
        hits = [i for i, c in enumerate(pool) if c.strip().lower() == lowered]
        if len(hits) == 1:
            return hits[0]
    return None


def _check_channels(rec: Recording, units: list[str]) -> None:
    """Refuse EMG beyond MAX_ABS_VOLTS; warn about non-voltage units and NaN samples of the selected channels."""
    from .limits import check_volts

    check_volts(
        rec.data, rec.channels, units, path=rec.source or None, rate_hz=rec.rate_hz, start_s=rec.start_time_s
    )
    where = rec.source or "recording"
    # "1" marks dimensionless activations/excitations (OpenSim), which are expected
    odd = [
        f"'{name}' ({units[i]})"
        for i, name in enumerate(rec.channels)
        if i < len(units) and units[i].strip() not in ("", "1", "-") and unit_to_volts(units[i]) is None
    ]
    if odd:
        msg = f"{where}: channel(s) {', '.join(odd)} are not in a voltage unit; their numbers are used as they are"
        rec.notes.append(msg)
        warnings.warn(msg, SynergyWarning, stacklevel=4)
    for i, name in enumerate(rec.channels):
        bad = ~np.isfinite(rec.data[i])
        # A reader that already reported this channel's NaN cells (with their rows) is not repeated.
        told = any(f"'{name}'" in note and "NaN" in note for note in rec.notes)
        if bad.any() and not told:
            first = int(np.argmax(bad))
            msg = (
                f"{where}: channel '{name}' has {int(bad.sum())} missing (NaN) samples, "
                f"the first at t = {rec.start_time_s + first / rec.rate_hz:.3f} s"
            )
            rec.notes.append(msg)
            warnings.warn(msg, SynergyWarning, stacklevel=4)
