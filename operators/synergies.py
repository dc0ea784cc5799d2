"""Synergies sub-panel operators: extract W and C from the stored EMG."""

from __future__ import annotations

from dataclasses import dataclass, field

import bpy
import numpy as np

from ..synergy_addon.errors import InputError
from . import store
from .jobs import JobOperator
from .recording import load_recording, windows_array


@dataclass
class ExtractionSettings:
    """The plain settings of one extraction (what the command line takes too).

    ``n = 0`` picks the smallest N whose VAF reaches ``vaf_threshold``.
    ``windows`` are (start, stop) seconds; empty means the whole recording.
    """

    channels: list[str]
    muscles: list[str]
    n: int = 0
    vaf_threshold: float = 0.9
    restarts: int = 10
    seed: int = 0
    windows: list[tuple[float, float]] = field(default_factory=list)
    processing: dict = field(default_factory=dict)


def extract(recording, settings: ExtractionSettings, progress, cancel) -> dict:
    """Envelopes, VAF curve and the synergy set of ``recording`` (no bpy).

    Returns a dict of plain arrays and numbers: ``W`` (D x N), ``C`` (N x T),
    ``envelopes`` (D x T), ``vaf_curve`` (N = 1..n_max), ``n``, ``vaf``,
    ``vaf_per_muscle``, ``rate_hz``, ``boundaries``, ``muscles``, ``settings``.
    """
    from ..synergy_addon.synergies import emg, extraction

    proc = emg.ProcessingSettings(**settings.processing)
    proc.validate()
    selected = recording.select(settings.channels)
    D = len(selected.channels)
    if settings.n > D:
        raise InputError(f"N = {settings.n} synergies for {D} muscles; choose N from 1 to {D}", field="N")
    # The one extraction of the command line and the solve: same curve, same suggested N.
    ex = extraction.extract(
        selected,
        proc,
        n=settings.n or None,
        threshold=settings.vaf_threshold,
        options=extraction.NmfOptions(restarts=settings.restarts, seed=settings.seed),
        windows=settings.windows or None,
        muscles=settings.muscles,
        progress=progress,
        cancel=cancel,
    )
    trials, chosen, n, vafs, A = ex.trials, ex.chosen, ex.chosen.n, ex.vafs, ex.trials.data
    progress(1.0, "Synergies extracted")
    return {
        "W": chosen.W,
        "C": chosen.C,
        "envelopes": A,
        "vaf_curve": np.array(vafs),
        "n": n,
        "vaf": chosen.vaf,
        "vaf_per_muscle": chosen.vaf_per_muscle,
        "rate_hz": trials.rate_hz,
        "boundaries": np.asarray(trials.boundaries),
        "muscles": list(settings.muscles),
        "channels": list(settings.channels),
        "settings": ex.settings.to_dict(),
    }


def settings_from_scene(scene) -> ExtractionSettings:
    """The extraction settings the Recording and Synergies panels show."""
    s = scene.synergy
    used = [c for c in s.channels if c.use]
    if not used:
        raise InputError(
            "no EMG channel is ticked; tick at least one in the Recording panel", field="channels"
        )
    windows = [tuple(w) for w in windows_array(s)]
    meta = store.meta(scene, "recording")
    duration = meta["n_samples"] / meta["rate_hz"] if meta else 0.0
    # One window covering the whole recording is the same as none.
    if len(windows) == 1 and windows[0][0] <= 0.0 and windows[0][1] >= duration - 1e-9:
        windows = []
    return ExtractionSettings(
        channels=[c.name for c in used],
        muscles=[c.muscle or c.name for c in used],
        n=s.n_synergies,
        vaf_threshold=s.vaf_threshold,
        restarts=s.restarts,
        seed=s.seed,
        windows=windows,
        processing={
            "band_low_hz": s.band_low_hz,
            "band_high_hz": s.band_high_hz,
            "lowpass_hz": s.lowpass_hz,
            "target_rate_hz": s.resample_hz,
        },
    )


def store_synergies(scene, result: dict) -> None:
    meta = {k: result[k] for k in ("n", "vaf", "rate_hz", "muscles", "channels", "settings")}
    store.put(
        scene,
        "synergies",
        meta,
        W=result["W"],
        C=result["C"],
        envelopes=result["envelopes"],
        vaf_curve=result["vaf_curve"],
        vaf_per_muscle=result["vaf_per_muscle"],
        boundaries=result["boundaries"],
    )


def plot_image(result: dict, name: str = "Synergies", width: int = 480, height: int = 320):
    """W (bars) and C(t) (curves) drawn into a Blender image, without matplotlib."""
    W, C = np.asarray(result["W"]), np.asarray(result["C"])
    n = W.shape[1]
    img = bpy.data.images.get(name) or bpy.data.images.new(name, width, height)
    if tuple(img.size) != (width, height):
        img.scale(width, height)
    px = np.ones((height, width, 4), dtype=np.float32)
    colours = np.array(
        [[0.12, 0.47, 0.71], [1.0, 0.5, 0.05], [0.17, 0.63, 0.17], [0.84, 0.15, 0.16], [0.58, 0.4, 0.74]]
    )
    row_h = height // max(n, 1)
    half = width // 3
    for k in range(n):
        y0 = height - (k + 1) * row_h  # image rows go bottom-up
        col = np.append(colours[k % len(colours)], 1.0)
        # left third: W as bars, one per muscle
        d = W.shape[0]
        bar_w = max(1, (half - 10) // d)
        for i, w in enumerate(W[:, k]):
            h = int((row_h - 6) * min(max(w, 0.0), 1.0))
            px[y0 + 3 : y0 + 3 + h, 5 + i * bar_w : 5 + (i + 1) * bar_w - 1] = col
        # right two thirds: C(t) as a line
        c = C[k]
        xs = np.linspace(0, c.size - 1, width - half - 10).astype(int)
        top = max(float(c.max()), 1e-12)
        ys = (y0 + 3 + (row_h - 6) * c[xs] / top).astype(int)
        px[np.clip(ys, 0, height - 1), half + 5 + np.arange(xs.size)] = col
        px[y0, :] = (0.7, 0.7, 0.7, 1.0)
    img.pixels.foreach_set(px.ravel())
    img.update()
    return img


class SYNERGY_OT_extract(JobOperator, bpy.types.Operator):
    """Process the EMG (Appendix A) and extract synergies (NMF) with the VAF curve"""

    bl_idname = "synergy.extract"
    bl_label = "Extract Synergies"
    requires = (
        (
            lambda context: store.has(context.scene, "recording"),
            "no EMG recording; import one first (Import EMG)",
        ),
        (
            lambda context: any(c.use for c in context.scene.synergy.channels),
            "no EMG channel is ticked in the Recording panel",
        ),
    )
    job_name = "Extract synergies"

    def prepare(self, context):
        scene = context.scene
        settings = settings_from_scene(scene)
        recording = load_recording(scene)
        return lambda progress, cancel: extract(recording, settings, progress, cancel)

    def apply(self, context, result):
        from . import curves

        store_synergies(context.scene, result)
        plot_image(result)
        # C(t) of the concatenated trials from the first frame; W as properties
        times = np.arange(np.asarray(result["C"]).shape[1]) / float(result["rate_hz"])
        curves.key_synergies(context.scene, result["W"], result["C"], result["muscles"], times)
        self.report(
            {"INFO"},
            f"N = {result['n']} synergies, VAF {100 * result['vaf']:.1f} % "
            f"(curve: {', '.join(f'{100 * v:.1f}' for v in result['vaf_curve'][:6])} %)",
        )


CLASSES = (SYNERGY_OT_extract,)
