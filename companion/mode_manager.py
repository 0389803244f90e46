"""The mode manager: which flight mode flies, how modes change, and the position loop that runs them.

    manager = ModeManager(model, params, modes=MODES)
    result = manager.set_mode("HOLD", preselect=True)   # as a ground station asks (DO_SET_MODE)
    result = manager.set_mode("TAKEOFF", altitude=5.0)  # as a command asks (NAV_TAKEOFF)
    ref = manager.reference(t, state)                   # each attitude-loop tick

Switching follows ArduCopter's set_mode: the new mode's `check` (its arguments), then the state
checks (flying, armed, position), then its `enter` may refuse; only then the old mode's `exit`
runs and the new one becomes active. Disarmed, a mode is only selected (shown, and entered on
arming if it says so); on the ground at idle, HOLD is only selected.

The position loop (LOOP_POS_HZ on the flight clock) runs the active mode; between its ticks its
last answer is carried forward (companion/loops.py `extrapolate`), and it runs at once when the
arming state or the mode changed. The planner loop (LOOP_PLAN_HZ) keeps the world model and
runs the active mode's `plan`. Pure: no I/O, the clocks are given.
"""

from __future__ import annotations

from companion.control.base import Reference, VehicleModel, VehicleState
from companion.failsafe import Failsafes, InputStreams
from companion.health import pose_ok, prearm_failures, resting
from companion.landing_detector import LandedState, LandingDetector
from companion.loops import RateGate, body_rate, extrapolate
from companion.modes.base import Mode
from companion.modes.context import ModeContext
from companion.reports import ACCEPTED, RESULT_DENIED, CommandResult, Severity


_NOT_YET = object()  # the held yaw rate is computed at the first extrapolation, if any


