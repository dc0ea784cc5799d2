"""Plug-in Gait's pelvis: hip joint centres from Davis' regression, the pelvis frame from ASIS / PSIS.

Vicon's Plug-in Gait does not find the hip joint centre from the movement: it
places it from the pelvis markers by the regression of Davis et al. (1991,
Hum Mov Sci 10:575-587), and it defines the pelvis frame from the markers
alone (origin at the mid-ASIS point, Y from the right to the left ASIS, X
forward towards the mid-ASIS point from the mid-PSIS point, Z up). With
``hip_joint_centre = "davis"`` (a marker set's ``[model]`` table, or
``calibrate(..., hip_joint_centre="davis")``) the calibration does the same:

* the four pelvis markers (``LASI, RASI, LPSI, RPSI``) are placed in the
  pelvis segment as measured, in Plug-in Gait's pelvis frame, so that the
  model's pelvis at zero tilt, list and rotation is Plug-in Gait's pelvis
  (the ASIS-PSIS line horizontal);
* each hip joint centre is placed from the mid-ASIS point by the regression
  (in mm, ``L`` the leg length, ``a`` half the inter-ASIS distance, marker
  radius ``r`` = 7 mm, ``theta`` = 0.5 rad, ``beta`` = 0.314 rad):
  ``C = 0.115 L - 15.3``, ASIS-trochanter distance ``d = 0.1288 L - 48.56``,
  ``x = C cos(theta) sin(beta) - (d + r) cos(beta)``,
  ``y = +-(a - C sin(theta))`` (lateral), ``z = -C cos(theta) cos(beta) - (d + r) sin(beta)``;
* the four markers, the hip centres and the pelvis scale are then held by the
  calibration (the other segments and markers are fitted as usual).

:func:`hip_centre_rule` is the calibration's choice between the rules
(:data:`HIP_CENTRE_RULES`): the one asked for, else the marker set's, else
"template" (the template's hip centres, fitted like the rest).

The leg length (Plug-in Gait's ASIS to medial malleolus, measured on the
subject) is estimated from the markers as the 95th percentile over the frames
of the distance from each ASIS to the ankle marker of its side (both sides
averaged); without ankle markers, the model's hip-to-ankle length plus 7 cm.
Units: metres in and out (the regression's constants are in mm).
"""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import InputError, SynergyWarning
from ..logs import get_logger

log = get_logger(__name__)

# the rules placing the hip joint centres: Plug-in Gait's regression, or the template's, fitted
HIP_CENTRE_RULES = ("davis", "template")
PELVIS_MARKERS = ("LASI", "RASI", "LPSI", "RPSI")
_THETA, _BETA = 0.500000178813934, 0.314000427722931  # rad, Plug-in Gait's values
MARKER_RADIUS_M = 0.007


def davis_offsets(asis_half_m: float, leg_length_m: float, marker_radius_m: float = MARKER_RADIUS_M):
    """The left hip joint centre from the mid-ASIS point in Plug-in Gait's pelvis frame (m).

    The right one has the lateral (Y) component negated.
    """
    leg_mm, r_mm = leg_length_m * 1000.0, marker_radius_m * 1000.0
    c = 0.115 * leg_mm - 15.3
    troch = 0.1288 * leg_mm - 48.56
    x = c * np.cos(_THETA) * np.sin(_BETA) - (troch + r_mm) * np.cos(_BETA)
    y = asis_half_m * 1000.0 - c * np.sin(_THETA)
    z = -c * np.cos(_THETA) * np.cos(_BETA) - (troch + r_mm) * np.sin(_BETA)
    return np.array([x, y, z]) / 1000.0


def pelvis_frames(asis_l: np.ndarray, asis_r: np.ndarray, psis_l: np.ndarray, psis_r: np.ndarray):
    """Plug-in Gait's pelvis frame per frame: origins ``(n, 3)`` (mid-ASIS) and rotations ``(n, 3, 3)``.

    The columns of each rotation are the pelvis X (forward), Y (left) and Z (up) in the lab.
    """
    origin = (asis_l + asis_r) / 2
    y = asis_l - asis_r
    y /= np.linalg.norm(y, axis=-1, keepdims=True)
    fwd = origin - (psis_l + psis_r) / 2
    x = fwd - np.sum(fwd * y, axis=-1, keepdims=True) * y
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    return origin, np.stack([x, y, np.cross(x, y)], axis=-1)


def _leg_length(pos: dict[str, np.ndarray], model) -> float:
    """Leg length (m): 95th percentile of ASIS-to-ankle-marker distances, or the model's plus 7 cm."""
    lengths = [
        np.nanpercentile(np.linalg.norm(pos[f"{s}ASI"] - pos[f"{s}ANK"], axis=1), 95)
        for s in "LR"
        if f"{s}ANK" in pos and np.isfinite(pos[f"{s}ANK"]).all(axis=1).any()
    ]
    if lengths:
        return float(np.mean(lengths))
    scaled = model.scaled_offsets()
    return float(
        sum(abs(scaled[model.body_index(b)][2]) for b in ("tibia_l", "calcn_l") if b in model.bodies) + 0.07
    )


