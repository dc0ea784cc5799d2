"""Scene properties of the extension (``scene.synergy``) and the runtime job
state (``window_manager.synergy_job``).

What the user edits lives in PropertyGroups so it is saved with the .blend,
shown in UILists and undoable. Bulky results (recordings, synergies, solver
results) are stored by :mod:`.store` as ID properties of the scene.
"""

from __future__ import annotations

import os

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

# Linear-RGB stops of the activation colour map (0 = rest, 1 = full
# activation). The Color Ramp of the activation node group and the Python
# reference (activation.colormap) both read this one table.
COLORMAPS = {
    "HEAT": ((0.0, (0.05, 0.05, 0.35, 1.0)), (0.5, (0.9, 0.75, 0.05, 1.0)), (1.0, (0.9, 0.02, 0.02, 1.0))),
    "GREY_RED": ((0.0, (0.6, 0.6, 0.6, 1.0)), (1.0, (0.85, 0.0, 0.0, 1.0))),
    # the demo's previews: 0 is the dull grey of the inactive body, so any activation stands out
    "DEMO": (
        (0.0, (0.16, 0.17, 0.21, 1.0)),
        (0.15, (0.20, 0.04, 0.32, 1.0)),
        (0.4, (0.75, 0.03, 0.06, 1.0)),
        (0.7, (1.0, 0.30, 0.0, 1.0)),
        (1.0, (1.0, 0.85, 0.08, 1.0)),
    ),
}
# The maps the Results panel offers (the demo's map is the demo's own).
COLORMAP_CHOICES = [
    ("HEAT", "Heat", "Dark blue, yellow, red"),
    ("GREY_RED", "Grey to red", "Grey at rest, red when active"),
]


def _defaults():
    """The solver's own defaults (``synergy_addon.config``, the single definition).

    The panels start from these, so a scene solved with untouched panels
    runs what ``python -m synergy_addon solve`` runs with a default config.
    """
    from ..synergy_addon.config import SolverConfig, SubjectConfig, SynergiesConfig
    from ..synergy_addon.synergies.emg import ProcessingSettings

    return SolverConfig(), SubjectConfig(), SynergiesConfig(), ProcessingSettings()


SOLVER, SUBJECT, SYNERGIES, PROCESSING = _defaults()

# The Recording panel's "Hip joint centre": Blender identifiers are the names of the config's
# HipJointCentre members (``HipJointCentre[identifier]``), the solve's [motion] hip_joint_centre;
# AS_CONFIG (the default) leaves the config file's rule as it is, so a scene saved before the
# setting existed, or a config edited after it was chosen, keeps the file's rule.
AS_CONFIG = "AS_CONFIG"
HIP_JOINT_CENTRE_ITEMS = [
    (
        AS_CONFIG,
        "As the config",
        "The config file's [motion] hip_joint_centre (Marker set without a config file)",
    ),
    ("MARKER_SET", "Marker set", "As the marker set says (Plug-in Gait's: Davis; otherwise the template's)"),
    ("DAVIS", "Davis", "Plug-in Gait's regression from the pelvis markers LASI, RASI, LPSI, RPSI"),
    ("TEMPLATE", "Template", "The marker set's hip centres, fitted like the other markers"),
]

# Paths the extension stores relative to the .blend ("//..."): Blender 4.5+ wants them flagged, or
# it warns at every save; 4.2 and 4.4 have no such flag.
PATH_OPTIONS = {"ANIMATABLE", "PATH_SUPPORTS_BLEND_RELATIVE"} if bpy.app.version >= (4, 5) else {"ANIMATABLE"}

# Dynamic enum items must stay referenced while Blender shows them.
_ITEMS_CACHE: dict[str, list] = {}
NO_ITEM = "NONE"


def _stored_meta(scene, key: str) -> dict:
    from . import store

    return store.meta(scene, key)


def _stage_items(self, context):
    stages = _stored_meta(self.id_data, "results").get("stages", [])
    labels = {"raw": "Raw synergies", "parameters": "After parameters", "coefficients": "After C(t)"}
    # the last (most refined) stage first: it is the default when nothing was chosen
    items = [(st, labels.get(st, st), f"Key the result of the '{st}' stage") for st in reversed(stages)]
    _ITEMS_CACHE["stages"] = items or [(NO_ITEM, "(no results)", "Run the solve first")]
    return _ITEMS_CACHE["stages"]


