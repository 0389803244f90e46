"""Pirouettes: N full 360 deg loops about the body pitch axis, then back to hover where they began.

    loops = Pirouette(model, params, loops=2, t0=t, state=state, heading=psi)
    ref = loops.sample(t, state)        # every position-loop tick from t0 on
    loops.phase(t), loops.done(t)

Pure logic (no I/O, no clock): times are the ones given, `state` is the vehicle's estimate.

Phases (the stages of a flip as flight controllers fly it: climb, spin, recover):
  climb   flown on position: straight up from the starting point, the acceleration rising
          smoothly to the upright thrust PIR_THR_MAX, until the vertical speed the loops will
          spend is banked (the loops end as fast downward as they began upward, at about the
          height they began);
  loop    flown on attitude: q_d = q_z (x) exp(theta(s) e_y / 2), theta from 0 to 2 pi N (sign
          PIR_DIR) through a smoothed trapezoid of pitch acceleration, cruising at the peak rate
          in between; w_d = theta' e_y (the exact body rate of q_d), thrust scheduled on the
          reference attitude: PIR_THR_MAX of full thrust when upright falling as cos(theta) to a
          floor while the thrust points down, never below what the pitch torque needs;
  brake   flown on position: from the measured state at the loop's end, the velocity brought
          to zero along its own direction as hard as PIR_THR_MAX allows, ramped like the climb;
  return  flown on position: a minimum-jerk move back to the starting point;
  hover   the starting point (done).

Sized from the VehicleModel: the peak pitch acceleration the rotors can give (n l f_max / 2 / J_y
at half collective, l the mean rotor lever about the pitch axis) scaled by PIR_ACC_FRAC, the
acceleration ramps no shorter than PIR_LAG_MULT motor time constants, the thrusts from n f_max.

Continuity: q_d is one continuous curve through the loops (it ends at (-1)^N q_z, never flipped
back), q_z takes the sign nearest the vehicle's attitude at t0, and the position phases after the
loops carry q_yaw = (-1)^N q_z: a caller that takes over afterwards should pass its own yaw
quaternion through make_continuous (companion/reference.py) against `final_q_yaw`.
"""

from __future__ import annotations

import math

from companion.control.base import Reference, Vec3, VehicleModel, VehicleState
from companion.control.common import G
from companion.params import Param, ParamSet
from companion.quat import mul
from companion.reference import make_continuous, yaw_quaternion

PIROUETTE_PARAMS = [
    Param("PIR_RATE_MAX", 720.0, "deg/s", "peak pitch rate of the loops (chosen: below a 2000 deg/s gyro "
          "range with margin; the airframe's acceleration may keep the peak lower)", min=30.0, max=2000.0),
    Param("PIR_ACC_FRAC", 0.5, "", "share of the airframe's peak pitch acceleration (n l f_max / 2 / J_y) "
          "used to spin up and down (chosen)", min=0.05, max=1.0),
    Param("PIR_LAG_MULT", 5.0, "", "acceleration ramps last at least this many motor time constants "
          "(chosen), so the rotors can follow the torque", min=0.0, max=50.0),
    Param("PIR_THR_MAX", 0.85, "", "largest planned thrust, share of full thrust n f_max: upright in the loops, "
          "climbing before them, braking after (chosen: the rest is the feedback's)", min=0.1, max=1.0),
    Param("PIR_THR_MIN", 0.25, "", "thrust floor while the thrust points down, share of hover thrust "
          "(chosen; the torque need may raise it)", min=0.0, max=2.0),
    Param("PIR_TRQ_MARGIN", 1.5, "", "collective kept for the pitch torque: this many times the "
          "least that makes the feed-forward torque J_y theta'' (chosen)", min=1.0, max=5.0),
    Param("PIR_CLIMB_GAIN", 1.1, "", "climb speed before the loops, share of half the vertical speed "
          "the loops are predicted to spend (1: they end at about their starting height; 0: no climb; "
          "chosen 1.1: flown loops, lagging their reference, spend a little more)", min=0.0, max=2.0),
    Param("PIR_RET_ACC", 1.0, "m/s^2", "peak acceleration of the move back to the starting point "
          "(chosen)", min=0.05, max=20.0),
    Param("PIR_DIR", 1, "", "1: nose down first (positive pitch about body y); -1: nose up first",
          min=-1, max=1, integer=True),
]

