"""The hand-toss switching law of §4.3 (docs/thesis.md S7): recovery reference, user reference,
continuous tanh gates, the sliding-mode attitude law (4.49) and the altitude recovery (4.58)-(4.63).

    law = ThesisToss(model, params)          # params: a dict or a ParamSet holding the TH_* names
    law.start(t)                             # THROW entered, armed, motors stopped: t_0 of (4.52), (4.55)
    step = law.update(t, dt, accel, state, z_usr, q_usr)   # every attitude tick -> ThrowStep
    law.released(t)                          # optional: a detector confirmed the vehicle left the hand

Inputs: accel the measured specific force (body, m/s^2; ~0 in free fall, ~g at rest), state the
estimate (thesis frame), z_usr the altitude to hold (local z, m), q_usr the user's or mission's
attitude (None: level at the current heading).  Pure: no I/O, no clock; time arrives as t, dt.

The equations, in the order update() evaluates them:
    gamma_mu = tanh(zeta_mu int_t0 (tanh(beta_mu(|a| - alpha_mu)) + 1) dt)          (4.55)
    gamma_a  = (tanh(beta_a(|a| - alpha_a)) + 1) / 2                                 (4.47)
    n_z^B = q* (x) n_z (x) q,  q_b = shortest turn n_z^B -> n_z,  q_r = q (x) q_b*   (4.38)-(4.40)
    q_j = sign(pi - |2 ln(q_usr* (x) q)|) q_usr                                      (4.41) [P]
    gamma_th = (tanh(beta_th(alpha_th - |2 ln q_re|)) + 1) / 2,  q_re = q_r* (x) q   (4.50) [P]
    gamma_w  = (tanh(beta_w(alpha_w - |Omega|)) + 1) / 2                             (4.51) [P]
    gamma_R  = tanh(beta_R int_tz0 gamma_th gamma_w dt)                              (4.52) [P]
    q_d = q_r (x) q_xr (x) q_j (x) q_xj = q_r^(1 - gamma_R) (x) q_j^gamma_R          (4.42)-(4.44)
    tau = -K_d1 Omega - A_r Gamma(gamma_a K_p 2 ln(q_d* (x) q) + K_d2 Omega) + Omega x J Omega   (4.49)
          (additions: q taken TH_LAG ahead, gamma_a at TH_ALPHA_AT; below)
    z_d = z_0 - v_zr (t - t_z0) down to z_usr, z_0 = max(z(t_z0), z_min, z_usr)      (4.58)-(4.60)
    F_th = (-k_pz (z - z_d) - k_dz z' + m g) / cos(theta_xy) if cos > 0, else F_min   (4.62)-(4.63)
and the rotor-speed gate of (4.56) is gamma_mu (step.gate).

Readings ([P] default, each literal one selectable, docs/thesis.md S7):
    TH_QJ_LIT   (4.41) puts the vector 2 ln q_je inside sign(). [P]: its norm, the angle, with
                sign(0) = +1 (flip q_usr when q_usr* (x) q has a negative scalar part). 1: sign() of
                the quaternion pi - 2 ln q_je, read as its unit versor, multiplies q_usr: q_j is
                then q_usr turned by 2 atan(|theta_je| / pi), not the user's attitude.
    TH_GATE_LIT (4.50)-(4.51) as printed tend to 1 for a LARGE error and rate, so gamma_R grows
                while tumbling and stops once recovered, the opposite of (4.53). [P]: alpha - x.
    TH_GR_LIT   (4.52) integrates from t_0, when the vehicle waits in the hand: held level and still
                it already looks recovered and gamma_R reaches 1 before the throw. [P]: the integral
                starts at launch, at t_z0 below (the free fall after the push, or released()).
    TH_TZ0_LIT  (4.59) as printed makes t_z0 the end of an interval of gamma_a < 0.5 that starts at
                t_0; held in the hand gamma_a ~ 1, so t_z0 = t_0 and the descent ramp is spent in the
                hand. [P]: t_z0 is the first instant after launch (gamma_mu > 0.5, or released())
                at which gamma_a < 0.5: the onset of the free fall.
Launch, for the law: gamma_mu > 0.5 (the push of (4.55)), or released() (a drop, no push).

Airframes (TH_SCALE = 1, the CTL_SCALE rule of companion/control/sliding_mode.py): Table 4.4 was
flown on the AR.Drone 2, so K_d1 and the amplitude A_r (the torque terms outside Gamma) scale by
J_i / J_ardrone2,i, and the force terms k_pz, k_dz, F_min by m / m_ardrone2 (0.42 kg): every
airframe sees the AR.Drone's Omega_dot and z'' for the same errors.  The addition TH_LAG scales by the
motor time constant over the AR.Drone's 0.04 s (where the model knows it): on the x500 (0.019 s) 0.2 s
unscaled loses throws that 0.1 s recovers.  The addition to the rule for A_r (authority_scale): an
airframe with more tilt acceleration than the AR.Drone's (rotor torque / J_xx) gets A_r times that ratio,
capped at (0.04 s / tau_m)^2 and at least 1: the x500 (1.9x) and the Crazyflie (capped at 1.8x) turn a
thrown body about as fast as their rotors allow instead of at the AR.Drone's 7.7 rad/s.  K_p, K_d2 (inside Gamma) and
the gate thresholds (accelerations, angles, rates) do not scale.

k_pz, k_dz ([P], docs/thesis.md S7): read in SI (N/m, N s/m) Table 4.4's 0.6 and 0.25 would give the
0.42 kg AR.Drone 2 an altitude loop of 1.2 rad/s at damping 0.25, which brakes a 3 m/s fall over 1.6 m;
read in units of the full thrust (the AR.Drone's thrust command is a fraction of its maximum), 3.72 N/m
and 1.55 N s/m, the loop has 3 rad/s at damping 0.6.  The defaults take the second reading.

TH_ALPHA_AT (addition, < 0: the printed law): the gamma_a that weights the attitude term of (4.49) takes
this threshold (2 m/s^2) instead of alpha_a = g/2, so the rotors turn the body while they spin up rather
than from half a g of thrust on; gamma_a of the stages and of t_z0 keeps alpha_a.  TH_LAG (addition, 0:
the printed law): the attitude error is taken at the attitude TH_LAG ahead (_ahead below).

F_min (not given): while upside down the accelerometer reads |a| ~ F_min / m, and the attitude term
of (4.49) is weighted by gamma_a; with F_min / m below alpha_a = g/2 the law would only damp the rate
and never turn the body over.  TH_FMIN = 0.6 m g (2.47 N on the AR.Drone 2): |a| = 0.6 g puts
gamma_a at 0.99+, and the downward push stays well below the weight.
"""

