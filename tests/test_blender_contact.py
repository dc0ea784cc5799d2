"""Feet on the floor (synergy_addon.character.contact, numpy only): the
replayed throw of the sample keeps its feet on the floor and its planted
foot in place, whether or not the recording has pelvis translation."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SAMPLES

from synergy_addon.character.contact import contact_report, ground_contact
from synergy_addon.character.skeleton import build_skeleton
from synergy_addon.config import load_config
from synergy_addon.pipeline import read_pipeline_motion

CONFIG = SAMPLES / "configs" / "throwing.toml"
RATE = 100.0


@pytest.fixture(scope="module")
def throw():
    """The recorded whole-body motion of the sample's throw 7 (a 4 m throw; not the replayed one)."""
    if not CONFIG.exists():
        pytest.skip("samples/configs/throwing.toml is not there")
    config = load_config(CONFIG)
    skeleton = build_skeleton(config.subject.height_m, config.subject.mass_kg)
    motion = read_pipeline_motion(config, skeleton)
    t0, t1 = config.trials.windows[6]
    keep = (motion.time_s >= t0) & (motion.time_s <= t1)
    names = skeleton.dof_names
    q = skeleton.standing_pose()[:, None].repeat(int(keep.sum()), axis=1)
    for row, name in enumerate(motion.names):
        if name in names:
            q[names.index(name)] = motion.values[row, keep]
    return skeleton, q


@pytest.mark.parametrize("translation", ["recorded", "none"])
def test_feet_keep_the_floor(throw, translation):
    skeleton, q = throw
    q = q.copy()
    if translation == "none":  # a recording of joint angles only: the pelvis at the standing pose
        for name in ("pelvis_tx", "pelvis_ty", "pelvis_tz"):
            q[skeleton.dof_index(name)] = skeleton.standing_pose()[skeleton.dof_index(name)]
    before = contact_report(skeleton, q, RATE)
    fixed = ground_contact(skeleton, q)
    after = contact_report(skeleton, fixed, RATE)
    assert after.penetration_m <= 0.01
    assert max(after.slide_m.values()) < 0.02
    # the joint angles are the recording's: only the pelvis translation moved
    rows = [i for i, n in enumerate(skeleton.dof_names) if n not in ("pelvis_tx", "pelvis_ty", "pelvis_tz")]
    assert np.array_equal(fixed[rows], q[rows])
    # negative controls: the uncorrected motion goes under the floor, and a pelvis drifting slowly
    # forward (0.15 m/s, under the planted speed) makes the planted foot slide
    assert before.penetration_m > 0.01
    drift = fixed.copy()
    drift[skeleton.dof_index("pelvis_tx")] += 0.15 * np.arange(q.shape[1]) / RATE
    assert max(contact_report(skeleton, drift, RATE).slide_m.values()) > 0.02
