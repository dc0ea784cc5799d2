"""BVH reader and writer: hierarchy, channel orders, 3/6 channels, bad input, naming families."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from synergy_addon.errors import InputError, SynergyWarning
from synergy_addon.io.bvh import (
    axis_rotation,
    euler_to_matrix,
    guess_bone_mapping,
    matrix_to_euler,
    read_bvh,
    write_bvh,
)

# A hand-written file: the root has 6 channels in an unusual order, one child has 6 channels
# (positions after rotations), a lower-case channel name, an End Site.
SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0.0 90.0 0.0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0.0 20.0 0.0
    CHANNELS 3 Xrotation Yrotation zrotation
    JOINT Arm
    {
      OFFSET -15.0 10.0 0.0
      CHANNELS 6 Yrotation Xrotation Zrotation Xposition Yposition Zposition
      End Site
      {
        OFFSET -30.0 0.0 0.0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.008333
1.0 90.0 -2.0 30.0 0.0 0.0 90.0 0.0 0.0 0.0 0.0 90.0 -15.0 10.0 0.0
0.0 90.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 -15.0 12.0 0.0
"""


def write(tmp_path, text, name="m.bvh"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_reads_hierarchy_channels_and_degrees(tmp_path):
    bvh = read_bvh(write(tmp_path, SMALL))
    assert bvh.names == ["Hips", "Chest", "Arm"]
    assert [j.parent for j in bvh.joints] == [None, 0, 1]
    assert bvh.joints[1].channels == ["Xrotation", "Yrotation", "Zrotation"]
    assert bvh.joints[0].rotation_order == "ZXY" and bvh.joints[2].rotation_order == "YXZ"
    assert [j.first_channel for j in bvh.joints] == [0, 6, 9]
    np.testing.assert_allclose(bvh.joints[2].end_site, [-30.0, 0.0, 0.0])
    assert bvh.n_frames == 2 and bvh.rate_hz == pytest.approx(120.0, rel=1e-4)
    # degrees in the file, radians in memory; positions untouched
    assert bvh.channel_values("Hips", "Zrotation")[0] == pytest.approx(np.pi / 6)
    assert bvh.channel_values("Hips", "Xposition")[0] == 1.0
    assert bvh.length_unit_m == 0.01  # a 150-unit tall skeleton is in centimetres


def test_forward_kinematics_by_hand(tmp_path):
    bvh = read_bvh(write(tmp_path, SMALL))
    rot, pos = bvh.global_transforms()
    # frame 0: root turned 30 deg about Z, chest 90 deg about X, arm 90 deg about Z
    rz30 = axis_rotation("Z", np.pi / 6)
    np.testing.assert_allclose(rot[0, 0], rz30, atol=1e-12)
    np.testing.assert_allclose(rot[0, 1], rz30 @ axis_rotation("X", np.pi / 2), atol=1e-12)
    np.testing.assert_allclose(pos[0, 0], [1.0, 90.0, -2.0])
    # chest offset (0, 20, 0) turned by 30 deg about Z: (-10, 17.32, 0)
    np.testing.assert_allclose(pos[0, 1], [1.0 - 10.0, 90.0 + 20.0 * np.cos(np.pi / 6), -2.0], atol=1e-9)
    # the arm's position channels replace its offset: (-15, 10, 0) in the chest frame
    expect = pos[0, 1] + rot[0, 1] @ np.array([-15.0, 10.0, 0.0])
    np.testing.assert_allclose(pos[0, 2], expect, atol=1e-9)
    np.testing.assert_allclose(pos[1, 2], [-15.0, 90.0 + 20.0 + 12.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_round_trip_every_order(order):
    rng = np.random.default_rng(0)
    ang = rng.uniform(-1.4, 1.4, (50, 3))
    r = euler_to_matrix(ang, order)
    np.testing.assert_allclose(matrix_to_euler(r, order), ang, atol=1e-12)
    # R = R_a(x) R_b(y) R_c(z): the first listed axis is the outermost
    expect = (
        axis_rotation(order[0], ang[0, 0])
        @ axis_rotation(order[1], ang[0, 1])
        @ axis_rotation(order[2], ang[0, 2])
    )
    np.testing.assert_allclose(r[0], expect, atol=1e-12)


def test_write_read_round_trip(tmp_path):
    bvh = read_bvh(write(tmp_path, SMALL))
    rng = np.random.default_rng(1)
    bvh.motion = bvh.motion + rng.normal(0, 0.3, bvh.motion.shape)
    out = tmp_path / "out" / "round.bvh"
    out.parent.mkdir()
    write_bvh(out, bvh)
    back = read_bvh(out)
    assert back.names == bvh.names and [j.channels for j in back.joints] == [j.channels for j in bvh.joints]
    np.testing.assert_allclose(back.motion, bvh.motion, atol=1e-6)
    assert not list(out.parent.glob(".*.tmp"))  # atomic: no temporary left behind


def test_truncated_motion_reads_what_is_there(tmp_path):
    text = SMALL.replace("Frames: 2", "Frames: 5")
    with pytest.warns(SynergyWarning, match="promises 5 frames but the file has 2"):
        bvh = read_bvh(write(tmp_path, text))
    assert bvh.n_frames == 2
    # a last line cut in the middle is dropped, with a warning
    cut = SMALL.rsplit(" ", 5)[0] + "\n"
    with pytest.warns(SynergyWarning):
        bvh = read_bvh(write(tmp_path, cut, "cut.bvh"))
    assert bvh.n_frames == 1


def test_unknown_channel_names_the_line_and_joint(tmp_path):
    bad = SMALL.replace("Xrotation Yrotation zrotation", "Xrotation Yrotation Wrotation")
    with pytest.raises(InputError, match=r"line 9: unknown channel 'Wrotation' on joint 'Chest'"):
        read_bvh(write(tmp_path, bad))


@pytest.mark.parametrize(
    "text, message",
    [
        ("ROOT x", "must start with HIERARCHY"),
        (SMALL.split("MOTION")[0], "no MOTION section"),
        (SMALL.replace("Frame Time: 0.008333", "Frame Time: -1"), "must be positive"),
        (SMALL.replace("90.0 0.0 0.0 0.0 0.0 90.0", "90.0 0.0 x 0.0 0.0 90.0"), "non-numeric"),
        (SMALL.replace("  }\n}\nMOTION", "  }\nMOTION"), "unclosed braces"),
        (SMALL.replace("90.0 0.0 0.0 0.0 0.0 90.0", "90.0 0.0 nan 0.0 0.0 90.0"), "frame 0: NaN or infinite"),
        (SMALL.replace("1.0 90.0 -2.0 30.0", "1.0 90.0 30.0"), "line 25: 14 values for 15 channels"),
    ],
)
def test_malformed_files_raise_input_errors(tmp_path, text, message):
    with pytest.raises(InputError, match=message):
        read_bvh(write(tmp_path, text))


def test_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        read_bvh(tmp_path / "nope.bvh")


def _skeleton_text(names: dict[str, str]) -> str:
    """A BVH hierarchy with the bones of a naming family (parent before child)."""
    tree = [
        ("pelvis", None, (0, 100, 0)),
        ("spine", "pelvis", (0, 10, 0)),
        ("chest", "spine", (0, 25, 0)),
        ("neck", "chest", (0, 20, 0)),
        ("head", "neck", (0, 10, 0)),
    ]
    for side, sx in (("R", -1), ("L", 1)):
        tree += [
            (f"clav{side}", "chest", (sx * 5, 15, 0)),
            (f"arm{side}", f"clav{side}", (sx * 15, 0, 0)),
            (f"fore{side}", f"arm{side}", (sx * 28, 0, 0)),
            (f"hand{side}", f"fore{side}", (sx * 25, 0, 0)),
            (f"thigh{side}", "pelvis", (sx * 9, -5, 0)),
            (f"shin{side}", f"thigh{side}", (0, -43, 0)),
            (f"foot{side}", f"shin{side}", (0, -43, 0)),
            (f"toe{side}", f"foot{side}", (0, -5, 12)),
        ]
    kids = {}
    for k, p, _ in tree:
        kids.setdefault(p, []).append(k)
    offs = {k: o for k, _, o in tree}
    lines = ["HIERARCHY"]

    def emit(k, depth):
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {names[k]}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {' '.join(str(v) for v in offs[k])}")
        lines.append(f"{pad}  CHANNELS 3 Zrotation Xrotation Yrotation")
        for c in kids.get(k, []):
            emit(c, depth + 1)
        if k not in kids:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 -5 0", f"{pad}  }}"])
        lines.append(pad + "}")

    emit("pelvis", 0)
    n = sum(1 for _ in tree)
    lines += ["MOTION", "Frames: 1", "Frame Time: 0.033333", " ".join(["0"] * (3 * n))]
    return "\n".join(lines) + "\n"


# the CMU and Mixamo limb names (Mixamo adds its prefix); Bandai-Namco's are its own, with a side suffix
_CMU_LIMBS = (
    ("clav", "Shoulder"),
    ("arm", "Arm"),
    ("fore", "ForeArm"),
    ("hand", "Hand"),
    ("thigh", "UpLeg"),
    ("shin", "Leg"),
    ("foot", "Foot"),
    ("toe", "ToeBase"),
)
_BANDAI_LIMBS = (
    ("clav", "Shoulder"),
    ("arm", "UpperArm"),
    ("fore", "LowerArm"),
    ("hand", "Hand"),
    ("thigh", "UpperLeg"),
    ("shin", "LowerLeg"),
    ("foot", "Foot"),
    ("toe", "Toes"),
)


def _family(trunk: tuple[str, ...], limb: str, limbs) -> dict[str, str]:
    """Bone names of a naming family: pelvis, spine, chest, neck, head, then ``limb`` formatted
    with ``side`` (Right / Left), ``s`` (R / L) and ``name`` for every limb bone."""
    out = dict(zip(("pelvis", "spine", "chest", "neck", "head"), trunk))
    for s, side in (("R", "Right"), ("L", "Left")):
        out.update({f"{k}{s}": limb.format(side=side, s=s, name=v) for k, v in limbs})
    return out


FAMILIES = {
    "cmu": _family(("Hips", "LowerBack", "Spine1", "Neck", "Head"), "{side}{name}", _CMU_LIMBS),
    "mixamo": _family(
        tuple(f"mixamorig:{n}" for n in ("Hips", "Spine", "Spine2", "Neck", "Head")),
        "mixamorig:{side}{name}",
        _CMU_LIMBS,
    ),
    "bandai_namco": _family(("Hips", "Spine", "Chest", "Neck", "Head"), "{name}_{s}", _BANDAI_LIMBS),
}


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_guess_bone_mapping_naming_families(tmp_path, family):
    names = FAMILIES[family]
    bvh = read_bvh(write(tmp_path, _skeleton_text(names)))
    mapping = guess_bone_mapping(bvh)
    expect = {
        "pelvis": "pelvis",
        "torso": "chest",
        "head": "head",
        "clavicle_r": "clavR",
        "humerus_r": "armR",
        "radius_r": "foreR",
        "hand_r": "handR",
        "clavicle_l": "clavL",
        "humerus_l": "armL",
        "radius_l": "foreL",
        "hand_l": "handL",
        "femur_r": "thighR",
        "tibia_r": "shinR",
        "calcn_r": "footR",
        "toes_r": "toeR",
        "femur_l": "thighL",
        "tibia_l": "shinL",
        "calcn_l": "footL",
        "toes_l": "toeL",
    }
    if family == "cmu":
        expect["torso"] = "chest"  # Spine1 (upper spine) beats LowerBack
    assert mapping == {seg: names[k] for seg, k in expect.items()}


def test_unmappable_skeleton_names_dof_and_candidates(tmp_path):
    names = dict(FAMILIES["cmu"])
    names["foreR"], names["armR"] = "Bone.007", "Bone.006"
    bvh = read_bvh(write(tmp_path, _skeleton_text(names)))
    with pytest.raises(InputError) as err:
        guess_bone_mapping(bvh)
    msg = str(err.value)
    assert "segment 'humerus_r' (DoF shoulder_flexion_r, shoulder_adduction_r, shoulder_rotation_r)" in msg
    assert "segment 'radius_r' (DoF elbow_flexion_r, pro_sup_r)" in msg
    assert "Bone.006" in msg and "Bone.007" in msg  # the unmapped bones are offered as candidates
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        partial = guess_bone_mapping(bvh, required=("pelvis",))
    assert "humerus_r" not in partial and partial["humerus_l"] == "LeftArm"


# --- damaged headers and absurd values (each a one-sentence refusal naming the file)


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            "CHANNELS 3 Xrotation",
            "CHANNELS 1e400 Xrotation",
            r"line 9: the channel count is '1e400'; it must be a whole number from 0 to 6",
        ),
        ("CHANNELS 3 Xrotation", "CHANNELS 7 Xrotation", "channel count is '7'"),
        (
            "Frame Time: 0.008333",
            "Frame Time: 1e-300",
            r"'Frame Time:' is 1e-300; it must be positive seconds, from 1e-05",
        ),
        ("Frame Time: 0.008333", "Frame Time: nan", "'Frame Time:' is nan"),
        ("Frames: 2", "Frames: 0", "'Frames:' is 0; the file must hold at least one frame"),
        ("Frames: 2", "Frames: -3", "'Frames:' is -3"),
        (
            "1.0 90.0 -2.0 30.0",
            "1e300 90.0 -2.0 30.0",
            r"channel 'Hips Xposition', frame 0: a position of 1e\+298 m is outside -1000 to 1000 m",
        ),
        (
            "90.0 0.0 0.0 0.0 0.0 90.0",
            "90.0 0.0 0.0 0.0 0.0 1e9",
            r"channel 'Arm Zrotation'.*rotation of 1e\+09 degrees",
        ),
        ("OFFSET -30.0 0.0 0.0", "OFFSET -1e400 0.0 0.0", "OFFSET is '-1e400'; it must be a finite number"),
    ],
)
def test_damaged_bvh_refused(tmp_path, old, new, message):
    assert old in SMALL
    with pytest.raises(InputError, match=message) as err:
        read_bvh(write(tmp_path, SMALL.replace(old, new, 1)))
    assert "m.bvh" in str(err.value)


def test_last_frame_without_line_end_is_dropped(tmp_path):
    # a file cut inside the last number ("0.0" -> "0." or "12.0" -> "1") must not read a wrong value
    cut = SMALL.rstrip("\n")[:-4]
    with pytest.warns(SynergyWarning, match="no line end"):
        bvh = read_bvh(write(tmp_path, cut, "cut.bvh"))
    assert bvh.n_frames == 1
    assert read_bvh(write(tmp_path, SMALL)).n_frames == 2  # negative control: the whole file
