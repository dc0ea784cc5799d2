"""Throw at Target and Re-simulate: a new throw of the calibrated character at a scene object.

*Throw at Target* runs in the background (the job runner, :mod:`.jobs`):
it reads the calibrated character from an earlier solve's output folder, or
calibrates it first from the scene's Recording and Solve settings (the solve
folder is then kept beside the .blend, or in the temporary folder), and
searches a throw in synergy space (``synergy_addon.throw``). The result is
keyed as a new action of the armature (and an NLA strip), the ball is
animated through release and flight, markers are put at the release and the
landing, C(t) goes onto the ``Synergies`` Empty as F-curves and the
activations onto the body colours. Deleting the target object while the
search runs cancels it, and nothing of the scene changes.

*Re-simulate* reads the Empty's C(t) curves as the animator edited them in
the Graph Editor, runs the character forward (``synergy_addon.throw.resimulate``)
and keys the motion, the ball and the colours again.
"""

from __future__ import annotations

import json
from pathlib import Path

import bpy
import numpy as np
from bpy.props import FloatProperty, PointerProperty, StringProperty

from ..synergy_addon.errors import Cancelled, InputError
from . import activation, animation, curves
from .jobs import JobOperator
from .properties import PATH_OPTIONS
from .safety import IdleOperator

BALL = "Synergy Throw Ball"
RELEASE_MARKER = "Throw release"
LANDING_MARKER = "Landing"
TRACK = "Synergy: throw"
_characters: dict[str, object] = {}  # solve folder -> ThrowCharacter, kept between operators


class SYNERGY_PG_throw(bpy.types.PropertyGroup):
    """The Throw at Target panel's settings and the last throw (scene.synergy_throw)."""

    target: PointerProperty(
        type=bpy.types.Object,
        name="Target",
        description="The object to throw the ball at (an Empty or any object)",
    )
    solve_dir: StringProperty(
        name="Solve Folder",
        description="An earlier solve's output folder (results.json, model.xml, CSVs); empty: Throw calibrates "
        "the character first from the Recording and Solve settings",
        subtype="DIR_PATH",
        options=PATH_OPTIONS,
    )
    plan: StringProperty(
        name="Plan", description="The last throw's plan (JSON), for Re-simulate", options={"HIDDEN"}
    )
    landing_error_m: FloatProperty(
        name="Landing Error", description="Distance of the last landing from the target", unit="LENGTH"
    )
    message: StringProperty(name="Message", description="What the last throw said (out of reach...)")

    @classmethod
    def register(cls):
        bpy.types.Scene.synergy_throw = PointerProperty(type=cls)

    @classmethod
    def unregister(cls):
        del bpy.types.Scene.synergy_throw


def _throw_setting(context, field: str):
    """A field of the scene's Throw at Target settings (None while they are not registered)."""
    return getattr(getattr(context.scene, "synergy_throw", None), field, None)


def solve_folder(settings) -> str:
    """The solve folder of the settings if it holds a finished solve, else ''."""
    folder = bpy.path.abspath(settings.solve_dir) if settings.solve_dir else ""
    return folder if folder and (Path(folder) / "results.json").is_file() else ""


def _cache_folder() -> Path:
    """Where a calibration made by Throw is kept: beside the .blend, else in the temporary folder."""
    if bpy.data.filepath:
        return Path(bpy.path.abspath("//synergy_throw_solve"))
    return Path(bpy.app.tempdir or "/tmp") / "synergy_throw_solve"


def load_character(folder: str):
    """The character of a solve folder, read once per session (no bpy)."""
    from ..synergy_addon.throw import ThrowCharacter

    key = str(Path(folder).resolve())
    if key not in _characters:
        _characters[key] = ThrowCharacter.from_folder(key)
    return _characters[key]


def throw_work(folder: str, config, cache: Path, target: np.ndarray):
    """The background work: calibrate if ``folder`` is '', then search the throw (no bpy)."""

    def work(progress, cancel):
        from ..synergy_addon.progress import subrange
        from ..synergy_addon.throw import throw_at

        used = folder
        if not used:
            from ..synergy_addon.pipeline import run_pipeline
            from ..synergy_addon.report import write_results

            result = run_pipeline(config, progress=subrange(progress, 0.0, 0.8), cancel=cancel)
            cancel.check()
            used = str(write_results(result, cache, overwrite=True, plots=False))
            progress = subrange(progress, 0.8, 1.0)
        character = load_character(used)
        solution = throw_at(character, target, progress=progress, cancel=cancel)
        return {"solution": solution, "folder": used}

    return work


def _times(scene, t0: float, t1: float) -> np.ndarray:
    fps = scene.render.fps / scene.render.fps_base
    return t0 + np.arange(int(np.floor((t1 - t0) * fps + 1e-9)) + 1) / fps


