"""The body and muscles in Blender, on a stored result with a biceps that
ramps from rest to full activation: one smooth skinned body with UVs, six
muscle spindles on their bones, each activation as an animated custom
property and attribute, the saved file opening with the colours shown in
Solid view, and Workbench renders (flat light, Standard view) in which the
body fills its frame and the biceps takes the colour map's colour of its
activation (within Blender's render-test tolerance) where it lies."""

from __future__ import annotations

import numpy as np
import pytest
from test_blender_support import run_blender

SCRIPT = """
import numpy as np
from bpy_extras.object_utils import world_to_camera_view
from synergy_control.operators import activation, solve
scene = bpy.context.scene
s = scene.synergy
scene.render.fps = 25
t = np.arange(0.0, 1.0 + 1e-9, 0.01)
muscles = ["deltoid_anterior", "deltoid_posterior", "biceps", "triceps_long", "wrist_flexors", "wrist_extensors"]
acts = np.full((6, t.size), 0.02)
acts[2] = t  # the biceps ramps from rest to full activation
stage = {"time_s": t, "q": np.zeros((1, t.size)), "activations": acts, "coefficients": np.zeros((2, 10))}
solve.store_results(scene, {
    "summary": {"dofs": ["elbow_flexion_r"], "synergies": {"muscles": muscles}, "r2": {"coefficients": {}}},
    "config_toml": "", "mjcf": "", "stages": {"coefficients": stage},
    "motion": {"names": ["elbow_flexion_r"], "rate_hz": 100.0, "time_s": t, "values": np.zeros((1, t.size))},
    "target_time_s": t, "target": np.zeros((1, t.size)), "replay_window_s": [0.0, 1.0]})
s.height_m, s.mass_kg = 1.75, 70.0
RESULT["apply"] = list(bpy.ops.synergy.apply_result())
body, arm = s.body_mesh, s.armature
me = body.data
RESULT["body"] = {"smooth": all(p.use_smooth for p in me.polygons), "uv": [u.name for u in me.uv_layers],
                  "quads": sum(len(p.vertices) == 4 for p in me.polygons) / len(me.polygons),
                  "groups_ok": all(g.name in arm.data.bones for g in body.vertex_groups),
                  "max_influences": max(len(v.groups) for v in me.vertices),
                  "alpha": body.material_slots[0].material.diffuse_color[3]}
muscle_objs = sorted(o.name for o in bpy.data.objects if "synergy_muscle" in o)
RESULT["muscles"] = muscle_objs
RESULT["muscle_bones"] = {o["synergy_muscle"]: o.parent_bone for o in bpy.data.objects if "synergy_muscle" in o}
biceps = bpy.data.objects["SynergyMuscle.biceps"]
props, attrs, colours = [], [], []
for f in (1, 13, 26):
    scene.frame_set(f)
    dg = bpy.context.evaluated_depsgraph_get()
    props.append(body.evaluated_get(dg)["activation:biceps"])
    ev = body.evaluated_get(dg).to_mesh()
    a = np.empty(len(ev.vertices), dtype=np.float32)
    ev.attributes["activation:biceps"].data.foreach_get("value", a)
    attrs.append(float(a.mean()))
    body.evaluated_get(dg).to_mesh_clear()
    colours.append(activation.evaluated_colors(biceps, dg).mean(axis=0).tolist())
RESULT["props"], RESULT["attrs"], RESULT["colours"] = props, attrs, colours
RESULT["expected"] = [activation.colormap(a, s.colormap).tolist() for a in (0.0, 0.48, 1.0)]
RESULT["solid"] = sorted({sp.shading.color_type for sc in bpy.data.screens for ar in sc.areas if ar.type == "VIEW_3D"
                          for sp in ar.spaces if sp.type == "VIEW_3D"})
# Workbench renders from the front, flat light: what the viewport's Solid view shows
cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
scene.collection.objects.link(cam)
cam.location, cam.rotation_euler = (0.0, -4.2, 0.9), (np.pi / 2, 0.0, 0.0)
cam.data.lens = 50
scene.camera = cam
scene.render.engine = "BLENDER_WORKBENCH"
scene.display.shading.light = "FLAT"
scene.view_settings.view_transform = "Standard"
scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 120, 200, 100
scene.render.film_transparent = True
px = {}
for f, body_shown in ((1, True), (26, True), (1, False), (26, False)):
    scene.frame_set(f)
    body.hide_render = not body_shown  # without the body over them, the muscles themselves
    scene.render.filepath = @OUT@ + f"/frame{f}_{int(body_shown)}.png"
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(scene.render.filepath)
    px[f"{f}_{int(body_shown)}"] = np.array(img.pixels[:]).reshape(200, 120, 4)[::-1].tolist()  # rows from the top
body.hide_render = False
for f in (1, 26):
    scene.frame_set(f)
    # where the biceps is on the picture at this frame
    mid = biceps.matrix_world @ biceps.data.vertices[len(biceps.data.vertices) // 2].co
    p = world_to_camera_view(scene, cam, mid)
    RESULT[f"biceps_px{f}"] = [float(p.x) * 120, (1.0 - float(p.y)) * 200]
    for name, co in (("head", arm.matrix_world @ arm.pose.bones["spine.006"].tail),
                     ("foot", arm.matrix_world @ arm.pose.bones["toe.L"].tail),
                     ("thigh", arm.matrix_world @ arm.pose.bones["thigh.L"].head.lerp(arm.pose.bones["thigh.L"].tail, 0.5))):
        p = world_to_camera_view(scene, cam, co)
        RESULT[f"{name}_px"] = [float(p.x) * 120, (1.0 - float(p.y)) * 200]
RESULT["pixels"] = px
bpy.ops.wm.save_as_mainfile(filepath=@OUT@ + "/body.blend")
addon.unregister()
bpy.ops.wm.open_mainfile(filepath=@OUT@ + "/body.blend")
RESULT["reopened_solid"] = sorted({sp.shading.color_type for sc in bpy.data.screens for ar in sc.areas
                                   if ar.type == "VIEW_3D" for sp in ar.spaces if sp.type == "VIEW_3D"})
RESULT["reopened_display"] = bpy.context.scene.display.shading.color_type
"""


