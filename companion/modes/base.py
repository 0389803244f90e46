"""The contract of a flight mode: what a mode is told, what it answers, what it declares.

A mode is a class with a NAME, a handful of traits, and a few methods; the mode manager
(companion/mode_manager.py) keeps one instance of each registered mode (companion/modes/registry.py)
and switches between them as ArduCopter's set_mode does: the new mode's `check` and `enter` may
refuse, then the old mode's `exit` runs, then the new one becomes active. Every mode is built
with the context (companion/modes/context.py) as `self.ctx`, which is all it may use.

Traits (class attributes)
    NAME            str, upper case: the mode's name in STATUSTEXT, logs, `quatstack gcs mode`
    PX4             (main, sub): the PX4 custom mode a ground station is shown (vocabulary/px4_modes.py)
    PX4_ALSO        more (main, sub) pairs that select this mode (e.g. AUTO.READY for HOLD)
    SELECTABLE      a ground station may ask for it by DO_SET_MODE / SET_MODE
    ENTER_ON_ARMING selected on the ground, it starts when the vehicle arms (PX4: mission, take-off)
    ON_GROUND       motors off or at idle on the ground (the disarmed and armed-idle modes)
    SELECT_ON_IDLE  asked for while armed at idle on the ground, it is only selected (HOLD)
    NEEDS_POSITION  refused while the position source is lost, and left (blind descent) when it is
    NEEDS_FLYING    refused unless armed and in the air (orbit)
    DETECTS_TOUCHDOWN  while `is_landing()`, the landing detector may declare touchdown and disarm
    SYSTEM_CRITICAL the vehicle reports MAV_STATE_CRITICAL while in it (a failsafe mode)
    FAILSAFE_MAY    failsafe actions ("HOLD", "LAND", "RTL") that may replace this mode; others
                    leave it flying ("continuing ...")
    DENIED          the word that starts a refusal: "<DENIED> denied: <why>" (default: NAME capitalised)
    PARAMS          its own parameters (companion/params.py Param), shown over MAVLink PARAM
    COMMANDS        MAV_CMD ids this mode answers (COMMAND_LONG / COMMAND_INT): `command(cmd)`
    INPUTS          {stream: timeout parameter name}: input streams it reads (`on_input`); a
                    stream silent for longer than its timeout while the mode is active calls
                    `on_input_lost` once (link clock)
    OVERRIDES_ATTITUDE  `attitude()` replaces the stack's attitude law for the attitude loop
    FAULT_CHECKS    the fault detectors (companion/fault_detector.py) watch the vehicle in this mode
                    (off where it tumbles on purpose: THROW, TRAJECTORY's recovery studies)
    TELEMETRY       the names `telemetry()` reports (the runner logs them as tm_<name> columns)

Methods (all optional but `run`); times are the flight clock t (s) unless said, frames the thesis's
    check(**args) -> CommandResult | None    argument checks before any state check (None: fine);
                                             may apply the arguments (PX4's applyCommandParameters)
    select_on_ground() -> CommandResult     asked for while disarmed (default: shown and remembered)
    ready_on_arming() -> bool               ENTER_ON_ARMING modes: whether to start now
    enter(**args) -> CommandResult | None   take over (None: accepted); called again, without exit,
                                             when asked for while already active
    run(t, state) -> Reference | None       one position-loop tick (LOOP_POS_HZ): the reference
                                             (companion/control/base.py); None: motors idle, or
                                             the mode switched and the new one answers this tick
    exit()                                   another mode takes over
    is_landing() -> bool                     landing now (landed state, landing detector)
    taking_off(state) -> bool                climbing off the ground now (landed state)
    cruise_speed() -> float | None           horizontal speed of `ctx.track` (None: NAV_CRUISE)
    on_touchdown(t)                          the landing detector declared touchdown
    plan(t)                                  one planner-loop tick (LOOP_PLAN_HZ): planning work
    attitude(t, state, ref, dt, controller) -> AttitudeOverride | None   (OVERRIDES_ATTITUDE)
    command(cmd: ModeCommand) -> CommandResult   a MAV_CMD of COMMANDS
    on_input(stream, now, sample) / on_input_lost(stream, now)   INPUTS (now: link clock)
    telemetry() -> dict[str, float]          values a ground station is sent (NAMED_VALUE_FLOAT, or
                                             NAMED_VALUE_INT for an int; names of at most 10
                                             characters) and the runner logs (tm_<name>); {}: none
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from companion.control.base import ControlOutput, Reference, VehicleState
from companion.reports import CommandResult
from vocabulary.px4_modes import AUTO, AUTO_LOITER

ALL_FAILSAFES = frozenset({"HOLD", "LAND", "RTL"})


@dataclass(frozen=True, slots=True)
class AttitudeOverride:
    """A mode's own attitude law for one attitude-loop tick: the wrench to mix, and a motor gate
    g in 0..1 that scales every rotor's speed (so its thrust by g^2; 0 stops the motors)."""
    output: ControlOutput
    gate: float = 1.0


