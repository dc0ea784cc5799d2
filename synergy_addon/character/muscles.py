"""Musculotendon units: pulley routing, Hill force and activation dynamics.

Each unit acts on one muscle-driven DoF ``q`` through a pulley of constant
radius (paper eqs 3, 10-13), with a rigid tendon and no pennation::

    l_mt = l_mtr - r (q - qr)        l_mtr = l_mr + l_t      (eqs 3, 4, 10)
    l_m  = l_mr - r (q - qr)         dl_m/dt = -r dq/dt      (eqs 12, 13)
    F    = [f_p(l~) + a f_l(l~) f_v(v~)] F_o                  (eq. 14)
    torque on q = r F                                         (eq. 5)

with ``l~ = l_m / l_o`` and ``v~ = (dl_m/dt) / (l_o v_max)`` (positive when
lengthening). The moment arm ``r`` is signed: positive for a flexor.

Curves f_l, f_v, f_p: MuJoCo's muscle model (the piecewise-quadratic,
C1-continuous curves of the MuJoCo documentation, "Muscles"), with
``lmin = 0.5``, ``lmax = 1.6``, ``vmax = 10 l_o/s``, ``fpmax = 1.3``,
``fvmax = 1.4``. They run inside MuJoCo's compiled step (a few percent of
a step) and are reproduced here in numpy (:func:`hill_force`) for checks.

Activation dynamics (eq. 6): :func:`activation_dynamics` integrates
``de/dt = (u - e)/tau_ne`` and ``da/dt = (e - a)/tau`` with ``tau = tau_act``
when ``e >= a`` and ``tau_deact`` otherwise. It depends on the excitation
only, never on the mechanical state, so the simulator integrates it for the
whole trajectory before stepping and feeds a(t) to the muscles step by step:
the same result as integrating it alongside the mechanics.

Public API:

* :class:`Muscle` (name, dof, max_isometric_force, optimal_fiber_length,
  tendon_slack_length, moment_arm, rest_length, rest_angle)
* :class:`JointPassive` (dof, damping, stiffness, spring_angle): the passive
  viscoelasticity of a muscle-driven joint (ligaments, capsule, the muscles'
  own passive damping), MuJoCo's joint ``damping``, ``stiffness`` and ``springref``
* :class:`MuscleSet` (muscles, passive joints + curve constants; ``names``, ``dofs``,
  ``on(dof)``, ``with_parameters(...)``, ``with_passive(...)``, ``passive_table()``)
* :func:`paper_arm_muscles()` (6 units on 3 DoF), :func:`muscles_for(names)`
  (any subset, e.g. 4 on 2 for an arm-lifting recording)
* :func:`fiber_length`, :func:`fiber_velocity`, :func:`hill_force`,
  :func:`joint_torque`, :func:`force_length`, :func:`force_velocity`,
  :func:`passive_force`, :func:`activation_dynamics`
* ``HOLZBAUR_2005``: the literature values used as initial parameters.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError, unknown_name_message

# Holzbaur, Murray & Delp (2005), Ann Biomed Eng 33(6):829-840, Table (the
# OpenSim/SIMM upper-extremity model): max isometric force F_o (N), optimal
# fibre length l_o (m), tendon slack length l_t (m), pennation at l_o (deg; not
# used: the paper's units have no pennation). Checked against the OpenSim
# arm26.osim (Holzbaur values: BIClong 624.3 N / 0.1157 / 0.2723 m / 0 rad,
# TRIlong 798.52 N / 0.134 / 0.143 m / 0.2094 rad) and the SIMM muscle file
# of the model (DELT1 1142.6 N / 0.0976 / 0.0930 m / 22 deg); DELT3 l_o 137 mm
# and 18 deg agree with a second, unattributed Holzbaur listing. DELT3 F_o and
# l_t, FCR and ECU are the Holzbaur table values, found in no second source.
# Moment arm r (m, signed: + flexion): a constant pulley radius read at
# mid-range from Holzbaur's moment-arm figures (no source tabulates them).
# Wrist group = FCR / ECU as in the paper.
HOLZBAUR_2005: dict[str, dict[str, float | str]] = {
    "deltoid_anterior": {
        "source": "DELT1",
        "F_o": 1142.6,
        "l_o": 0.0976,
        "l_t": 0.0930,
        "pennation_deg": 22.0,
        "r": 0.025,
    },
    "deltoid_posterior": {
        "source": "DELT3",
        "F_o": 259.9,
        "l_o": 0.1367,
        "l_t": 0.0380,
        "pennation_deg": 18.0,
        "r": -0.025,
    },
    "biceps": {
        "source": "BIClong",
        "F_o": 624.3,
        "l_o": 0.1157,
        "l_t": 0.2723,
        "pennation_deg": 0.0,
        "r": 0.040,
    },
    "triceps_long": {
        "source": "TRIlong",
        "F_o": 798.52,
        "l_o": 0.1340,
        "l_t": 0.1430,
        "pennation_deg": 12.0,
        "r": -0.022,
    },
    "wrist_flexors": {
        "source": "FCR",
        "F_o": 407.9,
        "l_o": 0.0628,
        "l_t": 0.2440,
        "pennation_deg": 3.0,
        "r": 0.015,
    },
    "wrist_extensors": {
        "source": "ECU",
        "F_o": 192.9,
        "l_o": 0.0622,
        "l_t": 0.2285,
        "pennation_deg": 4.0,
        "r": -0.007,
    },
}
DEFAULT_DOF = {
    "deltoid_anterior": "shoulder_flexion_r",
    "deltoid_posterior": "shoulder_flexion_r",
    "biceps": "elbow_flexion_r",
    "triceps_long": "elbow_flexion_r",
    "wrist_flexors": "wrist_flexion_r",
    "wrist_extensors": "wrist_flexion_r",
}
# Joint rest angles qr (rad): the fibres of both units of a pair are at their
# optimal length (l_mr = l_o) there, so the pair is strongest mid-range.
DEFAULT_REST_ANGLE = {
    "shoulder_flexion_r": np.deg2rad(45.0),
    "elbow_flexion_r": np.deg2rad(60.0),
    "wrist_flexion_r": 0.0,
}
PAPER_MUSCLES = tuple(HOLZBAUR_2005)


@dataclass(frozen=True)
class Muscle:
    """One pulley-routed musculotendon unit (SI units; angles in radians).

    ``moment_arm`` r is signed (+ for a flexor); ``rest_length`` is l_mr, the
    fibre length at the joint rest angle ``rest_angle`` qr.
    """

    name: str
    dof: str
    max_isometric_force: float
    optimal_fiber_length: float
    tendon_slack_length: float
    moment_arm: float
    rest_length: float
    rest_angle: float

    @property
    def rest_mt_length(self) -> float:
        """l_mtr = l_mr + l_t (eq. 4), metres."""
        return self.rest_length + self.tendon_slack_length


@dataclass(frozen=True)
class JointPassive:
    """Passive torque of a muscle-driven joint: ``-damping qdot - stiffness (q - spring_angle)``.

    Units: damping N m s/rad, stiffness N m/rad, spring_angle rad. The
    literature character has none (all zero); stage 2 calibrates them.
    """

    dof: str
    damping: float = 0.0
    stiffness: float = 0.0
    spring_angle: float = 0.0


@dataclass(frozen=True)
class MuscleSet:
    """The musculotendon units of a character, its passive joints and the Hill curve constants.

    ``passive`` holds at most one :class:`JointPassive` per muscle-driven DoF;
    a DoF without one has no passive torque.
    """

    muscles: tuple[Muscle, ...]
    lmin: float = 0.5
    lmax: float = 1.6
    vmax: float = 10.0
    fpmax: float = 1.3
    fvmax: float = 1.4
    tau_ne: float = 0.001
    tau_act: float = 0.050
    tau_deact: float = 0.050
    notes: tuple[str, ...] = field(default=())
    passive: tuple[JointPassive, ...] = field(default=())

    @property
    def names(self) -> list[str]:
        return [m.name for m in self.muscles]

    @property
    def dofs(self) -> list[str]:
        """Muscle-driven DoF, in first-use order."""
        out: list[str] = []
        for m in self.muscles:
            if m.dof not in out:
                out.append(m.dof)
        return out

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise InputError(unknown_name_message("muscle", name, self.names)) from None

    def on(self, dof: str) -> list[int]:
        """Indices of the muscles acting on ``dof``."""
        return [i for i, m in enumerate(self.muscles) if m.dof == dof]

    def parameter_table(self) -> dict[str, dict[str, float]]:
        """muscle -> {F_o, l_mr, r, qr} (N, m, m, rad), the parameters of eq. 7."""
        return {
            m.name: {
                "F_o": m.max_isometric_force,
                "l_mr": m.rest_length,
                "r": m.moment_arm,
                "qr": m.rest_angle,
            }
            for m in self.muscles
        }

    def joint(self, dof: str) -> JointPassive:
        """The passive properties of ``dof`` (zero when none are set)."""
        for p in self.passive:
            if p.dof == dof:
                return p
        return JointPassive(dof)

    def passive_table(self) -> dict[str, dict[str, float]]:
        """DoF -> {damping, stiffness, spring_angle} (N m s/rad, N m/rad, rad)."""
        out = {}
        for d in self.dofs:
            p = self.joint(d)
            out[d] = {"damping": p.damping, "stiffness": p.stiffness, "spring_angle": p.spring_angle}
        return out

    def activation_table(self) -> dict[str, float]:
        """The activation dynamics' time constants (s): excitation, activation, deactivation."""
        return {"tau_ne_s": self.tau_ne, "tau_act_s": self.tau_act, "tau_deact_s": self.tau_deact}

    def with_passive(
        self,
        damping: Sequence[float],
        stiffness: Sequence[float],
        spring_angle: Sequence[float],
    ) -> MuscleSet:
        """A copy with passive joint properties, one value per DoF of :attr:`dofs`."""
        joints = tuple(
            JointPassive(d, float(damping[k]), float(stiffness[k]), float(spring_angle[k]))
            for k, d in enumerate(self.dofs)
        )
        return replace(self, passive=joints)

    def with_parameters(
        self,
        max_isometric_force: Sequence[float] | None = None,
        rest_length: Sequence[float] | None = None,
        moment_arm: Sequence[float] | None = None,
        rest_angle: Sequence[float] | None = None,
    ) -> MuscleSet:
        """A copy with new per-muscle parameters (arrays of length n_muscles)."""
        out = []
        for i, m in enumerate(self.muscles):
            out.append(
                replace(
                    m,
                    max_isometric_force=float(max_isometric_force[i])
                    if max_isometric_force is not None
                    else m.max_isometric_force,
                    rest_length=float(rest_length[i]) if rest_length is not None else m.rest_length,
                    moment_arm=float(moment_arm[i]) if moment_arm is not None else m.moment_arm,
                    rest_angle=float(rest_angle[i]) if rest_angle is not None else m.rest_angle,
                )
            )
        return replace(self, muscles=tuple(out))

    def with_initial(self, values: dict[str, dict[str, float]]) -> MuscleSet:
        """A copy with user-set initial parameters, muscle -> {field: value} (N, m).

        Fields: ``max_isometric_force``, ``optimal_fiber_length``,
        ``tendon_slack_length``. The rest length l_mr follows a new optimal
        fibre length, as the literature defaults do (l_mr = l_o).
        """
        out = []
        for m in self.muscles:
            new = dict(values.get(m.name, {}))
            if "optimal_fiber_length" in new:
                new["rest_length"] = new["optimal_fiber_length"]
            out.append(replace(m, **new))
        return replace(self, muscles=tuple(out))

    def array(self, attribute: str) -> np.ndarray:
        """One attribute of every muscle as an array (n_muscles,)."""
        return np.array([getattr(m, attribute) for m in self.muscles], dtype=float)


