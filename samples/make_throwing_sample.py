"""Generator of the throwing sample in samples/throwing/ (GENERATED data, not a recording).

Run ``.venv/bin/python samples/make_throwing_sample.py [--out DIR] [--seed N]``;
the same seed gives the same files. See samples/throwing/README.md for what
is written and how.

The "virtual human" whose throws are recorded is a reference model that is
deliberately NOT the character the solver fits, so that synergy extraction
and the two adaptation stages have real work to do (as in the paper, where
the character is "a rough approximation of the real recorded human"):

* the project's full-body skeleton (``synergy_addon.character.skeleton``) scaled to
  1.86 m and 72 kg, simulated by ``synergy_addon.character.simulate`` (the muscle DoF
  free, the other 30 DoF driven along designed trajectories), but with
* its own muscles: other maximal forces, moment arms, optimal fibre, rest and
  tendon lengths and joint rest angles than the Holzbaur 2005 values the
  character starts from (:data:`REFERENCE_MUSCLES`);
* its own Hill curves: MuJoCo's curve family with other shape constants
  (active range 0.45 to 1.75 l_o instead of 0.5 to 1.6, passive force 1.0
  instead of 1.3 F_o at its knee, eccentric force 1.6 instead of 1.4 F_o,
  maximal shortening velocity 8 instead of 10 l_o/s);
* its own activation dynamics (eq. 6 inside the simulation: 2 ms neural,
  20 ms activation, 40 ms deactivation; the character uses 1/50/50 ms a
  posteriori);
* its own two synergies and coefficients (below), with throw-to-throw
  variation and a small muscle-specific drive outside the synergies.

The EMG envelope of a muscle is its excitation u = W C (+ its own drive); the
muscle's activation follows u through the activation dynamics, and the
forward simulation gives the three muscle-driven joint angles, so EMG and
motion are dynamically consistent. Angles in radians, lengths in metres,
forces in newtons, times in seconds.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

if str(Path(__file__).resolve().parents[1]) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# the arm of the reference character (the same six muscles and three DoF) and its protocol's slots:
# LEAD_IN_S of quiet standing before the first throw and after the last, SLOT_S (wind-up, stride,
# release, follow-through, recovery) a throw
from synergy_addon.testing.reference.physics import DOFS, MUSCLES  # noqa: E402
from synergy_addon.testing.reference.throws import LEAD_IN_S, SLOT_S, ThrowSlot, duration_s  # noqa: E402

# name, DoF, F_o (N), l_o (m), l_t (m), r (m, + flexes), l_mr / l_o, qr (deg)
REFERENCE_MUSCLES = (
    ("deltoid_anterior", DOFS[0], 2000.0, 0.115, 0.080, 0.036, 1.00, 35.0),
    ("deltoid_posterior", DOFS[0], 1100.0, 0.125, 0.055, -0.030, 0.95, 35.0),
    ("biceps", DOFS[1], 700.0, 0.125, 0.230, 0.028, 1.00, 70.0),
    ("triceps_long", DOFS[1], 980.0, 0.115, 0.170, -0.022, 1.00, 70.0),
    ("wrist_flexors", DOFS[2], 430.0, 0.070, 0.240, 0.014, 1.00, 0.0),
    ("wrist_extensors", DOFS[2], 330.0, 0.065, 0.230, -0.012, 1.05, 0.0),
)
CURVES = {"lmin": 0.45, "lmax": 1.75, "vmax": 8.0, "fpmax": 1.0, "fvmax": 1.6}
ACTIVATION = {"tau_ne": 0.002, "tau_act": 0.02, "tau_deact": 0.04}

# The reference synergies: columns are synergies, rows the muscles above.
# Synergy 0 is the agonist one (shoulder flexion, elbow extension, wrist
# flexion), synergy 1 the antagonist one, as in the paper's Figure 5.
W_TRUE = np.array(
    [
        [0.85, 0.10],
        [0.08, 0.70],
        [0.10, 0.55],
        [0.30, 0.12],
        [0.30, 0.08],
        [0.05, 0.42],
    ]
)
W_TRUE = W_TRUE / np.linalg.norm(W_TRUE, axis=0)


def reference_muscles():
    """The reference model's muscle set (``synergy_addon.character.muscles.MuscleSet``)."""
    from synergy_addon.character.muscles import Muscle, MuscleSet

    units = tuple(
        Muscle(name, dof, f_o, l_o, l_t, r, ratio * l_o, float(np.deg2rad(qr)))
        for name, dof, f_o, l_o, l_t, r, ratio, qr in REFERENCE_MUSCLES
    )
    return MuscleSet(
        units, **CURVES, **ACTIVATION, notes=("reference model of the generated throwing sample",)
    )


