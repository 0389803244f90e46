"""THROW: armed with the motors stopped, held in a hand, thrown in any attitude; the motors start
once the vehicle has left the hand, the toss law (§4.3, companion/control/toss.py) brings it upright
and holds its altitude, then the mode TH_NEXT_MODE names takes over (ArduCopter's THROW_NEXTMODE).

Entered on arming (selected on the ground: DO_SET_MODE 13:0 disarmed, then arm) or by DO_SET_MODE
13:0 while armed on the ground; a mission's DO_SET_MODE 13:0 item (companion/mission.py: with
TH_NEXT_MODE 2 the mission resumes at the next item).  Main mode
13 is one PX4 does not use (PX4 numbers 1-11; 12 is the tests' example modes'), so any ground
station selects it by number; `quatstack gcs mode THROW` by name.

Stages (telemetry THR_STAGE, STATUSTEXT "Throw: ..."), and `timeline` (flight time each was reached):
    1 waiting     armed, motors stopped (not idle), in the hand; disarmed after TH_WAIT_TOUT
    2 launched    a push (gamma_mu of (4.55) > 0.5) not yet followed by a release (back to 1 when
                  the detector forgets it)                                 timeline "launched": the push
    3 free fall   the detector (companion/launch_detector.py) saw the release or a drop: motors on
                                                                       "free_fall" (its onset), "motors_on"
    4 recovering  motors on and their thrust felt (gamma_a > 0.5)      "recovering"; "upright"
    5 recovered   the law's gamma_R > TH_GR_DONE: holding the altitude "recovered"
    6 handed over to TH_NEXT_MODE once settled for TH_SETTLE            "handed_over"
Telemetry also THR_GMU (gamma_mu), THR_GA (gamma_a), THR_GR (gamma_R); kept after the handover.

Safety: the motors start only in this mode, armed (after the arming checks), and (TH_START_LIT = 0)
only when the launch detector has seen a throw or a drop higher than TH_DROP_H, never a carry, a
set-down, a short drop or a shake.  TH_START_LIT = 1 is the thesis's start: rotor speeds times
gamma_mu (4.56), which already spins the motors when the push begins, still in the hand.  Until
recovered: no touchdown detection, and failsafes do not take over (a thrown vehicle is left to
recover); afterwards they may.  The altitude held (z_usr of (4.58)) is the throw's highest point
(TH_ALT < 0), or TH_ALT above home; the attitude reference after recovery is the position hold's (the stack's
controller toward the point where it recovered) when a position source is fresh, else level at the
heading it had.

TH_METHOD 1 flies the ArduCopter-like baseline (companion/control/throw_baseline.py) instead, with
its own throw detection (free fall or speed, as ArduCopter's mode_throw detects), on the same throws.
"""

from __future__ import annotations

from companion.control.base import ControlOutput, VehicleState
from companion.control import toss
from companion.launch_detector import PARAMS as DETECTOR_PARAMS, LaunchDetector
from companion.modes.base import ALL_FAILSAFES, AttitudeOverride, Mode
from companion.health import pose_ok
from companion.params import Param
from companion.reference import yaw_quaternion
from companion.quat import heading
from companion.reports import ACCEPTED, Severity

THROW_MAIN = 13  # PX4 custom main mode (PX4 uses 1-11)
NEXT_MODES = ("HOLD", "LAND", "MISSION", "GUIDED")  # TH_NEXT_MODE 0..3
METHODS = ("thesis", "baseline")  # TH_METHOD 0..1
IDLE, WAITING, LAUNCHED, FREE_FALL, RECOVERING, RECOVERED, HANDED_OVER = range(7)
STAGE_WORDS = ("idle", "waiting", "launched", "free fall", "recovering", "recovered", "handed over")
SETTLED_VZ = 0.5  # m/s: vertical speed below which a recovered vehicle counts as settled


def _baseline():
    """The baseline law's class, or None when companion/control/throw_baseline.py is not installed."""
    try:
        from companion.control.throw_baseline import ThrowBaseline
    except ImportError:
        return None
    return ThrowBaseline


def _baseline_params() -> list:
    cls = _baseline()
    return list(getattr(cls, "PARAMS", [])) if cls is not None else []


