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
          to zero with a smooth deceleration (peak PIR_BRAKE_ACC of the thrust margin);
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

from companion.control.base import Reference, VehicleModel, VehicleState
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
    Param("PIR_THR_MAX", 0.85, "", "thrust when upright, share of full thrust n f_max (chosen)", min=0.1, max=1.0),
    Param("PIR_THR_MIN", 0.25, "", "thrust floor while the thrust points down, share of hover thrust "
          "(chosen; the torque need may raise it)", min=0.0, max=2.0),
    Param("PIR_TRQ_MARGIN", 1.5, "", "collective kept for the pitch torque: this many times the "
          "least that makes the feed-forward torque J_y theta'' (chosen)", min=1.0, max=5.0),
    Param("PIR_CLIMB_GAIN", 1.0, "", "climb speed before the loops, share of half the vertical speed "
          "the loops spend (1: they end at about their starting height; 0: no climb)", min=0.0, max=2.0),
    Param("PIR_BRAKE_ACC", 0.6, "", "peak deceleration after the loops, share of the thrust margin "
          "n f_max / m - g (chosen)", min=0.05, max=1.0),
    Param("PIR_RET_ACC", 1.0, "m/s^2", "peak acceleration of the move back to the starting point "
          "(chosen)", min=0.05, max=20.0),
    Param("PIR_DIR", 1, "", "1: nose down first (positive pitch about body y); -1: nose up first",
          min=-1, max=1, integer=True),
]

MAX_LOOPS = 3
_GRID = 0.001  # s, step of the tabulated loop profile
_MIN_RAMP = 0.05  # s, shortest acceleration ramp whatever the motor lag
_MIN_BRAKE = 0.3  # s
_MIN_RETURN = 1.0  # s
_ZERO = (0.0, 0.0, 0.0)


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
        self.angle = angle
        # spin-up time T_up = ramp + w / accel covers w T_up / 2; up + down: w (ramp + w / accel) = angle
        w = 0.5 * accel * (-ramp + math.sqrt(ramp * ramp + 4.0 * angle / accel))
        w = min(w, rate_max)
        hold = w / accel - ramp
        if hold < 0.0:  # too short for a plateau: two ramps only, at a lower peak acceleration
            w = min(rate_max, math.sqrt(angle * accel / 2.0) if ramp <= 0.0 else angle / (2.0 * ramp))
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
        if r <= 0.0:
            return sign * self.accel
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