def _window_items(self, context):
    items = [
        (str(i), w.name or f"trial {i + 1}", f"Replay trial {i + 1} ({w.start_s:.2f} to {w.stop_s:.2f} s)")
        for i, w in enumerate(self.windows)
    ]
    _ITEMS_CACHE["windows"] = items or [(NO_ITEM, "(no trial windows)", "Add a trial window first")]
    return _ITEMS_CACHE["windows"]


def _event_items(self, context):
    labels = []
    for label, _t, _ctx in _stored_meta(self.id_data, "recording").get("events", []):
        if label not in labels:
            labels.append(label)
    items = [(lab, lab, f"The recording's '{lab}' events") for lab in labels]
    _ITEMS_CACHE[f"events{id(self)}"] = items or [(NO_ITEM, "(no events)", "The recording has no events")]
    return _ITEMS_CACHE[f"events{id(self)}"]


def _show_update(self, context) -> None:
    """Live update of the activation display and its colour map (no separate refresh)."""
    from . import activation

    activation.refresh(self.body_mesh, self.show_activation, self.colormap)


def _opacity_update(self, context) -> None:
    from .body import set_body_opacity

    set_body_opacity(self.body_mesh, self.body_opacity)


class SYNERGY_PG_name(bpy.types.PropertyGroup):
    """One entry of a picker list (model muscle names)."""


class SYNERGY_PG_channel(bpy.types.PropertyGroup):
    """One EMG channel of the recording and the model muscle it stands for."""

    # ``name`` (inherited) is the channel label in the file; renaming it here
    # names the muscle in the synergies (W rows) when no model muscle is picked.
    muscle: StringProperty(
        name="Muscle",
        description="Model muscle this channel records (pick from the list; empty: the channel's own name)",
    )
    use: BoolProperty(name="Use", default=True, description="Use this channel in the extraction")
    unit: StringProperty(name="Unit", description="Unit of the channel in the file")


class SYNERGY_PG_dof(bpy.types.PropertyGroup):
    """One bone of the motion and the model degree of freedom it drives."""

    # ``name`` (inherited) is the model DoF.
    bone: StringProperty(
        name="Bone", description="Bone of the armature carrying this DoF (pick from the list)"
    )
    use: BoolProperty(name="Use", default=True, description="Read this DoF from the bone")


class SYNERGY_PG_window(bpy.types.PropertyGroup):
    """A trial window of the recording, in seconds."""

    start_s: FloatProperty(name="Start", unit="TIME_ABSOLUTE", min=0.0, description="Start of the trial (s)")
    stop_s: FloatProperty(name="Stop", unit="TIME_ABSOLUTE", min=0.0, description="End of the trial (s)")


class SYNERGY_PG_muscle(bpy.types.PropertyGroup):
    """Hill-model parameters of one muscle, initial and optimised."""

    max_isometric_force: FloatProperty(
        name="F max (N)", min=0.0, description="Maximum isometric force the solve starts from (N)"
    )
    optimal_fiber_length: FloatProperty(
        name="L opt (m)", min=0.0, precision=4, description="Optimal fibre length the solve starts from (m)"
    )
    tendon_slack_length: FloatProperty(
        name="L slack (m)", min=0.0, precision=4, description="Tendon slack length (m)"
    )
    max_isometric_force_opt: FloatProperty(
        name="F max opt (N)", min=0.0, description="Maximum isometric force after the parameter stage (N)"
    )
    optimal_fiber_length_opt: FloatProperty(
        name="L opt opt (m)",
        min=0.0,
        precision=4,
        description="Optimal fibre length after the parameter stage (m)",
    )
    tendon_slack_length_opt: FloatProperty(
        name="L slack opt (m)", min=0.0, precision=4, description="Tendon slack length after the solve (m)"
    )
    optimised: BoolProperty(name="Optimised", default=False, description="A solve has optimised this muscle")


