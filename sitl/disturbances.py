"""Wind (constant, gusts, turbulence), external force/torque impulses and position shoves.

Shoves model the thesis's "pulled by hand" experiments (§4.2.4, §5.2.5.3): the vehicle is
displaced by `displacement` over `duration` seconds (0: at once), its velocity untouched.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field


@dataclass
class Gust:
    start: float  # s
    duration: float  # s
    velocity: tuple  # peak inertial air velocity added, m/s (1 - cos shape)

    def at(self, t: float):
        if not (self.start <= t < self.start + self.duration):
            return (0.0, 0.0, 0.0)
        s = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - self.start) / self.duration))
        return tuple(s * v for v in self.velocity)


class Wind:
    """Mean wind + gusts + first-order Gauss-Markov turbulence (sigma m/s, correlation time s)."""

    def __init__(self, mean=(0.0, 0.0, 0.0), gusts=(), turbulence=0.0, correlation_time=1.0, seed=0):
        self.mean = tuple(mean)
        self.gusts = list(gusts)
        self.sigma, self.tau = turbulence, correlation_time
        self.rng = random.Random(seed)
        self._turb = [0.0, 0.0, 0.0]
        self.calm = not any(self.mean) and not self.gusts and self.sigma == 0.0

    def step(self, t: float, dt: float):
        """Air velocity at time t (inertial, m/s); advances the turbulence state by dt."""
        if self.calm:
            return (0.0, 0.0, 0.0)
        wx, wy, wz = self.mean
        for gust in self.gusts:
            gx, gy, gz = gust.at(t)
            wx, wy, wz = wx + gx, wy + gy, wz + gz
        if self.sigma > 0.0:
            a = math.exp(-dt / self.tau)
            b = self.sigma * math.sqrt(1.0 - a * a)
            self._turb = [a * x + b * self.rng.gauss(0.0, 1.0) for x in self._turb]
            wx, wy, wz = wx + self._turb[0], wy + self._turb[1], wz + self._turb[2]
        return (wx, wy, wz)


@dataclass
class Impulse:
    """Force (inertial, N) and torque (body, N m) applied to one vehicle for a while."""
    vehicle: int
    start: float
    duration: float
    force: tuple = (0.0, 0.0, 0.0)
    torque: tuple = (0.0, 0.0, 0.0)

    def active(self, t: float) -> bool:
        return self.start <= t < self.start + self.duration


@dataclass
class Shove:
    """A vehicle moved by `displacement` over `duration`. frame "world": (x, y, z) of the world;
    "path": (along, left, up) of the vehicle's horizontal velocity when the shove starts (a vehicle
    pulled against or along its path; a vehicle at rest counts as heading along world x)."""
    vehicle: int
    start: float
    displacement: tuple
    duration: float = 0.0
    frame: str = "world"
    _done: float = field(default=0.0, repr=False)  # fraction already applied

    def increment(self, t: float, dt: float, velocity=(0.0, 0.0, 0.0)):
        """Displacement to add during the step [t, t + dt), or None; `velocity`: the vehicle's now."""
        if self._done >= 1.0 or t + dt <= self.start:
            return None
        if self.frame == "path":
            self.displacement, self.frame = _along_path(self.displacement, velocity), "world"
        if self.duration <= 0.0:
            frac = 1.0
        else:
            frac = min(1.0, (t + dt - self.start) / self.duration) - self._done
        self._done += frac
        return tuple(frac * d for d in self.displacement)


def _along_path(displacement, velocity) -> tuple:
    """(along, left, up) in the frame of the horizontal velocity, as world (x, y, z)."""
    vx, vy = velocity[0], velocity[1]
    speed = math.hypot(vx, vy)
    ux, uy = (vx / speed, vy / speed) if speed > 1e-6 else (1.0, 0.0)
    along, left, up = displacement
    return (along * ux - left * uy, along * uy + left * ux, up)