from __future__ import annotations

from math import atan2, pi, sqrt, tanh

from companion.control.base import VehicleModel, VehicleState
from companion.control.sliding_mode import ARDRONE2_MASS, ardrone2_scale, spherical_saturation
from companion.control.throw_step import ThrowStep
from companion.params import Param, ParamSet
from companion.quat import conj, heading, mul, qexp, qlog, rotate_inv
from companion.reference import yaw_quaternion

G = 9.81
ARDRONE2_FULL_THRUST = 4 * 1.55  # N, all rotors of sitl/airframes/ardrone2.toml at full command
ARDRONE2_MOTOR_LAG = 0.04  # s, motor_time_constant of sitl/airframes/ardrone2.toml
ARDRONE2_TILT_ACCEL = 1.55 * 2 * 0.1319 / 0.006779  # rad/s^2: pitch, two rotors 0.1319 m ahead at full thrust

__all__ = ["ThesisToss", "PushGate", "PARAMS", "free_fall_gate", "recovery_reference", "user_reference",
           "blend", "stabilised_gate", "G"]


def _axes(prefix, values, unit, doc, thesis):
    return [Param(f"{prefix}_{axis}", v, unit, f"{doc}, {axis.lower()} axis", min=0.0, thesis=thesis)
            for axis, v in zip("XYZ", values)]


