"""Character, Solve and Results operators: build the built-in character, run
the pipeline (the command line's ``solve``) in the job runner, apply the
result to the armature, export."""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import json
import warnings
from pathlib import Path

import bpy
import numpy as np
from bpy.props import StringProperty
from bpy_extras.io_utils import ExportHelper

from ..synergy_addon.errors import InputError, SynergyError, SynergyWarning
from . import store
from .jobs import JobOperator
from .recording import windows_array
from .safety import IdleOperator, guarded, refuse, require
from .timeline import recording_events

RESULTS = "results"
NO_RESULTS = "no results in this scene; run the solve first (Solve panel)"


# an ``IdleOperator.requires`` entry: the scene holds a solve's results
RESULTS_STORED = (lambda context: store.has(context.scene, RESULTS), NO_RESULTS)


# ----------------------------------------------------------------------------- config


def config_from_scene(scene):
    """The :class:`SolveConfig` of this scene: the config file if one is set, else the panels.

    With a config file, the panels' subject, stages and seed override it (so what is shown
    is what runs), and the hip joint centre rule unless it is "As the config"; everything
    else comes from the file.
    """
    from ..synergy_addon.config import STAGES, HipJointCentre, default_config, load_config
    from .properties import AS_CONFIG

    s = scene.synergy
    if s.config_path:
        config = load_config(bpy.path.abspath(s.config_path))
    else:
        config = default_config()
        if not s.emg_path:
            raise InputError(
                "no EMG file: import one (Recording panel) or choose a config file (Solve panel)"
            )
        config.emg.file = Path(bpy.path.abspath(s.emg_path))
        config.emg.muscles = {c.muscle: c.name for c in s.channels if c.use and c.muscle}
        if s.motion_path:
            config.motion.file = Path(bpy.path.abspath(s.motion_path))
            config.motion.dofs = {d.name: d.bone for d in s.dofs if d.use and d.bone}
            _check_arm_mapped(s, config.motion.file)
        windows = windows_array(s)
        config.trials.windows = [tuple(map(float, w)) for w in windows]
        config.trials.names = [w.name for w in s.windows]
        if len(s.windows) and s.replay_window.isdigit():
            config.trials.replay = min(int(s.replay_window), len(s.windows) - 1)
        config.processing = {
            "band_low_hz": s.band_low_hz,
            "band_high_hz": s.band_high_hz,
            "lowpass_hz": s.lowpass_hz,
            "target_rate_hz": s.resample_hz,
        }
        config.synergies.n = s.n_synergies
        config.synergies.threshold = s.vaf_threshold
        config.synergies.restarts = s.restarts
        config.solve.seed = s.seed
        config.solve.parameter_evaluations = s.parameter_evaluations
        config.solve.coefficient_iterations = s.coefficient_iterations
    # Scene floats are single precision: override only a real change, so the
    # config file's own values (and the command line's result) stay exact.
    if abs(s.height_m - config.subject.height_m) > 1e-5:
        config.subject.height_m = float(round(s.height_m, 4))
    if abs(s.mass_kg - config.subject.mass_kg) > 1e-4:
        config.subject.mass_kg = float(round(s.mass_kg, 3))
    # the Recording panel's rule, unless it says to keep the config file's
    if s.hip_joint_centre != AS_CONFIG:
        config.motion.hip_joint_centre = HipJointCentre[s.hip_joint_centre]
    n_muscles = len(config.emg.muscles)
    if n_muscles and config.synergies.n > n_muscles:
        raise InputError(
            f"N = {config.synergies.n}: {config.synergies.n} synergies for {n_muscles} muscles; "
            f"choose N from 0 (suggested by VAF) to {n_muscles} in the Synergies panel",
            field="synergies.n",
        )
    wanted = {"raw": s.stage_raw, "parameters": s.stage_parameters, "coefficients": s.stage_coefficients}
    config.solve.stages = [st for st in STAGES if wanted[st]]
    if not config.solve.stages:
        raise InputError(
            "no solver stage is ticked; tick at least one in the Solve panel", field="solve.stages"
        )
    # the muscle table's edits become the config's [muscles.<name>] initial parameters
    config.muscles = {**config.muscles, **muscle_overrides(scene, list(config.emg.muscles))}
    return config


def _check_arm_mapped(settings, motion_file: Path) -> None:
    """Refuse, before solving, a motion whose muscle-driven DoF have no bone (a BVH without arms)."""
    from .recording_motion import ARM_DOFS

    if motion_file.suffix.lower() not in (".bvh", ".fbx"):
        return
    mapped = {d.name for d in settings.dofs if d.use and d.bone}
    missing = [d for d in ARM_DOFS if d not in mapped]
    # none of the arm found (a file without arms); one the user unticked is the user's choice
    if len(missing) == len(ARM_DOFS):
        raise InputError(
            f"no bone carries {', '.join(missing)}: the muscles drive them, so the solve needs them; "
            "pick the right arm's bones in the DoF table (Recording panel) or import a motion with arms",
            path=motion_file,
            field="motion.dofs",
        )