MODE_PARAMS = [
    Param("TH_METHOD", 0, "", "throw: 0 the thesis's law (§4.3), 1 the ArduCopter-like baseline", min=0,
          max=len(METHODS) - 1, integer=True),
    Param("TH_NEXT_MODE", 0, "", "throw: the mode after recovery: 0 hold, 1 land, 2 mission, 3 guided (hold "
          "when it refuses)", min=0, max=len(NEXT_MODES) - 1, integer=True),
    Param("TH_WAIT_TOUT", 30.0, "s", "throw: disarm when not thrown this long after THROW began", min=1.0),
    Param("TH_SETTLE", 1.0, "s", "throw: after recovery, how long it must stay upright (tilt below TH_ALPHA_TH) "
          "and slow (vertical speed below 0.5 m/s) before the handover", min=0.0),
    Param("TH_ALT", -1.0, "m", "throw: altitude held after the throw, above home; < 0: the highest point of "
          "the throw (its apex; the release point for a throw downward): a vehicle that falls back through its "
          "release height at the throw's speed cannot stop above it", min=-1.0),
    Param("TH_START_LIT", 0, "", "throw: 1: motors at gamma_mu (4.56) as the thesis does, spinning from the push, "
          "still in the hand; 0: only after the launch detector confirms a release or a drop",
          min=0, max=1, integer=True),
]