def _ball_object(scene, radius: float):
    obj = bpy.data.objects.get(BALL)
    if obj is None:
        import bmesh

        mesh = bpy.data.meshes.new(BALL)
        bm = bmesh.new()
        bmesh.ops.create_uvsphere(bm, u_segments=20, v_segments=10, radius=radius)
        bm.to_mesh(mesh)
        bm.free()
        obj = bpy.data.objects.new(BALL, mesh)
    if obj.name not in scene.collection.objects:
        scene.collection.objects.link(obj)
    return obj


def _replace_marker(scene, name: str, frame: int) -> None:
    for m in [m for m in scene.timeline_markers if m.name == name]:
        scene.timeline_markers.remove(m)
    scene.timeline_markers.new(name, frame=frame)


def key_throw(context, character, plan, motion, landing) -> dict:
    """Key a simulated throw into the scene: armature action + NLA strip, ball, markers, C(t), colours."""
    from ..synergy_addon.throw.output import ball_path
    from ..synergy_addon.throw.replay import full_body_q
    from . import apply
    from . import character as rig_keys

    scene = context.scene
    arm, body, skeleton, _ = apply.ensure_character(context, list(character.muscles.names))
    t0, t1 = float(motion.time_s[0]), float(motion.time_s[-1])
    times = _times(scene, t0, t1)
    names, q = full_body_q(character, plan, motion)
    q_frames = np.array([np.interp(times, motion.time_s, row) for row in q])
    old = bpy.data.actions.get(f"{arm.name} throw")
    if old is not None and old.users == 0:
        bpy.data.actions.remove(old)
    if arm.animation_data is not None:
        for track in [t for t in arm.animation_data.nla_tracks if t.name == TRACK]:
            arm.animation_data.nla_tracks.remove(track)
        arm.animation_data.action = None
    action = rig_keys.key_joint_angles(
        arm, skeleton, scene, times, q_frames, names, f"{arm.name} throw", t0_s=t0
    )
    track = arm.animation_data.nla_tracks.new()
    track.name = TRACK
    track.strips.new(action.name, scene.frame_start, action)
    track.mute = True  # the action plays; the strip keeps it for the NLA editor
    animation.assign_action(arm, action)

    t_ball, path, _ = ball_path(motion)
    fps = scene.render.fps / scene.render.fps_base
    ball_times = t0 + np.arange(int(np.ceil((t_ball[-1] - t0) * fps)) + 1) / fps
    ball_xyz = np.array([np.interp(ball_times, t_ball, path[:, k]) for k in range(3)])
    ball = _ball_object(scene, character.ball.radius_m)
    if ball.animation_data is not None and ball.animation_data.action is not None:
        old_ball = ball.animation_data.action
        ball.animation_data.action = None
        if old_ball.users == 0:
            bpy.data.actions.remove(old_ball)
    ball_action = animation.copy_action(None, ball, f"{BALL} flight")
    animation.key_path(
        ball_action,
        ball,
        "location",
        animation.frames_for_times(ball_times, scene, t0),
        ball_xyz,
        group="Ball",
    )
    release_frame = int(round(float(animation.frames_for_times([motion.release_time_s], scene, t0)[0])))
    t_land = motion.release_time_s + float(motion.flight_time_s[motion.landing_row])
    landing_frame = int(round(float(animation.frames_for_times([t_land], scene, t0)[0])))
    _replace_marker(scene, RELEASE_MARKER, release_frame)
    _replace_marker(scene, LANDING_MARKER, landing_frame)
    scene.frame_end = max(scene.frame_start + times.size - 1, landing_frame)

    acts = np.array([np.interp(times, motion.time_s, row) for row in motion.activations])
    t_c = t0 + np.arange(motion.coefficients.shape[1]) / character.rate_hz
    curves.key_synergies(
        scene,
        character.W,
        motion.coefficients,
        list(character.muscles.names),
        t_c,
        t0,
        acts,
        times,
        action_name="Synergies throw",
    )
    if body is not None and activation.MODIFIER in body.modifiers:
        if body.animation_data is not None:
            body.animation_data.action = None
        activation.key_activations(
            body, scene, times, dict(zip(character.muscles.names, acts)), f"{body.name} throw", t0_s=t0
        )
    return {"action": action.name, "release_frame": release_frame, "landing_frame": landing_frame, "t0": t0}


