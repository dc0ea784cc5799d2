"""The demo: solve the throwing sample, key it onto the built-in full-body
character with activation colours, save the .blend, render a preview and
write the report.

    python samples/run_demo.py --out DIR [--quick]        (with the bpy module)
    blender --background --python samples/run_demo.py -- --out DIR [--quick]

One solve (extraction, muscle-parameter optimisation, C(t) optimisation and
filter; ``--compare 5`` adds the paper's 5-synergy model beside the 2-synergy
one) serves both the scene and the report: the Solve operator writes
``DIR/results`` (results.json, CSVs, MJCF, figures like the paper's 5 to 12)
from the same result it stores in the scene. The preview renders the
replayed throw at its start, arm cocking, ball release (the recording's
``Ball Release`` event) and follow-through from the right (the throwing
arm's side), with a colour map in which 0 is a dull grey and active muscles
turn purple, red, orange, yellow; ``DIR/preview_strip.png`` puts the frames
side by side with the colour legend, ``DIR/preview.gif`` plays the throw.
At the end the r^2 table beside the paper's, the timings and every path are
printed; ``DIR/demo.json`` holds the same. ``--quick`` cuts the optimisers'
budgets for a smoke test; the result is then less close to the recording.
The config actually solved (the sample's with these changes) is
``DIR/demo.toml``.

The extension is loaded straight from this repository (no install needed).
Open the saved ``throwing.blend`` in Blender and press Play: the arm follows
the simulation, the rest of the body the recording, and the body mesh shows
each muscle's activation (viewport shading Solid > Color > Attribute, or
Material Preview / Rendered).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "samples" / "configs" / "throwing.toml"

# The preview's colour map (activation 0..1 -> linear RGB): 0 is the dull grey
# of the inactive body, so any activation stands out (inferno-like above it).
DEMO_COLORMAP = (
    (0.0, (0.16, 0.17, 0.21, 1.0)),
    (0.15, (0.20, 0.04, 0.32, 1.0)),
    (0.4, (0.75, 0.03, 0.06, 1.0)),
    (0.7, (1.0, 0.30, 0.0, 1.0)),
    (1.0, (1.0, 0.85, 0.08, 1.0)),
)
ARM_BONES = ("humerus_r", "ulna_r", "radius_r")
LEFT_ARM_BONES = ("humerus_l", "ulna_l", "radius_l")


def _args() -> argparse.Namespace:
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    parser = argparse.ArgumentParser(
        prog="run_demo.py", description=" ".join(__doc__.split("\n\n")[0].split())
    )
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument(
        "--config", type=Path, default=CONFIG, help="solve config (default: the throwing sample)"
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="small optimiser budgets and C(t) knots 0.2 s apart (a smoke test)",
    )
    parser.add_argument("--resolution", type=int, default=360, help="preview height in pixels (width 4:3)")
    parser.add_argument(
        "--compare",
        type=int,
        default=0,
        metavar="N",
        help="also fit an N-synergy model, as the paper's 5 beside its 2 (Figure 12, Tables 1 and 2's "
        "other columns; roughly doubles the solve; only when the config compares none)",
    )
    parser.add_argument("--no-animation", action="store_true", help="skip the animated preview (preview.gif)")
    return parser.parse_args(argv)


def _load_extension():
    """Import this repository as the package ``synergy_control`` and register it."""
    import importlib

    link_dir = Path(tempfile.mkdtemp(prefix="synergy_demo_"))
    (link_dir / "synergy_control").symlink_to(REPO, target_is_directory=True)
    sys.path.insert(0, str(link_dir))
    addon = importlib.import_module("synergy_control")
    addon.register()
    return addon


# ----------------------------------------------------------------------------- events and frames


def recording_events(config) -> list[tuple[str, float]]:
    """(label, time in s) of the recording's events: the C3D's, else an ``events.csv`` beside it."""
    from synergy_control.synergy_addon.errors import SynergyError

    emg = Path(config.emg.file)
    if emg.suffix.lower() == ".c3d":
        from synergy_control.synergy_addon.io.c3d import read_c3d

        try:
            events = [(e.label, float(e.time_s)) for e in read_c3d(emg).events]
        except (OSError, SynergyError):
            events = []
        if events:
            return events
    table = emg.parent / "events.csv"
    if table.is_file():
        with open(table, newline="", encoding="utf-8") as fh:
            return [(row["label"], float(row["time_s"])) for row in csv.DictReader(fh)]
    return []


def preview_times(scene, events: list[tuple[str, float]]) -> list[tuple[str, float]]:
    """(name, recording time in s) of the preview frames of the replayed throw.

    Start of the window, arm cocking (largest recorded elbow flexion before
    release), ball release (the event inside the window; the peak summed
    activation when there is none), follow-through (40% of the way from
    release to the end of the window) and the peak summed activation when
    it is more than 0.08 s from all of these.
    """
    import numpy as np
    from synergy_control.operators import store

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
    from synergy_control.operators import animation

    return int(round(float(animation.frames_for_times([t_s], scene, t0_s=t0_s)[0])))


# ----------------------------------------------------------------------------- look


def _demo_colours(body) -> None:
    """Put the demo's colour map into the body's activation Color Ramp."""
    from synergy_control.operators import activation

    group = body.modifiers[activation.MODIFIER].node_group
    for node in group.nodes:
        if node.bl_idname != "ShaderNodeValToRGB":
            continue
        ramp = node.color_ramp
        ramp.color_mode, ramp.interpolation = "RGB", "LINEAR"
        while len(ramp.elements) > len(DEMO_COLORMAP):
            ramp.elements.remove(ramp.elements[-1])
        while len(ramp.elements) < len(DEMO_COLORMAP):
            ramp.elements.new(0.5)
        for element, (pos, col) in zip(ramp.elements, DEMO_COLORMAP):
            element.position, element.color = pos, col


def _smoothstep(lo: float, hi: float, x):
    import numpy as np

    t = np.clip((np.asarray(x, dtype=float) - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def demo_regions(body, arm, muscle_names: list[str], height_m: float, mass_kg: float) -> dict:
    """Region weights that cover a muscle's whole side of its limb segment (rest pose).

    The extension's regions (``character.muscle_regions``) are narrow strips
    along each muscle's line; on the coarse tube mesh of the built-in body
    they are a few vertices wide, too thin to read in a small preview. Here a
    muscle takes the whole front (flexor, positive moment arm) or back
    (extensor) of its segment: the proximal 45% of the humerus for the
    shoulder, the rest of the humerus for the elbow, the forearm for the
    wrist, with soft edges; overlapping weights sum to at most 1.
    """
    import numpy as np
    from synergy_control.synergy_addon.character.muscles import muscles_for
    from synergy_control.synergy_addon.character.skeleton import build_skeleton

    skeleton = build_skeleton(height_m, mass_kg)
    muscles = muscles_for(muscle_names).muscles
    n = len(body.data.vertices)
    co = np.empty(3 * n)
    body.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    owner = np.full(n, -1)
    for v in body.data.vertices:
        if len(v.groups):
            owner[v.index] = max(v.groups, key=lambda g: g.weight).group
    group_index = {g.name: g.index for g in body.vertex_groups}
    bones = arm.data.bones
    weights = {}
    for m in muscles:
        seg = skeleton.dof(m.dof).segment
        parent = skeleton.segment(seg).parent
        if m.dof.startswith("shoulder") or parent is None:
            bone, span = bones[seg], (0.0, 0.45)
        else:
            bone = bones[parent]
            if bone.length < 1e-3 and bone.parent is not None:
                bone = bone.parent
            span = (0.4, 1.0) if m.dof.startswith("elbow") else (0.0, 1.0)
        head, tail = np.asarray(bone.head_local), np.asarray(bone.tail_local)
        # the twin bones of the forearm (ulna, radius) share one place: take both tubes
        twins = [
            b.name
            for b in bones
            if np.allclose(b.head_local, head, atol=1e-4) and np.allclose(b.tail_local, tail, atol=1e-4)
        ]
        mine = np.isin(owner, [group_index[t] for t in twins if t in group_index])
        axis = tail - head
        along = (co - head) @ axis / float(axis @ axis)
        radial = co - (head + along[:, None] * axis)
        radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-9)
        side = (1.0 if m.moment_arm > 0 else -1.0) * radial[:, 0]  # +X: the front in the rest pose
        lo, hi = span
        length_w = _smoothstep(lo - 0.05, lo + 0.05, along) * (1.0 - _smoothstep(hi - 0.05, hi + 0.05, along))
        if lo <= 0.0:
            length_w = 1.0 - _smoothstep(hi - 0.05, hi + 0.05, along)
        weights[m.name] = np.where(mine, _smoothstep(-0.35, 0.25, side) * length_w, 0.0)
    total = np.sum(list(weights.values()), axis=0)
    scale = 1.0 / np.maximum(total, 1.0)
    return {name: w * scale for name, w in weights.items()}


def _set_regions(body, weights: dict) -> None:
    """Overwrite the body's region attributes (the keyed activations stay as they are)."""
    import numpy as np
    from synergy_control.operators import activation

    for name, w in weights.items():
        attr = body.data.attributes.get(activation.MASK_PREFIX + name)
        if attr is not None:
            attr.data.foreach_set("value", np.asarray(w, dtype=np.float32))
    body.data.update()


