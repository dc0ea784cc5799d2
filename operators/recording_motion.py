"""Recording sub-panel operators for motion: import BVH/FBX onto an armature,
map the model's DoF onto its bones, import markers as keyed empties (reporting the
marker set, the hip joint centre rule and the down-weighted markers the solve's IK uses)."""

from __future__ import annotations

import difflib
import warnings
from dataclasses import replace
from pathlib import Path

import bpy
import numpy as np
from bpy.props import EnumProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..synergy_addon.errors import InputError, SynergyError
from .retarget import FPS_KEY, FRAME_START_KEY, RECORDING_KEY
from .safety import IdleOperator, refuse

AXES = ("X", "Y", "Z", "-X", "-Y", "-Z")
ARM_DOFS = ("shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r")


def _axis_choice(name: str, auto: str, direction: str, description: str):
    """An axis of the file: Auto (``auto`` says how it is found) or one of AXES pointing ``direction``."""
    items = [("AUTO", "Auto", auto)] + [(a, a, f"{a} is {direction}") for a in AXES]
    return EnumProperty(name=name, items=items, default="AUTO", description=description)


def enable_addon(module: str) -> None:
    """Enable a bundled add-on (io_anim_bvh, io_scene_fbx) if it is off."""
    import addon_utils

    loaded_default, loaded_state = addon_utils.check(module)
    if not loaded_state:
        addon_utils.enable(module, default_set=True)


class SYNERGY_OT_import_motion(IdleOperator, bpy.types.Operator, ImportHelper):
    """Import a motion (BVH or FBX) with Blender's own importers and make it the armature to drive"""

    bl_idname = "synergy.import_motion"
    bl_label = "Import Motion"

    filter_glob: StringProperty(default="*.bvh;*.fbx", options={"HIDDEN"})
    scale: FloatProperty(
        name="Scale",
        default=0.0,
        min=0.0,
        soft_max=100.0,
        description="Metres per file unit (0: from the skeleton's standing height and the subject's height)",
    )
    axis_up: _axis_choice("Up", "The axis the rest skeleton stands along", "up", "The file's up axis")
    axis_forward: _axis_choice(
        "Forward",
        "X for a Z-up file, -Z for a Y-up one",
        "forward",
        "The file's forward axis (the way the figure faces)",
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

    def draw(self, context):
        col = self.layout.column()
        for name in ("scale", "axis_up", "axis_forward", "frame_rate"):
            col.prop(self, name)

    def run(self, context):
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


def _solve_hip_rule(s) -> str:
    """The hip joint centre rule a solve of this scene uses, as a HipJointCentre spelling."""
    from ..synergy_addon.config import load_config
    from .properties import AS_CONFIG

    if s.hip_joint_centre != AS_CONFIG:
        return s.hip_joint_centre.lower()  # the HipJointCentre member's spelling
    if s.config_path:
        try:
            return str(load_config(bpy.path.abspath(s.config_path)).motion.hip_joint_centre)
        except (SynergyError, OSError):
            pass  # the solve will say what is wrong with the file
    return "marker_set"


def marker_fit_plan(markers, height_m: float, mass_kg: float, rule: str) -> list[tuple[str, str]]:
    """What the solve's inverse kinematics will do with ``markers``: (report level, sentence) pairs (no bpy).

    The marker set it picks (:func:`~synergy_addon.mocap.reader.guess_marker_set`), the hip joint
    centre rule it applies (``rule``, a :class:`~synergy_addon.config.HipJointCentre` spelling:
    "marker_set" defers to the set's ``[model] hip_joint_centre``) and the markers of the file it
    fits at lower weight, with why (:func:`~synergy_addon.mocap.diagnostics.down_weighted_markers`,
    the IK summary's ``down_weighted``).
    """
    from ..synergy_addon.character.skeleton import build_skeleton
    from ..synergy_addon.mocap.diagnostics import down_weighted_markers
    from ..synergy_addon.mocap.kinematics import model_from_skeleton
    from ..synergy_addon.mocap.markers import find_label
    from ..synergy_addon.mocap.pelvis import PELVIS_MARKERS
    from ..synergy_addon.mocap.reader import guess_marker_set

    try:
        ms = guess_marker_set(markers)
    except SynergyError as exc:
        return [("WARNING", f"{exc}; the solve cannot fit these markers")]
    found = [m for m in ms.markers if find_label(m, markers.labels) is not None]
    if rule != "marker_set":
        hjc, why = rule, "chosen"
    else:
        hjc = ms.model.get("hip_joint_centre", "template")
        why = "the marker set's" if "hip_joint_centre" in ms.model else "the default"
    out = [("INFO", f"IK: marker set '{ms.name}', hip joint centre {hjc} ({why})")]
    missing = [n for n in PELVIS_MARKERS if n not in {m.name for m in found}]
    if hjc == "davis" and missing:
        then = (
            "the solve fits the template's"
            if rule == "marker_set"
            else "choose Template under Hip joint centre"
        )
        message = f"hip joint centre davis needs the pelvis markers, {', '.join(missing)} missing: {then}"
        out.append(("WARNING", message))
    model = model_from_skeleton(
        build_skeleton(height_m, mass_kg), root=ms.model.get("root"), dofs=ms.model.get("dofs")
    )
    low: dict[tuple[float, str], list[str]] = {}
    for name, weight, reason in down_weighted_markers(replace(ms, markers=found), model):
        low.setdefault((weight, reason), []).append(name)
    groups = [f"{', '.join(names)} at weight {w:g} ({reason})" for (w, reason), names in low.items()]
    if groups:
        out.append(("INFO", "IK trusts less: " + "; ".join(groups)))
    return out


class SYNERGY_OT_import_markers(IdleOperator, bpy.types.Operator, ImportHelper):
    """Import marker trajectories (C3D, TRC, Vicon Nexus CSV) as keyed empties; report how the solve fits them"""

    bl_idname = "synergy.import_markers"
    bl_label = "Import Markers"

    filter_glob: StringProperty(default="*.c3d;*.trc;*.csv", options={"HIDDEN"})

    def draw(self, context):
        self.layout.prop(context.scene.synergy, "hip_joint_centre")

    def run(self, context):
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
        s = context.scene.synergy
        rule = _solve_hip_rule(s)
        for level, sentence in marker_fit_plan(markers, s.height_m, s.mass_kg, rule):
            self.report({level}, sentence)
        return {"FINISHED"}