def ground_truth_parameters() -> list[dict]:
    """The reference muscles as plain dictionaries (for the ground-truth JSON)."""
    keys = ("name", "dof", "max_isometric_force", "optimal_fiber_length", "tendon_slack_length", "moment_arm")
    out = []
    for row in REFERENCE_MUSCLES:
        d = dict(zip(keys, row[:6]))
        d["rest_length"] = row[6] * row[3]
        d["rest_angle_deg"] = row[7]
        out.append(d)
    return out


# ======================================================================= the recording
"""Everything below turns the reference model into the files of samples/throwing/."""

SEED = 20161
HEIGHT_M = 1.86
MASS_KG = 72.0
DISTANCES_M = (2.0, 4.0, 7.0)
THROWS_PER_DISTANCE = 6
EMG_RATE_HZ = 1000.0
MOCAP_RATE_HZ = 100.0
GAIN_BY_DISTANCE = {2.0: 0.62, 4.0: 0.80, 7.0: 1.0}
GAIN_SPREAD = 0.07  # relative standard deviation of a throw's amplitude
TIMING_SPREAD_S = 0.020  # standard deviation of a throw's overall timing
BURST_SPREAD_S = 0.008  # extra standard deviation of each burst's time
INDIVIDUAL_LEVEL = 0.12  # peak of the muscle-specific bursts, relative to a 7 m agonist burst
TONIC_LEVEL = 0.2  # coefficient of the postural co-activation between bursts
# Coefficient bursts of one throw (time in the slot s, width s, amplitude at 7 m).
AGONIST_BURSTS = ((0.72, 0.065, 1.0),)
ANTAGONIST_BURSTS = ((0.32, 0.11, 1.0), (0.90, 0.05, 0.75))
# Peak raw EMG (volts at the electrode) of each muscle at excitation 1.
EMG_PEAK_V = np.array([0.62e-3, 0.45e-3, 0.55e-3, 0.50e-3, 0.38e-3, 0.33e-3])
EMG_CHANNELS = ("Delt_ant", "Delt_post", "Biceps", "Tri_long", "Wrist_flex", "Wrist_ext")
# C3D analog labels in the Vicon Nexus style (muscle.EMGn); readers take the part before the dot.
C3D_LABELS = tuple(f"{name}.EMG{k + 1}" for k, name in enumerate(EMG_CHANNELS))
REST_POSE = np.deg2rad([10.0, 20.0, 0.0])  # shoulder, elbow, wrist at quiet standing


@dataclass(frozen=True)
class Throw(ThrowSlot):
    """One throw of the protocol; ``burst_shifts_s``: each coefficient burst's extra shift (s)."""

    burst_shifts_s: tuple[float, ...]