_SWITCH = dict(min=0, max=1, integer=True)
PARAMS = [
    Param("TH_ALPHA_A", G / 2, "m/s^2", "toss: free-fall threshold alpha_a of gamma_a (4.47)", min=0.0,
          thesis="Table 4.4 (g/2)"),
    Param("TH_BETA_A", 10.0, "s^2/m", "toss: steepness beta_a of gamma_a (4.47)", min=0.0, thesis="Table 4.4"),
    Param("TH_ALPHA_AT", 2.0, "m/s^2", "toss: threshold of the gamma_a that weights the attitude term of (4.49) "
          "(addition; < 0: TH_ALPHA_A, the printed law). Below g/2 the rotors turn the body while they spin up "
          "and at a low F_min; the stage and t_z0 gamma_a keep TH_ALPHA_A", min=-1.0),
    Param("TH_ALPHA_TH", pi / 4, "rad", "toss: recovered-attitude threshold alpha_theta of gamma_theta (4.50)",
          min=0.0, thesis="Table 4.4 (pi/4)"),
    Param("TH_BETA_TH", 10.0, "1/rad", "toss: steepness beta_theta of gamma_theta (4.50)", min=0.0,
          thesis="Table 4.4"),
    Param("TH_ALPHA_W", pi / 4, "rad/s", "toss: recovered-rate threshold alpha_Omega of gamma_Omega (4.51)",
          min=0.0, thesis="Table 4.4 (pi/4)"),
    Param("TH_BETA_W", 10.0, "s/rad", "toss: steepness beta_Omega of gamma_Omega (4.51)", min=0.0,
          thesis="Table 4.4"),
    Param("TH_ALPHA_MU", 2 * G, "m/s^2", "toss: push threshold alpha_mu of gamma_mu (4.55)", min=0.0,
          thesis="Table 4.4 (2g)"),
    Param("TH_BETA_MU", 10.0, "s^2/m", "toss: steepness beta_mu of gamma_mu (4.55)", min=0.0, thesis="Table 4.4"),
    Param("TH_ZETA_MU", 10.0, "1/s", "toss: rate zeta_mu of the gamma_mu integral (4.55)", min=0.0,
          thesis="Table 4.4"),
    Param("TH_BETA_R", 10.0, "1/s", "toss: rate beta_R of the gamma_R integral (4.52)", min=0.0, thesis="Table 4.4"),
    *_axes("TH_KP", (3.5, 3.5, 2.0), "1/rad", "toss: attitude gain K_p of (4.49) (inside Gamma)", "Table 4.4"),
    *_axes("TH_KD1", (0.065,) * 3, "N m s/rad", "toss: rate damping K_d1 of (4.49) on the AR.Drone 2 "
           "(times J/J_ardrone2 with TH_SCALE)", "Table 4.4"),
    *_axes("TH_KD2", (0.0325,) * 3, "s/rad", "toss: rate gain K_d2 of (4.49) (inside Gamma)",
           "Table 4.4 (0.5 K_d1)"),
    Param("TH_RAMP", 0.5, "N m", "toss: amplitude A_r of the Gamma term of (4.49) on the AR.Drone 2 (times "
          "J/J_ardrone2 with TH_SCALE; 1 = the printed law). The rate it turns at is about A_r/K_d1: 0.5 gives "
          "7.7 rad/s on the AR.Drone 2, where 0.25 (SM_RAMP's hover choice) turns an upside-down body too "
          "slowly to catch a throw", min=0.0),
    Param("TH_LAG", 0.2, "s", "toss: lag compensation for spinning throws (addition): the attitude error of "
          "(4.49) is taken at the attitude this far ahead (turned by the measured rate), so that the tilt "
          "torque of a body spinning about yaw is not applied late, and the turn is braked before it overshoots; "
          "0: the printed law. On a 3 rev/s spin of the AR.Drone 2 0.04 s (its motor time constant) leaves the "
          "tilt growing, 0.12 s brings it down; on 200 default throws (docs/TOSS.md) 0.2 s recovers the most "
          "(0.12: 91 %, 0.16-0.3 fewer); times tau_m/0.04 s with TH_SCALE (tau_m the motor time constant)", min=0.0, max=0.5),
    Param("TH_KPZ", round(0.6 * ARDRONE2_FULL_THRUST, 4), "N/m", "toss: altitude gain k_pz of (4.63) on the "
          "AR.Drone 2 (times m/0.42 kg with TH_SCALE): Table 4.4's 0.6 in units of the full thrust (6.2 N)",
          min=0.0, thesis="Table 4.4 (0.6 full thrust/m)"),
    Param("TH_KDZ", round(0.25 * ARDRONE2_FULL_THRUST, 4), "N s/m", "toss: vertical-speed gain k_dz of (4.63) on "
          "the AR.Drone 2 (times m/0.42 kg with TH_SCALE): Table 4.4's 0.25 in units of the full thrust",
          min=0.0, thesis="Table 4.4 (0.25 full thrust s/m)"),
    Param("TH_FMIN", round(0.6 * ARDRONE2_MASS * G, 4), "N", "toss: thrust floor F_min of (4.63) while the body "
          "points down, on the AR.Drone 2 (times m/0.42 kg with TH_SCALE); F_min/m must exceed TH_ALPHA_AT "
          "(TH_ALPHA_A for the printed gate) for (4.49) to turn the body over", min=0.0),
    Param("TH_VZR", 0.5, "m/s", "toss: descent speed v_zr of the altitude ramp (4.58)", min=0.01),
    Param("TH_ZMIN", 0.5, "m", "toss: least starting altitude z_min of the ramp (4.60), above the ground "
          "(home)", min=0.0),
    Param("TH_GR_DONE", 0.9, "", "toss: recovered once gamma_R exceeds this (the user reference has taken over)",
          min=0.01, max=0.999),
    Param("TH_SCALE", 1, "", "toss: 1: scale K_d1, A_r by J/J_ardrone2 and k_pz, k_dz, F_min by m/m_ardrone2 "
          "(the CTL_SCALE rule); 0: the gains as given", **_SWITCH),
    Param("TH_QJ_LIT", 0, "", "toss: 1: literal (4.41), sign() of the quaternion pi - 2 ln q_je; 0: sign of the "
          "angle pi - |2 ln q_je| [P] (docs/thesis.md S7 item 1)", **_SWITCH),
    Param("TH_GATE_LIT", 0, "", "toss: 1: gates (4.50)-(4.51) as printed (grow with the error); 0: reversed, "
          "alpha - x [P] (docs/thesis.md S7 item 2)", **_SWITCH),
    Param("TH_GR_LIT", 0, "", "toss: 1: the gamma_R integral (4.52) from t_0 (in the hand); 0: from launch [P] "
          "(docs/thesis.md S7 item 3)", **_SWITCH),
    Param("TH_TZ0_LIT", 0, "", "toss: 1: t_z0 by (4.59) as printed (t_0 when held); 0: the first free fall after "
          "launch [P] (docs/thesis.md S7 item 4)", **_SWITCH),
]
NAMES = tuple(p.name for p in PARAMS)


