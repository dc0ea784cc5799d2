"""Trials: envelopes cut by time windows, C3D event pairs or onset detection, and concatenated.

:class:`TrialSet` is the paper's matrix A of concatenated trials with the
boundaries kept, so one trial's coefficients can be taken back out;
:func:`parse_windows` reads ``"0.5:2.0,3:4.5"`` (seconds).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import ConfigError, InputError, unknown_name_message
from ..recording import Recording


@dataclass
class TrialSet:
    """Trials cut from envelopes and concatenated (the paper's matrix A).

    Attributes:
        channels: muscle names (rows of ``data``).
        rate_hz: sample rate of the envelopes in Hz.
        data: concatenated envelopes, shape (D, T).
        boundaries: sample index where each trial starts, plus T at the end
            (length n_trials + 1).
        labels: one label per trial.
        windows_s: (start, stop) of each trial in the recording's time, s.
        source: the file the trials came from.
    """

    channels: list[str]
    rate_hz: float
    data: np.ndarray
    boundaries: np.ndarray
    labels: list[str]
    windows_s: list[tuple[float, float]] = field(default_factory=list)
    source: str = ""

    @property
    def n_trials(self) -> int:
        return len(self.labels)

    def _check_index(self, i: int) -> int:
        if not -self.n_trials <= i < self.n_trials:
            raise InputError(
                f"trial {i} does not exist; there are {self.n_trials} trials", path=self.source or None
            )
        return i % self.n_trials

    def trial(self, i: int) -> Recording:
        """The envelopes of trial ``i`` alone."""
        i = self._check_index(i)
        a, b = self.boundaries[i], self.boundaries[i + 1]
        start = self.windows_s[i][0] if self.windows_s else a / self.rate_hz
        return Recording(
            channels=list(self.channels),
            rate_hz=self.rate_hz,
            data=self.data[:, a:b].copy(),
            start_time_s=start,
            source=self.source,
            units=["1"] * len(self.channels),
            notes=[f"trial {self.labels[i]}"],
        )

    def coefficients_of_trial(self, C: np.ndarray, i: int) -> np.ndarray:
        """The columns of C (N x T, over the concatenated trials) that belong to trial ``i``."""
        C = np.asarray(C)
        if C.ndim != 2 or C.shape[1] != self.data.shape[1]:
            raise InputError(
                f"coefficients of shape {C.shape} do not span the {self.data.shape[1]} samples of the trials"
            )
        i = self._check_index(i)
        return C[:, self.boundaries[i] : self.boundaries[i + 1]]

    def time_s(self) -> np.ndarray:
        """Time over the concatenation, s (continuous, starting at 0)."""
        return np.arange(self.data.shape[1]) / self.rate_hz

    def normalised_by_peak(self) -> TrialSet:
        """The same trials with each muscle divided by its peak across all of them."""
        peak = self.data.max(axis=1)
        for name, p in zip(self.channels, peak):
            if not p > 0:
                raise InputError("no activity in any trial", path=self.source or None, channel=name)
        return replace(self, data=self.data / peak[:, None])

    # ----------------------------------------------------------- constructors

    @classmethod
    def whole(cls, envelopes: Recording) -> TrialSet:
        """The whole recording as a single trial."""
        end = envelopes.start_time_s + envelopes.n_samples / envelopes.rate_hz
        return cls.from_windows(envelopes, [(envelopes.start_time_s, end)], labels=["all"])

    @classmethod
    def from_recordings(cls, envelopes: Sequence[Recording], labels: Sequence[str] | None = None) -> TrialSet:
        """One trial per envelope recording (all at the same rate, same channels)."""
        envelopes = list(envelopes)
        if not envelopes:
            raise InputError("no trial recordings were given")
        first = envelopes[0]
        for e in envelopes[1:]:
            if e.channels != first.channels:
                raise InputError(
                    "the trials do not have the same channels in the same order", path=e.source or None
                )
            if e.rate_hz != first.rate_hz:
                raise InputError(
                    f"rate {e.rate_hz:g} Hz differs from the first trial's {first.rate_hz:g} Hz; "
                    "process all trials to the same target rate",
                    path=e.source or None,
                )
        lengths = [e.n_samples for e in envelopes]
        bounds = np.concatenate(([0], np.cumsum(lengths))).astype(int)
        labels = (
            list(labels)
            if labels is not None
            else [e.source or f"trial {k + 1}" for k, e in enumerate(envelopes)]
        )
        windows = [(e.start_time_s, e.start_time_s + e.n_samples / e.rate_hz) for e in envelopes]
        return cls(
            channels=list(first.channels),
            rate_hz=first.rate_hz,
            data=np.hstack([e.data for e in envelopes]),
            boundaries=bounds,
            labels=labels,
            windows_s=windows,
            source=first.source,
        )

    @classmethod
    def from_windows(
        cls, envelopes: Recording, windows: Sequence[tuple[float, float]], labels: Sequence[str] | None = None
    ) -> TrialSet:
        """Trials between the given (start, stop) times in seconds (recording time)."""
        windows = [(float(a), float(b)) for a, b in windows]
        if not windows:
            raise InputError("no trial windows were given", path=envelopes.source or None)
        rate = envelopes.rate_hz
        t0 = envelopes.start_time_s
        t_end = t0 + envelopes.n_samples / rate
        pieces, bounds = [], [0]
        for k, (a, b) in enumerate(windows):
            name = f"window {k + 1} ({a:g}-{b:g} s)"
            if not b > a:
                raise InputError(
                    f"{name} does not end after it starts", path=envelopes.source or None, field="windows"
                )
            if a < t0 - 0.5 / rate or b > t_end + 0.5 / rate:
                raise InputError(
                    f"{name} lies outside the recording ({t0:g}-{t_end:g} s); choose windows inside it",
                    path=envelopes.source or None,
                    field="windows",
                )
            i0 = max(0, int(math.ceil((a - t0) * rate - 1e-6)))
            i1 = min(envelopes.n_samples, int(math.ceil((b - t0) * rate - 1e-6)))
            if i1 - i0 < 2:
                raise InputError(
                    f"{name} holds fewer than 2 samples at {rate:g} Hz",
                    path=envelopes.source or None,
                    field="windows",
                )
            pieces.append(envelopes.data[:, i0:i1])
            bounds.append(bounds[-1] + i1 - i0)
        labels = list(labels) if labels is not None else [f"trial {k + 1}" for k in range(len(windows))]
        if len(labels) != len(windows):
            raise InputError(f"{len(labels)} labels for {len(windows)} trial windows")
        return cls(
            channels=list(envelopes.channels),
            rate_hz=rate,
            data=np.hstack(pieces),
            boundaries=np.asarray(bounds, dtype=int),
            labels=labels,
            windows_s=windows,
            source=envelopes.source,
        )

    @classmethod
    def from_events(cls, envelopes: Recording, start_label: str, stop_label: str) -> TrialSet:
        """Trials from pairs of events: each ``start_label`` to the next ``stop_label``.

        Event times are in the recording's time base (as ``Recording.time_s``).
        """
        events = sorted(envelopes.events, key=lambda e: e.time_s)
        labels_present = sorted({e.label for e in events})
        for lab in (start_label, stop_label):
            if lab not in labels_present:
                raise InputError(
                    unknown_name_message("event", lab, labels_present), path=envelopes.source or None
                )
        windows = []
        open_t = None
        for e in events:
            if e.label == start_label and open_t is None:
                open_t = e.time_s
            elif e.label == stop_label and open_t is not None:
                if e.time_s > open_t:
                    windows.append((open_t, e.time_s))
                open_t = None
        if not windows:
            raise InputError(
                f"no '{start_label}' event is followed by a '{stop_label}' event",
                path=envelopes.source or None,
            )
        return cls.from_windows(envelopes, windows)

    @classmethod
    def from_onsets(
        cls,
        envelopes: Recording,
        *,
        threshold: float = 0.2,
        min_duration_s: float = 0.2,
        merge_gap_s: float = 0.2,
        pad_s: float = 0.1,
    ) -> TrialSet:
        """Trials found by onset detection on the envelopes.

        The activity signal is the mean over muscles of each envelope divided
        by its own peak. A trial is a stretch where it stays above
        ``baseline + threshold * (peak - baseline)`` (baseline: its 5th
        percentile); stretches closer than ``merge_gap_s`` are merged, those
        shorter than ``min_duration_s`` dropped, and each is widened by
        ``pad_s`` on both sides (within the recording).
        """
        if not 0 < threshold < 1:
            raise ConfigError(f"onset threshold is a fraction in (0, 1), got {threshold}", field="threshold")
        data = envelopes.data
        peak = data.max(axis=1, keepdims=True)
        peak[peak == 0] = 1.0
        activity = np.mean(data / peak, axis=0)
        base = float(np.percentile(activity, 5))
        level = base + threshold * (float(activity.max()) - base)
        above = activity > level
        edges = np.diff(np.concatenate(([0], above.view(np.int8), [0])))
        starts = list(np.flatnonzero(edges == 1))
        stops = list(np.flatnonzero(edges == -1))
        rate = envelopes.rate_hz
        merged = []
        for a, b in zip(starts, stops):
            if merged and (a - merged[-1][1]) / rate < merge_gap_s:
                merged[-1][1] = b
            else:
                merged.append([a, b])
        merged = [(a, b) for a, b in merged if (b - a) / rate >= min_duration_s]
        if not merged:
            raise InputError(
                f"onset detection found no burst above {threshold:.0%} of the activity range lasting "
                f"{min_duration_s:g} s; give trial windows instead",
                path=envelopes.source or None,
            )
        pad = int(round(pad_s * rate))
        t0 = envelopes.start_time_s
        windows = [
            (t0 + max(0, a - pad) / rate, t0 + min(envelopes.n_samples, b + pad) / rate) for a, b in merged
        ]
        return cls.from_windows(envelopes, windows)


def parse_windows(text: str) -> list[tuple[float, float]]:
    """Parse ``"0.5:2.0,3:4.5"`` into [(0.5, 2.0), (3.0, 4.5)] (seconds)."""
    out = []
    for k, part in enumerate(p for p in text.split(",") if p.strip()):
        try:
            a, b = part.split(":")
            out.append((float(a), float(b)))
        except ValueError:
            raise InputError(
                f"trial window {k + 1} ('{part.strip()}') is not START:STOP in seconds, e.g. 0.5:2.0",
                field="windows",
            ) from None
    if not out:
        raise InputError(f"no trial windows in '{text}'; write them as 0.5:2.0,3:4.5", field="windows")
    return out
