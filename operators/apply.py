"""Character and Results operators: build the built-in character, key a
stored result onto it (or onto an imported armature, or through it onto a
Rigify control rig), show the activations.

*Apply to Armature* keys every stored stage, each in its own action and NLA
track (see :mod:`.timeline`), on whole frames; the chosen stage is the
active action. Everything that can fail (the bone mapping, the joint
decomposition) is computed before the scene is written, and the operator
runs in a :func:`~.safety.transaction`, so a failure leaves the scene as it
was.
"""

from __future__ import annotations

import bpy
import numpy as np

from ..synergy_addon.errors import InputError
from . import activation, character, curves, store, timeline
from .body import (
    build_muscles,
    key_properties,
    muscle_objects,
    set_body_opacity,
    solid_view_attribute_colours,
)
from .safety import IdleOperator, guarded, require
from .solve import RESULTS, RESULTS_STORED

HAND = "hand_r"  # the throwing hand's segment


def ensure_character(context, muscle_names: list[str] | None = None):
    """The built-in armature and body mesh at the subject's size (made if missing)."""
    from ..synergy_addon.character.muscles import muscles_for, paper_arm_muscles
    from ..synergy_addon.character.skeleton import build_skeleton

    s = context.scene.synergy
    skeleton = build_skeleton(s.height_m, s.mass_kg)
    arm = s.armature
    if arm is None:
        arm = character.build_armature(skeleton)
        s.armature = arm
    body = s.body_mesh
    if body is None and "synergy_skeleton" in arm:
        body = character.build_body_mesh(arm, skeleton)
        s.body_mesh = body
    muscles = muscles_for(muscle_names) if muscle_names else paper_arm_muscles()
    if body is not None and "synergy_skeleton" in arm:
        weights = character.muscle_regions(body, arm, skeleton, muscles.muscles)
        activation.setup(body, weights, s.colormap)
        build_muscles(arm, skeleton, muscles.muscles, s.colormap)
        set_body_opacity(body, s.body_opacity)
    activation.legend_image(s.colormap)
    return arm, body, skeleton, muscles


def _result_muscles(scene) -> list[str] | None:
    """The muscles of the stored result, else those the Recording panel maps (None: the paper's six)."""
    from ..synergy_addon.character.muscles import HOLZBAUR_2005

    meta = store.meta(scene, RESULTS)
    if meta:
        return meta["summary"]["synergies"]["muscles"]
    mapped = [c.muscle for c in scene.synergy.channels if c.use and c.muscle in HOLZBAUR_2005]
    return mapped or None


class SYNERGY_OT_build_character(IdleOperator, bpy.types.Operator):
    """Create the built-in full-body armature and body mesh at the subject's height and mass"""

    bl_idname = "synergy.build_character"
    bl_label = "Build Full-Body Character"

    def run(self, context):
        s = context.scene.synergy
        s.armature, s.body_mesh = None, None
        arm, body, skeleton, muscles = ensure_character(context, _result_muscles(context.scene))
        if not len(s.muscles):
            for m in muscles.muscles:
                item = s.muscles.add()
                item.name = m.name
                item.max_isometric_force = m.max_isometric_force
                item.optimal_fiber_length = m.optimal_fiber_length
                item.tendon_slack_length = m.tendon_slack_length
        self.report({"INFO"}, f"'{arm.name}': {len(skeleton.segments)} bones, {skeleton.n_dofs} DoF")
        return {"FINISHED"}


# ----------------------------------------------------------------------------- keying


def recorded_q(skeleton, meta: dict, data: dict, times: np.ndarray) -> np.ndarray:
    """The recording's joint coordinates of the whole model at ``times`` (n_dofs x n, SI)."""
    names = skeleton.dof_names
    q = np.zeros((len(names), times.size))
    q[names.index("pelvis_ty")] = skeleton.standing_pelvis_height
    for row, name in enumerate(meta["motion_names"]):
        if name in names:
            q[names.index(name)] = np.interp(times, data["motion.time_s"], data["motion.values"][row])
    from ..synergy_addon.character.contact import ground_contact

    # feet on the floor: the pelvis moves so no foot goes under it, the legs keep planted feet in
    # place; its speeds and fade times are in seconds, so it needs the rate of these frames
    rate_hz = 1.0 / float(np.median(np.diff(times))) if times.size > 1 else 100.0
    return ground_contact(skeleton, q, rate_hz=rate_hz)