def _bone_points(scene, arm, frames) -> list:
    import numpy as np

    points = []
    for frame in frames:
        scene.frame_set(frame)
        for b in arm.pose.bones:
            if b.name.split("_")[0] in ("femur", "tibia", "calcn", "toes", "talus"):
                continue
            points.append(np.array(arm.matrix_world @ b.head))
            points.append(np.array(arm.matrix_world @ b.tail))
    return points


def _camera_and_light(scene, arm, frames, aspect: float) -> None:
    """A camera on the right (throwing-arm) side, a little in front, framing every preview pose."""
    import bpy
    import numpy as np
    from mathutils import Vector

    pts = np.array(_bone_points(scene, arm, frames))
    # X forward, Y left, Z up: the camera stands to the subject's right (-Y), 30 degrees to the front.
    direction = np.array([np.sin(np.radians(30)), -np.cos(np.radians(30)), 0.12])
    direction /= np.linalg.norm(direction)
    across = np.cross(direction, [0.0, 0.0, 1.0])
    across /= np.linalg.norm(across)
    up = np.cross(across, direction)
    cam = bpy.data.objects.new("DemoCamera", bpy.data.cameras.new("DemoCamera"))
    scene.collection.objects.link(cam)
    cam.data.lens, cam.data.sensor_fit = 50.0, "HORIZONTAL"
    tan_h = 0.5 * cam.data.sensor_width / cam.data.lens
    tan_v = tan_h / aspect
    spans = [np.ptp(pts @ axis) for axis in (across, up, direction)]
    target = pts.min(axis=0) + 0.5 * np.ptp(pts, axis=0)
    margin = 1.2  # the body mesh is thicker than its bones
    distance = max(0.5 * spans[0] / tan_h, 0.5 * spans[1] / tan_v) * margin + 0.5 * spans[2]
    cam.location = Vector(target + distance * direction)
    cam.rotation_euler = Vector(target - np.array(cam.location)).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    sun = bpy.data.objects.new("DemoSun", bpy.data.lights.new("DemoSun", "SUN"))
    sun.rotation_euler = (0.6, 0.2, -0.8)
    scene.collection.objects.link(sun)


