"""Recording sub-panel operators: import EMG and motion, map channels and
bones onto the model, trial windows."""

from __future__ import annotations

import difflib
import re
import warnings
from pathlib import Path

import bpy
import numpy as np
from bpy.props import CollectionProperty, EnumProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..synergy_addon.errors import InputError, SynergyError
from . import store
from .retarget import FPS_KEY, FRAME_START_KEY, RECORDING_KEY
from .safety import guarded, idle, refuse, require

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
        w = settings.windows.add()
        w.name, w.start_s, w.stop_s = "whole recording", 0.0, rec.duration_s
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


class SYNERGY_OT_windows_from_events(bpy.types.Operator):
    """Replace the trial windows by those the recording's events mark (From event to To event)"""

    bl_idname = "synergy.windows_from_events"
    bl_label = "Windows from Events"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        events = store.meta(context.scene, "recording").get("events", [])
        return idle(cls) and require(cls, bool(events), "the recording has no events; add windows by hand")

    @guarded
    def execute(self, context):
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
            w = settings.windows.add()
            w.name, w.start_s, w.stop_s = name, start, stop
        settings.window_index = 0
        self.report({"INFO"}, f"{len(found)} trial windows from the '{settings.event_start}' events")
        return {"FINISHED"}


class SYNERGY_OT_import_emg(bpy.types.Operator, ImportHelper):
    """Import raw EMG (C3D analogs, CSV, OpenSim .sto/.mot, MATLAB .mat)"""

    bl_idname = "synergy.import_emg"
    bl_label = "Import EMG"
    bl_options = {"REGISTER", "UNDO"}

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

    @classmethod
    def poll(cls, context):
        return idle(cls)

    def draw(self, context):
        col = self.layout.column()
        col.prop(self, "channels")
        col.prop(self, "names")

    def invoke(self, context, event):
        # Dropped on the viewport (FileHandler): the path is given, no browser.
        if self.filepath or (self.directory and len(self.files) and self.files[0].name):
            return self.execute(context)
        return super().invoke(context, event)

    @guarded
    def execute(self, context):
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
    scale: FloatProperty(
        name="Scale",
        default=0.0,
        min=0.0,
        soft_max=100.0,
        description="Metres per file unit (0: from the skeleton's standing height and the subject's height)",
    )
    axis_up: EnumProperty(
        name="Up",
        items=[("AUTO", "Auto", "The axis the rest skeleton stands along")]
        + [(a, a, f"{a} is up") for a in AXES],
        default="AUTO",
        description="The file's up axis",
    )
    axis_forward: EnumProperty(
        name="Forward",
        items=[("AUTO", "Auto", "X for a Z-up file, -Z for a Y-up one")]
        + [(a, a, f"{a} is forward") for a in AXES],
        default="AUTO",
        description="The file's forward axis (the way the figure faces)",
    )
    frame_rate: EnumProperty(
        name="Frame rate",
        items=[
            ("SCENE", "Scene's", "Time the motion to the scene's frame rate: it plays at its recorded speed"),
            ("FILE", "File's", "Set the scene's frame rate to the file's, one frame per sample"),
        ],
        default="SCENE",
        description="How the file's samples map onto frames",
    )

    @classmethod
    def poll(cls, context):
        return idle(cls)

    def draw(self, context):
        col = self.layout.column()
        for name in ("scale", "axis_up", "axis_forward", "frame_rate"):
            col.prop(self, name)

    @guarded
    def execute(self, context):
        path = Path(bpy.path.abspath(self.filepath))
        ext = path.suffix.lower()
        if not path.is_file():
            return refuse(self, context, f"{path}: no such file; check the path")
        if ext not in (".bvh", ".fbx"):
            return refuse(self, context, f"{path}: motion is imported from .bvh or .fbx files, not '{ext}'")
        before = set(bpy.data.objects)
        try:
            if ext == ".bvh":
                self._import_bvh(context, path)
            else:
                enable_addon("io_scene_fbx")
                bpy.ops.import_scene.fbx(filepath=str(path))
        except RuntimeError as exc:
            return refuse(self, context, f"{path}: the importer failed: {exc}")
        armatures = [o for o in bpy.data.objects if o not in before and o.type == "ARMATURE"]
        if not armatures:
            return refuse(self, context, f"{path}: the file holds no armature")
        settings = context.scene.synergy
        arm = armatures[0]
        # where the importer put the samples, so a result can be keyed back onto them
        arm[FRAME_START_KEY] = 1.0
        # the imported frames per second of recording (the scene's when the importer scaled the timing)
        scene_fps = context.scene.render.fps / context.scene.render.fps_base
        if ext == ".bvh" and self.frame_rate == "FILE":
            arm[FPS_KEY] = _bvh_rate(path) or scene_fps
        else:
            arm[FPS_KEY] = scene_fps
        if arm.animation_data is not None and arm.animation_data.action is not None:
            arm.animation_data.action.use_fake_user = True
            arm[RECORDING_KEY] = arm.animation_data.action.name
        settings.armature = arm
        settings.motion_path = str(path)
        guess_dof_mapping(settings, armatures[0], path)
        missing = unmapped_arm(settings, armatures[0])
        if missing:
            self.report(
                {"WARNING"},
                f"{path.name}: no bones found for {', '.join(missing)} (the file has no right arm?); "
                "pick them in the DoF table (Recording panel) before solving",
            )
        self.report({"INFO"}, f"armature '{armatures[0].name}' with {len(armatures[0].data.bones)} bones")
        return {"FINISHED"}

    def _import_bvh(self, context, path: Path) -> None:
        """Blender's BVH importer with the scale, axes and timing that give a standing figure at speed."""
        enable_addon("io_anim_bvh")
        up, forward, scale = bvh_import_settings(path, context.scene.synergy.height_m)
        up = up if self.axis_up == "AUTO" else self.axis_up
        forward = forward if self.axis_forward == "AUTO" else self.axis_forward
        if forward.lstrip("-") == up.lstrip("-"):
            raise InputError(
                f"{path}: the forward axis {forward} and the up axis {up} are the same axis; choose two different ones"
            )
        bpy.ops.import_anim.bvh(
            filepath=str(path),
            global_scale=self.scale or scale,
            axis_up=up,
            axis_forward=forward,
            frame_start=1,
            use_fps_scale=self.frame_rate == "SCENE",
            update_scene_fps=self.frame_rate == "FILE",
            update_scene_duration=True,
        )


