"""The hidden physics of a reference arm (GENERATED data, not the character's model).

A planar 3-DoF arm in the sagittal plane (shoulder, elbow and wrist flexion,
radians, 0 = hanging, + = flexion, which raises the segment forward), under
gravity, driven by 6 rigid-tendon Hill muscles with the curves of De Groote
et al. (2016, Ann Biomed Eng 44(10):2922-2936) and first-order asymmetric
activation dynamics. Written here in plain Python so that the data the
benchmark and tests use come from a model independent of the character's
(``synergy_addon.character`` and MuJoCo's muscle model are not used).

Per muscle m on its DoF j (moment arm ``r_m(q) = r0_m (1 + kappa_m sin(q - qc_m))``,
signed, + for a flexor):

    l_m(q) = l_o [1 - ((q - q_opt) - kappa (cos(q - qc) - cos(q_opt - qc))) r0 / l_o]
    v_m    = -r(q) dq/dt,   v~ = v_m / (v_max l_o),   v_max = 10 l_o/s
    F_m    = F_o [a f_L(l~) f_V(v~) + f_PE(l~)],       torque_j += r(q) F_m

and the joint's own passive torque ``-k (q - q_rest) - b dq/dt``. Activation:
``da/dt = (u - a) / tau`` with ``tau = tau_act`` when ``u > a``, else ``tau_deact``.
Units: seconds, metres, kilograms, newtons, radians.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

DOFS = ("shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r")
MUSCLES = (
    "deltoid_anterior",
    "deltoid_posterior",
    "biceps",
    "triceps_long",
    "wrist_flexors",
    "wrist_extensors",
)
MUSCLE_DOF = (0, 0, 1, 1, 2, 2)
GRAVITY = 9.81

# Holzbaur, Murray & Delp (2005) literature values the family is drawn around:
# F_o (N), l_o (m), moment arm r (m, + flexor) at mid-range (DELT1, DELT3,
# BIClong, TRIlong, FCR, ECU), the values a character built from that model starts from.
HOLZBAUR = {
    "deltoid_anterior": (1142.6, 0.0976, 0.025),
    "deltoid_posterior": (259.9, 0.1367, -0.025),
    "biceps": (624.3, 0.1157, 0.040),
    "triceps_long": (798.52, 0.1340, -0.022),
    "wrist_flexors": (407.9, 0.0628, 0.015),
    "wrist_extensors": (192.9, 0.0622, -0.007),
}
# Dumas, Cheze & Verriest (2007) male: length (mm, at 1.75 m), mass (% body
# mass, renormalised by 100.2), centre of mass (% length from the proximal
# joint) and radius of gyration about the flexion axis (% length). The
# forearm is the whole Dumas forearm; the hand reaches the fingertip.
DUMAS = {
    "arm": (271.0, 2.4, 45.2, 32.0),
    "forearm": (253.0, 1.7, 41.7, 27.0),
    "hand": (189.0, 0.6, 35.7, 24.0),
}
SUBJECT_HEIGHT_M = 1.86
SUBJECT_MASS_KG = 72.0

# Ranges of the hidden parameters (the family's contract; tests check them).
# Factors multiply the literature value; ranges are (low, high).
RANGES = {
    "moment_arm_factor": (0.6, 1.4),
    "moment_arm_kappa": (-0.3, 0.3),  # angle dependence of the moment arm (dimensionless)
    "max_isometric_force_factor": (0.4, 2.5),  # drawn log-uniformly
    "optimal_fiber_length_factor": (0.8, 1.2),
    "mass_factor": (0.75, 1.25),
    "inertia_factor": (0.75, 1.25),
    "com_factor": (0.9, 1.1),
    "tau_act_s": (0.010, 0.050),
    "tau_deact_s": (0.010, 0.080),  # drawn in [tau_act, 0.080]: deactivation is the slower
}
# Per DoF (shoulder, elbow, wrist). Damping up to 2 N m s/rad at the shoulder;
# less at the lighter joints, whose inertia is 5 and 80 times smaller (2 N m s/rad
# would give the hand a 2 ms time constant and keep it from moving at all).
DAMPING_MAX = (2.0, 1.0, 0.25)  # N m s/rad, drawn uniformly from 0
STIFFNESS_MAX = (3.0, 2.0, 0.5)  # N m/rad, drawn uniformly from 0
STIFFNESS_REST_DEG = ((-10.0, 30.0), (20.0, 70.0), (-15.0, 15.0))  # the joint's passive rest angle
OPTIMAL_ANGLE_DEG = ((0.0, 80.0), (30.0, 100.0), (-25.0, 25.0))  # angle where a muscle's fibre is at l_o

# Ligaments: a stiff passive torque outside these angles (the character's ranges less a margin).
LIGAMENT_RAD = tuple(
    (math.radians(lo), math.radians(hi)) for lo, hi in ((-60.0, 160.0), (0.0, 150.0), (-70.0, 70.0))
)
LIGAMENT_STIFFNESS = 50.0  # N m/rad

# De Groote et al. (2016) curve constants.
_FL = ((0.815, 1.055, 0.162, 0.063), (0.433, 0.717, -0.030, 0.200), (0.100, 1.000, 0.354, 0.000))
_FV = (-0.318, -8.149, -0.374, 0.886)
_KPE, _E0 = 4.0, 0.6
VMAX = 10.0  # maximal shortening velocity, optimal lengths per second
_PE_SCALE = 1.0 / (math.exp(_KPE) - 1.0)


def force_length(lt: float) -> float:
    """Active force-length f_L(l~) (dimensionless; 1 near l~ = 1)."""
    out = 0.0
    for b1, b2, b3, b4 in _FL:
        out += b1 * math.exp(-0.5 * ((lt - b2) / (b3 + b4 * lt)) ** 2)
    return out


def force_velocity(vt: float) -> float:
    """Force-velocity f_V(v~), v~ in v_max per second, + lengthening; 0 beyond v_max shortening."""
    d1, d2, d3, d4 = _FV
    return max(d1 * math.asinh(d2 * vt + d3) + d4, 0.0)


def passive_force(lt: float) -> float:
    """Passive fibre force f_PE(l~) (0 below the optimal length)."""
    if lt <= 1.0:
        return 0.0
    return (math.exp(_KPE * (lt - 1.0) / _E0) - 1.0) / (math.exp(_KPE) - 1.0)


@dataclass(frozen=True)
class ArmParameters:
    """The hidden parameters of one reference arm (SI units, radians; tuples per DoF or per muscle)."""

    length: tuple[float, ...]  # segment lengths (m): arm, forearm, hand
    mass: tuple[float, ...]  # kg
    com: tuple[float, ...]  # distance of the centre of mass from the proximal joint (m)
    inertia: tuple[float, ...]  # about the centre of mass, flexion axis (kg m^2)
    damping: tuple[float, ...]  # N m s/rad
    stiffness: tuple[float, ...]  # N m/rad
    stiffness_rest: tuple[float, ...]  # rad
    max_isometric_force: tuple[float, ...]  # N
    optimal_fiber_length: tuple[float, ...]  # m
    moment_arm: tuple[float, ...]  # r0 (m, signed)
    moment_arm_kappa: tuple[float, ...]
    moment_arm_centre: tuple[float, ...]  # qc (rad)
    optimal_angle: tuple[float, ...]  # q_opt (rad)
    tau_act: float  # s
    tau_deact: float  # s

    def as_dict(self) -> dict:
        return asdict(self)


def literature_segments() -> tuple[list[float], list[float], list[float], list[float]]:
    """Dumas lengths, masses, COM distances and COM inertias of the subject (m, kg, m, kg m^2)."""
    s = SUBJECT_HEIGHT_M / 1.75
    out: tuple[list[float], ...] = ([], [], [], [])
    for length_mm, mass_pct, com_pct, r_pct in DUMAS.values():
        length = length_mm / 1000.0 * s
        mass = SUBJECT_MASS_KG * mass_pct / 100.2
        out[0].append(length)
        out[1].append(mass)
        out[2].append(com_pct / 100.0 * length)
        out[3].append(mass * (r_pct / 100.0 * length) ** 2)
    return out  # type: ignore[return-value]


def draw_parameters(rng: np.random.Generator) -> ArmParameters:
    """One arm's hidden parameters, every one drawn inside :data:`RANGES` and the per-DoF maxima."""
    R = RANGES
    length, mass, com, inertia = literature_segments()
    u = rng.uniform
    mass_f = u(*R["mass_factor"], 3)
    seg = {
        "length": tuple(length),
        "mass": tuple(float(m * f) for m, f in zip(mass, mass_f)),
        "com": tuple(float(c * u(*R["com_factor"])) for c in com),
        # inertia scales with mass and, independently, with the mass distribution
        "inertia": tuple(float(i * f * u(*R["inertia_factor"])) for i, f in zip(inertia, mass_f)),
        "damping": tuple(float(u(0.0, b)) for b in DAMPING_MAX),
        "stiffness": tuple(float(u(0.0, k)) for k in STIFFNESS_MAX),
        "stiffness_rest": tuple(float(np.deg2rad(u(*r))) for r in STIFFNESS_REST_DEG),
    }
    lo, hi = np.log(R["max_isometric_force_factor"])
    f_o, l_o, r0, kappa, qc, q_opt = [], [], [], [], [], []
    for name, dof in zip(MUSCLES, MUSCLE_DOF):
        F, L, r = HOLZBAUR[name]
        f_o.append(float(F * np.exp(u(lo, hi))))
        l_o.append(float(L * u(*R["optimal_fiber_length_factor"])))
        r0.append(float(r * u(*R["moment_arm_factor"])))
        kappa.append(float(u(*R["moment_arm_kappa"])))
        qc.append(float(np.deg2rad(u(*OPTIMAL_ANGLE_DEG[dof]))))
        q_opt.append(float(np.deg2rad(u(*OPTIMAL_ANGLE_DEG[dof]))))
    tau_act = float(u(*R["tau_act_s"]))
    tau_deact = float(u(tau_act, R["tau_deact_s"][1]))
    return ArmParameters(
        **seg,
        max_isometric_force=tuple(f_o),
        optimal_fiber_length=tuple(l_o),
        moment_arm=tuple(r0),
        moment_arm_kappa=tuple(kappa),
        moment_arm_centre=tuple(qc),
        optimal_angle=tuple(q_opt),
        tau_act=tau_act,
        tau_deact=tau_deact,
    )


