"""Reference generators: time (and the vehicle's estimate, for look-at yaw and pirouettes) -> Reference.

Pure logic: `sample(t, state)` takes the time it is given; the only memory is the previous
yaw quaternion, kept so that the heading reference stays sign-continuous through full turns,
and a pirouette's plan (started from the estimate at its start, its recovery from the estimate
at the loops' end).
"""

from __future__ import annotations

import math

from companion.control.base import Reference, VehicleState
from companion.params import ParamSet
from companion.pirouette import PIROUETTE_PARAMS, Pirouette
from companion.quat import mul
from companion.reference import make_continuous, yaw_look_at, yaw_quaternion


class _YawPolicy:
    """Fixed heading, or the front pointed at a point (3.50) [P]: horizontal, normalised."""

    def __init__(self, yaw: float = 0.0, look_at=None):
        self.fixed = yaw_quaternion(yaw)
        self.look_at = look_at
        self._prev = self.fixed

    def __call__(self, state: VehicleState | None):
        if self.look_at is None or state is None:
            q = self.fixed
        else:
            q = yaw_look_at(state.p, self.look_at, self._prev)
        q = make_continuous(q, self._prev)
        self._prev = q
        return q


class Hover:
    """Hold a point."""

    def __init__(self, point=(0.0, 0.0, 1.0), yaw: float = 0.0, look_at=None):
        self.point = tuple(point)
        self.yaw = _YawPolicy(yaw, look_at)

    def sample(self, t: float, state: VehicleState | None = None) -> Reference:
        return Reference(self.point, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self.yaw(state))


class Step:
    """Hold `start`, then jump to `end` at time `at` (a set-point step)."""

    def __init__(self, start, end, at: float, yaw: float = 0.0, look_at=None):
        self.start, self.end, self.at = tuple(start), tuple(end), at
        self.yaw = _YawPolicy(yaw, look_at)

    def sample(self, t: float, state: VehicleState | None = None) -> Reference:
        p = self.start if t < self.at else self.end
        return Reference(p, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self.yaw(state))


class ThesisCircle:
    """(3.49): p_d = (0, 0, h) for t < t0; then p_d = (-r cos(phi) + r, -r sin(phi), z) with
    phi = w (t - t0): a counter-clockwise circle about (r, 0), entered with a velocity step of r w.
    `ramp` > 0 (not in the thesis) lets the rate build up as w (1 - exp(-s / ramp)) instead.

    z after t0: docs/thesis.md S4.3 item 6 [P] holds the altitude h; `literal_z=True` uses (3.49)'s z = 0.
    Yaw: front toward `look_at` (default the centre (r, 0), the [P] reading of (3.50); the
    printed (3.50) uses [1, 0, 0]).
    """

    def __init__(self, radius: float = 2.0, rate: float = 1.0, start: float = 5.0, altitude: float = 1.0,
                 literal_z: bool = False, look_at=None, yaw: float = 0.0, face_center: bool = True,
                 ramp: float = 0.0):
        self.r, self.w, self.t0, self.h, self.ramp = radius, rate, start, altitude, ramp
        self.literal_z = literal_z
        centre = (radius, 0.0, 0.0)
        if face_center:
            look_at = centre if look_at is None else tuple(look_at)
        self.yaw = _YawPolicy(yaw, look_at if face_center else None)

    def sample(self, t: float, state: VehicleState | None = None) -> Reference:
        q_z = self.yaw(state)
        if t < self.t0:
            return Reference((0.0, 0.0, self.h), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), q_z)
        r = self.r
        phi, dphi, ddphi = _smooth_phase(t - self.t0, self.w, self.ramp)
        c, s = math.cos(phi), math.sin(phi)
        z = 0.0 if self.literal_z else self.h
        return Reference((-r * c + r, -r * s, z), (r * s * dphi, -r * c * dphi, 0.0),
                         (r * (c * dphi * dphi + s * ddphi), r * (s * dphi * dphi - c * ddphi), 0.0), q_z)


def _smooth_phase(s: float, rate: float, ramp: float):
    """Phase, its rate and acceleration for a rate that ramps up as rate (1 - exp(-s/ramp)):
    a moving reference that starts without a velocity step."""
    if ramp <= 0.0:
        return rate * s, rate, 0.0
    e = math.exp(-s / ramp)
    return rate * (s - ramp * (1.0 - e)), rate * (1.0 - e), rate * e / ramp


