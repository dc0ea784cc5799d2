"""The demo, inside the extension: solve the throwing sample, key it onto the
built-in character, save the .blend, render previews and write the report.

``samples/run_demo.py`` is a thin script around :func:`run` (with the bpy
module or ``blender --background --python``). One solve serves the scene and
the report (the Solve operator writes ``DIR/results`` from the result it
stores). The previews show the whole body, feet in frame, from the front and
from the throwing arm's side, at the start of the replayed throw, arm
cocking, ball release (the recording's ``Ball Release`` event) and
follow-through, with a colour map in which 0 is a dull grey and active
muscles turn purple, red, orange, yellow.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .demo_report import r2_lines, write_report
from .properties import COLORMAPS

# The preview's colour map (activation 0..1 -> linear RGB): 0 is the dull grey
# of the inactive body, so any activation stands out (inferno-like above it).
DEMO_COLORMAP = COLORMAPS["DEMO"]
__all__ = ["DemoOptions", "r2_lines", "run"]
ARM_BONES = ("upper_arm.R", "forearm.R")
LEFT_ARM_BONES = ("upper_arm.L", "forearm.L")
FEET_BONES = ("foot.L", "foot.R", "toe.L", "toe.R")
VIEWS = ("front", "side")


@dataclass
class DemoOptions:
    """What the demo script's command line sets."""

    out: Path
    config: Path
    quick: bool = False
    resolution: int = 360
    compare: int = 0
    animation: bool = True


# ----------------------------------------------------------------------------- frames


def preview_times(scene, events: list[tuple[str, float]]) -> list[tuple[str, float]]:
    """(name, recording time in s) of the preview frames of the replayed throw.

    Start of the window, arm cocking (largest recorded elbow flexion before
    release), ball release (the event inside the window; the peak summed
    activation when there is none), follow-through (40% of the way from
    release to the end of the window) and the peak summed activation when
    it is more than 0.08 s from all of these.
    """
    import numpy as np

    from . import store

    meta = store.meta(scene, "results")
    data = store.arrays(scene, "results")
    stage = meta["stages"][-1]
    t_sim = data[f"{stage}.time_s"]
    t0, t1 = float(t_sim[0]), float(t_sim[-1])
    peak = float(t_sim[int(np.argmax(data[f"{stage}.activations"].sum(axis=0)))])
    releases = [
        t for label, t in events if label.lower().replace("_", " ") == "ball release" and t0 <= t <= t1
    ]
    release = releases[0] if releases else peak
    cocking = 0.5 * (t0 + release)
    names = meta["motion_names"]
    if "elbow_flexion_r" in names:
        t_m = data["motion.time_s"]
        inside = (t_m >= t0) & (t_m <= release)
        if inside.any():
            elbow = data["motion.values"][names.index("elbow_flexion_r")]
            cocking = float(t_m[inside][int(np.argmax(elbow[inside]))])
    out = [
        ("start", t0),
        ("cocking", cocking),
        ("ball release", release),
        ("follow-through", release + 0.4 * (t1 - release)),
    ]
    if min(abs(peak - t) for _, t in out) > 0.08:  # a frame of its own only when it shows something new
        out.append(("peak activation", peak))
    return sorted(out, key=lambda item: item[1])


def scene_frame(scene, t_s: float, t0_s: float) -> int:
    """The scene frame of recording time ``t_s`` (the keying's own mapping, rounded)."""
    from . import timeline

    return timeline.event_frame(scene, t_s, t0_s)


# ----------------------------------------------------------------------------- look


def _body_points(scene, arm, body, frames) -> np.ndarray:
    """World points of the evaluated body at ``frames`` (every 20th vertex), for framing."""
    import bpy

    out = []
    for frame in frames:
        scene.frame_set(frame)
        dg = bpy.context.evaluated_depsgraph_get()
        ev = body.evaluated_get(dg)
        mesh = ev.to_mesh()
        co = np.empty(3 * len(mesh.vertices))
        mesh.vertices.foreach_get("co", co)
        ev.to_mesh_clear()
        M = np.array(body.matrix_world)
        pts = co.reshape(-1, 3)[::20]
        out.append(pts @ M[:3, :3].T + M[:3, 3])
    return np.vstack(out)


