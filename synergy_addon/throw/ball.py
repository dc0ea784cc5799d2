"""The ball: a body of the character's MuJoCo model, held in the hand, then free flight.

The ball is a free body added to the character's MJCF with ``mujoco.MjSpec``
and held by a stiff weld equality constraint (``ball_grip``) to the hand at
the fingers, so that its mass loads the arm while it is held. Releasing it
deactivates the constraint; from then on only gravity (and optionally air
drag) acts on it: the character model has contacts disabled.

Flight after release is integrated with MuJoCo's own scheme for a free body
(semi-implicit Euler at the model's time step: ``v += dt a``, ``x += dt v``)
by :func:`flight`, vectorised over many release states. Without drag it has
a closed form, quadratic in the step count, which the search uses to get a
smooth landing point; tests/test_throw.py checks it against MuJoCo stepping
the released ball.

Air drag, off by default (``drag_coefficient = 0``), is quadratic:
``F = -1/2 rho C_d (pi r^2) |v| v`` (a smooth sphere has C_d ~ 0.47 at the
Reynolds numbers of a throw, ~1e5). A 0.15 kg ball of 3.7 cm radius thrown at
10 m/s loses about 3 % of its range to it. When on, MuJoCo's part of the
flight gets the same force through ``xfrc_applied``.

Public API:

* :class:`BallSpec` (mass_kg, radius_m, drag_coefficient, air_density_kg_m3, hand)
* :func:`add_ball(xml, ball, grip_offset) -> (MjModel, str)`: the model with the ball and its grip
* :func:`flight(pos, vel, dt, ball, plane_z, ...) -> Flight`: the flight of B balls
  until they come down to ``plane_z`` (ball centre), metres and seconds
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY = np.array([0.0, 0.0, -9.81])  # the character model's gravity, m/s^2
BALL_BODY = "ball"
BALL_JOINT = "ball_free"
GRIP = "ball_grip"


@dataclass(frozen=True)
class BallSpec:
    """The thrown ball (SI units).

    Attributes:
        mass_kg: mass (a baseball: 0.145 kg).
        radius_m: radius (a baseball: 3.7 cm).
        drag_coefficient: C_d of the quadratic air drag; 0 turns drag off.
        air_density_kg_m3: air density for the drag.
        hand: the model segment holding the ball.
    """

    mass_kg: float = 0.15
    radius_m: float = 0.037
    drag_coefficient: float = 0.0
    air_density_kg_m3: float = 1.204
    hand: str = "hand_r"

    @property
    def drag_factor(self) -> float:
        """k of the drag acceleration ``-k |v| v``, 1/m."""
        area = np.pi * self.radius_m**2
        return 0.5 * self.air_density_kg_m3 * self.drag_coefficient * area / self.mass_kg


def add_ball(xml: str, ball: BallSpec, grip_offset: np.ndarray):
    """The character's MJCF with the ball (free body) welded to ``ball.hand``.

    ``grip_offset`` is the ball centre in the hand's frame, metres. The ball is
    the last body, so the character's qpos/qvel come first, unchanged.
    Returns ``(model, xml)``: the compiled ``mujoco.MjModel`` and its MJCF text.
    """
    import mujoco

    spec = mujoco.MjSpec.from_string(xml)
    body = spec.worldbody.add_body(name=BALL_BODY, pos=[0.0, 0.0, 0.0])
    body.explicitinertial = True
    body.mass = ball.mass_kg
    # a solid sphere (the model does not take inertia from geoms)
    body.inertia = [0.4 * ball.mass_kg * ball.radius_m**2] * 3
    # the inertial frame at the centre, set explicitly: to_xml writes the <inertial> only then,
    # and the written model.xml must load on its own (the model takes no inertia from geoms)
    body.ipos, body.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    body.add_freejoint(name=BALL_JOINT)
    body.add_geom(
        name="ball_geom",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[ball.radius_m, 0.0, 0.0],
        rgba=[0.95, 0.95, 0.9, 1.0],
        contype=0,
        conaffinity=0,
        mass=0.0,
    )
    eq = spec.add_equality(name=GRIP)
    eq.type = mujoco.mjtEq.mjEQ_WELD
    eq.objtype = mujoco.mjtObj.mjOBJ_BODY
    eq.name1 = ball.hand
    eq.name2 = BALL_BODY
    # anchor (3), pose of the ball in the hand frame (3 + quaternion 4), torque scale
    eq.data[:11] = [0.0, 0.0, 0.0, *np.asarray(grip_offset, float), 1.0, 0.0, 0.0, 0.0, 1.0]
    # stiff grip: 5 ms time constant (at least twice the 1 ms step, as MuJoCo requires)
    eq.solref = [0.005, 1.0]
    model = spec.compile()
    # written after compiling: the spec then exports the explicit inertial
    return model, spec.to_xml()


@dataclass
class Flight:
    """Flights of B balls (metres, seconds).

    ``landed`` (B,) is True where the ball came down through ``plane_z``;
    there ``landing`` (B, 3) is the ball centre at that moment and
    ``time_s`` (B,) the time after release. Elsewhere ``landing`` is the
    highest point of the flight and ``time_s`` its time (the target was out
    of reach upwards). ``apex_z`` (B,) is the highest centre height.
    """

    landing: np.ndarray
    time_s: np.ndarray
    landed: np.ndarray
    apex_z: np.ndarray


def flight(
    pos: np.ndarray,
    vel: np.ndarray,
    dt: float,
    ball: BallSpec,
    plane_z: float,
    max_time_s: float = 6.0,
) -> Flight:
    """Flights from release states ``pos``, ``vel`` (B, 3) until the centre falls to ``plane_z``."""
    pos = np.atleast_2d(np.asarray(pos, float))
    vel = np.atleast_2d(np.asarray(vel, float))
    if ball.drag_coefficient > 0:
        return _flight_stepped(pos, vel, dt, ball.drag_factor, plane_z, max_time_s)
    return _flight_closed(pos, vel, dt, plane_z)


def _flight_closed(pos: np.ndarray, vel: np.ndarray, dt: float, plane_z: float) -> Flight:
    """No drag: after n steps z = z0 + n dt vz - g dt^2 n (n + 1) / 2 exactly; solved for n."""
    g = -GRAVITY[2]
    # z(n) = a n^2 + b n + c with a = -g dt^2 / 2, b = dt vz - g dt^2 / 2
    a = -0.5 * g * dt * dt
    b = dt * vel[:, 2] + a
    c = pos[:, 2] - plane_z
    n_apex = np.maximum(-b / (2 * a), 0.0)
    apex_z = pos[:, 2] + np.where(n_apex > 0, a * n_apex**2 + b * n_apex, 0.0)
    disc = b * b - 4 * a * c
    landed = disc >= 0
    # the later root: the descending crossing
    n = np.where(landed, (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a), n_apex)
    landed &= n > 0
    n = np.where(landed, n, n_apex)
    z = pos[:, 2] + a * n**2 + b * n
    xy = pos[:, :2] + (n * dt)[:, None] * vel[:, :2]
    return Flight(np.column_stack([xy, z]), n * dt, landed, apex_z)


def _flight_stepped(
    pos: np.ndarray, vel: np.ndarray, dt: float, k: float, plane_z: float, max_time_s: float
) -> Flight:
    """With drag: step MuJoCo's scheme, interpolate linearly at the crossing."""
    x, v = pos.copy(), vel.copy()
    b = x.shape[0]
    done = np.zeros(b, bool)
    landing = x.copy()
    t_land = np.zeros(b)
    apex = x.copy()
    t_apex = np.zeros(b)
    for h in range(1, int(max_time_s / dt) + 1):
        speed = np.linalg.norm(v, axis=1, keepdims=True)
        v = v + dt * (GRAVITY - k * speed * v)
        x_new = x + dt * v
        higher = x_new[:, 2] > apex[:, 2]
        apex[higher], t_apex[higher] = x_new[higher], h * dt
        cross = ~done & (x[:, 2] > plane_z) & (x_new[:, 2] <= plane_z)
        if cross.any():
            w = (x[cross, 2] - plane_z) / (x[cross, 2] - x_new[cross, 2])
            landing[cross] = x[cross] + w[:, None] * (x_new[cross] - x[cross])
            t_land[cross] = (h - 1 + w) * dt
            done |= cross
        x = x_new
        if done.all():
            break
    landing[~done], t_land[~done] = apex[~done], t_apex[~done]
    return Flight(landing, t_land, done, apex[:, 2])


def flight_path(
    pos: np.ndarray, vel: np.ndarray, dt: float, ball: BallSpec, n_steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """One ball's positions and velocities (n_steps + 1, 3) after release, row 0 the release."""
    k = ball.drag_factor if ball.drag_coefficient > 0 else 0.0
    xs = np.empty((n_steps + 1, 3))
    vs = np.empty((n_steps + 1, 3))
    x, v = np.asarray(pos, float).copy(), np.asarray(vel, float).copy()
    xs[0], vs[0] = x, v
    for h in range(1, n_steps + 1):
        v = v + dt * (GRAVITY - k * np.linalg.norm(v) * v)
        x = x + dt * v
        xs[h], vs[h] = x, v
    return xs, vs
