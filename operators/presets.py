"""Bone-map presets: the DoF table (model DoF -> bone) saved by name and
loaded onto another armature of the same family.

Presets are JSON files in the user's Blender config folder
(``<config>/synergy_control/bone_maps/<name>.json``), so they outlive a
scene and are shared by every .blend.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import bpy
from bpy.props import EnumProperty, StringProperty

from ..synergy_addon.errors import InputError
from .safety import IdleOperator, guarded, require

_ITEMS: list = []


def preset_folder() -> Path:
    """Where bone-map presets live (made on first save)."""
    return Path(bpy.utils.user_resource("CONFIG", path="synergy_control")) / "bone_maps"


def _preset_items(self, context):
    global _ITEMS
    folder = preset_folder()
    names = sorted(p.stem for p in folder.glob("*.json")) if folder.is_dir() else []
    _ITEMS = [(n, n, f"The bone map saved as '{n}'") for n in names] or [
        ("NONE", "(no presets)", "Save one first")
    ]
    return _ITEMS


class SYNERGY_OT_bone_map_save(bpy.types.Operator):
    """Save the DoF table (model DoF -> bone) as a named preset"""

    bl_idname = "synergy.bone_map_save"
    bl_label = "Save Bone Map"
    bl_options = {"REGISTER"}

    name: StringProperty(name="Name", description="Name of the preset (letters, digits, - and _)")

    @classmethod
    def poll(cls, context):
        return require(
            cls, len(context.scene.synergy.dofs) > 0, "the DoF table is empty; import a motion first"
        )

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    @guarded
    def execute(self, context):
        if not re.fullmatch(r"[A-Za-z0-9_\-]+", self.name or ""):
            raise InputError(f"preset name '{self.name}': use letters, digits, - and _ only", field="name")
        table = {d.name: {"bone": d.bone, "use": d.use} for d in context.scene.synergy.dofs}
        folder = preset_folder()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{self.name}.json"
        path.write_text(json.dumps(table, indent=1), encoding="utf-8")
        self.report({"INFO"}, f"bone map '{self.name}' saved ({len(table)} DoF) to {path}")
        return {"FINISHED"}


class SYNERGY_OT_bone_map_load(IdleOperator, bpy.types.Operator):
    """Fill the DoF table from a saved bone map (bones the armature lacks are left empty)"""

    bl_idname = "synergy.bone_map_load"
    bl_label = "Load Bone Map"
    requires = ((lambda context: context.scene.synergy.armature is not None, "no armature to map"),)

    preset: EnumProperty(name="Preset", items=_preset_items, description="The saved bone map to load")

    def run(self, context):
        path = preset_folder() / f"{self.preset}.json"
        if self.preset == "NONE" or not path.is_file():
            raise InputError("no such bone map preset; save one first (Save Bone Map)", path=path)
        try:
            table = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(f"the preset cannot be read ({exc}); save it again", path=path) from exc
        s = context.scene.synergy
        bones = s.armature.data.bones
        missing = []
        s.dofs.clear()
        for dof, entry in table.items():
            item = s.dofs.add()
            item.name = dof
            bone = entry.get("bone", "")
            item.bone = bone if bone in bones else ""
            item.use = bool(entry.get("use", True)) and bool(item.bone)
            if bone and bone not in bones:
                missing.append(bone)
        if missing:
            self.report({"WARNING"}, f"'{s.armature.name}' has no bone {', '.join(sorted(set(missing)))}")
        self.report({"INFO"}, f"bone map '{self.preset}' loaded onto '{s.armature.name}'")
        return {"FINISHED"}


CLASSES = (SYNERGY_OT_bone_map_save, SYNERGY_OT_bone_map_load)
