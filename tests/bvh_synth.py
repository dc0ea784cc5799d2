"""Build BVH files from the skeleton's own forward kinematics (known joint angles).

Used by the BVH and motion tests: the model coordinates ``q`` give every
segment's world pose (:func:`synergy_addon.character.skeleton.segment_poses`); the BVH
bones are those segments with CMU names, in a Y-up world (BVH custom), with a
rest pose that is either the anatomical one or a T-pose (arms horizontal).
"""

from __future__ import annotations

import numpy as np

from synergy_addon.character.skeleton import Skeleton, segment_poses
from synergy_addon.io.bvh import BVHFile, BVHJoint, matrix_to_euler
from synergy_addon.mocap.motion import _swing

CMU_NAMES = {
    "pelvis": "Hips",
    "torso": "Spine1",
    "head": "Head",
    "clavicle_r": "RightShoulder",
    "humerus_r": "RightArm",
    "radius_r": "RightForeArm",
    "hand_r": "RightHand",
    "clavicle_l": "LeftShoulder",
    "humerus_l": "LeftArm",
    "radius_l": "LeftForeArm",
    "hand_l": "LeftHand",
    "femur_r": "RightUpLeg",
    "tibia_r": "RightLeg",
    "calcn_r": "RightFoot",
    "toes_r": "RightToeBase",
    "femur_l": "LeftUpLeg",
    "tibia_l": "LeftLeg",
    "calcn_l": "LeftFoot",
    "toes_l": "LeftToeBase",
}
# BVH world (Y up, Z forward, X left: the CMU convention) -> columns are the model axes forward, left, up
AXES_Y_UP = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def bvh_from_model(
    skeleton: Skeleton,
    q: np.ndarray,
    rate_hz: float = 60.0,
    t_pose: bool = False,
    order: str = "ZXY",
    names: dict[str, str] = CMU_NAMES,
) -> BVHFile:
    """A BVH of the motion ``q`` (n_dofs, n_frames) in cm; the ulna is merged into the forearm bone."""
    segs = [s for s in skeleton.segments if s.name in names]
    c = AXES_Y_UP
    # model-frame rest positions of each segment origin (anatomical rest), metres
    rest = {k: v[0] for k, v in segment_poses(skeleton, np.zeros(skeleton.n_dofs)).items()}
    frames = {s.name: np.eye(3) for s in segs}
    if t_pose:
        # arms abducted 90 deg in the rest pose: rotate the arm chain about the forward axis
        for side, sign in (("r", -1.0), ("l", 1.0)):
            rot = _swing(np.array([0.0, 0.0, -1.0]), np.array([0.0, sign, 0.0]))
            gh = rest[f"humerus_{side}"]
            for seg in (f"humerus_{side}", f"ulna_{side}", f"radius_{side}", f"hand_{side}"):
                rest[seg] = gh + rot @ (rest[seg] - gh)
                frames[seg] = rot
    joints = []
    index = {}
    for s in segs:
        parent = s.parent
        while parent is not None and parent not in names:
            parent = skeleton.segment(parent).parent
        p_idx = None if parent is None else index[parent]
        offset = rest[s.name] - (np.zeros(3) if parent is None else rest[parent])
        chans = (["Xposition", "Yposition", "Zposition"] if parent is None else []) + [
            f"{a}rotation" for a in order
        ]
        joints.append(BVHJoint(names[s.name], p_idx, c @ offset * 100.0, chans))
        index[s.name] = len(joints) - 1
    col = 0
    for j in joints:
        j.first_channel = col
        col += len(j.channels)
    for s in segs:
        if not any(t.parent == s.name for t in segs):
            joints[index[s.name]].end_site = c @ (frames[s.name] @ np.asarray(s.tip)) * 100.0
    n_f = q.shape[1]
    motion = np.zeros((n_f, col))
    for f in range(n_f):
        poses = segment_poses(skeleton, q[:, f])
        glob = {}
        for s in segs:
            p, r = poses[s.name]
            # world rotation of the bone: segment frame in BVH coords = G @ F, F = c @ frame @ c^T
            g = c @ r @ frames[s.name].T @ c.T
            glob[s.name] = g
            j = joints[index[s.name]]
            local = g if j.parent is None else glob[_name_of(joints, j.parent, names)].T @ g
            ang = matrix_to_euler(local, order)
            if j.parent is None:
                motion[f, j.first_channel : j.first_channel + 3] = c @ p * 100.0
                motion[f, j.first_channel + 3 : j.first_channel + 6] = ang
            else:
                motion[f, j.first_channel : j.first_channel + 3] = ang
    return BVHFile(joints=joints, frame_time_s=1.0 / rate_hz, motion=motion, length_unit_m=0.01)


def _name_of(joints, idx, names):
    inv = {v: k for k, v in names.items()}
    return inv[joints[idx].name]