def _stage_q(skeleton, meta, data, stage, times, q_rec) -> np.ndarray:
    q = q_rec.copy()
    sim = timeline.resample(times, data[f"{stage}.time_s"], data[f"{stage}.q"])
    for row, name in enumerate(meta["summary"]["dofs"]):
        q[skeleton.dof_names.index(name)] = sim[row]
    return q


def _clear_previous(id_block, names: list[str]) -> None:
    """Unhook and drop what an earlier apply made on ``id_block`` (our tracks and actions)."""
    ad = id_block.animation_data
    if ad is not None:
        for track in [t for t in ad.nla_tracks if t.name.startswith("Synergy: ")]:
            ad.nla_tracks.remove(track)
        if ad.action is not None and "synergy_stage" in ad.action:
            ad.action = None
    for name in names:
        timeline.remove_stale(name)


def key_builtin(scene, arm, skeleton, meta, data, order, times, t0) -> list[tuple[str, object]]:
    """Recording and stages on the built-in armature, each a new action (``order``: stages, chosen last)."""
    from . import animation

    names = skeleton.dof_names
    q_rec = recorded_q(skeleton, meta, data, times)
    _clear_previous(arm, [f"{arm.name} recording"] + [f"{arm.name} {st}" for st in order])
    if arm.animation_data is not None:
        arm.animation_data.action = None
    recorded = character.key_joint_angles(
        arm, skeleton, scene, times, q_rec, names, f"{arm.name} recording", t0_s=t0
    )
    recorded["synergy_stage"] = "recording"
    arm["synergy_recording_action"] = recorded.name
    actions = [("recording", recorded)]
    dofs = meta["summary"]["dofs"]
    for stage in order:
        animation.assign_action(arm, recorded)
        q = _stage_q(skeleton, meta, data, stage, times, q_rec)
        action = character.key_joint_angles(
            arm, skeleton, scene, times, q, names, f"{arm.name} {stage}", t0_s=t0, replace_dofs=dofs
        )
        action["synergy_stage"] = stage
        actions.append((stage, action))
    return actions


def key_imported_stages(scene, arm, skeleton, meta, data, order, times, t0) -> list[tuple[str, object]]:
    """Recording and stages on an imported armature (the imported action stays as it is)."""
    from . import retarget

    dof_bones = {d.name: d.bone for d in scene.synergy.dofs if d.use and d.bone}
    common = dict(
        motion_start_s=float(data["motion.time_s"][0]), rate_hz=float(meta["motion_rate_hz"]), t0_s=t0
    )
    # the decomposition first: an unmapped joint is refused before anything is written
    retarget.replace_dofs_check(arm, dof_bones, skeleton, meta["summary"]["dofs"])
    _clear_previous(arm, [f"{arm.name} recorded"] + [f"{arm.name} {st}" for st in order])
    actions = [
        (
            "recording",
            retarget.key_imported(
                arm, scene, skeleton, times, {}, dof_bones, f"{arm.name} recorded", **common
            ),
        )
    ]
    actions[0][1]["synergy_stage"] = "recording"
    for stage in order:
        sim = timeline.resample(times, data[f"{stage}.time_s"], data[f"{stage}.q"])
        q = dict(zip(meta["summary"]["dofs"], sim))
        actions.append(
            (
                stage,
                retarget.key_imported(
                    arm, scene, skeleton, times, q, dof_bones, f"{arm.name} {stage}", **common
                ),
            )
        )
    return actions


