"""Throw at Target and Re-simulate in the bpy module: the ball keyed through release and flight,
the landing marker, the throw's action and NLA strip, the C(t) curves; an edited curve moves the
landing; a target deleted during the search leaves the scene unchanged."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from test_blender_support import SCENE_HASH, run_blender
from test_throw import CACHED


def _throw_script(folder) -> str:
    """Throw at Target: a target 4 m ahead, the search, what it keyed."""
    return f"""
        import numpy as np
        from synergy_control.operators import animation, throw
        from synergy_control.synergy_addon.throw import distance_target
        target = [float(v) for v in distance_target(throw.load_character({str(folder)!r}), 4.0)]
        RESULT["target"] = target
        scene = bpy.context.scene
        t = scene.synergy_throw
        RESULT["disabled"] = bpy.ops.synergy.throw_at_target.poll()
        empty = bpy.data.objects.new("Target", None)
        scene.collection.objects.link(empty)
        empty.location = target
        t.target = empty
        t.solve_dir = {str(folder)!r}
        RESULT["op"] = list(bpy.ops.synergy.throw_at_target())
        ball = bpy.data.objects[throw.BALL]
        fcs = [f for f in animation.fcurves(ball.animation_data.action, ball) if f.data_path == "location"]
        RESULT["ball_curves"] = len(fcs)
        RESULT["ball_keys"] = len(fcs[0].keyframe_points)
        markers = {{m.name: m.frame for m in scene.timeline_markers}}
        RESULT["markers"] = markers
        RESULT["ball_last"] = [f.keyframe_points[-1].co[1] for f in sorted(fcs, key=lambda f: f.array_index)]
        scene.frame_set(markers.get(throw.RELEASE_MARKER, 0) - 20)
        RESULT["ball_held_z"] = ball.matrix_world.translation.z
        arm = scene.synergy.armature
        RESULT["action"] = arm.animation_data.action.name
        RESULT["tracks"] = [[tr.name, [s.action.name for s in tr.strips]] for tr in arm.animation_data.nla_tracks]
        RESULT["error"] = t.landing_error_m
        """


# The animator's edit (a stronger agonist burst on c1), then Re-simulate.
EDIT = """
syn = bpy.data.objects["Synergies"]
c1 = [f for f in animation.fcurves(syn.animation_data.action, syn) if f.data_path == '["c1"]'][0]
co = np.zeros(2 * len(c1.keyframe_points))
c1.keyframe_points.foreach_get("co", co)
co = co.reshape(-1, 2)
peak = int(np.argmax(co[:, 1]))
co[max(0, peak - 8) : peak + 8, 1] *= 1.25
c1.keyframe_points.foreach_set("co", co.ravel())
c1.update()
RESULT["resim"] = list(bpy.ops.synergy.throw_resimulate())
RESULT["error_after_edit"] = t.landing_error_m
RESULT["landing_after_edit"] = {m.name: m.frame for m in scene.timeline_markers}.get(throw.LANDING_MARKER)
"""

# A target deleted during the search: the work ends, apply refuses, the scene is as it was.
DELETED = """
before = scene_hash()
def deleting(folder, *args):
    def run(progress, cancel):
        # the search is not what is checked here: only what happens when the target goes
        bpy.data.objects.remove(bpy.data.objects["Target2"])
        return {"solution": None, "folder": folder}
    return run
throw.throw_work = deleting
other = bpy.data.objects.new("Target2", None)
scene.collection.objects.link(other)
other.location = target
t.target = other
try:
    RESULT["deleted_op"] = list(bpy.ops.synergy.throw_at_target())
except RuntimeError as exc:  # an operator's ERROR report raises in scripts
    RESULT["deleted_op"] = str(exc)
t.target = empty
RESULT["unchanged"] = scene_hash() == before
# negative control: the same hash sees a marker moved by one frame
marker = scene.timeline_markers[0]
marker.frame += 1
RESULT["hash_sees_a_moved_marker"] = scene_hash() != before
marker.frame -= 1
"""


@pytest.mark.blender
def test_throw_at_target_keys_the_ball_and_the_landing_marker(tmp_path):
    script = textwrap.dedent(_throw_script(CACHED)) + EDIT + DELETED
    result = run_blender(SCENE_HASH + script, tmp_path, timeout=300)
    assert result["disabled"] is False
    assert result["op"] == ["FINISHED"]
    assert result["ball_curves"] == 3 and result["ball_keys"] > 20
    assert {"Landing", "Throw release"} <= set(result["markers"])
    assert result["markers"]["Landing"] > result["markers"]["Throw release"]
    assert result["error"] <= 0.05
    # the ball's last key is where it lands: on the target (its centre one radius up), held before release
    np.testing.assert_allclose(result["ball_last"], np.add(result["target"], [0, 0, 0.037]), atol=0.05)
    assert result["ball_held_z"] > 1.0
    assert result["action"].endswith(" throw")
    assert ["Synergy: throw", [result["action"]]] in result["tracks"]
    # the edited C(t) moves the landing away from the target (negative control of the keyed throw)
    assert result["resim"] == ["FINISHED"]
    assert result["error_after_edit"] > 0.1 and result["landing_after_edit"] is not None
    assert "target object was deleted" in result["deleted_op"]
    assert result["unchanged"] and result["hash_sees_a_moved_marker"]