AXES = ("X", "Y", "Z", "-X", "-Y", "-Z")
ARM_DOFS = ("shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r")


def bvh_import_settings(path: Path, height_m: float) -> tuple[str, str, float]:
    """(up axis, forward axis, metres per unit) of a BVH file from its rest skeleton.

    Up is the axis the rest skeleton is tallest along, pointing to the head
    (a joint named head or neck; else the side of the hips with more joints);
    forward is X for a Z-up file (the model's and OpenSim's habit) and -Z for
    a Y-up one (the importer's default). The scale makes the rest skeleton
    (its end sites at the crown and the toes) as tall as the subject.
    """
    from ..synergy_addon.io.bvh import read_bvh

    bvh = read_bvh(path)
    rest = bvh.rest_positions()
    ends = [rest[k] + j.end_site for k, j in enumerate(bvh.joints) if j.end_site is not None]
    pts = np.vstack([rest, *ends]) if ends else rest
    extent = np.ptp(pts, axis=0)
    k = int(np.argmax(extent))
    root = rest[0, k]
    heads = [i for i, j in enumerate(bvh.joints) if "head" in j.name.lower() or "neck" in j.name.lower()]
    if heads:  # the head is up
        above = rest[heads[0], k] > root
    else:  # otherwise the side of the hips with more joints (spine, neck, shoulders) is
        above = np.sum(rest[:, k] > root + 1e-9) >= np.sum(rest[:, k] < root - 1e-9)
    sign = "" if above else "-"
    up = sign + "XYZ"[k]
    forward = "X" if k == 2 else ("-Z" if k == 1 else "Z")
    scale = height_m / max(float(extent[k]), 1e-9)
    return up, forward, scale


def unmapped_arm(settings, armature) -> list[str]:
    """The muscle-driven DoF with no bone, or with bones that are not one chain down the right arm.

    A BVH without arms otherwise maps the wrist onto the head; such a
    mapping is cleared so the solve refuses it in one sentence.
    """
    bones = armature.data.bones
    table = {d.name: d for d in settings.dofs}
    chain = [table[d].bone if d in table else "" for d in ARM_DOFS]
    ok = all(b in bones for b in chain)
    if ok:
        # shoulder above elbow above wrist, each bone an ancestor of the next
        for upper, lower in zip(chain, chain[1:]):
            if upper != lower and bones[upper] not in bones[lower].parent_recursive:
                ok = False
    if ok:
        return []
    for d in ARM_DOFS:
        if d in table:
            table[d].bone, table[d].use = "", False
    return list(ARM_DOFS)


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

    @classmethod
    def poll(cls, context):
        return idle(cls)

    @guarded
    def execute(self, context):
        from ..synergy_addon.io import read_markers

        path = Path(bpy.path.abspath(self.filepath))
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                markers = read_markers(path)
        except SynergyError as exc:
            return refuse(self, context, str(exc))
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

    @classmethod
    def poll(cls, context):
        return idle(cls)

    @guarded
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

    @classmethod
    def poll(cls, context):
        return idle(cls) and require(
            cls, len(context.scene.synergy.windows) > 0, "there is no trial window to remove"
        )

    @guarded
    def execute(self, context):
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
