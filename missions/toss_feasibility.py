"""Physical feasibility bound of a hand toss: can *any* controller upright and brake it in time?

Pure (no I/O, no clock).  `toss_feasibility(throw, airframe)` answers for one throw and one
airframe; `draw_throw(rng)` samples the default throw distribution of docs/TOSS.md.

The model: an ideal controller with the airframe's whole authority and nothing else in the way.
Time runs from the release (t = 0: the hand lets go, motors stopped).

1. Motors off for `t_on = detection_delay + spin_up`.  `detection_delay` (s, default
   DETECTION_DELAY) is the time from release until the controller commands the motors (a
   release-confirmation time; 0 for a detector that fires during the push).  `spin_up` is the
   equivalent dead time of the first-order rotor-speed lag of sitl/quadrotor.py (time constant
   tau_m, thrust ~ omega^2): commanded from rest to full, the thrust impulse lost against an
   instant step is f_max * integral(1 - (1 - e^(-t/tau_m))^2) dt = 1.5 tau_m f_max, so
   spin_up = SPIN_UP_FACTOR * tau_m = 1.5 tau_m.
   During t_on the body tumbles torque-free.  Only the direction of the body z axis n (thrust)
   matters, and for an axisymmetric body (Jxx = Jyy; J_perp = their mean here, the built-in
   airframes agree within 0.5 %) n precesses exactly about the constant angular momentum L at
   |L| / J_perp.  So yaw spin (the body rate along n) counts only through L: it does not tilt the
   body, and the tilt rate |dn/dt| = |(w_x, w_y)| (body rate across n) stays constant.
2. Stop the tilt rate: constant angular deceleration alpha across n, so n keeps turning about
   the same inertial axis by |w_xy|^2 / (2 alpha) (toward level or away from it, as the tumble
   goes) in t_stop = |w_xy| / alpha.  The gyroscopic term of the yaw spin is taken as cancelled
   by the controller at no cost.
3. Turn the remaining tilt theta (angle of n from vertical) rest to rest, bang-bang: half the
   way at +alpha, half at -alpha: t_turn = 2 sqrt(theta / alpha).
   alpha = tau_max / J_xx with tau_max the largest roll or pitch torque of the rotors (every
   rotor on one side of the axis at f_max = k_T omega_max^2, the others off: f_max * sum of the
   positive arms), the smaller of roll and pitch.  An X frame has 1/sqrt(2) of that about its
   diagonals; this bound takes the principal axes (it is meant to be optimistic, a necessary
   condition: a throw it calls infeasible no controller recovers).
4. Brake: once upright (t_upright = t_on + t_stop + t_turn) full thrust decelerates the fall at
   (T/W - 1) g.
Ballistic phase: from release to t_upright the centre of mass flies a drag-free parabola,
z(t) = z0 + v_z t - g t^2 / 2 (rotor thrust while tilting and the horizontal velocity are
ignored: no obstacles, the ground is flat).  The lowest point of the braked path is
z(t_upright) - v_down^2 / (2 (T/W - 1) g), v_down the sinking speed at t_upright (0 while still
rising: the vehicle can then hold its height).  The throw is feasible when that lowest point
stays above `floor` (m, the centre of mass, default FLOOR = 0.3 m); margin = lowest - floor.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from companion.control.toss import max_tilt_torque  # tau_max, shared with the toss law
from companion.quat import Quat, Vec3, cross, dot, norm3, rotate

G = 9.81  # m/s^2, the simulator's g
DETECTION_DELAY = 0.1  # s, release to motors commanded (default of the bound)
SPIN_UP_FACTOR = 1.5  # spin-up dead time in motor time constants (see the module docstring)
FLOOR = 0.3  # m, lowest allowed height of the centre of mass


@dataclass(frozen=True)
class Throw:
    """A release: height (m) and velocity (m/s) of the centre of mass in the thesis's inertial frame
    (z up), attitude body -> inertial (scalar first), body rates (rad/s)."""
    height: float
    velocity: Vec3
    attitude: Quat
    rates: Vec3


@dataclass(frozen=True)
class Authority:
    """What an airframe can do for the bound."""
    alpha: float  # rad/s^2, peak tilt acceleration tau_max / J_xx
    brake: float  # m/s^2, (T/W - 1) g
    spin_up: float  # s, equivalent dead time of the motors from rest
    inertia: Vec3  # kg m^2, principal Jxx, Jyy, Jzz


@dataclass(frozen=True)
class Feasibility:
    feasible: bool
    margin: float  # m, lowest height of the braked path above the floor (< 0: infeasible)
    t_on: float  # s from release: motors at full authority
    t_stop: float  # s spent stopping the tilt rate
    t_turn: float  # s spent turning the remaining tilt
    t_upright: float  # s from release: upright, tilt rate zero
    tilt_on: float  # rad, tilt when the motors take over
    tilt_turned: float  # rad, tilt left once the tilt rate is stopped
    tilt_rate: float  # rad/s, |w_xy|
    height_upright: float  # m, centre of mass at t_upright
    lowest: float  # m, lowest point of the braked path


def authority(airframe) -> Authority:
    """The bound's numbers from an sitl.airframe.Airframe."""
    return Authority(alpha=max_tilt_torque(airframe) / airframe.inertia[0],
                     brake=(airframe.thrust_to_weight - 1.0) * G,
                     spin_up=SPIN_UP_FACTOR * airframe.motor_time_constant,
                     inertia=tuple(airframe.inertia))


