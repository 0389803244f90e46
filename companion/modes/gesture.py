"""GESTURE: pilot the vehicle with the forearm (an EMG armband, thesis §4.1; docs/GESTURES.md).

PX4 custom mode 14:0 (a main mode PX4 does not use), selectable by a ground station; entered on
arming like THROW (selected on the ground, it climbs to GST_ALT above home first, so a scenario's
`mode = "GESTURE"` flies from the ground); entered in the air it holds its altitude. It starts
locked either way: a double tap unlocks (companion/gesture.py has the law).

Inputs (the mode's INPUTS, link clock):
    armband          ArmbandSample (companion/armband.py, q filled): each sample runs the law;
                     silent for GST_TIMEOUT: locked ("Gesture: locked (band lost)")
    manual_control   MANUAL_CONTROL (companion/mavlink_server.py ManualControl): the override (4.21)

What it flies, each position-loop tick:
    climbing         to GST_ALT above home (entered on the ground)
    pirouette        a recognised loop sequence or MAV_CMD_USER_1: companion/pirouette.py's
                     reference, then a hover at the point where the loops began
    override         a stick out of its GST_JOY_DB dead-band: q_d = q_joy (4.21) at once;
                     x -> pitch, y -> roll (GST_JOY_TILT at full stick), r -> yaw rate
                     (GST_JOY_YAWR), throttle about its centre -> climb rate (NAV_SPEED_UP /
                     NAV_SPEED_DN), as PX4's altitude mode; back to the band after GST_JOY_HAND s
                     centred, or when the joystick goes silent (GST_JOY_TOUT)
    position hold    locked, band lost or off, or the reference level (|phi_R|, |theta_R| below
                     GST_LEVEL): the stack's position loop holds the point and the heading psi_R
    attitude         otherwise: q_d = q_R, the thrust from the vertical channel
                     m (g + a_z) / cos(tilt), a_z = GST_Z_KP (z_hold - z) - GST_Z_KD v_z

MAV_CMD_USER_1 (31010) param1 = 1..3 asks for that many loops from a ground station; DENIED with
the reason when not in GESTURE, not flying, climbing, or already looping.
"""

from __future__ import annotations

import math

from companion import gesture
from companion.pirouette import PIROUETTE_PARAMS, Pirouette
from companion.armband import POSE_UNKNOWN
from companion.control.base import Reference
from companion.modes.base import Mode
from companion.params import Param
from companion.quat import from_euler_zyx, heading, rotate
from companion.reference import make_continuous, yaw_quaternion
from companion.reports import ACCEPTED, Severity

GESTURE_MAIN = 14  # PX4 custom main mode (PX4 uses 1-11; 12 the tests' examples, 13 THROW)
MAV_CMD_USER_1 = 31010
ARMBAND, JOYSTICK = "armband", "manual_control"
G = 9.81
MIN_COS_TILT = 0.5  # the vertical channel's 1/cos(tilt) stops growing past 60 deg of tilt


MODE_PARAMS = [
    Param("GST_TIMEOUT", 0.5, "s", "gesture: the armband is lost (locked) after this long without a sample "
          "(link clock)", min=0.05, max=10.0),
    Param("GST_ALT", 1.5, "m", "gesture: entered on the ground, climb to this height above home first", min=0.3,
          max=50.0),
    Param("GST_LEVEL", 0.5, "deg", "gesture: a reference within this of level holds the position (the arm at "
          "rest) instead of flying the attitude", min=0.0, max=10.0),
    Param("GST_Z_KP", 4.0, "1/s^2", "gesture: vertical channel, acceleration per metre below the held height",
          min=0.0, max=50.0),
    Param("GST_Z_KD", 3.0, "1/s", "gesture: vertical channel, acceleration per m/s of vertical speed", min=0.0,
          max=50.0),
    Param("GST_JOY_TOUT", 0.5, "s", "gesture: the joystick (MANUAL_CONTROL) is lost after this long without a "
          "message: the band flies again", min=0.05, max=10.0),
    Param("GST_JOY_DB", 0.05, "", "gesture: stick dead-band (fraction of full stick); a stick past it starts "
          "the override", min=0.0, max=0.5),
    Param("GST_JOY_TILT", 20.0, "deg", "gesture: override tilt at full pitch/roll stick", min=1.0, max=45.0),
    Param("GST_JOY_YAWR", 60.0, "deg/s", "gesture: override yaw rate at full yaw stick", min=1.0, max=360.0),
    Param("GST_JOY_HAND", 2.0, "s", "gesture: sticks centred this long hand the vehicle back to the band",
          min=0.0, max=60.0),
]


