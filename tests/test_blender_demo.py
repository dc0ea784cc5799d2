"""samples/run_demo.py (the extension's operators/demo.py) with the bpy module
(quick budgets, the sample's first 4 throws), run once for the file: one
solve gives the scene and the report, the saved .blend plays and renders on
its own, the previews show the whole body, feet in frame, from the front and
the side, and the ball-release preview shows the activation colours on the
right arm."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO, SAMPLES
from test_blender_support import run_blender

THROWING = SAMPLES / "configs" / "throwing.toml"


def _warm(pixels: np.ndarray) -> np.ndarray:
    """Red, orange or yellow (the active end of the demo's colour map), not the grey body or purple."""
    r, g, b = pixels[:, 0], pixels[:, 1], pixels[:, 2]
    return (r > 0.45) & (r > g + 0.2) & (r > b + 0.1)


def _coloured(pixels: np.ndarray) -> np.ndarray:
    """Any colour of the map above rest (purple to yellow), not the grey body."""
    return (pixels.max(axis=1) - pixels.min(axis=1)) > 0.15


def _around(img: np.ndarray, points, half: int = 2) -> np.ndarray:
    h, w = img.shape[:2]
    out = []
    for x, y in points:
        xi, yi = int(x), int(y)
        if 0 <= xi < w and 0 <= yi < h:
            out.append(
                img[max(0, yi - half) : yi + half + 1, max(0, xi - half) : xi + half + 1].reshape(-1, 3)
            )
    return np.vstack(out)


FIGURES = (
    "fig05_synergies.png",
    "fig06_coefficients.png",
    "fig07_raw.png",
    "fig08_parameters.png",
    "fig09_coefficients_motion.png",
    "fig10_coefficients_before_after.png",
    "fig11_cross_correlation.png",
)


def _short_config(folder):
    """The throwing sample cut to its first 4 throws (the replayed one first), one validated.

    The demo's claims (one solve, the report, the previews, the saved file)
    do not depend on how many throws are fitted; fewer throws make the solve
    quicker. ``--quick`` still cuts the budgets on top.
    """
    sys.path.insert(0, str(REPO))
    from synergy_addon.config import dump_config, load_config

    config = load_config(THROWING)
    config.trials.windows = config.trials.windows[:4]
    config.trials.names = config.trials.names[:4]
    config.trials.validate = [1]
    path = folder / "short.toml"
    path.write_text(dump_config(config))
    return path


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """One run of samples/run_demo.py --quick: (its folder, its stdout, demo.json, results.json)."""
    if not THROWING.exists():
        pytest.skip("samples/configs/throwing.toml is not there yet")
    tmp = tmp_path_factory.mktemp("demo")
    out = tmp / "demo"
    env = dict(os.environ, BLENDER_USER_EXTENSIONS=str(tmp / "ext"), BLENDER_USER_CONFIG=str(tmp / "cfg"))
    command = [sys.executable, str(REPO / "samples" / "run_demo.py"), "--out", str(out), "--quick"]
    command += ["--config", str(_short_config(tmp)), "--resolution", "240"]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env, cwd=tmp)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    manifest = json.loads((out / "demo.json").read_text())
    results = json.loads((out / "results" / "results.json").read_text())
    return out, proc.stdout, manifest, results


@pytest.mark.blender
@pytest.mark.slow
def test_demo_writes_blend_report_and_table(demo):
    out, stdout, manifest, results = demo
    assert (out / "throwing.blend").is_file() and (out / "scene.toml").is_file()
    # The report of the same solve: results.json with the r^2 the scene holds, and the figures.
    assert results["r2"] == manifest["r2"]
    # one solve, not two: the report's wall-clock timings are the scene's own
    assert results["timings_s"] == manifest["timings_s"]["solver"]
    assert (out / "results" / "model.xml").is_file()
    for name in FIGURES:
        assert name in results["figures"], name
        assert (out / "results" / name).stat().st_size > 5000, name
    # The printed table: every stage and DoF, with the paper's Table 2 values beside.
    table = stdout[stdout.index("r^2 of the replayed throw") :]
    row = next(line for line in table.splitlines() if line.split()[:2] == ["coefficients", "elbow_flexion_r"])
    # ours (N = 2) beside the paper's Table 2 (N = 2)
    values = [float(v) for v in row.split()[2:4]]
    assert values[0] == pytest.approx(results["r2"]["coefficients"]["elbow_flexion_r"], abs=1e-4)
    assert values[1] == 0.9489
    assert str(out / "throwing.blend") in stdout


def _release_s(results) -> float:
    """The replayed throw's ball release, from the sample's events."""
    with open(SAMPLES / "throwing" / "events.csv", newline="") as fh:
        events = list(csv.DictReader(fh))
    t0, t1 = results["trials"]["replay_window_s"]
    release = [
        float(e["time_s"]) for e in events if e["label"] == "Ball Release" and t0 <= float(e["time_s"]) <= t1
    ]
    assert len(release) == 1
    return release[0]


