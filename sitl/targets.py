"""Ground targets (UGVs): kinematic vehicles on z = 0, scriptable in time.

Three ways to script one:
  waypoints + speed   follow a polyline at constant speed (optionally looping), after `start`
  timed               [[t, x, y], ...]: piecewise-linear position in time (held after the last)
  velocities          [[t, vx, vy], ...]: piecewise-constant velocity from each time on
and a joystick over any of them: `drive(x, y)` with MANUAL_CONTROL's stick values (-1000..1000,
x forward = north, y right = east, as a GCS map shows them) moves it at `joystick_speed` m/s per
full stick, the script suspended while a stick is held; `release()` stops it and the script
resumes from where the target is (a `timed` script jumps back onto its path).

What it says of itself (`report(t)`, the GLOBAL_POSITION_INT the simulator sends for it) may be
noisier than where it is: `report_noise` m adds a uniform ±noise to each horizontal axis of the
reported position (drawn once per report, the same for every listener; seeded), and in each of
`report_dropouts` [[t0, t1], ...] it sends no position at all (its HEARTBEAT goes on). The world and
the flight logs keep the truth (`p`, `v`); the reported velocity is the true one.

With `deck_height` > 0 its top is a landing deck of `deck_radius` (sitl/deck.py, the world applies it).
"""

from __future__ import annotations

import bisect
import math
import random


class GroundTarget:
    def __init__(self, name: str = "ugv", position=(0.0, 0.0), waypoints=(), speed: float = 0.0,
                 loop: bool = False, start: float = 0.0, timed=(), velocities=(), joystick_speed: float = 1.0,
                 report_noise: float = 0.0, report_dropouts=(), seed: int = 0, deck_height: float = 0.0,
                 deck_radius: float = 0.0):
        self.name = name
        self.p = (float(position[0]), float(position[1]), 0.0)
        self.v = (0.0, 0.0, 0.0)
        self.heading = 0.0
        self.waypoints = [tuple(map(float, w[:2])) for w in waypoints]
        self.speed, self.loop, self.start = speed, loop, start
        self.timed = sorted((float(t), float(x), float(y)) for t, x, y in timed)
        self.velocities = sorted((float(t), float(vx), float(vy)) for t, vx, vy in velocities)
        self._wp = 0
        self.joystick_speed = float(joystick_speed)  # m/s at full stick
        self.stick: tuple[float, float] | None = None  # (vx, vy) m/s, thesis frame, while driven
        self.report_noise = float(report_noise)  # m, uniform ± per horizontal axis of a report
        self.report_dropouts = [(float(t0), float(t1)) for t0, t1 in report_dropouts]  # s: no position sent
        self._rng = random.Random(seed)
        self.deck_height = float(deck_height)  # m: its top, a landing deck (sitl/deck.py); 0: none
        self.deck_radius = float(deck_radius)  # m

    def drive(self, x: float, y: float) -> None:
        """A joystick's stick (MANUAL_CONTROL x, y: -1000..1000, forward = north, right = east)."""
        fx, fy = (max(-1.0, min(1.0, c / 1000.0)) if math.isfinite(c) else 0.0 for c in (x, y))
        self.stick = (fx * self.joystick_speed, -fy * self.joystick_speed)  # east -> thesis y (west)

    def release(self) -> None:
        self.stick = None

    def report(self, t: float):
        """(position, velocity) the target reports at t, thesis frame; None in a dropout."""
        if any(t0 <= t < t1 for t0, t1 in self.report_dropouts):
            return None
        x, y, z = self.p
        noise = self.report_noise
        if noise > 0.0:
            x, y = x + self._rng.uniform(-noise, noise), y + self._rng.uniform(-noise, noise)
        return (x, y, z), self.v

    def step(self, t: float, dt: float) -> None:
        """Advance from t to t + dt."""
        x, y, _ = self.p
        if self.stick is not None:
            nx, ny = x + self.stick[0] * dt, y + self.stick[1] * dt
        elif self.timed:
            nx, ny = self._timed_position(t + dt)
        elif self.velocities:
            times = [row[0] for row in self.velocities]
            i = bisect.bisect_right(times, t) - 1
            vx, vy = (self.velocities[i][1], self.velocities[i][2]) if i >= 0 else (0.0, 0.0)
            nx, ny = x + vx * dt, y + vy * dt
        elif self.waypoints and t >= self.start and self.speed > 0.0:
            nx, ny = self._follow(x, y, self.speed * dt)
        else:
            nx, ny = x, y
        vx, vy = (nx - x) / dt, (ny - y) / dt
        if math.hypot(vx, vy) > 1e-6:
            self.heading = math.atan2(vy, vx)
        self.p, self.v = (nx, ny, 0.0), (vx, vy, 0.0)

    def _timed_position(self, t: float):
        rows = self.timed
        if t <= rows[0][0]:
            return rows[0][1], rows[0][2]
        for (t0, x0, y0), (t1, x1, y1) in zip(rows, rows[1:]):
            if t <= t1:
                s = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
                return x0 + s * (x1 - x0), y0 + s * (y1 - y0)
        return rows[-1][1], rows[-1][2]

    def _follow(self, x: float, y: float, distance: float):
        while distance > 0.0 and self._wp < len(self.waypoints):
            wx, wy = self.waypoints[self._wp]
            gap = math.hypot(wx - x, wy - y)
            if gap <= distance:
                x, y, distance = wx, wy, distance - gap
                self._wp += 1
                if self._wp == len(self.waypoints) and self.loop:
                    self._wp = 0
            else:
                x += (wx - x) * distance / gap
                y += (wy - y) * distance / gap
                distance = 0.0
        return x, y


TARGET_SYSID = 200  # ground target j is MAVLink system 200 + j
TARGET_POSITION_RATE = 10.0  # Hz of simulated time: GLOBAL_POSITION_INT / LOCAL_POSITION_NED
TARGET_HEARTBEAT_RATE = 1.0  # Hz: HEARTBEAT


class TargetBroadcast:
    """When the ground targets speak on the link (the HIL server and the in-process local link
    share it): `due(t)` -> (positions now, a HEARTBEAT too), on simulated time; a late tick
    keeps the schedule, one more than a period late restarts it."""

    def __init__(self, position_rate: float = TARGET_POSITION_RATE, heartbeat_rate: float = TARGET_HEARTBEAT_RATE):
        self.position_period, self.heartbeat_period = 1.0 / position_rate, 1.0 / heartbeat_rate
        self._next_position = 0.0
        self._next_heartbeat = 0.0

    def due(self, t: float) -> tuple[bool, bool]:
        if t + 1e-9 < self._next_position:
            return False, False
        self._next_position += self.position_period
        if self._next_position <= t:
            self._next_position = t + self.position_period
        beat = t + 1e-9 >= self._next_heartbeat
        if beat:
            self._next_heartbeat += self.heartbeat_period
        return True, beat
