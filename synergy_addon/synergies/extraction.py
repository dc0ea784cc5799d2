"""One synergy extraction: raw EMG to envelopes, trials, the VAF curve, the suggested N, W and C.

The command line (``extract``), the solve (:func:`pipeline.run_pipeline`)
and the Blender panel (``operators/synergies.py``) all call :func:`extract`,
so the same recording and settings give the same VAF curve, the same
suggested N and the same W and C everywhere.

The steps:

1. The input kind: raw EMG (band-pass, rectify, low-pass) or envelopes and
   activations (only resampled and normalised); "auto" takes envelopes when
   every channel is dimensionless, as in OpenSim activation files.
2. :func:`emg.process_emg`, then the trials (time windows, a pair of event
   labels, onset detection or the whole recording). With
   ``normalise="peak"`` the peak is taken over the trials only, after
   cutting, so what lies between trials does not set the scale.
3. The VAF curve for N = 1..D by :func:`nmf.vaf_curve`: every point up to
   two past the first N reaching the threshold gets the full restarts, the
   tail one restart (it only draws the curve).
4. N: the one given, or the smallest whose VAF reaches the threshold; a
   chosen tail point is recomputed with the full restarts.

Public API: :class:`NmfOptions`, :class:`InputKind`, :class:`Extraction`,
:func:`prepare_trials`, :func:`synergies_with_curve`, :func:`extract`.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from ..errors import InputError, SynergyWarning
from ..logs import get_logger
from ..progress import CancelToken, ProgressCallback, no_progress, subrange
from ..recording import Recording
from .emg import Choice, Normalisation, ProcessingSettings, TrialSet, looks_like_envelopes, process_emg
from .nmf import NmfOptions, SynergySet, extract_synergies, suggest_n, vaf_curve

DEFAULT_THRESHOLD = 0.9

log = get_logger(__name__)


class InputKind(Choice):
    """What the channels hold: raw EMG, envelopes (or activations), or "auto" (decide from the units)."""

    AUTO = "auto"
    EMG = "emg"
    ENVELOPE = "envelope"


@dataclass
class Extraction:
    """Everything :func:`extract` computed.

    Attributes:
        trials: the concatenated envelopes A (D x T) and their trial boundaries.
        curve: synergy sets for N = 1..D (the VAF curve).
        chosen: the synergy set of the chosen N.
        suggested_n: smallest N whose VAF reaches ``threshold``.
        threshold: the VAF threshold (fraction).
        n_given: whether N was given rather than suggested.
        settings: the processing settings used (after the input kind was decided).
        notes: what processing changed or skipped, as sentences.
        nmf: the NMF options, as a dict (for files).
        envelopes: the processed recording before it was cut into trials.
    """

    trials: TrialSet
    curve: list[SynergySet]
    chosen: SynergySet
    suggested_n: int
    threshold: float
    n_given: bool
    settings: ProcessingSettings
    notes: list[str] = field(default_factory=list)
    nmf: dict = field(default_factory=dict)
    envelopes: Recording | None = None

    @property
    def vafs(self) -> list[float]:
        """The VAF curve as fractions, N = 1..D."""
        return [float(s.vaf) for s in self.curve]


def _decide_input(recording: Recording, settings: ProcessingSettings, kind: InputKind) -> tuple:
    """The settings for ``kind`` (envelope_input set) and the note saying what was decided."""
    if kind == InputKind.AUTO and not settings.envelope_input and looks_like_envelopes(recording):
        log.info("input kind: envelope (auto: every channel is dimensionless)")
        msg = (
            f"{recording.source or 'the recording'}: every channel is dimensionless (activations or "
            "envelopes), so band-pass, rectification and low-pass were skipped; pass --input emg to filter"
        )
        warnings.warn(msg, SynergyWarning, stacklevel=3)
        return replace(settings, envelope_input=True), [msg]
    if kind != InputKind.AUTO:
        log.info("input kind: %s (given)", kind)
        return replace(settings, envelope_input=kind == InputKind.ENVELOPE), []
    why = "the settings say envelopes" if settings.envelope_input else "the channels have units"
    log.info("input kind: %s (auto: %s)", "envelope" if settings.envelope_input else "emg", why)
    return settings, []


def prepare_trials(
    recording: Recording,
    settings: ProcessingSettings,
    *,
    windows: Sequence[tuple[float, float]] | None = None,
    events: tuple[str, str] | None = None,
    onsets: bool = False,
    mvc: Recording | None = None,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> tuple[TrialSet, Recording]:
    """Envelopes of ``recording`` and the trials cut from them (windows in seconds).

    With ``normalise="peak"`` and trials cut, each muscle is divided by its
    peak across the trials only. Returns ``(trials, envelopes)``.
    """
    cutting = windows is not None or events is not None or onsets
    peak_after = cutting and settings.normalise == Normalisation.PEAK
    proc = replace(settings, normalise=Normalisation.NONE) if peak_after else settings
    env = process_emg(recording, proc, mvc=mvc, progress=progress, cancel=cancel)
    if windows is not None:
        trials, how = TrialSet.from_windows(env, list(windows)), "windows"
    elif events is not None:
        trials, how = TrialSet.from_events(env, *events), "events"
    elif onsets:
        trials, how = TrialSet.from_onsets(env), "onsets"
    else:
        trials, how = TrialSet.whole(env), "the whole recording"
    log.info(
        "trials (%s): %d, %d samples at %g Hz; normalised by %s%s",
        how,
        trials.n_trials,
        trials.data.shape[1],
        trials.rate_hz,
        settings.normalise,
        " across the trials" if peak_after else "",
    )
    return (trials.normalised_by_peak() if peak_after else trials), env


def synergies_with_curve(
    trials: TrialSet,
    n: int | None = None,
    *,
    threshold: float = DEFAULT_THRESHOLD,
    options: NmfOptions | None = None,
    muscles: Sequence[str] | None = None,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> tuple[list[SynergySet], SynergySet, int]:
    """The VAF curve N = 1..D of ``trials.data``, the chosen set and the suggested N.

    ``n`` None picks the suggested N. ``muscles`` names the rows of W
    (default: the trials' channels); ``options`` default to :class:`NmfOptions`'s.
    Returns ``(curve, chosen, suggested_n)``.
    """
    options = options or NmfOptions()
    D = trials.data.shape[0]
    kwargs = {**options.to_dict(), "muscles": list(muscles or trials.channels), "rate_hz": trials.rate_hz}
    curve = vaf_curve(
        trials.data, D, threshold=threshold, progress=subrange(progress, 0.0, 0.95), cancel=cancel, **kwargs
    )
    suggested = suggest_n([s.vaf for s in curve], threshold)
    _log_suggestion(curve, suggested, threshold)
    chosen_n = suggested if n is None else n
    log.info("N = %d chosen (%s)", chosen_n, "suggested" if n is None else "given")
    if curve[chosen_n - 1].restarts < options.restarts:
        # A tail point of the curve was chosen: give it the full restarts.
        curve[chosen_n - 1] = extract_synergies(
            trials.data, chosen_n, progress=subrange(progress, 0.95, 1.0), cancel=cancel, **kwargs
        )
    progress(1.0, f"synergies, N = {chosen_n}")
    return curve, curve[chosen_n - 1], suggested


def _log_suggestion(curve: list[SynergySet], suggested: int, threshold: float) -> None:
    vaf = curve[suggested - 1].vaf
    if vaf >= threshold:
        log.info(
            "suggested N = %d: VAF %.1f %% (the first to reach %g %%)", suggested, 100 * vaf, 100 * threshold
        )
    else:
        log.info(
            "suggested N = %d: VAF %.1f %%, no N reaches %g %%: the largest tried",
            suggested,
            100 * vaf,
            100 * threshold,
        )


def extract(
    recording: Recording,
    settings: ProcessingSettings | None = None,
    *,
    n: int | None = None,
    threshold: float = DEFAULT_THRESHOLD,
    options: NmfOptions | None = None,
    windows: Sequence[tuple[float, float]] | None = None,
    events: tuple[str, str] | None = None,
    onsets: bool = False,
    mvc: Recording | None = None,
    input_kind: str = InputKind.AUTO,
    muscles: Sequence[str] | None = None,
    progress: ProgressCallback = no_progress,
    cancel: CancelToken | None = None,
) -> Extraction:
    """Process ``recording`` (raw EMG in volts, or envelopes) and extract its synergies.

    Trials come from ``windows`` (seconds), an ``events`` pair of labels
    (start, stop), onset detection (``onsets``) or, by default, the whole
    recording. ``n`` None suggests N from ``threshold`` (VAF fraction).
    ``input_kind``: "emg", "envelope" or "auto" (:class:`InputKind`).
    ``muscles`` names the rows of W (default: the channel names).
    """
    settings = settings or ProcessingSettings()
    settings.validate()
    options = options or NmfOptions()
    settings, notes = _decide_input(
        recording, settings, InputKind.parse(input_kind, "input", "input kind", InputError)
    )
    D = len(recording.channels)
    if n is not None and not 1 <= n <= D:
        why = "N must be at least 1" if n < 1 else f"only {D} muscles were read"
        raise InputError(
            f"{n} synergies were asked for but {why}; choose N between 1 and {D}",
            path=recording.source or None,
            field="n",
        )
    trials, env = prepare_trials(
        recording, settings, windows=windows, events=events, onsets=onsets, mvc=mvc,
        progress=subrange(progress, 0.0, 0.3), cancel=cancel,
    )  # fmt: skip
    curve, chosen, suggested = synergies_with_curve(
        trials, n, threshold=threshold, options=options, muscles=muscles,
        progress=subrange(progress, 0.3, 1.0), cancel=cancel,
    )  # fmt: skip
    notes += [s for s in env.notes if not s.startswith("processing settings:")]
    if not chosen.converged:
        notes.append(
            f"NMF with N = {chosen.n} stopped after {chosen.iterations} iterations without converging; "
            "the best run is kept"
        )
    return Extraction(
        trials=trials,
        curve=curve,
        chosen=chosen,
        suggested_n=suggested,
        threshold=threshold,
        n_given=n is not None,
        settings=settings,
        notes=notes,
        nmf=options.to_dict(),
        envelopes=env,
    )