def _turn(v: Vec3, axis: Vec3, angle: float) -> Vec3:
    """Rodrigues: v turned by angle (rad) about the unit axis."""
    c, s = math.cos(angle), math.sin(angle)
    k = dot(axis, v) * (1.0 - c)
    a = cross(axis, v)
    return tuple(v[i] * c + a[i] * s + axis[i] * k for i in range(3))


def _tilt(n: Vec3) -> float:
    return math.acos(max(-1.0, min(1.0, n[2])))


def bang_bang_time(angle: float, alpha: float) -> float:
    """Rest-to-rest turn through angle (rad) at +-alpha (rad/s^2): 2 sqrt(angle / alpha)."""
    return 2.0 * math.sqrt(max(angle, 0.0) / alpha)


def thrust_axis_after(throw: Throw, inertia: Vec3, t: float) -> tuple[Vec3, Vec3]:
    """Body z axis (inertial) after t s of torque-free tumble, and its rate of change (1/s)."""
    j_perp = 0.5 * (inertia[0] + inertia[1])
    n0 = rotate(throw.attitude, (0.0, 0.0, 1.0))
    w = throw.rates
    momentum = rotate(throw.attitude, (j_perp * w[0], j_perp * w[1], inertia[2] * w[2]))
    size = norm3(momentum)
    if size == 0.0:
        return n0, (0.0, 0.0, 0.0)
    axis = tuple(c / size for c in momentum)
    rate = size / j_perp  # precession of n about L
    n = _turn(n0, axis, rate * t)
    return n, tuple(rate * c for c in cross(axis, n))


def toss_feasibility(throw: Throw, airframe, detection_delay: float = DETECTION_DELAY,
                     floor: float = FLOOR) -> Feasibility:
    """The bound of the module docstring for one throw; airframe: sitl.airframe.Airframe or Authority."""
    auth = airframe if isinstance(airframe, Authority) else authority(airframe)
    t_on = detection_delay + auth.spin_up
    n, n_dot = thrust_axis_after(throw, auth.inertia, t_on)
    tilt_on, tilt_rate = _tilt(n), norm3(n_dot)
    if tilt_rate > 0.0:
        axis = tuple(c / tilt_rate for c in cross(n, n_dot))  # n turns about this (unit, across n)
        n = _turn(n, axis, tilt_rate ** 2 / (2.0 * auth.alpha))
    tilt_turned = _tilt(n)
    t_stop = tilt_rate / auth.alpha
    t_turn = bang_bang_time(tilt_turned, auth.alpha)
    t_up = t_on + t_stop + t_turn
    v_z = throw.velocity[2] - G * t_up
    height = throw.height + throw.velocity[2] * t_up - 0.5 * G * t_up ** 2
    sinking = max(0.0, -v_z)
    if sinking == 0.0:
        lowest = height
    elif auth.brake > 0.0:
        lowest = height - sinking ** 2 / (2.0 * auth.brake)
    else:
        lowest = -math.inf  # T/W <= 1: nothing stops the fall
    margin = lowest - floor
    return Feasibility(margin >= 0.0, margin, t_on, t_stop, t_turn, t_up, tilt_on, tilt_turned, tilt_rate,
                       height, lowest)


# ------------------------------------------------------------------ the default throw distribution

DEFAULT_HEIGHT = (1.0, 1.8)  # m, release height, uniform
DEFAULT_VERTICAL_SPEED = (3.0, 6.0)  # m/s, upward, uniform
DEFAULT_HORIZONTAL_SPEED = (0.0, 2.0)  # m/s, uniform magnitude, uniform direction in the ground plane
DEFAULT_RATE_DPS = (0.0, 720.0)  # deg/s, uniform magnitude, uniform direction on the sphere


def uniform_attitude(rng: random.Random) -> Quat:
    """A rotation drawn uniformly on SO(3) (Shoemake's subgroup algorithm), scalar first."""
    u1, u2, u3 = rng.random(), rng.random(), rng.random()
    a, b = math.sqrt(1.0 - u1), math.sqrt(u1)
    return (b * math.cos(2 * math.pi * u3), a * math.sin(2 * math.pi * u2),
            a * math.cos(2 * math.pi * u2), b * math.sin(2 * math.pi * u3))


def unit_direction(rng: random.Random) -> Vec3:
    """A direction drawn uniformly on the unit sphere."""
    z = rng.uniform(-1.0, 1.0)
    phi = rng.uniform(0.0, 2.0 * math.pi)
    r = math.sqrt(1.0 - z * z)
    return (r * math.cos(phi), r * math.sin(phi), z)


def draw_throw(rng: random.Random) -> Throw:
    """One throw of the default distribution (docs/TOSS.md)."""
    height = rng.uniform(*DEFAULT_HEIGHT)
    up = rng.uniform(*DEFAULT_VERTICAL_SPEED)
    speed, heading = rng.uniform(*DEFAULT_HORIZONTAL_SPEED), rng.uniform(0.0, 2.0 * math.pi)
    attitude = uniform_attitude(rng)
    rate = math.radians(rng.uniform(*DEFAULT_RATE_DPS))
    rates = tuple(rate * c for c in unit_direction(rng))
    return Throw(height, (speed * math.cos(heading), speed * math.sin(heading), up), attitude, rates)


def feasible_fraction(airframe, n: int, seed: int = 0, detection_delay: float = DETECTION_DELAY) -> float:
    """Share of n default throws (drawn from seed) that the bound calls feasible."""
    rng = random.Random(seed)
    auth = authority(airframe)
    hits = sum(toss_feasibility(draw_throw(rng), auth, detection_delay).feasible for _ in range(n))
    return hits / n if n else math.nan
