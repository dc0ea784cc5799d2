"""Muscle activation shown as a colour attribute of a skinned mesh.

Choice: keyed Geometry Nodes inputs, not a frame-change handler. Each muscle
has

* a per-vertex region weight, the float attribute ``synergy_mask:<muscle>``
  of the mesh (weights of overlapping regions sum to at most 1), and
* an input socket of the ``SynergyActivation`` Geometry Nodes modifier,
  keyed with the muscle's activation over time (linear keys at the
  recording's fractional frames, see :mod:`.animation`).

The node group computes ``sum_m mask_m * activation_m`` per vertex, maps it
through a Color Ramp holding the colour map, and stores the result in the
colour attribute ``synergy_activation`` (point domain, active and render
colour). Blender evaluates all of it by itself: the colours follow playback
in the viewport, Workbench shows them with Color "Attribute", and Cycles and
EEVEE through the Attribute node of the ``SynergyActivation`` material, also
in ``blender --background`` renders of the saved .blend with no Python of
ours running. Shape keys would need one key per muscle and cannot carry a
colour; a handler would not run in a plain background render.
"""

from __future__ import annotations

import bpy
import numpy as np

from . import animation
from .properties import COLORMAPS

COLOR_ATTRIBUTE = "synergy_activation"
MASK_PREFIX = "synergy_mask:"
ACTIVATION_PREFIX = "activation:"
MODIFIER = "SynergyActivation"
MATERIAL = "SynergyActivation"


def colormap(values: np.ndarray, name: str = "HEAT") -> np.ndarray:
    """RGBA (linear) of activations in [0, 1], shape (..., 4): the Color Ramp's own rule."""
    stops = COLORMAPS[name]
    pos = np.array([p for p, _ in stops])
    cols = np.array([c for _, c in stops])
    v = np.clip(np.asarray(values, dtype=float), 0.0, 1.0)
    return np.stack([np.interp(v, pos, cols[:, k]) for k in range(4)], axis=-1)


