"""The simulated hand: a vehicle held, carried, shaken, set down, dropped or thrown (scenario key
`[vehicles.hand]`, docs/sitl.md "The hand").

While the hand holds the vehicle, the vehicle goes where the hand takes it (a firm grip: rotor
thrust, wind, impulses and the ground do not move it) and its accelerometer reads the hand's
specific force in body axes, R^T (a - g_vec) with g_vec = (0, 0, -g) (about +g on body z, held
level and still); its gyro reads the hand's body rate.  Every profile is kinematically exact:
position, velocity and acceleration are one closed-form function of time and its derivatives, the
attitude one closed-form rotation whose rate is the body rate.  When the hand lets go the body is
free from exactly the hand's state at that instant (on a physics-step boundary) and the world
records `(t, "release")` in the vehicle's events.

Profiles (each starts from rest at its start pose, after `hold` s, or `after_arming` s after the
flight stack arms):

    hold      held still at the vehicle's position and attitude, never let go
    throw     a push of push_duration s from rest reaching release_velocity, release attitude and
              body rates at the vehicle's position (the push starts behind and below it), then let go
    drop      let go from rest at the vehicle's position
    carry     walked off at `speed` with a step bob, a sway and a rock, then stopped and held
    shake     shaken along `axis` at `frequency` Hz, specific-force peaks of `peak_g`, then held
    set_down  lowered (and levelled) to `clearance` above resting on the ground, then let go; by
              default over the time that keeps the lowering within SET_DOWN_PEAK

The throw's acceleration is a flat-topped bump (raised-cosine flanks, a plateau in the middle:
PUSH_TAPER) that starts and ends at zero, so the hand opens at constant velocity; the body rate
rises with the same shape from zero, about a fixed body axis, and the attitude before the push
is the release attitude turned back by the angle that rate sweeps.  With push_duration 0 the
duration is chosen so that the specific force peaks at push_peak_g (within PUSH_MIN..PUSH_MAX).

`HeldBody(body, hand, vehicle)` puts any physics back end (sitl/body.py contract) in the hand;
sitl/world.py does it for a vehicle added with a hand.  The other vehicles' step is untouched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.body import G, RigidState
from sitl.vec import add, from_euler, norm, qmul, rotate, rotate_inv, scale

PROFILES = ("hold", "throw", "drop", "carry", "shake", "set_down")

PUSH_TAPER = 0.25   # fraction of the push on each flank (raised cosine); the plateau is the rest
PUSH_MIN, PUSH_MAX = 0.1, 0.3  # s: the automatic push duration's range
CARRY_STEP_HZ = 1.8  # steps per second of a walk
CARRY_BOB = 0.015    # m: vertical bob per step
CARRY_SWAY = 0.03    # m: side-to-side sway per stride (two steps)
CARRY_ROCK_DEG = 3.0  # deg: roll rock per stride
CARRY_RAMP = 2.0     # s to walk off (and to stop)
SHAKE_RAMP_CYCLES = 2.0  # the shake builds up (and dies down) over this many cycles
SHAKE_WOBBLE_DEG = 10.0  # deg: the wrist's roll wobble while shaking
DEFAULT_DURATION = {"carry": 6.0, "shake": 3.0}  # s
SET_DOWN_PEAK = 0.2  # g: the default set-down's lowering peaks at this acceleration (up or down)

_ZERO = (0.0, 0.0, 0.0)
_X = (1.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Motion:
    """The hand's grip at one instant: inertial p, v, a; attitude q (body -> inertial); body rate w."""
    p: tuple
    v: tuple
    a: tuple
    q: tuple
    w: tuple

    @property
    def state(self) -> RigidState:
        return RigidState(self.p, self.v, self.q, self.w)

    @property
    def specific_force(self) -> tuple:
        """What an ideal accelerometer in the hand reads, body axes: R^T (a - g_vec)."""
        a = self.a
        return rotate_inv(self.q, (a[0], a[1], a[2] + G))


def _turn(axis, angle: float):
    """The quaternion of a turn by `angle` (rad) about the unit `axis`."""
    s = math.sin(0.5 * angle)
    return (math.cos(0.5 * angle), axis[0] * s, axis[1] * s, axis[2] * s)


