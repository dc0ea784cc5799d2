"""Throws of a reference arm: designed kinematics, synergy coefficients that track them, and the
recorded motion, which comes from the open-loop forward simulation of those coefficients (GENERATED).

1. The protocol: 18 throws, 6 each at 2, 4 and 7 m, one every 1.6 s after a
   0.4 s lead-in, with seeded variation of amplitude (7 %), timing (20 ms)
   and tempo (4 %).
2. Designed kinematics of each throw in the sagittal plane (minimum-jerk
   segments through keys): cocking (shoulder extension, elbow flexion,
   wrist extension: the antagonist synergy), acceleration to the release
   (shoulder flexion, elbow extension, wrist flexion: the agonist synergy),
   braking and recovery to the rest pose. Farther throws are bigger.
3. The design's scale: the largest of 1, 0.85, 0.85^2 ... 0.85^6 whose
   inverse-dynamics torques the arm's muscles give with activations below 1
   98 % of the time (:func:`static_activations`): weak arms throw smaller.
4. Coefficients C(t) in [0, 1] (2 x K at 100 Hz, held for each 10 ms step)
   chosen step by step by bounded least squares with the arm's synergies W
   fixed (:func:`_control`): the joint accelerations the arm's own dynamics
   give after one step of its activation dynamics, against the design plus a
   PD correction. Two synergies cannot follow every design exactly (they
   couple the three joints); the recorded motion is what they do, and its
   distance to the design is reported (``tracking_rms_deg``).
5. The recorded motion is the arm's RK4 simulation (1 kHz) driven by
   ``u = W C``: ``q`` is exactly what ``C`` produces (:func:`simulate` replays it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .physics import ArmDynamics

SLOT_S = 1.6
LEAD_IN_S = 0.4
DISTANCES_M = (2.0, 4.0, 7.0)
THROWS_PER_DISTANCE = 6
GAIN_BY_DISTANCE = {2.0: 0.62, 4.0: 0.80, 7.0: 1.0}
GAIN_SPREAD = 0.07
TIMING_SPREAD_S = 0.020
TEMPO_SPREAD = 0.04
CONTROL_RATE_HZ = 100.0
SIM_RATE_HZ = 1000.0
REST_DEG = (10.0, 20.0, 0.0)
# Keys of one throw: (time in the slot s, change from the rest pose at gain 1, degrees).
KEYS_DEG = (
    ((0.10, 0.0), (0.42, -20.0), (0.55, -18.0), (0.85, 40.0), (1.00, 45.0), (1.45, 0.0)),  # shoulder
    ((0.10, 0.0), (0.42, 60.0), (0.58, 65.0), (0.85, -5.0), (1.00, 0.0), (1.45, 0.0)),  # elbow
    ((0.12, 0.0), (0.42, -30.0), (0.60, -32.0), (0.86, 25.0), (1.02, 15.0), (1.45, 0.0)),  # wrist
)
# Tracking: PD correction (rad/s natural frequency, critically damped), a
# small penalty on changing C (per step), the bound of C, the coefficients at
# rest, and the weight of each DoF's acceleration error (the shoulder shows most).
TRACK_OMEGA = 12.0
SMOOTHING = 2e-3
C_MAX = 1.0
TONIC_C = 0.1
DOF_WEIGHTS = np.array([1.0, 0.6, 0.3])
# Design scale: the tonic co-activation of the static check, the activation it
# must stay below (98 % of the time), the step and the number of steps down.
TONIC = 0.04
MAX_ACTIVATION = 1.0
SCALE_STEP = 0.85
MAX_SCALE_STEPS = 6


@dataclass(frozen=True)
class ThrowSlot:
    """One throw of a protocol, in its slot (times in seconds from the start of the recording).

    A protocol's own variation of each throw (tempo, burst timing) is added by a subclass.
    """

    index: int
    distance_m: float
    gain: float
    shift_s: float
    start_s: float

    @property
    def stop_s(self) -> float:
        return self.start_s + SLOT_S


@dataclass(frozen=True)
class Throw(ThrowSlot):
    """One throw of the reference arm's protocol; ``tempo`` stretches its timing."""

    tempo: float

    @property
    def name(self) -> str:
        return f"{self.distance_m:g}m_{self.index % THROWS_PER_DISTANCE + 1}"