class Gesture(Mode):
    NAME = "GESTURE"
    PX4 = (GESTURE_MAIN, 0)
    SELECTABLE = True
    ENTER_ON_ARMING = True
    COMMANDS = (MAV_CMD_USER_1,)
    INPUTS = {ARMBAND: "GST_TIMEOUT", JOYSTICK: "GST_JOY_TOUT"}
    TELEMETRY = ("GST_LOCK", "GST_OVR", "GST_THM", "GST_PHM", "GST_PSM", "GST_THR", "GST_PHR", "GST_PSR",
                 "GST_EMG", "GST_GRIP", "GST_SEQ", "GST_RHO", "GST_LOOPS", "GST_DONE")
    PARAMS = [*gesture.PARAMS, *MODE_PARAMS, *PIROUETTE_PARAMS]

    def __init__(self, ctx):
        super().__init__(ctx)
        self.law: gesture.GestureLaw | None = None
        self.loops_asked = 0
        self.loops_done = 0
        self.override = False

    # -- switching

    def _params(self):
        try:
            return gesture.GestureParams.from_params(self.ctx.params), None
        except ValueError as exc:
            return None, str(exc)

    def check(self, **args):
        _, why = self._params()
        return self.ctx.deny(f"Gesture denied: {why}") if why else None

    def enter(self, **args):
        ctx = self.ctx
        state = ctx.state
        params, _ = self._params()
        psi = heading(state.q) if state is not None else 0.0
        self.law = gesture.GestureLaw(params, psi)
        self.bad_params = ""
        self.climbing = not ctx.in_air
        p = state.p if state is not None else (0.0, 0.0, 0.0)
        ground = ctx.home[2] if ctx.home is not None else p[2]
        self.z_hold = ground + ctx.params["GST_ALT"] if self.climbing else p[2]
        ctx.follower.reset(p, state.v if state is not None else (0.0, 0.0, 0.0), ctx.t)
        ctx.yaw.reset(psi, ctx.t)
        self.hold_point = (p[0], p[1], self.z_hold)
        self.holding = True
        self.pirouette = None
        self.loops_asked = 0
        self.override = False
        self.joy = None
        self.joy_centred_since: float | None = None
        self.joy_psi = psi
        self.att_t: float | None = None
        self.pending_loops = 0
        self.q_d = yaw_quaternion(psi)
        self.was_locked = True
        ctx.text(Severity.INFO, "Gesture: climbing, locked" if self.climbing else "Gesture: locked (double tap "
                 "to unlock)")
        return ACCEPTED

    def exit(self) -> None:
        self.pirouette = None
        self.override = False

    def taking_off(self, state) -> bool:
        return self.climbing

    # -- inputs

    def on_input(self, stream, now, sample):
        if stream == JOYSTICK:
            self._joystick(now, sample)
            return
        law = self.law
        params, why = self._params()
        if params is not None:
            law.set_params(params)
            self.bad_params = ""
        elif why != self.bad_params:
            self.bad_params = why
            self.ctx.text(Severity.WARNING, f"Gesture: {why}: keeping the previous values")
        out = law.update(sample)
        if out.unlocked:
            self.ctx.text(Severity.INFO, "Gesture: unlocked")
        if out.regripped:
            self.ctx.text(Severity.INFO, "Gesture: neutral pose captured")
        if out.locked and not self.was_locked:
            self.ctx.text(Severity.WARNING, "Gesture: locked (band off)" if sample.pose == POSE_UNKNOWN
                          else "Gesture: locked")
        self.was_locked = out.locked
        if out.loops:
            self.pending_loops = out.loops
        if out.failed:
            self.ctx.text(Severity.WARNING, "Gesture: sequence not recognised, hovering")

    def on_input_lost(self, stream, now):
        if stream == JOYSTICK:
            if self.override:
                self._hand_back("joystick lost")
            self.joy = None
            return
        if self.law is not None:
            self.law.lose()
            if not self.was_locked:
                self.ctx.text(Severity.WARNING, "Gesture: locked (band lost)")
            self.was_locked = True

    def _joystick(self, now, sticks) -> None:
        prm = self.ctx.params
        db = prm["GST_JOY_DB"]
        climb = 2.0 * (sticks.z - 0.5)  # a centred throttle is 0.5 (0..1)
        out = max(abs(sticks.x), abs(sticks.y), abs(sticks.r), abs(climb)) > db
        self.joy = sticks
        if out:
            self.joy_centred_since = None
            if not self.override:
                self.override = True
                self.joy_psi = self.law.psi_r if self.law is not None else heading(self.ctx.state.q)
                self.att_t = None
                self.ctx.text(Severity.WARNING, "Gesture: joystick override")
        elif self.override:
            if self.joy_centred_since is None:
                self.joy_centred_since = now
            elif now - self.joy_centred_since >= prm["GST_JOY_HAND"]:
                self._hand_back("sticks centred")

    def _hand_back(self, why: str) -> None:
        self.override = False
        self.joy_centred_since = None
        if self.law is not None:
            self.law.set_heading(self.joy_psi)
        self._hold_here()
        self.ctx.text(Severity.INFO, f"Gesture: back to the band ({why})")

    # -- commands

    def command(self, cmd):
        ctx = self.ctx
        if ctx.mode != self.NAME:
            return ctx.deny("Gesture loops denied: not in GESTURE mode")
        if not ctx.in_air or self.climbing:
            return ctx.deny("Gesture loops denied: not flying" if not ctx.in_air else "Gesture loops denied: "
                            "still climbing")
        n = cmd.p[1]
        if not (math.isfinite(n) and n == int(n) and 1 <= n <= 3):
            return ctx.deny("Gesture loops denied: param1 must be 1, 2 or 3 loops")
        refused = self._start_loops(int(n), ctx.t, ctx.state)
        return ctx.deny(refused) if refused else ACCEPTED

    def _start_loops(self, loops: int, t: float, state) -> str | None:
        ctx = self.ctx
        if self.pirouette is not None:
            return "Gesture loops denied: already looping"
        psi = self.law.psi_r if self.law is not None else heading(state.q)
        self.loops_start = (state.p[0], state.p[1], self.z_hold)
        self.pirouette = Pirouette(ctx.model, ctx.params, loops, t, state, psi)
        self.loops_asked = loops
        ctx.text(Severity.INFO, f"Gesture: {loops} loop{'s' if loops > 1 else ''}")
        return None

    # -- the position loop

    def run(self, t, state):
        ctx = self.ctx
        if self.climbing:
            if abs(state.p[2] - self.z_hold) <= ctx.params["NAV_ACC_RAD_Z"]:
                self.climbing = False
                ctx.text(Severity.INFO, "Gesture: at altitude")
            return ctx.track(t, self.hold_point)
        if self.pending_loops and not self._returning(t):
            loops, self.pending_loops = self.pending_loops, 0
            refused = "Gesture loops denied: joystick override" if self.override else \
                self._start_loops(loops, t, state)
            if refused:
                ctx.text(Severity.WARNING, refused)
        if self.pirouette is not None:
            return self._loops(t, state)
        if self.override:
            return self._override(t, state)
        out = self._band(t)
        level = math.radians(ctx.params["GST_LEVEL"])
        if out.locked or (abs(out.theta_r) <= level and abs(out.phi_r) <= level):
            if not self.holding:
                self._hold_here()
            return ctx.track(t, self.hold_point, yaw=out.psi_r)
        self.holding = False
        return self._attitude(t, state, out.q_r, 0.0)

    def _band(self, t):
        """The law's output, locked when the band is silent (the stream check runs on the link clock;
        this covers a mode entered with a stale or no stream)."""
        ctx, law = self.ctx, self.law
        latest = ctx.latest(ARMBAND)
        stale = latest is None or ctx.now is None or ctx.now - latest[0] > ctx.params["GST_TIMEOUT"]
        if stale and not law.out.locked:
            self.on_input_lost(ARMBAND, ctx.now)
        return law.out

    def _hold_here(self) -> None:
        ctx, state = self.ctx, self.ctx.state
        ctx.follower.reset(state.p, state.v, ctx.t)
        ctx.yaw.reset(self.law.psi_r if self.law is not None else heading(state.q), ctx.t)
        x, y, _ = ctx.stopping_point()
        self.hold_point = (x, y, self.z_hold)
        self.holding = True

    def _attitude(self, t, state, q_d, climb_rate: float) -> Reference:
        """q_d flown by the attitude loop; the vertical channel holds (or moves) z_hold."""
        ctx, prm = self.ctx, self.ctx.params
        dt = t - self.att_t if self.att_t is not None else 0.0
        self.att_t = t
        self.z_hold += climb_rate * max(0.0, min(dt, 0.1))
        a_z = prm["GST_Z_KP"] * (self.z_hold - state.p[2]) - prm["GST_Z_KD"] * state.v[2]
        cos_tilt = max(MIN_COS_TILT, rotate(state.q, (0.0, 0.0, 1.0))[2])
        thrust = min(ctx.max_thrust, max(0.0, ctx.model.mass * (G + a_z) / cos_tilt))
        self.q_d = make_continuous(q_d, self.q_d)
        psi = heading(q_d)
        ctx.follower.reset(state.p, state.v, t)
        ctx.yaw.reset(psi, t)
        return Reference((state.p[0], state.p[1], self.z_hold), (state.v[0], state.v[1], 0.0), (0.0, 0.0, 0.0),
                         yaw_quaternion(psi), q=self.q_d, thrust=thrust)

    def _override(self, t, state) -> Reference:
        """(4.21): q_d = q_joy while the override is on."""
        prm, sticks = self.ctx.params, self.joy
        tilt, rate = math.radians(prm["GST_JOY_TILT"]), math.radians(prm["GST_JOY_YAWR"])
        dt = max(0.0, min(t - self.att_t, 0.1)) if self.att_t is not None else 0.0
        self.joy_psi -= sticks.r * rate * dt  # r clockwise seen from above: psi (z up) decreases
        q_joy = from_euler_zyx(sticks.y * tilt, sticks.x * tilt, self.joy_psi)  # x forward: nose down, +theta
        climb = 2.0 * (sticks.z - 0.5)
        climb_rate = climb * (prm["NAV_SPEED_UP"] if climb > 0.0 else prm["NAV_SPEED_DN"])
        self.holding = False
        return self._attitude(t, state, q_joy, climb_rate)

    def _returning(self, t) -> bool:
        """Loops over, flying back to where they began: a sequence asked now waits for the hover."""
        pir = self.pirouette
        return pir is not None and pir.phase(t) in ("return", "hover")

    def _loops(self, t, state) -> Reference:
        ctx, pir = self.ctx, self.pirouette
        if pir.done(t):
            self.pirouette = None
            self.loops_done += self.loops_asked
            ctx.follower.reset(state.p, state.v, t)
            ctx.yaw.reset(self.law.psi_r, t)
            self.hold_point = self.loops_start
            self.holding = True
            ctx.text(Severity.INFO, f"Gesture: loops done ({self.loops_done} in all), hovering")
            return ctx.track(t, self.hold_point, yaw=self.law.psi_r)
        ref = pir.sample(t, state)
        if ref.q is not None:
            self.q_d = make_continuous(ref.q, self.q_d)
        return ref

    # -- reports

    def telemetry(self) -> dict[str, float]:
        if self.law is None:
            return {}
        out, deg = self.law.out, math.degrees
        return {"GST_LOCK": int(out.locked), "GST_OVR": int(self.override), "GST_THM": deg(out.theta_m),
                "GST_PHM": deg(out.phi_m), "GST_PSM": deg(out.psi_m), "GST_THR": deg(out.theta_r),
                "GST_PHR": deg(out.phi_r), "GST_PSR": deg(out.psi_r), "GST_EMG": out.sigma,
                "GST_GRIP": int(out.f3 > 0), "GST_SEQ": int(out.seq_state), "GST_RHO": int(out.rho),
                "GST_LOOPS": int(self.loops_asked), "GST_DONE": int(self.loops_done)}
