"""Recording sub-panel operators: import EMG and motion, map channels and
bones onto the model, trial windows."""

from __future__ import annotations

import difflib
import re
import warnings
from pathlib import Path

import bpy
import numpy as np
from bpy.props import CollectionProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..synergy_addon.errors import SynergyError
from . import store
from .retarget import FPS_KEY, FRAME_START_KEY, RECORDING_KEY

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


def store_recording(scene, rec) -> None:
    """Keep a Recording in the scene (raw samples when small enough)."""
    meta = {
        "channels": rec.channels,
        "rate_hz": rec.rate_hz,
        "start_time_s": rec.start_time_s,
        "n_samples": rec.n_samples,
        "source": str(rec.source),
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
    if meta["raw_stored"]:
        data = store.array(scene, "recording", "data")
    else:
        from ..synergy_addon.io import read_emg

        data = read_emg(meta["source"], meta["channels"]).data
    return Recording(
        channels=meta["channels"],
        rate_hz=meta["rate_hz"],
        data=data,
        start_time_s=meta["start_time_s"],
        events=[Event(label, t, ctx) for label, t, ctx in meta["events"]],
        source=meta["source"],
        units=meta["units"],
        notes=meta["notes"],
    )


def import_emg_file(context, path: str) -> tuple[object, list[str]]:
    """Read ``path`` and fill the scene (main thread; EMG files read in well under a second)."""
    from ..synergy_addon.io import read_emg

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = read_emg(path)
    scene = context.scene
    settings = scene.synergy
    store_recording(scene, rec)
    store.remove(scene, "synergies")
    settings.emg_path = str(path)
    settings.channels.clear()
    muscles = model_muscle_names()
    for name, unit in zip(rec.channels, rec.units):
        item = settings.channels.add()
        item.name, item.unit, item.muscle, item.use = name, unit, guess_muscle(name, muscles) or name, True
    settings.channel_index = 0
    if not len(settings.windows):
        w = settings.windows.add()
        w.name, w.start_s, w.stop_s = "whole recording", 0.0, rec.duration_s
    return rec, [str(w.message) for w in caught]


class SYNERGY_OT_import_emg(bpy.types.Operator, ImportHelper):
    """Import raw EMG (C3D analogs, CSV, OpenSim .sto/.mot, MATLAB .mat)"""

    bl_idname = "synergy.import_emg"
    bl_label = "Import EMG"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default=";".join(f"*{e}" for e in EMG_EXTENSIONS), options={"HIDDEN"})
    directory: StringProperty(subtype="DIR_PATH", options={"HIDDEN", "SKIP_SAVE"})
    files: CollectionProperty(type=bpy.types.OperatorFileListElement, options={"HIDDEN", "SKIP_SAVE"})

    def invoke(self, context, event):
        # Dropped on the viewport (FileHandler): the path is given, no browser.
        if self.filepath or (self.directory and len(self.files) and self.files[0].name):
            return self.execute(context)
        return super().invoke(context, event)

    def execute(self, context):
        path = self.filepath
        if self.directory and len(self.files) and self.files[0].name:
            path = str(Path(self.directory) / self.files[0].name)
        try:
            rec, notes = import_emg_file(context, bpy.path.abspath(path))
        except SynergyError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        for note in notes:
            self.report({"WARNING"}, note)
        self.report(
            {"INFO"},
            f"{len(rec.channels)} EMG channels at {rec.rate_hz:g} Hz, {rec.duration_s:.2f} s from {Path(path).name}",
        )
        return {"FINISHED"}


def enable_addon(module: str) -> None:
    """Enable a bundled add-on (io_anim_bvh, io_scene_fbx) if it is off."""
    import addon_utils

    loaded_default, loaded_state = addon_utils.check(module)
    if not loaded_state:
        addon_utils.enable(module, default_set=True)


