"""Bone mapping from a rig's hierarchy (synergy_addon.mocap.bones): names, geometry, units, presets."""

from __future__ import annotations

import numpy as np
import pytest

from synergy_addon.io.bvh import read_bvh

# A T-posed humanoid in metres (X forward, Y left, Z up): canonical joint -> (parent, head position).
_HUMANOID = {
    "hips": (None, (0, 0, 1.0)),
    "s1": ("hips", (0, 0, 1.1)),
    "s2": ("s1", (0, 0, 1.25)),
    "chest": ("s2", (0, 0, 1.4)),
    "neck": ("chest", (0, 0, 1.55)),
    "head": ("neck", (0, 0, 1.65)),
    "head_end": ("head", (0, 0, 1.85)),
}
for _s, _y in (("l", 1.0), ("r", -1.0)):
    _HUMANOID.update(
        {
            f"clav_{_s}": ("chest", (0, 0.02 * _y, 1.45)),
            f"upper_{_s}": (f"clav_{_s}", (0, 0.18 * _y, 1.45)),
            f"fore_{_s}": (f"upper_{_s}", (0, 0.46 * _y, 1.45)),
            f"hand_{_s}": (f"fore_{_s}", (0, 0.72 * _y, 1.45)),
            f"index1_{_s}": (f"hand_{_s}", (0.02, 0.80 * _y, 1.45)),
            f"index2_{_s}": (f"index1_{_s}", (0.02, 0.84 * _y, 1.45)),
            f"thumb1_{_s}": (f"hand_{_s}", (0.04, 0.75 * _y, 1.44)),
            f"thumb2_{_s}": (f"thumb1_{_s}", (0.06, 0.78 * _y, 1.44)),
            f"thigh_{_s}": ("hips", (0, 0.09 * _y, 0.95)),
            f"shin_{_s}": (f"thigh_{_s}", (0, 0.09 * _y, 0.52)),
            f"foot_{_s}": (f"shin_{_s}", (0, 0.09 * _y, 0.08)),
            f"toe_{_s}": (f"foot_{_s}", (0.14, 0.09 * _y, 0.0)),
            f"toe_end_{_s}": (f"toe_{_s}", (0.2, 0.09 * _y, 0.0)),
        }
    )
_EXPECT = {  # model segment -> canonical joint
    "pelvis": "hips",
    "torso": "chest",
    "head": "head",
    **{
        f"{seg}_{s}": f"{j}_{s}"
        for s in "lr"
        for seg, j in (
            ("clavicle", "clav"),
            ("humerus", "upper"),
            ("radius", "fore"),
            ("hand", "hand"),
            ("femur", "thigh"),
            ("tibia", "shin"),
            ("calcn", "foot"),
            ("toes", "toe"),
        )
    },
}


def _names(kind: str) -> dict[str, str]:
    """Canonical joint -> bone name in the naming of ``kind``."""
    side = {"l": "Left", "r": "Right"}
    if kind in ("mixamo", "rokoko", "xsens"):
        spine = {
            "mixamo": ("Spine", "Spine1", "Spine2", "Neck", "Head", "HeadTop_End"),
            "rokoko": ("Spine1", "Spine2", "Spine4", "Neck", "Head", "HeadEnd"),
            "xsens": ("L5", "L3", "T8", "Neck", "Head", "HeadTop"),
        }[kind]
        limb = {
            "mixamo": ("Shoulder", "Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot", "ToeBase", "Toe_End"),
            "rokoko": ("Shoulder", "Arm", "ForeArm", "Hand", "Thigh", "Shin", "Foot", "Toe", "ToeEnd"),
            "xsens": (
                "Shoulder",
                "UpperArm",
                "ForeArm",
                "Hand",
                "UpperLeg",
                "LowerLeg",
                "Foot",
                "Toe",
                "ToeEnd",
            ),
        }[kind]
        out = {"hips": "Pelvis" if kind == "xsens" else "Hips"}
        out.update(zip(("s1", "s2", "chest", "neck", "head", "head_end"), spine))
        for s in "lr":
            keys = ("clav", "upper", "fore", "hand", "thigh", "shin", "foot", "toe", "toe_end")
            out.update({f"{k}_{s}": side[s] + n for k, n in zip(keys, limb)})
            out.update(
                {
                    f"{k}_{s}": f"{side[s]}Hand{k[:-1].title()}{k[-1]}"
                    for k in ("index1", "index2", "thumb1", "thumb2")
                }
            )
        prefix = "mixamorig:" if kind == "mixamo" else ""
        return {k: prefix + v for k, v in out.items()}
    # the Blender metarig, and Rigify's deform bones (DEF-, with twist bones .001)
    base = {
        "hips": "spine",
        "s1": "spine.001",
        "s2": "spine.002",
        "chest": "spine.003",
        "neck": "spine.004",
        "head": "spine.006",
        "head_end": "spine.007",
    }
    for s in "lr":
        sx = s.upper()
        base.update(
            {
                f"{k}_{s}": f"{n}.{sx}"
                for k, n in (
                    ("clav", "shoulder"),
                    ("upper", "upper_arm"),
                    ("fore", "forearm"),
                    ("hand", "hand"),
                    ("index1", "f_index.01"),
                    ("index2", "f_index.02"),
                    ("thumb1", "thumb.01"),
                    ("thumb2", "thumb.02"),
                    ("thigh", "thigh"),
                    ("shin", "shin"),
                    ("foot", "foot"),
                    ("toe", "toe"),
                    ("toe_end", "toe_end"),
                )
            }
        )
    return {k: ("DEF-" + v if kind == "rigify" else v) for k, v in base.items()}


