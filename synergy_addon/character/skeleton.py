"""The full-body skeleton: segments, joints and degrees of freedom.

Global frame: metres, **Z up, X forward, Y to the subject's left** (right
handed). In the rest pose (all coordinates 0 except the pelvis height of
:meth:`Skeleton.standing_pose`) the subject stands, arms hanging, palms
forward (anatomical position), and every segment frame is parallel to the
global frame, so a Blender armature is built from the same table: a bone's
head is the segment origin (its proximal joint centre) and its tail is
``origin + segment.tip``.

Coordinates keep the sign conventions and names of OpenSim full-body models
(``pelvis_ty`` is the vertical translation, ``pelvis_tz`` the lateral one,
positive to the right), so an OpenSim ``.mot`` maps onto the model by name;
only the frame the axes are written in differs (OpenSim is Y up).

Public API:

* :func:`build_skeleton(height_m=1.86, mass_kg=72.0) -> Skeleton`
* :class:`Skeleton`: ``segments``, ``dofs``, ``segment_names``,
  ``dof_names``, ``segment(name)``, ``dof(name)``, ``dof_index(name)``,
  ``standing_pose()``, ``pose_vector(q)``, ``total_mass``
* :class:`Segment` (name, parent, offset, length, mass, com, inertia, tip,
  dofs) and :class:`Dof` (name, segment, type, axis, range_rad)
* :func:`segment_poses(skeleton, q) -> {segment: (origin (3,), rotation (3, 3))}`,
  the authoritative forward kinematics (numpy only; the MuJoCo model of
  :mod:`.mjcf` agrees with it to 1e-9 m, see tests/test_mjcf.py).
* ``MUSCLE_DOFS``: the paper's muscle-driven DoF.

Body segment inertial parameters: Dumas, Cheze & Verriest (2007), J Biomech
40(3):543-553, Table 2, male (segment lengths, mass fractions, centres of mass
and radii of gyration in percent of the segment length), lengths scaled by
``height_m / 1.750`` (the standing height of the reference chain) and masses by
``mass_kg`` (fractions renormalised to sum to 1). The table's products of
inertia (``products_pct``) are not applied: the principal axes are taken along
the segment frame, because a segment's inertia here is three principal moments
(MuJoCo ``diaginertia``); applying them needs a full tensor (MuJoCo
``fullinertia``) in :class:`Segment` and :mod:`.mjcf`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, unknown_name_message

# Unit axes of the global frame (rest pose).
_F = (1.0, 0.0, 0.0)  # forward
_L = (0.0, 1.0, 0.0)  # left
_R = (0.0, -1.0, 0.0)  # right (OpenSim's +Z)
_U = (0.0, 0.0, 1.0)  # up

MUSCLE_DOFS: tuple[str, ...] = ("shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r")

# Dumas, Cheze & Verriest (2007), J Biomech 40(3):543-553, Table 2, male:
# length (mm), mass (% body mass), COM (% length) and radii of gyration (% length)
# about X, Y, Z, in the Dumas segment frame (X anterior, Y superior, Z right;
# origin at the proximal joint centre). "products_pct" are the paper's r_xy,
# r_xz, r_yz with the sign of their square (the paper's "i" = negative), right
# side; they are listed for completeness but not applied (see the module doc).
# Lengths: head & neck CJC-head vertex, torso LJC-CJC, arm GH-EJC, forearm
# EJC-WJC, hand WJC-tip of the 3rd finger (the paper's fingertip variant, so
# that the bone reaches the fingertip), pelvis LJC-hip centres (projected),
# thigh HJC-KJC, leg KJC-AJC, foot AJC-midpoint of the 1st/5th metatarsal heads.
# Checked against two independent transcriptions of the table: kineticstoolkit
# (data/anthropometrics/dumas_2007.csv) and HuMoD (SubjectParameterEstimation.m,
# Wojtusch 2015; masses, COM, radii and products, no lengths). Where they
# differ (leg mass 4.5 % in the csv), the value shared by HuMoD and the
# table's 100.2 % total (4.8 %) is kept.
DUMAS_2007_MALE: dict[str, dict[str, tuple[float, ...] | float]] = {
    "head_neck": {
        "length_mm": 244.0,
        "mass_pct": 6.7,
        "com_pct": (-6.2, 55.5, 0.1),
        "r_pct": (31.0, 25.0, 33.0),
        "products_pct": (-9.0, -2.0, 3.0),
    },
    "torso": {
        "length_mm": 477.0,
        "mass_pct": 33.3,
        "com_pct": (-3.6, -42.0, -0.2),
        "r_pct": (27.0, 25.0, 28.0),
        "products_pct": (18.0, 2.0, -4.0),
    },
    "arm": {
        "length_mm": 271.0,
        "mass_pct": 2.4,
        "com_pct": (1.7, -45.2, -2.6),
        "r_pct": (31.0, 14.0, 32.0),
        "products_pct": (6.0, 5.0, 2.0),
    },
    "forearm": {
        "length_mm": 253.0,
        "mass_pct": 1.7,
        "com_pct": (1.0, -41.7, 1.4),
        "r_pct": (28.0, 11.0, 27.0),
        "products_pct": (3.0, 2.0, -8.0),
    },
    "hand": {
        "length_mm": 189.0,
        "mass_pct": 0.6,
        "com_pct": (3.5, -35.7, 3.2),
        "r_pct": (26.0, 16.0, 24.0),
        "products_pct": (9.0, 7.0, -8.0),
    },
    "pelvis": {
        "length_mm": 94.0,
        "mass_pct": 14.2,
        "com_pct": (2.8, -28.0, -0.6),
        "r_pct": (101.0, 106.0, 95.0),
        "products_pct": (-25.0, -12.0, -8.0),
    },
    "thigh": {
        "length_mm": 432.0,
        "mass_pct": 12.3,
        "com_pct": (-4.1, -42.9, 3.3),
        "r_pct": (29.0, 15.0, 30.0),
        "products_pct": (7.0, -2.0, -7.0),
    },
    "leg": {
        "length_mm": 433.0,
        "mass_pct": 4.8,
        "com_pct": (-4.8, -41.0, 0.7),
        "r_pct": (28.0, 10.0, 28.0),
        "products_pct": (-4.0, -2.0, 5.0),
    },
    "foot": {
        "length_mm": 183.0,
        "mass_pct": 1.2,
        "com_pct": (38.2, -15.1, 2.6),
        "r_pct": (17.0, 37.0, 36.0),
        "products_pct": (13.0, -8.0, 0.0),
    },
}
# The table's fractions add up to 100.2 %: they are renormalised so the
# segments weigh exactly the subject's mass.
DUMAS_TOTAL_PCT = sum(
    float(r["mass_pct"]) * (2 if k in ("arm", "forearm", "hand", "thigh", "leg", "foot") else 1)
    for k, r in DUMAS_2007_MALE.items()
)
# Reference standing height: ankle height + leg + thigh + pelvis + torso + head.
ANKLE_HEIGHT_MM = 70.0
REFERENCE_HEIGHT_M = (ANKLE_HEIGHT_MM + 433.0 + 432.0 + 94.0 + 477.0 + 244.0) / 1000.0


@dataclass(frozen=True)
class Dof:
    """One degree of freedom.

    Attributes:
        name: coordinate name (OpenSim style, side suffix ``_r``/``_l``).
        segment: the segment it moves (relative to its parent).
        type: ``"rotation"`` (radians) or ``"translation"`` (metres).
        axis: unit axis in the segment frame (= global frame at rest).
        range_rad: (lower, upper) joint range, radians or metres.
    """

    name: str
    segment: str
    type: str
    axis: tuple[float, float, float]
    range_rad: tuple[float, float]


@dataclass(frozen=True)
class Segment:
    """One rigid body.

    Attributes:
        name: body name.
        parent: parent segment name (None for the root).
        offset: position of this segment's joint centre (its origin) in the
            parent frame at rest, metres.
        length: segment length, metres (joint centre to joint centre).
        mass: kg (0 for welded massless frames such as the clavicles).
        com: centre of mass in the segment frame, metres.
        inertia: principal moments about the COM along the segment axes
            (x, y, z), kg m^2.
        tip: distal end in the segment frame (the bone tail), metres.
        dofs: names of the DoF of its joint, in the order they are applied.
        bsip: the Dumas segment its inertial parameters come from ("" if none).
    """

    name: str
    parent: str | None
    offset: tuple[float, float, float]
    length: float
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]
    tip: tuple[float, float, float]
    dofs: tuple[str, ...]
    bsip: str = ""


@dataclass(frozen=True)
class Skeleton:
    """The skeleton: segments (parents before children) and DoF (in order)."""

    segments: tuple[Segment, ...]
    dofs: tuple[Dof, ...]
    height_m: float
    mass_kg: float

    @property
    def segment_names(self) -> list[str]:
        return [s.name for s in self.segments]

    @property
    def dof_names(self) -> list[str]:
        return [d.name for d in self.dofs]

    @property
    def n_dofs(self) -> int:
        return len(self.dofs)

    @property
    def total_mass(self) -> float:
        return float(sum(s.mass for s in self.segments))

    def segment(self, name: str) -> Segment:
        for s in self.segments:
            if s.name == name:
                return s
        raise InputError(unknown_name_message("segment", name, self.segment_names))

    def dof(self, name: str) -> Dof:
        return self.dofs[self.dof_index(name)]

    def dof_index(self, name: str) -> int:
        for i, d in enumerate(self.dofs):
            if d.name == name:
                return i
        raise InputError(unknown_name_message("degree of freedom", name, self.dof_names))

    def standing_pose(self) -> np.ndarray:
        """Coordinates of the standing rest pose (pelvis lifted so the feet touch z = 0)."""
        q = np.zeros(self.n_dofs)
        q[self.dof_index("pelvis_ty")] = self.standing_pelvis_height
        return q

    @property
    def standing_pelvis_height(self) -> float:
        """Height of the pelvis origin (lumbar joint centre) when standing, metres."""
        s = self.height_m / REFERENCE_HEIGHT_M
        return s * (ANKLE_HEIGHT_MM + 433.0 + 432.0 + 94.0) / 1000.0

    def pose_vector(self, q: Mapping[str, float] | np.ndarray) -> np.ndarray:
        """Coordinates as an array ``(n_dofs,)``; a mapping may omit DoF (taken as 0)."""
        if isinstance(q, Mapping):
            out = np.zeros(self.n_dofs)
            for name, value in q.items():
                out[self.dof_index(name)] = float(value)
            return out
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.n_dofs,):
            raise InputError(
                f"pose has shape {arr.shape}; expected ({self.n_dofs},) in the order of dof_names"
            )
        return arr


def _bsip(key: str, side: str, scale: float, mass_kg: float, share: float = 1.0):
    """Length, mass, COM and inertia of a Dumas segment in our frame."""
    row = DUMAS_2007_MALE[key]
    length = float(row["length_mm"]) / 1000.0 * scale
    mass = float(row["mass_pct"]) / DUMAS_TOTAL_PCT * mass_kg * share
    cx, cy, cz = (c / 100.0 * length for c in row["com_pct"])
    # Dumas Z points right (lateral for right segments); our Y points left.
    lateral = -cz if side != "l" else cz
    com = (cx, lateral, cy)
    rx, ry, rz = (r / 100.0 * length for r in row["r_pct"])
    inertia = (mass * rx**2, mass * rz**2, mass * ry**2)
    return length, mass, com, inertia


def _mirror_axis(axis: tuple[float, float, float]) -> tuple[float, float, float]:
    """Axis of the left-side joint: the mirror image (a pseudovector) of the right one."""
    return (-axis[0], axis[1], -axis[2])


class _Builder:
    """Segments and DoF appended in order, each body's inertia from its Dumas row."""

    def __init__(self, scale: float, mass_kg: float) -> None:
        self.s, self.mass_kg = scale, mass_kg
        self.segments: list[Segment] = []
        self.dofs: list[Dof] = []

    def body(self, name, parent, offset, key, side="", table=(), *, share=1.0, tip=None, com_up=False):
        """A segment with Dumas' ``key`` parameters and the DoF of ``table``; the tip is straight
        down unless ``tip(length)`` says; ``com_up``: Dumas' origin is this segment's far end."""
        length, mass, com, inertia = _bsip(key, side, self.s, self.mass_kg, share=share)
        if com_up:
            com = (com[0], com[1], length + com[2])
        deg = np.pi / 180.0
        for dof, kind, axis, lo, hi in table:
            rng = (lo * deg, hi * deg) if kind == "rotation" else (lo, hi)
            self.dofs.append(Dof(dof, name, kind, tuple(float(a) for a in axis), rng))
        end = tip(length) if tip is not None else (0.0, 0.0, -length)
        names = tuple(t[0] for t in table)
        self.segments.append(Segment(name, parent, offset, length, mass, com, inertia, end, names, key))
        return self.segments[-1]

    def frame(self, name, parent, offset, length, tip) -> None:
        """A massless welded frame (clavicle, toes)."""
        zero = (0.0, 0.0, 0.0)
        self.segments.append(Segment(name, parent, offset, length, 0.0, zero, zero, tip, ()))


