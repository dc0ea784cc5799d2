"""Recording sub-panel operators for EMG: import it, map its channels onto
the model's muscles, trial windows (by hand or from the recording's events).

The motion and marker importers live in ``recording_motion``; their classes
are registered from this module's ``CLASSES`` with the rest of the panel's.
"""

from __future__ import annotations

import json
import os
import re
import warnings
from pathlib import Path

import bpy
import numpy as np
from bpy.props import CollectionProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..synergy_addon.errors import InputError
from . import store
from .recording_motion import SYNERGY_OT_import_markers, SYNERGY_OT_import_motion
from .safety import IdleOperator, refuse

EMG_EXTENSIONS = (".c3d", ".csv", ".txt", ".tsv", ".sto", ".mot", ".mat")
# Raw EMG above this many samples stays in its file (the path is kept); the
# envelopes, which are small, are always stored.
MAX_STORED_SAMPLES = 5_000_000


def model_muscle_names() -> list[str]:
    """Muscle names the character knows (the solver's Holzbaur 2005 table)."""
    from ..synergy_addon.character.muscles import HOLZBAUR_2005

    return list(HOLZBAUR_2005)


def _tokens(name: str) -> list[str]:
    return [t for t in re.split(r"[^a-z0-9]+", re.sub(r"([a-z])([A-Z])", r"\1_\2", name).lower()) if t]


def guess_muscle(channel: str, muscles: list[str]) -> str:
    """The model muscle a channel most likely records ("" when none fits).

    Each word of the channel must start a word of the muscle in order
    ("Delt_ant" -> deltoid_anterior, "Tri_long" -> triceps_long, "Biceps" ->
    biceps); the muscle with the fewest extra words wins.
    """
    words = _tokens(channel)
    best, best_extra = "", None
    for muscle in muscles:
        target = _tokens(muscle)
        if len(words) > len(target) or not words:
            continue
        if all(t.startswith(w) for w, t in zip(words, target)):
            extra = len(target) - len(words)
            if best_extra is None or extra < best_extra:
                best, best_extra = muscle, extra
    return best


def blend_relative(path: str, start: str | None = None) -> str:
    """``path`` relative to the .blend (``//...``), so a moved project folder still finds it.

    ``start``: the .blend's folder (default: the saved file's); an unsaved
    file, a path already relative or one on another drive (Windows) is
    returned as it is. :func:`bpy.path.abspath` resolves the result.
    """
    if not path or path.startswith("//"):
        return path
    folder = start if start is not None else os.path.dirname(bpy.data.filepath)
    if not folder:
        return path
    try:
        rel = bpy.path.relpath(os.path.abspath(path), start=folder)
    except ValueError:  # another drive
        return path
    return rel.replace(os.sep, "/")


def relative_recording_source(scene, start: str | None = None) -> None:
    """Before a save: the stored recording's ``source`` relative to the .blend (see :func:`blend_relative`)."""
    meta = store.meta(scene, "recording")
    if not meta or not meta.get("source"):
        return
    rel = blend_relative(bpy.path.abspath(meta["source"]), start)
    if rel != meta["source"]:
        scene[store.ROOT]["recording"]["meta"] = json.dumps({**meta, "source": rel}, separators=(",", ":"))


def store_recording(scene, rec) -> None:
    """Keep a Recording in the scene (raw samples when small enough).

    Its ``source`` is kept relative to the .blend when the file is saved
    (:func:`blend_relative`); :func:`load_recording` resolves it.
    """
    meta = {
        "channels": rec.channels,
        "rate_hz": rec.rate_hz,
        "start_time_s": rec.start_time_s,
        "n_samples": rec.n_samples,
        "source": blend_relative(str(rec.source)) if rec.source else "",
        "units": rec.units,
        "notes": rec.notes,
        "events": [[e.label, e.time_s, e.context] for e in rec.events],
        "raw_stored": rec.data.size <= MAX_STORED_SAMPLES,
    }
    arrays = {"data": rec.data} if meta["raw_stored"] else {}
    store.put(scene, "recording", meta, **arrays)