# ----------------------------------------------------------------------------- solve


# The table's fields and the Muscle attributes they set (N, m).
TABLE_FIELDS = ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length")


def muscle_overrides(scene, muscle_names) -> dict[str, dict[str, float]]:
    """The initial muscle parameters edited in the Character panel's table.

    Only values that differ from the literature (Holzbaur 2005, what the
    solver starts from) by more than single precision are returned, so an
    untouched table gives the command line's result exactly.
    Returns muscle -> {field: value} (N, m).
    """
    from ..synergy_addon.character.muscles import HOLZBAUR_2005

    literature_key = {
        "max_isometric_force": "F_o",
        "optimal_fiber_length": "l_o",
        "tendon_slack_length": "l_t",
    }
    out: dict[str, dict[str, float]] = {}
    for item in scene.synergy.muscles:
        if item.name not in muscle_names or item.name not in HOLZBAUR_2005:
            continue
        row = HOLZBAUR_2005[item.name]
        for name in TABLE_FIELDS:
            value, ref = float(getattr(item, name)), float(row[literature_key[name]])
            if value <= 0.0:
                raise InputError(
                    f"muscle '{item.name}': {name} is {value:g}; it must be positive "
                    "(Character panel, muscle table)",
                    field=f"muscles.{item.name}.{name}",
                )
            if abs(value - ref) > 1e-6 * max(abs(ref), 1e-3):
                out.setdefault(item.name, {})[name] = float(round(value, 6))
    return out


def run_solve(config, progress, cancel, overrides: dict | None = None):
    """Run the pipeline (the command line's ``solve``) and return its ``PipelineResult`` (no bpy).

    ``overrides``: initial muscle parameters from the table (see :func:`muscle_overrides`).
    """
    from ..synergy_addon.pipeline import run_pipeline

    if overrides:
        config = dataclasses.replace(config, muscles={**config.muscles, **overrides})
    return run_pipeline(config, progress=progress, cancel=cancel)


def scene_payload(result, overrides: dict | None = None) -> dict:
    """What the scene keeps of a ``PipelineResult``: summary, config, MJCF, stage arrays, motion (no bpy).

    Arrays are SI (time in s, angles in rad); :func:`store_results` writes the
    payload into the scene.
    """
    from ..synergy_addon.character.skeleton import build_skeleton
    from ..synergy_addon.config import dump_config
    from ..synergy_addon.pipeline import read_pipeline_motion
    from ..synergy_addon.report import results_dict

    config = result.config
    skeleton = build_skeleton(config.subject.height_m, config.subject.mass_kg)
    motion = read_pipeline_motion(config, skeleton)
    return {
        "summary": results_dict(result),
        "config_toml": dump_config(config),
        "mjcf": result.mjcf,
        "stages": {
            name: {
                "time_s": st.time_s,
                "q": st.q,
                "activations": st.activations,
                "coefficients": np.asarray(st.coefficients),
            }
            for name, st in result.stages.items()
        },
        "motion": {
            "names": motion.names,
            "rate_hz": motion.rate_hz,
            "time_s": motion.time_s,
            "values": motion.values,
        },
        "target_time_s": result.target_time_s,
        "target": result.target,
        "replay_window_s": list(result.replay_window_s),
        "coefficient_rate_hz": float(result.envelope_rate_hz),
        "muscle_overrides": overrides or {},
        "events": [list(e) for e in recording_events(config.emg.file)],
    }


# Compiled modules the solve needs: wheels inside the extension's zip, one zip per platform.
BUNDLED = {"mujoco": "MuJoCo", "scipy": "SciPy"}


def missing_bundled(exc: ImportError) -> SynergyError | None:
    """The sentence for a bundled module that cannot be imported (a zip for another platform), else None."""
    name = BUNDLED.get((exc.name or "").split(".")[0])
    if name is None:
        return None
    return SynergyError(
        f"{name} is not installed with the extension; reinstall the zip for your platform "
        "(Edit > Preferences > Get Extensions)"
    )


@contextlib.contextmanager
def bundled_imports():
    """Turn an ImportError of a bundled module (:data:`BUNDLED`) into its sentence."""
    try:
        yield
    except ImportError as exc:
        error = missing_bundled(exc)
        if error is None:
            raise
        raise error from exc


