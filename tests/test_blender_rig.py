"""The built-in armature is a metarig Rigify can use: generated headless
from it, the control rig has a deform bone for every deforming bone of ours."""

from __future__ import annotations

import pytest
from test_blender_support import run_blender

SCRIPT = """
import addon_utils
from synergy_control.operators import character
from synergy_control.synergy_addon.character.skeleton import build_skeleton
addon_utils.enable("rigify", default_set=True)
arm = character.build_armature(build_skeleton(1.75, 70.0))
character.set_rigify_types(arm)   # now that Rigify is on, through its own property
bpy.context.view_layer.objects.active = arm
arm.select_set(True)
RESULT["generate"] = list(bpy.ops.pose.rigify_generate())
rig = [o for o in bpy.data.objects if o.type == "ARMATURE" and o is not arm][0]
RESULT["rig"] = rig.name
RESULT["deform"] = sorted(b.name for b in arm.data.bones if b.use_deform)
RESULT["def_bones"] = sorted(b.name for b in rig.data.bones if b.name.startswith("DEF-"))
RESULT["controls"] = [n for n in ("upper_arm_fk.R", "hand_ik.R", "foot_ik.L", "torso", "head") if n in rig.data.bones]
"""


def _missing(deform: list[str], def_bones: list[str]) -> list[str]:
    """Our deforming bones with no ``DEF-`` bone of the same name on the generated rig."""
    return [b for b in deform if f"DEF-{b}" not in def_bones]


@pytest.mark.blender
def test_rigify_generates_a_control_rig_from_the_builtin_armature(tmp_path):
    r = run_blender(SCRIPT, tmp_path)
    assert r["generate"] == ["FINISHED"]
    assert _missing(r["deform"], r["def_bones"]) == [], _missing(r["deform"], r["def_bones"])
    # negative control: the same check on the rig's list with one DEF- bone left out names it
    assert _missing(r["deform"], [b for b in r["def_bones"] if b != "DEF-forearm.R"]) == ["forearm.R"]
    assert r["controls"] == ["upper_arm_fk.R", "hand_ik.R", "foot_ik.L", "torso", "head"]