def _still(p, q) -> Motion:
    return Motion(tuple(p), _ZERO, _ZERO, tuple(q), _ZERO)


# --- shapes: smooth functions on [0, 1] with their derivatives and integrals ---------------------
def _flank(u: float, h: float):
    """A raised-cosine rise over [0, h]: value, first and second integral from 0."""
    c = math.pi / h
    return (0.5 * (1.0 - math.cos(c * u)), 0.5 * u - math.sin(c * u) / (2.0 * c),
            0.25 * u * u + (math.cos(c * u) - 1.0) / (2.0 * c * c))


def push_shape(u: float, h: float = PUSH_TAPER):
    """The push's acceleration shape w(u) on [0, 1] (flanks of h, plateau 1), and its first and
    second integrals from 0, all divided by the shape's area 1 - h: the velocity rises from 0 to
    1 and the displacement from 0 to 1/2."""
    area = 1.0 - h
    if u <= h:
        w, w1, w2 = _flank(u, h)
    elif u <= 1.0 - h:
        d = u - h
        _, f1, f2 = _flank(h, h)
        w, w1, w2 = 1.0, f1 + d, f2 + f1 * d + 0.5 * d * d
    else:
        _, f1, f2 = _flank(h, h)
        mid = 1.0 - 2.0 * h  # plateau length
        w_end2 = f2 + f1 * mid + 0.5 * mid * mid  # second integral at the plateau's end
        r = 1.0 - u
        w, r1, r2 = _flank(r, h)
        d = u - (1.0 - h)
        w1 = area - r1
        w2 = w_end2 + area * d - (f2 - r2)
    return w / area, w1 / area, w2 / area


def _smooth(u: float):
    """The quintic 0 -> 1 step (minimum jerk): value, first and second derivative, integral."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0, u - 0.5
    u2 = u * u
    return (u2 * u * (10.0 - 15.0 * u + 6.0 * u2), 30.0 * u2 * (1.0 - u) ** 2,
            60.0 * u * (1.0 - 3.0 * u + 2.0 * u2), u2 * u2 * (2.5 - 3.0 * u + u2))


def _envelope(t: float, duration: float, ramp: float):
    """A smooth trapezoid over [0, duration] (duration >= 2 ramp): quintic ramps of `ramp` s up
    and down.  Returns the value e, e', e'' and the integral of e from 0."""
    if t <= duration - ramp:
        e, d1, d2, integral = _smooth(t / ramp)
        return e, d1 / ramp, d2 / (ramp * ramp), ramp * integral
    e, d1, d2, integral = _smooth((duration - t) / ramp)
    return e, -d1 / ramp, d2 / (ramp * ramp), duration - ramp - ramp * integral


def _wave(amplitude: float, omega: float, t: float, env):
    """amplitude e(t) sin(omega t) and its first two time derivatives (e from _envelope)."""
    e, d1, d2, _ = env
    s, c = math.sin(omega * t), math.cos(omega * t)
    return (amplitude * e * s, amplitude * (d1 * s + e * omega * c),
            amplitude * (d2 * s + 2.0 * d1 * omega * c - e * omega * omega * s))


# --- profiles: motion(tau) for tau >= 0 since the action started; `release` s after the start ----
class Hold:
    release = None

    def __init__(self, p, q):
        self.start = _still(p, q)

    def motion(self, tau: float) -> Motion:
        return self.start


class Drop(Hold):
    release = 0.0


def auto_push_duration(velocity, peak_g: float) -> float:
    """The push duration (PUSH_MIN..PUSH_MAX s) whose specific-force peak is peak_g for a release at
    `velocity` (the plateau's acceleration plus the hand's support against gravity)."""
    speed2 = velocity[0] ** 2 + velocity[1] ** 2 + velocity[2] ** 2
    if speed2 == 0.0:
        return PUSH_MIN
    vz, k = velocity[2], 1.0 / (1.0 - PUSH_TAPER)
    x = (-G * vz + math.sqrt(G * G * vz * vz + speed2 * G * G * (peak_g * peak_g - 1.0))) / speed2  # k / T
    return min(PUSH_MAX, max(PUSH_MIN, k / x))