def _up(length: float) -> tuple[float, float, float]:
    return (0.0, 0.0, length)


def _add_trunk(b: _Builder) -> tuple[float, float]:
    """Pelvis, torso and head; returns the pelvis's and the torso's lengths."""
    # Pelvis: origin at the lumbar joint centre (Dumas' pelvis origin).
    pelvis = b.body(
        "pelvis",
        None,
        (0.0, 0.0, 0.0),
        "pelvis",
        table=[
            ("pelvis_tx", "translation", _F, -50.0, 50.0),
            ("pelvis_ty", "translation", _U, -5.0, 5.0),
            ("pelvis_tz", "translation", _R, -50.0, 50.0),
            ("pelvis_tilt", "rotation", _R, -180.0, 180.0),
            ("pelvis_list", "rotation", _F, -180.0, 180.0),
            ("pelvis_rotation", "rotation", _U, -180.0, 180.0),
        ],
    )
    # Dumas' torso origin is the cervical joint centre; ours is the lumbar one below it.
    lumbar = [
        ("lumbar_extension", "rotation", _R, -90.0, 90.0),
        ("lumbar_bending", "rotation", _F, -90.0, 90.0),
        ("lumbar_rotation", "rotation", _U, -90.0, 90.0),
    ]
    torso = b.body("torso", "pelvis", (0.0, 0.0, 0.0), "torso", table=lumbar, tip=_up, com_up=True)
    b.body("head", "torso", (0.0, 0.0, torso.length), "head_neck", tip=_up)
    return pelvis.length, torso.length


