"""What a solve reads: the character the config names, the EMG, the motion and the trial windows.

* :func:`read_pipeline_emg(config) -> Recording`: the channels of ``[emg.muscles]``, renamed to model muscles;
* :func:`read_pipeline_motion(config, skeleton) -> JointTrajectory`: model DoF (radians / metres),
  a marker file's hip joint centres by ``[motion] hip_joint_centre``;
* :func:`read_inputs(config, steps) -> Inputs`: all of them, checked against each other.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..config import HipJointCentre, SolveConfig, calibration_windows, check_model_names
from ..errors import ConfigError, SynergyWarning
from ..logs import get_logger
from ..recording import JointTrajectory, Recording
from .steps import Steps

log = get_logger(__name__)


def read_pipeline_emg(config: SolveConfig) -> Recording:
    """The raw EMG of the channels mapped in ``[emg.muscles]``, renamed to model muscles."""
    from ..io import read_emg

    if config.emg.file is None:
        raise ConfigError("no EMG file: set [emg] file", path=config.source, field="emg.file")
    if not config.emg.muscles:
        raise ConfigError(
            'no muscles: map model muscles to EMG channels in [emg.muscles], e.g. deltoid_anterior = "Delt_ant"',
            path=config.source,
            field="emg.muscles",
        )
    muscles = list(config.emg.muscles)
    channels = [config.emg.muscles[m] for m in muscles]
    rate = config.emg.rate_hz or None
    rec = read_emg(config.emg.file, channels=channels, rate_hz=rate, format=config.emg.format)
    return replace(rec, channels=muscles, notes=list(rec.notes))


# the motion formats that are markers: the ones whose hip joint centres a rule places
MARKER_FORMATS = ("c3d", "trc")


def hip_joint_centre_rule(config: SolveConfig) -> str | None:
    """``[motion] hip_joint_centre`` as the marker reader takes it: None for the marker set's own rule.

    A rule named for a motion that is not markers (a ``.mot`` or ``.bvh`` has no hip centre
    to place) is ignored with a :class:`SynergyWarning`.
    """
    rule, m = config.motion.hip_joint_centre, config.motion
    if rule == HipJointCentre.MARKER_SET or m.file is None:
        return None
    fmt = m.format if m.format != "auto" else Path(m.file).suffix.lower().lstrip(".")
    if fmt not in MARKER_FORMATS:
        warnings.warn(
            f"{config.source or 'config'}: [motion] hip_joint_centre = '{rule}' is ignored: the motion "
            f"{Path(m.file).name} is not markers (.c3d, .trc), so it has no hip joint centre to place",
            SynergyWarning,
            stacklevel=3,
        )
        return None
    log.info("hip joint centre rule from the config: %s", rule)
    return str(rule)


def read_pipeline_motion(config: SolveConfig, skeleton) -> JointTrajectory:
    """The recorded motion as model DoF (radians / metres), mapped by ``[motion.dofs]``.

    The one motion reader of :mod:`synergy_addon.mocap.reader` (the ``motion`` command's),
    then ``[motion.dofs]``, ``scale`` and ``offset_deg``; a marker file's hip joint centres
    by ``[motion] hip_joint_centre`` (:func:`hip_joint_centre_rule`).
    """
    from ..mocap.reader import read_configured_motion

    return read_configured_motion(
        config.motion, skeleton, source=config.source, hip_joint_centre=hip_joint_centre_rule(config)
    )


def check_windows(config: SolveConfig, emg: Recording, motion: JointTrajectory) -> list[tuple[float, float]]:
    """The trial windows; every one that is simulated (replayed, calibrated, validated) must lie in the motion."""
    t0, t1 = emg.start_time_s, emg.start_time_s + emg.duration_s
    windows = list(config.trials.windows) or [(t0, t1)]
    for i, (a, b) in enumerate(windows):
        if a < t0 - 1e-9 or b > t1 + 1e-6:
            raise ConfigError(
                f"window {i} [{a:g}, {b:g}] s lies outside the EMG recording ({t0:g} to {t1:g} s)",
                path=config.source,
                field="trials.windows",
            )
    calibrate, validate = calibration_windows(config.trials)
    off = config.trials.motion_offset_s
    m0, m1 = motion.time_s[0], motion.time_s[-1]
    roles = {config.trials.replay: "replay"}
    for i in calibrate + validate:
        roles.setdefault(i, "calibrate" if i in calibrate else "validate")
    for i, role in roles.items():
        a, b = windows[i]
        if a + off < m0 - 1e-6 or b + off > m1 + 1.0 / motion.rate_hz + 1e-6:
            raise ConfigError(
                f"window {i} [{a:g}, {b:g}] s ({role}; motion time [{a + off:g}, {b + off:g}] s) lies outside the "
                f"motion ({m0:g} to {m1:g} s); change [trials] {role} or set motion_offset_s",
                path=config.source,
                field=f"trials.{role}",
            )
    return windows


@dataclass
class Inputs:
    """The character's skeleton and muscles, the EMG, the motion and the trial windows (s)."""

    skeleton: Any
    muscles: Any
    emg: Recording
    motion: JointTrajectory
    windows: list[tuple[float, float]]


def read_inputs(config: SolveConfig, steps: Steps) -> Inputs:
    """The character the config names, the EMG, the motion and the checked windows."""
    from ..character.muscles import HOLZBAUR_2005, muscles_for
    from ..character.skeleton import build_skeleton

    skeleton = build_skeleton(config.subject.height_m, config.subject.mass_kg)
    check_model_names(config, skeleton.dof_names, list(HOLZBAUR_2005))
    muscles = muscles_for(list(config.emg.muscles)).with_initial(config.muscles)
    steps.part("read")(0.0, "reading EMG")
    emg = read_pipeline_emg(config)
    log.info(
        "EMG %s: %d muscle(s) at %g Hz, %.2f s",
        config.emg.file,
        len(emg.channels),
        emg.rate_hz,
        emg.duration_s,
    )
    steps.check()
    steps.part("read")(0.5, "reading motion")
    motion = read_pipeline_motion(config, skeleton)
    for d in muscles.dofs:
        if d not in motion.names:
            raise ConfigError(
                f"the motion has no column for the muscle-driven DoF '{d}'; map it in [motion.dofs]",
                path=config.source,
                field=f"motion.dofs.{d}",
            )
    log.info("motion %s: %d DoF (%d muscle-driven), %d frames at %g Hz", config.motion.file, len(motion.names),
             len(muscles.dofs), motion.n_frames, motion.rate_hz)  # fmt: skip
    windows = check_windows(config, emg, motion)
    log.info("%d trial window(s), replayed: %d", len(windows), config.trials.replay)
    return Inputs(skeleton, muscles, emg, motion, windows)
