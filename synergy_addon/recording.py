"""In-memory recordings: the one type every reader returns.

* :class:`Recording` holds analog channels (EMG in volts, or processed
  envelopes, dimensionless) as an array of shape ``(n_channels, n_samples)``
  so that it reads like the paper's matrix A (D muscles x T samples).
* :class:`MarkerRecording` holds marker trajectories in metres.
* :class:`JointTrajectory` holds joint coordinates (radians for rotations,
  metres for translations), one row per degree of freedom.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .errors import InputError, unknown_name_message


def _row_of(names: list[str], name: str, what: str, source: str) -> int:
    """Position of ``name`` in ``names``; an :class:`InputError` names the nearest ``what``."""
    try:
        return names.index(name)
    except ValueError:
        raise InputError(unknown_name_message(what, name, names), path=source or None) from None


def _times(start_time_s: float, n: int, rate_hz: float) -> np.ndarray:
    """Time in seconds of each of ``n`` samples at ``rate_hz`` from ``start_time_s``."""
    return start_time_s + np.arange(n) / rate_hz


def _check(ok: bool, message: str, source: str) -> None:
    """An :class:`InputError` naming the recording's file (``source``, if any) unless ``ok``."""
    if not ok:
        raise InputError(message, path=source or None)


class _Frames:
    """The frame clock of :class:`MarkerRecording` and :class:`JointTrajectory` (each counts its ``n_frames``)."""

    @property
    def time_s(self) -> np.ndarray:
        """Time of every frame in seconds."""
        return _times(self.start_time_s, self.n_frames, self.rate_hz)


@dataclass(frozen=True)
class Event:
    """A labelled instant of a recording (C3D events, foot strikes, releases)."""

    label: str
    time_s: float
    context: str = ""


@dataclass
class Recording:
    """Analog channels sampled at a common rate.

    Attributes:
        channels: channel names, one per row of ``data``.
        rate_hz: sampling rate in Hz.
        data: samples, shape ``(n_channels, n_samples)``; volts for raw EMG.
        start_time_s: time of the first sample in seconds.
        events: labelled instants, if the file has them.
        source: the file it came from ("" when built in memory).
        units: the unit each channel had in the file (before conversion).
        notes: what the reader skipped or changed, as sentences.
    """

    channels: list[str]
    rate_hz: float
    data: np.ndarray
    start_time_s: float = 0.0
    events: list[Event] = field(default_factory=list)
    source: str = ""
    units: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.channels = [str(c) for c in self.channels]
        self.data = np.atleast_2d(np.asarray(self.data, dtype=float))
        rows = self.data.shape[0]
        _check(
            rows == len(self.channels),
            f"{len(self.channels)} channel names for {rows} rows of samples",
            self.source,
        )
        rate = self.rate_hz
        _check(
            bool(rate) and np.isfinite(rate) and rate > 0,
            f"sampling rate must be positive, got {rate!r} Hz",
            self.source,
        )
        self.rate_hz = float(self.rate_hz)
        if not self.units:
            self.units = ["V"] * len(self.channels)

    @property
    def n_samples(self) -> int:
        return self.data.shape[1]

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.rate_hz

    @property
    def time_s(self) -> np.ndarray:
        """Time of every sample in seconds."""
        return _times(self.start_time_s, self.n_samples, self.rate_hz)

    def index(self, name: str) -> int:
        """Row of channel ``name``; an :class:`InputError` names the nearest one."""
        return _row_of(self.channels, name, "channel", self.source)

    def channel(self, name: str) -> np.ndarray:
        return self.data[self.index(name)]

    def select(self, names: list[str] | tuple[str, ...]) -> Recording:
        """A recording with only ``names``, in that order."""
        rows = [self.index(n) for n in names]
        return replace(
            self,
            channels=list(names),
            data=self.data[rows].copy(),
            units=[self.units[r] for r in rows],
            notes=list(self.notes),
            events=list(self.events),
        )


@dataclass
class MarkerRecording(_Frames):
    """Marker trajectories.

    Attributes:
        labels: marker names.
        rate_hz: frame rate in Hz.
        positions: shape ``(n_frames, n_markers, 3)`` in metres; NaN in gaps.
        start_time_s: time of the first frame.
        events, source, notes: as in :class:`Recording`.
    """

    labels: list[str]
    rate_hz: float
    positions: np.ndarray
    start_time_s: float = 0.0
    events: list[Event] = field(default_factory=list)
    source: str = ""
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.labels = [str(c) for c in self.labels]
        self.positions = np.asarray(self.positions, dtype=float)
        shape = self.positions.shape
        _check(
            self.positions.ndim == 3 and shape[1:] == (len(self.labels), 3),
            f"marker array of shape {shape} does not match {len(self.labels)} labels",
            self.source,
        )
        self.rate_hz = float(self.rate_hz)

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    def index(self, label: str) -> int:
        return _row_of(self.labels, label, "marker", self.source)

    def marker(self, label: str) -> np.ndarray:
        """Trajectory of one marker, shape ``(n_frames, 3)``, metres."""
        return self.positions[:, self.index(label)]


@dataclass
class JointTrajectory(_Frames):
    """Joint coordinates over time.

    Attributes:
        names: coordinate (degree-of-freedom) names.
        rate_hz: frame rate in Hz.
        values: shape ``(n_dofs, n_frames)``; radians for rotations, metres
            for translations.
        start_time_s: time of the first frame.
        source, notes: as in :class:`Recording`.
    """

    names: list[str]
    rate_hz: float
    values: np.ndarray
    start_time_s: float = 0.0
    source: str = ""
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.names = [str(c) for c in self.names]
        self.values = np.atleast_2d(np.asarray(self.values, dtype=float))
        rows = self.values.shape[0]
        _check(rows == len(self.names), f"{len(self.names)} coordinate names for {rows} rows", self.source)
        self.rate_hz = float(self.rate_hz)

    @property
    def n_frames(self) -> int:
        return self.values.shape[1]

    def index(self, name: str) -> int:
        return _row_of(self.names, name, "coordinate", self.source)

    def coordinate(self, name: str) -> np.ndarray:
        return self.values[self.index(name)]