class ModeManager:
    def __init__(self, model: VehicleModel, params, modes: tuple[type[Mode], ...]):
        self.params = params
        self.ctx = ctx = ModeContext(model, params, self)
        self.detector = LandingDetector(params, ctx.hover_thrust)
        self.failsafes = Failsafes(ctx, self)
        self.inputs = InputStreams()
        self.modes: dict[str, Mode] = {}
        for cls in modes:
            if cls.NAME in self.modes:
                raise ValueError(f"two modes are named {cls.NAME}")
            self.modes[cls.NAME] = cls(ctx)
        self.active: Mode = self.modes["DISARMED"]
        self.selected = "HOLD"  # the mode shown (and entered on arming) while on the ground
        self.terminated = False  # DO_FLIGHTTERMINATION: motors off, no arming until a restart (as PX4)
        self.position_gate = RateGate(params["LOOP_POS_HZ"])
        self.planner_gate = RateGate(params["LOOP_PLAN_HZ"])
        self._held: Reference | None = None  # the position loop's last answer, its time and yaw rate
        self._held_t = 0.0
        self._held_key = None
        self._held_yaw_rate = None
        self._previous: Reference | None = None  # the answer before it
        self._previous_t = 0.0
        self.resume = None  # a saved flying state to decide on after a restart (companion/flight_state.py)

    # -- what is flying

    @property
    def mode(self) -> str:
        return self.active.NAME

    @property
    def armed(self) -> bool:
        return self.active.NAME != "DISARMED"

    @property
    def nav_mode(self) -> str:
        """The mode a ground station is shown: the selected one while on the ground."""
        return self.selected if self.active.ON_GROUND else self.active.NAME

    @property
    def position_lost(self) -> bool:
        return self.active.NAME == "DESCEND"

    @property
    def pose_ok(self) -> bool:
        return pose_ok(self.ctx.health, self.params, self.ctx.t)

    # -- switching

    def select(self, name: str) -> CommandResult:
        self.selected = name
        return ACCEPTED

    def set_mode(self, name: str, preselect: bool = False, denied: str | None = None, **args) -> CommandResult:
        """Ask for mode `name` with its arguments. preselect: as a ground station selects a mode by
        name (disarmed, it is shown and kept for arming); otherwise a disarmed vehicle refuses.
        denied: the word refusals start with (default: the mode's DENIED)."""
        ctx = self.ctx
        mode = self.modes.get(name)
        if mode is None:
            return ctx.deny(f"Mode {name} is not supported")
        word = denied or mode.DENIED
        refused = mode.check(**args)
        if refused is not None:
            return refused
        if mode.NEEDS_FLYING and not (self.armed and ctx.in_air):
            return ctx.deny(f"{word} denied: not flying")
        if not self.armed or (self.active.ON_GROUND and mode.SELECT_ON_IDLE):
            if preselect or mode.SELECT_ON_IDLE:
                return mode.select_on_ground()
            return ctx.deny(f"{word} denied: disarmed")
        if self.position_lost and mode.NEEDS_POSITION:
            return ctx.deny(f"{word} denied: no position estimate")
        result = mode.enter(**args) or ACCEPTED
        if result.ok:
            self._activate(mode)
        return result

    def force_mode(self, name: str, **args) -> None:
        """Enter a mode without the checks (a failsafe's action, the position source's return)."""
        mode = self.modes[name]
        result = mode.enter(**args) or ACCEPTED
        if result.ok:
            self._activate(mode)

    def _activate(self, mode: Mode) -> None:
        if mode is not self.active:
            self.active.exit()
            self.active = mode

    def go_idle(self) -> None:
        """On the ground, motors at idle (after a touchdown, or a mission ended on the ground)."""
        self._activate(self.modes["ARMED"])

    # -- arming

    def prearm_failures(self) -> list[str]:
        ctx = self.ctx
        failures = prearm_failures(ctx.health, self.params, ctx.t, ctx.state,
                                   self.failsafes.firmware_link_ok(ctx.now))
        return (["flight terminated (restart the onboard process)"] if self.terminated else []) + failures

    def arm(self, force: bool = False) -> CommandResult:
        ctx = self.ctx
        if self.armed:
            return ACCEPTED
        failures = self.prearm_failures()
        if failures and not force:
            text = "Arming denied: " + "; ".join(failures)
            ctx.text(Severity.CRITICAL, text)
            return CommandResult(RESULT_DENIED, text)
        if ctx.state is None:
            return CommandResult(RESULT_DENIED, "Arming denied: no state estimate")
        self._arm(ctx.state)
        ctx.text(Severity.INFO, "Armed" + (" (forced)" if failures else ""))
        selected, self.selected = self.selected, "HOLD"
        mode = self.modes.get(selected)
        if mode is not None and mode.ENTER_ON_ARMING and mode.ready_on_arming():
            self.set_mode(selected)  # like PX4: arming in mission mode starts the mission
        return ACCEPTED

    def _arm(self, state: VehicleState | None) -> None:
        ctx = self.ctx
        self._activate(self.modes["ARMED"])
        self.failsafes.armed_at = ctx.now
        self.detector.armed()
        if not ctx.in_air and state is not None and not ctx.frame.home_manual:
            ctx.frame.home = tuple(state.p)  # home is where it armed, on the ground (PX4, ArduPilot)
        ctx.reset_references()

    def resume_armed(self, name: str) -> None:
        """Armed again in the air after a restart, flying mode `name` (companion/flight_state.py): home
        is kept, no pre-arm checks (the vehicle is flying; refusing would drop it)."""
        self.detector.airborne()
        self._activate(self.modes["ARMED"])
        self.failsafes.armed_at = self.ctx.now
        self.ctx.reset_references()
        self.selected = "HOLD"
        self.force_mode(name)

    def start_scripted(self, name: str, preselect: bool = False, **args) -> CommandResult:
        """Armed at once, without the pre-arm checks, in mode `name` (a scripted run, in-process);
        preselect: asked for as a ground station asks (set_mode's preselect)."""
        self._arm(self.ctx.state)
        result = self.set_mode(name, preselect=preselect, **args)
        if not result.ok:
            self.disarm_now(f"Disarmed: {result.text}")
        return result

    def disarm(self, force: bool = False) -> CommandResult:
        ctx = self.ctx
        if not self.armed:
            return ACCEPTED
        if ctx.in_air and not force:
            text = "Disarming denied: in the air (land first, or force)"
            ctx.text(Severity.CRITICAL, text)
            return CommandResult(RESULT_DENIED, text)
        self.disarm_now("Disarmed" + (" (forced in the air)" if ctx.in_air else ""))
        return ACCEPTED

    def disarm_now(self, text: str) -> None:
        ctx = self.ctx
        self._activate(self.modes["DISARMED"])
        self.selected = "HOLD"
        ctx.forget("offboard")
        # a finished mission stays COMPLETE on its last item (as PX4 reports it) until it is flown
        # again, when the MISSION mode starts it over (companion/modes/mission.py)
        ctx.text(Severity.INFO, text)

    def terminate(self) -> CommandResult:
        """DO_FLIGHTTERMINATION: motors off at once, wherever the vehicle is; latched until a restart."""
        if not self.armed:
            return self.ctx.deny("Flight termination denied: disarmed")
        self.terminated = True
        self.disarm_now("Flight terminated: motors off")
        return ACCEPTED

    def disarm_landed(self, text: str) -> None:
        self.detector.in_air = False
        self.disarm_now(text)

    # -- the loops

    def reference(self, t: float, state: VehicleState) -> Reference | None:
        """The reference of this tick for Onboard.step; None = motors off (module docstring)."""
        if self.planner_gate.due(t):
            self.plan(t)
        key = (self.armed, self.active)
        # a restart waiting for its decision runs the position loop every tick: the motors are off until then
        if not self.position_gate.due(t) and key == self._held_key and self.resume is None:
            self.ctx.t, self.ctx.state = t, state
            held = self._held
            if held is None:
                return None
            if self._held_yaw_rate is _NOT_YET:  # the yaw rate of the last two answers, once
                previous = self._previous
                self._held_yaw_rate = (body_rate(previous.q_yaw, held.q_yaw, self._held_t - self._previous_t)
                                       if previous is not None else None)
            return extrapolate(held, t - self._held_t, self._held_yaw_rate)
        ref = self.navigate(t, state)
        self._previous, self._previous_t = self._held, self._held_t
        self._held, self._held_t, self._held_key = ref, t, (self.armed, self.active)
        self._held_yaw_rate = _NOT_YET
        return ref

    def plan(self, t: float) -> None:
        """The planner loop: the world model (contacts heard), then the active mode's planning."""
        self.ctx.contacts.expire(t, self.params["NAV_CONT_TOUT"])
        self.active.plan(t)

    def navigate(self, t: float, state: VehicleState) -> Reference | None:
        """One pass of the position loop."""
        ctx = self.ctx
        ctx.t, ctx.state = t, state
        if self.resume is not None and (self.armed or self.resume.decide(self, t, state)):
            self.resume = None
        if ctx.home is None and not self.armed and ctx.health.pose_time is not None and ctx.frame.known \
                and resting(ctx.health, self.params, state):
            ctx.frame.home = tuple(state.p)  # a first home where it rests (PX4: on the ground); arming renews it
        self._update_air(t, state)
        if self.armed:
            self.failsafes.check_position(t)
            self.failsafes.check_battery()
        if not self.armed:
            ctx.reset_references()
            return None
        for _ in range(3):  # a mode may switch modes; the new mode answers in the same tick
            mode = self.active
            ref = mode.run(t, state)
            if ref is not None or not self.armed:
                return ref
            if self.active is mode:
                break
        return ctx.idle(t, state)

    def _update_air(self, t: float, state: VehicleState) -> None:
        """In-air flag, landing detector, auto-disarm, landed state."""
        ctx, detector, active = self.ctx, self.detector, self.active
        height = ctx.height(state)
        detector.lift(height, self.armed, active.ON_GROUND, state.v)
        landing = active.is_landing()
        if self.armed and landing and active.DETECTS_TOUCHDOWN and \
                detector.settled(t, state, height, ctx.health.thrust):
            self._touchdown(t)
        if self.active.NAME == "ARMED" and detector.disarm_due(t):
            self.disarm_now("Landed: disarmed")
        active = self.active
        if active.ON_GROUND:
            detector.landed_state = LandedState.IN_AIR if ctx.in_air else LandedState.ON_GROUND
        elif active.taking_off(state):
            detector.landed_state = LandedState.TAKEOFF
        elif active.is_landing():
            detector.landed_state = LandedState.LANDING
        else:
            detector.landed_state = LandedState.IN_AIR if ctx.in_air else LandedState.TAKEOFF

    def _touchdown(self, t: float) -> None:
        landed_in = self.active
        shown = self.nav_mode
        self.detector.touched_down(t)
        self.go_idle()
        self.selected = shown if landed_in.SELECTABLE else "HOLD"
        self.ctx.text(Severity.INFO, "Landed")
        landed_in.on_touchdown(t)