class Pirouette:
    """`loops` pitch loops started at t0 from `state`, front along `heading` (rad, thesis frame)."""

    def __init__(self, model: VehicleModel, params, loops: int, t0: float, state: VehicleState,
                 heading: float):
        if isinstance(loops, bool) or not isinstance(loops, int) or not 1 <= loops <= MAX_LOOPS:
            raise ValueError(f"loops must be 1, 2 or 3, got {loops!r}")
        p = params if isinstance(params, ParamSet) else ParamSet(PIROUETTE_PARAMS, params)
        self.model, self.loops, self.t0 = model, loops, t0
        self.start = tuple(state.p)
        m, n, f_max = model.mass, len(model.rotors), model.max_rotor_thrust
        self.hover_thrust = m * G
        full = n * f_max
        if full <= self.hover_thrust:
            raise ValueError(f"the airframe cannot hover (full thrust {full:.3g} N, weight {self.hover_thrust:.3g} N)")
        self.lever, peak = pitch_authority(model)
        self.direction = -1.0 if p["PIR_DIR"] < 0 else 1.0
        ramp = max(_MIN_RAMP, p["PIR_LAG_MULT"] * model.motor_time_constant)
        self.profile = LoopProfile(2.0 * math.pi * loops, p["PIR_ACC_FRAC"] * peak,
                                   math.radians(p["PIR_RATE_MAX"]), ramp)
        self.thr_hi = p["PIR_THR_MAX"] * full
        self.thr_floor = min(p["PIR_THR_MIN"] * self.hover_thrust, self.thr_hi)
        self.trq_margin = p["PIR_TRQ_MARGIN"]
        self.full_thrust = full
        # q_z with the sign nearest the vehicle's attitude, so the reference starts where it is
        self.q_z = make_continuous(yaw_quaternion(heading), tuple(state.q))
        self.final_q_yaw = self.q_z if loops % 2 == 0 else tuple(-c for c in self.q_z)
        # vertical speed the loops spend (flown as scheduled, the motors lagging), banked by the climb
        dv, self._drift = self._predict_loop()
        self.climb_speed = p["PIR_CLIMB_GAIN"] * max(0.0, -dv[2]) / 2.0
        self._plan_climb(ramp)
        self.brake_acc = p["PIR_BRAKE_ACC"] * (full / m - G)
        self.return_acc = p["PIR_RET_ACC"]
        self.loop_start = t0 + self.climb_time
        self.loop_end = self.loop_start + self.profile.duration
        self._exit = None  # (t, p, v) measured at the loop's end; the recovery is planned from it
        self._brake_time = self._return_time = 0.0
        self._stop = self.start

    # ------------------------------------------------------------------ planning

    def loop_thrust(self, theta: float, accel: float) -> float:
        """Thrust of the loop at pitch angle theta with pitch acceleration accel (N)."""
        c = math.cos(theta)
        thrust = self.thr_floor + (self.thr_hi - self.thr_floor) * max(0.0, c)
        need = self.trq_margin * self.model.inertia[1] * abs(accel) / self.lever  # rotors of a side >= 0
        return min(max(thrust, need), max(need, self.full_thrust - need))

    def _predict_loop(self):
        """Velocity change over the loops (inertial, m/s) and the position offset from the
        ballistic start, flown as scheduled with the motors' first-order lag; no drag."""
        m, tau = self.model.mass, self.model.motor_time_constant
        vx = vz = x = z = 0.0
        thrust = self.thr_hi
        s, dt = 0.0, 0.002
        table = []
        while s < self.profile.duration:
            theta, _, accel = self.profile.at(s)
            target = self.loop_thrust(theta, accel)
            thrust += (target - thrust) * (dt / (tau + dt)) if tau > 0.0 else target - thrust
            th = self.direction * theta
            ax, az = thrust * math.sin(th) / m, thrust * math.cos(th) / m - G
            vx, vz = vx + ax * dt, vz + az * dt
            x, z = x + vx * dt, z + vz * dt
            table.append((x, z, vx, vz))
            s += dt
        return (vx, 0.0, vz), table

    def _plan_climb(self, ramp: float) -> None:
        """Climb acceleration: rises smoothly over `ramp` to a_c = thr_hi / m - g, held until the
        climb speed is reached (lower a_c when the ramp alone would overshoot it)."""
        a_c = self.thr_hi / self.model.mass - G
        v = self.climb_speed
        if v <= 0.0 or a_c <= 0.0:
            self.climb_acc, self.climb_ramp, self.climb_hold, self.climb_time = 0.0, 0.0, 0.0, 0.0
            self.climb_speed = 0.0
            return
        if a_c * ramp / 2.0 > v:
            a_c = 2.0 * v / ramp
        self.climb_acc, self.climb_ramp = a_c, ramp
        self.climb_hold = (v - a_c * ramp / 2.0) / a_c
        self.climb_time = ramp + self.climb_hold

    def _climb(self, s: float):
        """(height, speed, acceleration) s into the climb."""
        a, r = self.climb_acc, self.climb_ramp
        if s <= 0.0 or a == 0.0:
            return 0.0, 0.0, 0.0
        s = min(s, self.climb_time)
        if s < r:  # a(s) = a (1 - cos(pi s / r)) / 2
            k = math.pi / r
            v = 0.5 * a * (s - math.sin(k * s) / k)
            h = 0.5 * a * (s * s / 2.0 - (1.0 - math.cos(k * s)) / (k * k))
            return h, v, a * _smooth(s / r)
        h_r, v_r = 0.5 * a * (r * r / 2.0 - 2.0 / (math.pi / r) ** 2), 0.5 * a * r
        d = s - r
        return h_r + v_r * d + 0.5 * a * d * d, v_r + a * d, a

    def _plan_recovery(self, t: float, state: VehicleState | None) -> None:
        if state is None:  # no estimate given: the predicted exit state
            h, v, _ = self._climb(self.climb_time)
            x, z, vx, vz = self._drift[-1] if self._drift else (0.0, 0.0, 0.0, 0.0)
            c, s_ = self._forward()
            p = (self.start[0] + c * x, self.start[1] + s_ * x, self.start[2] + h + v * self.profile.duration + z)
            vel = (c * vx, s_ * vx, v + vz)
        else:
            p, vel = tuple(state.p), tuple(state.v)
        self._exit = (t, p, vel)
        speed = math.sqrt(sum(c * c for c in vel))
        self._brake_time = max(_MIN_BRAKE, 1.5 * speed / self.brake_acc)  # peak of the smooth brake: 1.5 v / T
        T = self._brake_time
        # p(u) = p_e + v_e T (u - u^3 + u^4 / 2) for v(u) = v_e (1 - S(u)), S = 3u^2 - 2u^3: distance v_e T / 2
        self._stop = tuple(pe + 0.5 * ve * T for pe, ve in zip(p, vel))
        d = math.sqrt(sum((a - b) ** 2 for a, b in zip(self._stop, self.start)))
        self._return_time = max(_MIN_RETURN, math.sqrt(5.7735 * d / self.return_acc))  # quintic peak 5.77 d / T^2

    def _forward(self):
        """Unit heading in the horizontal plane (cos psi, sin psi) of q_z."""
        w, _, _, z = self.q_z
        return w * w - z * z, 2.0 * w * z

    # ------------------------------------------------------------------ sampling

    def phase(self, t: float) -> str:
        if t < self.loop_start:
            return "climb"
        if t < self.loop_end:
            return "loop"
        if self._exit is None:
            return "brake"
        s = t - self._exit[0]
        if s < self._brake_time:
            return "brake"
        if s < self._brake_time + self._return_time:
            return "return"
        return "hover"

    def done(self, t: float) -> bool:
        """The loops are flown and the vehicle is back over the starting point (in the reference)."""
        return self.phase(t) == "hover"

    def sample(self, t: float, state: VehicleState | None = None) -> Reference:
        if t < self.loop_start:
            h, v, a = self._climb(t - self.t0)
            x, y, z = self.start
            return Reference((x, y, z + h), (0.0, 0.0, v), (0.0, 0.0, a), self.q_z)
        if t < self.loop_end:
            return self._loop_reference(t - self.loop_start)
        if self._exit is None:
            self._plan_recovery(t, state)
        s = t - self._exit[0]
        q_yaw = self.final_q_yaw
        if s < self._brake_time:
            T = self._brake_time
            u = s / T
            _, pe, ve = self._exit
            dist, keep = T * (u - u ** 3 + 0.5 * u ** 4), 1.0 - (3.0 * u * u - 2.0 * u ** 3)
            dec = -(6.0 * u - 6.0 * u * u) / T
            return Reference(tuple(a + b * dist for a, b in zip(pe, ve)), tuple(b * keep for b in ve),
                             tuple(b * dec for b in ve), q_yaw)
        s -= self._brake_time
        if s < self._return_time:
            T = self._return_time
            u = s / T
            k = 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5
            dk = (30 * u ** 2 - 60 * u ** 3 + 30 * u ** 4) / T
            ddk = (60 * u - 180 * u ** 2 + 120 * u ** 3) / (T * T)
            d = tuple(b - a for a, b in zip(self._stop, self.start))
            return Reference(tuple(a + k * e for a, e in zip(self._stop, d)), tuple(dk * e for e in d),
                             tuple(ddk * e for e in d), q_yaw)
        return Reference(self.start, _ZERO, _ZERO, q_yaw)

    def _loop_reference(self, s: float) -> Reference:
        theta, rate, accel = self.profile.at(s)
        th, w = self.direction * theta, self.direction * rate
        half = 0.5 * th
        c, sn = math.cos(half), math.sin(half)
        q = mul(self.q_z, (c, 0.0, sn, 0.0))  # pitch about body y after the heading
        thrust = self.loop_thrust(theta, accel)
        # position and velocity: the ballistic path predicted for the loops (logs, plots)
        i = min(len(self._drift) - 1, int(s / 0.002)) if self._drift else -1
        x, z, vx, vz = self._drift[i] if i >= 0 else (0.0, 0.0, 0.0, 0.0)
        h, v, _ = self._climb(self.climb_time)
        fx, fy = self._forward()
        p = (self.start[0] + fx * x, self.start[1] + fy * x, self.start[2] + h + v * s + z)
        vel = (fx * vx, fy * vx, v + vz)
        return Reference(p, vel, _ZERO, self.q_z, q=q, w=(0.0, w, 0.0), thrust=thrust)