class ArmDynamics:
    """Forward and inverse dynamics of one :class:`ArmParameters` (plain floats, for speed).

    The equations are written in absolute segment angles ``phi`` (phi_1 = q_1,
    phi_2 = q_1 + q_2, phi_3 = q_1 + q_2 + q_3), where the planar chain's mass
    matrix is ``D_ij cos(phi_i - phi_j) + I_i delta_ij``.
    """

    def __init__(self, p: ArmParameters):
        self.p = p
        (L1, L2, _), (m1, m2, m3), (c1, c2, c3) = p.length, p.mass, p.com
        self.D = (
            (m1 * c1 * c1 + (m2 + m3) * L1 * L1, m2 * L1 * c2 + m3 * L1 * L2, m3 * L1 * c3),
            (m2 * L1 * c2 + m3 * L1 * L2, m2 * c2 * c2 + m3 * L2 * L2, m3 * L2 * c3),
            (m3 * L1 * c3, m3 * L2 * c3, m3 * c3 * c3),
        )
        self.E = (m1 * c1 + (m2 + m3) * L1, m2 * c2 + m3 * L2, m3 * c3)
        self._muscles = [
            (j, F, L, r0, kap, qc, qo, math.cos(qo - qc))
            for j, F, L, r0, kap, qc, qo in zip(
                MUSCLE_DOF,
                p.max_isometric_force,
                p.optimal_fiber_length,
                p.moment_arm,
                p.moment_arm_kappa,
                p.moment_arm_centre,
                p.optimal_angle,
            )
        ]

    def muscle_factors(self, q, qd) -> list[tuple[int, float, float, float]]:
        """Per muscle (DoF, moment arm m, active force at a = 1 N, passive force N).

        The curves are written out here (the same as :func:`force_length`,
        :func:`force_velocity`, :func:`passive_force`): this runs four times per step.
        """
        exp, sin, cos, asinh = math.exp, math.sin, math.cos, math.asinh
        (b11, b21, b31, b41), (b12, b22, b32, b42), (b13, b23, b33, b43) = _FL
        d1, d2, d3, d4 = _FV
        out = []
        for j, F, L, r0, kap, qc, qo, cos0 in self._muscles:
            x = q[j]
            r = r0 * (1.0 + kap * sin(x - qc))
            lt = 1.0 - r0 * ((x - qo) - kap * (cos(x - qc) - cos0)) / L
            lt = lt if lt > 0.2 else 0.2
            fl = (
                b11 * exp(-0.5 * ((lt - b21) / (b31 + b41 * lt)) ** 2)
                + b12 * exp(-0.5 * ((lt - b22) / (b32 + b42 * lt)) ** 2)
                + b13 * exp(-0.5 * ((lt - b23) / (b33 + b43 * lt)) ** 2)
            )
            fv = d1 * asinh(d2 * (-r * qd[j] / (VMAX * L)) + d3) + d4
            fp = (exp(_KPE * (lt - 1.0) / _E0) - 1.0) * _PE_SCALE if lt > 1.0 else 0.0
            out.append((j, r, F * fl * (fv if fv > 0.0 else 0.0), F * fp))
        return out

    def joint_torque(self, q, qd, a) -> list[float]:
        """Muscle plus passive joint torque per DoF (N m) at activations ``a``."""
        p = self.p
        tau = [-p.stiffness[j] * (q[j] - p.stiffness_rest[j]) - p.damping[j] * qd[j] for j in range(3)]
        for j, (lo, hi) in enumerate(LIGAMENT_RAD):  # ligaments stop the joint before the anatomical limit
            if q[j] < lo:
                tau[j] += LIGAMENT_STIFFNESS * (lo - q[j])
            elif q[j] > hi:
                tau[j] -= LIGAMENT_STIFFNESS * (q[j] - hi)
        for (j, r, act, pas), am in zip(self.muscle_factors(q, qd), a):
            tau[j] += r * (am * act + pas)
        return tau

    def mass_and_bias(self, q, qd):
        """Mass matrix and bias (Coriolis + gravity) in absolute angles; returns (M, h)."""
        p1 = q[0]
        p2 = p1 + q[1]
        p3 = p2 + q[2]
        w1 = qd[0]
        w2 = w1 + qd[1]
        w3 = w2 + qd[2]
        (D11, D12, D13), (_, D22, D23), (_, _, D33) = self.D
        E1, E2, E3 = self.E
        I1, I2, I3 = self.p.inertia
        c12, c13, c23 = math.cos(p1 - p2), math.cos(p1 - p3), math.cos(p2 - p3)
        s12, s13, s23 = math.sin(p1 - p2), math.sin(p1 - p3), math.sin(p2 - p3)
        M12, M13, M23 = D12 * c12, D13 * c13, D23 * c23
        M = [[D11 + I1, M12, M13], [M12, D22 + I2, M23], [M13, M23, D33 + I3]]
        h = [
            D12 * s12 * w2 * w2 + D13 * s13 * w3 * w3 + GRAVITY * E1 * math.sin(p1),
            -D12 * s12 * w1 * w1 + D23 * s23 * w3 * w3 + GRAVITY * E2 * math.sin(p2),
            -D13 * s13 * w1 * w1 - D23 * s23 * w2 * w2 + GRAVITY * E3 * math.sin(p3),
        ]
        return M, h

    def acceleration(self, q, qd, tau) -> list[float]:
        """Joint accelerations (rad/s^2) under joint torques ``tau`` (N m)."""
        M, h = self.mass_and_bias(q, qd)
        Q = (tau[0] - tau[1] - h[0], tau[1] - tau[2] - h[1], tau[2] - h[2])
        f = _solve3(M, Q)
        return [f[0], f[1] - f[0], f[2] - f[1]]

    def inverse_dynamics(self, q, qd, qdd) -> list[float]:
        """Joint torques (N m) that give accelerations ``qdd`` at state (q, qd)."""
        M, h = self.mass_and_bias(q, qd)
        f = (qdd[0], qdd[0] + qdd[1], qdd[0] + qdd[1] + qdd[2])
        Q = [sum(M[i][k] * f[k] for k in range(3)) + h[i] for i in range(3)]
        t3 = Q[2]
        t2 = Q[1] + t3
        return [Q[0] + t2, t2, t3]

    def derivative(self, x, u, tau_act: float, tau_deact: float) -> list[float]:
        """d/dt of the state x = (q 3, qd 3, a 6) under excitations u (6)."""
        q, qd, a = x[0:3], x[3:6], x[6:12]
        qdd = self.acceleration(q, qd, self.joint_torque(q, qd, a))
        return [*qd, *qdd, *[(ui - ai) / (tau_act if ui > ai else tau_deact) for ui, ai in zip(u, a)]]

    def step(
        self, x, u, dt: float, tau_act: float | None = None, tau_deact: float | None = None
    ) -> list[float]:
        """One classical Runge-Kutta step of ``dt`` seconds with excitations u held."""
        ta = self.p.tau_act if tau_act is None else tau_act
        td = self.p.tau_deact if tau_deact is None else tau_deact
        k1 = self.derivative(x, u, ta, td)
        k2 = self.derivative([xi + 0.5 * dt * ki for xi, ki in zip(x, k1)], u, ta, td)
        k3 = self.derivative([xi + 0.5 * dt * ki for xi, ki in zip(x, k2)], u, ta, td)
        k4 = self.derivative([xi + dt * ki for xi, ki in zip(x, k3)], u, ta, td)
        return [xi + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]


