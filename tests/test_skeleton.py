"""The skeleton table: names, counts, BSIP scaling, forward kinematics."""

from __future__ import annotations

import numpy as np
import pytest

from synergy_addon.character.skeleton import (
    DUMAS_2007_MALE,
    REFERENCE_HEIGHT_M,
    build_skeleton,
    segment_poses,
)
from synergy_addon.errors import InputError

ARM = [
    "shoulder_flexion",
    "shoulder_adduction",
    "shoulder_rotation",
    "elbow_flexion",
    "pro_sup",
    "wrist_flexion",
    "wrist_deviation",
]


def test_counts_and_names():
    sk = build_skeleton()
    assert len(sk.segments) == 21
    assert sk.n_dofs == 33
    assert sk.dof_names[:6] == [
        "pelvis_tx",
        "pelvis_ty",
        "pelvis_tz",
        "pelvis_tilt",
        "pelvis_list",
        "pelvis_rotation",
    ]
    for side in "rl":
        for name in ARM:
            assert f"{name}_{side}" in sk.dof_names
    assert len(set(sk.dof_names)) == sk.n_dofs
    # parents come before children
    seen = set()
    for s in sk.segments:
        assert s.parent is None or s.parent in seen
        seen.add(s.name)


def test_mass_and_inertia_follow_dumas():
    sk = build_skeleton(1.86, 72.0)
    assert sk.total_mass == pytest.approx(72.0, rel=1e-12)
    hum = sk.segment("humerus_r")
    scale = 1.86 / REFERENCE_HEIGHT_M
    length = 0.271 * scale
    mass = 0.024 / 1.002 * 72.0
    assert hum.length == pytest.approx(length)
    assert hum.mass == pytest.approx(mass)
    # radii of gyration 31 % (X), 32 % (Dumas Z = our Y), 14 % (Dumas Y = our Z, long axis)
    assert hum.inertia == pytest.approx(
        (mass * (0.31 * length) ** 2, mass * (0.32 * length) ** 2, mass * (0.14 * length) ** 2)
    )
    # COM 45.2 % below the shoulder, Dumas Z -2.6 % (medial) = +Y for the right arm
    assert hum.com == pytest.approx((0.017 * length, 0.026 * length, -0.452 * length))
    assert sk.segment("humerus_l").com[1] == pytest.approx(-0.026 * length)
    ulna, radius = sk.segment("ulna_r"), sk.segment("radius_r")
    assert ulna.mass + radius.mass == pytest.approx(0.017 / 1.002 * 72.0)
    assert set(DUMAS_2007_MALE) >= {s.bsip for s in sk.segments if s.bsip}


def test_scaling_with_height_and_mass():
    a, b = build_skeleton(1.86, 72.0), build_skeleton(1.55, 90.0)
    for sa, sb in zip(a.segments, b.segments):
        assert sb.length == pytest.approx(sa.length * 1.55 / 1.86)
        assert sb.mass == pytest.approx(sa.mass * 90.0 / 72.0)


def test_standing_pose_height_and_feet():
    for h in (1.86, 1.6):
        sk = build_skeleton(h)
        poses = segment_poses(sk, sk.standing_pose())
        top = poses["head"][0] + np.asarray(sk.segment("head").tip)
        assert top[2] == pytest.approx(h, abs=1e-9)
        assert poses["toes_r"][0][2] == pytest.approx(0.0, abs=1e-9)
        assert poses["humerus_r"][0][1] < 0 < poses["humerus_l"][0][1]  # right arm on -Y


def test_forward_kinematics_signs():
    sk = build_skeleton()
    rest = segment_poses(sk, {})
    # shoulder flexion of 90 degrees points the right arm forward (+X)
    p = segment_poses(sk, {"shoulder_flexion_r": np.pi / 2})
    upper = p["ulna_r"][0] - p["humerus_r"][0]
    assert upper / np.linalg.norm(upper) == pytest.approx([1, 0, 0], abs=1e-12)
    # elbow flexion of 90 degrees with the arm hanging: forearm forward
    p = segment_poses(sk, {"elbow_flexion_l": np.pi / 2})
    fore = p["hand_l"][0] - p["ulna_l"][0]
    assert fore / np.linalg.norm(fore) == pytest.approx([1, 0, 0], abs=1e-12)
    # adduction positive moves each hand towards the midline, on both sides
    pr = segment_poses(sk, {"shoulder_adduction_r": 0.3, "shoulder_adduction_l": 0.3})
    assert pr["hand_r"][0][1] > rest["hand_r"][0][1]
    assert pr["hand_l"][0][1] < rest["hand_l"][0][1]
    # knee flexion moves the ankle backwards; translations move the root
    assert segment_poses(sk, {"knee_angle_r": 0.5})["calcn_r"][0][0] < 0
    assert segment_poses(sk, {"pelvis_tz": 0.1})["pelvis"][0] == pytest.approx([0, -0.1, 0])