class Throw:
    def __init__(self, p, velocity, q, rates, duration: float):
        self.p_release, self.velocity, self.q_release, self.rates = tuple(p), tuple(velocity), tuple(q), tuple(rates)
        self.release = self.duration = duration
        spin = norm(rates)
        self.axis = scale(rates, 1.0 / spin) if spin > 0.0 else _X
        self.spin = spin
        self.swept = spin * duration * 0.5  # rad turned during the push (the rate's integral)
        self.p_start = add(self.p_release, scale(self.velocity, -0.5 * duration))
        self.start = self.motion(0.0)

    def motion(self, tau: float) -> Motion:
        T = self.duration
        u = min(max(tau / T, 0.0), 1.0)
        w, w1, w2 = push_shape(u)
        v = self.velocity
        if u >= 1.0:  # the release state itself, exactly
            return Motion(self.p_release, v, _ZERO, self.q_release, self.rates)
        p = add(self.p_start, scale(v, T * w2))
        q = qmul(self.q_release, _turn(self.axis, self.spin * T * w2 - self.swept))
        return Motion(p, scale(v, w1), scale(v, w / T), q, scale(self.rates, w1))


class SetDown:
    def __init__(self, p, q, rest_height: float, clearance: float, duration: float):
        self.p0, self.q0, self.duration = tuple(p), tuple(q), duration
        self.release = duration
        self.drop = p[2] - (rest_height + clearance)  # m lowered
        # levelled on the way down, heading kept: the shortest turn from q to the level attitude
        nose = rotate(q, _X)
        level = _turn((0.0, 0.0, 1.0), math.atan2(nose[1], nose[0]))
        d = qmul((q[0], -q[1], -q[2], -q[3]), level)
        if d[0] < 0.0:
            d = tuple(-c for c in d)
        s = math.sqrt(d[1] * d[1] + d[2] * d[2] + d[3] * d[3])
        self.angle = 2.0 * math.atan2(s, d[0])
        self.axis = (d[1] / s, d[2] / s, d[3] / s) if s > 1e-12 else _X
        self.start = self.motion(0.0)

    def motion(self, tau: float) -> Motion:
        D = self.duration
        s, s1, s2, _ = _smooth(tau / D)
        x, y, z = self.p0
        q = qmul(self.q0, _turn(self.axis, self.angle * s))
        return Motion((x, y, z - self.drop * s), (0.0, 0.0, -self.drop * s1 / D), (0.0, 0.0, -self.drop * s2 / (D * D)),
                      q, scale(self.axis, self.angle * s1 / D))


class Carry:
    release = None

    def __init__(self, p, q, speed: float, duration: float):
        self.p0, self.q0, self.speed, self.duration = tuple(p), tuple(q), speed, duration
        nose = rotate(q, _X)
        heading = math.atan2(nose[1], nose[0])
        self.forward = (math.cos(heading), math.sin(heading), 0.0)
        self.left = (-math.sin(heading), math.cos(heading), 0.0)
        self.start = self.motion(0.0)

    def motion(self, tau: float) -> Motion:
        env = _envelope(min(tau, self.duration), self.duration, CARRY_RAMP)
        e, d1, _, walked = env
        step, stride = 2.0 * math.pi * CARRY_STEP_HZ, math.pi * CARRY_STEP_HZ
        bob = _wave(CARRY_BOB, step, tau, env)
        sway = _wave(CARRY_SWAY, stride, tau, env)
        rock = _wave(math.radians(CARRY_ROCK_DEG), stride, tau, env)
        f, l, s = self.forward, self.left, self.speed
        along = (s * walked, s * e, s * d1)  # distance, speed, acceleration along the walk
        p = tuple(self.p0[k] + along[0] * f[k] + sway[0] * l[k] for k in range(3))
        v = tuple(along[1] * f[k] + sway[1] * l[k] for k in range(3))
        a = tuple(along[2] * f[k] + sway[2] * l[k] for k in range(3))
        return Motion((p[0], p[1], p[2] + bob[0]), (v[0], v[1], v[2] + bob[1]), (a[0], a[1], a[2] + bob[2]),
                      qmul(self.q0, _turn(_X, rock[0])), (rock[1], 0.0, 0.0))


