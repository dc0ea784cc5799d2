"""The fields of a solve's configuration, their defaults and their choices.

:class:`SolveConfig` and its sections are what :mod:`synergy_addon.config`
reads from TOML (``config_check`` checks, ``config_write`` writes back);
``docs/config.md`` is the reference of every field.

Options are :class:`~synergy_addon.choices.Choice` enums (:class:`MotionFormat`,
:class:`AngleUnits`, :class:`HipJointCentre`, :class:`EMGFormat`, :class:`Stage`, :class:`ParameterMode`,
:class:`CoefficientMethod`): a field annotated with one (or a list of one) is parsed
by ``config_check.parse_options``, and its members equal their TOML spellings, so
``config.solve.stages == ["raw", "parameters"]`` and the written TOML keep the plain strings.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args, get_type_hints

from .choices import Choice


class MotionFormat(Choice):
    """How the motion file is read (``auto``: from its extension)."""

    AUTO = "auto"
    MOT = "mot"
    CSV = "csv"
    BVH = "bvh"
    C3D = "c3d"
    TRC = "trc"


class AngleUnits(Choice):
    """The unit of the motion file's angles (``auto``: a ``.mot``'s ``inDegrees``, a CSV's guessed)."""

    AUTO = "auto"
    DEG = "deg"
    RAD = "rad"


class HipJointCentre(Choice):
    """Where a marker recording's hip joint centres are placed (``mocap/pelvis.py``).

    ``marker_set``: as the marker set's ``[model] hip_joint_centre`` says (the template's
    when it says nothing); ``davis``: Plug-in Gait's regression from the pelvis markers;
    ``template``: the template's hip centres, fitted like the other markers.
    """

    MARKER_SET = "marker_set"
    DAVIS = "davis"
    TEMPLATE = "template"


class EMGFormat(Choice):
    """How the EMG file is read (``auto``: by its extension and content)."""

    AUTO = "auto"
    C3D = "c3d"
    CSV = "csv"
    NEXUS_CSV = "nexus_csv"
    STO = "sto"
    MOT = "mot"
    MAT = "mat"


class Stage(Choice):
    """The paper's three stages, in the order they run."""

    RAW = "raw"  # the recorded synergies with the literature parameters (Fig. 7)
    PARAMETERS = "parameters"  # muscle-parameter optimisation (eq. 7, Fig. 8)
    COEFFICIENTS = "coefficients"  # C(t) optimisation and filter (eq. 8, Appendix C)


class ParameterMode(Choice):
    """How stage 2 fits the muscle parameters."""

    JOINT = "joint"  # all muscle DoF at once
    PER_DOF = "per_dof"  # the paper's: one DoF at a time with only its muscles


class CoefficientMethod(Choice):
    """How stage 3 re-optimises C(t)."""

    HORIZON = "horizon"  # the whole trajectory, the filter inside the objective
    GREEDY = "greedy"  # the paper's per-step fit (eq. 8), then the filter


# The spellings, for argparse choices and the config reference (members, equal to their strings).
MOTION_FORMATS = tuple(MotionFormat)
EMG_FORMATS = tuple(EMGFormat)
ANGLE_UNITS = tuple(AngleUnits)
HIP_JOINT_CENTRES = tuple(HipJointCentre)
STAGES = tuple(Stage)
PARAMETER_MODES = tuple(ParameterMode)
COEFFICIENT_METHODS = tuple(CoefficientMethod)
# The stages scored on the validation throws ([trials] validate_stages): raw fits nothing.
VALIDATED_STAGES = (Stage.PARAMETERS, Stage.COEFFICIENTS)


@dataclass
class SubjectConfig:
    """The recorded person; the character is scaled to them (metres, kilograms)."""

    height_m: float = 1.86
    mass_kg: float = 72.0


@dataclass
class MotionConfig:
    """The recorded motion and how its columns (or bones) map onto model DoF.

    ``dofs`` maps a model DoF name to the file's column name (``.mot``/CSV);
    DoF left out of the table are read by their own name when the file has
    them, and held at the standing pose otherwise. ``bones`` maps model
    segments to BVH bones (guessed from the names when left out); ``markers``
    names the marker set (template or file) of a C3D/TRC marker recording and ``hip_joint_centre``
    the rule placing its hip joint centres (ignored, warned, for other motion). ``scale`` multiplies
    a column (use -1 where the file's sign convention is opposite); ``offset_deg``
    is added after the unit conversion (degrees, converted to radians).
    """

    file: Path | None = None
    format: MotionFormat = MotionFormat.AUTO
    units: AngleUnits = AngleUnits.AUTO
    rate_hz: float = 0.0
    markers: str = ""
    hip_joint_centre: HipJointCentre = HipJointCentre.MARKER_SET
    dofs: dict[str, str] = field(default_factory=dict)
    bones: dict[str, str] = field(default_factory=dict)
    scale: dict[str, float] = field(default_factory=dict)
    offset_deg: dict[str, float] = field(default_factory=dict)
    # read on with muscle-driven DoF or template markers missing (warned, left at 0) instead of stopping
    allow_missing: bool = False