def load_recording(scene):
    """The stored Recording (re-read from its file if its samples were too many to keep)."""
    from ..synergy_addon.errors import InputError
    from ..synergy_addon.recording import Event, Recording

    meta = store.meta(scene, "recording")
    if not meta:
        raise InputError("no EMG recording in this scene; import one first (Recording panel, Import EMG)")
    source = bpy.path.abspath(meta["source"]) if meta["source"] else ""
    if meta["raw_stored"]:
        data = store.array(scene, "recording", "data")
    else:
        from ..synergy_addon.io import read_emg

        data = read_emg(source, meta["channels"]).data
    return Recording(
        channels=meta["channels"],
        rate_hz=meta["rate_hz"],
        data=data,
        start_time_s=meta["start_time_s"],
        events=[Event(label, t, ctx) for label, t, ctx in meta["events"]],
        source=source,
        units=meta["units"],
        notes=meta["notes"],
    )


def _split(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def import_emg_file(context, path: str, channels: str = "", names: str = "") -> tuple[object, list[str]]:
    """Read ``path`` and fill the scene (main thread; EMG files read in well under a second).

    ``channels``: comma-separated labels to read (empty: the channels the
    reader recognises as EMG); ``names``: the muscle each of them records,
    in the same order (empty: guessed from the labels).
    """
    from ..synergy_addon.io import read_emg

    picked, named = _split(channels), _split(names)
    if named and len(named) != len(picked):
        raise InputError(
            f"{len(named)} names for {len(picked)} channels; give one name per channel, in the same order "
            "(or leave the names empty)",
            path=path,
            field="names",
        )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = read_emg(path, picked) if picked else read_emg(path)
    scene = context.scene
    settings = scene.synergy
    store_recording(scene, rec)
    store.remove(scene, "synergies")
    settings.emg_path = str(path)
    settings.channels.clear()
    muscles = model_muscle_names()
    given = dict(zip(picked, named))
    for name, unit in zip(rec.channels, rec.units):
        item = settings.channels.add()
        item.name, item.unit, item.use = name, unit, True
        item.muscle = given.get(name) or guess_muscle(name, muscles) or name
    settings.channel_index = 0
    fill_muscle_names(settings)
    if not len(settings.windows):
        add_window(settings, "whole recording", 0.0, rec.duration_s)
    _default_events(settings, [e.label for e in rec.events])
    return rec, [str(w.message) for w in caught]


def fill_muscle_names(settings) -> None:
    """The model muscles the channel picker offers (the solver's table)."""
    settings.muscle_names.clear()
    for name in model_muscle_names():
        settings.muscle_names.add().name = name


def _default_events(settings, labels: list[str]) -> None:
    """Pick a start and an end label for *Windows from Events* (``... Start`` / ``... End`` when there)."""
    starts = [lab for lab in labels if "start" in lab.lower()]
    ends = [lab for lab in labels if "end" in lab.lower() or "stop" in lab.lower()]
    if starts:
        settings.event_start = starts[0]
    if ends:
        settings.event_end = ends[0]


def windows_from_events(events, start_label: str, end_label: str) -> list[tuple[str, float, float]]:
    """Trial windows (name, start s, stop s) from the recording's events.

    Each ``start_label`` event opens a window that the next ``end_label``
    event after it closes (with the same label: the next occurrence). The
    window takes the start event's context as its name when it has one.
    ``events``: (label, time s, context) triples.
    """
    ordered = sorted(events, key=lambda e: e[1])
    out = []
    for k, (label, t, context) in enumerate(ordered):
        if label != start_label:
            continue
        stop = next((e[1] for e in ordered[k + 1 :] if e[0] == end_label and e[1] > t), None)
        if stop is not None:
            out.append((context or f"trial {len(out) + 1}", float(t), float(stop)))
    return out


class SYNERGY_OT_windows_from_events(IdleOperator, bpy.types.Operator):
    """Replace the trial windows by those the recording's events mark (From event to To event)"""

    bl_idname = "synergy.windows_from_events"
    bl_label = "Windows from Events"
    requires = (
        (
            lambda context: bool(store.meta(context.scene, "recording").get("events", [])),
            "the recording has no events; add windows by hand",
        ),
    )

    def run(self, context):
        settings = context.scene.synergy
        events = store.meta(context.scene, "recording").get("events", [])
        found = windows_from_events(events, settings.event_start, settings.event_end)
        if not found:
            return refuse(
                self,
                context,
                f"no '{settings.event_end}' event follows a '{settings.event_start}' event in the recording; "
                "choose other events",
            )
        settings.windows.clear()
        for name, start, stop in found:
            add_window(settings, name, start, stop)
        settings.window_index = 0
        self.report({"INFO"}, f"{len(found)} trial windows from the '{settings.event_start}' events")
        return {"FINISHED"}


class SYNERGY_OT_import_emg(IdleOperator, bpy.types.Operator, ImportHelper):
    """Import raw EMG (C3D analogs, CSV, OpenSim .sto/.mot, MATLAB .mat)"""

    bl_idname = "synergy.import_emg"
    bl_label = "Import EMG"

    filter_glob: StringProperty(default=";".join(f"*{e}" for e in EMG_EXTENSIONS), options={"HIDDEN"})
    directory: StringProperty(subtype="DIR_PATH", options={"HIDDEN", "SKIP_SAVE"})
    files: CollectionProperty(type=bpy.types.OperatorFileListElement, options={"HIDDEN", "SKIP_SAVE"})
    channels: StringProperty(
        name="Channels",
        description="Labels of the channels to read, comma-separated (empty: those named like EMG)",
    )
    names: StringProperty(
        name="Muscles",
        description="The muscle each channel records, comma-separated in the same order (empty: guessed)",
    )

    def draw(self, context):
        col = self.layout.column()
        col.prop(self, "channels")
        col.prop(self, "names")

    def invoke(self, context, event):
        # Dropped on the viewport (FileHandler): the path is given, no browser.
        if self.filepath or (self.directory and len(self.files) and self.files[0].name):
            return self.execute(context)
        return super().invoke(context, event)

    def run(self, context):
        path = self.filepath
        if self.directory and len(self.files) and self.files[0].name:
            path = str(Path(self.directory) / self.files[0].name)
        rec, notes = import_emg_file(context, bpy.path.abspath(path), self.channels, self.names)
        for note in notes:
            self.report({"WARNING"}, note)
        self.report(
            {"INFO"},
            f"{len(rec.channels)} EMG channels at {rec.rate_hz:g} Hz, {rec.duration_s:.2f} s from {Path(path).name}",
        )
        return {"FINISHED"}


class SYNERGY_OT_window_add(IdleOperator, bpy.types.Operator):
    """Add a trial window (seconds of the EMG recording)"""

    bl_idname = "synergy.window_add"
    bl_label = "Add Trial Window"

    def run(self, context):
        settings = context.scene.synergy
        duration = store.meta(context.scene, "recording")
        stop = duration["n_samples"] / duration["rate_hz"] if duration else 1.0
        add_window(settings, f"trial {len(settings.windows) + 1}", 0.0, stop)
        settings.window_index = len(settings.windows) - 1
        return {"FINISHED"}


class SYNERGY_OT_window_remove(IdleOperator, bpy.types.Operator):
    """Remove the selected trial window"""

    bl_idname = "synergy.window_remove"
    bl_label = "Remove Trial Window"
    requires = (
        (lambda context: len(context.scene.synergy.windows) > 0, "there is no trial window to remove"),
    )

    def run(self, context):
        settings = context.scene.synergy
        settings.windows.remove(settings.window_index)
        settings.window_index = max(0, min(settings.window_index, len(settings.windows) - 1))
        return {"FINISHED"}


class SYNERGY_FH_emg(bpy.types.FileHandler):
    """Drag and drop of EMG files onto the 3D Viewport."""

    bl_idname = "SYNERGY_FH_emg"
    bl_label = "Synergy EMG"
    bl_import_operator = "synergy.import_emg"
    bl_file_extensions = ";".join(EMG_EXTENSIONS)

    @classmethod
    def poll_drop(cls, context):
        return context.area is not None and context.area.type == "VIEW_3D"


def menu_import(self, context):
    self.layout.operator(SYNERGY_OT_import_emg.bl_idname, text="EMG for Synergy (.c3d, .csv, .sto, .mat)")


def add_window(settings, name: str, start_s: float, stop_s: float) -> None:
    """Append a trial window (seconds of the EMG recording) to the Recording panel's list."""
    w = settings.windows.add()
    w.name, w.start_s, w.stop_s = name, start_s, stop_s


def windows_array(settings) -> np.ndarray:
    """Trial windows as an (n, 2) array of seconds."""
    return np.array([[w.start_s, w.stop_s] for w in settings.windows], dtype=float).reshape(-1, 2)


CLASSES = (
    SYNERGY_OT_import_emg,
    SYNERGY_OT_import_motion,
    SYNERGY_OT_import_markers,
    SYNERGY_OT_window_add,
    SYNERGY_OT_window_remove,
    SYNERGY_OT_windows_from_events,
    SYNERGY_FH_emg,
)