def key_body(scene, body, meta, data, order, times, t0) -> list[tuple[str, object]]:
    """Each stage's activations on the body mesh, one action per stage."""
    if body is None or activation.MODIFIER not in body.modifiers:
        return []
    muscles = meta["summary"]["synergies"]["muscles"]
    _clear_previous(body, [f"{body.name} {st}" for st in order])
    out = []
    for stage in order:
        if body.animation_data is not None:
            body.animation_data.action = None
        acts = timeline.resample(times, data[f"{stage}.time_s"], data[f"{stage}.activations"])
        action = activation.key_activations(
            body, scene, times, dict(zip(muscles, acts)), f"{body.name} {stage}", t0_s=t0
        )
        key_properties(body, scene, times, dict(zip(muscles, acts)), t0)
        action["synergy_stage"] = stage
        out.append((stage, action))
    # the muscle spindles play the chosen (last) stage
    for muscle, obj in muscle_objects().items():
        if muscle in muscles:
            _clear_previous(obj, [f"{obj.name} {order[-1]}"])
            if obj.animation_data is not None:
                obj.animation_data.action = None
            act = {muscle: acts[muscles.index(muscle)]}
            activation.key_activations(obj, scene, times, act, f"{obj.name} {order[-1]}", t0_s=t0)[
                "synergy_stage"
            ] = order[-1]
    activation.refresh(body, scene.synergy.show_activation, scene.synergy.colormap)
    return out


def key_curves(scene, meta, data, stage, times, t0) -> None:
    """C(t) and the activations of the stage as Graph Editor curves on the ``Synergies`` Empty."""
    key = f"{stage}.coefficients"
    rate = float(meta.get("coefficient_rate_hz") or 0.0)
    if key not in data or rate <= 0:
        return
    C = np.atleast_2d(data[key])
    t_c = float(data[f"{stage}.time_s"][0]) + np.arange(C.shape[1]) / rate
    acts = timeline.resample(times, data[f"{stage}.time_s"], data[f"{stage}.activations"])
    summary = meta["summary"]["synergies"]
    W = np.asarray(summary.get("W", np.zeros((len(summary["muscles"]), C.shape[0]))), dtype=float)
    curves.key_synergies(
        scene, W, C, summary["muscles"], t_c, t0, acts, times, action_name=f"Synergies {stage}"
    )


def rigify_target(scene, arm):
    """The Rigify rig to bake onto (None: key ``arm`` only); InputError before anything is written."""
    from . import retarget

    s = scene.synergy
    rig = s.rigify_rig
    if rig is None and retarget.is_rigify(arm):
        raise InputError(
            f"'{arm.name}' is a Rigify rig: pick it as 'Rigify rig' and the built-in armature "
            "(Build Full-Body Character) as 'Armature' in the Character panel"
        )
    if rig is None:
        return None
    if not retarget.is_rigify(rig):
        raise InputError(
            f"'{rig.name}' is not a Rigify rig of the built-in armature (no ORG- bones with FK controls); "
            "generate one with Rigify's Generate Rig from the armature of Build Full-Body Character"
        )
    if arm is not None and "synergy_skeleton" not in arm:
        raise InputError(
            f"the Rigify rig '{rig.name}' is keyed through the built-in armature, but 'Armature' is "
            f"'{arm.name}'; pick the armature of Build Full-Body Character (or clear it to build one)"
        )
    return rig


def key_rigify_rig(scene, rig, arm, actions, stage: str, times, t0) -> list[tuple[str, object]]:
    """Every stage the built-in armature ``arm`` plays, baked onto the Rigify rig, one NLA track each."""
    from . import animation, retarget

    _clear_previous(rig, [f"{rig.name} {st}" for st, _ in actions])
    # whole frames (bake_times makes them): no sub-frame evaluation from rounding noise
    frames = np.round(animation.frames_for_times(times, scene, t0))
    baked = retarget.key_rigify_stages(scene, rig, arm, actions, frames)
    timeline.stage_tracks(rig, baked, stage, scene.frame_start)
    animation.assign_action(rig, baked[-1][1])
    return baked


def hand_bone(scene, arm, skeleton) -> str:
    """The bone of the throwing hand on ``arm`` ("" when none is mapped)."""
    if "synergy_skeleton" in arm:
        from ..synergy_addon.character.rig import bone_of

        return bone_of(HAND) if bone_of(HAND) in arm.data.bones else ""
    from . import retarget

    dof_bones = {d.name: d.bone for d in scene.synergy.dofs if d.use and d.bone}
    return retarget.segment_mapping(arm, dof_bones, skeleton).get(HAND, "")