def _add_arm(b: _Builder, side: str, sign: float, torso_len: float) -> None:
    """Clavicle, humerus, ulna, radius and hand of one side."""
    s = b.s
    ax = (lambda a: a) if side == "r" else _mirror_axis
    # Clavicle: a massless frame from the sternoclavicular joint to the glenohumeral centre.
    sc = (0.03 * s, sign * 0.02 * s, torso_len - 0.03 * s)
    gh = (-0.03 * s, sign * 0.155 * s, -0.03 * s)
    b.frame(f"clavicle_{side}", "torso", sc, float(np.linalg.norm(gh)), gh)
    shoulder = [
        (f"shoulder_flexion_{side}", "rotation", ax(_R), -90.0, 180.0),
        (f"shoulder_adduction_{side}", "rotation", ax(_F), -180.0, 60.0),
        (f"shoulder_rotation_{side}", "rotation", ax(_U), -180.0, 90.0),
    ]
    arm = b.body(f"humerus_{side}", f"clavicle_{side}", gh, "arm", side, shoulder)
    # The Dumas forearm is shared equally by the ulna (elbow flexion) and the
    # radius (pronation) so that at rest their sum is the Dumas forearm exactly.
    elbow = [(f"elbow_flexion_{side}", "rotation", ax(_R), -10.0, 160.0)]
    b.body(f"ulna_{side}", f"humerus_{side}", (0.0, 0.0, -arm.length), "forearm", side, elbow, share=0.5)
    pro_sup = [(f"pro_sup_{side}", "rotation", ax(_U), -30.0, 180.0)]
    fore = b.body(f"radius_{side}", f"ulna_{side}", (0.0, 0.0, 0.0), "forearm", side, pro_sup, share=0.5)
    wrist = [
        (f"wrist_flexion_{side}", "rotation", ax(_R), -90.0, 90.0),
        (f"wrist_deviation_{side}", "rotation", ax(_F), -35.0, 45.0),
    ]
    b.body(f"hand_{side}", f"radius_{side}", (0.0, 0.0, -fore.length), "hand", side, wrist)


