"""EMG channels as labs name and record them: clinical labels, channel lists, channel quality.

* :func:`clinical_muscle`: clinical abbreviations with a side prefix or suffix
  (SENIAM-style and gait-lab labels: ``LREC``, ``RVAS``, ``LBIC``, ``RTIB``,
  ``R_DELA``, ``TRIl``...) -> (side, muscle);
* :func:`listed`: every channel of a message, or the first ones and "... and N more";
* :func:`screen_channels`: dead, near-silent, saturated and noise-only
  channels, judged against each channel's own baseline and the other channels
  (see :data:`QUALITY_LIMITS`); left out with a warning unless kept. Recordings
  under a second, and envelopes or activations (no negative sample), are judged
  for dead channels only, with the reason in ``notes``;
* :func:`relabel_units`: after the readers converted the samples to volts,
  ``units`` says ``V`` (the file's unit is kept in a note).

Units: volts, seconds.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError, SynergyWarning
from ..logs import get_logger

log = get_logger(__name__)

# Clinical and SENIAM-style abbreviations -> muscle (English; French gait-lab labels too).
CLINICAL_ABBREVIATIONS: dict[str, str] = {
    "REC": "rectus femoris",
    "RF": "rectus femoris",
    "VAS": "vastus lateralis",
    "VL": "vastus lateralis",
    "VM": "vastus medialis",
    "VMO": "vastus medialis",
    "BIC": "biceps",
    "BF": "biceps femoris",
    "BB": "biceps brachii",
    "TIB": "tibialis anterior",
    "TA": "tibialis anterior",
    "SOL": "soleus",
    "GAS": "gastrocnemius",
    "GM": "gastrocnemius medialis",
    "GL": "gastrocnemius lateralis",
    "MG": "gastrocnemius medialis",
    "LG": "gastrocnemius lateralis",
    "JUM": "gastrocnemius (jumeaux)",
    "ISC": "hamstrings (ischio-jambiers)",
    "HAM": "hamstrings",
    "SEM": "semitendinosus",
    "ST": "semitendinosus",
    "GRF": "gluteus maximus (grand fessier)",
    "GMAX": "gluteus maximus",
    "GMED": "gluteus medius",
    "GLU": "gluteus",
    "ADD": "adductors",
    "PER": "peroneus longus",
    "PL": "peroneus longus",
    "DEL": "deltoid",
    "DELA": "deltoid anterior",
    "DELM": "deltoid medial",
    "DELP": "deltoid posterior",
    "AD": "deltoid anterior",
    "MD": "deltoid medial",
    "PD": "deltoid posterior",
    "TRI": "triceps brachii",
    "TB": "triceps brachii",
    "BRA": "brachialis",
    "BR": "brachioradialis",
    "BRD": "brachioradialis",
    "PEC": "pectoralis major",
    "PM": "pectoralis major",
    "LAT": "latissimus dorsi",
    "LD": "latissimus dorsi",
    "TRA": "trapezius",
    "UT": "trapezius superior",
    "LT": "trapezius inferior",
    "INF": "infraspinatus",
    "SUP": "supraspinatus",
    "SA": "serratus anterior",
    "SER": "serratus anterior",
    "FCR": "flexor carpi radialis",
    "FCU": "flexor carpi ulnaris",
    "ECR": "extensor carpi radialis",
    "ECU": "extensor carpi ulnaris",
    "FDS": "flexor digitorum superficialis",
    "EDC": "extensor digitorum",
    "ES": "erector spinae",
    "ERE": "erector spinae",
    "RA": "rectus abdominis",
    "OBL": "obliquus externus",
    "EO": "obliquus externus",
}
_SIDE = {"l": "left", "r": "right"}
# side first (LSOL, R_DELA) is tried before side last (TA_r, TRIl), so LSOL is not read as SO + L
_CLINICAL_PRE = re.compile(r"^(?:(?P<pre>[LR])[_\s.-]?)?(?P<abbr>[A-Za-z]{2,4})\d*$")
_CLINICAL = re.compile(
    r"^(?:(?P<pre>[LR])[_\s.-]?)?(?P<abbr>[A-Za-z]{2,4}?)(?:[_\s.-]?(?P<post>[LRlr]))?\d*$"
)

# Channel quality limits, chosen on btk_gait (active leg EMG: 100 ms RMS p95/p5 of 4.6 or more,
# median frequency 35-96 Hz), btk_pig_motion (16 noise-only slots: p95/p5 of 2.4 or less, a flat
# spectrum with its median at 234-248 Hz of a 500 Hz Nyquist) and biosiglive_abduction (two
# channels near 5 uV RMS, a tenth of the others); checked on pyomeca, Qualisys and BTS EMG.
QUALITY_LIMITS = {
    "dead_rms_v": 1e-7,  # below 0.1 uV RMS: nothing connected (or a zeroed or constant slot)
    "silent_fraction": 0.15,  # p95 of the 100 ms RMS below this share of the channels' median p95
    "noise_ratio": 3.0,  # p95 / p5 of the 100 ms RMS below this: no contraction above the baseline
    # ... and, to tell noise from a steady (tonic) contraction, which is not modulated either:
    "noise_floor_v": 5e-6,  # p95 of the 100 ms RMS below 5 uV: the amplifier's own noise
    "white_nyquist_share": 0.4,  # median frequency at 40 % of Nyquist or above: flat like noise
    "white_min_hz": 150.0,  # ... and at 150 Hz or above (surface EMG lies near 50-130 Hz)
    "saturated_fraction": 0.005,  # share of samples within 0.1 % of the channel's extreme value
    "saturated_min_samples": 10,  # ... and at least this many (one spike is not clipping)
    "min_baseline_s": 1.0,  # shorter: too few 100 ms windows to estimate a baseline
}


def clinical_muscle(label: str) -> tuple[str, str] | None:
    """(side ``"left"``/``"right"``/``""``, muscle) for a clinical EMG label, or None.

    ``LREC`` -> ("left", "rectus femoris"), ``R_DELA`` -> ("right", "deltoid anterior"),
    ``TA_r`` -> ("right", "tibialis anterior"). A bare abbreviation needs at least 3 letters.
    """
    text = label.strip()
    for pattern in (_CLINICAL_PRE, _CLINICAL):
        m = pattern.match(text)
        if not m:
            continue
        abbr = m.group("abbr").upper()
        side = (m.group("pre") or m.groupdict().get("post") or "").lower()
        if abbr in CLINICAL_ABBREVIATIONS and (side or len(abbr) >= 3):
            return _SIDE.get(side, ""), CLINICAL_ABBREVIATIONS[abbr]
    return None


def listed(names: list[str], n: int = 20) -> str:
    """``names`` for a message: all of them, or the first ``n`` and "... and K more"."""
    names = list(names)
    if not names:
        return "none"
    more = f" ... and {len(names) - n} more" if len(names) > n else ""
    return ", ".join(names[:n]) + more


@dataclass
class ChannelQuality:
    """One channel's quality: ``problem`` is "" (fine), "dead", "near-silent", "saturated" or "noise-only".

    ``skipped`` says why the baseline, noise and saturation rules were not applied ("" when
    they were): too short a recording, or an envelope (no negative sample), whose baseline
    is not the amplifier's noise. Only "dead" is judged then.
    """

    channel: str
    rms_uv: float
    baseline_uv: float
    peak_uv: float
    saturated_fraction: float
    problem: str = ""
    median_hz: float = float("nan")
    skipped: str = ""

    def sentence(self) -> str:
        what = {
            "dead": "carries no signal",
            "near-silent": f"is near-silent ({self.peak_uv:.1f} uV at its most active, a small share of the others)",
            "saturated": f"is saturated ({self.saturated_fraction:.1%} of the samples at its extreme value)",
            "noise-only": (
                f"holds noise only (activity {self.peak_uv:.0f} uV over a baseline of {self.baseline_uv:.0f} uV, "
                f"median frequency {self.median_hz:.0f} Hz)"
            ),
        }[self.problem]
        return f"channel '{self.channel}' {what}"


def _median_frequency(x: np.ndarray, rate_hz: float) -> float:
    """Median frequency of the power spectrum of ``x`` (mean removed), Hz."""
    power = np.abs(np.fft.rfft(x)) ** 2
    power[0] = 0.0
    total = power.sum()
    if total <= 0:
        return 0.0
    return float(np.fft.rfftfreq(x.size, 1.0 / rate_hz)[np.searchsorted(np.cumsum(power), 0.5 * total)])


def _one_channel(name: str, x: np.ndarray, rate_hz: float, w: int) -> ChannelQuality:
    """The statistics of one channel (volts in, microvolts out); ``problem`` left to the caller."""
    x = x[np.isfinite(x)]
    if x.size < 2:
        return ChannelQuality(name, 0.0, 0.0, 0.0, 0.0, skipped="fewer than 2 samples")
    lim = QUALITY_LIMITS
    skipped = ""
    if x.size / rate_hz < lim["min_baseline_s"]:
        skipped = (
            f"too short to estimate a baseline ({x.size / rate_hz:.2f} s; {lim['min_baseline_s']:g} s needed)"
        )
    elif np.min(x) >= 0.0:
        skipped = "no negative sample: an envelope or activation, not raw EMG, so it has no noise baseline"
    x = x - x.mean()
    n = x.size // w
    rms_w = np.sqrt(np.mean(x[: n * w].reshape(n, w) ** 2, axis=1)) if n else np.zeros(1)
    top = np.max(np.abs(x))
    at_top = int(np.sum(np.abs(x) >= 0.999 * top)) if top > 0 else 0
    sat = at_top / x.size if at_top >= lim["saturated_min_samples"] else 0.0
    q = ChannelQuality(
        name,
        float(np.sqrt(np.mean(x**2)) * 1e6),
        float(np.percentile(rms_w, 5) * 1e6),
        float(np.percentile(rms_w, 95) * 1e6),
        sat,
        skipped=skipped,
    )
    if not skipped and q.peak_uv < lim["noise_ratio"] * max(q.baseline_uv, 1e-12):
        q.median_hz = _median_frequency(x, rate_hz)  # only where it decides something
    return q


def _is_noise(q: ChannelQuality, rate_hz: float) -> bool:
    """No modulation above the baseline, and the level or the spectrum of amplifier noise."""
    lim = QUALITY_LIMITS
    if q.peak_uv >= lim["noise_ratio"] * max(q.baseline_uv, 1e-12):
        return False  # contractions stand out of the baseline
    white = q.median_hz >= max(lim["white_nyquist_share"] * rate_hz / 2, lim["white_min_hz"])
    return white or q.peak_uv < lim["noise_floor_v"] * 1e6


def channel_quality(data: np.ndarray, channels: list[str], rate_hz: float, window_s: float = 0.1) -> list:
    """The :class:`ChannelQuality` of each row of ``data`` (volts, ``(n_channels, n_samples)``).

    Dead: below 0.1 uV RMS (any length). The other rules need a raw (bipolar) signal of at
    least ``min_baseline_s``; otherwise ``skipped`` says why they were not applied.
    Noise-only: not modulated above the baseline (p95/p5 of the 100 ms RMS below 3) and
    either at the amplifier's floor or with a flat (white) spectrum; a steady contraction,
    also unmodulated but band-limited like EMG, is kept. See :data:`QUALITY_LIMITS`.
    """
    data = np.atleast_2d(np.asarray(data, dtype=float))
    w = max(int(round(window_s * rate_hz)), 1)
    stats = [_one_channel(name, x, rate_hz, w) for name, x in zip(channels, data)]
    lim = QUALITY_LIMITS
    judged = [s for s in stats if not s.skipped]
    median_peak = float(np.median([s.peak_uv for s in judged])) if judged else 0.0
    for s in stats:
        if s.skipped == "fewer than 2 samples":
            continue
        if s.rms_uv < lim["dead_rms_v"] * 1e6:
            s.problem = "dead"
        elif s.skipped:
            continue
        elif s.saturated_fraction > lim["saturated_fraction"]:
            s.problem = "saturated"
        elif _is_noise(s, rate_hz):
            s.problem = "noise-only"
        elif len(judged) > 2 and s.peak_uv < lim["silent_fraction"] * median_peak:
            s.problem = "near-silent"
    return stats


def _skip_note(recording, quality: list) -> str:
    """One note saying which channels were not screened against a baseline, and why."""
    reasons: dict[str, list[str]] = {}
    for q in quality:
        if q.skipped:
            reasons.setdefault(q.skipped, []).append(q.channel)
    parts = [f"{listed(names)}: {why}" for why, names in reasons.items()]
    return f"{recording.source or 'recording'}: channel quality not screened against a baseline ({'; '.join(parts)})"


def screen_channels(recording, keep: bool = False, emit: bool = True):
    """Flag dead, near-silent, saturated and noise-only channels of a raw EMG :class:`Recording`.

    Dead, saturated and noise-only channels are left out (``keep`` False) or kept;
    near-silent ones are kept. Each flagged channel is said in a :class:`SynergyWarning`
    and in ``notes``; channels too short or enveloped to judge against a baseline are
    said in ``notes`` only. Returns (recording, qualities). Raises :class:`InputError`
    when every channel would be left out (no channel has activity above its baseline).
    """
    quality = channel_quality(recording.data, recording.channels, recording.rate_hz)
    bad = [q for q in quality if q.problem]
    notes = list(recording.notes)
    if any(q.skipped for q in quality):
        notes.append(_skip_note(recording, quality))
    if not bad:
        log.info("channel quality: all %d EMG channel(s) pass the screen", len(quality))
        return (replace(recording, notes=notes) if notes != recording.notes else recording), quality
    leave = [q for q in bad if q.problem != "near-silent"]
    if leave and len(leave) == len(quality) and not keep:
        raise InputError(
            f"no EMG channel has activity above its baseline: {listed([q.channel for q in leave])} hold noise "
            "only or no signal; name the channels to use them anyway, or check the recording",
            path=recording.source or None,
        )
    drop = not keep and bool(leave)
    for q in bad:
        left_out = drop and q.problem != "near-silent"
        tail = "; left out (name the channels to keep them)" if left_out else "; kept"
        msg = f"{recording.source or 'recording'}: {q.sentence()}{tail}"
        notes.append(msg)
        if emit:
            warnings.warn(msg, SynergyWarning, stacklevel=3)
    if not drop:
        log.info("channel quality: %d channel(s) flagged, all kept", len(bad))
        return replace(recording, notes=notes), quality
    rows = [i for i, q in enumerate(quality) if q.problem in ("", "near-silent")]
    log.info(
        "channel quality: %d of %d channel(s) kept, left out: %s",
        len(rows),
        len(quality),
        listed([q.channel for q in leave]),
    )
    units = (
        [recording.units[i] for i in rows] if len(recording.units) == len(quality) else list(recording.units)
    )
    out = replace(
        recording,
        channels=[recording.channels[i] for i in rows],
        data=recording.data[rows],
        units=units,
        notes=notes,
    )
    return out, quality


def relabel_units(recording, unit: str = "V"):
    """The recording with ``units`` saying ``unit`` for the channels the readers converted to it.

    Voltage units (V, mV, uV) become ``unit``; others stay (their numbers were not
    converted). The file's own units, where they differ, are kept in a note.
    """
    from ..io import unit_to_volts

    before = list(recording.units)
    after = [unit if unit_to_volts(u) is not None else u for u in before]
    if before == after:
        return recording
    notes = list(recording.notes)
    changed = sorted({b for b, a in zip(before, after) if b != a})
    if changed:
        notes.append(f"samples converted from {', '.join(changed)} to {unit}")
    return replace(recording, units=after, notes=notes)


def describe_channels(recording, descriptions: list[str] | None = None) -> list[dict]:
    """One row per channel of a raw analog :class:`Recording`, for a channel picker (plain data).

    Keys: ``channel``, ``description``, ``unit``, ``emg`` (looks like EMG: a label with
    "EMG", a muscle name or a clinical abbreviation), ``side`` and ``muscle`` (from a
    clinical label, else ""), ``problem`` ("", "dead", "near-silent", "saturated",
    "noise-only"), ``rms_uv``.
    """
    from ..io import is_emg_label

    descriptions = list(descriptions or []) + [""] * len(recording.channels)
    units = list(recording.units) + [""] * len(recording.channels)
    quality = channel_quality(recording.data, recording.channels, recording.rate_hz)
    rows = []
    for k, (name, q) in enumerate(zip(recording.channels, quality)):
        side, muscle = clinical_muscle(name) or ("", "")
        rows.append(
            {
                "channel": name,
                "description": descriptions[k],
                "unit": units[k],
                "emg": bool(is_emg_label(name, descriptions[k])),
                "side": side,
                "muscle": muscle,
                "problem": q.problem,
                "rms_uv": q.rms_uv,
            }
        )
    return rows