def muscles_for(
    names: Iterable[str] = PAPER_MUSCLES,
    dofs: dict[str, str] | None = None,
    rest_angles: dict[str, float] | None = None,
) -> MuscleSet:
    """Units with Holzbaur 2005 initial parameters.

    Args:
        names: muscles among ``HOLZBAUR_2005`` (e.g. 4 of them on 2 DoF).
        dofs: muscle -> DoF, overriding ``DEFAULT_DOF``.
        rest_angles: DoF -> qr (rad), overriding ``DEFAULT_REST_ANGLE``.
    """
    dofs = {**DEFAULT_DOF, **(dofs or {})}
    rest = {**DEFAULT_REST_ANGLE, **(rest_angles or {})}
    out = []
    for name in names:
        if name not in HOLZBAUR_2005:
            raise InputError(unknown_name_message("muscle", name, list(HOLZBAUR_2005)))
        row = HOLZBAUR_2005[name]
        dof = dofs[name]
        out.append(
            Muscle(
                name=name,
                dof=dof,
                max_isometric_force=float(row["F_o"]),
                optimal_fiber_length=float(row["l_o"]),
                tendon_slack_length=float(row["l_t"]),
                moment_arm=float(row["r"]),
                rest_length=float(row["l_o"]),
                rest_angle=float(rest.get(dof, 0.0)),
            )
        )
    if not out:
        raise InputError("the muscle table is empty; name at least one muscle")
    return MuscleSet(tuple(out))