def _add_leg(b: _Builder, side: str, sign: float, pelvis_len: float) -> None:
    """Femur, tibia, calcaneus and toes of one side."""
    s = b.s
    ax = (lambda a: a) if side == "r" else _mirror_axis
    hip = [
        (f"hip_flexion_{side}", "rotation", ax(_R), -30.0, 120.0),
        (f"hip_adduction_{side}", "rotation", ax(_F), -50.0, 30.0),
        (f"hip_rotation_{side}", "rotation", ax(_U), -40.0, 40.0),
    ]
    thigh = b.body(f"femur_{side}", "pelvis", (0.0, sign * 0.0875 * s, -pelvis_len), "thigh", side, hip)
    knee = [(f"knee_angle_{side}", "rotation", _L, -10.0, 140.0)]
    leg = b.body(f"tibia_{side}", f"femur_{side}", (0.0, 0.0, -thigh.length), "leg", side, knee)
    ankle_h = ANKLE_HEIGHT_MM / 1000.0 * s

    def mtp(length: float) -> tuple[float, float, float]:  # the metatarsal heads
        return (float(np.sqrt(max(length**2 - ankle_h**2, 0.0))), 0.0, -ankle_h)

    ankle = [(f"ankle_angle_{side}", "rotation", _R, -40.0, 30.0)]
    foot = b.body(f"calcn_{side}", f"tibia_{side}", (0.0, 0.0, -leg.length), "foot", side, ankle, tip=mtp)
    # Toes: a massless welded frame at the metatarsal heads (Dumas' foot includes them).
    b.frame(f"toes_{side}", f"calcn_{side}", foot.tip, 0.05 * s, (0.05 * s, 0.0, 0.0))


