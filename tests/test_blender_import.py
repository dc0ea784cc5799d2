"""Import Motion and Import EMG as a new user meets them, in one bpy session:
the sample BVH comes in standing, at the subject's size and at its recorded
speed on a 24 fps scene; the importer's scale, axes and frame rate are
exposed; a BVH without arms is one warning and the Solve then refuses in
one sentence with the scene unchanged; EMG channels can be picked and named."""

from __future__ import annotations

import pytest
from conftest import SAMPLES
from test_blender_support import SCENE_HASH, run_blender

BVH = SAMPLES / "throwing" / "throwing.bvh"
C3D = SAMPLES / "throwing" / "throwing.c3d"

ARMLESS = (
    """HIERARCHY
ROOT Hips
{
  OFFSET 0 95 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 20 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Neck
    {
      OFFSET 0 40 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT Head
      {
        OFFSET 0 12 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0 15 0
        }
      }
    }
  }
  JOINT LeftUpLeg
  {
    OFFSET 9 -3 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    {
      OFFSET 0 -45 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 -45 0
      }
    }
  }
  JOINT RightUpLeg
  {
    OFFSET -9 -3 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT RightLeg
    {
      OFFSET 0 -45 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 -45 0
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.01
"""
    + "\n".join(" ".join(["0"] * 27) for _ in range(3))
    + "\n"
)

SCRIPT = (
    SCENE_HASH
    + """
import numpy as np
scene = bpy.context.scene
s = scene.synergy
scene.render.fps, scene.render.fps_base = 24, 1.0
s.height_m = 1.86

def figure(arm, frame):
    scene.frame_set(frame)
    pts = np.array([list(arm.matrix_world @ p) for b in arm.pose.bones for p in (b.head, b.tail)])
    return pts

RESULT["sample"] = list(bpy.ops.synergy.import_motion(filepath=@BVH@))
arm = s.armature
pts = figure(arm, 1)
head = arm.matrix_world @ arm.pose.bones["head"].tail
RESULT["height"] = float(np.ptp(pts[:, 2]))
RESULT["head_z"] = [float(head.z), float(pts[:, 2].max()), float(pts[:, 2].min())]
RESULT["head_on_top"] = float(head.z) > float(pts[:, 2].max()) - 0.15
RESULT["frame_range"] = list(arm.animation_data.action.frame_range)
RESULT["dofs"] = {d.name: d.bone for d in s.dofs if d.name.endswith("flexion_r")}
# the bone map as a preset: saved, spoilt, loaded back
table = [(d.name, d.bone, d.use) for d in s.dofs]
RESULT["preset_save"] = list(bpy.ops.synergy.bone_map_save(name="throwing_bvh"))
for d in s.dofs:
    d.bone, d.use = "", False
RESULT["preset_load"] = list(bpy.ops.synergy.bone_map_load(preset="throwing_bvh"))
RESULT["preset_restored"] = [(d.name, d.bone, d.use) for d in s.dofs] == table
try:
    bpy.ops.synergy.bone_map_save(name="no/slashes")
except RuntimeError as exc:
    RESULT["preset_bad_name"] = str(exc)
# the negative control: the wrong up axis lays the same figure down
for o in list(bpy.data.objects):
    bpy.data.objects.remove(o)
bpy.ops.synergy.import_motion(filepath=@BVH@, axis_up="Y", axis_forward="-Z")
RESULT["height_wrong_axis"] = float(np.ptp(figure(s.armature, 1)[:, 2]))
for o in list(bpy.data.objects):
    bpy.data.objects.remove(o)
bpy.ops.synergy.import_motion(filepath=@BVH@, frame_rate="FILE", scale=0.005)
RESULT["file_rate"] = [scene.render.fps, list(s.armature.animation_data.action.frame_range)]
scene.render.fps = 24
RESULT["height_scaled"] = float(np.ptp(figure(s.armature, 1)[:, 2]))

# EMG: pick and name channels
RESULT["emg"] = list(bpy.ops.synergy.import_emg(filepath=@C3D@, channels="Biceps, Tri_long", names="biceps, elbow extensor"))
RESULT["channels"] = [[c.name, c.muscle] for c in s.channels]
try:
    bpy.ops.synergy.import_emg(filepath=@C3D@, channels="Biceps, Nope")
except RuntimeError as exc:
    RESULT["emg_unknown"] = str(exc)
try:
    bpy.ops.synergy.import_emg(filepath=@C3D@, channels="Biceps, Tri_long", names="biceps")
except RuntimeError as exc:
    RESULT["emg_names"] = str(exc)

# a BVH without arms: imported with a warning, its arm DoF unmapped; Solve refuses, nothing changes
RESULT["armless"] = list(bpy.ops.synergy.import_motion(filepath=@ARMLESS@))
RESULT["armless_dofs"] = {d.name: d.bone for d in s.dofs if d.name in ("shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r")}
h0 = scene_hash()
try:
    bpy.ops.synergy.solve()
    RESULT["armless_solve"] = "finished"
except RuntimeError as exc:
    RESULT["armless_solve"] = str(exc)
RESULT["armless_unchanged"] = scene_hash() == h0
"""
)