def shake_amplitude(axis, peak_g: float) -> float:
    """The acceleration amplitude (m/s^2) along the unit `axis` whose larger specific-force peak,
    |A axis +/- g z|, is peak_g."""
    az = abs(axis[2])
    return -G * az + math.sqrt(G * G * az * az + G * G * (peak_g * peak_g - 1.0))


class Shake:
    release = None

    def __init__(self, p, q, axis, frequency: float, peak_g: float, duration: float):
        self.p0, self.q0, self.duration = tuple(p), tuple(q), duration
        self.axis = scale(axis, 1.0 / norm(axis))
        self.omega = 2.0 * math.pi * frequency
        self.amplitude = shake_amplitude(self.axis, peak_g) / (self.omega * self.omega)  # m
        self.ramp = SHAKE_RAMP_CYCLES / frequency
        self.start = self.motion(0.0)

    def motion(self, tau: float) -> Motion:
        env = _envelope(min(tau, self.duration), self.duration, self.ramp)
        x, v, a = _wave(self.amplitude, self.omega, tau, env)
        roll, rate, _ = _wave(math.radians(SHAKE_WOBBLE_DEG), self.omega, tau, env)
        d = self.axis
        return Motion(add(self.p0, scale(d, x)), scale(d, v), scale(d, a), qmul(self.q0, _turn(_X, roll)),
                      (rate, 0.0, 0.0))


# --- the hand: a profile on the world's clock --------------------------------------------------
class Hand:
    """A profile and when it starts: `hold` s after t = 0, or (after_arming >= 0) that long after
    the flight stack arms (SimVehicle.armed_at; a disarm before the start puts it off)."""

    def __init__(self, profile, hold: float = 1.0, after_arming: float = -1.0):
        self.profile, self.hold, self.after_arming = profile, hold, after_arming

    def start_time(self, armed_at: float | None) -> float | None:
        """When the action starts (s of world time), None while waiting for the arming."""
        if self.after_arming < 0.0:
            return self.hold
        return None if armed_at is None else armed_at + self.after_arming


def make_hand(table: dict, position, attitude_deg, rest_height: float) -> Hand:
    """The Hand of a scenario's `[vehicles.hand]` table (sitl/scenario.py parses and checks it);
    ValueError (one line, naming the key) for values that are fine alone but not together."""
    q = from_euler(*(math.radians(a) for a in attitude_deg))
    kind = table["profile"]
    duration = table["duration"] if table["duration"] is not None else DEFAULT_DURATION.get(kind, 0.0)
    if kind == "hold":
        profile = Hold(position, q)
    elif kind == "drop":
        profile = Drop(position, q)
    elif kind == "throw":
        attitude = table["release_attitude_deg"]
        q_release = q if attitude is None else from_euler(*(math.radians(a) for a in attitude))
        push = table["push_duration"] or auto_push_duration(table["release_velocity"], table["push_peak_g"])
        if push < 0.05:
            raise ValueError(f"push_duration: {push} s is too short a push (0 for automatic, else >= 0.05 s)")
        profile = Throw(position, table["release_velocity"], q_release, table["release_rates"], push)
        if profile.p_start[2] < 0.0:
            raise ValueError(f"release_velocity: the {push:.2f} s push would start {-profile.p_start[2]:.2f} m "
                             f"below the ground (raise position[2], or lower the release speed)")
    elif kind == "carry":
        if duration < 2.0 * CARRY_RAMP:
            raise ValueError(f"duration: a carry lasts at least {2.0 * CARRY_RAMP:g} s "
                             f"({CARRY_RAMP:g} s to walk off, {CARRY_RAMP:g} s to stop), got {duration:g}")
        profile = Carry(position, q, table["speed"], duration)
    elif kind == "shake":
        if norm(table["axis"]) == 0.0:
            raise ValueError("axis: must not be [0, 0, 0]")
        ramp = SHAKE_RAMP_CYCLES / table["frequency"]
        if duration < 2.0 * ramp:
            raise ValueError(f"duration: a shake at {table['frequency']:g} Hz lasts at least {2.0 * ramp:g} s "
                             f"({SHAKE_RAMP_CYCLES:g} cycles to build up, as many to die down), got {duration:g}")
        profile = Shake(position, q, table["axis"], table["frequency"], table["peak_g"], duration)
    elif kind == "set_down":
        if position[2] <= rest_height + table["clearance"]:
            raise ValueError(f"position: a set-down starts above {rest_height + table['clearance']:.3f} m "
                             f"(resting height + clearance), got {position[2]:g}")
        if table["duration"] is None:  # minimum jerk peaks at 10/sqrt(3) drop/D^2
            lowered = position[2] - rest_height - table["clearance"]
            duration = max(0.5, math.sqrt(10.0 / math.sqrt(3.0) * lowered / (SET_DOWN_PEAK * G)))
        profile = SetDown(position, q, rest_height, table["clearance"], duration)
    else:
        raise ValueError(f"profile: {kind!r} is not one of {', '.join(map(repr, PROFILES))}")
    return Hand(profile, table["hold"], table["after_arming"])


