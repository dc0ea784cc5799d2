"""The config's options are Choice enums: every member accepted, a misspelling refused naming
the field and the nearest choice, and the members kept through the TOML round trip."""

from __future__ import annotations

import pytest

from synergy_addon import config_check
from synergy_addon.choices import Choice
from synergy_addon.config import (
    SECTIONS,
    VALIDATED_STAGES,
    CoefficientMethod,
    EMGFormat,
    ParameterMode,
    Stage,
    default_config,
    dump_config,
    loads_config,
)
from synergy_addon.config_schema import option_fields
from synergy_addon.errors import ConfigError

# section.key -> its enum, read from the schema's annotations
OPTIONS = {
    f"{section}.{key}": kind for section, cls in SECTIONS.items() for key, kind in option_fields(cls).items()
}
LISTS = {"solve.stages", "trials.validate_stages"}
# the members a field takes where it is narrower than its enum
ALLOWED = {"trials.validate_stages": VALIDATED_STAGES}


def _toml(where: str, value) -> str:
    section, key = where.split(".")
    text = "[" + ", ".join(f'"{v}"' for v in value) + "]" if isinstance(value, list) else f'"{value}"'
    return f"[{section}]\n{key} = {text}\n"


def _get(config, where: str):
    section, key = where.split(".")
    return getattr(getattr(config, section), key)


def _accepted(where: str) -> list:
    """Values of the field that name every allowed member (lists: growing prefixes, valid stage orders)."""
    members = list(ALLOWED.get(where, OPTIONS[where]))
    return [members[: i + 1] for i in range(len(members))] if where in LISTS else members


def _near_miss(spelling: str) -> str:
    return spelling + spelling[-1]  # "joint" -> "jointt"


def test_every_option_field_of_the_schema_is_found():
    expected = {"motion.format", "motion.units", "motion.hip_joint_centre", "emg.format", "solve.stages",
                "solve.parameter_mode", "solve.coefficient_method", "trials.validate_stages"}  # fmt: skip
    assert set(OPTIONS) == expected
    for where, kind in OPTIONS.items():
        assert issubclass(kind, Choice)
        default = _get(default_config(), where)
        for value in default if isinstance(default, list) else [default]:
            assert type(value) is kind, f"{where}'s default {value!r} is not a {kind.__name__}"


@pytest.mark.parametrize("where", sorted(OPTIONS))
def test_every_member_is_accepted_as_the_member(where):
    kind = OPTIONS[where]
    for value in _accepted(where):
        got = _get(loads_config(_toml(where, value)), where)
        assert got == value
        for item in got if isinstance(got, list) else [got]:
            assert type(item) is kind and item is kind(item)


@pytest.mark.parametrize("where", sorted(OPTIONS))
def test_a_near_miss_is_refused_naming_the_field_and_the_nearest(where):
    kind = OPTIONS[where]
    for right in _accepted(where):
        member = right[-1] if where in LISTS else right
        wrong = _near_miss(member.value)
        value = [*right[:-1], wrong] if where in LISTS else wrong
        # negative control: the right spelling in the same place is accepted
        loads_config(_toml(where, right))
        with pytest.raises(ConfigError) as info:
            loads_config(_toml(where, value), source="run.toml")
        message = str(info.value)
        assert info.value.field == where and info.value.path == "run.toml"
        assert f"field '{where}'" in message and f"'{wrong}'" in message
        assert f"Did you mean '{member.value}'?" in message, message
        assert ", ".join(kind) in message  # every choice listed


def test_a_stage_that_fits_nothing_is_not_validated():
    with pytest.raises(ConfigError) as info:
        loads_config(_toml("trials.validate_stages", ["raw"]))
    assert info.value.field == "trials.validate_stages"
    message = str(info.value)
    assert "'raw' stage fits nothing" in message and "parameters and/or coefficients" in message


def test_without_the_parse_a_misspelling_would_pass(monkeypatch):
    """Negative control of the tests above: with no option fields, a misspelling is not seen."""
    text = _toml("solve.parameter_mode", "joints")
    with pytest.raises(ConfigError, match="Did you mean 'joint'"):
        loads_config(text)
    monkeypatch.setattr(config_check, "option_fields", lambda cls: {})
    assert loads_config(text).solve.parameter_mode == "joints"


def test_the_toml_round_trip_keeps_the_members(tmp_path):
    c = default_config()
    # set as plain strings, the way a panel or a script may: loading gives the members back
    c.emg.format, c.solve.parameter_mode, c.solve.coefficient_method = "nexus_csv", "per_dof", "greedy"
    c.solve.stages, c.trials.validate_stages = ["raw", "parameters"], ["parameters"]
    text = dump_config(c, relative_to=tmp_path)
    assert 'parameter_mode = "per_dof"' in text and 'stages = ["raw", "parameters"]' in text
    assert "<" not in text and "Stage." not in text  # the spellings, not the reprs
    back = loads_config(text, tmp_path)
    assert back == c
    assert back.emg.format is EMGFormat.NEXUS_CSV and back.solve.parameter_mode is ParameterMode.PER_DOF
    assert back.solve.coefficient_method is CoefficientMethod.GREEDY
    assert back.solve.stages == [Stage.RAW, Stage.PARAMETERS]
    assert all(type(s) is Stage for s in back.solve.stages)
    # negative control: the strings set above are equal to the members but are not members
    assert type(c.solve.parameter_mode) is str and c.solve.parameter_mode is not ParameterMode.PER_DOF
    assert dump_config(back, relative_to=tmp_path) == text


def test_labels_and_spellings():
    assert EMGFormat.label() == "EMG format" and ParameterMode.label() == "parameter mode"
    assert Stage.values() == ("raw", "parameters", "coefficients")
    with pytest.raises(ConfigError, match="unknown coefficient method 'Greedy'.*Did you mean 'greedy'"):
        CoefficientMethod.parse("Greedy", "solve.coefficient_method")