def cameras(scene, pts: np.ndarray, aspect: float) -> dict:
    """A front camera and one on the throwing arm's side, each framing every point (the whole body)."""
    import bpy
    from mathutils import Vector

    # the character faces -Y with its right on -X; cameras a little above, looking slightly down
    directions = {"front": np.array([0.0, -1.0, 0.1]), "side": np.array([-1.0, -0.25, 0.1])}
    out = {}
    for view, direction in directions.items():
        direction = direction / np.linalg.norm(direction)
        across = np.cross(direction, [0.0, 0.0, 1.0])
        across /= np.linalg.norm(across)
        up = np.cross(across, direction)
        cam = bpy.data.objects.new(f"DemoCamera.{view}", bpy.data.cameras.new(f"DemoCamera.{view}"))
        scene.collection.objects.link(cam)
        cam.data.lens, cam.data.sensor_fit = 50.0, "HORIZONTAL"
        tan_h = 0.5 * cam.data.sensor_width / cam.data.lens
        tan_v = tan_h / aspect
        spans = [np.ptp(pts @ axis) for axis in (across, up, direction)]
        target = pts.min(axis=0) + 0.5 * np.ptp(pts, axis=0)
        distance = max(0.5 * spans[0] / tan_h, 0.5 * spans[1] / tan_v) * 1.1 + 0.5 * spans[2]
        cam.location = Vector(target + distance * direction)
        cam.rotation_euler = Vector(target - np.array(cam.location)).to_track_quat("-Z", "Y").to_euler()
        out[view] = cam
    scene.camera = out["side"]
    sun = bpy.data.objects.new("DemoSun", bpy.data.lights.new("DemoSun", "SUN"))
    sun.rotation_euler = (0.6, 0.2, -0.8)
    scene.collection.objects.link(sun)
    return out


def _floor(scene) -> None:
    """A large floor plane at z = 0, so contact shows."""
    import bmesh
    import bpy

    mesh = bpy.data.meshes.new("DemoFloor")
    bm = bmesh.new()
    bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=3.0)
    bm.to_mesh(mesh)
    bm.free()
    colour = mesh.color_attributes.new("colour", "FLOAT_COLOR", "POINT")
    colour.data.foreach_set("color", np.tile([0.55, 0.55, 0.52, 1.0], len(mesh.vertices)).astype(np.float32))
    obj = bpy.data.objects.new("DemoFloor", mesh)
    scene.collection.objects.link(obj)


def arm_pixels(scene, camera, arm, bones=ARM_BONES) -> list[list[float]]:
    """Pixel positions (x right, y down) of points along ``bones`` at the current frame."""
    from bpy_extras.object_utils import world_to_camera_view

    w, h = scene.render.resolution_x, scene.render.resolution_y
    out = []
    for name in bones:
        if name not in arm.pose.bones:
            continue
        b = arm.pose.bones[name]
        head, tail = arm.matrix_world @ b.head, arm.matrix_world @ b.tail
        for f in np.linspace(0.1, 0.9, 5):
            p = world_to_camera_view(scene, camera, head.lerp(tail, float(f)))
            out.append([round(float(p.x) * w, 1), round(float(1.0 - p.y) * h, 1)])
    return out


def _demo_colours(body) -> None:
    """Put the demo's colour map into the body's activation Color Ramp."""
    from . import activation

    group = body.modifiers[activation.MODIFIER].node_group
    for node in group.nodes:
        if node.bl_idname == "ShaderNodeValToRGB":
            activation.set_ramp(node.color_ramp, "DEMO")