def _solve3(M, b) -> tuple[float, float, float]:
    """Solve a 3x3 system by Cramer's rule (the mass matrix is well conditioned)."""
    (a, b_, c), (d, e, f), (g, h, i) = M
    det = a * (e * i - f * h) - b_ * (d * i - f * g) + c * (d * h - e * g)
    x = (b[0] * (e * i - f * h) - b_ * (b[1] * i - f * b[2]) + c * (b[1] * h - e * b[2])) / det
    y = (a * (b[1] * i - f * b[2]) - b[0] * (d * i - f * g) + c * (d * b[2] - b[1] * g)) / det
    z = (a * (e * b[2] - b[1] * h) - b_ * (d * b[2] - b[1] * g) + b[0] * (d * h - e * g)) / det
    return x, y, z


def parameter_violations(p: ArmParameters) -> list[str]:
    """Sentences naming every hidden parameter of ``p`` outside the family's stated ranges (none: [])."""
    R = RANGES
    length, mass, com, inertia = literature_segments()
    checks: list[tuple[str, float, tuple[float, float]]] = []
    for k, name in enumerate(MUSCLES):
        F, L, r = HOLZBAUR[name]
        checks += [
            (
                f"{name} max_isometric_force factor",
                p.max_isometric_force[k] / F,
                R["max_isometric_force_factor"],
            ),
            (
                f"{name} optimal_fiber_length factor",
                p.optimal_fiber_length[k] / L,
                R["optimal_fiber_length_factor"],
            ),
            (f"{name} moment_arm factor", p.moment_arm[k] / r, R["moment_arm_factor"]),
            (f"{name} moment_arm_kappa", p.moment_arm_kappa[k], R["moment_arm_kappa"]),
        ]
    for j in range(3):
        mf = p.mass[j] / mass[j]
        checks += [
            (f"segment {j} mass factor", mf, R["mass_factor"]),
            (
                f"segment {j} inertia factor (beyond the mass)",
                p.inertia[j] / inertia[j] / mf,
                R["inertia_factor"],
            ),
            (f"segment {j} com factor", p.com[j] / com[j], R["com_factor"]),
            (f"DoF {j} damping", p.damping[j], (0.0, DAMPING_MAX[j])),
            (f"DoF {j} stiffness", p.stiffness[j], (0.0, STIFFNESS_MAX[j])),
        ]
    checks += [
        ("tau_act_s", p.tau_act, R["tau_act_s"]),
        ("tau_deact_s", p.tau_deact, (p.tau_act, R["tau_deact_s"][1])),
    ]
    eps = 1e-12
    return [
        f"{n} = {v:.6g} outside [{lo:g}, {hi:g}]"
        for n, v, (lo, hi) in checks
        if not lo - eps <= v <= hi + eps
    ]