def _srgb(linear):
    x = np.clip(np.asarray(linear, dtype=float), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def _patch(img: np.ndarray, xy, half: int = 1) -> np.ndarray:
    x, y = int(round(xy[0])), int(round(xy[1]))
    return img[y - half : y + half + 1, x - half : x + half + 1].reshape(-1, 4)


@pytest.mark.blender
def test_body_muscles_colours_and_renders(tmp_path):
    r = run_blender(SCRIPT.replace("@OUT@", repr(str(tmp_path))), tmp_path)
    assert r["apply"] == ["FINISHED"]
    b = r["body"]
    assert b["smooth"] and b["uv"] == ["UVMap"] and b["quads"] == 1.0
    assert b["groups_ok"] and b["max_influences"] <= 4 and b["alpha"] < 1.0
    assert len(r["muscles"]) == 6
    assert r["muscle_bones"]["biceps"] == "upper_arm.R" and r["muscle_bones"]["wrist_flexors"] == "forearm.R"
    # the custom property and the attribute follow the keyed activation (frames 1, 13, 26 at 25 fps)
    assert r["props"] == pytest.approx([0.0, 0.48, 1.0], abs=1e-3)
    assert r["attrs"] == pytest.approx(r["props"], abs=1e-3)
    for got, want in zip(r["colours"], r["expected"]):
        assert got == pytest.approx(want, abs=2e-3)
    assert r["solid"] in ([], ["VERTEX"]) and r["reopened_display"] == "VERTEX"
    assert r["reopened_solid"] in ([], ["VERTEX"])

    low, high = (np.array(r["pixels"][k]) for k in ("1_1", "26_1"))
    m_low, m_high = (np.array(r["pixels"][k]) for k in ("1_0", "26_0"))
    # the body fills its frame, head to feet, and the background is empty
    cover = high[..., 3] > 0.5
    rows = np.flatnonzero(cover.any(axis=1))
    assert rows[0] <= r["head_px"][1] + 3 and rows[-1] >= r["foot_px"][1] - 3
    assert 0.05 < cover.mean() < 0.5
    # the biceps shows the colour map's colour for its activation (0 at frame 1, 1 at frame 26)
    tol = 0.05  # 8-bit PNG, anti-aliasing at the silhouette
    for img, level, key in ((m_low, 0, "biceps_px1"), (m_high, 2, "biceps_px26")):
        got = np.median(_patch(img, r[key])[:, :3], axis=0)
        assert got == pytest.approx(_srgb(r["expected"][level][:3]), abs=tol), (key, got)
    # the negative control: at rest the biceps is not the colour of full activation
    got = np.median(_patch(m_low, r["biceps_px1"])[:, :3], axis=0)
    assert np.abs(got - _srgb(r["expected"][2][:3])).max() > 5 * tol
    # over the biceps the body's own skin warms up with it too
    skin = [np.median(_patch(img, r["biceps_px26"])[:, :3], axis=0) for img in (low, high)]
    assert skin[1][0] - skin[0][0] > 0.3
    # and the left thigh, which no muscle covers, keeps its colour
    thigh = [np.median(_patch(img, r["thigh_px"])[:, :3], axis=0) for img in (low, high)]
    assert np.abs(thigh[0] - thigh[1]).max() < 0.02