def protocol(seed: int = SEED) -> list[Throw]:
    """The 18 throws, 6 to each distance in blocks, with seeded variation."""
    rng = np.random.default_rng(seed)
    throws = []
    n_bursts = len(AGONIST_BURSTS) + len(ANTAGONIST_BURSTS)
    for k in range(THROWS_PER_DISTANCE * len(DISTANCES_M)):
        distance = DISTANCES_M[k // THROWS_PER_DISTANCE]
        gain = GAIN_BY_DISTANCE[distance] * float(np.exp(GAIN_SPREAD * rng.standard_normal()))
        shift = float(TIMING_SPREAD_S * rng.standard_normal())
        bursts = tuple(float(b) for b in BURST_SPREAD_S * rng.standard_normal(n_bursts))
        throws.append(Throw(k, distance, gain, shift, LEAD_IN_S + k * SLOT_S, burst_shifts_s=bursts))
    return throws


def coefficients(throws: list[Throw], rate_hz: float) -> np.ndarray:
    """The reference coefficients C(t), shape (2, T): row 0 agonist, row 1 antagonist."""
    n = int(round(duration_s(throws) * rate_hz))
    t = np.arange(n) / rate_hz
    C = np.full((2, n), TONIC_LEVEL)
    for th in throws:
        shifts = iter(th.burst_shifts_s)
        for row, bursts in ((0, AGONIST_BURSTS), (1, ANTAGONIST_BURSTS)):
            for centre, width, amp in bursts:
                c = th.start_s + centre + th.shift_s + next(shifts)
                C[row] += th.gain * amp * np.exp(-0.5 * ((t - c) / width) ** 2)
    return C


def individual_drive(throws: list[Throw], rate_hz: float, seed: int = SEED) -> np.ndarray:
    """Muscle-specific excitation outside the synergies (6, T): one small burst per muscle and throw.

    Real EMG is never exactly W C; this keeps the extraction's VAF below 100%.
    """
    rng = np.random.default_rng(seed + 7)
    n = int(round(duration_s(throws) * rate_hz))
    t = np.arange(n) / rate_hz
    out = np.zeros((len(MUSCLES), n))
    for th in throws:
        centres = th.start_s + rng.uniform(0.2, 1.1, len(MUSCLES))
        amps = INDIVIDUAL_LEVEL * th.gain * rng.uniform(0.5, 1.5, len(MUSCLES))
        for d in range(len(MUSCLES)):
            out[d] += amps[d] * np.exp(-0.5 * ((t - centres[d]) / 0.06) ** 2)
    return out


def _smooth_step(x: np.ndarray) -> np.ndarray:
    """Minimum-jerk transition from 0 (x <= 0) to 1 (x >= 1)."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x * x)


def _keys(t: np.ndarray, keys: list[tuple[float, float]]) -> np.ndarray:
    """A trajectory through (time, value) keys with minimum-jerk segments; flat outside."""
    out = np.full_like(t, keys[0][1])
    for (t0, v0), (t1, v1) in zip(keys[:-1], keys[1:]):
        out += (v1 - v0) * _smooth_step((t - t0) / (t1 - t0))
    return out


# The designed DoF's keys in each throw's slot: (DoF, unit, ((time s, value, scaled), ...)), in the
# order they are summed. Values in degrees ("deg") or metres ("m"); a scaled value grows with the
# throw's gain (farther throws: bigger stride and rotation).
K = True
DESIGN_KEYS = (
    ("pelvis_tx", "m", ((0.15, 0, 0), (0.45, -0.08, K), (0.62, 0.30, K), (0.95, 0.42, K), (1.55, 0, 0))),
    ("pelvis_ty", "m", ((0.2, 0, 0), (0.45, -0.03, 0), (0.62, -0.07, K), (0.95, -0.05, 0), (1.5, 0, 0))),
    (
        "pelvis_rotation",
        "deg",
        ((0.1, 0, 0), (0.45, -35, K), (0.62, -20, K), (0.85, 25, K), (1.0, 30, K), (1.55, 0, 0)),
    ),
    ("pelvis_tilt", "deg", ((0.2, 0, 0), (0.5, -4, 0), (0.8, 6, K), (1.0, 10, K), (1.5, 0, 0))),
    (
        "lumbar_rotation",
        "deg",
        ((0.1, 0, 0), (0.5, -30, K), (0.68, -15, K), (0.85, 25, K), (1.05, 20, K), (1.55, 0, 0)),
    ),
    ("lumbar_extension", "deg", ((0.15, 0, 0), (0.55, 18, K), (0.75, 5, 0), (0.95, -25, K), (1.5, 0, 0))),
    ("lumbar_bending", "deg", ((0.2, 0, 0), (0.55, 8, 0), (0.8, -15, K), (1.0, -8, 0), (1.5, 0, 0))),
    # Stride: the left leg lifts and lands forward; the right leg pushes off.
    ("hip_flexion_l", "deg", ((0.15, 0, 0), (0.42, 45, K), (0.60, 30, K), (0.95, 25, K), (1.55, 0, 0))),
    ("knee_angle_l", "deg", ((0.15, 0, 0), (0.42, 60, K), (0.60, 15, 0), (0.95, 30, K), (1.55, 0, 0))),
    ("ankle_angle_l", "deg", ((0.2, 0, 0), (0.42, -15, 0), (0.60, 5, 0), (0.95, 10, 0), (1.5, 0, 0))),
    ("hip_flexion_r", "deg", ((0.2, 0, 0), (0.5, 10, 0), (0.78, -15, K), (1.0, -5, 0), (1.55, 0, 0))),
    ("knee_angle_r", "deg", ((0.2, 0, 0), (0.5, 25, 0), (0.78, 30, K), (1.0, 40, K), (1.55, 0, 0))),
    ("ankle_angle_r", "deg", ((0.2, 0, 0), (0.6, 10, 0), (0.8, -25, K), (1.0, -10, 0), (1.5, 0, 0))),
    ("hip_rotation_r", "deg", ((0.2, 0, 0), (0.45, -15, 0), (0.85, 20, 0), (1.5, 0, 0))),
    # Throwing arm: abducted and externally rotated while cocking, pronated after release.
    (
        "shoulder_adduction_r",
        "deg",
        ((0.1, 0, 0), (0.45, -65, K), (0.85, -75, K), (1.05, -40, 0), (1.55, 0, 0)),
    ),
    (
        "shoulder_rotation_r",
        "deg",
        ((0.1, 0, 0), (0.5, -50, K), (0.68, -65, K), (0.95, 10, 0), (1.15, 15, 0), (1.55, 0, 0)),
    ),
    ("pro_sup_r", "deg", ((0.1, 0, 0), (0.5, 20, 0), (0.8, 40, 0), (1.0, 90, K), (1.55, 0, 0))),
    ("wrist_deviation_r", "deg", ((0.2, 0, 0), (0.5, 10, 0), (0.85, -10, 0), (1.4, 0, 0))),
    # Glove arm: points at the target while cocking, then pulls down and in.
    ("shoulder_flexion_l", "deg", ((0.1, 0, 0), (0.5, 80, K), (0.75, 60, 0), (0.95, 20, 0), (1.5, 0, 0))),
    ("shoulder_adduction_l", "deg", ((0.1, 0, 0), (0.5, -30, 0), (0.75, -10, 0), (0.95, 10, 0), (1.5, 0, 0))),
    ("elbow_flexion_l", "deg", ((0.1, 0, 0), (0.5, 30, 0), (0.8, 80, 0), (1.0, 90, 0), (1.55, 0, 0))),
)
# Quiet standing posture shared by every frame (degrees): relaxed elbows.
STANDING_DEG = (("elbow_flexion_l", 15.0), ("pro_sup_l", 10.0))


def _slot_keys(keys, unit: str, k: float) -> list[tuple[float, float]]:
    """(time, value in SI) keys of one DoF in a slot whose gain factor is ``k``."""
    si = np.deg2rad if unit == "deg" else (lambda v: v)
    return [(t, si(v) * k if scaled else si(v)) for t, v, scaled in keys]


def designed_dofs(throws: list[Throw], rate_hz: float) -> dict[str, np.ndarray]:
    """The kinematically designed DoF of the whole body (radians, metres), by DoF name.

    In each slot (:data:`DESIGN_KEYS`): wind-up with the trunk turned away
    from the target (0.1 to 0.45 s), stride with the left leg landing at
    0.60 s, trunk rotation towards the target through the release (about
    0.78 s), follow-through with the trunk flexed, and recovery to quiet
    standing by the slot's end. Angles follow the skeleton's conventions
    (docs/skeleton.md).
    """
    n = int(round(duration_s(throws) * rate_hz))
    t = np.arange(n) / rate_hz
    out: dict[str, np.ndarray] = {}

    def add(name: str, value: np.ndarray) -> None:
        out[name] = out.get(name, np.zeros(n)) + value

    for th in throws:
        s = (t - th.start_s - th.shift_s) * 1.0  # time in the slot
        k = 0.6 + 0.4 * th.gain
        for name, unit, keys in DESIGN_KEYS:
            add(name, _keys(s, _slot_keys(keys, unit, k)))
    for name, deg in STANDING_DEG:
        add(name, np.full(n, np.deg2rad(deg)))
    return out


def plug_in_gait_markers(skeleton) -> list[tuple[str, str, np.ndarray]]:
    """Plug-in Gait full-body markers as (label, segment, offset in the segment frame, m).

    The offsets are those of the project's template
    ``synergy_addon/mocap/markersets/plug_in_gait_full_body.toml`` (made for 1.86 m),
    scaled to the subject's height.
    """
    from synergy_addon.mocap.markers import load_marker_set

    template = load_marker_set("plug_in_gait_full_body")
    s = skeleton.height_m / 1.86
    return [(m.name, m.segment, s * np.asarray(m.offset, dtype=float)) for m in template.markers]


def marker_positions(skeleton, q: np.ndarray, markers) -> np.ndarray:
    """Global marker positions (n_frames, n_markers, 3), metres, for coordinates q (n_dofs, n_frames)."""
    from synergy_addon.character.skeleton import segment_poses

    out = np.empty((q.shape[1], len(markers), 3))
    for f in range(q.shape[1]):
        poses = segment_poses(skeleton, q[:, f])
        for m, (_, segment, offset) in enumerate(markers):
            p, r = poses[segment]
            out[f, m] = p + r @ offset
    return out


def simulate_arm(
    throws: list[Throw], skeleton, q_design: np.ndarray, seed: int = SEED
) -> dict[str, np.ndarray]:
    """Excitations, activations and the reference model's muscle-DoF motion at the EMG rate.

    ``q_design`` (n_dofs, n_frames at the mocap rate) drives every DoF but the
    muscle ones, which start from :data:`REST_POSE` and move under the
    reference muscles.
    """
    from synergy_addon.character.simulate import Character, Simulator
    from synergy_addon.recording import JointTrajectory

    C = coefficients(throws, EMG_RATE_HZ)
    excitation = np.clip(W_TRUE @ C + individual_drive(throws, EMG_RATE_HZ, seed), 0.0, 1.0)
    motion = JointTrajectory(skeleton.dof_names, MOCAP_RATE_HZ, q_design)
    sim = Simulator(
        Character(skeleton, reference_muscles()), motion, timestep=1.0 / EMG_RATE_HZ, activation_dynamics=True
    )
    res = sim.run(activations=excitation[:, : sim.n_steps])
    q = res.muscle_q
    qd = res.qdot[[res.dof_names.index(d) for d in DOFS]]
    return {"C": C, "excitation": excitation, "q": q, "qd": qd, "activation": res.activations}


def release_times(throws: list[Throw], hand: np.ndarray, shoulder: np.ndarray, rate_hz: float) -> list[float]:
    """Ball release of each throw: the peak speed of the hand while it is above the shoulder,
    between 0.6 and 1.0 s of its slot (``hand``, ``shoulder``: marker tracks (n_frames, 3), m)."""
    speed = np.linalg.norm(np.gradient(hand, 1.0 / rate_hz, axis=0), axis=1)
    overhead = hand[:, 2] > shoulder[:, 2]
    out = []
    for th in throws:
        a = int(round((th.start_s + 0.6) * rate_hz))
        b = int(round((th.start_s + 1.0) * rate_hz))
        out.append((a + int(np.argmax(np.where(overhead[a:b], speed[a:b], 0.0)))) / rate_hz)
    return out


def _bvh_from_coordinates(skeleton, q: np.ndarray, rate_hz: float):
    """A BVH (Z up, centimetres) of the skeleton's segments playing coordinates q."""
    from synergy_addon.io.bvh import BVHFile, BVHJoint

    axis_letter = {(1.0, 0.0, 0.0): ("X", 1.0), (-1.0, 0.0, 0.0): ("X", -1.0), (0.0, 1.0, 0.0): ("Y", 1.0)}
    axis_letter |= {(0.0, -1.0, 0.0): ("Y", -1.0), (0.0, 0.0, 1.0): ("Z", 1.0), (0.0, 0.0, -1.0): ("Z", -1.0)}
    dof_index = {d.name: i for i, d in enumerate(skeleton.dofs)}
    names = [g.name for g in skeleton.segments]
    joints, columns = [], []
    col = 0
    for g in skeleton.segments:
        channels, values = [], []
        if g.parent is None:
            # pelvis_tx forward (X), pelvis_ty up (Z), pelvis_tz right (-Y), in centimetres
            for name, letter, sign in (
                ("pelvis_tx", "X", 1.0),
                ("pelvis_tz", "Y", -1.0),
                ("pelvis_ty", "Z", 1.0),
            ):
                channels.append(f"{letter}position")
                values.append(100.0 * sign * q[dof_index[name]])
        used = []
        for name in g.dofs:
            dof = skeleton.dofs[dof_index[name]]
            if dof.type != "rotation":
                continue
            letter, sign = axis_letter[tuple(float(a) for a in dof.axis)]
            used.append(letter)
            channels.append(f"{letter}rotation")
            values.append(sign * q[dof_index[name]])
        for letter in "ZXY":
            if letter not in used:
                channels.append(f"{letter}rotation")
                values.append(np.zeros(q.shape[1]))
        offset = 100.0 * np.asarray(g.offset, dtype=float)
        tip = 100.0 * np.asarray(g.tip, dtype=float)
        has_child = any(h.parent == g.name for h in skeleton.segments)
        joints.append(
            BVHJoint(
                name=g.name,
                parent=None if g.parent is None else names.index(g.parent),
                offset=offset,
                channels=channels,
                end_site=None if has_child else tip,
                first_channel=col,
            )
        )
        col += len(channels)
        columns += values
    motion = np.array(columns).T
    return BVHFile(joints=joints, frame_time_s=1.0 / rate_hz, motion=motion, length_unit_m=0.01)


def _write_emg_csv(path, channels, data: np.ndarray, rate_hz: float) -> None:
    """Raw EMG as a plain CSV: a time column (s) and one column per channel in microvolts.

    0.1 uV steps are far below the 6 uV baseline noise and keep the file small;
    the column names carry the unit (``Biceps (uV)``), which the CSV reader converts.
    """
    t = np.arange(data.shape[1]) / rate_hz
    lines = [",".join(["time"] + [f"{c} (uV)" for c in channels])]
    micro = np.round(data * 1e6, 1) + 0.0  # + 0.0 turns -0.0 into 0.0
    for h in range(data.shape[1]):
        lines.append(f"{t[h]:.3f}," + ",".join(f"{v:.1f}" for v in micro[:, h]))
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def _write_json(path, payload) -> None:
    import json

    Path(path).write_text(json.dumps(payload, indent=1, sort_keys=False) + "\n", encoding="utf-8")


def _write_table(path, header: list[str], rows: np.ndarray, fmt: str) -> None:
    lines = [",".join(header)] + [",".join(fmt % v for v in row) for row in rows]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def _coordinates(throws: list[Throw], skeleton, seed: int) -> tuple[np.ndarray, dict]:
    """All model coordinates at the mocap rate (rad / m): designed ones, then the simulated arm."""
    n_frames = int(round(duration_s(throws) * MOCAP_RATE_HZ))
    step = int(round(EMG_RATE_HZ / MOCAP_RATE_HZ))
    q = np.zeros((skeleton.n_dofs, n_frames))
    q[skeleton.dof_index("pelvis_ty")] = skeleton.standing_pelvis_height
    for name, values in designed_dofs(throws, MOCAP_RATE_HZ).items():
        q[skeleton.dof_index(name)] += values[:n_frames]
    for k, name in enumerate(DOFS):
        q[skeleton.dof_index(name)] = REST_POSE[k]
    sim = simulate_arm(throws, skeleton, q, seed)
    for k, name in enumerate(DOFS):
        values = sim["q"][k, ::step]
        q[skeleton.dof_index(name), : values.size] = values
        q[skeleton.dof_index(name), values.size :] = values[-1]
    return q, sim


def _raw_emg(excitation: np.ndarray, seed: int, ecg: bool):
    """The electrodes' raw EMG (volts) of each muscle's excitation, with its own gain."""
    from synergy_addon.testing.synthetic import raw_emg_from_envelopes

    return raw_emg_from_envelopes(
        excitation * (EMG_PEAK_V / 5e-4)[:, None],  # RMS 5e-4 V at 1
        EMG_RATE_HZ,
        EMG_RATE_HZ,
        seed=seed + 1,
        channels=list(EMG_CHANNELS),
        amplitude_v=5e-4,
        baseline_noise_v=6e-6,
        ecg_amplitude_v=6e-5 if ecg else 0.0,
        ecg_gains=[1.0, 0.7, 0.25, 0.2, 0.05, 0.05],
    )


def _events(throws: list[Throw], releases: list[float]) -> list:
    from synergy_addon.recording import Event

    events = []
    for th, rel in zip(throws, releases):
        tag = f"throw {th.index + 1:02d} ({th.distance_m:g} m)"
        events += [
            Event("Throw Start", round(th.start_s, 3), tag),
            Event("Foot Strike", round(th.start_s + th.shift_s + 0.60, 2), "Left"),
            Event("Ball Release", round(rel, 3), "Right"),
            Event("Throw End", round(th.stop_s, 3), tag),
        ]
    return events


def _truth(seed: int, throws: list[Throw], releases: list[float], excitation: np.ndarray) -> dict:
    """The content of ground_truth.json."""
    peak = excitation.max(axis=1)
    W_norm = W_TRUE / peak[:, None]
    W_norm = W_norm / np.linalg.norm(W_norm, axis=0)
    return {
        "generated": True,
        "generator": "samples/make_throwing_sample.py",
        "seed": seed,
        "subject": {"height_m": HEIGHT_M, "mass_kg": MASS_KG},
        "muscles": list(MUSCLES),
        "emg_channels": list(EMG_CHANNELS),
        "synergies": {
            "names": ["agonist", "antagonist"],
            "W": W_TRUE.round(12).tolist(),
            "W_peak_normalised": W_norm.round(12).tolist(),
            "note": "W maps coefficients to excitations (EMG envelopes); W_peak_normalised is what an "
            "extraction of envelopes normalised per muscle by their peak should find (unit columns).",
        },
        "excitation_peak": peak.round(12).tolist(),
        "emg_peak_rms_v": EMG_PEAK_V.tolist(),
        "throws": [
            {
                "index": th.index,
                "distance_m": th.distance_m,
                "gain": round(th.gain, 9),
                "timing_shift_s": round(th.shift_s, 9),
                "window_s": [round(th.start_s, 6), round(th.stop_s, 6)],
                "release_s": round(rel, 3),
            }
            for th, rel in zip(throws, releases)
        ],
        "reference_model": {
            "dofs": list(DOFS),
            "muscles": ground_truth_parameters(),
            "activation_dynamics_s": dict(ACTIVATION),
            "curves": {**CURVES, "family": "MuJoCo muscle curves (lmin, lmax, vmax in l_o/s, fpmax, fvmax)"},
            "skeleton": "synergy_addon.character.skeleton.build_skeleton(1.86, 72.0)",
            "rest_pose_deg": np.rad2deg(REST_POSE).tolist(),
        },
        "files": {
            "throwing.c3d": "markers (Plug-in Gait, 100 Hz, mm) + raw EMG analogs (1000 Hz, V) + events",
            "throwing_emg.csv": "raw EMG, 1000 Hz, microvolts",
            "throwing.mot": "all model coordinates, 100 Hz, degrees / metres",
            "throwing.bvh": "the skeleton playing the same coordinates, Z up, cm",
            "events.csv": "per-throw events",
            "ground_truth_coefficients.csv": "reference C(t), 100 Hz",
        },
    }


def generate(out_dir, seed: int = SEED, ecg: bool = True) -> dict:
    """Generate the whole sample into ``out_dir``; returns a summary (also in ground_truth.json)."""
    from synergy_addon.character.skeleton import build_skeleton
    from synergy_addon.io import write_c3d
    from synergy_addon.io.bvh import write_bvh
    from synergy_addon.io.opensim import write_mot
    from synergy_addon.recording import JointTrajectory, MarkerRecording, Recording

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    throws = protocol(seed)
    skeleton = build_skeleton(HEIGHT_M, MASS_KG)
    q, sim = _coordinates(throws, skeleton, seed)
    n_frames = q.shape[1]
    step = int(round(EMG_RATE_HZ / MOCAP_RATE_HZ))
    markers = plug_in_gait_markers(skeleton)
    positions = marker_positions(skeleton, q, markers)
    labels = [m[0] for m in markers]
    releases = release_times(
        throws, positions[:, labels.index("RFIN")], positions[:, labels.index("RSHO")], MOCAP_RATE_HZ
    )
    emg = _raw_emg(sim["excitation"][:, : n_frames * step], seed, ecg)
    events = _events(throws, releases)
    write_c3d(
        out / "throwing.c3d",
        markers=MarkerRecording(labels, MOCAP_RATE_HZ, positions),
        analogs=Recording(list(C3D_LABELS), emg.rate_hz, emg.data),
        events=events,
    )
    _write_emg_csv(out / "throwing_emg.csv", EMG_CHANNELS, emg.data, EMG_RATE_HZ)
    write_mot(out / "throwing.mot", JointTrajectory(skeleton.dof_names, MOCAP_RATE_HZ, q), in_degrees=True)
    write_bvh(out / "throwing.bvh", _bvh_from_coordinates(skeleton, q, MOCAP_RATE_HZ), precision=3)
    _write_table(
        out / "events.csv",
        ["label", "time_s", "context"],
        np.array([[e.label, f"{e.time_s:.3f}", e.context] for e in events], dtype=object),
        "%s",
    )
    C100 = sim["C"][:, : n_frames * step : step]
    _write_table(
        out / "ground_truth_coefficients.csv",
        ["time", "agonist", "antagonist"],
        np.column_stack([np.arange(n_frames) / MOCAP_RATE_HZ, C100.T]),
        "%.6g",
    )
    truth = _truth(seed, throws, releases, sim["excitation"])
    _write_json(out / "ground_truth.json", truth)
    (out / "README.md").write_text(README.format(seed=seed, duration=duration_s(throws)), encoding="utf-8")
    for path in out.iterdir():
        path.chmod(0o644)  # the atomic writers create private files; these are shipped
    return truth


README = """# Generated throwing sample (GENERATED, NOT A RECORDING)

**Everything in this folder is GENERATED by `samples/make_throwing_sample.py`
(seed {seed}). No person was recorded.** No public recording of an overhead
throw with EMG exists, so the project makes one from a reference model, the
way the paper's protocol was run (Cruz Ruiz et al. 2016, "Data collection"):
18 overhead throws, 6 each to targets at 2, 4 and 7 m (in that order), by a
virtual subject of 1.86 m and 72 kg, {duration:.1f} s in all.

Regenerate (byte-identical output for the same seed):

    .venv/bin/python samples/make_throwing_sample.py --out samples/throwing

| file | what |
|---|---|
| `throwing.c3d` | 39 Plug-in Gait full-body markers at 100 Hz (mm) on the project's skeleton, raw EMG of the 6 muscles at 1000 Hz as analog channels (`Delt_ant.EMG1` ... `Wrist_ext.EMG6`, volts) and per-throw events (`Throw Start`, `Foot Strike`, `Ball Release`, `Throw End`) |
| `throwing_emg.csv` | the same raw EMG as a plain CSV (`time` in s, channels in microvolts, as their names say) |
| `throwing.mot` | all 33 model coordinates at 100 Hz (OpenSim format, degrees / metres) |
| `throwing.bvh` | the skeleton playing the same coordinates (Z up, centimetres; bones named after the model's segments) |
| `events.csv` | the events of the C3D as a table |
| `ground_truth.json` | the generator's truth: synergies W (and W as a peak-normalised extraction should find it), per-throw amplitude and timing, release times, the reference muscles and their curves, activation dynamics |
| `ground_truth_coefficients.csv` | the reference coefficients C(t) at 100 Hz (agonist, antagonist) |

The solve config is `samples/configs/throwing.toml`.

## How it is made

The reference model is deliberately **not** the character that the solver
fits, so that extraction and fitting have real work to do:

* it moves the project's own full-body skeleton (1.86 m, 72 kg), but with its
  own muscles (other forces, moment arms, fibre, rest and tendon lengths and
  joint rest angles than the Holzbaur 2005 starting values of the character),
  its own Hill curves (MuJoCo's curve family with other constants: active
  range 0.45 to 1.75 optimal lengths, passive force 1.0 F_o at its knee,
  eccentric force 1.6 F_o, shortening velocity 8 lengths/s) and its own
  activation dynamics inside the simulation (2 ms neural, 20 ms activation,
  40 ms deactivation; the character has none but the Appendix C filter);
* its own two synergies (agonist: deltoid anterior, triceps, wrist flexors;
  antagonist: deltoid posterior, biceps, wrist extensors) whose coefficients
  make the throwing "triad" (antagonist burst to cock, agonist burst to
  accelerate, antagonist burst to brake), with amplitudes growing with
  distance, throw-to-throw variation of amplitude (7%) and timing (20 ms),
  and a small muscle-specific drive outside the synergies;
* the muscle-driven angles (shoulder, elbow and wrist flexion) come out of
  the forward simulation of this arm driven by its activations, so EMG and
  motion are dynamically consistent; the other 30 coordinates (stride with
  the left leg, pelvis and trunk rotation, trunk lean, shoulder abduction and
  rotation, pronation, the glove arm) are designed minimum-jerk trajectories;
* raw EMG = band-limited noise (20-450 Hz) modulated by each muscle's
  excitation, white baseline noise and a small ECG-like artefact strongest on
  the deltoids (`synergy_addon.testing.synthetic.raw_emg_from_envelopes`).

Known simplifications: the feet are not held on the ground (they slide a
little during the stride), the ball is not modelled, and markers sit exactly
on the segments (no soft-tissue artefact, no gaps).
"""


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "throwing"))
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--no-ecg", action="store_true", help="leave out the ECG-like artefact")
    args = parser.parse_args(argv)
    truth = generate(args.out, seed=args.seed, ecg=not args.no_ecg)
    print(f"wrote {len(truth['throws'])} generated throws to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
