"""What a flight mode may use: the mode context (`self.ctx` of every mode).

    ctx.params[NAME]                      every vehicle parameter (the mode's own PARAMS included)
    ctx.model                             the vehicle model (mass, inertia, rotors: companion/control/base.py)
    ctx.t, ctx.now, ctx.state             flight clock, link clock, the last estimate (VehicleState)
    ctx.sysid                             the vehicle's MAVLink system id (the server's, or the runner's)
    ctx.health, ctx.contacts, ctx.frame   sensor/link health, the systems heard, the local frame
    ctx.target.update(t, ctx.contacts)    the tracked ground target's estimate (companion/target_estimate.py)
    ctx.home, ctx.in_air, ctx.mission     home (local, m), flying or not, the stored mission
    ctx.roi                               region of interest (local point) or None: DO_SET_ROI_LOCATION
    ctx.follower, ctx.yaw                 the setpoint shapers (companion/setpoints.py)
    ctx.track(t, target, ...)             fly toward a point at the cruise speeds -> Reference
    ctx.land(t, state, xy)                descend at xy to the ground -> Reference
    ctx.idle(t, state)                    motors at idle, level -> Reference
    ctx.text(severity, text), ctx.deny(text)        STATUSTEXT (deny returns a DENIED result)
    ctx.switch(name, **args)              request another mode (as a ground station would)
    ctx.mode_named(main, sub)             the selectable mode of those PX4 numbers (None: none)
    ctx.select(name), ctx.go_idle()       show a mode while on the ground; motors to idle on the ground
    ctx.disarm_landed(text)               motors off, on the ground
    ctx.failsafe(action, reason)          apply a failsafe action ("HOLD", "LAND", "RTL" or None)
    ctx.declare_faulty(reason), ctx.faulty   the vehicle says MAV_STATE_EMERGENCY from then on (None: healthy)
    ctx.latest(stream), ctx.forget(stream)  the last sample of an input stream, (now, sample)

Everything is in the thesis frame; time is given, never read. A mode must not reach past this
object (no other object's private fields).
"""

from __future__ import annotations

import math
from collections import deque

from companion.contacts import Contacts
from companion.control.base import Reference, VehicleModel, VehicleState
from companion.health import Health
from companion.local_frame import LocalFrame
from companion.mission import Mission
from companion.params import Param
from companion.reference import yaw_quaternion
from companion.reports import RESULT_DENIED, CommandResult, Event, Severity
from companion.target_estimate import TargetTracker
from companion.quat import heading
from companion.setpoints import PointFollower, YawFollower

G = 9.81

# the setpoint shapers' and the landing helper's parameters (used by every mode)
PARAMS = [
    Param("VEH_IDLE_THR", 0.1, "", "thrust while armed on the ground, as a fraction of hover thrust", min=0.0, max=0.5),
    Param("NAV_CRUISE", 2.0, "m/s", "horizontal cruise speed between waypoints (DO_CHANGE_SPEED changes it "
          "for the mission)", min=0.1, max=30.0),
    Param("NAV_SPEED_MAX", 10.0, "m/s", "largest speed a mission or command may ask for", min=0.1),
    Param("NAV_SPEED_UP", 1.5, "m/s", "largest climb speed", min=0.1),
    Param("NAV_SPEED_DN", 1.0, "m/s", "largest descent speed", min=0.1),
    Param("NAV_ACC_MAX", 2.0, "m/s^2", "largest reference acceleration", min=0.1),
    Param("NAV_POS_GAIN", 1.5, "1/s", "reference speed per metre left near a target (smooth arrival)", min=0.1),
    Param("NAV_ACC_RAD", 0.5, "m", "waypoint acceptance radius when an item gives none", min=0.05),
    Param("NAV_ACC_RAD_Z", 0.3, "m", "altitude acceptance of a take-off or climb", min=0.05),
    Param("NAV_LAND_SPEED", 0.5, "m/s", "landing speed below NAV_LAND_ALT", min=0.05),
    Param("NAV_LAND_ALT", 2.0, "m", "height above home below which the landing slows to NAV_LAND_SPEED", min=0.0),
    Param("NAV_YAW_RATE", 45.0, "deg/s", "largest heading reference rate", min=1.0),
    Param("NAV_YAW_ACC", 60.0, "deg/s^2", "largest heading reference angular acceleration", min=1.0),
]