def max_tilt_torque(vehicle) -> float:
    """tau_max (N m): the smaller of the largest roll and pitch torques the rotors make (every rotor on one
    side of the axis at full thrust, the others off).  vehicle: a VehicleModel or an sitl Airframe."""
    f_max = vehicle.max_rotor_thrust
    roll = f_max * sum(r.position[1] for r in vehicle.rotors if r.position[1] > 0.0)  # tau_x = y f
    pitch = f_max * sum(r.position[0] for r in vehicle.rotors if r.position[0] > 0.0)  # |tau_y| = x f
    return min(roll, pitch)


def tilt_acceleration(model: VehicleModel) -> float:
    """rad/s^2: max_tilt_torque over J_xx."""
    return max_tilt_torque(model) / model.inertia[0]


def authority_scale(model: VehicleModel, enabled: bool) -> float:
    """The addition to the CTL_SCALE rule for A_r: an airframe that can tilt faster than the AR.Drone 2
    (tilt_acceleration) turns faster, as far as its motors answer faster: the factor is that ratio, at most
    (tau_m,ardrone2 / tau_m)^2 (the attitude loop's bandwidth grows with its square root), at least 1."""
    tau = model.motor_time_constant
    if not enabled or tau <= 0.0:
        return 1.0
    ratio = tilt_acceleration(model) / ARDRONE2_TILT_ACCEL
    return max(1.0, min(ratio, (ARDRONE2_MOTOR_LAG / tau) ** 2))