def build_skeleton(height_m: float = 1.86, mass_kg: float = 72.0) -> Skeleton:
    """Build the 21-segment, 33-DoF skeleton scaled to a subject.

    Args:
        height_m: standing height, metres (0.5 to 2.5).
        mass_kg: body mass, kg (10 to 300).
    """
    if not (np.isfinite(height_m) and 0.5 <= height_m <= 2.5):
        raise InputError(f"subject height {height_m!r} m is outside 0.5 to 2.5 m", field="subject.height_m")
    if not (np.isfinite(mass_kg) and 10.0 <= mass_kg <= 300.0):
        raise InputError(f"subject mass {mass_kg!r} kg is outside 10 to 300 kg", field="subject.mass_kg")
    b = _Builder(height_m / REFERENCE_HEIGHT_M, mass_kg)
    pelvis_len, torso_len = _add_trunk(b)
    for side, sign in (("r", -1.0), ("l", 1.0)):
        _add_arm(b, side, sign, torso_len)
    for side, sign in (("r", -1.0), ("l", 1.0)):
        _add_leg(b, side, sign, pelvis_len)
    return Skeleton(tuple(b.segments), tuple(b.dofs), float(height_m), float(mass_kg))


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) of ``angle`` radians about the unit ``axis`` (Rodrigues)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def segment_poses(
    skeleton: Skeleton, q: Mapping[str, float] | np.ndarray
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Forward kinematics: the global origin (3,) and rotation (3, 3) of every segment.

    Args:
        skeleton: the skeleton.
        q: coordinates, radians / metres, a mapping by DoF name (missing = 0)
            or an array ``(n_dofs,)`` in the order of ``skeleton.dof_names``.

    Each joint applies its DoF in order, each about its axis in the frame left
    by the previous ones (intrinsic), translations in the parent frame; this
    is how the MuJoCo model composes its joints too.
    """
    qv = skeleton.pose_vector(q)
    index = {d.name: i for i, d in enumerate(skeleton.dofs)}
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for seg in skeleton.segments:
        if seg.parent is None:
            p, r = np.zeros(3), np.eye(3)
        else:
            pp, pr = poses[seg.parent]
            p, r = pp + pr @ np.asarray(seg.offset), pr.copy()
        for name in seg.dofs:
            dof = skeleton.dofs[index[name]]
            axis = np.asarray(dof.axis)
            if dof.type == "translation":
                p = p + r @ axis * qv[index[name]]
            else:
                r = r @ axis_rotation(axis, qv[index[name]])
        poses[seg.name] = (p, r)
    return poses