class HeldBody:
    """A physics back end (sitl/body.py contract) in a hand, until the hand lets go.

    Held: each step the rotors follow their commands (the back end steps), then the body is put
    where the hand is (set_state); specific_force() is the hand's; in_contact is False.  Let go:
    the back end alone, from the hand's state at the release instant.  Every other attribute is
    the back end's."""

    def __init__(self, body, hand: Hand, vehicle, steps: int = 0):
        self.body, self.hand, self.vehicle = body, hand, vehicle
        self.held = True
        self.released_at: float | None = None
        self._steps = steps  # the world's step count: this body's clock is steps * dt
        self._plan = None  # (start time, release step or None) once the action has started
        start = hand.profile.start
        body.set_state(start.state)
        self._force = start.specific_force

    def __getattr__(self, name):  # the back end's attributes (only reached for names not found here)
        if name.startswith("__") or "body" not in self.__dict__:
            raise AttributeError(name)
        return getattr(self.__dict__["body"], name)

    @property
    def state(self) -> RigidState:
        return self.body.state

    @property
    def in_contact(self) -> bool:
        return False if self.held else self.body.in_contact

    def specific_force(self):
        return self._force if self.held else self.body.specific_force()

    def set_state(self, state: RigidState) -> None:
        self.body.set_state(state)  # held: the hand puts it back at the next step

    def step(self, dt: float, commands, wind=_ZERO, force=_ZERO, torque=_ZERO) -> None:
        body = self.body
        if not self.held:
            body.step(dt, commands, wind, force, torque)
            return
        body.step(dt, commands)  # rotor speeds follow the commands; the grip cancels any motion
        self._steps += 1
        t = self._steps * dt
        plan = self._plan or self._schedule(dt)
        if plan is None or t < plan[0] - 1e-12:
            motion = self.hand.profile.start
        else:
            self._plan = plan  # started: arming news no longer matter
            if plan[1] is not None and self._steps >= plan[1]:
                self._let_go(t)
                return
            motion = self.hand.profile.motion(t - plan[0])
        body.set_state(motion.state)
        self._force = motion.specific_force

    def _let_go(self, t: float) -> None:
        profile = self.hand.profile
        self.body.set_state(profile.motion(profile.release).state)
        self.held = False
        self.released_at = t
        self.vehicle.events.append((t, "release"))

    def _schedule(self, dt: float):
        """(start time, release step or None) of the action, None while it waits for the arming.
        The release falls on a physics step (the first at or after the nominal instant) and the
        start is moved as much, so that the body is let go from exactly the release state."""
        t0 = self.hand.start_time(self.vehicle.armed_at)
        if t0 is None:
            return None
        release = self.hand.profile.release
        if release is None:
            return t0, None
        step = math.ceil((t0 + release) / dt - 1e-9)
        return step * dt - release, step