class ModeContext:
    def __init__(self, model: VehicleModel, params, manager):
        self.params = params
        self.model = model
        self.hover_thrust = model.mass * G
        self.max_thrust = model.max_rotor_thrust * len(model.rotors)
        self.t = 0.0
        self.now: float | None = None
        self.state: VehicleState | None = None
        self.health = Health()
        self.contacts = Contacts()  # targets and peers heard on the MAVLink links
        self.target = TargetTracker(params)  # the ground target's filter: a tracking mode updates it
        self.frame = LocalFrame(params)
        self.mission = Mission(self)
        self.follower = PointFollower()
        self.yaw = YawFollower()
        self.events: deque[Event] = deque(maxlen=1000)
        self.speed_override: float | None = None  # DO_REPOSITION / DO_CHANGE_SPEED command
        self.roi: tuple | None = None  # DO_SET_ROI_LOCATION: local point the front turns to (HOLD)
        self.sysid = 1  # MAVLink system id: set by the MAVLink server, or the in-process runner
        self.faulty: str | None = None  # why the vehicle declared itself faulty (HEARTBEAT: EMERGENCY)
        self._manager = manager

    # -- what the vehicle is doing

    @property
    def home(self) -> tuple | None:
        return self.frame.home

    @property
    def in_air(self) -> bool:
        return self._manager.detector.in_air

    @property
    def detector(self):
        """The landing detector (companion/landing_detector.py): `restart()` when a landing begins;
        `held()` / `airborne()` when a mode knows better than the height (a vehicle thrown by hand)."""
        return self._manager.detector

    @property
    def mode(self) -> str:
        return self._manager.mode

    def height(self, state: VehicleState) -> float:
        return self.frame.height(state.p)

    # -- reports

    def text(self, severity: int, text: str) -> None:
        self.events.append(Event("text", text=text, severity=int(severity)))

    def deny(self, text: str) -> CommandResult:
        self.text(Severity.WARNING, text)
        return CommandResult(RESULT_DENIED, text)

    # -- other modes

    def switch(self, name: str, **args) -> CommandResult:
        return self._manager.set_mode(name, **args)

    def mode_named(self, main: int, sub: int) -> str | None:
        for mode in self._manager.modes.values():
            if mode.SELECTABLE and (main, sub) in (mode.PX4, *mode.PX4_ALSO):
                return mode.NAME
        return None

    def select(self, name: str) -> CommandResult:
        return self._manager.select(name)

    def go_idle(self) -> None:
        self._manager.go_idle()

    def disarm_landed(self, text: str) -> None:
        """Motors off: the mode knows the vehicle is on the ground (a blind descent's end)."""
        self._manager.disarm_landed(text)

    def failsafe(self, action: str | None, reason: str) -> None:
        self._manager.failsafes.act(action, reason)

    def declare_faulty(self, reason: str | None) -> None:
        """Faulty from now on (its HEARTBEAT says MAV_STATE_EMERGENCY), or healthy again with None."""
        if reason is not None and self.faulty is None:
            self.text(Severity.CRITICAL, f"Faulty: {reason}")
        elif reason is None and self.faulty is not None:
            self.text(Severity.INFO, "Faulty status cleared")
        self.faulty = reason

    def latest(self, stream: str):
        return self._manager.inputs.latest(stream)

    def forget(self, stream: str) -> None:
        self._manager.inputs.forget(stream)

    # -- reference helpers

    def reset_references(self) -> None:
        if self.state is not None:
            self.follower.reset(self.state.p, (0.0, 0.0, 0.0), self.t)
            self.yaw.reset(heading(self.state.q), self.t)

    def ensure_references(self) -> None:
        """Start the setpoint shapers from the estimate if nothing has run them yet."""
        if self.follower.p is None:
            self.reset_references()

    def ref_position(self):
        if self.follower.p is not None:
            return self.follower.p
        return self.state.p if self.state is not None else (0.0, 0.0, 0.0)

    def stopping_point(self):
        return self.follower.stopping_point(self.params["NAV_ACC_MAX"])

    def cruise(self) -> float:
        prm = self.params
        speed = self.speed_override or self._manager.active.cruise_speed() or prm["NAV_CRUISE"]
        return min(speed, prm["NAV_SPEED_MAX"])

    def track(self, t: float, target, v_xy: float | None = None, v_up: float | None = None,
              v_dn: float | None = None, yaw: float | None = None) -> Reference:
        """Fly the setpoint toward `target` (local, m); yaw: heading psi to turn to (None: keep)."""
        prm = self.params
        p, v, a = self.follower.step(
            t, target, self.cruise() if v_xy is None else v_xy, prm["NAV_SPEED_UP"] if v_up is None else v_up,
            prm["NAV_SPEED_DN"] if v_dn is None else v_dn, prm["NAV_ACC_MAX"], prm["NAV_POS_GAIN"])
        q_yaw = self.yaw.step(t, self.yaw.psi if yaw is None else yaw, math.radians(prm["NAV_YAW_RATE"]),
                              math.radians(prm["NAV_YAW_ACC"]))
        return Reference(p, v, a, q_yaw)

    def land(self, t: float, state: VehicleState, xy) -> Reference:
        """Descend at xy: NAV_SPEED_DN high up, NAV_LAND_SPEED below NAV_LAND_ALT; the target is below
        the ground so that the vehicle settles and the landing detector fires."""
        prm = self.params
        v_dn = prm["NAV_LAND_SPEED"] if self.height(state) < prm["NAV_LAND_ALT"] else prm["NAV_SPEED_DN"]
        ground = self.home[2] if self.home else state.p[2]
        return self.track(t, (xy[0], xy[1], ground - 1.0), v_dn=v_dn)

    def idle(self, t: float, state: VehicleState) -> Reference:
        """Motors at idle on the ground: level attitude, current heading, VEH_IDLE_THR of hover."""
        self.follower.reset(state.p, (0.0, 0.0, 0.0), t)
        psi = heading(state.q)
        self.yaw.reset(psi, t)
        q = yaw_quaternion(psi)
        return Reference(tuple(state.p), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), q, q=q, w=(0.0, 0.0, 0.0),
                         thrust=self.params["VEH_IDLE_THR"] * self.hover_thrust)

