"""The TOML config of a solve: defaults, exact round trip, and clear messages for mistakes."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
from conftest import SAMPLES

from synergy_addon.config import (
    SolveConfig,
    check_model_names,
    default_config,
    dump_config,
    load_config,
    loads_config,
    save_config,
)
from synergy_addon.errors import ConfigError

CONFIGS = SAMPLES / "configs"


def test_empty_file_gives_the_documented_defaults():
    c = loads_config("")
    assert c == default_config()
    assert (c.subject.height_m, c.subject.mass_kg) == (1.86, 72.0)
    assert (c.synergies.n, c.synergies.threshold) == (2, 0.9)
    assert c.solve.stages == ["raw", "parameters", "coefficients"]
    assert (c.solve.tau_act_s, c.solve.tau_ne_s) == (0.05, 0.001)


def test_solver_defaults_are_the_stages_own():
    """The stage functions' keyword defaults equal [solve]'s (one definition), for every option passed."""
    import inspect

    from synergy_addon.adaptation import optimise_coefficients, optimise_parameters
    from synergy_addon.pipeline import stage_options

    parameters, coefficients = stage_options(default_config().solve)
    for function, options in ((optimise_parameters, parameters), (optimise_coefficients, coefficients)):
        signature = inspect.signature(function).parameters
        differ = {k: (v, signature[k].default) for k, v in options.items() if signature[k].default != v}
        assert not differ, f"{function.__name__} defaults differ from SolverConfig: {differ}"
    # negative control: a changed config value is seen as a difference
    changed = default_config().solve
    changed.parameter_evaluations += 1
    assert (
        stage_options(changed)[0]["max_evaluations"]
        != inspect.signature(optimise_parameters).parameters["max_evaluations"].default
    )


def _panel_defaults() -> dict[str, object]:
    """Property name -> its default expression in operators/properties.py (read, not imported).

    A property declared as an annotation gives its ``default=``; a row of the
    SOLVER_SETTINGS table, (attribute, property, label, default, limits,
    description), gives its fourth column.
    """
    import ast

    tree = ast.parse((Path(__file__).parents[1] / "operators" / "properties.py").read_text(encoding="utf-8"))
    out = {}
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(node.annotation, ast.Call)
        ):
            for kw in node.annotation.keywords:
                if kw.arg == "default":
                    out[node.target.id] = kw.value
        elif isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "SOLVER_SETTINGS" for t in node.targets
        ):
            for group in node.value.values:
                for row in group.elts:
                    out[row.elts[0].value] = row.elts[3]
    return out


def test_the_blender_panel_takes_the_solver_defaults_from_the_config():
    """A panel property named like a [solve] key defaults to SolverConfig()'s value."""
    import ast

    solver = default_config().solve
    fields = {f.name for f in dataclasses.fields(solver)}
    panel = {k: v for k, v in _panel_defaults().items() if k in fields}
    assert panel, "the panel has no solver property (the check would hold by construction)"
    for name, expr in panel.items():
        if isinstance(expr, ast.Attribute) and isinstance(expr.value, ast.Name) and expr.value.id == "SOLVER":
            assert expr.attr == name, f"panel property {name} defaults to SolverConfig.{expr.attr}"
        else:
            value = ast.literal_eval(expr)
            assert value == getattr(solver, name), (
                f"panel {name} = {value!r}, SolverConfig {getattr(solver, name)!r}"
            )


def _unusual_config(tmp_path: Path) -> SolveConfig:
    c = default_config()
    c.subject.height_m = 1.7234567890123
    c.subject.mass_kg = 61.5
    c.motion.file = (tmp_path / "data" / "my motion.mot").resolve()
    c.motion.units = "deg"
    c.motion.dofs = {"shoulder_flexion_r": 'r shoulder "flex"', "elbow_flexion_r": "elbow\\angle"}
    c.motion.scale = {"elbow_flexion_r": -1.0}
    c.motion.offset_deg = {"shoulder_flexion_r": 12.5}
    c.emg.file = (tmp_path / "emg.c3d").resolve()
    c.emg.rate_hz = 2000.0
    c.emg.muscles = {"deltoid_anterior": "Delt_ant", "biceps": "Biceps.EMG3", "triceps_long": "Tri-long"}
    c.processing = {"lowpass_hz": 8.0, "band_order": 2, "ecg": "ica", "rectify": True}
    c.synergies.n = 0
    c.synergies.threshold = 0.85
    c.synergies.restarts = 3
    c.trials.windows = [(0.1, 1.0 / 3.0), (2.0, 3.25e-1 + 2.0)]
    c.trials.names = ["first", "second, with a comma"]
    c.trials.replay = 1
    c.solve.stages = ["parameters", "coefficients"]
    c.solve.seed = 12345
    c.solve.parameter_mode = "per_dof"
    c.solve.coefficient_method = "greedy"
    c.solve.regularisation = 0.0
    c.output.dir = (tmp_path / "out").resolve()
    c.output.overwrite = True
    return c


