"""The body an animator would keep, in Blender: one smooth skinned mesh
(:mod:`synergy_addon.character.body_mesh`), the six muscles as their own
spindles along their paths, coloured by activation, over a body that can be
shown semi-transparent.

Every muscle object carries the activation colour the same way as the body
(keyed Geometry Nodes input, colour attribute ``synergy_activation``, the
``SynergyActivation`` material), so the colours play in Solid view with
Color = Attribute, in Material Preview and in renders, without the
extension. The body also gets each muscle's activation as an animated
custom property ``activation:<muscle>`` (for drivers) and, through the
modifier, a point attribute of the same name (for shaders and Geometry
Nodes).
"""

from __future__ import annotations

import functools

import bpy
import numpy as np
from mathutils import Matrix

MUSCLE_PREFIX = "SynergyMuscle."
BODY_MATERIAL = "SynergyBody"


@functools.lru_cache(maxsize=4)
def _body(height_m: float, mass_kg: float):
    from ..synergy_addon.character import body_mesh, rig
    from ..synergy_addon.character.skeleton import build_skeleton

    skeleton = build_skeleton(height_m, mass_kg)
    return body_mesh.build_body(skeleton, rig.rest_pose(skeleton))


def build_body_object(armature_obj, skeleton, name: str = "SynergyBody"):
    """The continuous body mesh of ``skeleton``, smooth-shaded, with UVs, skinned to ``armature_obj``."""
    from ..synergy_addon.character import rig

    body = _body(float(skeleton.height_m), float(skeleton.mass_kg))
    verts = rig.to_blender(body.vertices)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts.tolist(), [], body.faces.tolist())
    mesh.polygons.foreach_set("use_smooth", np.ones(len(mesh.polygons), dtype=bool))
    uv = mesh.uv_layers.new(name="UVMap")
    uv.data.foreach_set("uv", body.uv.reshape(-1).astype(np.float32))
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    for coll in armature_obj.users_collection:
        coll.objects.link(obj)
    per_bone: dict[str, np.ndarray] = {}
    for segment, w in body.weights.items():
        bone = rig.bone_of(segment)
        per_bone[bone] = per_bone.get(bone, 0.0) + w  # the ulna and radius share the forearm
    for bone, w in per_bone.items():
        group = obj.vertex_groups.new(name=bone)
        for value in np.unique(np.round(w[w > 1e-3], 3)):
            idx = np.flatnonzero(np.abs(np.round(w, 3) - value) < 1e-9)
            group.add(idx.tolist(), float(value), "REPLACE")
    obj.parent = armature_obj
    mod = obj.modifiers.new("Armature", "ARMATURE")
    mod.object = armature_obj
    return obj


def muscle_path(armature_obj, skeleton, muscle) -> tuple[np.ndarray, str]:
    """Origin-to-insertion line of a muscle over its limb (armature frame, m) and the bone it rides on.

    A flexor lies in front of the segment proximal to its joint, an extensor
    behind it (the shoulder's across the top of the humerus, the elbow's
    along the humerus, the wrist's along the forearm), just under the skin.
    """
    from ..synergy_addon.character import rig

    bones = armature_obj.data.bones
    seg = skeleton.dof(muscle.dof).segment
    parent = skeleton.segment(seg).parent
    s = skeleton.height_m / 1.8
    if muscle.dof.startswith("shoulder") or parent is None:
        bone = bones[rig.bone_of(seg)]
        head, tail = np.asarray(bone.head_local), np.asarray(bone.tail_local)
        a, b = head + np.array([0.0, 0.0, 0.04 * s]), head + 0.5 * (tail - head)
        depth = 0.045 * s
    else:
        bone = bones[rig.bone_of(parent)]
        head, tail = np.asarray(bone.head_local), np.asarray(bone.tail_local)
        a, b = head + 0.2 * (tail - head), head + 0.95 * (tail - head)
        depth = (0.036 if "wrist" in muscle.dof else 0.04) * s
    forward = rig.to_blender([1.0, 0.0, 0.0])
    side = forward * depth * (1.0 if muscle.moment_arm > 0 else -1.0)
    t = np.linspace(0.0, 1.0, 5)[:, None]
    bulge = np.sin(np.pi * t) * 0.25 * side  # the belly follows the limb's curve a little
    return a + t * (b - a) + side + bulge, bone.name