class FigureEight:
    """Take off to `centre`, then a horizontal figure-eight (Gerono lemniscate) from `start`:
    x = c_x + A sin(phi), y = c_y + (A/2) sin(2 phi); phi's rate ramps up smoothly to `rate`."""

    def __init__(self, centre=(0.0, 0.0, 1.0), amplitude: float = 2.0, rate: float = 0.8, start: float = 5.0,
                 ramp: float = 1.0, yaw: float = 0.0, look_at=None):
        self.c, self.A, self.w, self.t0, self.ramp = tuple(centre), amplitude, rate, start, ramp
        self.yaw = _YawPolicy(yaw, look_at)

    def sample(self, t: float, state: VehicleState | None = None) -> Reference:
        q_z = self.yaw(state)
        if t < self.t0:
            return Reference(self.c, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), q_z)
        phi, dphi, ddphi = _smooth_phase(t - self.t0, self.w, self.ramp)
        A, (cx, cy, cz) = self.A, self.c
        s1, c1, s2, c2 = math.sin(phi), math.cos(phi), math.sin(2 * phi), math.cos(2 * phi)
        p = (cx + A * s1, cy + 0.5 * A * s2, cz)
        v = (A * c1 * dphi, A * c2 * dphi, 0.0)
        a = (A * (c1 * ddphi - s1 * dphi * dphi), A * (c2 * ddphi - 2.0 * s2 * dphi * dphi), 0.0)
        return Reference(p, v, a, q_z)


class Flip:
    """Hold `point`; at `start` a full turn about the body pitch (or roll) axis as an attitude
    reference: q_d = q_z(yaw) (x) exp(theta(t) axis / 2), theta from 0 to `angle` along a smooth
    (1 - cos) rate profile over `duration`, with the matching body-rate reference and a
    thrust of `thrust_fraction` of hover; position control resumes afterwards."""

    def __init__(self, point=(0.0, 0.0, 3.0), start: float = 3.0, duration: float = 0.8,
                 angle: float = 2.0 * math.pi, axis: str = "pitch", thrust_fraction: float = 0.6,
                 mass: float = 1.0, yaw: float = 0.0):
        self.point, self.t0, self.T, self.angle = tuple(point), start, duration, angle
        self.axis = (0.0, 1.0, 0.0) if axis == "pitch" else (1.0, 0.0, 0.0)
        self.thrust = thrust_fraction * mass * 9.81
        self.q_z = yaw_quaternion(yaw)

    def sample(self, t: float, state: VehicleState | None = None) -> Reference:
        s = t - self.t0
        if s < 0.0 or s > self.T:
            return Reference(self.point, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self.q_z)
        # theta(s) = angle (s/T - sin(2 pi s/T)/(2 pi)): zero rate at both ends, peak 2 angle/T.
        u = s / self.T
        theta = self.angle * (u - math.sin(2.0 * math.pi * u) / (2.0 * math.pi))
        rate = self.angle / self.T * (1.0 - math.cos(2.0 * math.pi * u))
        ax, ay, az = self.axis
        h = 0.5 * theta
        q_turn = (math.cos(h), ax * math.sin(h), ay * math.sin(h), az * math.sin(h))
        q = mul(self.q_z, q_turn)
        return Reference(self.point, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self.q_z,
                         q=q, w=(ax * rate, ay * rate, az * rate), thrust=self.thrust)


class PirouetteAt:
    """Hold `point`; at `start` fly `loops` pitch loops (companion/pirouette.py) from wherever the
    vehicle is then, and hover back at that starting point: the loops measured without a mode."""

    def __init__(self, model, point=(0.0, 0.0, 3.0), start: float = 3.0, loops: int = 1, yaw: float = 0.0,
                 params: dict | None = None):
        self.model, self.point, self.t0, self.loops, self.yaw = model, tuple(point), start, loops, yaw
        self.params = ParamSet(PIROUETTE_PARAMS, params)
        self.q_z = yaw_quaternion(yaw)
        self.pirouette = None

    def sample(self, t: float, state: VehicleState | None = None) -> Reference:
        if t < self.t0:
            return Reference(self.point, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self.q_z)
        if self.pirouette is None:
            start = state if state is not None else VehicleState(self.point, q=self.q_z)
            self.pirouette = Pirouette(self.model, self.params, self.loops, t, start, self.yaw)
        return self.pirouette.sample(t, state)