def test_round_trip_is_exact_for_unusual_values(tmp_path):
    c = _unusual_config(tmp_path)
    text = dump_config(c, relative_to=tmp_path)
    back = loads_config(text, tmp_path)
    assert back == c
    # floats survive bit for bit (repr round-trips), relative paths are written
    assert back.trials.windows[0][1] == 1.0 / 3.0
    assert back.subject.height_m == 1.7234567890123
    assert '"data/my motion.mot"' in text
    # and a second dump is the same text
    assert dump_config(back, relative_to=tmp_path) == text


def test_save_and_load_a_file_resolve_paths_against_its_folder(tmp_path):
    c = _unusual_config(tmp_path)
    path = tmp_path / "sub" / "solve.toml"
    path.parent.mkdir()
    save_config(c, path)
    back = load_config(path)
    assert back == c
    assert back.source == path
    assert back.motion.file == (tmp_path / "data" / "my motion.mot").resolve()


def test_absolute_paths_without_a_base(tmp_path):
    c = _unusual_config(tmp_path)
    back = loads_config(dump_config(c), "/somewhere/else")
    assert back == c


@pytest.mark.parametrize("name", ["throwing.toml", "arm_lifting.toml"])
def test_shipped_configs_load_and_round_trip(name):
    path = CONFIGS / name
    c = load_config(path)
    assert c.emg.file is not None and c.emg.file.is_file(), c.emg.file
    assert c.motion.file is not None
    back = loads_config(dump_config(c, relative_to=path.parent), path.parent)
    assert back == c


def test_throwing_config_names_real_model_dofs_and_muscles():
    from synergy_addon.character.muscles import HOLZBAUR_2005
    from synergy_addon.character.skeleton import build_skeleton

    c = load_config(CONFIGS / "throwing.toml")
    check_model_names(c, build_skeleton().dof_names, list(HOLZBAUR_2005))
    assert len(c.trials.windows) == 18 and len(c.emg.muscles) == 6


@pytest.mark.parametrize(
    "text, field, suggestion",
    [
        ("[subjet]\nheight_m = 1.8\n", "subjet", "subject"),
        ("[solve]\nsed = 3\n", "solve.sed", "seed"),
        ("[synergies]\nthreshhold = 0.9\n", "synergies.threshhold", "threshold"),
        ("[processing]\nlowpas_hz = 6.0\n", "processing.lowpas_hz", "lowpass_hz"),
        ("[output]\ndirectory = 'x'\n", "output.directory", "dir"),
        ("[solve]\nstages = ['raw', 'paramters']\n", "solve.stages", "parameters"),
        ("[solve]\nparameter_mode = 'joints'\n", "solve.parameter_mode", "joint"),
    ],
)
def test_unknown_names_suggest_the_nearest_valid_one(text, field, suggestion):
    with pytest.raises(ConfigError) as info:
        loads_config(text)
    assert info.value.field == field
    assert f"Did you mean '{suggestion}'?" in str(info.value)