def lag_scale(model: VehicleModel, enabled: bool) -> float:
    """TH_LAG's airframe factor: the motor time constant over the AR.Drone 2's (1 when off or not known)."""
    tau = model.motor_time_constant
    return tau / ARDRONE2_MOTOR_LAG if enabled and tau > 0.0 else 1.0


def _norm(v) -> float:
    return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _angle(q) -> float:
    """|2 ln q| in [0, 2 pi]: the rotation angle of q read without changing its sign."""
    return 2.0 * atan2(_norm(q[1:]), q[0])


def _qpow(q, s: float):
    x, y, z = qlog(q)
    return qexp((x * s, y * s, z * s))


def free_fall_gate(a_norm: float, alpha: float, beta: float) -> float:
    """gamma_a of (4.47): ~1 above the threshold (held, thrust felt), ~0 below (free fall)."""
    return 0.5 * (tanh(beta * (a_norm - alpha)) + 1.0)


def stabilised_gate(x: float, alpha: float, beta: float, literal: bool = False) -> float:
    """gamma_theta (4.50) / gamma_Omega (4.51) of an angle or rate x: [P] ~1 when x < alpha (stabilised);
    literal: as printed, ~1 when x > alpha."""
    return 0.5 * (tanh(beta * ((x - alpha) if literal else (alpha - x))) + 1.0)


def recovery_reference(q):
    """(q_r, q_b) of (4.38)-(4.40): q_b the shortest body-frame turn of the inertial vertical onto the body
    z axis, q_r = q (x) q_b* the attitude with body z up reached by that turn.  Guards: upright,
    q_b = 1; upside down (no unique axis), a half turn about the body x axis."""
    nx, ny, nz = rotate_inv(q, (0.0, 0.0, 1.0))  # (4.38)
    # (4.39): axis n x e_z = (ny, -nx, 0), half-angle from the cosine n . e_z = nz
    s = sqrt(nx * nx + ny * ny)
    if s < 1e-9:
        q_b = (1.0, 0.0, 0.0, 0.0) if nz > 0.0 else (0.0, 1.0, 0.0, 0.0)
    else:
        c, h = sqrt(max(0.0, 0.5 * (1.0 + nz))), sqrt(max(0.0, 0.5 * (1.0 - nz)))
        q_b = (c, h * ny / s, -h * nx / s, 0.0)
    return mul(q, conj(q_b)), q_b  # (4.40)


def user_reference(q_usr, q, literal: bool = False):
    """q_j of (4.41).  [P]: q_usr or -q_usr, whichever is within pi of q (sign(0) = +1).  literal:
    sign() of the quaternion pi - 2 ln q_je (its unit versor) times q_usr."""
    q_je = mul(conj(q_usr), q)
    if not literal:
        return q_usr if pi - _angle(q_je) >= 0.0 else tuple(-c for c in q_usr)
    tx, ty, tz = (2.0 * c for c in qlog(q_je))
    n = sqrt(pi * pi + tx * tx + ty * ty + tz * tz)
    return mul((pi / n, -tx / n, -ty / n, -tz / n), q_usr)


def blend(q_r, q_j, gamma_r: float):
    """q_d of (4.42)-(4.44): q_r (x) q_xr (x) q_j (x) q_xj with q_xr = exp(-gamma_R ln q_r),
    q_xj = exp(-(1 - gamma_R) ln q_j).  gamma_R = 0 gives q_r, 1 gives q_j (Remark 4.1)."""
    q_xr = _qpow(q_r, -gamma_r)  # (4.43)
    q_xj = _qpow(q_j, -(1.0 - gamma_r))  # (4.44)
    return mul(mul(q_r, q_xr), mul(q_j, q_xj))  # (4.42)


class PushGate:
    """gamma_mu of (4.55): tanh(zeta_mu int (tanh(beta_mu(|a| - alpha_mu)) + 1) dt), from 0 at start;
    ~0 until the vehicle is pushed harder than alpha_mu, then -> 1 and stays (4.57)."""

    def __init__(self, alpha: float, beta: float, zeta: float):
        self.alpha, self.beta, self.zeta = alpha, beta, zeta
        self.integral = 0.0

    def update(self, a_norm: float, dt: float) -> float:
        self.integral += (tanh(self.beta * (a_norm - self.alpha)) + 1.0) * dt
        return self.value

    @property
    def value(self) -> float:
        return tanh(self.zeta * self.integral)


