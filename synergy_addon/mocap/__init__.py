"""Motion capture in: marker templates, skeleton calibration, inverse kinematics, BVH to model DoF."""