@pytest.mark.blender
def test_import_motion_and_emg_options(tmp_path):
    if not BVH.exists():
        pytest.skip("samples/throwing is not there")
    armless = tmp_path / "armless.bvh"
    armless.write_text(ARMLESS)
    # the sample's first 3 s (300 frames): the importer takes about as long per frame as it is given
    head, motion = BVH.read_text().split("MOTION", 1)
    lines = motion.strip().splitlines()
    short = tmp_path / "throwing_3s.bvh"
    short.write_text(head + "MOTION\nFrames: 300\n" + lines[1] + "\n" + "\n".join(lines[2:302]) + "\n")
    script = SCRIPT.replace("@BVH@", repr(str(short))).replace("@C3D@", repr(str(C3D)))
    r = run_blender(script.replace("@ARMLESS@", repr(str(armless))), tmp_path)
    assert r["sample"] == ["FINISHED"]
    # standing, at the subject's size (1.86 m, crown to soles in the first frame)
    assert r["height"] == pytest.approx(1.86, rel=0.05) and r["head_on_top"], r["head_z"]
    assert r["height_wrong_axis"] < 0.5 * r["height"]
    # recorded speed: 300 samples at 100 Hz (3 s) land on 24 fps frames
    assert r["frame_range"][1] - r["frame_range"][0] == pytest.approx(2.99 * 24, abs=1.0)
    assert r["file_rate"][0] == 100
    assert r["file_rate"][1][1] - r["file_rate"][1][0] == pytest.approx(299, abs=1.0)
    assert r["dofs"]["elbow_flexion_r"] and r["dofs"]["shoulder_flexion_r"] and r["dofs"]["wrist_flexion_r"]
    assert r["preset_save"] == ["FINISHED"] and r["preset_load"] == ["FINISHED"] and r["preset_restored"]
    assert "no/slashes" in r["preset_bad_name"]
    # an explicit scale is used as it is: 0.005 m per (centimetre) unit, half size
    assert r["height_scaled"] == pytest.approx(0.5 * r["height"], rel=0.02)
    assert r["emg"] == ["FINISHED"]
    assert r["channels"] == [["Biceps", "biceps"], ["Tri_long", "elbow extensor"]]
    assert "Nope" in r["emg_unknown"] and "Traceback" not in r["emg_unknown"]
    assert "1 names for 2 channels" in r["emg_names"]
    assert r["armless"] == ["FINISHED"] and set(r["armless_dofs"].values()) == {""}
    sentence = r["armless_solve"]
    assert "shoulder_flexion_r" in sentence and "DoF table" in sentence and "armless.bvh" in sentence
    assert len(sentence.strip().splitlines()) == 1 and "Traceback" not in sentence
    assert r["armless_unchanged"]