class SYNERGY_OT_import_motion(bpy.types.Operator, ImportHelper):
    """Import a motion (BVH or FBX) with Blender's own importers and make it the armature to drive"""

    bl_idname = "synergy.import_motion"
    bl_label = "Import Motion"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.bvh;*.fbx", options={"HIDDEN"})

    def execute(self, context):
        path = Path(bpy.path.abspath(self.filepath))
        ext = path.suffix.lower()
        if not path.is_file():
            self.report({"ERROR"}, f"{path}: no such file; check the path")
            return {"CANCELLED"}
        before = set(bpy.data.objects)
        try:
            if ext == ".bvh":
                enable_addon("io_anim_bvh")
                bpy.ops.import_anim.bvh(
                    filepath=str(path),
                    frame_start=1,
                    use_fps_scale=False,
                    update_scene_fps=False,
                    update_scene_duration=True,
                )
            elif ext == ".fbx":
                enable_addon("io_scene_fbx")
                bpy.ops.import_scene.fbx(filepath=str(path))
            else:
                self.report({"ERROR"}, f"{path}: motion is imported from .bvh or .fbx files, not '{ext}'")
                return {"CANCELLED"}
        except RuntimeError as exc:
            self.report({"ERROR"}, f"{path}: the importer failed: {exc}")
            return {"CANCELLED"}
        armatures = [o for o in bpy.data.objects if o not in before and o.type == "ARMATURE"]
        if not armatures:
            self.report({"ERROR"}, f"{path}: the file holds no armature")
            return {"CANCELLED"}
        settings = context.scene.synergy
        arm = armatures[0]
        # where the importer put the samples, so a result can be keyed back onto them
        arm[FRAME_START_KEY] = 1.0
        if ext == ".bvh":
            arm[FPS_KEY] = _bvh_rate(path) or context.scene.render.fps / context.scene.render.fps_base
        else:
            arm[FPS_KEY] = context.scene.render.fps / context.scene.render.fps_base
        if arm.animation_data is not None and arm.animation_data.action is not None:
            arm.animation_data.action.use_fake_user = True
            arm[RECORDING_KEY] = arm.animation_data.action.name
        settings.armature = arm
        settings.motion_path = str(path)
        guess_dof_mapping(settings, armatures[0], path)
        self.report({"INFO"}, f"armature '{armatures[0].name}' with {len(armatures[0].data.bones)} bones")
        return {"FINISHED"}


def _bvh_rate(path: Path) -> float:
    """Frames per second of a BVH file (its ``Frame Time``), 0 if it cannot be read."""
    with path.open(encoding="utf-8", errors="replace") as fh:
        for line in fh:
            if line.strip().lower().startswith("frame time:"):
                try:
                    dt = float(line.split(":", 1)[1])
                except ValueError:
                    return 0.0
                return 1.0 / dt if dt > 0 else 0.0
    return 0.0


def guess_dof_mapping(settings, armature, path: Path | None = None) -> None:
    """Fill the DoF table: each model DoF with the bone carrying its segment.

    For a BVH file the solver's own bone-name mapping (CMU, Mixamo and
    similar skeletons) decides; otherwise the closest bone name.
    """
    from ..synergy_addon.character.skeleton import build_skeleton
    from ..synergy_addon.errors import SynergyError as _Err

    skeleton = build_skeleton(1.8, 75.0)
    bones = [b.name for b in armature.data.bones]
    segment_bone: dict[str, str] = {}
    if path is not None and path.suffix.lower() == ".bvh":
        from ..synergy_addon.io.bvh import guess_bone_mapping, read_bvh

        try:
            segment_bone = dict(guess_bone_mapping(read_bvh(path), required=()))
        except _Err:
            segment_bone = {}
    lowered = {b.lower(): b for b in bones}
    settings.dofs.clear()
    for dof in skeleton.dofs:
        item = settings.dofs.add()
        item.name = dof.name
        # the solver reads the elbow on the forearm bone (motion.py): ulna DoF live there too
        bone = segment_bone.get(dof.segment) or segment_bone.get(dof.segment.replace("ulna_", "radius_"))
        bone = bone or lowered.get(dof.segment.lower(), "")
        if not bone:
            match = difflib.get_close_matches(dof.segment.lower(), list(lowered), n=1, cutoff=0.6)
            bone = lowered[match[0]] if match else ""
        item.bone = bone if bone in bones else ""
        item.use = bool(item.bone)