def _check_report_dir(folder: Path) -> None:
    """Refuse, before solving, a report folder that holds anything but an earlier report."""
    if folder.exists() and not folder.is_dir():
        raise InputError("the report folder is a file; choose a folder", path=folder)
    if folder.is_dir() and any(folder.iterdir()) and not (folder / "results.json").is_file():
        raise InputError(
            "the report folder is not empty and holds no earlier report (results.json); "
            "choose an empty or new folder",
            path=folder,
        )


def solve(config, progress, cancel, overrides: dict | None = None, report_dir=None) -> dict:
    """Run the pipeline once and gather what the scene keeps (no bpy).

    With ``report_dir`` (a folder) the same result is also written there by
    ``synergy_addon.report.write_results`` (results.json, CSVs, MJCF and the
    figures like the paper's 5 to 12), replacing an earlier report; the
    payload's ``report_dir`` then names it. ``overrides``: initial muscle
    parameters from the table (see :func:`muscle_overrides`).
    """
    if report_dir:
        _check_report_dir(Path(report_dir))
    with bundled_imports():
        result = run_solve(config, progress, cancel, overrides)
        payload = scene_payload(result, overrides)
    if report_dir:
        from ..synergy_addon.report import write_results

        if cancel is not None:
            cancel.check()  # a cancelled run writes no report either
        if progress is not None:
            progress(1.0, "report")
        plots = importlib.util.find_spec("matplotlib") is not None
        if not plots:
            # Blender's own Python ships without matplotlib; the rest of the report still helps
            warnings.warn(
                SynergyWarning(
                    f"{report_dir}: matplotlib is not installed in this Python, so the report has no "
                    "figures; install it (python -m pip install matplotlib) or run the bpy module's Python"
                ),
                stacklevel=2,
            )
        payload["report_dir"] = str(write_results(result, report_dir, overwrite=True, plots=plots))
    return payload


def store_results(scene, result: dict) -> None:
    arrays = {"target_time_s": result["target_time_s"], "target": result["target"]}
    for name, st in result["stages"].items():
        for key, value in st.items():
            arrays[f"{name}.{key}"] = value
    motion = result["motion"]
    arrays["motion.time_s"], arrays["motion.values"] = motion["time_s"], motion["values"]
    meta = {
        "summary": result["summary"],
        "config_toml": result["config_toml"],
        "mjcf": result["mjcf"],
        "stages": list(result["stages"]),
        "motion_names": motion["names"],
        "motion_rate_hz": motion["rate_hz"],
        "replay_window_s": result["replay_window_s"],
        "muscle_overrides": result.get("muscle_overrides", {}),
        "coefficient_rate_hz": result.get("coefficient_rate_hz", 0.0),
        "events": result.get("events", []),
    }
    store.put(scene, RESULTS, meta, **arrays)


def fill_tables(scene, summary: dict) -> None:
    """The r^2 and muscle-parameter tables of the panels."""
    s = scene.synergy
    s.r2.clear()
    paper = summary.get("paper_r2", {}).get(f"{summary.get('n_synergies', 2)}-synergy", {})
    validation = summary.get("r2_validation") or {}
    for stage, table in summary.get("r2", {}).items():
        for dof, value in table.items():
            item = s.r2.add()
            item.name, item.stage = dof, stage
            item.r2 = float("nan") if value is None else float(value)
            ref = paper.get(stage, {}).get(dof)
            item.paper_r2 = -1.0 if ref is None else float(ref)
            # r2_validation: stage -> DoF -> one r^2 per validation throw
            values = [v for v in (validation.get(stage, {}) or {}).get(dof, []) or [] if v is not None]
            item.n_validation = len(values)
            item.validation_median = float(np.median(values)) if values else float("nan")
    from ..synergy_addon.character.muscles import HOLZBAUR_2005

    # the tendon slack length is not optimised (rigid tendon): keep what the table had
    slack = {m.name: m.tendon_slack_length for m in s.muscles}
    s.muscles.clear()
    for name, p in summary.get("parameters", {}).items():
        m = s.muscles.add()
        m.name = name
        m.max_isometric_force = p["initial"]["F_o"]
        m.optimal_fiber_length = p["initial"]["l_mr"]
        m.tendon_slack_length = slack.get(name) or float(HOLZBAUR_2005.get(name, {}).get("l_t", 0.0))
        m.tendon_slack_length_opt = m.tendon_slack_length
        m.max_isometric_force_opt = p["optimised"]["F_o"]
        m.optimal_fiber_length_opt = p["optimised"]["l_mr"]
        m.optimised = True
    s.result_stage = list(summary.get("r2", {}))[-1] if summary.get("r2") else ""