def paper_arm_muscles() -> MuscleSet:
    """The paper's six units on shoulder, elbow and wrist flexion."""
    return muscles_for(PAPER_MUSCLES)


# ---- the Hill model (eq. 14) with MuJoCo's curves ------------------------------------------


def fiber_length(muscle: Muscle, q: np.ndarray | float) -> np.ndarray:
    """l_m = l_mr - r (q - qr) (eq. 12), metres."""
    return muscle.rest_length - muscle.moment_arm * (np.asarray(q, dtype=float) - muscle.rest_angle)


def fiber_velocity(muscle: Muscle, qdot: np.ndarray | float) -> np.ndarray:
    """dl_m/dt = -r dq/dt (eq. 13), m/s (positive when lengthening)."""
    return -muscle.moment_arm * np.asarray(qdot, dtype=float)


def force_length(l_norm: np.ndarray, lmin: float = 0.5, lmax: float = 1.6) -> np.ndarray:
    """Active force-length f_l(l~): MuJoCo's four-piece quadratic bump, 1 at l~ = 1."""
    x = np.asarray(l_norm, dtype=float)
    a, b = 0.5 * (lmin + 1.0), 0.5 * (1.0 + lmax)
    out = np.zeros_like(x)
    m = (x >= lmin) & (x <= a)
    out[m] = 0.5 * ((x[m] - lmin) / (a - lmin)) ** 2
    m = (x > a) & (x <= 1.0)
    out[m] = 1.0 - 0.5 * ((1.0 - x[m]) / (1.0 - a)) ** 2
    m = (x > 1.0) & (x <= b)
    out[m] = 1.0 - 0.5 * ((x[m] - 1.0) / (b - 1.0)) ** 2
    m = (x > b) & (x <= lmax)
    out[m] = 0.5 * ((lmax - x[m]) / (lmax - b)) ** 2
    return out