def protocol(rng: np.random.Generator, n_throws: int = 18) -> list[Throw]:
    """The throws, ``THROWS_PER_DISTANCE`` to each distance in blocks, with seeded variation."""
    out = []
    for k in range(n_throws):
        d = DISTANCES_M[min(k // THROWS_PER_DISTANCE, len(DISTANCES_M) - 1)]
        gain = GAIN_BY_DISTANCE[d] * float(np.exp(GAIN_SPREAD * rng.standard_normal()))
        shift = float(TIMING_SPREAD_S * rng.standard_normal())
        tempo = float(np.exp(TEMPO_SPREAD * rng.standard_normal()))
        out.append(Throw(k, d, gain, shift, LEAD_IN_S + k * SLOT_S, tempo=tempo))
    return out


def duration_s(throws: list[ThrowSlot]) -> float:
    """From the start of the recording to the end of the last throw's slot and the lead-out."""
    return throws[-1].stop_s + LEAD_IN_S


def _min_jerk(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x * x)


def designed_motion(throws: list[Throw], scale: float, rate_hz: float = SIM_RATE_HZ) -> np.ndarray:
    """Designed joint angles (3, T) in radians at ``rate_hz``; ``scale`` shrinks every excursion."""
    n = int(round(duration_s(throws) * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    q = np.tile(np.deg2rad(REST_DEG)[:, None], (1, n))
    for th in throws:
        s = (t - th.start_s - th.shift_s) / th.tempo
        for j, keys in enumerate(KEYS_DEG):
            for (t0, v0), (t1, v1) in zip(keys[:-1], keys[1:]):
                q[j] += np.deg2rad(v1 - v0) * th.gain * scale * _min_jerk((s - t0) / (t1 - t0))
    return q


def _box_lsq(H: np.ndarray, f: np.ndarray, hi: float) -> np.ndarray:
    """argmin 0.5 c'Hc - f'c over 0 <= c <= hi for 2 variables (H positive definite)."""
    c = np.linalg.solve(H, f)
    if np.all((c >= 0.0) & (c <= hi)):
        return c
    best, best_cost = None, np.inf
    for i in (0, 1):
        o = 1 - i
        for v in (0.0, hi):
            cand = np.empty(2)
            cand[i] = v
            cand[o] = np.clip((f[o] - H[o, i] * v) / H[o, o], 0.0, hi)
            cost = 0.5 * cand @ H @ cand - f @ cand
            if cost < best_cost:
                best, best_cost = cand, cost
    return best


def _control(dyn: ArmDynamics, x, c_prev, W, q_ref, dt_c: float) -> np.ndarray:
    """C for the next control step: bounded least squares with W fixed.

    Residual: the joint accelerations the arm's own dynamics give after its
    activations moved for ``dt_c`` (first-order, asymmetric) against the
    design plus a PD correction, weighted per DoF (``DOF_WEIGHTS``), plus a
    small penalty on changing C.
    """
    p = dyn.p
    q, qd, a = x[0:3], x[3:6], np.asarray(x[6:12])
    qdd_ref = (
        q_ref[2] + TRACK_OMEGA**2 * (q_ref[0] - np.asarray(q)) + 2 * TRACK_OMEGA * (q_ref[1] - np.asarray(qd))
    )
    B = np.zeros((3, 6))  # torque on each muscle's DoF per unit activation
    for m, (j, r, act, _pas) in enumerate(dyn.muscle_factors(q, qd)):
        B[j, m] = r * act
    tau0 = np.asarray(dyn.joint_torque(q, qd, [0.0] * 6))
    rising = (W @ c_prev) > a
    for _ in range(3):  # the time constant depends on whether activation rises: iterate on it
        g = 1.0 - np.exp(-dt_c / np.where(rising, p.tau_act, p.tau_deact))
        base = tau0 + B @ ((1.0 - g) * a)
        acc0 = np.asarray(dyn.acceleration(q, qd, base))
        # accelerations are linear in the torques: one solve per synergy
        A = np.column_stack(
            [np.asarray(dyn.acceleration(q, qd, base + B @ (g * W[:, i]))) - acc0 for i in (0, 1)]
        )
        A *= DOF_WEIGHTS[:, None]
        H = A.T @ A + SMOOTHING * np.eye(2)
        f = A.T @ (DOF_WEIGHTS * (qdd_ref - acc0)) + SMOOTHING * c_prev
        c = _box_lsq(H, f, C_MAX)
        now = (W @ c) > a
        if np.array_equal(now, rising):
            break
        rising = now
    return c


def simulate(dyn: ArmDynamics, U: np.ndarray, x0, sim_rate_hz: float = SIM_RATE_HZ, **tau) -> np.ndarray:
    """Open-loop simulation from excitations U (6, K) held per control step; states
    (12, K * n_sub + 1) at ``sim_rate_hz`` (a multiple of the control rate)."""
    n_sub = int(round(sim_rate_hz / CONTROL_RATE_HZ))
    dt = 1.0 / sim_rate_hz
    x = list(x0)
    out = [x]
    for k in range(U.shape[1]):
        u = [float(v) for v in U[:, k]]
        for _ in range(n_sub):
            x = dyn.step(x, u, dt, **tau)
            out.append(x)
    return np.array(out).T


def track(dyn: ArmDynamics, W: np.ndarray, q_design: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop coefficients C (2, K) following ``q_design`` (3, T at SIM_RATE_HZ) and the
    states (12, K * n_sub + 1)."""
    n_sub = int(round(SIM_RATE_HZ / CONTROL_RATE_HZ))
    dt = 1.0 / SIM_RATE_HZ
    qd_design = np.gradient(q_design, dt, axis=1)
    qdd_design = np.gradient(qd_design, dt, axis=1)
    K = (q_design.shape[1] - 1) // n_sub
    x = _rest_state(dyn, W, q_design[:, 0])
    c = np.full(2, TONIC_C)
    C = np.zeros((2, K))
    states = [x]
    for k in range(K):
        i = min((k + 1) * n_sub, q_design.shape[1] - 1)
        ref = (q_design[:, i], qd_design[:, i], qdd_design[:, i])
        c = _control(dyn, x, c, W, ref, n_sub * dt)
        C[:, k] = c
        u = [float(v) for v in W @ c]
        for _ in range(n_sub):
            x = dyn.step(x, u, dt)
            states.append(x)
    return C, np.array(states).T


def _rest_state(dyn: ArmDynamics, W: np.ndarray, q0) -> list[float]:
    """Start at the design's first pose, at rest, with the activations of a tonic C of 0.1."""
    a = W @ np.full(2, TONIC_C)
    return [float(v) for v in q0] + [0.0, 0.0, 0.0] + [float(v) for v in a]


def static_activations(dyn: ArmDynamics, q_design: np.ndarray, rate_hz: float) -> np.ndarray:
    """Activations (6, T) that give the design's inverse-dynamics torques, the fewest per DoF.

    Per DoF the flexor or the extensor (whichever the torque needs) carries
    it, on top of a tonic co-activation of ``TONIC``; values above 1 mean the
    arm is too weak for the design.
    """
    qd = np.gradient(q_design, 1.0 / rate_hz, axis=1)
    qdd = np.gradient(qd, 1.0 / rate_hz, axis=1)
    out = np.zeros((6, q_design.shape[1]))
    for h in range(q_design.shape[1]):
        q, v = q_design[:, h].tolist(), qd[:, h].tolist()
        a = [TONIC] * 6
        need = np.asarray(dyn.inverse_dynamics(q, v, qdd[:, h].tolist())) - dyn.joint_torque(q, v, a)
        for m, (j, r, act, _pas) in enumerate(dyn.muscle_factors(q, v)):
            if need[j] * r > 0.0:
                a[m] += need[j] / (r * max(act, 1e-6))
        out[:, h] = a
    return out


def feasible_scale(dyn: ArmDynamics, throws: list[Throw]) -> float:
    """The largest design scale (1, 0.85, 0.85^2...) whose static activations stay below MAX_ACTIVATION 98 % of the time."""
    scale = 1.0
    for _ in range(MAX_SCALE_STEPS):
        a = static_activations(dyn, designed_motion(throws, scale, CONTROL_RATE_HZ), CONTROL_RATE_HZ)
        if np.percentile(a, 98.0, axis=1).max() <= MAX_ACTIVATION:
            break
        scale *= SCALE_STEP
    return scale


__all__ = [
    "Throw",
    "ThrowSlot",
    "designed_motion",
    "feasible_scale",
    "protocol",
    "simulate",
    "static_activations",
    "track",
]