def test_left_right_mirror():
    sk = build_skeleton()
    rng = np.random.default_rng(3)
    q = {}
    for name in ARM + ["hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle"]:
        v = rng.uniform(-0.6, 0.6)
        q[f"{name}_r"] = q[f"{name}_l"] = v
    p = segment_poses(sk, q)
    for seg in ("hand", "radius", "calcn", "toes"):
        right, left = p[f"{seg}_r"][0], p[f"{seg}_l"][0]
        assert left == pytest.approx(right * np.array([1, -1, 1]), abs=1e-12)


def test_pose_vector_and_bad_input():
    sk = build_skeleton()
    with pytest.raises(InputError, match="elbow_flexion_r"):
        sk.pose_vector({"elbow_flex_r": 1.0})
    with pytest.raises(InputError):
        sk.pose_vector(np.zeros(5))
    with pytest.raises(InputError, match="height"):
        build_skeleton(18.6)
    with pytest.raises(InputError, match="mass"):
        build_skeleton(1.8, -1.0)


def test_dumas_table_matches_the_published_male_table():
    # Dumas, Cheze & Verriest 2007, Table 2, male, as transcribed in kineticstoolkit's
    # data/anthropometrics/dumas_2007.csv and HuMoD's SubjectParameterEstimation.m:
    # length mm, mass %, COM % (X, Y, Z), radii % (X, Y, Z), products % (xy, xz, yz; - = "i").
    published = {
        "head_neck": (244, 6.7, (-6.2, 55.5, 0.1), (31, 25, 33), (-9, -2, 3)),
        "torso": (477, 33.3, (-3.6, -42.0, -0.2), (27, 25, 28), (18, 2, -4)),
        "arm": (271, 2.4, (1.7, -45.2, -2.6), (31, 14, 32), (6, 5, 2)),
        "forearm": (253, 1.7, (1.0, -41.7, 1.4), (28, 11, 27), (3, 2, -8)),
        "hand": (189, 0.6, (3.5, -35.7, 3.2), (26, 16, 24), (9, 7, -8)),  # wrist to 3rd fingertip
        "pelvis": (94, 14.2, (2.8, -28.0, -0.6), (101, 106, 95), (-25, -12, -8)),
        "thigh": (432, 12.3, (-4.1, -42.9, 3.3), (29, 15, 30), (7, -2, -7)),
        "leg": (433, 4.8, (-4.8, -41.0, 0.7), (28, 10, 28), (-4, -2, 5)),
        "foot": (183, 1.2, (38.2, -15.1, 2.6), (17, 37, 36), (13, -8, 0)),
    }
    assert set(DUMAS_2007_MALE) == set(published)
    for name, (length, mass, com, r, products) in published.items():
        row = DUMAS_2007_MALE[name]
        assert row["length_mm"] == length, name
        assert row["mass_pct"] == mass, name
        assert row["com_pct"] == pytest.approx(com), name
        assert row["r_pct"] == pytest.approx(r), name
        assert row["products_pct"] == pytest.approx(products), name
    # the chain ankle (70 mm) + leg + thigh + pelvis + torso + head & neck is the reference stature
    assert REFERENCE_HEIGHT_M == pytest.approx((70 + 433 + 432 + 94 + 477 + 244) / 1000.0)


def _whole_body_com(sk, poses, mass=lambda s: s.mass) -> np.ndarray:
    """Mass-weighted mean of the segment COMs in the world frame (m)."""
    com = sum(mass(s) * (poses[s.name][0] + poses[s.name][1] @ np.asarray(s.com)) for s in sk.segments)
    return com / sum(mass(s) for s in sk.segments)


def test_standing_centre_of_mass_is_anatomically_placed():
    sk = build_skeleton(1.86, 72.0)
    poses = segment_poses(sk, sk.standing_pose())
    com = _whole_body_com(sk, poses)
    # whole-body COM of a standing man: about 55 to 58 % of stature, on the midline
    assert 0.55 < com[2] / 1.86 < 0.59
    # negative control: the bound needs the Dumas masses; equal segment masses put the COM at 48 %
    assert not 0.55 < _whole_body_com(sk, poses, mass=lambda s: 1.0)[2] / 1.86 < 0.59
    assert abs(com[1]) < 1e-3
    # the foot COM lies between the ankle and the ground, ahead of the ankle
    ankle = poses["calcn_r"][0]
    foot = ankle + np.asarray(sk.segment("calcn_r").com)
    assert 0.0 < foot[2] < ankle[2] and foot[0] > ankle[0]