@pytest.mark.blender
@pytest.mark.slow
def test_demo_previews_the_release_and_the_whole_body(demo):
    out, _, manifest, results = demo
    # Ball release on its scene frame (the window's start on frame 1, 50 fps).
    release, t0 = _release_s(results), results["trials"]["replay_window_s"][0]
    shots = {p["name"]: p for p in manifest["previews"]}
    assert {"start", "cocking", "ball release", "follow-through"} <= set(shots)
    shot = shots["ball release"]
    assert shot["time_s"] == pytest.approx(release, abs=1e-6)
    assert shot["frame"] == round(1 + (release - t0) * manifest["fps"])
    for p in manifest["previews"]:
        assert os.path.getsize(p["file"]) > 2000, p["file"]
    assert (out / "preview_strip.png").is_file()
    from PIL import Image

    with Image.open(out / "preview.gif") as gif:  # every other frame of the replayed window
        assert gif.n_frames == len(range(manifest["frames"][0], manifest["frames"][1] + 1, 2))
    # Full body, feet in frame, from the front and the side
    for p in manifest["previews"]:
        for view in ("front", "side"):
            feet = np.array(p[f"feet_pixels_{view}"])
            assert (feet[:, 0] > 0).all() and (feet[:, 0] < 320).all(), (p["name"], view)
            assert (feet[:, 1] > 0).all() and (feet[:, 1] < 240).all(), (p["name"], view)


def _arm_pixels(p: dict, side: str) -> np.ndarray:
    """The front preview's pixels around the right arm ("arm") or the left one ("left_arm")."""
    from matplotlib.image import imread

    img = imread(p["file_front"])[..., :3]
    assert img.shape[:2] == (240, 320)
    return _around(img, p[f"{side}_pixels_front"])


@pytest.mark.blender
@pytest.mark.slow
def test_demo_colours_follow_the_activation(demo):
    # On the preview nearest the peak of the summed activation the right (throwing) arm is
    # coloured by its muscles (purple to yellow), much of it warm; on the one nearest its lowest
    # point less of it is warm; the left arm (no muscles) stays grey on both.
    out, _, manifest, results = demo
    with open(out / "results" / f"activations_{list(results['r2'])[-1]}.csv", newline="") as fh:
        table = np.array([[float(x) for x in row] for row in list(csv.reader(fh))[1:]])
    total = table[:, 1:].sum(axis=1)

    def nearest(t_s: float) -> dict:
        return min(manifest["previews"], key=lambda p: abs(p["time_s"] - t_s))

    high, low = nearest(table[np.argmax(total), 0]), nearest(table[np.argmin(total), 0])
    right = _arm_pixels(high, "arm")
    assert _coloured(right).mean() > 0.5, (
        f"{_coloured(right).mean():.2f} of the right-arm pixels are coloured"
    )
    assert _warm(right).mean() > 0.1, f"{_warm(right).mean():.2f} of the right-arm pixels are warm"
    quiet = _warm(_arm_pixels(low, "arm")).mean()
    assert quiet < _warm(right).mean(), (low["name"], quiet, high["name"], _warm(right).mean())
    shot = next(p for p in manifest["previews"] if p["name"] == "ball release")
    for p in (high, low, shot):
        # negative control: the same "coloured" measure on the arm with no muscles stays near zero
        left = _coloured(_arm_pixels(p, "left_arm")).mean()
        assert left < 0.05, f"{left:.2f} of the left-arm pixels are coloured at {p['name']}"


def test_colour_measures_refuse_the_grey_body():
    # negative control of the measures themselves: the grey body is neither coloured nor warm,
    # a purple muscle at rest is coloured but not warm, orange is both
    grey = np.full((4, 3), 0.6)
    purple = np.tile([0.3, 0.0, 0.5], (4, 1))
    orange = np.tile([1.0, 0.55, 0.1], (4, 1))
    assert not _coloured(grey).any() and not _warm(grey).any()
    assert _coloured(purple).all() and not _warm(purple).any()
    assert _coloured(orange).all() and _warm(orange).all()