class SYNERGY_OT_solve(JobOperator, bpy.types.Operator):
    """Run the stages (raw, parameter optimisation, C(t) optimisation and filter); Esc cancels"""

    bl_idname = "synergy.solve"
    bl_label = "Run Solve"
    requires = (
        (
            lambda context: bool(context.scene.synergy.config_path or context.scene.synergy.emg_path),
            "no EMG recording and no config file; import EMG (Recording panel) or choose a config",
        ),
    )
    job_name = "Solve"

    report_dir: StringProperty(
        name="Report Folder",
        description="Also write the report (results.json, CSVs, MJCF, figures) of this solve into this "
        "folder, replacing an earlier one (empty: no report)",
        subtype="DIR_PATH",
        options={"SKIP_SAVE"},
    )

    def prepare(self, context):
        with bundled_imports():
            config = config_from_scene(context.scene)
            overrides = muscle_overrides(context.scene, list(config.emg.muscles))
        report = bpy.path.abspath(self.report_dir) if self.report_dir else None
        return lambda progress, cancel: solve(config, progress, cancel, overrides, report)

    def apply(self, context, result):
        store_results(context.scene, result)
        fill_tables(context.scene, result["summary"])
        r2 = result["summary"]["r2"]
        last = list(r2)[-1]
        self.report({"INFO"}, f"{last}: " + ", ".join(f"{d} r^2 = {v:.3f}" for d, v in r2[last].items()))
        if result.get("report_dir"):
            self.report({"INFO"}, f"report written to {result['report_dir']}")


# ----------------------------------------------------------------------------- export


class SYNERGY_OT_export_results(IdleOperator, bpy.types.Operator, ExportHelper):
    """Export the MuJoCo model (MJCF), activations as CSV and OpenSim .sto, and results.json"""

    bl_idname = "synergy.export_results"
    bl_label = "Export Results"
    bl_options = set()  # it writes files, not the scene: no undo step, not registered for redo
    requires = (RESULTS_STORED,)
    filename_ext = ""
    use_filter_folder = True
    filepath: StringProperty(subtype="DIR_PATH")

    def run(self, context):
        from ..synergy_addon.io._files import write_text_atomic
        from ..synergy_addon.io.opensim import write_sto
        from ..synergy_addon.recording import Recording

        scene = context.scene
        meta = store.meta(scene, RESULTS)
        if not meta:
            return refuse(self, context, NO_RESULTS)
        out = Path(bpy.path.abspath(self.filepath))
        if out.suffix:
            out = out.parent
        stage = meta["stages"][-1]
        t = store.array(scene, RESULTS, f"{stage}.time_s")
        acts = store.array(scene, RESULTS, f"{stage}.activations")
        muscles = meta["summary"]["synergies"]["muscles"]
        try:
            out.mkdir(parents=True, exist_ok=True)
            write_text_atomic(out / "model.xml", meta["mjcf"])
            write_text_atomic(out / "results.json", json.dumps(meta["summary"], indent=1))
            lines = ["time_s," + ",".join(muscles)]
            lines += [f"{ti:.6f}," + ",".join(f"{a:.6f}" for a in row) for ti, row in zip(t, acts.T)]
            write_text_atomic(out / f"activations_{stage}.csv", "\n".join(lines) + "\n")
            rate = 1.0 / float(np.median(np.diff(t))) if t.size > 1 else 1.0
            write_sto(
                out / f"activations_{stage}.sto", Recording(muscles, rate, acts, start_time_s=float(t[0]))
            )
        except (OSError, SynergyError) as exc:
            return refuse(self, context, f"{out}: {exc}")
        self.report({"INFO"}, f"model.xml, results.json, activations_{stage}.csv/.sto written to {out}")
        return {"FINISHED"}


class SYNERGY_OT_export_config(bpy.types.Operator, ExportHelper):
    """Write the TOML config of this scene, so `python -m synergy_addon solve` reproduces it"""

    bl_idname = "synergy.export_config"
    bl_label = "Export Config"
    filename_ext = ".toml"
    filter_glob: StringProperty(default="*.toml", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        s = context.scene.synergy
        return require(
            cls, bool(s.config_path or s.emg_path), "nothing to export: import EMG or choose a config first"
        )

    @guarded
    def execute(self, context):
        from ..synergy_addon.config import dump_config
        from ..synergy_addon.io._files import write_text_atomic

        path = Path(bpy.path.abspath(self.filepath))
        if path.suffix.lower() != ".toml":
            return refuse(
                self, context, f"{path}: the config is a TOML file; give the name a .toml extension"
            )
        try:
            config = config_from_scene(context.scene)
            text = dump_config(config, relative_to=path.parent)
            write_text_atomic(path, text)
        except (OSError, SynergyError) as exc:
            return refuse(self, context, f"{path}: {exc}")
        self.report({"INFO"}, f"config written to {path}")
        return {"FINISHED"}


CLASSES = (
    SYNERGY_OT_solve,
    SYNERGY_OT_export_results,
    SYNERGY_OT_export_config,
)
