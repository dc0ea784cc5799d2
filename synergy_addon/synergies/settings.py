"""The settings of EMG processing (paper, Appendix A), with its options as enums.

Options are :class:`Choice` enums: their members are the strings of the
TOML config and the command line (``Normalisation.PEAK == "peak"``), and
:meth:`Choice.parse` refuses a misspelling with one sentence naming the
field, the choices and the nearest one.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from ..choices import Choice
from ..errors import ConfigError


class Normalisation(Choice):
    """Per-muscle normalisation of the envelopes (Appendix A)."""

    PEAK = "peak"  # by the muscle's peak across all trials
    MVC = "mvc"  # by the peak envelope of a maximum-voluntary-contraction recording
    NONE = "none"


class EcgMethod(Choice):
    """ECG artefact removal before the band-pass (:func:`remove_ecg`)."""

    NONE = "none"
    ICA = "ica"  # FastICA; ECG-like components high-passed
    HIGHPASS = "highpass"  # every channel high-passed at ecg_highpass_hz


# The spellings, for argparse choices and the config reference.
NORMALISATIONS = tuple(m.value for m in Normalisation)
ECG_METHODS = tuple(m.value for m in EcgMethod)


@dataclass
class ProcessingSettings:
    """How raw EMG becomes envelopes. Defaults follow the paper's Appendix A.

    Attributes:
        band_low_hz, band_high_hz: band-pass edges in Hz (10-450).
        band_order: order of the Butterworth design passed to scipy for the
            band-pass (4: each edge rolls off like a 4th-order filter); run
            forward and backward, so the magnitude is squared (0.5 at the
            edges) and the phase is zero.
        lowpass_hz: low-pass cut-off of the envelope in Hz (6).
        lowpass_order: Butterworth order of the low-pass (4), zero-phase too.
        rectify: full-wave rectification (|x|); False only for signals that
            are envelopes already.
        target_rate_hz: rate of the envelopes in Hz (100, the kinematic
            rate); None keeps the EMG rate.
        normalise: "peak" (per muscle by its peak across all trials),
            "mvc" (by the peak envelope of an MVC recording) or "none".
        ecg: "none", "ica" (FastICA, ECG-like components high-passed) or
            "highpass" (every channel high-passed at ``ecg_highpass_hz``).
        ecg_highpass_hz: cut-off of the ECG high-pass in Hz (30, as in
            Willigenburg et al. 2012).
        max_gap_s: longest NaN gap filled by interpolation, in seconds.
        saturation_fraction: a channel with more than this fraction of its
            samples at its extreme value is reported as saturated (warning).
        envelope_input: the channels are envelopes or activations already
            (e.g. an OpenSim activation .sto): no ECG removal, band-pass,
            rectification or low-pass; only gaps, resampling and normalisation.
    """

    band_low_hz: float = 10.0
    band_high_hz: float = 450.0
    band_order: int = 4
    lowpass_hz: float = 6.0
    lowpass_order: int = 4
    rectify: bool = True
    target_rate_hz: float | None = 100.0
    normalise: Normalisation = Normalisation.PEAK
    ecg: EcgMethod = EcgMethod.NONE
    ecg_highpass_hz: float = 30.0
    max_gap_s: float = 0.05
    saturation_fraction: float = 0.01
    envelope_input: bool = False

    def __post_init__(self) -> None:
        # Known spellings become members; an unknown one is refused by validate(),
        # which every caller runs, so a config error keeps its file and field.
        for name, kind in (("normalise", Normalisation), ("ecg", EcgMethod)):
            value = getattr(self, name)
            if value in kind._value2member_map_:
                setattr(self, name, kind(value))

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first invalid setting."""
        checks = [
            ("band_low_hz", self.band_low_hz > 0, "must be positive"),
            ("band_high_hz", self.band_high_hz > self.band_low_hz, "must be above band_low_hz"),
            (
                "band_order",
                int(self.band_order) == self.band_order and 1 <= self.band_order <= 10,
                "must be 1-10",
            ),
            ("lowpass_hz", self.lowpass_hz > 0, "must be positive"),
            (
                "lowpass_order",
                int(self.lowpass_order) == self.lowpass_order and 1 <= self.lowpass_order <= 10,
                "must be 1-10",
            ),
            (
                "target_rate_hz",
                self.target_rate_hz is None or self.target_rate_hz > 0,
                "must be positive or None",
            ),
            ("max_gap_s", self.max_gap_s >= 0, "must be zero or positive"),
            ("saturation_fraction", 0 < self.saturation_fraction <= 1, "must be in (0, 1]"),
            ("ecg_highpass_hz", self.ecg_highpass_hz > 0, "must be positive"),
        ]
        for name, ok, what in checks:
            if not ok:
                raise ConfigError(f"{what}, got {getattr(self, name)!r}", field=name)
        self.normalise = Normalisation.parse(self.normalise, "normalise", "normalisation")
        self.ecg = EcgMethod.parse(self.ecg, "ecg", "ECG method")

    def to_dict(self) -> dict:
        """The settings as plain JSON values (options by their spelling)."""
        return {k: (v.value if isinstance(v, Choice) else v) for k, v in asdict(self).items()}
