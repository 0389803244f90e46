"""An ArduCopter-THROW-like hand-launch law: the baseline the thesis's toss recovery (§4.3) is
measured against on the same throws.  Written from ArduCopter's documented behaviour; no code of
it is used.

What it follows (ArduPilot, ArduCopter/mode_throw.cpp, class ModeThrow, as of 2025):
  run()  one stage change per call (an else-if chain, checked before the stage's outputs):
         Throw_Disarmed -> Throw_Detecting when armed -> Throw_Wait_Throttle_Unlimited when
         throw_detected() -> Throw_Uprighting when the motors' spool state is THROTTLE_UNLIMITED
         -> Throw_HgtStabilise when throw_attitude_good() -> Throw_PosHold when
         throw_height_good() -> THROW_NEXTMODE, tried once, when throw_position_good().
  throw_detected()  needs a valid EKF attitude, horizontal and vertical position; then
         high_speed      = |v| > THROW_HIGH_SPEED (500 cm/s, config.h)
         changing_height = v_up > THROW_VERTICAL_SPEED (50 cm/s); < -50 cm/s for THROW_TYPE drop
         free_falling    = ahrs.get_accel_ef().z > -0.25 g: not a magnitude test but the
                           earth-frame vertical specific force (NED z), i.e. less than 0.25 g of
                           upward specific force
         no_throw_action = |ins.get_accel()| < 1 g: the magnitude of the body specific force
         altitude above home inside THROW_ALT_MIN / THROW_ALT_MAX (0 = no limit)
         possible = (free_falling or high_speed) and changing_height and no_throw_action and alt.
         How long: no free-fall duration is timed.  A possible tick more than 0.5 s after the last
         stamp stores (t0, v_up0); the throw is confirmed while t - t0 < 0.5 s as soon as
         v_up - v_up0 < -2.5 m/s (250 cm/s), whether or not `possible` still holds: 2.5 m/s of
         vertical speed lost within 0.5 s, about 0.25 s of true free fall.
  Throw_Disarmed, Throw_Detecting  motors SHUT_DOWN (THROW_MOT_START = 0, default) or at
         GROUND_IDLE (1); throttle 0; the yaw target reset to the current heading every tick.
  Throw_Wait_Throttle_Unlimited  desired spool THROTTLE_UNLIMITED, no attitude or throttle call.
         AP_MotorsMulticopter::output_logic then ramps the spin-up ratio by dt / MOT_SPOOL_TIME
         (0.5 s) from 0 (or MOT_SPIN_ARM / MOT_SPIN_MIN when idling) to 1, i.e. to MOT_SPIN_MIN
         (0.15) output with no attitude authority, and SPOOLING_UP ends at once with throttle 0.
  Throw_Uprighting  input_euler_angle_roll_pitch_euler_rate_yaw(0, 0, 0): level with the yaw
         target held; set_throttle_out(0.5, angle boost off): 50 % throttle in any attitude,
         upside down included.
  throw_attitude_good()  rotMat.c.z > 0.866: tilt < 30 deg.  There is no body-rate test.
  Throw_HgtStabilise  level; the height target is the height on entering + THROW_ALT_ACSND (3 m),
         - THROW_ALT_DCSND (1 m) for drop; pos_control limited to BRAKE_MODE_SPEED_Z (250 cm/s)
         and BRAKE_MODE_DECEL_RATE (750 cm/s/s).  throw_height_good(): target - height < 0.5 m
         (signed: above the target passes).
  Throw_PosHold  horizontal position hold from the current position; throw_position_good():
         horizontal error < 0.5 m.
  The Throw Mode page (ardupilot.org/copter/docs/throw-mode.html): the throw "must climb by 50cm/s
  and reach a total speed of 5m/s"; the motors start near the apex; then it levels and stops
  rotating, stops descending, stops moving horizontally.

Here (thesis frame, z up).  Every number above is a TB_* parameter with ArduCopter's default.
  - Velocity and position come from the `state` estimate (the `ins` estimator, the way ArduCopter
    needs its EKF); the EKF-health test is the mode's (it runs this law only on a valid estimate).
  - Attitude: the stack's spherical sliding mode (3.112) (companion/control/sliding_mode.py) at
    ArduCopter's level reference, in place of ArduCopter's attitude controller, with the thesis
    toss law's gains (TH_KP_*, TH_KD1_*, TH_KD2_*, TH_RAMP, TH_SCALE of companion/control/toss.py,
    read from the parameters given; absent: Table 4.4's with TH_RAMP's A_r = 0.5 N m).  It is the
    attitude law the thesis method uses ((4.49) is (3.112)), so a comparison on the same throws
    measures ArduCopter's detection, staging and 50 % uprighting throttle, not another attitude
    law; its torque is bounded (Gamma), so a 180 deg error gives a sane command.
  - Height: a PD cascade like pos_control's P stages, velocity demand TB_POSZ_P e_z clipped to
    TB_VZ_MAX, acceleration TB_VELZ_P (v_d - v_z) clipped to TB_AZ_MAX, thrust from the model
    (no acceleration PID), with ArduCopter's angle boost and inverted cut (1/max(0.1, cos tilt),
    times min(1, 10 cos tilt)).  The same cascade holds the horizontal position in PosHold
    (tilt limited by TB_LEAN_MAX) when no user attitude is given.
  - Height target: z_usr (TB_ALT_REF = 0, default: the same target as the thesis law on the same
    throws) or ArduCopter's own (TB_ALT_REF = 1: height on entering HgtStabilise +- TB_ALT_ASCND /
    TB_ALT_DCSND).
  - Spool: the gate of ThrowStep is the spin-up ratio (rotor speed at MOT_SPIN_MIN times the
    ratio), 1 from Uprighting on.
  - TB_UPRT_RATE (addition, 0 = off as in ArduCopter): also require |Omega| below it to leave
    Uprighting.

    law = ThrowBaseline(model, params)        # params: TB_* (and the toss law's TH_* attitude gains)
    law.start(t)                              # armed in THROW
    step = law.update(t, dt, accel, state, z_usr, q_usr)   # every attitude tick -> ThrowStep
"""