def force_velocity(v_norm: np.ndarray, fvmax: float = 1.4) -> np.ndarray:
    """f_v(v~), v~ in units of l_o v_max, positive lengthening: 0 at -1, 1 at 0, fvmax eccentric."""
    v = np.asarray(v_norm, dtype=float)
    y = fvmax - 1.0
    return np.where(
        v <= -1.0,
        0.0,
        np.where(v <= 0.0, (v + 1.0) ** 2, np.where(v <= y, fvmax - (y - v) ** 2 / y, fvmax)),
    )


def passive_force(l_norm: np.ndarray, lmax: float = 1.6, fpmax: float = 1.3) -> np.ndarray:
    """Passive f_p(l~): 0 below 1, quadratic to fpmax at b = (1 + lmax)/2, then linear."""
    x = np.asarray(l_norm, dtype=float)
    b = 0.5 * (1.0 + lmax)
    return np.where(
        x <= 1.0,
        0.0,
        np.where(
            x <= b,
            fpmax * 0.5 * ((x - 1.0) / (b - 1.0)) ** 2,
            fpmax * (0.5 + (x - b) / (b - 1.0)),
        ),
    )


def hill_force(
    muscles: MuscleSet,
    index: int,
    activation: np.ndarray | float,
    q: np.ndarray | float,
    qdot: np.ndarray | float,
) -> np.ndarray:
    """Muscle force F (eq. 14), newtons (pulling, >= 0).

    Args:
        muscles: the set (for the curve constants).
        index: which muscle.
        activation: a in [0, 1].
        q, qdot: angle (rad) and angular velocity (rad/s) of the muscle's DoF.
    """
    m = muscles.muscles[index]
    l_norm = fiber_length(m, q) / m.optimal_fiber_length
    v_norm = fiber_velocity(m, qdot) / (m.optimal_fiber_length * muscles.vmax)
    fl = force_length(l_norm, muscles.lmin, muscles.lmax)
    fv = force_velocity(v_norm, muscles.fvmax)
    fp = passive_force(l_norm, muscles.lmax, muscles.fpmax)
    return (fp + np.asarray(activation, dtype=float) * fl * fv) * m.max_isometric_force