@pytest.mark.parametrize(
    "text, field, words",
    [
        ("[subject]\nheight_m = 'tall'\n", "subject.height_m", "a number"),
        ("[subject]\nheight_m = 186\n", "subject.height_m", "metres"),
        ("[subject]\nmass_kg = -3\n", "subject.mass_kg", "kg"),
        ("[synergies]\nn = 2.5\n", "synergies.n", "an integer"),
        ("[synergies]\nn = true\n", "synergies.n", "an integer"),
        ("[synergies]\nthreshold = 90\n", "synergies.threshold", "0.9 means 90%"),
        ("[synergies]\nrestarts = 0\n", "synergies.restarts", "at least 1"),
        ("[trials]\nwindows = [[1.0]]\n", "trials.windows", "[start_s, stop_s]"),
        ("[trials]\nwindows = [[2.0, 1.0]]\n", "trials.windows", "start < stop"),
        ("[trials]\nwindows = [[0.0, 1.0]]\nreplay = 1\n", "trials.replay", "1 trial"),
        ("[trials]\nwindows = [[0.0, 1.0]]\nnames = ['a', 'b']\n", "trials.names", "2 names for 1 windows"),
        ("[solve]\nstages = ['raw', 'coefficients']\n", "solve.stages", "add 'parameters'"),
        ("[solve]\nstages = ['raw', 'raw']\n", "solve.stages", "twice"),
        ("[solve]\ntimestep_s = 0.5\n", "solve.timestep_s", "0.01"),
        ("[solve]\ntau_ne_s = 0.1\n", "solve.tau_ne_s", "shorter"),
        ("[solve]\nseed = -1\n", "solve.seed", "positive"),
        ("[solve]\nmax_torque_ratio = 0.0\n", "solve.max_torque_ratio", "literature peak torque"),
        ("[motion]\nfile = ''\n", "motion.file", "path"),
        ("[motion]\nunits = 'degrees'\n", "motion.units", "deg"),
        ("[motion.dofs]\nelbow_flexion_r = 3\n", "motion.dofs.elbow_flexion_r", "name"),
        (
            "[motion.dofs]\nelbow_flexion_r = 'e'\n[motion.scale]\nknee_angle_r = -1\n",
            "motion.scale.knee_angle_r",
            "DoF",
        ),
        ("[emg.muscles]\nbiceps = 'B'\ntriceps_long = 'B'\n", "emg.muscles", "more than one muscle"),
        ("[emg.muscles]\nbiceps = 'B'\n[synergies]\nn = 2\n", "synergies.n", "cannot exceed"),
        ("[processing]\nlowpass_hz = 'six'\n", "processing.lowpass_hz", "a number"),
        ("subject = 3\n", "subject", "table"),
    ],
)
def test_bad_values_name_the_field(text, field, words):
    with pytest.raises(ConfigError) as info:
        loads_config(text)
    assert info.value.field == field
    assert words in str(info.value)


def test_invalid_toml_and_missing_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="not valid TOML"):
        loads_config("[subject\nheight_m = 1.8\n")
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml")


def test_model_names_list_candidates():
    from synergy_addon.character.muscles import HOLZBAUR_2005
    from synergy_addon.character.skeleton import build_skeleton

    names = build_skeleton().dof_names
    c = loads_config("[motion.dofs]\nelbow_flex_r = 'elbow'\n")
    with pytest.raises(ConfigError) as info:
        check_model_names(c, names, list(HOLZBAUR_2005))
    assert info.value.field == "motion.dofs.elbow_flex_r"
    assert "Did you mean 'elbow_flexion_r'?" in str(info.value)
    c = loads_config("[emg.muscles]\nbicep = 'Biceps'\n[synergies]\nn = 1\n")
    with pytest.raises(ConfigError) as info:
        check_model_names(c, names, list(HOLZBAUR_2005))
    assert "Did you mean 'biceps'?" in str(info.value)
    assert "triceps_long" in str(info.value)


def test_floats_are_written_so_toml_reads_them_back_as_floats():
    c = default_config()
    c.subject.mass_kg = 72.0
    c.solve.regularisation = 1e-300
    text = dump_config(c)
    assert "mass_kg = 72.0" in text
    back = loads_config(text)
    assert back.solve.regularisation == 1e-300 and isinstance(back.subject.mass_kg, float)
    assert not math.isnan(back.solve.tau_act_s)


def test_the_documented_example_is_a_valid_config_with_every_key():
    import dataclasses
    import re

    from conftest import REPO

    from synergy_addon.config import SECTIONS
    from synergy_addon.synergies.emg import ProcessingSettings

    doc = (REPO / "docs" / "config.md").read_text()
    block = re.search(r"```toml\n(.*?)```", doc, re.S).group(1)
    c = loads_config(block, CONFIGS)
    assert c.emg.file == (CONFIGS / "../throwing/throwing.c3d").resolve()
    assert len(c.trials.windows) == 3
    # every key of every section is shown in the example and in a table of the reference
    for name, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            shown = f"{f.name} =" in block or f"[{name}.{f.name}]" in block
            assert shown, f"{name}.{f.name} missing from the example"
            assert f"`{f.name}`" in doc or f"[{name}.{f.name}]" in doc, f"{name}.{f.name} not documented"
    for f in dataclasses.fields(ProcessingSettings):
        assert f"{f.name} =" in block, f"processing.{f.name} missing from the example"