class ThesisToss:
    """The §4.3 law (module docstring); one instance per vehicle, start() for each throw."""
    PARAMS = PARAMS

    def __init__(self, model: VehicleModel, params=None):
        self.model = model
        values = params.values if isinstance(params, ParamSet) else dict(params or {})
        self._source = values
        self.ground_z = 0.0  # local z of the ground (home): z_min of (4.60) is above it
        self.start(0.0)

    def _load(self) -> None:
        p = ParamSet(PARAMS, {k: self._source[k] for k in NAMES if k in self._source})
        self.p = p
        js, ms = ardrone2_scale(self.model, bool(p["TH_SCALE"]))
        self.kp, self.kd2 = p.vec("TH_KP"), p.vec("TH_KD2")
        self.kd1 = tuple(k * s for k, s in zip(p.vec("TH_KD1"), js))
        boost = authority_scale(self.model, bool(p["TH_SCALE"]))
        self.ramp = tuple(p["TH_RAMP"] * s * boost for s in js)
        self.lag = p["TH_LAG"] * lag_scale(self.model, bool(p["TH_SCALE"]))
        self.kpz, self.kdz, self.f_min = p["TH_KPZ"] * ms, p["TH_KDZ"] * ms, p["TH_FMIN"] * ms
        self.f_max = self.model.max_rotor_thrust * len(self.model.rotors)
        self.push = PushGate(p["TH_ALPHA_MU"], p["TH_BETA_MU"], p["TH_ZETA_MU"])

    def start(self, t: float) -> None:
        """THROW entered, armed, motors stopped: t_0 of (4.52) and (4.55); parameters read afresh."""
        self._load()
        self.t0 = t
        self.launched_at: float | None = None  # gamma_mu > 0.5, or released()
        self.t_z0: float | None = None  # (4.59)
        self.z0: float | None = None  # (4.60)
        self.ramp_done = False  # t_zf passed
        self.gr_integral = 0.0  # (4.52)
        self._gr_running = False

    def released(self, t: float) -> None:
        """A launch the push of (4.55) did not show (a drop): launch now."""
        if self.launched_at is None:
            self.launched_at = t

    def update(self, t: float, dt: float, accel, state: VehicleState, z_usr: float, q_usr=None) -> ThrowStep:
        p = self.p
        q, w = state.q, state.w
        a = _norm(accel)
        g_mu = self.push.update(a, dt)  # (4.55)
        g_a = free_fall_gate(a, p["TH_ALPHA_A"], p["TH_BETA_A"])  # (4.47)
        if self.launched_at is None and g_mu > 0.5:
            self.launched_at = t
        self._free_fall_onset(t, g_a, state.p[2], z_usr)
        q_r, q_b = recovery_reference(q)  # (4.38)-(4.40)
        tilt = _angle(q_b)  # |2 ln q_re|, q_re = q_r* (x) q = q_b
        q_u = q_usr if q_usr is not None else yaw_quaternion(heading(q))
        q_j = user_reference(q_u, q, bool(p["TH_QJ_LIT"]))  # (4.41)
        lit = bool(p["TH_GATE_LIT"])
        g_th = stabilised_gate(tilt, p["TH_ALPHA_TH"], p["TH_BETA_TH"], lit)  # (4.50)
        g_w = stabilised_gate(_norm(w), p["TH_ALPHA_W"], p["TH_BETA_W"], lit)  # (4.51)
        if p["TH_GR_LIT"] or self._gr_running:
            self.gr_integral += g_th * g_w * dt
        g_r = tanh(p["TH_BETA_R"] * self.gr_integral)  # (4.52)
        q_d = blend(q_r, q_j, g_r)  # (4.42)-(4.44)
        alpha_at = p["TH_ALPHA_AT"]
        g_at = g_a if alpha_at < 0.0 else free_fall_gate(a, alpha_at, p["TH_BETA_A"])  # addition: TH_ALPHA_AT
        torque = self._torque(q_d, self._ahead(q, w), w, g_at)  # (4.49)
        z_d = self._altitude_reference(t, z_usr)  # (4.58)
        thrust, cos_tilt = self._thrust(q, state.p[2], state.v[2], z_d)  # (4.62)-(4.63)
        values = {"gmu": g_mu, "ga": g_a, "gat": g_at, "gth": g_th, "gw": g_w, "gr": g_r, "tilt": tilt, "z_d": z_d,
                  "cos": cos_tilt, "launched": float(self.launched_at is not None),
                  "t_z0": self.t_z0 if self.t_z0 is not None else -1.0}
        upright = cos_tilt > 0.0 and tilt < p["TH_ALPHA_TH"]
        return ThrowStep(thrust, torque, g_mu, q_d, upright, g_r > p["TH_GR_DONE"], values)

    # -- the pieces

    def _free_fall_onset(self, t: float, g_a: float, z: float, z_usr: float) -> None:
        """t_z0 of (4.59) and z_0 of (4.60); [P] also where the gamma_R integral starts."""
        if self.t_z0 is not None:
            return
        if self.p["TH_TZ0_LIT"]:  # as printed: the end of the gamma_a < 0.5 interval that starts at t_0
            onset = g_a >= 0.5
        else:
            onset = self.launched_at is not None and g_a < 0.5
        if onset:
            self.t_z0 = t
            self.z0 = max(z, self.ground_z + self.p["TH_ZMIN"], z_usr)  # (4.60)
        # [P] the gamma_R integral starts at launch: the free fall after the push (or released())
        if self.launched_at is not None and g_a < 0.5:
            self._gr_running = True

    def _altitude_reference(self, t: float, z_usr: float) -> float:
        """z_d of (4.58): from z_0 down at v_zr to z_usr between t_z0 and t_zf, z_usr otherwise."""
        if self.t_z0 is None or self.ramp_done:
            return z_usr
        z_d = self.z0 - self.p["TH_VZR"] * (t - self.t_z0)
        if z_d <= z_usr:  # t_zf: the ramp reached z_usr
            self.ramp_done = True
            return z_usr
        return z_d

    def _thrust(self, q, z: float, vz: float, z_d: float):
        """F_th of (4.63) with cos(theta_xy) of (4.62); clipped to what the rotors give."""
        cos_tilt = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])  # (q (x) e_z (x) q*) . e_z
        if cos_tilt <= 0.0:
            return self.f_min, cos_tilt
        f = (-self.kpz * (z - z_d) - self.kdz * vz + self.model.mass * G) / cos_tilt
        return min(max(f, 0.0), self.f_max), cos_tilt

    def _ahead(self, q, w):
        """q TH_LAG ahead: turned by the measured rate, where a spinning body will be when the rotors answer."""
        lag = self.lag
        if not lag:
            return q
        return mul(q, qexp((0.5 * lag * w[0], 0.5 * lag * w[1], 0.5 * lag * w[2])))

    def _torque(self, q_d, q, w, g_a: float):
        """(4.49): the sliding mode (3.112) with gamma_a on the attitude term, ln as printed (no sign flip:
        (4.41) and q_b's positive scalar part keep q_d* (x) q within pi)."""
        tx, ty, tz = (2.0 * c for c in qlog(mul(conj(q_d), q)))
        (kpx, kpy, kpz), (k2x, k2y, k2z) = self.kp, self.kd2
        gx, gy, gz = spherical_saturation((g_a * kpx * tx + k2x * w[0], g_a * kpy * ty + k2y * w[1],
                                           g_a * kpz * tz + k2z * w[2]))
        (k1x, k1y, k1z), (ax, ay, az) = self.kd1, self.ramp
        jx, jy, jz = self.model.inertia
        wx, wy, wz = w
        return (-k1x * wx - ax * gx + (wy * jz * wz - wz * jy * wy),
                -k1y * wy - ay * gy + (wz * jx * wx - wx * jz * wz),
                -k1z * wz - az * gz + (wx * jy * wy - wy * jx * wx))