# The saved file, opened WITHOUT the extension: colours, pose, ball and markers.
SAVED = """
import numpy as np
addon.unregister()
bpy.ops.wm.open_mainfile(filepath=@BLEND@)
scene = bpy.context.scene
body = bpy.data.objects["SynergyBody"]
arm = bpy.data.objects["SynergySkeleton"]
cols, elbow = [], []
for f in (scene.frame_start, (scene.frame_start + scene.frame_end) // 2):
    scene.frame_set(f)
    ev = body.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh()
    c = np.empty(4 * len(ev.vertices), dtype=np.float32)
    ev.color_attributes["synergy_activation"].data.foreach_get("color", c)
    cols.append(c)
    elbow.append(list(arm.pose.bones["forearm.R"].rotation_euler))
RESULT["colour_change"] = float(np.abs(cols[1] - cols[0]).max())
RESULT["elbow_change"] = float(np.abs(np.array(elbow[1]) - np.array(elbow[0])).max())
RESULT["registered"] = hasattr(bpy.types, "SYNERGY_OT_solve")
RESULT["camera"] = scene.camera.name if scene.camera else ""
ball, hand = [], []
for f in (@RELEASE@, @RELEASE@ + 4):
    scene.frame_set(f)
    ball.append(list(bpy.data.objects["SynergyBall"].matrix_world.translation))
    pb = arm.pose.bones["hand.R"]
    hand.append(list(arm.matrix_world @ pb.head.lerp(pb.tail, 0.8)))
RESULT["ball"], RESULT["hand"] = ball, hand
RESULT["markers"] = [m.name for m in scene.timeline_markers]
"""


@pytest.mark.blender
@pytest.mark.slow
def test_saved_blend_plays_without_the_extension(demo, tmp_path):
    out, _, manifest, _ = demo
    shot = next(p for p in manifest["previews"] if p["name"] == "ball release")
    script = SAVED.replace("@BLEND@", repr(str(out / "throwing.blend"))).replace(
        "@RELEASE@", str(shot["frame"])
    )
    result = run_blender(script, tmp_path)
    assert not result["registered"]
    assert result["colour_change"] > 0.01 and result["elbow_change"] > 0.01
    assert result["camera"] == "DemoCamera.side"
    ball, hand = np.array(result["ball"]), np.array(result["hand"])
    assert np.linalg.norm(ball[0] - hand[0]) < 1e-3  # in the hand at release
    # negative control: the same distance 4 frames later, the ball flying, is well over the tolerance
    assert np.linalg.norm(ball[1] - hand[1]) > 0.05
    assert "Ball Release" in result["markers"]


@pytest.mark.blender
def test_solve_report_folder_refuses_a_foreign_folder(tmp_path):
    """The operator's report folder must be empty or an earlier report: nothing else is replaced."""
    if not (SAMPLES / "configs" / "throwing.toml").exists():
        pytest.skip("samples/configs/throwing.toml is not there yet")
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    result = run_blender(
        f"""
        from synergy_control.operators import store
        scene = bpy.context.scene
        scene.synergy.config_path = {str(SAMPLES / "configs" / "throwing.toml")!r}
        try:
            RESULT["ret"] = list(bpy.ops.synergy.solve(report_dir={str(foreign)!r}))
        except RuntimeError as exc:
            RESULT["ret"] = ["error", str(exc)]
        RESULT["stored"] = bool(store.meta(scene, "results"))
        """,
        tmp_path,
    )
    assert result["ret"][0] in ("CANCELLED", "error"), result
    assert "report folder" in " ".join(result["ret"]) or result["ret"] == ["CANCELLED"]
    assert not result["stored"]
    assert (foreign / "notes.txt").read_text() == "keep me"
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]


@pytest.mark.blender
def test_r2_table_puts_the_paper_beside_each_model(tmp_path):
    from synergy_addon.pipeline import PAPER_R2

    summary = {
        "n_synergies": 2,
        "paper_r2": PAPER_R2,
        "r2": {
            "raw": {"wrist_flexion_r": -3.5},
            "parameters": {"wrist_flexion_r": 0.81234},
            "coefficients": {"wrist_flexion_r": 0.97},
        },
        "comparisons": {"5": {"r2": {"parameters": {"wrist_flexion_r": 0.5}, "coefficients": {}}}},
    }
    lines = run_blender(
        f"from synergy_control.operators import demo\nRESULT['lines'] = demo.r2_lines({summary!r})", tmp_path
    )["lines"]
    assert lines[0].split()[:6] == ["stage", "DoF", "N=2", "paper", "N=5", "paper"]
    rows = {line.split()[0]: line.split() for line in lines[1:]}
    assert rows["raw"] == ["raw", "wrist_flexion_r", "-3.5000", "-", "-", "-"]
    # Table 1: the paper's 2-synergy 0.2732 and its 5-synergy "negative"
    assert rows["parameters"] == [
        "parameters",
        "wrist_flexion_r",
        "0.8123",
        "0.2732",
        "0.5000",
        "neg.",
        "Table",
        "1",
    ]
    # no 5-synergy value for this stage: a dash beside the paper's 0.8136
    assert rows["coefficients"] == [
        "coefficients",
        "wrist_flexion_r",
        "0.9700",
        "0.6746",
        "-",
        "0.8136",
        "Table",
        "2",
    ]