@dataclass
class EMGConfig:
    """The EMG recording and which channel feeds which model muscle."""

    file: Path | None = None
    format: EMGFormat = EMGFormat.AUTO
    rate_hz: float = 0.0
    muscles: dict[str, str] = field(default_factory=dict)


@dataclass
class SynergiesConfig:
    """Synergy extraction: ``n = 0`` picks the smallest N whose VAF reaches ``threshold``."""

    n: int = 2
    threshold: float = 0.9
    restarts: int = 10
    max_iterations: int = 500
    compare_n: list[int] = field(default_factory=list)


@dataclass
class TrialsConfig:
    """Trials as time windows of the EMG recording (seconds from its first sample).

    All windows are concatenated for the extraction; ``replay`` (0-based
    index into ``windows``) is the one whose coefficients drive the character.
    No windows means the whole recording is one trial.
    """

    windows: list[tuple[float, float]] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    replay: int = 0
    motion_offset_s: float = 0.0
    # Stage 2 fits one parameter set to the ``calibrate`` windows (empty: the
    # replayed one, as in the paper); the ``validate`` windows (empty: every
    # window not calibrated) are simulated with those parameters and scored.
    calibrate: list[int] = field(default_factory=list)
    validate: list[int] = field(default_factory=list)
    # which stages are scored on the validation windows ([] for none)
    validate_stages: list[Stage] = field(default_factory=lambda: list(VALIDATED_STAGES))


@dataclass
class SolverConfig:
    """Which stages run, and the optimisers' settings (seconds, radians).

    The one definition of the solver's defaults: the stage functions'
    keyword defaults, the command line and the Blender panel take theirs from
    here (tests/test_config.py checks it).
    """

    stages: list[Stage] = field(default_factory=lambda: list(Stage))
    seed: int = 0
    timestep_s: float = 0.001
    parameter_mode: ParameterMode = ParameterMode.JOINT
    parameter_evaluations: int = 1500
    parameter_iterations: int = 40
    parameter_starts: int = 1
    # further runs while the worst DoF's r^2 on the calibration throws is below 0.95
    parameter_restarts: int = 2
    parameter_design: int = 32
    parameter_ftol: float = 1e-3
    passive_joints: bool = True
    # first-order activation dynamics (eq. 6) between W C(t) and the muscles, their
    # activation and deactivation time constants calibrated in stage 2
    activation_dynamics: bool = True
    max_torque_ratio: float = 4.0
    search_timestep_s: float = 0.002
    coefficient_method: CoefficientMethod = CoefficientMethod.HORIZON
    knot_spacing_s: float = 0.1
    regularisation: float = 1e-4
    coefficient_iterations: int = 30
    coefficient_ftol: float = 1e-3
    lookahead_s: float = 0.03
    tau_act_s: float = 0.05
    tau_ne_s: float = 0.001


# Keys of older configs and what replaced them (a clear message instead of "unknown key").
RENAMED_KEYS = {
    "solve.polish_iterations": "the Levenberg-Marquardt stage 2 has no separate polish; use parameter_iterations",
}


@dataclass
class OutputConfig:
    """Where and what to write; ``dir`` defaults to ``results`` beside the config."""

    dir: Path | None = None
    plots: bool = True
    overwrite: bool = False


@dataclass
class SolveConfig:
    """Everything a solve needs; see ``docs/config.md``."""

    subject: SubjectConfig = field(default_factory=SubjectConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    emg: EMGConfig = field(default_factory=EMGConfig)
    processing: dict[str, Any] = field(default_factory=dict)
    # [muscles.<name>]: initial parameters replacing the literature's (N, m)
    muscles: dict[str, dict[str, float]] = field(default_factory=dict)
    synergies: SynergiesConfig = field(default_factory=SynergiesConfig)
    trials: TrialsConfig = field(default_factory=TrialsConfig)
    solve: SolverConfig = field(default_factory=SolverConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    # [throw]: the ball and the search of the throw command (synergy_addon.throw.settings), checked
    # when the config is read and written back with the solve's config.toml
    throw: dict[str, Any] = field(default_factory=dict)
    source: Path | None = field(default=None, compare=False)


SECTIONS = {
    "subject": SubjectConfig,
    "motion": MotionConfig,
    "emg": EMGConfig,
    "synergies": SynergiesConfig,
    "trials": TrialsConfig,
    "solve": SolverConfig,
    "output": OutputConfig,
}
PATH_FIELDS = {("motion", "file"), ("emg", "file"), ("output", "dir")}
# Tables read by their own modules, passed over here ([throw]: synergy_addon.throw.settings).
EXTRA_TABLES = ("throw",)
# The initial muscle parameters a [muscles.<name>] table may set (N, m).
MUSCLE_FIELDS = ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length")


@functools.cache
def option_fields(section: type) -> dict[str, type[Choice]]:
    """The fields of ``section`` (a dataclass above) that are options: name -> its :class:`Choice`.

    Read from the annotations, so a list of options (``stages: list[Stage]``) counts too.
    """
    out = {}
    for name, hint in get_type_hints(section).items():
        kind = (get_args(hint) or (hint,))[0]
        if isinstance(kind, type) and issubclass(kind, Choice):
            out[name] = kind
    return out


def default_config() -> SolveConfig:
    """The default configuration (paper subject, 2 synergies, all stages)."""
    return SolveConfig()