class SYNERGY_PG_r2(bpy.types.PropertyGroup):
    """r^2 of one DoF after one stage, beside the paper's value and the validation throws'."""

    # ``name`` (inherited) is the DoF.
    stage: StringProperty(name="Stage", description="Solver stage of this row")
    r2: FloatProperty(name="r^2", precision=3, description="r^2 of the replayed throw against the recording")
    paper_r2: FloatProperty(
        name="Paper r^2",
        precision=3,
        default=-1.0,
        description="The paper's value (-1 where the paper gives none)",
    )
    validation_median: FloatProperty(
        name="Validation r^2",
        precision=3,
        default=float("nan"),
        description="Median r^2 over the validation throws (throws not used for fitting; NaN: none)",
    )
    n_validation: IntProperty(
        name="Validation throws", default=0, min=0, description="Number of validation throws"
    )


def _armature_poll(self, obj) -> bool:
    return obj.type == "ARMATURE"


def _config_path_update(self, context) -> None:
    """Show the chosen config's subject and hip joint centre rule in the panels.

    The panels' height, mass and hip joint centre override a config file (so
    what is shown is what runs); copying the file's values here keeps a
    freshly chosen file's instead of the panel's previous ones. A file
    that does not load is left for the Run operator to report.
    """
    from ..synergy_addon.config import load_config
    from ..synergy_addon.errors import SynergyError

    if not self.config_path:
        return
    try:
        config = load_config(bpy.path.abspath(self.config_path))
    except (SynergyError, OSError):
        return
    self.height_m = config.subject.height_m
    self.mass_kg = config.subject.mass_kg


def _mesh_poll(self, obj) -> bool:
    return obj.type == "MESH"


class SYNERGY_PG_settings(bpy.types.PropertyGroup):
    """Everything a solve needs that the user edits; saved with the scene.

    The numbers and stages that start from the solver's defaults are declared
    from the :data:`SOLVER_SETTINGS` table below, in their places among these.
    """

    # Recording
    emg_path: StringProperty(
        name="EMG file", subtype="FILE_PATH", options=PATH_OPTIONS, description="The imported raw EMG file"
    )
    motion_path: StringProperty(
        name="Motion file",
        subtype="FILE_PATH",
        options=PATH_OPTIONS,
        description="The imported motion (BVH or FBX)",
    )
    hip_joint_centre: EnumProperty(
        name="Hip joint centre",
        items=HIP_JOINT_CENTRE_ITEMS,
        default=AS_CONFIG,
        description="Where the hip joint centres of a marker recording (C3D, TRC) go in its inverse "
        "kinematics: the solve's [motion] hip_joint_centre",
    )
    channels: CollectionProperty(type=SYNERGY_PG_channel, description="EMG channels of the recording")
    channel_index: IntProperty(default=0, description="Selected EMG channel")
    muscle_names: CollectionProperty(
        type=SYNERGY_PG_name, description="Model muscles the channel picker offers"
    )
    dofs: CollectionProperty(type=SYNERGY_PG_dof, description="Model DoF and the bones that carry them")
    dof_index: IntProperty(default=0, description="Selected DoF")
    windows: CollectionProperty(type=SYNERGY_PG_window, description="Trial windows (seconds)")
    window_index: IntProperty(default=0, description="Selected trial window")
    replay_window: EnumProperty(
        name="Replayed throw",
        items=_window_items,
        description="The trial whose coefficients drive the character (the others are validated)",
    )
    event_start: EnumProperty(
        name="From event", items=_event_items, description="Event that starts each trial window"
    )
    event_end: EnumProperty(
        name="To event",
        items=_event_items,
        description="Event that ends each trial window (the same as the start: from one to the next)",
    )
    # (Processing and Synergies: SOLVER_SETTINGS)

    # Character
    armature: PointerProperty(
        name="Armature", type=bpy.types.Object, poll=_armature_poll, description="The armature to drive"
    )
    body_mesh: PointerProperty(
        name="Body mesh",
        type=bpy.types.Object,
        poll=_mesh_poll,
        description="The mesh showing the activations",
    )
    rigify_rig: PointerProperty(
        name="Rigify rig",
        type=bpy.types.Object,
        poll=_armature_poll,
        description="A control rig Rigify generated from the built-in armature: Apply to Armature keys "
        "the built-in armature and bakes every stage onto this rig's FK and spine controls, one NLA "
        "track each (empty: key the armature only)",
    )
    # (height and mass: SOLVER_SETTINGS)
    muscles: CollectionProperty(type=SYNERGY_PG_muscle, description="Muscle parameters")
    muscle_index: IntProperty(default=0, description="Selected muscle")

    # Solve
    config_path: StringProperty(
        name="Config",
        subtype="FILE_PATH",
        options=PATH_OPTIONS,
        description="TOML config of the solve (empty: built from this scene)",
        update=_config_path_update,
    )
    # (stages and their budgets: SOLVER_SETTINGS)

    # Results
    r2: CollectionProperty(type=SYNERGY_PG_r2, description="r^2 per DoF and stage")
    r2_index: IntProperty(default=0, description="Selected r^2 row")
    result_stage: EnumProperty(name="Stage shown", items=_stage_items, description="Which stage Apply keys")
    bake_rate: EnumProperty(
        name="Keys",
        items=[
            ("SCENE", "Scene rate", "One key per whole frame at the scene's frame rate"),
            (
                "RECORDING",
                "Recording rate",
                "Set the scene's frame rate to the recording's, one key per sample",
            ),
        ],
        default="SCENE",
        description="Frame rate of the keys (always on whole frames)",
    )
    show_activation: BoolProperty(
        name="Show activation",
        default=True,
        description="Colour the body by each muscle's activation",
        update=_show_update,
    )
    body_opacity: FloatProperty(
        name="Body opacity",
        default=0.4,
        min=0.0,
        max=1.0,
        subtype="FACTOR",
        description="Opacity of the body over the muscles (Material Preview and renders)",
        update=_opacity_update,
    )
    colormap: EnumProperty(
        name="Colour map",
        items=COLORMAP_CHOICES,
        default="HEAT",
        description="Colours of activation 0 to 1",
        update=_show_update,
    )