def _hierarchy(kind: str, twist: bool = False, anonymous: bool = False, unit_m: float = 0.01):
    """The humanoid as a Hierarchy in file axes (Y up, Z forward) and unit, named as ``kind``."""
    from synergy_addon.mocap.bones import Hierarchy

    names = _names(kind)
    keys = list(_HUMANOID)
    labels = [names[k] for k in keys]
    parents = [keys.index(p) if p else -1 for p, _ in _HUMANOID.values()]
    heads = np.array([h for _, h in _HUMANOID.values()], dtype=float)
    if twist:  # Rigify: a twist bone halfway along each upper arm and forearm
        for s in "lr":
            for k in (f"upper_{s}", f"fore_{s}"):
                i = keys.index(k)
                child = next(j for j, p in enumerate(parents) if p == i)
                labels.append(labels[i] + ".001")
                parents.append(i)
                heads = np.vstack([heads, (heads[i] + heads[child]) / 2])
                parents[child] = len(labels) - 1
                keys.append(k + "_twist")
    if anonymous:
        labels = [f"joint{k}" for k in range(len(labels))]
    to_file = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # model -> (X left, Y up, Z fwd)
    return Hierarchy(labels, parents, heads @ to_file.T / unit_m, None, f"{kind}.fbx"), keys, labels


@pytest.mark.parametrize("kind", ["mixamo", "rokoko", "xsens", "metarig", "rigify"])
def test_bone_mapping_from_the_hierarchy_of_each_rig(kind):
    from synergy_addon.mocap.bones import map_bones

    h, keys, labels = _hierarchy(kind, twist=kind == "rigify", unit_m=1.0 if kind == "xsens" else 0.01)
    found = map_bones(h)
    expected = {seg: labels[keys.index(j)] for seg, j in _EXPECT.items()}
    assert found.mapping == expected
    assert found.unit_m == (1.0 if kind == "xsens" else 0.01)


def test_bone_mapping_without_names_uses_the_geometry():
    from synergy_addon.mocap.bones import map_bones

    h, keys, labels = _hierarchy("mixamo", anonymous=True)
    found = map_bones(h)
    assert found.mapping["humerus_r"] == labels[keys.index("upper_r")]
    assert found.mapping["femur_l"] == labels[keys.index("thigh_l")]
    # negative control: mirrored left/right in the file, the geometry follows the mirror
    h.heads[:, 0] *= -1
    assert map_bones(h).mapping["humerus_r"] == labels[keys.index("upper_l")]


def test_cmu_maps_leftshoulder_to_the_upper_arm_and_reads_its_unit(shared_data):
    from synergy_addon.mocap.bones import bvh_hierarchy, map_bones

    found = map_bones(bvh_hierarchy(read_bvh(shared_data / "cmu_131_03" / "131_03.bvh")))
    assert found.mapping["humerus_l"] == "LeftShoulder" and found.mapping["clavicle_r"] == "RightCollar"
    assert found.mapping["radius_r"] == "RightElbow" and found.mapping["femur_l"] == "LeftHip"
    assert found.unit_m == pytest.approx(0.0564, abs=0.0002)


def test_cmu_bvh_reads_through_the_motion_command(tmp_path, shared_data, capsys):
    from synergy_addon.cli import main

    out = tmp_path / "cmu"
    assert main(["motion", str(shared_data / "cmu_131_03" / "131_03.bvh"), "--out", str(out)]) == 0
    mot = (out / "131_03.mot").read_text()
    assert "shoulder_flexion_r" in mot
    assert "5.64 cm" in capsys.readouterr().out


def test_an_armless_bvh_stops_with_one_sentence(tmp_path):
    from bvh_synth import CMU_NAMES, bvh_from_model

    from synergy_addon.character.skeleton import build_skeleton
    from synergy_addon.errors import InputError
    from synergy_addon.io.bvh import write_bvh
    from synergy_addon.mocap.reader import read_motion_any

    sk = build_skeleton()
    names = {
        k: v for k, v in CMU_NAMES.items() if not k.startswith(("clavicle", "humerus", "radius", "hand"))
    }
    path = tmp_path / "armless.bvh"
    write_bvh(path, bvh_from_model(sk, np.zeros((sk.n_dofs, 3)), names=names))
    with pytest.raises(
        InputError, match=r"armless.bvh: no bone of the BVH is mapped to the muscle-driven DoF "
    ):
        read_motion_any(path, skeleton=sk)


def test_bone_presets_round_trip(tmp_path):
    from synergy_addon.mocap.bones import save_bone_preset
    from synergy_addon.mocap.reader import load_bone_mapping

    preset = tmp_path / "cmu.toml"
    save_bone_preset(preset, {"pelvis": "Hips", "humerus_r": "RightShoulder"}, unit_m=0.0254 / 0.45)
    assert load_bone_mapping(preset) == {"pelvis": "Hips", "humerus_r": "RightShoulder"}
    from synergy_addon.mocap.reader import load_bone_preset

    assert load_bone_preset(preset)[1] == pytest.approx(0.0564, abs=1e-4)