def apply_result(context, stage: str) -> tuple[object, str]:
    """Key every stored stage (``stage`` active), markers and ball; returns the target and its action name.

    With a Rigify rig picked (``scene.synergy.rigify_rig``), the built-in
    armature is keyed as usual and each stage it plays is baked onto the
    rig's controls (:func:`.retarget.key_rigify_stages`), one NLA track per
    stage on both.
    """
    scene = context.scene
    s = scene.synergy
    meta = store.meta(scene, RESULTS)
    data = store.arrays(scene, RESULTS)
    order = [st for st in meta["stages"] if st != stage] + [stage]
    rig = rigify_target(scene, s.armature)  # refused here, before anything is written
    arm, body, skeleton, _ = ensure_character(context, meta["summary"]["synergies"]["muscles"])
    t_sim = data[f"{stage}.time_s"]
    t0, t1 = float(t_sim[0]), float(t_sim[-1])
    times = timeline.bake_times(scene, t0, t1, s.bake_rate, float(meta["motion_rate_hz"]))
    if "synergy_skeleton" in arm:
        actions = key_builtin(scene, arm, skeleton, meta, data, order, times, t0)
    else:
        actions = key_imported_stages(scene, arm, skeleton, meta, data, order, times, t0)
    from . import animation

    target, target_action = arm, actions[-1][1]
    if rig is not None:
        # baked before the built-in armature gets its NLA tracks: only each stage's action plays
        target, target_action = rig, key_rigify_rig(scene, rig, arm, actions, stage, times, t0)[-1][1]
    timeline.stage_tracks(arm, actions, stage, scene.frame_start)
    animation.assign_action(arm, actions[-1][1])
    body_actions = key_body(scene, body, meta, data, order, times, t0)
    if body_actions:
        timeline.stage_tracks(body, body_actions, stage, scene.frame_start)
        animation.assign_action(body, body_actions[-1][1])
    key_curves(scene, meta, data, stage, times, t0)
    solid_view_attribute_colours()
    scene.frame_end = scene.frame_start + times.size - 1
    events = [(label, float(t)) for label, t in meta.get("events", [])]
    timeline.set_markers(scene, events, t0, t1)
    release = [t for label, t in events if _is_release(label) and t0 <= t <= t1]
    bone = hand_bone(scene, arm, skeleton)
    if release and bone:
        timeline.animate_ball(scene, arm, bone, timeline.event_frame(scene, release[0], t0))
    return target, target_action.name


def _is_release(label: str) -> bool:
    return label.lower().replace("_", " ").strip() == "ball release"


class SYNERGY_OT_apply_result(IdleOperator, bpy.types.Operator):
    """Key every stage onto the character (one action and NLA track each), markers at the events, the ball"""

    bl_idname = "synergy.apply_result"
    bl_label = "Apply to Armature"
    requires = (RESULTS_STORED,)

    def run(self, context):
        meta = store.meta(context.scene, RESULTS)
        chosen = context.scene.synergy.result_stage
        stage = chosen if chosen in meta["stages"] else meta["stages"][-1]
        if not meta["stages"]:
            raise InputError("the stored result has no stage; run the solve again")
        arm, action = apply_result(context, stage)
        self.report({"INFO"}, f"stage '{stage}' keyed on '{arm.name}' (action '{action}')")
        return {"FINISHED"}


class SYNERGY_OT_show_activation(bpy.types.Operator):
    """Switch the activation colours of the body mesh on or off"""

    bl_idname = "synergy.show_activation"
    bl_label = "Show Activation"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        body = context.scene.synergy.body_mesh
        return require(
            cls,
            body is not None and activation.MODIFIER in body.modifiers,
            "no body mesh with activation colours; apply a result first",
        )

    @guarded
    def execute(self, context):
        s = context.scene.synergy
        activation.refresh(s.body_mesh, s.show_activation, s.colormap)
        return {"FINISHED"}


CLASSES = (SYNERGY_OT_build_character, SYNERGY_OT_apply_result, SYNERGY_OT_show_activation)