class SYNERGY_OT_throw_at_target(JobOperator, bpy.types.Operator):
    """Throw the ball at the target object: a new C(t) found in synergy space from the recorded throws
    (calibrates the character first when the scene has no solve folder); Esc cancels"""

    bl_idname = "synergy.throw_at_target"
    bl_label = "Throw at Target"
    requires = (
        (lambda context: _throw_setting(context, "target") is not None, "choose a target object first"),
    )
    job_name = "Throw"
    _target_name = ""

    def prepare(self, context):
        from .solve import config_from_scene

        t = context.scene.synergy_throw
        folder = solve_folder(t)
        config = None
        if not folder:
            if t.solve_dir:
                raise InputError(
                    "the solve folder holds no results.json; choose a solve's output folder or clear it",
                    path=bpy.path.abspath(t.solve_dir),
                )
            config = config_from_scene(context.scene)
            self.report({"INFO"}, "no solve yet: the character is calibrated first (a minute or two)")
        self._target_name = t.target.name
        target = np.array(t.target.matrix_world.translation, dtype=float)
        return throw_work(folder, config, _cache_folder(), target)

    def modal(self, context, event):
        job = self._job
        if job is not None and not job.done and self._target_name not in bpy.data.objects:
            job.cancel()  # the target went away: stop the search; apply never runs
        return super().modal(context, event)

    def apply(self, context, result):
        from ..synergy_addon.throw import plan_of

        t = context.scene.synergy_throw
        if self._target_name not in bpy.data.objects:
            raise Cancelled("the target object was deleted during the throw's search; nothing was changed")
        solution = result["solution"]
        character = load_character(result["folder"])
        plan = plan_of(solution)
        keyed = key_throw(context, character, plan, solution.motion, solution.landing_point)
        t.solve_dir = result["folder"]
        t.plan = json.dumps({"plan": plan.to_dict(), "folder": result["folder"], **keyed})
        t.landing_error_m = solution.landing_error_m
        t.message = solution.message
        self.report(
            {"INFO"},
            f"lands {100 * solution.landing_error_m:.1f} cm from '{self._target_name}' (frame {keyed['landing_frame']})",
        )
        if solution.message:
            self.report({"WARNING"}, solution.message)


def edited_coefficients(scene, n_synergies: int, rate_hz: float, n: int, t0: float) -> np.ndarray:
    """C(t) ``(n_synergies, n)`` as the ``Synergies`` Empty's F-curves give it at the coefficient times."""
    obj = bpy.data.objects.get(curves.NAME)
    ad = obj.animation_data if obj is not None else None
    if ad is None or ad.action is None:
        raise InputError("the Synergies Empty has no C(t) curves; throw first (Throw at Target)")
    found = {fc.data_path: fc for fc in animation.fcurves(ad.action, obj)}
    frames = animation.frames_for_times(t0 + np.arange(n) / rate_hz, scene, t0)
    rows = []
    for i in range(n_synergies):
        fc = found.get(f'["c{i + 1}"]')
        if fc is None:
            raise InputError(f"the Synergies Empty has no curve for c{i + 1}; throw again", field=f"c{i + 1}")
        rows.append(animation.sample(fc, frames))
    return np.array(rows)


def resimulate_scene(context) -> tuple[np.ndarray, float]:
    """Re-run the last throw from the edited C(t) curves and key it again; returns landing and error."""
    from ..synergy_addon.throw import ThrowPlan, resimulate

    t = context.scene.synergy_throw
    stored = json.loads(t.plan)
    plan = ThrowPlan.from_dict(stored["plan"])
    character = load_character(stored["folder"])
    n = character.scene(plan.nearest_index, plan.yaw_rad).n_ctrl
    C = edited_coefficients(context.scene, character.W.shape[1], character.rate_hz, n, stored["t0"])
    motion, landing = resimulate(character, plan, C)
    keyed = key_throw(context, character, plan, motion, landing)
    t.plan = json.dumps({**stored, **keyed})
    t.landing_error_m = float(np.linalg.norm(landing - np.asarray(plan.target)))
    return landing, t.landing_error_m


class SYNERGY_OT_throw_resimulate(IdleOperator, bpy.types.Operator):
    """Run the character forward again from the C(t) curves of the Synergies Empty (edit them in the Graph Editor)"""

    bl_idname = "synergy.throw_resimulate"
    bl_label = "Re-simulate"
    requires = (
        (lambda context: bool(_throw_setting(context, "plan")), "no throw yet; press Throw at Target first"),
    )

    def run(self, context):
        landing, error = resimulate_scene(context)
        self.report(
            {"INFO"},
            f"re-simulated: lands at ({landing[0]:.2f}, {landing[1]:.2f}, {landing[2]:.2f}) m, {100 * error:.1f} cm from the target",
        )
        return {"FINISHED"}


CLASSES = (SYNERGY_PG_throw, SYNERGY_OT_throw_at_target, SYNERGY_OT_throw_resimulate)
