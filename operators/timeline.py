"""Keys an animator can work with: whole frames, one NLA strip per stage,
timeline markers at the recording's events, the ball through release and
flight.

* **Whole frames.** A stage is baked at the scene's frame rate, one key per
  whole frame (``frame_start + k``, time ``t0 + k / fps``), or at the
  recording's own rate (the scene's rate is then set to it). The values are
  the recording and the simulation interpolated at those times.
* **NLA.** Every action the apply made (the recording and each stage) sits
  in its own NLA track, one strip from the first frame, so they can be
  blended and compared; the chosen stage is also the active action and its
  track is the only one not muted.
* **Markers** named after the recording's events (``Ball Release`` among
  them) on their frames inside the replayed window.
* **Ball.** In the hand up to release, then a ballistic flight from the
  hand's velocity at release until it lands, all keyed, so the file plays
  without the extension.
"""

from __future__ import annotations

import csv
from pathlib import Path

import bpy
import numpy as np

from . import animation

GRAVITY = np.array([0.0, 0.0, -9.81])  # m/s^2, Blender's Z up
BALL = "SynergyBall"
BALL_RADIUS_M = 0.037  # a baseball or handball-sized ball
MARKERS_KEY = "synergy_markers"
TRACK_KEY = "synergy_track"
STAGE_LABELS = {
    "recording": "Recorded",
    "raw": "Raw synergies",
    "parameters": "After parameters",
    "coefficients": "After C(t)",
}


def recording_events(emg_file) -> list[tuple[str, float]]:
    """(label, time s) of the recording's events: the C3D's, else an ``events.csv`` beside it (no bpy)."""
    from ..synergy_addon.errors import SynergyError

    if emg_file is None:
        return []
    emg = Path(emg_file)
    if emg.suffix.lower() == ".c3d":
        from ..synergy_addon.io.c3d import read_c3d

        try:
            events = [(e.label, float(e.time_s)) for e in read_c3d(emg).events]
        except (OSError, SynergyError):
            events = []
        if events:
            return events
    table = emg.parent / "events.csv"
    if table.is_file():
        try:
            with open(table, newline="", encoding="utf-8") as fh:
                return [(row["label"], float(row["time_s"])) for row in csv.DictReader(fh)]
        except (OSError, KeyError, ValueError):
            return []
    return []


def bake_times(scene, t0_s: float, t1_s: float, mode: str = "SCENE", rate_hz: float = 0.0) -> np.ndarray:
    """Times (s) of the whole frames from ``frame_start`` covering ``[t0_s, t1_s]``.

    ``mode`` "RECORDING" first sets the scene's frame rate to ``rate_hz``
    (``fps`` rounded, ``fps_base`` making up the difference).
    """
    if mode == "RECORDING" and rate_hz > 0:
        fps = max(1, int(round(rate_hz)))
        scene.render.fps, scene.render.fps_base = fps, fps / rate_hz
    fps = scene.render.fps / scene.render.fps_base
    n = int(np.floor((t1_s - t0_s) * fps + 1e-6)) + 1
    return t0_s + np.arange(n) / fps