from __future__ import annotations

from enum import IntEnum
from math import acos, cos, degrees, radians, sqrt, tan

from companion.control.base import Quat, Reference, VehicleModel, VehicleState
from companion.control.common import G
from companion.control.sliding_mode import SlidingMode
from companion.control.throw_step import ThrowStep
from companion.params import Param, ParamSet
from companion.quat import heading
from companion.reference import desired_attitude, thrust_alignment, yaw_quaternion

__all__ = ["ThrowBaseline", "Stage", "PARAMS", "TOSS_ATTITUDE", "TELEMETRY_STAGE"]


class Stage(IntEnum):
    """ArduCopter's ModeThrow stages, in its order."""
    DISARMED = 0
    DETECTING = 1
    WAIT_THROTTLE_UNLIMITED = 2
    UPRIGHTING = 3
    HGT_STABILISE = 4
    POS_HOLD = 5


# The THROW mode's telemetry stage codes (tm_THR_STAGE: 0 idle, 1 waiting, 2 launched, 4
# recovering, 5 recovered); the baseline has no free-fall stage of its own (3).
TELEMETRY_STAGE = {Stage.DISARMED: 0, Stage.DETECTING: 1, Stage.WAIT_THROTTLE_UNLIMITED: 2,
                   Stage.UPRIGHTING: 4, Stage.HGT_STABILISE: 4, Stage.POS_HOLD: 4}

