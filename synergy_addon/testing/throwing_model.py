"""The reference model and the protocol of the generated throwing sample (GENERATED data, not a recording).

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

The protocol (:func:`protocol`): 18 throws, 6 to each distance in blocks, with
seeded variation of amplitude and timing; :func:`coefficients` and
:func:`individual_drive` give the excitation ``u = W C (+ each muscle's own drive)``.
Angles in radians, lengths in metres, forces in newtons, times in seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# the arm of the reference character (the same six muscles and three DoF) and its protocol's slots:
# LEAD_IN_S of quiet standing before the first throw and after the last, SLOT_S (wind-up, stride,
# release, follow-through, recovery) a throw
from .reference.physics import DOFS, MUSCLES
from .reference.throws import LEAD_IN_S, SLOT_S, ThrowSlot, duration_s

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
    from ..character.muscles import Muscle, MuscleSet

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


# The protocol: the seed of its variation, the distances (m) and the throws to each, their spread.
SEED = 20161
DISTANCES_M = (2.0, 4.0, 7.0)
THROWS_PER_DISTANCE = 6
GAIN_BY_DISTANCE = {2.0: 0.62, 4.0: 0.80, 7.0: 1.0}
GAIN_SPREAD = 0.07  # relative standard deviation of a throw's amplitude
TIMING_SPREAD_S = 0.020  # standard deviation of a throw's overall timing
BURST_SPREAD_S = 0.008  # extra standard deviation of each burst's time
INDIVIDUAL_LEVEL = 0.12  # peak of the muscle-specific bursts, relative to a 7 m agonist burst
TONIC_LEVEL = 0.2  # coefficient of the postural co-activation between bursts
# Coefficient bursts of one throw (time in the slot s, width s, amplitude at 7 m).
AGONIST_BURSTS = ((0.72, 0.065, 1.0),)
ANTAGONIST_BURSTS = ((0.32, 0.11, 1.0), (0.90, 0.05, 0.75))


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