def resample(t_new: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Rows of ``values`` (at times ``t``) linearly interpolated at ``t_new``."""
    return np.vstack([np.interp(t_new, t, row) for row in np.atleast_2d(values)])


def event_frame(scene, t_s: float, t0_s: float) -> int:
    """The whole scene frame of recording time ``t_s`` (window start on ``frame_start``)."""
    return int(round(float(animation.frames_for_times([t_s], scene, t0_s)[0])))


def set_markers(scene, events, t0_s: float, t1_s: float) -> list[tuple[str, int]]:
    """Timeline markers at the events inside ``[t0_s, t1_s]``; replaces the markers an earlier apply made."""
    ours = set(scene.get(MARKERS_KEY, []))
    for marker in [m for m in scene.timeline_markers if m.name in ours]:
        scene.timeline_markers.remove(marker)
    made = []
    for label, t in events:
        if t0_s - 1e-9 <= t <= t1_s + 1e-9:
            frame = event_frame(scene, t, t0_s)
            scene.timeline_markers.new(label, frame=frame)
            made.append((label, frame))
    scene[MARKERS_KEY] = sorted({label for label, _ in made})
    return made


def stage_tracks(id_block, actions: list[tuple[str, object]], active: str, frame_start: int) -> None:
    """One NLA track with one strip per (stage, action); only ``active``'s track plays under the action.

    Tracks an earlier apply made are replaced; the user's own tracks stay.
    """
    ad = id_block.animation_data or id_block.animation_data_create()
    for track in [t for t in ad.nla_tracks if t.name.startswith("Synergy: ")]:
        ad.nla_tracks.remove(track)
    for stage, action in actions:
        track = ad.nla_tracks.new()
        track.name = f"Synergy: {STAGE_LABELS.get(stage, stage)}"
        strip = track.strips.new(STAGE_LABELS.get(stage, stage), int(frame_start), action)
        strip.extrapolation = "HOLD_FORWARD"
        track.mute = stage != active


def remove_stale(name: str) -> None:
    """Drop an action of this name made by an earlier apply (no other user), so names stay clean."""
    old = bpy.data.actions.get(name)
    if old is not None and "synergy_stage" in old and old.users - int(old.use_fake_user) <= 0:
        bpy.data.actions.remove(old)


# ----------------------------------------------------------------------------- ball


def _ball_object(scene):
    import bmesh

    ball = bpy.data.objects.get(BALL)
    if ball is not None:
        return ball
    mesh = bpy.data.meshes.new(BALL)
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=24, v_segments=12, radius=BALL_RADIUS_M)
    bm.to_mesh(mesh)
    bm.free()
    colour = mesh.color_attributes.new("colour", "FLOAT_COLOR", "POINT")
    colour.data.foreach_set("color", np.tile([0.95, 0.95, 0.92, 1.0], len(mesh.vertices)).astype(np.float32))
    mesh.color_attributes.active_color = colour
    mesh.polygons.foreach_set("use_smooth", np.ones(len(mesh.polygons), dtype=bool))
    mat = bpy.data.materials.get(BALL) or bpy.data.materials.new(BALL)
    mat.diffuse_color = (0.95, 0.95, 0.92, 1.0)
    mesh.materials.append(mat)
    ball = bpy.data.objects.new(BALL, mesh)
    scene.collection.objects.link(ball)
    return ball


def hand_positions(scene, arm, bone: str, frames: np.ndarray) -> np.ndarray:
    """World position (m) of the middle of ``bone`` at each whole frame, (n, 3)."""
    out = np.empty((len(frames), 3))
    current = scene.frame_current
    pb = arm.pose.bones[bone]
    for k, frame in enumerate(frames):
        scene.frame_set(int(frame))
        out[k] = np.array(arm.matrix_world @ pb.head.lerp(pb.tail, 0.8))
    scene.frame_set(current)
    return out


def ball_path(hand: np.ndarray, release: int, fps: float, floor_z: float = 0.0) -> np.ndarray:
    """Ball centre per frame (n, 3): the hand's up to frame index ``release``, then ballistic (m).

    The release velocity is the hand's over the last frame before release;
    after landing (centre at ``floor_z + radius``) the ball stays where it hit.
    """
    n = hand.shape[0]
    path = hand.copy()
    if release >= n - 1 or release < 1:
        return path
    v = (hand[release] - hand[release - 1]) * fps
    dt = (np.arange(n - release) / fps)[:, None]
    flight = hand[release] + v * dt + 0.5 * GRAVITY * dt**2
    ground = floor_z + BALL_RADIUS_M
    landed = np.flatnonzero(flight[:, 2] < ground)
    if landed.size:
        k = int(landed[0])
        flight[k:] = flight[k]
        flight[k:, 2] = ground
    path[release:] = flight
    return path


def animate_ball(scene, arm, bone: str, release_frame: int):
    """Key the ball through the throw: in the hand, released at ``release_frame``, flying, landed."""
    if bone not in arm.pose.bones:
        return None
    frames = np.arange(scene.frame_start, scene.frame_end + 1)
    hand = hand_positions(scene, arm, bone, frames)
    fps = scene.render.fps / scene.render.fps_base
    path = ball_path(hand, int(release_frame - scene.frame_start), fps)
    ball = _ball_object(scene)
    if ball.animation_data is not None:
        ball.animation_data.action = None
    remove_stale(f"{BALL} flight")
    action = animation.copy_action(None, ball, f"{BALL} flight")
    action["synergy_stage"] = "ball"
    animation.key_path(action, ball, "location", frames.astype(float), path.T, group="Ball")
    ball["synergy_release_frame"] = int(release_frame)
    return ball
