"""The leg IK of synergy_addon.character.contact: its forward kinematics agree
with the skeleton's, the two-bone IK reaches a target and gives the
recording back when the target is where the recording has the ankle, and a
foot's offset holds a sliding contact point still and fades out after it lifts."""

from __future__ import annotations

import numpy as np
import pytest

from synergy_addon.character import contact
from synergy_addon.character.skeleton import build_skeleton, segment_poses


@pytest.fixture(scope="module")
def skeleton():
    return build_skeleton(1.86, 72.0)


def _poses(skeleton, n=12, seed=0):
    rng = np.random.default_rng(seed)
    q = skeleton.standing_pose()[:, None].repeat(n, axis=1)
    for d in skeleton.dofs:
        if d.type == "rotation":
            lo, hi = d.range_rad
            q[skeleton.dof_index(d.name)] = rng.uniform(0.6 * lo, 0.6 * hi, n)
    for side in "rl":
        q[skeleton.dof_index(f"knee_angle_{side}")] = rng.uniform(0.2, 1.2, n)
    return q


def test_frame_poses_agree_with_segment_poses(skeleton):
    q = _poses(skeleton)
    poses = contact.frame_poses(skeleton, q)
    for f in range(q.shape[1]):
        ref = segment_poses(skeleton, q[:, f])
        for name, (p, R) in ref.items():
            assert np.allclose(poses[name][0][f], p, atol=1e-12) and np.allclose(
                poses[name][1][f], R, atol=1e-12
            )


@pytest.mark.parametrize("side", ["r", "l"])
def test_two_bone_ik_reaches_and_gives_back_the_recording(skeleton, side):
    q = _poses(skeleton, seed=1)
    rows = [skeleton.dof_index(n) for n in contact.leg_dofs(side)]
    ankle, foot_R = contact.frame_poses(skeleton, q)[f"calcn_{side}"]
    # the recorded ankle as target: the recorded angles come back
    assert np.allclose(contact.two_bone_ik(skeleton, q, side, ankle, foot_R), q[rows], atol=1e-7)
    # a target 5 cm off: reached, the foot turned as recorded about the ankle's axis
    target = ankle + np.array([0.03, -0.02, 0.06])
    moved = q.copy()
    moved[rows] = contact.two_bone_ik(skeleton, q, side, target, foot_R)
    got, R = contact.frame_poses(skeleton, moved)[f"calcn_{side}"]
    hip = contact.frame_poses(skeleton, q)[f"femur_{side}"][0]
    length = np.linalg.norm(skeleton.segment(f"tibia_{side}").offset) + np.linalg.norm(
        skeleton.segment(f"calcn_{side}").offset
    )
    reachable = np.linalg.norm(target - hip, axis=1) < contact.REACH * length
    assert reachable.sum() >= 8
    assert np.max(np.linalg.norm(got - target, axis=1)[reachable]) < 1e-9
    assert np.max(np.linalg.norm(got - ankle, axis=1)) > 0.06  # negative control: it did move
    angle = np.degrees(
        np.arccos(np.clip((np.trace(np.swapaxes(R, 1, 2) @ foot_R, axis1=1, axis2=2) - 1) / 2, -1, 1))
    )
    assert np.max(angle) < 10.0


def test_foot_offsets_hold_a_sliding_contact_and_fade_out():
    rate, n = 100.0, 80
    points = np.zeros((n, 4, 3))
    points[:, :, 2] = np.array([0.0, 0.02, 0.02, 0.03])  # the heel lowest
    points[:, :, 0] = 0.1 * np.arange(n)[:, None] / rate  # sliding forward at 0.1 m/s
    points[50:, :, 2] += 0.1  # then lifted
    planted = contact.planted_frames(points, rate)
    assert planted[:50].all() and not planted[50:].any()
    d = contact.foot_offsets(points, planted, rate)
    held = points[:50, 0, :2] + d[:50, :2]
    assert np.max(np.abs(held - held[0])) < 1e-12
    # fades out smoothly over BLEND_S: no jump, zero at the end
    steps = np.abs(np.diff(d[:, 0]))
    assert steps.max() < 0.02 and np.all(d[50 + round(contact.BLEND_S * rate) :] == 0)
    # a foot dragged farther than MAX_PIN_M takes a step: it leaves the floor, and while it is on the
    # floor (rising, landing, planted again) its contact point never slides 2 cm
    long = points.copy()
    long[:, :, 0] = 1.0 * np.arange(n)[:, None] / rate  # dragged at 1 m/s (under PLANT_SPEED_M_S)
    long[50:, :, 2] -= 0.1
    d = contact.foot_offsets(long, contact.planted_frames(long, rate), rate)
    assert d[:, 2].max() > contact.CONTACT_M
    heel = long[:, 0] + d
    down = heel[:, 2] < contact.CONTACT_M
    runs = np.split(np.arange(n), np.flatnonzero(np.diff(down.astype(int))) + 1)
    travel = [np.linalg.norm(heel[r[-1], :2] - heel[r[0], :2]) for r in runs if down[r[0]]]
    assert len(travel) >= 2 and max(travel) < 0.02, travel
    # negative control: without the offsets the heel slides the whole way on the floor
    assert np.linalg.norm(long[-1, 0, :2] - long[0, 0, :2]) > 0.5