def _ball(scene, arm, release_frame: int) -> None:
    """A white ball in the right hand up to the release frame."""
    import bmesh
    import bpy

    if "hand_r" not in arm.data.bones:
        return
    ball_mesh = bpy.data.meshes.new("DemoBall")
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=16, v_segments=8, radius=0.06)
    bm.to_mesh(ball_mesh)
    bm.free()
    white = ball_mesh.color_attributes.new("colour", "FLOAT_COLOR", "POINT")
    for item in white.data:
        item.color = (0.95, 0.95, 0.92, 1.0)
    ball_mesh.color_attributes.active_color = white
    for poly in ball_mesh.polygons:
        poly.use_smooth = True
    ball = bpy.data.objects.new("DemoBall", ball_mesh)
    scene.collection.objects.link(ball)
    ball.parent, ball.parent_type, ball.parent_bone = arm, "BONE", "hand_r"
    ball.location = (0.0, -0.06, 0.0)  # bone space: a little back from the hand bone's tip
    # in the hand until release, gone after it
    for frame, hidden in ((release_frame, False), (release_frame + 1, True)):
        ball.hide_render = ball.hide_viewport = hidden
        ball.keyframe_insert("hide_render", frame=frame)
        ball.keyframe_insert("hide_viewport", frame=frame)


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