MAX_LOOPS = 3
_GRID = 0.001  # s, step of the tabulated loop profile
_PREDICT_DT = 0.002  # s, step of the predicted loop path
_MIN_RAMP = 0.05  # s, shortest acceleration ramp whatever the motor lag
_MIN_RETURN = 1.0  # s
_ZERO = (0.0, 0.0, 0.0)


def pirouette_params(params) -> ParamSet:
    """The PIR_* values out of `params`: None (defaults), a ParamSet holding them (a mode's, which
    may hold others too) or a dict (names other than PIR_* are left out; a bad PIR_* name or
    value raises ParamError)."""
    if params is None:
        return ParamSet(PIROUETTE_PARAMS)
    if isinstance(params, ParamSet):
        values = {p.name: params[p.name] for p in PIROUETTE_PARAMS if p.name in params.values}
    else:
        values = {k: v for k, v in dict(params).items() if str(k).startswith("PIR_")}
    return ParamSet(PIROUETTE_PARAMS, values)


def _smooth(u: float) -> float:
    """0 -> 1 as (1 - cos(pi u)) / 2 for u in 0..1."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return 0.5 * (1.0 - math.cos(math.pi * u))


def pitch_authority(model: VehicleModel) -> tuple[float, float]:
    """(lever l, peak pitch acceleration): l = mean |x| of the rotors (m, torque per N of differential
    thrust per rotor), peak = n l f_max / 2 / J_y (rad/s^2) at half collective, where each rotor
    can go f_max / 2 either way."""
    n = len(model.rotors)
    lever = sum(abs(r.position[0]) for r in model.rotors) / n
    return lever, n * lever * model.max_rotor_thrust / 2.0 / model.inertia[1]


class LoopProfile:
    """theta(s) of the loops: a smoothed trapezoid of pitch acceleration (ramp `ramp`, plateau,
    ramp) up to the peak rate, a cruise, and the mirror image down; tabulated every _GRID s."""

    def __init__(self, angle: float, accel: float, rate_max: float, ramp: float):
        if not (angle > 0.0 and accel > 0.0 and rate_max > 0.0 and ramp > 0.0):
            raise ValueError("a loop profile needs a positive angle, acceleration, rate and ramp")
        self.angle = angle
        # spin-up time T_up = ramp + w / accel covers w T_up / 2; up + down: w (ramp + w / accel) = angle
        w = 0.5 * accel * (-ramp + math.sqrt(ramp * ramp + 4.0 * angle / accel))
        w = min(w, rate_max)
        hold = w / accel - ramp
        if hold < 0.0:  # too short for a plateau: two ramps only, at a lower peak acceleration
            w = min(rate_max, angle / (2.0 * ramp))
            hold, accel = 0.0, w / ramp
        self.rate, self.accel, self.ramp, self.hold = w, accel, ramp, hold
        self.spin_up = 2.0 * ramp + hold
        self.cruise = max(0.0, (angle - w * self.spin_up) / w)
        self.duration = 2.0 * self.spin_up + self.cruise
        self._tabulate()

    def acceleration(self, s: float) -> float:
        """theta'' at s (rad/s^2), by the analytic shape."""
        up, r = self.spin_up, self.ramp
        if s < 0.0 or s > self.duration:
            return 0.0
        sign = 1.0
        if s > up + self.cruise:
            s, sign = self.duration - s, -1.0
        elif s > up:
            return 0.0
        if s < r:
            return sign * self.accel * _smooth(s / r)
        if s < r + self.hold:
            return sign * self.accel
        return sign * self.accel * _smooth((up - s) / r)

    def _tabulate(self):
        n = int(math.ceil(self.duration / _GRID)) + 1
        th, w, a = [0.0], [0.0], [self.acceleration(0.0)]
        for k in range(1, n):
            a1 = self.acceleration(k * _GRID)
            w1 = w[-1] + 0.5 * (a[-1] + a1) * _GRID
            th.append(th[-1] + 0.5 * (w[-1] + w1) * _GRID + (a[-1] - a1) * _GRID * _GRID / 12.0)
            w.append(w1)
            a.append(a1)
        # the numerical ends land within micro-radians of the angle; scale so it is exact
        k = self.angle / th[-1]
        self._theta, self._w, self._a = [x * k for x in th], [x * k for x in w], [x * k for x in a]

    def at(self, s: float) -> tuple[float, float, float]:
        """(theta, theta', theta'') at s, linearly interpolated in the table."""
        if s <= 0.0:
            return 0.0, 0.0, 0.0
        x = s / _GRID
        i = int(x)
        if i >= len(self._theta) - 1:
            return self.angle, 0.0, 0.0
        f = x - i
        th, w, a = self._theta, self._w, self._a
        return (th[i] + f * (th[i + 1] - th[i]), w[i] + f * (w[i + 1] - w[i]), a[i] + f * (a[i + 1] - a[i]))


class SpeedChange:
    """A smooth change of speed by `dv` (> 0, m/s) along a line: the acceleration rises as
    (1 - cos) over `ramp` to `acc`, is held, and (fall=True) comes back down the same way; a
    lower peak when the ramps alone would overshoot dv.  `at(s)` -> (distance, speed, accel)."""

    def __init__(self, dv: float, acc: float, ramp: float, fall: bool):
        if not ramp > 0.0:
            raise ValueError("a speed change needs a positive ramp")
        self.fall = fall
        ramps = ramp if fall else 0.5 * ramp  # speed gained on the ramps per unit of acc
        if dv <= 0.0 or acc <= 0.0:
            self.acc, self.ramp, self.hold, self.duration = 0.0, 0.0, 0.0, 0.0
            return
        if acc * ramps > dv:
            acc = dv / ramps
        self.acc, self.ramp = acc, ramp
        self.hold = (dv - acc * ramps) / acc
        self.duration = (2.0 if fall else 1.0) * ramp + self.hold

    def at(self, s: float) -> tuple[float, float, float]:
        A, r = self.acc, self.ramp
        if s <= 0.0 or A == 0.0:
            return 0.0, 0.0, 0.0
        k = math.pi / r
        if s < r:  # a = A (1 - cos(k s)) / 2
            return (0.5 * A * (0.5 * s * s - (1.0 - math.cos(k * s)) / (k * k)),
                    0.5 * A * (s - math.sin(k * s) / k), A * _smooth(s / r))
        x = 0.5 * A * (0.5 * r * r - 2.0 / (k * k))
        v = 0.5 * A * r
        u = min(s - r, self.hold)
        x, v = x + v * u + 0.5 * A * u * u, v + A * u
        if not self.fall or s < r + self.hold:
            extra = s - r - self.hold  # past the end (no fall): coast at the final speed
            return (x + v * extra, v, 0.0) if extra > 0.0 else (x, v, A)
        u = min(s - r - self.hold, r)  # a = A (1 + cos(k u)) / 2
        x = x + v * u + 0.5 * A * (0.5 * u * u + (1.0 - math.cos(k * u)) / (k * k))
        v = v + 0.5 * A * (u + math.sin(k * u) / k)
        extra = s - self.duration
        if extra > 0.0:
            return x + v * extra, v, 0.0
        return x, v, 0.5 * A * (1.0 + math.cos(k * u))


def _along(d: Vec3, thrust_per_mass: float) -> float:
    """The largest acceleration A along unit d with |A d + g e_z| = thrust_per_mass (0: none)."""
    dz = d[2]
    root = G * G * dz * dz - G * G + thrust_per_mass * thrust_per_mass
    return max(0.0, -G * dz + math.sqrt(root)) if root >= 0.0 else 0.0


def _unit(v):
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (0.0, 0.0, 0.0) if n == 0.0 else (v[0] / n, v[1] / n, v[2] / n), n


class Pirouette:
    """`loops` pitch loops started at t0 from `state`, front along `heading` (rad, thesis frame)."""

    def __init__(self, model: VehicleModel, params, loops: int, t0: float, state: VehicleState,
                 heading: float):
        if isinstance(loops, bool) or not isinstance(loops, int) or not 1 <= loops <= MAX_LOOPS:
            raise ValueError(f"loops must be 1, 2 or 3, got {loops!r}")
        p = pirouette_params(params)
        self.model, self.loops, self.t0 = model, loops, t0
        self.start = tuple(state.p)
        m, n, f_max = model.mass, len(model.rotors), model.max_rotor_thrust
        self.hover_thrust, self.full_thrust = m * G, n * f_max
        if self.full_thrust <= self.hover_thrust:
            raise ValueError(f"the airframe cannot hover (full thrust {self.full_thrust:.3g} N, "
                             f"weight {self.hover_thrust:.3g} N)")
        self.lever, peak = pitch_authority(model)
        self.direction = -1.0 if p["PIR_DIR"] < 0 else 1.0
        self.ramp = max(_MIN_RAMP, p["PIR_LAG_MULT"] * model.motor_time_constant)
        self.profile = LoopProfile(2.0 * math.pi * loops, p["PIR_ACC_FRAC"] * peak,
                                   math.radians(p["PIR_RATE_MAX"]), self.ramp)
        self.thr_hi = p["PIR_THR_MAX"] * self.full_thrust
        self.thr_floor = min(p["PIR_THR_MIN"] * self.hover_thrust, self.thr_hi)
        self.trq_margin = p["PIR_TRQ_MARGIN"]
        self.return_acc = p["PIR_RET_ACC"]
        # q_z with the sign nearest the vehicle's attitude, so the reference starts where it is
        self.q_z = make_continuous(yaw_quaternion(heading), tuple(state.q))
        self.final_q_yaw = self.q_z if loops % 2 == 0 else tuple(-c for c in self.q_z)
        w, _, _, z = self.q_z
        self.forward = (w * w - z * z, 2.0 * w * z, 0.0)  # rotate(q_z, e_x)
        # the loops change the velocity by dv (in the loop plane: forward, up); the climb banks
        # -k dv / 2: with k = 1 they end with +dv / 2, as fast down as they began up, at about the
        # same height (k > 1: a margin for the loops as flown, which spend a little more)
        self._table = self._predict_loop()
        dv_f, dv_z = self._table[-1][2:]
        k = -0.5 * p["PIR_CLIMB_GAIN"]
        fx, fy, _ = self.forward
        self.bank = (k * dv_f * fx, k * dv_f * fy, k * dv_z)
        direction, speed = _unit(self.bank)
        self._climb_dir = direction
        self.climb = SpeedChange(speed, _along(direction, self.thr_hi / m), self.ramp, fall=False)
        self.loop_start = t0 + self.climb.duration
        self.loop_end = self.loop_start + self.profile.duration
        d, _, _ = self.climb.at(self.climb.duration)
        self.entry = tuple(a + d * b for a, b in zip(self.start, direction))
        self._exit = None  # (t, p, v) measured at the loops' end: the recovery is planned from it
        self.brake = None
        self._brake_dir = _ZERO
        self._stop = self.start
        self._return_time = 0.0

    # ------------------------------------------------------------------ planning

    def loop_thrust(self, theta: float, accel: float) -> float:
        """Thrust of the loop at pitch angle theta with pitch acceleration accel (N): upright thrust
        falling as cos(theta) to the floor, never below what the feed-forward torque needs (the
        rotors of one side at >= 0) nor above what leaves that torque room under full thrust."""
        thrust = self.thr_floor + (self.thr_hi - self.thr_floor) * max(0.0, math.cos(theta))
        need = self.trq_margin * self.model.inertia[1] * abs(accel) / self.lever
        return min(max(thrust, need), max(need, self.full_thrust - need))

    def _predict_loop(self) -> list:
        """(forward, up, v_forward, v_up) every _PREDICT_DT s of the loops flown as scheduled from
        rest, the motors lagging (first order), no drag: what the loops do to the velocity."""
        m, tau = self.model.mass, self.model.motor_time_constant
        k = _PREDICT_DT / (tau + _PREDICT_DT)
        x = z = vx = vz = 0.0
        thrust = self.thr_hi
        table = [(0.0, 0.0, 0.0, 0.0)]
        steps = int(math.ceil(self.profile.duration / _PREDICT_DT))
        for i in range(steps):
            theta, _, accel = self.profile.at((i + 0.5) * _PREDICT_DT)
            thrust += (self.loop_thrust(theta, accel) - thrust) * k
            th = self.direction * theta
            vx1 = vx + thrust * math.sin(th) / m * _PREDICT_DT
            vz1 = vz + (thrust * math.cos(th) / m - G) * _PREDICT_DT
            x, z = x + 0.5 * (vx + vx1) * _PREDICT_DT, z + 0.5 * (vz + vz1) * _PREDICT_DT
            vx, vz = vx1, vz1
            table.append((x, z, vx, vz))
        return table

    def _plan_recovery(self, t: float, state: VehicleState | None) -> None:
        """Brake from the state at the loops' end (the predicted one without an estimate) along
        its velocity, as hard as PIR_THR_MAX allows, then return to the start."""
        if state is None:
            p, v = self._loop_path(self.profile.duration)
        else:
            p, v = tuple(state.p), tuple(state.v)
        self._exit = (t, p, v)
        back, speed = _unit(tuple(-c for c in v))
        self._brake_dir = back
        self.brake = SpeedChange(speed, _along(back, self.thr_hi / self.model.mass), self.ramp, fall=True)
        d, _, _ = self.brake.at(self.brake.duration)
        self._stop = tuple(pe + ve * self.brake.duration + d * b for pe, ve, b in zip(p, v, back))
        dist = math.sqrt(sum((a - b) ** 2 for a, b in zip(self._stop, self.start)))
        self._return_time = max(_MIN_RETURN, math.sqrt(5.7735 * dist / self.return_acc))  # quintic: 5.77 d / T^2

    def _loop_path(self, s: float):
        """Predicted position and velocity s into the loops."""
        i = min(len(self._table) - 1, max(0, int(round(s / _PREDICT_DT))))
        x, z, vx, vz = self._table[i]
        fx, fy, _ = self.forward
        b = self.bank
        e = self.entry
        return ((e[0] + b[0] * s + fx * x, e[1] + b[1] * s + fy * x, e[2] + b[2] * s + z),
                (b[0] + fx * vx, b[1] + fy * vx, b[2] + vz))

    # ------------------------------------------------------------------ sampling

    def phase(self, t: float) -> str:
        """climb, loop, brake, return or hover (done)."""
        if t < self.loop_start:
            return "climb"
        if t < self.loop_end:
            return "loop"
        if self._exit is None:
            return "brake"
        s = t - self._exit[0]
        if s < self.brake.duration:
            return "brake"
        if s < self.brake.duration + self._return_time:
            return "return"
        return "hover"

    def done(self, t: float) -> bool:
        """The loops are flown and the reference is back at the starting point."""
        return self.phase(t) == "hover"

    def sample(self, t: float, state: VehicleState | None = None) -> Reference:
        if t < self.loop_start:
            d, v, a = self.climb.at(t - self.t0)
            u = self._climb_dir
            return Reference(tuple(p + d * c for p, c in zip(self.start, u)), tuple(v * c for c in u),
                             tuple(a * c for c in u), self.q_z)
        if t < self.loop_end:
            return self._loop_reference(t - self.loop_start)
        if self._exit is None:
            self._plan_recovery(t, state)
        q_yaw = self.final_q_yaw
        t_exit, pe, ve = self._exit
        s = t - t_exit
        if s < self.brake.duration:
            d, v, a = self.brake.at(s)
            u = self._brake_dir
            return Reference(tuple(p + w * s + d * c for p, w, c in zip(pe, ve, u)),
                             tuple(w + v * c for w, c in zip(ve, u)), tuple(a * c for c in u), q_yaw)
        s -= self.brake.duration
        if s < self._return_time:
            T = self._return_time
            u = s / T
            k = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)  # minimum jerk, rest to rest
            dk = 30.0 * u * u * (1.0 - u) ** 2 / T
            ddk = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (T * T)
            d = tuple(b - a for a, b in zip(self._stop, self.start))
            return Reference(tuple(a + k * e for a, e in zip(self._stop, d)), tuple(dk * e for e in d),
                             tuple(ddk * e for e in d), q_yaw)
        return Reference(self.start, _ZERO, _ZERO, q_yaw)

    def _loop_reference(self, s: float) -> Reference:
        theta, rate, accel = self.profile.at(s)
        half = 0.5 * self.direction * theta
        q = mul(self.q_z, (math.cos(half), 0.0, math.sin(half), 0.0))  # pitch about body y after the heading
        p, v = self._loop_path(s)  # flown on attitude: the predicted path, for logs and plots
        return Reference(p, v, _ZERO, self.q_z, q=q, w=(0.0, self.direction * rate, 0.0),
                         thrust=self.loop_thrust(theta, accel))