def _smoothstep(lo: float, hi: float, x):
    t = np.clip((np.asarray(x, dtype=float) - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def demo_regions(body, arm, skeleton, muscles) -> dict:
    """Region weights covering a muscle's whole side of its limb segment (rest pose).

    The extension's regions are strips along each muscle's line; for a small
    preview a muscle takes the whole front (flexor) or back (extensor) of its
    segment: the proximal 45% of the upper arm for the shoulder, the rest of
    it for the elbow, the forearm for the wrist, with soft edges and the
    skin weights of that bone; overlapping weights sum to at most 1.
    """
    from ..synergy_addon.character import rig

    n = len(body.data.vertices)
    co = np.empty(3 * n)
    body.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    forward = rig.to_blender([1.0, 0.0, 0.0])
    weights = {}
    for m in muscles:
        seg = skeleton.dof(m.dof).segment
        parent = skeleton.segment(seg).parent
        if m.dof.startswith("shoulder"):
            bone, span = rig.bone_of(seg), (0.0, 0.45)
        else:
            bone, span = rig.bone_of(parent), ((0.4, 1.0) if m.dof.startswith("elbow") else (0.0, 1.0))
        group = body.vertex_groups.get(bone)
        skin = np.zeros(n)
        if group is not None:
            for v in body.data.vertices:
                for g in v.groups:
                    if g.group == group.index:
                        skin[v.index] = g.weight
        b = arm.data.bones[bone]
        head, tail = np.asarray(b.head_local), np.asarray(b.tail_local)
        axis = tail - head
        along = (co - head) @ axis / float(axis @ axis)
        radial = co - (head + along[:, None] * axis)
        radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-9)
        side = (1.0 if m.moment_arm > 0 else -1.0) * (radial @ forward)
        lo, hi = span
        length_w = (1.0 - _smoothstep(hi - 0.05, hi + 0.05, along)) * (
            1.0 if lo <= 0.0 else _smoothstep(lo - 0.05, lo + 0.05, along)
        )
        weights[m.name] = np.clip(skin, 0, 1) * _smoothstep(-0.35, 0.25, side) * length_w
    total = np.sum(list(weights.values()), axis=0)
    scale = 1.0 / np.maximum(total, 1.0)
    return {name: w * scale for name, w in weights.items()}


def _set_regions(body, weights: dict) -> None:
    """Overwrite the body's region attributes (the keyed activations stay as they are)."""
    from . import activation

    for name, w in weights.items():
        attr = body.data.attributes.get(activation.MASK_PREFIX + name)
        if attr is not None:
            attr.data.foreach_set("value", np.asarray(w, dtype=np.float32))
    body.data.update()


def _render_settings(scene, height: int) -> None:
    import bpy

    scene.render.engine = "BLENDER_WORKBENCH"
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "VERTEX"
    shading.show_cavity = False
    shading.show_shadows = False
    if scene.world is None:
        scene.world = bpy.data.worlds.new("DemoWorld")
    scene.world.color = (0.8, 0.8, 0.78)
    # Standard view: the rendered colours are the colour map's (no filmic desaturation)
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.render.resolution_y = height
    scene.render.resolution_x = int(round(height * 4 / 3))
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"


# ----------------------------------------------------------------------------- main


def _ran(op, **kwargs) -> bool:
    """Run an operator; False (with its message printed) when it failed or was cancelled."""
    try:
        ok = op(**kwargs) == {"FINISHED"}
    except RuntimeError as exc:  # an operator that reports an error raises in background mode
        print(f"error: {op.idname_py()}: {exc}", file=sys.stderr)
        return False
    if not ok:
        print(f"error: {op.idname_py()} did not finish (see the messages above)", file=sys.stderr)
    return ok


def demo_config(opts: DemoOptions):
    """The config to solve (the sample's, with --quick/--compare applied and written out) and what changed."""
    from ..synergy_addon.config import dump_config, load_config

    source = opts.config.resolve()
    config = load_config(source)
    changes = []
    if opts.quick:
        config.solve.parameter_evaluations = 20
        config.solve.coefficient_iterations = 3
        config.solve.knot_spacing_s = max(config.solve.knot_spacing_s, 0.2)  # half the C(t) knots
        changes.append("quick budgets")
    n_muscles = len(config.emg.muscles)
    if opts.compare and not config.synergies.compare_n and opts.compare != config.synergies.n:
        if not 1 <= opts.compare <= n_muscles:
            raise ValueError(f"--compare {opts.compare}: choose 1 to {n_muscles} (or 0)")
        config.synergies.compare_n = [opts.compare]
        changes.append(f"compare_n = [{opts.compare}]")
    if not changes:
        return source, changes
    path = opts.out / "demo.toml"
    header = f"# {source} with {', '.join(changes)} (samples/run_demo.py)\n"
    path.write_text(header + dump_config(config), encoding="utf-8")
    return path, changes


def render_previews(scene, arm, shots: list[dict], cams: dict, out: Path) -> None:
    """Each preview frame from the front and from the side (``preview_<k>_<name>_<view>_frame<N>.png``)."""
    import bpy

    for old in out.glob("preview_*.png"):  # an earlier run's frames would mislead
        old.unlink()
    for k, shot in enumerate(shots):
        scene.frame_set(shot["frame"])
        slug = shot["name"].replace(" ", "_").replace("-", "_")
        for view in VIEWS:
            scene.camera = cams[view]
            path = out / f"preview_{k}_{slug}_{view}_frame{shot['frame']:04d}.png"
            scene.render.filepath = str(path)
            bpy.ops.render.render(write_still=True)
            shot[f"file_{view}"] = str(path)
            shot[f"arm_pixels_{view}"] = arm_pixels(scene, cams[view], arm)
            shot[f"left_arm_pixels_{view}"] = arm_pixels(scene, cams[view], arm, LEFT_ARM_BONES)
            shot[f"feet_pixels_{view}"] = arm_pixels(scene, cams[view], arm, FEET_BONES)
        shot["file"] = shot["file_side"]
        shot["arm_pixels"], shot["left_arm_pixels"] = shot["arm_pixels_side"], shot["left_arm_pixels_side"]
    scene.camera = cams["side"]


def _solve(scene, config_path: Path, results_dir: Path, timings: dict) -> dict | None:
    """One solve: the operator stores it in the scene and writes the report from the same result.

    Returns the stored summary, or None when the solve failed (its message printed).
    """
    import bpy

    from . import store

    scene.synergy.config_path = str(config_path)
    scene.render.fps = 50  # the 100 Hz recording lands on every other sample
    t = time.perf_counter()
    if not _ran(bpy.ops.synergy.solve, report_dir=str(results_dir)):
        return None
    timings["solve and report"] = time.perf_counter() - t
    summary = store.meta(scene, "results")["summary"]
    solver_s = float(summary.get("timings_s", {}).get("total", 0.0))
    timings["  of which report"] = max(timings["solve and report"] - solver_s, 0.0)
    return summary


def _character(scene, config, summary: dict, timings: dict) -> bool:
    """Build the character, key the result onto it and colour it for the previews; False on failure."""
    import bpy

    s = scene.synergy
    s.height_m, s.mass_kg = float(config.subject.height_m), float(config.subject.mass_kg)
    t = time.perf_counter()
    for op in (bpy.ops.synergy.build_character, bpy.ops.synergy.apply_result):
        if not _ran(op):
            return False
    arm, body = s.armature, s.body_mesh
    if body is not None:
        _demo_colours(body)
        from ..synergy_addon.character.muscles import muscles_for
        from ..synergy_addon.character.skeleton import build_skeleton

        skeleton = build_skeleton(s.height_m, s.mass_kg)
        muscles = muscles_for(summary["synergies"]["muscles"]).muscles
        _set_regions(body, demo_regions(body, arm, skeleton, muscles))
        from .body import muscle_objects

        for obj in muscle_objects().values():
            _demo_colours(obj)
    timings["character and keying"] = time.perf_counter() - t
    return True


def _stage_and_save(scene, config, summary: dict, opts: DemoOptions, out: Path, timings: dict):
    """Preview frames, render settings, floor and cameras; save the .blend and the scene's config.

    Returns ``(shots, cams)``, or None when the config export failed.
    """
    import bpy

    from .timeline import recording_events

    t = time.perf_counter()
    arm, body = scene.synergy.armature, scene.synergy.body_mesh
    t0 = float(summary["trials"]["replay_window_s"][0])
    shots = [
        {"name": name, "time_s": round(ts, 4), "frame": scene_frame(scene, ts, t0)}
        for name, ts in preview_times(scene, recording_events(config.emg.file))
    ]
    _render_settings(scene, opts.resolution)
    _floor(scene)
    aspect = scene.render.resolution_x / scene.render.resolution_y
    cams = cameras(scene, _body_points(scene, arm, body, [p["frame"] for p in shots]), aspect)
    scene.frame_set(scene.frame_start)
    bpy.ops.wm.save_as_mainfile(filepath=str(out / "throwing.blend"), relative_remap=True)
    if not _ran(bpy.ops.synergy.export_config, filepath=str(out / "scene.toml")):
        return None
    timings["save"] = time.perf_counter() - t
    return shots, cams


def _render(scene, shots: list[dict], cams: dict, opts: DemoOptions, out: Path, timings: dict):
    """The previews, the strip and the animation; returns ``(strip, animation)`` (None where not written)."""
    from .preview import write_animation, write_strip

    t = time.perf_counter()
    render_previews(scene, scene.synergy.armature, shots, cams, out)
    strip = out / "preview_strip.png"
    try:
        write_strip(shots, strip, "replayed throw, after C(t) optimisation")
    except ImportError:  # Blender's own Python has no matplotlib
        print("note: no preview strip (matplotlib is not installed in this Python)")
        strip = None
    timings["render"] = time.perf_counter() - t
    animation = None
    if opts.animation:
        t = time.perf_counter()
        try:
            animation = out / "preview.gif"
            n_frames = write_animation(scene, animation, max(120, opts.resolution * 2 // 3))
            timings[f"animation ({n_frames} fr.)"] = time.perf_counter() - t
        except ImportError:
            print("note: no preview.gif (Pillow is not installed in this Python)")
            animation = None
    return strip, animation


def run(opts: DemoOptions) -> int:
    """The whole demo (the extension registered, a fresh scene); returns the exit status."""
    import bpy

    from ..synergy_addon.config import load_config

    out = opts.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    wall = time.perf_counter()
    config_path, changes = demo_config(DemoOptions(**{**opts.__dict__, "out": out}))
    config = load_config(config_path)
    scene = bpy.context.scene
    timings: dict[str, float] = {}
    summary = _solve(scene, config_path, out / "results", timings)
    if summary is None or not _character(scene, config, summary, timings):
        return 1
    staged = _stage_and_save(scene, config, summary, opts, out, timings)
    if staged is None:
        return 1
    shots, cams = staged
    strip, animation = _render(scene, shots, cams, opts, out, timings)
    timings["total"] = time.perf_counter() - wall
    write_report(out, scene, summary, shots, strip, animation, config_path, opts.config, changes, timings)
    return 0