def build_marker_empties(context, markers, name: str):
    """One empty per marker under a parent empty, keyed at the recording's fractional frames.

    Gaps (NaN) are left out of each marker's keys; a marker with no sample
    at all gets no keys and is hidden.
    """
    from . import animation

    scene = context.scene
    parent = bpy.data.objects.new(name, None)
    parent.empty_display_type = "PLAIN_AXES"
    scene.collection.objects.link(parent)
    frames = animation.frames_for_times(markers.time_s, scene, markers.start_time_s)
    for k, label in enumerate(markers.labels):
        obj = bpy.data.objects.new(f"{name}.{label}", None)
        obj.empty_display_type, obj.empty_display_size = "SPHERE", 0.012
        obj.parent = parent
        scene.collection.objects.link(obj)
        xyz = markers.positions[:, k, :]
        ok = np.all(np.isfinite(xyz), axis=1)
        if not ok.any():
            obj.hide_viewport = obj.hide_render = True
            continue
        action = animation.copy_action(None, obj, f"{name}.{label}")
        animation.key_path(action, obj, "location", frames[ok], xyz[ok].T)
    return parent


class SYNERGY_OT_import_markers(bpy.types.Operator, ImportHelper):
    """Import marker trajectories (C3D, TRC, Vicon Nexus CSV) as keyed empties"""

    bl_idname = "synergy.import_markers"
    bl_label = "Import Markers"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.c3d;*.trc;*.csv", options={"HIDDEN"})

    def execute(self, context):
        from ..synergy_addon.io import read_markers

        path = Path(bpy.path.abspath(self.filepath))
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                markers = read_markers(path)
        except SynergyError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        for w in caught:
            self.report({"WARNING"}, str(w.message))
        parent = build_marker_empties(context, markers, path.stem + ".markers")
        self.report(
            {"INFO"},
            f"{len(markers.labels)} markers, {markers.n_frames} frames at {markers.rate_hz:g} Hz under '{parent.name}'",
        )
        return {"FINISHED"}


class SYNERGY_OT_window_add(bpy.types.Operator):
    """Add a trial window (seconds of the EMG recording)"""

    bl_idname = "synergy.window_add"
    bl_label = "Add Trial Window"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        settings = context.scene.synergy
        duration = store.meta(context.scene, "recording")
        stop = duration["n_samples"] / duration["rate_hz"] if duration else 1.0
        w = settings.windows.add()
        w.name, w.start_s, w.stop_s = f"trial {len(settings.windows)}", 0.0, stop
        settings.window_index = len(settings.windows) - 1
        return {"FINISHED"}


class SYNERGY_OT_window_remove(bpy.types.Operator):
    """Remove the selected trial window"""

    bl_idname = "synergy.window_remove"
    bl_label = "Remove Trial Window"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        settings = context.scene.synergy
        if not len(settings.windows):
            self.report({"ERROR"}, "there is no trial window to remove")
            return {"CANCELLED"}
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


def windows_array(settings) -> np.ndarray:
    """Trial windows as an (n, 2) array of seconds."""
    return np.array([[w.start_s, w.stop_s] for w in settings.windows], dtype=float).reshape(-1, 2)


CLASSES = (
    SYNERGY_OT_import_emg,
    SYNERGY_OT_import_motion,
    SYNERGY_OT_import_markers,
    SYNERGY_OT_window_add,
    SYNERGY_OT_window_remove,
    SYNERGY_FH_emg,
)