def test_muscle_tables_set_initial_parameters_and_round_trip(tmp_path):
    from synergy_addon.character.muscles import muscles_for
    from synergy_addon.config import dump_config, loads_config

    text = (
        '[emg.muscles]\nbiceps = "Biceps"\ntriceps_long = "Triceps"\n\n'
        "[muscles.biceps]\nmax_isometric_force = 1500.0\noptimal_fiber_length = 0.12\n"
    )
    c = loads_config(text, tmp_path)
    assert c.muscles == {"biceps": {"max_isometric_force": 1500.0, "optimal_fiber_length": 0.12}}
    assert loads_config(dump_config(c), tmp_path).muscles == c.muscles
    ms = muscles_for(["biceps", "triceps_long"]).with_initial(c.muscles)
    biceps, triceps = ms.muscles
    assert (biceps.max_isometric_force, biceps.optimal_fiber_length, biceps.rest_length) == (
        1500.0,
        0.12,
        0.12,
    )
    assert triceps == muscles_for(["triceps_long"]).muscles[0]


@pytest.mark.parametrize(
    "table, field",
    [
        ("[muscles.biceps]\nmax_isometric_force = -3.0\n", "muscles.biceps.max_isometric_force"),
        ("[muscles.biceps]\nmax_force = 3.0\n", "muscles.biceps.max_force"),
        ('[muscles.biceps]\noptimal_fiber_length = "long"\n', "muscles.biceps.optimal_fiber_length"),
        ("[muscles]\nbiceps = 3.0\n", "muscles.biceps"),
    ],
)
def test_bad_muscle_tables_name_the_field(tmp_path, table, field):
    from synergy_addon.config import loads_config
    from synergy_addon.errors import ConfigError

    with pytest.raises(ConfigError) as err:
        loads_config('[emg.muscles]\nbiceps = "Biceps"\n\n' + table, tmp_path)
    assert err.value.field == field


def test_a_muscle_table_for_a_muscle_not_in_the_emg_map_is_refused(tmp_path):
    from synergy_addon.config import check_model_names, loads_config
    from synergy_addon.errors import ConfigError

    c = loads_config(
        '[synergies]\nn = 1\n\n[emg.muscles]\nbiceps = "Biceps"\n\n[muscles.bicep]\nmax_isometric_force = 9.0\n',
        tmp_path,
    )
    with pytest.raises(ConfigError, match="Did you mean 'biceps'"):
        check_model_names(c, [], ["biceps"])


def test_calibrate_and_validate_windows_default_and_are_checked(tmp_path):
    from synergy_addon.config import calibration_windows
    from synergy_addon.errors import SynergyWarning

    windows = "windows = [[0.0, 1.0], [1.0, 2.0], [2.0, 3.0]]\n"
    c = loads_config("[trials]\n" + windows + "replay = 1\n")
    assert calibration_windows(c.trials) == ([1], [0, 2])
    c = loads_config("[trials]\n" + windows + "calibrate = [0, 2]\nvalidate = [1]\n")
    assert calibration_windows(c.trials) == ([0, 2], [1])
    with pytest.raises(ConfigError, match="calibrate lists window 3, but \\[trials\\] has 3 window") as e:
        loads_config("[trials]\n" + windows + "calibrate = [0, 3]\n")
    assert e.value.field == "trials.calibrate"
    with pytest.warns(SynergyWarning, match="window\\(s\\) 2 are both calibrated and validated"):
        loads_config("[trials]\n" + windows + "calibrate = [0, 2]\nvalidate = [1, 2]\n")
    with pytest.raises(ConfigError, match="no longer used"):
        loads_config("[solve]\npolish_iterations = 8\n")


def test_the_throw_table_is_checked_with_the_config_and_written_back():
    text = "[throw]\ntolerance_m = 0.02\ngain_range = [0.5, 1.5]\nball_mass_kg = 0.2\n"
    config = loads_config(text)
    assert config.throw == {"tolerance_m": 0.02, "gain_range": [0.5, 1.5], "ball_mass_kg": 0.2}
    # the solve's config.toml keeps it, so `throw --from DIR` searches with the same settings
    back = loads_config(dump_config(config))
    assert back == config and back.throw == config.throw
    # a misspelt key is refused when the config is read, before any solve, naming the nearest key
    with pytest.raises(ConfigError, match=r"throw\.tolerence_m.*Did you mean 'tolerance_m'"):
        loads_config("[throw]\ntolerence_m = 0.05\n", source="run.toml")
    with pytest.raises(ConfigError, match="must be a table"):
        loads_config("throw = 3\n")
    # negative control: a config without one writes no [throw] (its text, and a batch's hash, unchanged)
    assert "[throw]" not in dump_config(loads_config(""))
    assert loads_config(dump_config(loads_config(""))).throw == {}