def joint_torque(muscles: MuscleSet, dof: str, activations: np.ndarray, q: float, qdot: float) -> float:
    """Total muscle torque on ``dof`` (eq. 5), N m; ``activations`` has one entry per muscle."""
    total = 0.0
    for i in muscles.on(dof):
        total += float(muscles.muscles[i].moment_arm * hill_force(muscles, i, activations[i], q, qdot))
    return total


def activation_dynamics(
    excitation: np.ndarray,
    dt: float,
    tau_ne: float = 0.001,
    tau_act: float = 0.050,
    tau_deact: float = 0.050,
    initial: float | np.ndarray | None = None,
) -> np.ndarray:
    """Activation a(t) from neural excitation u(t) by eq. 6.

    Args:
        excitation: u, shape ``(..., n_samples)`` sampled every ``dt`` seconds
            (held constant over each step).
        dt: time step, seconds.
        tau_ne, tau_act, tau_deact: time constants, seconds (tau_ne = 0 skips
            the excitation stage); ``tau_act`` and ``tau_deact`` may be arrays
            that broadcast to ``excitation.shape[:-1]`` (one per rollout of a batch).
        initial: e(0) = a(0); defaults to u(0) (a steady start).

    Each step integrates the linear stages exactly over ``dt`` with the time
    constant chosen from the sign of e - a at the step's start.
    """
    u = np.asarray(excitation, dtype=float)
    tau_act, tau_deact = np.asarray(tau_act, dtype=float), np.asarray(tau_deact, dtype=float)
    if dt <= 0 or min(tau_act.min(), tau_deact.min()) <= 0 or tau_ne < 0:
        raise InputError(f"time step and activation time constants must be positive (dt = {dt!r} s)")
    lead = u.shape[:-1]
    e0 = np.array(u[..., 0] if initial is None else np.broadcast_to(initial, lead), dtype=float)
    # Time-major rows (contiguous per step); the excitation stage is linear and runs first.
    ut = np.moveaxis(u, -1, 0).reshape(u.shape[-1], -1)
    e_start, e_mid = _excitation(ut, e0.reshape(-1), dt, tau_ne)
    ka = np.broadcast_to(np.exp(-dt / tau_act), lead).reshape(-1)
    kd = np.broadcast_to(np.exp(-dt / tau_deact), lead).reshape(-1)
    a = e0.reshape(-1).copy()
    out = np.empty_like(ut)
    k, tmp = np.empty_like(a), np.empty_like(a)
    for h in range(len(ut)):
        out[h] = a
        np.copyto(k, kd)
        np.copyto(k, ka, where=e_start[h] >= a)
        # e moves within the step; its mean over the step drives a (second-order accurate).
        np.subtract(a, e_mid[h], out=tmp)
        tmp *= k
        np.add(e_mid[h], tmp, out=a)
    return np.moveaxis(out.reshape(u.shape[-1], *lead), 0, -1)


def _excitation(ut: np.ndarray, e0: np.ndarray, dt: float, tau_ne: float) -> tuple[np.ndarray, np.ndarray]:
    """Excitation e at each step's start and its mean over the step, time-major ``(T, N)``."""
    if tau_ne == 0:
        return ut, ut  # no excitation stage: e follows u at once
    from scipy.signal import lfilter

    ke = np.exp(-dt / tau_ne)
    # e[h+1] = ke e[h] + (1 - ke) u[h], from e[0] = e0
    nxt = lfilter([1.0 - ke], [1.0, -ke], ut, axis=0, zi=(ke * e0)[None])[0]
    start = np.concatenate([e0[None], nxt[:-1]], axis=0)
    return start, 0.5 * (start + nxt)