_SRC = "ArduCopter "
PARAMS = [
    Param("TB_TYPE", 0, "", "0: thrown upward (vertical speed must be > TB_VERT_SPEED), 1: dropped "
          "(< -TB_VERT_SPEED)", min=0, max=1, integer=True, thesis=_SRC + "THROW_TYPE"),
    Param("TB_MOT_START", 0, "", "0: motors stopped while waiting for the throw, 1: idling at "
          "TB_SPIN_ARM", min=0, max=1, integer=True, thesis=_SRC + "THROW_MOT_START"),
    Param("TB_ALT_MIN", 0.0, "m", "a throw is detected only above this altitude (0: no limit)", min=0.0,
          thesis=_SRC + "THROW_ALT_MIN"),
    Param("TB_ALT_MAX", 0.0, "m", "a throw is detected only below this altitude (0: no limit)", min=0.0,
          thesis=_SRC + "THROW_ALT_MAX"),
    Param("TB_HIGH_SPEED", 5.0, "m/s", "speed that counts as a throw without free fall", min=0.0,
          thesis=_SRC + "THROW_HIGH_SPEED (500 cm/s)"),
    Param("TB_VERT_SPEED", 0.5, "m/s", "vertical speed a throw (drop) must have upward (downward)", min=0.0,
          thesis=_SRC + "THROW_VERTICAL_SPEED (50 cm/s)"),
    Param("TB_FF_ACCZ", 0.25, "g", "free fall: the upward earth-frame specific force is below this", min=0.0,
          thesis=_SRC + "mode_throw.cpp throw_detected() free_falling"),
    Param("TB_REL_ACC", 1.0, "g", "released: the specific force magnitude is below this", min=0.0,
          thesis=_SRC + "mode_throw.cpp throw_detected() no_throw_action"),
    Param("TB_CONF_DV", 2.5, "m/s", "vertical speed the body must lose after a possible throw to confirm it",
          min=0.0, thesis=_SRC + "mode_throw.cpp throw_detected() (250 cm/s)"),
    Param("TB_CONF_TIME", 0.5, "s", "window to confirm a possible throw (and the least time between two)",
          min=0.0, thesis=_SRC + "mode_throw.cpp throw_detected() (500 ms)"),
    Param("TB_SPOOL_TIME", 0.5, "s", "spin-up time of the motors from stopped to TB_SPIN_MIN", min=0.0,
          thesis=_SRC + "MOT_SPOOL_TIME"),
    Param("TB_SPIN_ARM", 0.10, "", "motor output idling while waiting (TB_MOT_START = 1), 0..1", min=0.0,
          max=1.0, thesis=_SRC + "MOT_SPIN_ARM"),
    Param("TB_SPIN_MIN", 0.15, "", "motor output at the end of the spin-up, 0..1", min=0.0, max=1.0,
          thesis=_SRC + "MOT_SPIN_MIN"),
    Param("TB_UPRT_THR", 0.5, "", "collective thrust while uprighting, fraction of the maximum", min=0.0,
          max=1.0, thesis=_SRC + "mode_throw.cpp Throw_Uprighting set_throttle_out(0.5)"),
    Param("TB_UPRT_TILT", 30.0, "deg", "upright: tilt below this", min=0.0, max=180.0,
          thesis=_SRC + "mode_throw.cpp throw_attitude_good() (c.z > 0.866)"),
    Param("TB_UPRT_RATE", 0.0, "deg/s", "upright also needs |body rate| below this (0: no rate test, as "
          "ArduCopter; addition)", min=0.0),
    Param("TB_ALT_REF", 0, "", "height target: 0 the user's z_usr, 1 ArduCopter's (height on leaving "
          "Uprighting + TB_ALT_ASCND, - TB_ALT_DCSND for a drop)", min=0, max=1, integer=True),
    Param("TB_ALT_ASCND", 3.0, "m", "climb after an upward throw (TB_ALT_REF = 1)", min=0.0,
          thesis=_SRC + "THROW_ALT_ACSND"),
    Param("TB_ALT_DCSND", 1.0, "m", "descent after a drop (TB_ALT_REF = 1)", min=0.0,
          thesis=_SRC + "THROW_ALT_DCSND"),
    Param("TB_HGT_TOL", 0.5, "m", "height reached: target - height below this", min=0.0,
          thesis=_SRC + "mode_throw.cpp throw_height_good() (50 cm)"),
    Param("TB_POS_TOL", 0.5, "m", "position reached: horizontal error below this", min=0.0,
          thesis=_SRC + "mode_throw.cpp throw_position_good() (50 cm)"),
    Param("TB_POSZ_P", 1.0, "1/s", "height error -> climb rate demand", min=0.0, thesis=_SRC + "PSC_POSZ_P"),
    Param("TB_VELZ_P", 5.0, "1/s", "climb rate error -> vertical acceleration demand", min=0.0,
          thesis=_SRC + "PSC_VELZ_P"),
    Param("TB_VZ_MAX", 2.5, "m/s", "climb and descent rate limit", min=0.0,
          thesis=_SRC + "BRAKE_MODE_SPEED_Z (250 cm/s)"),
    Param("TB_AZ_MAX", 7.5, "m/s^2", "vertical acceleration limit", min=0.0,
          thesis=_SRC + "BRAKE_MODE_DECEL_RATE (750 cm/s/s)"),
    Param("TB_POSXY_P", 1.0, "1/s", "horizontal position error -> velocity demand", min=0.0,
          thesis=_SRC + "PSC_POSXY_P"),
    Param("TB_VELXY_P", 2.0, "1/s", "horizontal velocity error -> acceleration demand", min=0.0,
          thesis=_SRC + "PSC_VELXY_P"),
    Param("TB_VXY_MAX", 10.0, "m/s", "horizontal speed limit of the position hold", min=0.0,
          thesis=_SRC + "WPNAV_SPEED (1000 cm/s)"),
    Param("TB_AXY_MAX", 7.5, "m/s^2", "horizontal acceleration limit of the position hold", min=0.0,
          thesis=_SRC + "BRAKE_MODE_DECEL_RATE (750 cm/s/s)"),
    Param("TB_LEAN_MAX", 30.0, "deg", "tilt limit of the position hold", min=0.0, max=89.0,
          thesis=_SRC + "ANGLE_MAX (3000 cdeg)"),
]