def arm_pixels(scene, arm, bones=ARM_BONES) -> list[list[float]]:
    """Pixel positions (x right, y down) of points along ``bones`` (the right arm) at the current frame."""
    import numpy as np
    from bpy_extras.object_utils import world_to_camera_view

    w, h = scene.render.resolution_x, scene.render.resolution_y
    out = []
    for name in bones:
        if name not in arm.pose.bones:
            continue
        b = arm.pose.bones[name]
        head, tail = arm.matrix_world @ b.head, arm.matrix_world @ b.tail
        for f in np.linspace(0.0, 1.0, 6):
            p = world_to_camera_view(scene, scene.camera, head.lerp(tail, float(f)))
            out.append([round(float(p.x) * w, 1), round(float(1.0 - p.y) * h, 1)])
    return out


def _srgb(linear):
    import numpy as np

    x = np.clip(np.asarray(linear, dtype=float), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def write_strip(previews: list[dict], path: Path, title: str) -> None:
    """The preview frames side by side with their names and the colour legend (PNG)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LinearSegmentedColormap
    from matplotlib.figure import Figure
    from matplotlib.image import imread

    images = [imread(p["file"]) for p in previews]
    h, w = images[0].shape[:2]
    n = len(images)
    fig = Figure(figsize=(n * w / 100, h / 100 + 1.1), dpi=100)
    FigureCanvasAgg(fig)
    for k, (img, p) in enumerate(zip(images, previews)):
        ax = fig.add_axes([k / n, 0.9 / (h / 100 + 1.1), 1 / n, (h / 100) / (h / 100 + 1.1)])
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(f"{p['name']}  (t = {p['time_s']:.2f} s, frame {p['frame']})", fontsize=9, pad=2)
    cmap = LinearSegmentedColormap.from_list(
        "demo", [(pos, tuple(_srgb(col[:3]))) for pos, col in DEMO_COLORMAP]
    )
    cax = fig.add_axes([0.3, 0.35 / (h / 100 + 1.1), 0.4, 0.18 / (h / 100 + 1.1)])
    cax.imshow(np.linspace(0, 1, 256)[None, :], aspect="auto", cmap=cmap, extent=(0, 1, 0, 1))
    cax.set_yticks([])
    cax.set_xticks([0, 0.25, 0.5, 0.75, 1.0])
    cax.tick_params(labelsize=7)
    cax.set_xlabel(f"muscle activation (0: inactive, 1: maximal); {title}", fontsize=8, labelpad=1)
    fig.savefig(os.fspath(path))


def write_animation(scene, path: Path, height: int, step: int = 2) -> int:
    """Render every ``step``-th frame at ``height`` pixels into an animated GIF; returns the frame count.

    Played at the scene's rate divided by ``step``, so the GIF runs in real
    time. The frames are rendered into a temporary folder beside ``path``.
    """
    import shutil

    from PIL import Image  # matplotlib's own dependency

    render = scene.render
    saved = (render.resolution_x, render.resolution_y, render.filepath)
    tmp = Path(tempfile.mkdtemp(prefix=".frames.", dir=path.parent))
    try:
        render.resolution_y = height
        render.resolution_x = int(round(height * 4 / 3))
        frames = []
        for frame in range(scene.frame_start, scene.frame_end + 1, step):
            scene.frame_set(frame)
            render.filepath = str(tmp / f"{frame:04d}.png")
            bpy_render()
            frames.append(Image.open(render.filepath).convert("RGB"))
        duration_ms = int(round(1000.0 * step * scene.render.fps_base / scene.render.fps))
        frames[0].save(path, save_all=True, append_images=frames[1:], duration=duration_ms, loop=0)
        return len(frames)
    finally:
        render.resolution_x, render.resolution_y, render.filepath = saved
        shutil.rmtree(tmp, ignore_errors=True)


def bpy_render() -> None:
    """Render the current frame to ``scene.render.filepath``."""
    import bpy

    bpy.ops.render.render(write_still=True)


# ----------------------------------------------------------------------------- report text


def r2_lines(summary: dict) -> list[str]:
    """The r^2 per stage and DoF beside the paper's Tables 1 and 2 (and the compared models)."""

    def txt(value) -> str:
        return "neg." if value is None else f"{value:.4f}"

    n = summary.get("n_synergies", 2)
    paper_all = summary.get("paper_r2", {})
    compared = {int(k): v for k, v in summary.get("comparisons", {}).items() if v.get("r2")}
    tables = {"parameters": "Table 1", "coefficients": "Table 2"}
    head = f"{'stage':<14}{'DoF':<20}{f'N={n}':>8}{'paper':>8}"
    for m in sorted(compared):
        head += f"{f'N={m}':>9}{'paper':>8}"
    lines = [head + "   (paper: Cruz Ruiz et al. 2016)"]
    for stage, table in summary["r2"].items():
        for dof, value in table.items():
            paper = paper_all.get(f"{n}-synergy", {}).get(stage)
            row = f"{stage:<14}{dof:<20}{'nan' if value is None else txt(value):>8}"
            row += f"{txt(paper.get(dof)) if paper else '-':>8}"
            for m in sorted(compared):
                other = compared[m]["r2"].get(stage, {})
                ref = paper_all.get(f"{m}-synergy", {}).get(stage)
                row += f"{txt(other[dof]) if dof in other else '-':>9}"
                row += f"{txt(ref.get(dof)) if ref else '-':>8}"
            if stage in tables:
                row += f"   {tables[stage]}"
            lines.append(row)
    return lines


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


def main() -> int:
    args = _args()
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    wall = time.perf_counter()
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.filepaths.save_version = 0  # no throwing.blend1 beside the file
    addon = _load_extension()
    from synergy_control.operators import store
    from synergy_control.synergy_addon.config import dump_config, load_config

    source = args.config.resolve()
    config = load_config(source)
    changes = []
    if args.quick:
        config.solve.parameter_evaluations = 20
        config.solve.coefficient_iterations = 3
        config.solve.knot_spacing_s = max(config.solve.knot_spacing_s, 0.2)  # half the C(t) knots
        changes.append("quick budgets")
    n_muscles = len(config.emg.muscles)
    if args.compare and not config.synergies.compare_n and args.compare != config.synergies.n:
        if not 1 <= args.compare <= n_muscles:
            print(f"error: --compare {args.compare}: choose 1 to {n_muscles} (or 0)", file=sys.stderr)
            return 1
        config.synergies.compare_n = [args.compare]
        changes.append(f"compare_n = [{args.compare}]")
    config_path = source
    if changes:
        # the demo's variant of the config, written out so the command line can rerun it
        config_path = out / "demo.toml"
        header = f"# {source} with {', '.join(changes)} (samples/run_demo.py)\n"
        config_path.write_text(header + dump_config(config), encoding="utf-8")
        config = load_config(config_path)
    scene = bpy.context.scene
    s = scene.synergy
    s.config_path = str(config_path)
    scene.render.fps = 50  # the 100 Hz recording lands on every other sample
    timings: dict[str, float] = {}
    results_dir = out / "results"

    t = time.perf_counter()
    # One solve: the operator stores it in the scene and writes the report from the same result.
    if not _ran(bpy.ops.synergy.solve, report_dir=str(results_dir)):
        return 1
    timings["solve and report"] = time.perf_counter() - t
    summary = store.meta(scene, "results")["summary"]
    # what the operator spent beyond the pipeline: the report's files and figures, the scene's copy
    solver_s = float(summary.get("timings_s", {}).get("total", 0.0))
    timings["  of which report"] = max(timings["solve and report"] - solver_s, 0.0)
    s.height_m = float(config.subject.height_m)
    s.mass_kg = float(config.subject.mass_kg)

    t = time.perf_counter()
    for op in (bpy.ops.synergy.build_character, bpy.ops.synergy.apply_result):
        if not _ran(op):
            return 1
    arm, body = s.armature, s.body_mesh
    if body is not None:
        _demo_colours(body)
        _set_regions(body, demo_regions(body, arm, summary["synergies"]["muscles"], s.height_m, s.mass_kg))
    timings["character and keying"] = time.perf_counter() - t

    t = time.perf_counter()
    t0 = float(summary["trials"]["replay_window_s"][0])
    shots = [
        {"name": name, "time_s": round(ts, 4), "frame": scene_frame(scene, ts, t0)}
        for name, ts in preview_times(scene, recording_events(config))
    ]
    _render_settings(scene, args.resolution)
    aspect = scene.render.resolution_x / scene.render.resolution_y
    _camera_and_light(scene, arm, [p["frame"] for p in shots], aspect)
    release = [p["frame"] for p in shots if p["name"] == "ball release"]
    _ball(scene, arm, release[0] if release else scene.frame_end)
    scene.frame_set(scene.frame_start)
    blend = out / "throwing.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    if not _ran(bpy.ops.synergy.export_config, filepath=str(out / "scene.toml")):
        return 1
    timings["save"] = time.perf_counter() - t

    t = time.perf_counter()
    for old in out.glob("preview_*.png"):  # an earlier run's frames would mislead
        old.unlink()
    for k, shot in enumerate(shots):
        scene.frame_set(shot["frame"])
        slug = shot["name"].replace(" ", "_").replace("-", "_")
        scene.render.filepath = str(out / f"preview_{k}_{slug}_frame{shot['frame']:04d}.png")
        bpy.ops.render.render(write_still=True)
        shot["file"] = scene.render.filepath
        shot["arm_pixels"] = arm_pixels(scene, arm)
        shot["left_arm_pixels"] = arm_pixels(scene, arm, LEFT_ARM_BONES)
    strip = out / "preview_strip.png"
    try:
        write_strip(shots, strip, "replayed throw, after C(t) optimisation")
    except ImportError:  # Blender's own Python has no matplotlib
        print("note: no preview strip (matplotlib is not installed in this Python)")
        strip = None
    timings["render"] = time.perf_counter() - t
    animation = None
    if not args.no_animation:
        t = time.perf_counter()
        try:
            animation = out / "preview.gif"
            n_frames = write_animation(scene, animation, max(120, args.resolution * 2 // 3))
            timings[f"animation ({n_frames} fr.)"] = time.perf_counter() - t
        except ImportError:
            print("note: no preview.gif (Pillow is not installed in this Python)")
            animation = None
    timings["total"] = time.perf_counter() - wall

    report = json.loads((results_dir / "results.json").read_text())
    figures = sorted(str(results_dir / f) for f in report.get("figures", []))
    manifest = {
        "blend": str(blend),
        "results": str(results_dir / "results.json"),
        "figures": figures,
        "previews": shots,
        "strip": str(strip) if strip else None,
        "animation": str(animation) if animation else None,
        "config": str(config_path),
        "scene_config": str(out / "scene.toml"),
        "frames": [scene.frame_start, scene.frame_end],
        "fps": scene.render.fps,
        "r2": summary["r2"],
        "timings_s": {"solver": summary.get("timings_s", {}), "demo": timings},
    }
    (out / "demo.json").write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")

    print("\nr^2 of the replayed throw against the recording:")
    for line in r2_lines(summary):
        print("  " + line)
    print("\ntimings (s):")
    for name, secs in summary.get("timings_s", {}).items():
        print(f"  solver {name:<20}{secs:8.1f}")
    for name, secs in timings.items():
        print(f"  demo   {name:<20}{secs:8.1f}")
    print("\noutputs:")
    print(f"  scene:    {blend}  (frames {scene.frame_start}-{scene.frame_end} at {scene.render.fps} fps)")
    print(f"  results:  {results_dir / 'results.json'}  (CSVs, model.xml, config.toml beside it)")
    for f in figures:
        print(f"  figure:   {f}")
    for shot in shots:
        print(f"  preview:  {shot['file']}  ({shot['name']}, t = {shot['time_s']:.2f} s)")
    if strip:
        print(f"  strip:    {strip}  (frames and colour legend)")
    if animation:
        print(f"  animation: {animation}  (the replayed throw, real time)")
    print(f"  config:   {config_path}  (scene's own: {out / 'scene.toml'})")
    if changes:
        print(f"            = {source} with {', '.join(changes)}")
    print(f"  manifest: {out / 'demo.json'}")
    addon.unregister()
    return 0


if __name__ == "__main__":
    try:
        code = main()
    except Exception:  # still leave through the exit below: the bpy module can hang otherwise
        import traceback

        traceback.print_exc()
        code = 1
    sys.stdout.flush()
    if "bpy" in sys.modules and not sys.modules["bpy"].app.binary_path.endswith("blender"):
        os._exit(code)  # the bpy module can hang while freeing memory at exit
    sys.exit(code)
