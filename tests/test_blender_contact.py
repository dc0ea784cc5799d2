"""Feet on the floor (synergy_addon.character.contact, numpy only): over every
frame of the sample's recording, and over each of its 18 throws replayed on
its own, no foot point goes more than 1 cm under the floor and a foot on the
floor slides less than 2 cm, whether or not the recording has pelvis
translation; only the pelvis translation and the leg DoF change."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SAMPLES

from synergy_addon.character.contact import TRANSLATIONS, contact_report, ground_contact, leg_dofs
from synergy_addon.character.skeleton import build_skeleton
from synergy_addon.config import load_config
from synergy_addon.pipeline import read_pipeline_motion

CONFIG = SAMPLES / "configs" / "throwing.toml"
RATE = 100.0


@pytest.fixture(scope="module")
def recording():
    """The whole recorded motion of the sample (29.6 s at 100 Hz), the skeleton and the throws' windows."""
    if not CONFIG.exists():
        pytest.skip("samples/configs/throwing.toml is not there")
    config = load_config(CONFIG)
    skeleton = build_skeleton(config.subject.height_m, config.subject.mass_kg)
    motion = read_pipeline_motion(config, skeleton)
    names = skeleton.dof_names
    q = skeleton.standing_pose()[:, None].repeat(motion.values.shape[1], axis=1)
    for row, name in enumerate(motion.names):
        if name in names:
            q[names.index(name)] = motion.values[row]
    windows = [(motion.time_s >= t0) & (motion.time_s <= t1) for t0, t1 in config.trials.windows]
    return skeleton, q, windows


def _without_translation(skeleton, q):
    """A recording of joint angles only: the pelvis at the standing pose."""
    q = q.copy()
    for name in TRANSLATIONS:
        q[skeleton.dof_index(name)] = skeleton.standing_pose()[skeleton.dof_index(name)]
    return q


def _worst(report) -> float:
    return max(max(report.slide_m.values()), max(report.slide_on_floor_m.values()))


@pytest.mark.parametrize("translation", ["recorded", "none"])
def test_feet_keep_the_floor_over_every_frame(recording, translation):
    skeleton, q, windows = recording
    if translation == "none":
        q = _without_translation(skeleton, q)
    before = contact_report(skeleton, q, RATE)
    pelvis_only = ground_contact(skeleton, q, RATE, legs=False)
    fixed = ground_contact(skeleton, q, RATE)
    after = contact_report(skeleton, fixed, RATE)
    assert after.penetration_m <= 0.01
    assert max(after.slide_m.values()) < 0.02, after
    # each throw replayed on its own (what Apply to Armature keys), all its frames: no foot skates either
    for k, keep in enumerate(windows):
        one = contact_report(skeleton, ground_contact(skeleton, q[:, keep], RATE), RATE)
        assert one.penetration_m <= 0.01 and _worst(one) < 0.02, (k, one)
    # only the pelvis translation and the legs move: the arms, trunk and pelvis rotation are the recording's
    legs = set(TRANSLATIONS) | {n for side in "rl" for n in leg_dofs(side)}
    rows = [i for i, n in enumerate(skeleton.dof_names) if n not in legs]
    assert np.array_equal(fixed[rows], q[rows])
    # negative controls: the uncorrected motion goes under the floor; with the pelvis alone (no leg
    # IK) the foot not anchored skates over the floor; a pelvis drifting slowly forward (0.15 m/s,
    # under the planted speed) makes the planted foot slide
    assert before.penetration_m > 0.01
    assert max(contact_report(skeleton, pelvis_only, RATE).slide_on_floor_m.values()) > 0.02
    drift = fixed.copy()
    drift[skeleton.dof_index("pelvis_tx")] += 0.15 * np.arange(q.shape[1]) / RATE
    assert max(contact_report(skeleton, drift, RATE).slide_m.values()) > 0.02


def test_leg_ik_off_fails_on_a_throw(recording):
    """The issue's figure: on the first throw the pelvis correction alone leaves the feet
    skating over the floor (17.7 and 8.7 cm); with the leg IK both stay under 2 cm."""
    skeleton, q, windows = recording
    sub = q[:, windows[0]]
    off = contact_report(skeleton, ground_contact(skeleton, sub, RATE, legs=False), RATE)
    on = contact_report(skeleton, ground_contact(skeleton, sub, RATE), RATE)
    assert min(off.slide_on_floor_m.values()) > 0.02
    assert _worst(on) < 0.02