def apply_davis_pelvis(model, marker_set, positions: np.ndarray):
    """The model and marker set with Plug-in Gait's pelvis; ``positions`` ``(n_frames, n_markers, 3)`` (m).

    ``model`` is changed in place (hip joint centres); returns the new marker set
    and a boolean mask of the markers to hold (the four pelvis markers).
    """
    names = marker_set.names
    missing = [n for n in PELVIS_MARKERS if n not in names]
    if missing or not {"femur_l", "femur_r", "pelvis"} <= set(model.bodies):
        raise InputError(
            "hip_joint_centre = 'davis' needs the markers LASI, RASI, LPSI, RPSI on the pelvis and both legs "
            f"in the model (missing: {', '.join(missing) or 'femur_l/femur_r'}); "
            "use the template's centres (--hip-joint-centre template on the command line, "
            '[motion] hip_joint_centre = "template" in a solve\'s config) or a marker set with these markers',
            field="hip_joint_centre",
        )
    pos = {n: positions[:, names.index(n)] for n in names}
    ok = np.all([np.isfinite(pos[n]).all(axis=1) for n in PELVIS_MARKERS], axis=0)
    if not ok.any():
        raise InputError("no frame has all four pelvis markers (LASI, RASI, LPSI, RPSI)", field="markers")
    origin, rot = pelvis_frames(*(pos[n][ok] for n in PELVIS_MARKERS))
    # each pelvis marker in Plug-in Gait's pelvis frame (rigid: the mean over frames)
    local = {n: np.einsum("fji,fj->fi", rot, pos[n][ok] - origin).mean(axis=0) for n in PELVIS_MARKERS}
    asis_half = float((local["LASI"][1] - local["RASI"][1]) / 2)
    hjc_l = davis_offsets(asis_half, _leg_length(pos, model))
    hjc_r = hjc_l * [1.0, -1.0, 1.0]
    # the model's pelvis keeps its origin (lumbar joint centre) and the height of the hip centres
    # below it; the mid-ASIS point sits where the regression puts it from the hip centres
    i_l, i_r, i_p = model.body_index("femur_l"), model.body_index("femur_r"), model.body_index("pelvis")
    scale = model.scales[i_p]
    hip_z = (model.offsets[i_l][2] + model.offsets[i_r][2]) / 2 * scale
    mid_asis = np.array([0.0, 0.0, hip_z]) - (hjc_l + hjc_r) / 2
    model.offsets[i_l] = (mid_asis + hjc_l) / scale
    model.offsets[i_r] = (mid_asis + hjc_r) / scale
    model.prepare()
    offsets = marker_set.offsets().copy()
    held = np.zeros(len(names), dtype=bool)
    for n in PELVIS_MARKERS:
        k = names.index(n)
        offsets[k] = mid_asis + local[n]
        held[k] = True
    return marker_set.with_offsets(offsets), held


def hip_centre_rule(model, used_set, pos, hip_joint_centre, offset_stiffness, scale_bounds, source):
    """The marker set, per-marker offset stiffness and per-segment scale bounds of the calibration.

    The rule is ``hip_joint_centre``, or when None the marker set's ``[model] hip_joint_centre``
    (default "template"). With "davis" the Plug-in Gait pelvis (:func:`apply_davis_pelvis`)
    places the pelvis markers and hip centres (``model`` changed in place), then holds them:
    stiffness 1e6 and the pelvis scale fixed. When the file cannot give it and it was not asked
    for (the marker set's choice), a warning and the template's hip centres.
    """
    hjc = hip_joint_centre or used_set.model.get("hip_joint_centre", "template")
    k_off = np.full(len(used_set.markers), float(offset_stiffness))
    lo, hi = np.full(len(model.bodies), scale_bounds[0]), np.full(len(model.bodies), scale_bounds[1])
    if hjc not in HIP_CENTRE_RULES:
        raise InputError(f"hip_joint_centre '{hjc}' must be 'davis' or 'template'", field="hip_joint_centre")
    why = (
        "given" if hip_joint_centre is not None else "the [model] table of marker set " + repr(used_set.name)
    )
    if hip_joint_centre is None and "hip_joint_centre" not in used_set.model:
        why = "the default"
    held = np.zeros(len(used_set.markers), dtype=bool)
    if hjc == "davis":
        try:
            used_set, held = apply_davis_pelvis(model, used_set, pos)
        except InputError as exc:
            if hip_joint_centre is not None:
                raise
            warnings.warn(f"{source}: {exc}; the template's hip centres are fitted", SynergyWarning, 3)
            hjc, why = "template", "the marker set asks for davis, but the file lacks pelvis markers"
    log.info("hip joint centre rule: %s (%s)", hjc, why)
    if held.any():
        k_off[held] = 1e6
        p = model.body_index("pelvis")
        lo[p], hi[p] = model.scales[p] * (1 - 1e-9), model.scales[p] * (1 + 1e-9)
    return used_set, k_off, (lo, hi)