class Throw(Mode):
    NAME = "THROW"
    PX4 = (THROW_MAIN, 0)
    SELECTABLE = True
    ENTER_ON_ARMING = True
    NEEDS_POSITION = False  # detection and recovery use the IMU only
    DETECTS_TOUCHDOWN = False
    FAILSAFE_MAY = frozenset()  # until recovered (the instance's, set per stage)
    OVERRIDES_ATTITUDE = True
    FAULT_CHECKS = False  # it tumbles on purpose until recovered (then it hands over to a mode that checks)
    TELEMETRY = ("THR_STAGE", "THR_GMU", "THR_GA", "THR_GR")
    PARAMS = [*toss.PARAMS, *DETECTOR_PARAMS, *MODE_PARAMS, *_baseline_params()]

    def __init__(self, ctx):
        super().__init__(ctx)
        self.stage = IDLE
        self.timeline: dict[str, float] = {}
        self.values: dict[str, float] = {}
        self.law = None

    # -- switching

    def enter(self, **args):
        ctx = self.ctx
        if ctx.in_air:
            return ctx.deny("Throw denied: flying (arm it on the ground or in the hand)")
        method = self.method = int(ctx.params["TH_METHOD"])
        self.own_gate = method == 1 or bool(ctx.params["TH_START_LIT"])  # the law's gate, not the detector's
        if method == 1:
            cls = _baseline()
            if cls is None:
                return ctx.deny("Throw denied: TH_METHOD 1 needs companion/control/throw_baseline.py")
            self.law = cls(ctx.model, ctx.params)
        else:
            self.law = toss.ThesisToss(ctx.model, ctx.params)
            if ctx.home is not None:
                self.law.ground_z = ctx.home[2]
        t = ctx.t
        self.law.start(t)
        self.detector = LaunchDetector(ctx.params)
        self.detector.start(t)
        self.t_enter = t
        self.timeline = {}
        self.values = {}
        self.motors_on = False
        self.z_hold: float | None = None
        self.fall_z: float | None = None
        self.hold_point = None
        self.hold_heading = None
        self.settled_since: float | None = None
        self.FAILSAFE_MAY = frozenset()
        self.stage = IDLE
        self._reach(WAITING, t, f"waiting (motors stopped, {METHODS[method]} law)")
        return ACCEPTED

    def exit(self) -> None:
        if self.stage < HANDED_OVER:
            self.stage = IDLE

    # -- the position loop

    def run(self, t, state):
        ctx = self.ctx
        if self.stage <= LAUNCHED and not self.motors_on:
            ctx.detector.held()
            if t - self.t_enter >= ctx.params["TH_WAIT_TOUT"]:
                ctx.disarm_landed(f"Throw: not thrown within {ctx.params['TH_WAIT_TOUT']:.0f} s: disarmed")
                return None
        if self.stage < RECOVERED or self.hold_point is None:
            ref = ctx.idle(t, state)  # for the logs: the toss law flies (attitude())
            return ref
        if self._settled(t, state):
            return self._hand_over(t)
        return ctx.track(t, self.hold_point)

    def _settled(self, t: float, state: VehicleState) -> bool:
        step_ok = self.values.get("upright", 0.0) > 0.5 and abs(state.v[2]) < SETTLED_VZ
        if not step_ok:
            self.settled_since = None
            return False
        if self.settled_since is None:
            self.settled_since = t
        return t - self.settled_since >= self.ctx.params["TH_SETTLE"]

    def _hand_over(self, t: float):
        ctx = self.ctx
        name = NEXT_MODES[int(ctx.params["TH_NEXT_MODE"])]
        self.stage = HANDED_OVER  # before the switch: exit() keeps the stages of a handover
        result = ctx.switch(name)
        if not result.ok and name != "HOLD":
            name, result = "HOLD", ctx.switch("HOLD")
        if not result.ok:  # nothing takes it: keep holding here
            self.stage = RECOVERED
            self.settled_since = None
            return ctx.track(t, self.hold_point)
        self._reach(HANDED_OVER, t, f"handed over to {name}")
        return None  # the new mode answers this tick

    # -- the attitude loop

    def attitude(self, t, state, ref, dt, controller):
        ctx = self.ctx
        accel = ctx.health.accel
        permitted = self.detector.update(t, dt, accel)
        if self.stage >= RECOVERED and self.hold_point is not None and pose_ok(ctx.health, ctx.params, t):
            q_usr = controller.update(state, ref, dt).q_d  # the position hold's attitude
        elif self.hold_heading is not None:
            q_usr = yaw_quaternion(self.hold_heading)
        else:
            q_usr = None
        step = self.law.update(t, dt, accel, state, self._z_usr(state), q_usr)
        if self.own_gate:
            gate = step.gate
        else:
            gate = 1.0 if permitted else 0.0
            if permitted and step.values.get("launched", 1.0) < 0.5:
                self.law.released(t)  # a drop: no push for the law to see
        self._stages(t, state, step, gate, permitted)
        return AttitudeOverride(ControlOutput(step.thrust, step.torque, step.q_d), gate)

    def _z_usr(self, state: VehicleState) -> float:
        if self.z_hold is not None:
            return self.z_hold
        return state.p[2]  # not yet released: nothing to hold

    def _stages(self, t: float, state: VehicleState, step, gate: float, permitted: bool) -> None:
        ctx, prm, det = self.ctx, self.ctx.params, self.detector
        v = step.values
        g_mu = v.get("gmu", det.gamma_mu)
        g_a = v.get("ga", toss.free_fall_gate(_norm(ctx.health.accel), prm["TH_ALPHA_A"], prm["TH_BETA_A"]))
        self.values = {"gmu": g_mu, "ga": g_a, "gr": v.get("gr", 0.0), "upright": float(step.upright)}
        if det.falling_since is None:
            self.fall_z = None
        elif self.fall_z is None:
            self.fall_z = state.p[2]  # where this free fall began
        if not self.motors_on:
            if gate > 0.0:
                self._launched(t, det)
            else:  # a push shows as "launched" until the detector forgets it (a shake)
                self.stage = LAUNCHED if det.pushed_at is not None else WAITING
        if self.stage >= FREE_FALL:
            if prm["TH_ALT"] >= 0.0:
                self.z_hold = (ctx.home[2] if ctx.home else 0.0) + prm["TH_ALT"]
            elif self.z_hold is None:
                self.z_hold = self.fall_z if self.fall_z is not None else state.p[2]
            elif self.stage < RECOVERED:  # the highest point of the throw so far
                self.z_hold = max(self.z_hold, state.p[2])
        if self.motors_on and self.stage == FREE_FALL and g_a >= 0.5 and (det.launched_at is not None or gate > 0):
            self._reach(RECOVERING, t, "recovering")
        if self.stage >= RECOVERING and step.upright:
            self.timeline.setdefault("upright", t)
        if self.stage == RECOVERING and step.recovered:
            self._recovered(t, state)

    def _launched(self, t: float, det: LaunchDetector) -> None:
        """The motor gate opened: the detector saw the release (or a drop); TH_START_LIT or the baseline
        opened it themselves.  The timeline gets the push and the fall's onset, as the detector saw them."""
        self.motors_on = True
        self.timeline.setdefault("launched", det.pushed_at if det.pushed_at is not None and det.kind != "drop" else t)
        self.timeline.setdefault("free_fall", det.fall_started if det.fall_started is not None else t)
        self.timeline.setdefault("motors_on", t)
        self.stage = FREE_FALL
        self.ctx.detector.airborne()
        how = {"throw": "thrown", "drop": "dropped"}.get(det.kind, "gate open")
        self.ctx.text(Severity.INFO, f"Throw: launched ({how}), free fall: motors on")

    def _recovered(self, t: float, state: VehicleState) -> None:
        ctx = self.ctx
        self._reach(RECOVERED, t, "recovered: holding altitude")
        self.FAILSAFE_MAY = ALL_FAILSAFES
        self.hold_heading = heading(state.q)
        ctx.follower.reset(state.p, state.v, t)
        ctx.yaw.reset(self.hold_heading, t)
        x, y, _ = ctx.stopping_point()
        self.hold_point = (x, y, self.z_hold if self.z_hold is not None else state.p[2])

    def _reach(self, stage: int, t: float, words: str) -> None:
        key = STAGE_WORDS[stage].replace(" ", "_")
        self.timeline.setdefault(key, t)
        self.stage = max(self.stage, stage)
        self.ctx.text(Severity.INFO, f"Throw: {words}")

    # -- reports

    def telemetry(self) -> dict[str, float]:
        if self.stage == IDLE and not self.timeline:
            return {}
        v = self.values
        return {"THR_STAGE": int(self.stage), "THR_GMU": v.get("gmu", 0.0), "THR_GA": v.get("ga", 0.0),
                "THR_GR": v.get("gr", 0.0)}


def _norm(v) -> float:
    return (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) ** 0.5