@dataclass(frozen=True, slots=True)
class ModeCommand:
    """A COMMAND_LONG / COMMAND_INT for a mode, as the MAVLink server hands it over.

    p[1]..p[7] are the raw parameters (NaN: unset; p[0] is unused). `position` is p5..p7 read as
    a position, already in the local thesis frame (x, y, z in m, None where unset); None with
    `position_error` saying why when they cannot be (an unsupported frame). `frame` is the
    MAV_FRAME of p5..p7 (COMMAND_LONG: MAV_FRAME_GLOBAL, AMSL, as PX4 reads it)."""
    command: int
    p: tuple
    position: tuple | None = None
    frame: int = 0
    position_error: str = ""


class Mode:
    NAME: ClassVar[str] = ""
    PX4: ClassVar[tuple[int, int]] = (AUTO, AUTO_LOITER)
    PX4_ALSO: ClassVar[tuple[tuple[int, int], ...]] = ()
    SELECTABLE: ClassVar[bool] = False
    ENTER_ON_ARMING: ClassVar[bool] = False
    ON_GROUND: ClassVar[bool] = False
    SELECT_ON_IDLE: ClassVar[bool] = False
    NEEDS_POSITION: ClassVar[bool] = True
    NEEDS_FLYING: ClassVar[bool] = False
    DETECTS_TOUCHDOWN: ClassVar[bool] = True
    SYSTEM_CRITICAL: ClassVar[bool] = False
    FAILSAFE_MAY: ClassVar[frozenset] = ALL_FAILSAFES
    DENIED: ClassVar[str] = ""
    PARAMS: ClassVar[list] = []
    COMMANDS: ClassVar[tuple[int, ...]] = ()
    INPUTS: ClassVar[dict[str, str]] = {}
    OVERRIDES_ATTITUDE: ClassVar[bool] = False
    FAULT_CHECKS: ClassVar[bool] = True
    TELEMETRY: ClassVar[tuple[str, ...]] = ()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if not cls.__dict__.get("DENIED"):
            cls.DENIED = cls.NAME.capitalize()

    def __init__(self, ctx):
        self.ctx = ctx

    # -- switching

    def check(self, **args) -> CommandResult | None:
        return None

    def select_on_ground(self) -> CommandResult:
        return self.ctx.select(self.NAME)

    def ready_on_arming(self) -> bool:
        return True

    def enter(self, **args) -> CommandResult | None:
        return None

    def exit(self) -> None:
        pass

    # -- the position loop

    def run(self, t: float, state: VehicleState) -> Reference | None:
        raise NotImplementedError

    def is_landing(self) -> bool:
        return False

    def taking_off(self, state: VehicleState) -> bool:
        return False

    def cruise_speed(self) -> float | None:
        return None

    def on_touchdown(self, t: float) -> None:
        pass

    # -- the planner loop, the attitude loop, commands, input streams

    def plan(self, t: float) -> None:
        pass

    def attitude(self, t: float, state: VehicleState, ref: Reference, dt: float, controller) -> AttitudeOverride | None:
        return None

    def command(self, cmd: ModeCommand) -> CommandResult:
        return self.ctx.deny(f"{self.DENIED} denied: command {cmd.command} not handled")

    def on_input(self, stream: str, now: float, sample) -> None:
        pass

    def on_input_lost(self, stream: str, now: float) -> None:
        pass

    def telemetry(self) -> dict[str, float]:
        return {}