def region_weights_from_polylines(
    vertices: np.ndarray, paths: dict[str, np.ndarray], radius_m: float
) -> dict[str, np.ndarray]:
    """Region weight of each vertex for each muscle from its path (rest pose, metres).

    A vertex within ``radius_m`` of a muscle's polyline belongs to it with a
    weight falling smoothly from 1 on the line to 0 at the radius; weights are
    scaled per vertex so overlapping regions sum to at most 1.
    """
    vertices = np.asarray(vertices, dtype=float)
    out = {}
    for name, path in paths.items():
        path = np.atleast_2d(np.asarray(path, dtype=float))
        dist = np.full(len(vertices), np.inf)
        for a, b in zip(path[:-1], path[1:]):
            ab = b - a
            t = np.clip((vertices - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
            dist = np.minimum(dist, np.linalg.norm(vertices - (a + t[:, None] * ab), axis=1))
        x = np.clip(1.0 - dist / radius_m, 0.0, 1.0)
        out[name] = x * x * (3.0 - 2.0 * x)  # smoothstep: soft region edges
    total = np.sum(list(out.values()), axis=0) if out else np.zeros(len(vertices))
    scale = 1.0 / np.maximum(total, 1.0)
    return {name: w * scale for name, w in out.items()}


def region_weights_from_groups(mesh_obj, regions: dict[str, list[str]]) -> dict[str, np.ndarray]:
    """Region weight per muscle from vertex groups (bone names): the vertex's deform weight."""
    n = len(mesh_obj.data.vertices)
    index = {g.name: g.index for g in mesh_obj.vertex_groups}
    weights = {name: np.zeros(n) for name in regions}
    per_group = {}
    for v in mesh_obj.data.vertices:
        for g in v.groups:
            per_group.setdefault(g.group, []).append((v.index, g.weight))
    for muscle, groups in regions.items():
        for group in groups:
            for vi, w in per_group.get(index.get(group, -1), ()):
                weights[muscle][vi] = max(weights[muscle][vi], w)
    total = np.sum(list(weights.values()), axis=0) if weights else np.zeros(n)
    scale = 1.0 / np.maximum(total, 1.0)
    return {m: w * scale for m, w in weights.items()}


def _node_group(name: str, muscles: list[str], colormap_name: str):
    ng = bpy.data.node_groups.new(name, "GeometryNodeTree")
    ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    sockets = {}
    for muscle in muscles:
        sock = ng.interface.new_socket(muscle, in_out="INPUT", socket_type="NodeSocketFloat")
        sock.min_value, sock.max_value = 0.0, 1.0
        sockets[muscle] = sock
    nodes, links = ng.nodes, ng.links
    group_in, group_out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    group_in.location, group_out.location = (-600, 0), (900, 0)
    total = None
    for i, muscle in enumerate(muscles):
        mask = nodes.new("GeometryNodeInputNamedAttribute")
        mask.data_type = "FLOAT"
        mask.inputs["Name"].default_value = MASK_PREFIX + muscle
        mask.location = (-400, -120 * i)
        acc = nodes.new("ShaderNodeMath")
        acc.operation = "MULTIPLY_ADD"  # mask * activation + running sum
        acc.location = (-150 + 20 * i, -120 * i)
        links.new(mask.outputs["Attribute"], acc.inputs[0])
        links.new(group_in.outputs[sockets[muscle].identifier], acc.inputs[1])
        if total is None:
            acc.inputs[2].default_value = 0.0
        else:
            links.new(total, acc.inputs[2])
        total = acc.outputs[0]
    # each muscle's activation as a point attribute of its own, for shaders and Geometry Nodes
    geometry = group_in.outputs["Geometry"]
    for i, muscle in enumerate(muscles):
        own = nodes.new("GeometryNodeStoreNamedAttribute")
        own.data_type, own.domain = "FLOAT", "POINT"
        own.inputs["Name"].default_value = ACTIVATION_PREFIX + muscle
        own.location = (100 + 40 * i, 300 + 60 * i)
        links.new(geometry, own.inputs["Geometry"])
        links.new(group_in.outputs[sockets[muscle].identifier], own.inputs["Value"])
        geometry = own.outputs["Geometry"]
    ramp = nodes.new("ShaderNodeValToRGB")
    ramp.location = (400, 0)
    set_ramp(ramp.color_ramp, colormap_name)
    if total is not None:
        links.new(total, ramp.inputs["Fac"])
    store = nodes.new("GeometryNodeStoreNamedAttribute")
    store.data_type, store.domain = "FLOAT_COLOR", "POINT"
    store.inputs["Name"].default_value = COLOR_ATTRIBUTE
    store.location = (650, 0)
    links.new(geometry, store.inputs["Geometry"])
    links.new(ramp.outputs["Color"], store.inputs["Value"])
    links.new(store.outputs["Geometry"], group_out.inputs["Geometry"])
    return ng, {m: s.identifier for m, s in sockets.items()}


def set_ramp(ramp, colormap_name: str) -> None:
    """Write a colour map's stops into a Color Ramp (linear RGB interpolation)."""
    stops = COLORMAPS[colormap_name]
    ramp.color_mode, ramp.interpolation = "RGB", "LINEAR"
    while len(ramp.elements) > len(stops):
        ramp.elements.remove(ramp.elements[-1])
    while len(ramp.elements) < len(stops):
        ramp.elements.new(1.0)
    for element, (pos, col) in zip(ramp.elements, stops):
        element.position, element.color = pos, col


def _material():
    mat = bpy.data.materials.get(MATERIAL)
    if mat is not None:
        return mat
    mat = bpy.data.materials.new(MATERIAL)
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    attr = nodes.new("ShaderNodeAttribute")
    attr.attribute_type, attr.attribute_name = "GEOMETRY", COLOR_ATTRIBUTE
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    out = nodes.new("ShaderNodeOutputMaterial")
    attr.location, bsdf.location, out.location = (-400, 0), (-100, 0), (250, 0)
    links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
    # A little emission keeps the colour map readable in dim previews.
    if "Emission Color" in bsdf.inputs:
        links.new(attr.outputs["Color"], bsdf.inputs["Emission Color"])
        bsdf.inputs["Emission Strength"].default_value = 0.3
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat


def setup(mesh_obj, weights: dict[str, np.ndarray], colormap_name: str = "HEAT") -> dict[str, str]:
    """Give ``mesh_obj`` the region attributes, colour attribute, modifier and material.

    Returns the modifier input identifier of each muscle (for keying).
    Running it again replaces what an earlier run made.
    """
    mesh = mesh_obj.data
    n = len(mesh.vertices)
    for attr in [a.name for a in mesh.attributes if a.name.startswith(MASK_PREFIX)]:
        mesh.attributes.remove(mesh.attributes[attr])
    for muscle, w in weights.items():
        w = np.asarray(w, dtype=np.float32)
        if w.shape != (n,):
            raise ValueError(f"region of '{muscle}' has {w.size} weights for {n} vertices")
        mesh.attributes.new(MASK_PREFIX + muscle, "FLOAT", "POINT").data.foreach_set("value", w)
    if COLOR_ATTRIBUTE not in mesh.color_attributes:
        mesh.color_attributes.new(COLOR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
    ca = mesh.color_attributes[COLOR_ATTRIBUTE]
    ca.data.foreach_set("color", np.tile(colormap(0.0, colormap_name), n).astype(np.float32))
    mesh.color_attributes.active_color = ca
    for i, attr in enumerate(mesh.color_attributes):
        if attr.name == COLOR_ATTRIBUTE:
            mesh.color_attributes.render_color_index = i

    old = mesh_obj.modifiers.get(MODIFIER)
    if old is not None:
        old_group = old.node_group
        mesh_obj.modifiers.remove(old)
        if old_group is not None and old_group.users == 0:
            bpy.data.node_groups.remove(old_group)
    group, identifiers = _node_group(f"{MODIFIER}.{mesh_obj.name}", list(weights), colormap_name)
    mod = mesh_obj.modifiers.new(MODIFIER, "NODES")
    mod.node_group = group
    show(mesh_obj, True)
    mesh_obj["synergy_muscles"] = list(weights)
    return identifiers


def show(mesh_obj, visible: bool) -> None:
    """Activation display on or off: the modifier and an object-level material override."""
    mod = mesh_obj.modifiers.get(MODIFIER)
    if mod is not None:
        mod.show_viewport = mod.show_render = visible
    mat = _material()
    if not mesh_obj.material_slots:
        if visible:
            mesh_obj.data.materials.append(None)
        else:
            return
    # Object-linked slots override the mesh's own materials without touching them.
    for slot in mesh_obj.material_slots:
        slot.link = "OBJECT" if visible else "DATA"
        if visible:
            slot.material = mat


def refresh(mesh_obj, visible: bool, colormap_name: str) -> bool:
    """Show or hide the colours and put ``colormap_name`` into the Color Ramp; False without a set-up mesh."""
    legend_image(colormap_name)
    if mesh_obj is None or MODIFIER not in mesh_obj.modifiers:
        return False
    # the body and the muscle spindles show the same colours
    for obj in [mesh_obj] + [o for o in bpy.data.objects if "synergy_muscle" in o]:
        if MODIFIER not in obj.modifiers:
            continue
        show(obj, visible)
        group = obj.modifiers[MODIFIER].node_group
        for node in group.nodes if group is not None else ():
            if node.bl_idname == "ShaderNodeValToRGB":
                set_ramp(node.color_ramp, colormap_name)
    from .body import set_body_opacity

    if visible and mesh_obj.get("synergy_muscles") and mesh_obj.name in bpy.data.objects:
        scene_settings = getattr(bpy.context.scene, "synergy", None)
        if scene_settings is not None and scene_settings.body_mesh == mesh_obj:
            set_body_opacity(mesh_obj, scene_settings.body_opacity)
    return True


def socket_identifiers(mesh_obj) -> dict[str, str]:
    """Modifier input identifier of each muscle of an already set-up mesh."""
    mod = mesh_obj.modifiers.get(MODIFIER)
    if mod is None or mod.node_group is None:
        return {}
    return {
        item.name: item.identifier
        for item in mod.node_group.interface.items_tree
        if item.item_type == "SOCKET" and item.in_out == "INPUT" and item.socket_type == "NodeSocketFloat"
    }


def key_activations(
    mesh_obj,
    scene,
    times_s: np.ndarray,
    activations: dict[str, np.ndarray],
    action_name: str = "",
    t0_s: float = 0.0,
):
    """Key each muscle's activation (0..1, one value per time) in a new action of ``mesh_obj``."""
    identifiers = socket_identifiers(mesh_obj)
    missing = [m for m in activations if m not in identifiers]
    if missing:
        raise ValueError(f"mesh '{mesh_obj.name}' has no activation input for {', '.join(missing)}")
    frames = animation.frames_for_times(times_s, scene, t0_s)
    ad = mesh_obj.animation_data
    source = ad.action if ad is not None else None
    action = animation.copy_action(source, mesh_obj, action_name or f"{mesh_obj.name}.activation")
    for muscle, values in activations.items():
        path = f'modifiers["{MODIFIER}"]["{identifiers[muscle]}"]'
        fc = animation.fcurve(action, mesh_obj, path, 0, group="Activation")
        animation.key(fc, frames, np.clip(values, 0.0, 1.0))
    return action


def evaluated_colors(mesh_obj, depsgraph) -> np.ndarray:
    """The activation colour of every vertex of the evaluated mesh, shape (n, 4)."""
    evaluated = mesh_obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        attr = mesh.color_attributes[COLOR_ATTRIBUTE]
        out = np.empty(4 * len(attr.data), dtype=np.float32)
        attr.data.foreach_get("color", out)
    finally:
        evaluated.to_mesh_clear()
    return out.reshape(-1, 4)


def mask(mesh_obj, muscle: str) -> np.ndarray:
    """The stored region weights of ``muscle`` on ``mesh_obj``."""
    attr = mesh_obj.data.attributes[MASK_PREFIX + muscle]
    out = np.empty(len(attr.data), dtype=np.float32)
    attr.data.foreach_get("value", out)
    return out


def legend_image(colormap_name: str = "HEAT", width: int = 128, height: int = 8, name: str = "SynergyLegend"):
    """A small image of the colour map (0 left, 1 right) for the legend."""
    img = bpy.data.images.get(name) or bpy.data.images.new(name, width, height, float_buffer=True)
    if tuple(img.size) != (width, height):
        img.scale(width, height)
    row = colormap(np.linspace(0.0, 1.0, width), colormap_name)
    img.pixels.foreach_set(np.tile(row, (height, 1, 1)).astype(np.float32).ravel())
    img.update()
    return img