# The settings a solve takes from the panels, each starting at the solver's
# default: (attribute, property, label, default, limits, description), grouped
# under the setting they follow in SYNERGY_PG_settings. The stage budgets are
# used when the config is built from the panels (a config file brings its own).
# fmt: off
SOLVER_SETTINGS = {
    "event_end": (  # Processing (paper, Appendix A), then Synergies
        ("band_low_hz", FloatProperty, "Band-pass low (Hz)", PROCESSING.band_low_hz, {"min": 0.0}, "Lower edge of the band-pass (Hz)"),
        ("band_high_hz", FloatProperty, "Band-pass high (Hz)", PROCESSING.band_high_hz, {"min": 0.0}, "Upper edge of the band-pass (Hz)"),
        ("lowpass_hz", FloatProperty, "Low-pass (Hz)", PROCESSING.lowpass_hz, {"min": 0.01}, "Cut-off of the envelope's low-pass (Hz)"),
        ("resample_hz", FloatProperty, "Resample (Hz)", PROCESSING.target_rate_hz or 100.0, {"min": 1.0}, "Rate of the envelopes, the motion's rate (Hz)"),
        ("n_synergies", IntProperty, "N", SYNERGIES.n, {"min": 0}, "Number of synergies (0: suggested by VAF)"),
        ("vaf_threshold", FloatProperty, "VAF threshold", SYNERGIES.threshold, {"min": 0.0, "max": 1.0}, "Smallest variance accounted for that N = 0 accepts (0 to 1)"),
        ("restarts", IntProperty, "Restarts", SYNERGIES.restarts, {"min": 1}, "Seeded NMF restarts; the best is kept"),
        ("seed", IntProperty, "Seed", SOLVER.seed, {"min": 0}, "Seed of every random choice (same seed, same result)"),
    ),
    "rigify_rig": (  # Character: the subject (metres shown in the scene's length unit)
        ("height_m", FloatProperty, "Height", SUBJECT.height_m, {"min": 0.5, "max": 2.5, "unit": "LENGTH"}, "Subject's height (m)"),
        ("mass_kg", FloatProperty, "Mass (kg)", SUBJECT.mass_kg, {"min": 10.0, "max": 300.0}, "Subject's mass (kg)"),
    ),
    "config_path": (  # Solve: the stages and their budgets
        ("stage_raw", BoolProperty, "Raw synergies", "raw" in SOLVER.stages, {}, "Replay the recorded synergies as they are"),
        ("stage_parameters", BoolProperty, "Parameter optimisation", "parameters" in SOLVER.stages, {}, "Fit the muscle parameters (the paper's eq. 7)"),
        ("stage_coefficients", BoolProperty, "C(t) optimisation and filter", "coefficients" in SOLVER.stages, {}, "Re-optimise the coefficients C(t)"),
        ("parameter_evaluations", IntProperty, "Parameter evaluations", SOLVER.parameter_evaluations, {"min": 1}, "Budget of simulations of the parameter stage"),
        ("coefficient_iterations", IntProperty, "C(t) iterations", SOLVER.coefficient_iterations, {"min": 1}, "Iterations of the C(t) optimisation"),
    ),
}
# fmt: on