_OWN = frozenset(p.name for p in PARAMS)

# The attitude gains: the thesis toss law's names (companion/control/toss.py) -> the sliding
# mode's, so that both laws turn the body with the same law and the same gains.
TOSS_ATTITUDE = {**{f"TH_{g}_{a}": f"SM_{g}_{a}" for g in ("KP", "KD1", "KD2") for a in "XYZ"},
                 "TH_RAMP": "SM_RAMP", "TH_SCALE": "CTL_SCALE"}
# Without them: the sliding mode's own defaults are Table 4.4's, but for A_r, whose hover value
# (SM_RAMP 0.25 N m) is too slow to turn a thrown body over; TH_RAMP's 0.5 N m.
TOSS_ATTITUDE_DEFAULTS = {"SM_RAMP": 0.5}


def _clip(x: float, limit: float) -> float:
    return limit if x > limit else (-limit if x < -limit else x)


def _cos_tilt(q: Quat) -> float:
    """Body z . inertial z (R_33): 1 level, -1 upside down."""
    return 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])


class ThrowBaseline:
    """ArduCopter's ModeThrow staging on the stack's estimate and attitude law (module doc)."""

    name = "throw_baseline"
    PARAMS = PARAMS

    def __init__(self, model: VehicleModel, params: dict | None = None):
        """params (a dict or a ParamSet): TB_* values and the attitude gains under the toss law's
        names (TOSS_ATTITUDE), checked (an unknown TB_* name is an error); other names are ignored,
        so a mode may pass its whole parameter view."""
        params = params.values if isinstance(params, ParamSet) else dict(params or {})
        self.model = model
        self.params = ParamSet(PARAMS, {k: v for k, v in params.items() if k in _OWN or k.startswith("TB_")})
        gains = {**TOSS_ATTITUDE_DEFAULTS, **{TOSS_ATTITUDE[k]: v for k, v in params.items() if k in TOSS_ATTITUDE}}
        self.attitude = SlidingMode(model, gains)
        self.max_thrust = model.max_rotor_thrust * len(model.rotors)
        self.reload()
        self.stage = Stage.DISARMED
        self.armed = False
        self.timeline: dict[str, float] = {}
        self._reset()

    def reload(self) -> None:
        """Re-read the parameters after a change."""
        p = self.params
        self.cos_upright = cos(radians(p["TB_UPRT_TILT"]))
        self.rate_upright = radians(p["TB_UPRT_RATE"])
        spin_min = p["TB_SPIN_MIN"]
        self.idle_ratio = min(1.0, p["TB_SPIN_ARM"] / spin_min) if spin_min > 0.0 else 1.0
        # Thrust of every rotor at MOT_SPIN_MIN output through the model's ESC curve.
        k = self.model.thrust_model_factor
        self.idle_thrust = self.max_thrust * ((1.0 - k) * spin_min + k * spin_min * spin_min)
        self.a_xy_max = min(p["TB_AXY_MAX"], G * tan(radians(p["TB_LEAN_MAX"])))

    def set(self, name: str, value) -> None:
        """Change one parameter (a TB_* or an attitude gain of TOSS_ATTITUDE); ParamError if bad."""
        if name in TOSS_ATTITUDE:
            self.attitude.params.set(TOSS_ATTITUDE[name], value)
            self.attitude.reload()
        else:
            self.params.set(name, value)
            self.reload()

    def _reset(self) -> None:
        self._yaw = 0.0  # the held yaw target, rad
        self._spool = 0.0  # spin-up ratio 0..1
        self._stamp = float("-inf")  # time and vertical speed of the last possible throw
        self._vz_stamp = 0.0
        self._z_target = None  # ArduCopter's own height target (TB_ALT_REF = 1)
        self._xy_target = None
        self._recovered = False

    def start(self, t: float) -> None:
        """The vehicle is armed in THROW at flight time t: Throw_Disarmed, detecting from the next tick."""
        self.stage = Stage.DISARMED
        self.armed = True
        self.timeline = {}
        self._reset()
        self._reached(Stage.DISARMED, t)

    def _reached(self, stage: Stage, t: float) -> None:
        self.stage = stage
        self.timeline.setdefault(stage.name.lower(), t)

    # --- stage tests (mode_throw.cpp) ---------------------------------------------------------
    def _throw_detected(self, t: float, accel, state: VehicleState) -> bool:
        p = self.params
        vx, vy, vz = state.v
        high_speed = vx * vx + vy * vy + vz * vz > p["TB_HIGH_SPEED"] ** 2
        if p["TB_TYPE"] == 1:
            changing_height = vz < -p["TB_VERT_SPEED"]
        else:
            changing_height = vz > p["TB_VERT_SPEED"]
        ax, ay, az = accel
        qw, qx, qy, qz = state.q
        # Earth-frame vertical specific force: third row of R(q) times the body reading.
        f_up = 2.0 * (qx * qz - qw * qy) * ax + 2.0 * (qy * qz + qw * qx) * ay + _cos_tilt(state.q) * az
        free_falling = f_up < p["TB_FF_ACCZ"] * G
        released = ax * ax + ay * ay + az * az < (p["TB_REL_ACC"] * G) ** 2
        alt = state.p[2]
        lo, hi = p["TB_ALT_MIN"], p["TB_ALT_MAX"]
        in_band = (lo == 0.0 or alt > lo) and (hi == 0.0 or alt < hi)
        window = p["TB_CONF_TIME"]
        if (free_falling or high_speed) and changing_height and released and in_band and t - self._stamp > window:
            self._stamp, self._vz_stamp = t, vz
        return t - self._stamp < window and vz - self._vz_stamp < -p["TB_CONF_DV"]

    def _attitude_good(self, state: VehicleState) -> bool:
        if _cos_tilt(state.q) <= self.cos_upright:
            return False
        if self.rate_upright > 0.0:
            wx, wy, wz = state.w
            return wx * wx + wy * wy + wz * wz < self.rate_upright ** 2
        return True

    def _height_target(self, z_usr: float) -> float:
        return z_usr if self._z_target is None else self._z_target

    def _advance(self, t: float, accel, state: VehicleState, z_usr: float) -> None:
        """At most one stage change, as ModeThrow::run's else-if chain."""
        stage = self.stage
        if not self.armed:
            self.stage = Stage.DISARMED
        elif stage == Stage.DISARMED:
            self._reached(Stage.DETECTING, t)
        elif stage == Stage.DETECTING:
            if self._throw_detected(t, accel, state):
                self._reached(Stage.WAIT_THROTTLE_UNLIMITED, t)
        elif stage == Stage.WAIT_THROTTLE_UNLIMITED:
            if self._spool >= 1.0:
                self._reached(Stage.UPRIGHTING, t)
        elif stage == Stage.UPRIGHTING:
            if self._attitude_good(state):
                p = self.params
                if p["TB_ALT_REF"] == 1:
                    offset = -p["TB_ALT_DCSND"] if p["TB_TYPE"] == 1 else p["TB_ALT_ASCND"]
                    self._z_target = state.p[2] + offset
                self._reached(Stage.HGT_STABILISE, t)
        elif stage == Stage.HGT_STABILISE:
            if self._height_target(z_usr) - state.p[2] < self.params["TB_HGT_TOL"]:
                self._xy_target = (state.p[0], state.p[1])
                self._reached(Stage.POS_HOLD, t)

    # --- outputs ------------------------------------------------------------------------------
    def update(self, t: float, dt: float, accel, state: VehicleState, z_usr: float,
               q_usr: Quat | None = None) -> ThrowStep:
        """One attitude tick: accel the measured specific force (body, m/s^2), state the estimate,
        z_usr the height to hold (m), q_usr the attitude to hold once upright (None: level)."""
        self._advance(t, accel, state, z_usr)
        stage = self.stage
        if stage in (Stage.DISARMED, Stage.DETECTING):
            self._yaw = heading(state.q)  # reset_yaw_target_and_rate
            running = self.armed and self.params["TB_MOT_START"] == 1
            gate = self.idle_ratio if running else 0.0
            self._spool = gate
            return self._step(self.idle_thrust if running else 0.0, (0.0, 0.0, 0.0), gate,
                              yaw_quaternion(self._yaw), state)
        if stage == Stage.WAIT_THROTTLE_UNLIMITED:
            spool_time = self.params["TB_SPOOL_TIME"]
            self._spool = min(1.0, self._spool + dt / spool_time) if spool_time > 0.0 else 1.0
            return self._step(self.idle_thrust, (0.0, 0.0, 0.0), self._spool, yaw_quaternion(self._yaw), state)
        if stage == Stage.UPRIGHTING:
            q_d = yaw_quaternion(self._yaw)  # level, yaw held
            thrust = self.params["TB_UPRT_THR"] * self.max_thrust  # no angle boost
            return self._step(thrust, self._torque(state, q_d, thrust, dt), 1.0, q_d, state)
        return self._hold(dt, state, z_usr, q_usr)

    def _hold(self, dt: float, state: VehicleState, z_usr: float, q_usr: Quat | None) -> ThrowStep:
        """HgtStabilise and PosHold: the height cascade, and in PosHold the horizontal one."""
        p = self.params
        (px, py, pz), (vx, vy, vz) = state.p, state.v
        vz_d = _clip(p["TB_POSZ_P"] * (self._height_target(z_usr) - pz), p["TB_VZ_MAX"])
        az = _clip(p["TB_VELZ_P"] * (vz_d - vz), p["TB_AZ_MAX"])
        ax = ay = 0.0
        holding_xy = self.stage == Stage.POS_HOLD and q_usr is None
        if holding_xy:
            ex, ey = self._xy_target[0] - px, self._xy_target[1] - py
            kp, vmax = p["TB_POSXY_P"], p["TB_VXY_MAX"]
            vxd, vyd = kp * ex, kp * ey
            s = sqrt(vxd * vxd + vyd * vyd)
            if s > vmax:
                vxd, vyd = vxd * vmax / s, vyd * vmax / s
            kv = p["TB_VELXY_P"]
            ax, ay = kv * (vxd - vx), kv * (vyd - vy)
            a = sqrt(ax * ax + ay * ay)
            if a > self.a_xy_max:
                ax, ay = ax * self.a_xy_max / a, ay * self.a_xy_max / a
            if ex * ex + ey * ey < p["TB_POS_TOL"] ** 2:
                self._recovered = True  # ArduCopter tries THROW_NEXTMODE here, once
        elif self.stage == Stage.POS_HOLD:
            self._recovered = True  # the user's attitude holds the position: nothing more to wait for
        m = self.model.mass
        force = (m * ax, m * ay, max(0.0, m * (G + az)))
        if q_usr is None:
            q_t, _ = thrust_alignment(force)
            q_d = desired_attitude(q_t, yaw_quaternion(self._yaw))
        else:
            q_d = q_usr
        # ArduCopter's angle boost 1/cos(tilt), and its cut from 84 deg of tilt on (body pointing down).
        c = _cos_tilt(state.q)
        thrust = force[2] / min(1.0, max(0.1, c)) * min(1.0, max(0.0, 10.0 * c))
        thrust = min(thrust, self.max_thrust)
        return self._step(thrust, self._torque(state, q_d, thrust, dt), 1.0, q_d, state)

    def _torque(self, state: VehicleState, q_d: Quat, thrust: float, dt: float):
        return self.attitude.update(state, Reference(p=state.p, v=state.v, q=q_d, thrust=thrust), dt).torque

    def _step(self, thrust, torque, gate, q_d, state: VehicleState) -> ThrowStep:
        stage = self.stage
        upright = stage >= Stage.HGT_STABILISE
        telemetry = 5 if self._recovered else TELEMETRY_STAGE[stage]
        tilt = degrees(acos(max(-1.0, min(1.0, _cos_tilt(state.q)))))
        stamp = self._stamp if self._stamp > float("-inf") else -1.0  # -1: no possible throw yet
        values = {"stage": float(stage), "telemetry_stage": float(telemetry), "spool": self._spool,
                  "tilt_deg": tilt, "throw_stamp": stamp, "throw_stamp_vz": self._vz_stamp}
        return ThrowStep(thrust, tuple(torque), gate, q_d, upright, self._recovered, values)