def build_muscles(armature_obj, skeleton, muscles, colormap_name: str) -> list:
    """One spindle object per muscle, rigid on its bone, with its own activation colour set-up."""
    from ..synergy_addon.character.body_mesh import spindle
    from . import activation

    out = []
    for m in muscles:
        name = MUSCLE_PREFIX + m.name
        old = bpy.data.objects.get(name)
        if old is not None:
            bpy.data.objects.remove(old)
        path, bone_name = muscle_path(armature_obj, skeleton, m)
        verts, faces = spindle(path, 0.022 * skeleton.height_m / 1.8)
        mesh = bpy.data.meshes.new(name)
        mesh.from_pydata(verts.tolist(), [], [tuple(dict.fromkeys(f)) for f in faces.tolist()])
        mesh.polygons.foreach_set("use_smooth", np.ones(len(mesh.polygons), dtype=bool))
        mesh.update()
        obj = bpy.data.objects.new(name, mesh)
        for coll in armature_obj.users_collection:
            coll.objects.link(obj)
        bone = armature_obj.data.bones[bone_name]
        obj.parent, obj.parent_type, obj.parent_bone = armature_obj, "BONE", bone_name
        # keep the vertices where they are: the bone parent's frame is at the bone's tail
        rest = armature_obj.matrix_world @ bone.matrix_local @ Matrix.Translation((0.0, bone.length, 0.0))
        obj.matrix_parent_inverse = rest.inverted()
        activation.setup(obj, {m.name: np.ones(len(mesh.vertices))}, colormap_name)
        obj["synergy_muscle"] = m.name
        out.append(obj)
    return out


def muscle_objects() -> dict[str, object]:
    """Muscle name -> its spindle object, for every muscle object of the scene."""
    return {o["synergy_muscle"]: o for o in bpy.data.objects if "synergy_muscle" in o}


def key_properties(body, scene, times_s: np.ndarray, activations: dict[str, np.ndarray], t0_s: float) -> None:
    """Each muscle's activation as an animated custom property ``activation:<muscle>`` of the body."""
    from . import animation

    action = body.animation_data.action
    frames = animation.frames_for_times(times_s, scene, t0_s)
    for muscle, values in activations.items():
        key = f"activation:{muscle}"
        body[key] = float(values[0])
        body.id_properties_ui(key).update(min=0.0, max=1.0, description=f"Activation of {muscle} (0 to 1)")
        fc = animation.fcurve(action, body, f'["{key}"]', 0, group="Activation")
        animation.key(fc, frames, np.clip(values, 0.0, 1.0))


def set_body_opacity(body, opacity: float) -> None:
    """Show the body semi-transparent in Material Preview and renders (the muscles stay opaque)."""
    from . import activation

    if body is None or not body.material_slots:
        return
    base = activation._material()
    mat = bpy.data.materials.get(BODY_MATERIAL)
    if mat is None:
        mat = base.copy()
        mat.name = BODY_MATERIAL
    for node in mat.node_tree.nodes:
        if node.bl_idname == "ShaderNodeBsdfPrincipled":
            node.inputs["Alpha"].default_value = float(opacity)
    if hasattr(mat, "surface_render_method"):
        mat.surface_render_method = "BLENDED" if opacity < 1.0 else "DITHERED"
    mat.diffuse_color = (*mat.diffuse_color[:3], float(opacity))
    for slot in body.material_slots:
        if slot.link == "OBJECT":
            slot.material = mat


def solid_view_attribute_colours() -> None:
    """Solid view and Workbench renders show colour attributes, so a saved file opens with the colours."""
    for screen in bpy.data.screens:
        for area in screen.areas:
            if area.type == "VIEW_3D":
                for space in area.spaces:
                    if space.type == "VIEW_3D":
                        space.shading.color_type = "VERTEX"
    for scene in bpy.data.scenes:
        scene.display.shading.color_type = "VERTEX"