def _declare_settings(cls, groups: dict[str, tuple]) -> None:
    """Declare the rows of ``groups`` as properties of ``cls``, each group right after its setting.

    Blender registers a PropertyGroup's properties in the order of its
    annotations, which is also the order an undo snapshot restores them in
    (:mod:`.safety`), so each keeps its place among the settings.
    """
    declared = {}
    for name, value in cls.__annotations__.items():
        declared[name] = value
        for attr, prop, label, default, limits, description in groups.get(name, ()):
            declared[attr] = prop(name=label, default=default, description=description, **limits)
    missing = set(groups) - set(cls.__annotations__)
    if missing:
        raise AttributeError(f"{cls.__name__} has no setting {sorted(missing)} to declare settings after")
    cls.__annotations__ = declared


_declare_settings(SYNERGY_PG_settings, SOLVER_SETTINGS)


class SYNERGY_PG_job(bpy.types.PropertyGroup):
    """Runtime state of the running job (not saved: lives on the window manager)."""

    running: BoolProperty(default=False, description="A solver job is running")
    progress: FloatProperty(
        default=0.0, min=0.0, max=1.0, subtype="FACTOR", description="Progress of the job"
    )
    stage: StringProperty(default="", description="What the job is doing")
    note: StringProperty(default="", description="The last log record of the running job")
    operator: StringProperty(default="", description="The job's operator")
    message: StringProperty(default="", description="The last refusal or error, shown in the panel")


CLASSES = (
    SYNERGY_PG_name,
    SYNERGY_PG_channel,
    SYNERGY_PG_dof,
    SYNERGY_PG_window,
    SYNERGY_PG_muscle,
    SYNERGY_PG_r2,
    SYNERGY_PG_settings,
    SYNERGY_PG_job,
)


PATH_PROPERTIES = ("emg_path", "motion_path", "config_path")


def relative_paths(filepath=None, *_args) -> None:
    """Before a save: the scene's file paths relative to the .blend (``//...``), so the folder can move.

    Paths on another drive (Windows) stay absolute; Blender resolves both.
    """
    target = filepath if isinstance(filepath, str) and filepath else bpy.data.filepath
    if not target:
        return
    start = os.path.dirname(os.path.abspath(target))
    from .recording import relative_recording_source

    for scene in bpy.data.scenes:
        settings = getattr(scene, "synergy", None)
        if settings is None:
            continue
        relative_recording_source(scene, start)  # the stored recording's source file too
        for name in PATH_PROPERTIES:
            value = getattr(settings, name)
            if not value or value.startswith("//"):
                continue
            try:
                rel = os.path.relpath(bpy.path.abspath(value), start)
            except ValueError:  # another drive
                continue
            setattr(settings, name, "//" + rel.replace(os.sep, "/"))


def register_properties() -> None:
    bpy.types.Scene.synergy = PointerProperty(type=SYNERGY_PG_settings)
    bpy.types.WindowManager.synergy_job = PointerProperty(type=SYNERGY_PG_job)
    if relative_paths not in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.append(relative_paths)


def unregister_properties() -> None:
    if relative_paths in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.remove(relative_paths)
    for owner, name in ((bpy.types.Scene, "synergy"), (bpy.types.WindowManager, "synergy_job")):
        if hasattr(owner, name):
            delattr(owner, name)
