"""Load Sample: the generated throwing sample that ships inside the extension.

The zip's ``sample/`` folder (written by ``tools/build_extension.py``) holds
the first three throws of the generated sample (``samples/throwing/``, made
by a seeded reference model, not a recording): raw EMG with events, the
full-body motion and a solve config. The operator imports the EMG into the
scene's Recording the way *Import EMG* does, maps its channels, sets the
trial windows and the subject from the config and makes the config the
Solve panel's, so *Run* solves it. A source checkout has no ``sample/``
folder; there the repository's whole sample (``samples/configs/throwing.toml``)
is loaded instead.
"""

from __future__ import annotations

from pathlib import Path

import bpy

from .recording import import_emg_file
from .safety import IdleOperator

ROOT = Path(__file__).resolve().parents[1]
# The configs the button loads, the first that exists: the zip's cut, then a source checkout's sample.
SAMPLE_CONFIGS = [ROOT / "sample" / "throwing_sample.toml", ROOT / "samples" / "configs" / "throwing.toml"]
NO_SAMPLE = "this copy of the extension has no bundled sample (sample/ folder); import a recording instead"


def sample_config() -> Path | None:
    """The sample's solve config, or None when this install has none."""
    return next((p for p in SAMPLE_CONFIGS if p.is_file()), None)


def load_sample(context, config_path: Path) -> str:
    """Fill the scene from the sample's config: Recording, channels, windows, subject, config.

    Returns the sentence to report. Raises the solver's errors (a config or
    EMG file that does not load); the operator's transaction then puts the
    scene back.
    """
    from ..synergy_addon.config import load_config

    config = load_config(config_path)
    # the config's channels by name, each with its muscle (as Import EMG's Channels and Muscles fields)
    labels, muscles = list(config.emg.muscles.values()), list(config.emg.muscles)
    rec, _notes = import_emg_file(context, str(config.emg.file), ",".join(labels), ",".join(muscles))
    s = context.scene.synergy
    s.windows.clear()
    names = config.trials.names or []
    for k, (start, stop) in enumerate(config.trials.windows):
        w = s.windows.add()
        w.name = names[k] if k < len(names) else f"trial {k + 1}"
        w.start_s, w.stop_s = float(start), float(stop)
    s.window_index = 0
    if len(s.windows):
        s.replay_window = str(min(config.trials.replay, len(s.windows) - 1))
    s.config_path = str(config_path)  # its update copies the config's subject into the Character panel
    return (
        f"generated throwing sample (not a recording): {len(s.windows)} throws, "
        f"{len(rec.channels)} EMG channels, {rec.duration_s:.1f} s from {config_path.parent.name}/; "
        "press Run in the Solve panel"
    )


class SYNERGY_OT_load_sample(IdleOperator, bpy.types.Operator):
    """Load the generated throwing sample that comes with the extension (raw EMG, motion and a solve config of a few throws) into this scene; then press Run in the Solve panel"""

    bl_idname = "synergy.load_sample"
    bl_label = "Load Sample"
    requires = ((lambda context: sample_config() is not None, NO_SAMPLE),)

    def run(self, context):
        self.report({"INFO"}, load_sample(context, sample_config()))
        return {"FINISHED"}


CLASSES = (SYNERGY_OT_load_sample,)
