"""One vehicle's flight logic, as the MAVLink server and the onboard tick see it: a thin front over
the mode manager (companion/mode_manager.py). Pure logic: no I/O, no clock.

    vehicle = Vehicle(model, params={"MIS_TAKEOFF_ALT": 3.0})       # modes=companion.modes.registry.MODES
    vehicle.observe(t, accel=..., gyro=..., pose_time=..., gps=..., thrust=...)   # each tick
    vehicle.firmware_alive(now); vehicle.gcs_heartbeat(now); vehicle.check_links(now)
    commands, out, ref = onboard.step(t, vehicle.reference, accel, gyro, mocap, truth, law=vehicle.attitude_law)
    result = vehicle.arm(); vehicle.takeoff(5.0); vehicle.land(); vehicle.rtl(); vehicle.set_mode("MISSION")
    vehicle.fly_trajectory(trajectory); vehicle.start_in_mode("TAKEOFF")   # scripted, in-process runs
    vehicle.command(ModeCommand(...))          # a MAV_CMD some mode answers (NAV_TAKEOFF, DO_ORBIT, ...)
    vehicle.feed("offboard", now, sample)      # an input stream (offboard targets, ...)
    vehicle.set_mission(items); vehicle.start_mission()
    for event in vehicle.drain_events(): ...   # STATUSTEXT / MISSION_ITEM_REACHED / MISSION_CURRENT

Two clocks, both passed in:
    t    the flight clock (the simulator's in lockstep, the monotonic clock in real time): every
         reference, timer, hold time and landing detector runs on it.  `reference(t, state)` and
         `observe(t, ...)` carry it; commands act at the last t seen.
    now  the link clock (the wall clock the ground station and offboard programs live on):
         GCS heartbeat, firmware-link, input-stream timeouts run on it, so that a lockstep
         simulation running 20x faster than real time does not declare a 1 Hz GCS lost.
In real time both are the same monotonic clock.

Frames: the thesis frame (docs/frames.md: x north, y west, z up, q body -> inertial). Headings
given in MAVLink terms (clockwise from north) are negated on the way in. Modes: one file each in
companion/modes/ (docs/modes.md); every threshold, speed and timeout is a parameter.
"""

from __future__ import annotations

import math

from companion import (armband, contacts, failsafe, fault_detector, flight_state, gcs_allow, health,
                       landing_detector, level_calibration, local_frame, mission_items, target_estimate)
from companion.control.base import Reference, VehicleModel, VehicleState
from companion.health import sensors_ok
from companion.loops import PLANNER_LOOP_PARAM, POSITION_LOOP_PARAM
from companion.mission_items import MissionItem
from companion.mode_manager import ModeManager
from companion.motor_test import MotorTest
from companion.modes import context
from companion.modes.base import ModeCommand
from companion.modes.guided import STREAM as OFFBOARD, Setpoint
from companion.modes.registry import MODES
from companion.params import Param, ParamSet
from companion.reports import ACCEPTED, CommandResult, Event, LandedState, Severity

# MAV_STATE values of HEARTBEAT system_status
MAV_STATE_BOOT, MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL, MAV_STATE_EMERGENCY = 1, 3, 4, 5, 6

_SHARED_PARAMS = (context.PARAMS + health.PARAMS + landing_detector.PARAMS + failsafe.PARAMS + fault_detector.PARAMS
                  + mission_items.PARAMS
                  + local_frame.PARAMS + contacts.PARAMS + target_estimate.PARAMS + level_calibration.PARAMS + armband.ARMBAND_PARAMS
                  + gcs_allow.PARAMS + flight_state.PARAMS
                  + [POSITION_LOOP_PARAM, PLANNER_LOOP_PARAM])


def vehicle_params(modes=MODES) -> list[Param]:
    """The flight logic's parameters: the manager's, then each mode's own (each name once)."""
    specs: dict[str, Param] = {}
    for p in _SHARED_PARAMS + [p for cls in modes for p in cls.PARAMS]:
        if specs.setdefault(p.name, p) is not p:
            raise ValueError(f"parameter {p.name} is declared twice")
    return list(specs.values())


class Vehicle:
    PARAMS = vehicle_params()
    MODE_COMMANDS = frozenset(c for cls in MODES for c in cls.COMMANDS)  # the product's modes answer these

    def __init__(self, model: VehicleModel, params: dict | None = None, modes=MODES):
        self.model = model
        self.params = ParamSet(vehicle_params(modes) if modes is not MODES else self.PARAMS, params)
        self.manager = ModeManager(model, self.params, modes)
        self.ctx = self.manager.ctx
        self.hover_thrust, self.max_thrust = self.ctx.hover_thrust, self.ctx.max_thrust
        self.modes = self.manager.modes
        self.frame = self.ctx.frame
        self.health = self.ctx.health
        self.contacts = self.ctx.contacts
        self.follower, self.yaw = self.ctx.follower, self.ctx.yaw
        self.events = self.ctx.events
        self.motor_test: MotorTest | None = None
        self.calibration: level_calibration.LevelCalibration | None = None
        self._cal_progress = -1

    # ---------------------------------------------------------------- state

    @property
    def mode(self) -> str:
        return self.manager.mode

    @property
    def nav_mode(self) -> str:
        return self.manager.nav_mode

    @property
    def selected(self) -> str:
        return self.manager.selected

    @property
    def armed(self) -> bool:
        return self.manager.armed

    @property
    def in_air(self) -> bool:
        return self.manager.detector.in_air

    @property
    def landed_state(self):
        if self.manager.resume is not None:  # restarted, not yet told by the sensors whether it flies
            return LandedState.UNDEFINED
        return self.manager.detector.landed_state

    @property
    def critical(self) -> bool:
        """MAV_STATE_CRITICAL: a failsafe mode, or a lost GCS or firmware link."""
        fs = self.manager.failsafes
        return self.manager.active.SYSTEM_CRITICAL or fs.gcs_lost or fs.fc_lost

    @property
    def system_status(self) -> int:
        """HEARTBEAT system_status (MAV_STATE): EMERGENCY once declared faulty (latched: the fleet's
        others drop it, (4.35)-(4.37)), CRITICAL, ACTIVE when armed, BOOT without an estimate, STANDBY."""
        if self.ctx.faulty is not None:
            return MAV_STATE_EMERGENCY
        if self.critical:
            return MAV_STATE_CRITICAL
        if self.armed:
            return MAV_STATE_ACTIVE
        return MAV_STATE_BOOT if self.state is None or self.manager.resume is not None else MAV_STATE_STANDBY

    @property
    def t(self) -> float:
        return self.ctx.t

    @property
    def now(self) -> float | None:
        return self.ctx.now

    @now.setter
    def now(self, now: float) -> None:
        self.ctx.now = now

    @property
    def state(self) -> VehicleState | None:
        return self.ctx.state

    @property
    def home(self) -> tuple | None:
        return self.frame.home

    @home.setter
    def home(self, position) -> None:
        self.frame.home = tuple(position)

    @property
    def origin(self) -> tuple[float, float, float]:
        return self.frame.origin

    @property
    def firmware_link_ok(self) -> bool:
        return self.manager.failsafes.firmware_link_ok(self.ctx.now)

    @property
    def sensors_ok(self) -> bool:
        return sensors_ok(self.health, self.params, self.ctx.t)

    @property
    def pose_ok(self) -> bool:
        return self.manager.pose_ok

    def prearm_failures(self) -> list[str]:
        return self.manager.prearm_failures()

    # ---------------------------------------------------------------- parameters

    def set_param(self, name: str, value) -> None:
        self.params.set(name, value)
        if name == "LOOP_POS_HZ":
            self.manager.position_gate.set_rate(self.params[name])
        elif name == "LOOP_PLAN_HZ":
            self.manager.planner_gate.set_rate(self.params[name])
        elif name.startswith("NAV_ORIGIN_"):
            self.frame.param_changed(name)

    def param_change_refused(self, name: str) -> str | None:
        """Why a parameter may not change now (None: it may).  Controller and estimator switch on the ground."""
        if name in ("CTL_TYPE", "EST_TYPE") and self.in_air:
            return f"{name} can only change on the ground"
        return None

    # ---------------------------------------------------------------- inputs

    def observe(self, t: float, accel=None, gyro=None, pose_time: float | None = None, mag=None,
                baro_alt: float | None = None, gps=None, thrust: float | None = None,
                attitude_ok: bool | None = None, battery=None) -> None:
        """Sensor news of this tick (flight clock).  pose_time: when the estimator last corrected
        its position (mocap, or a GPS fix); attitude_ok: its attitude is initialised."""
        h = self.health
        if attitude_ok is not None:
            h.attitude_ok = bool(attitude_ok)
        if battery is not None and battery is not h.battery_report:  # a new BatteryReport of the firmware
            h.battery_report = battery
            h.battery_v, h.battery_pct, h.battery_a = battery.voltage, battery.remaining, battery.current
            h.battery_mah, h.battery_cells = battery.consumed, battery.cells
        self.ctx.t = t
        if accel is not None and gyro is not None:
            h.imu_time, h.accel, h.gyro = t, tuple(accel), tuple(gyro)
        if pose_time is not None:
            h.pose_time = pose_time
        if mag is not None:
            h.mag = tuple(mag)
        if baro_alt is not None:
            h.baro_alt = baro_alt
        if gps is not None:
            h.gps, h.gps_time = gps, t
        if thrust is not None:
            h.thrust = thrust

    def gcs_heartbeat(self, now: float) -> None:
        self.ctx.now = now
        self.manager.failsafes.gcs_heartbeat(now)

    def firmware_alive(self, now: float) -> None:
        self.ctx.now = now
        self.manager.failsafes.firmware_alive(now)

    def check_links(self, now: float) -> None:
        """Link-clock failsafes: GCS heartbeat, firmware link, input streams, arming timeout."""
        self.ctx.now = now
        self.manager.failsafes.check_links(now)

    def hear(self, t: float, report) -> None:
        """Another system's HEARTBEAT or position (firmware_bridge.base.ContactReport)."""
        p = None
        if report.lat is not None and report.lon is not None and report.alt is not None:
            p = self.frame.local_point(report.lat, report.lon, report.alt)
        if p is not None or report.kind is not None:
            self.contacts.heard(t, report.sysid, kind=report.kind, p=p, v=report.v if p is not None else None,
                                status=report.status, follow=report.follow and p is not None)

    def feed(self, stream: str, now: float, sample) -> None:
        """A sample of an input stream (link clock): kept for the modes, and handed to the active
        mode if it reads that stream."""
        self.ctx.now = now
        self.manager.inputs.feed(stream, now, sample)
        active = self.manager.active
        if stream in active.INPUTS:
            active.on_input(stream, now, sample)

    def set_position_target(self, now: float, p=None, v=None, a=None, yaw=None, yaw_rate=None) -> None:
        """Offboard position/velocity/acceleration target (thesis frame); used in GUIDED."""
        self.feed(OFFBOARD, now, Setpoint(p=p, v=v, a=a, yaw=yaw, yaw_rate=yaw_rate))

    def set_attitude_target(self, now: float, q, thrust: float, w=None) -> None:
        """Offboard attitude target: q (thesis), thrust 0..1 of the largest total thrust, body rates."""
        self.feed(OFFBOARD, now, Setpoint(q=tuple(q), w=w, thrust=thrust))

    # ---------------------------------------------------------------- the loops

    def reference(self, t: float, state: VehicleState) -> Reference | None:
        """The reference of this tick for Onboard.step; None = motors off (mode_manager.py)."""
        return self.manager.reference(t, state)

    def attitude_law(self, t: float, state: VehicleState, ref: Reference, dt: float, controller):
        """The active mode's own attitude law for this tick (an AttitudeOverride), or None."""
        active = self.manager.active
        return active.attitude(t, state, ref, dt, controller) if active.OVERRIDES_ATTITUDE else None

    def plan(self, t: float) -> None:
        self.manager.plan(t)

    def mode_telemetry(self) -> dict[str, float]:
        """Every mode's telemetry (companion/modes/base.py): a mode that was never entered has none,
        and one that handed over keeps its last values (THROW's stages)."""
        out: dict[str, float] = {}
        for mode in self.modes.values():
            out.update(mode.telemetry())
        return out

    # ---------------------------------------------------------------- commands

    def arm(self, force: bool = False) -> CommandResult:
        return self.manager.arm(force)

    def disarm(self, force: bool = False) -> CommandResult:
        return self.manager.disarm(force)

    def set_mode(self, name: str) -> CommandResult:
        """Switch to a mode a ground station may select, by name (HOLD, MISSION, TAKEOFF, LAND, RTL, GUIDED)."""
        mode, refused = self._selectable(name)
        return refused or self.manager.set_mode(mode.NAME, preselect=True)

    def _selectable(self, name: str):
        """(the mode a ground station asks for by `name`, None) or (None, why it may not)."""
        mode = self.modes.get(str(name))
        if mode is None:
            return None, self.ctx.deny(f"Mode {name} is not supported")
        if not mode.SELECTABLE:
            return None, self.ctx.deny(f"Mode {mode.NAME} cannot be selected")
        return mode, None

    def command(self, cmd: ModeCommand) -> CommandResult | None:
        """A MAV_CMD that a mode answers (None: no mode answers it)."""
        for mode in self.modes.values():
            if cmd.command in mode.COMMANDS:
                return mode.command(cmd)
        return None

    def mode_command(self, command: int, p: tuple, frame: int, is_int: bool = True) -> ModeCommand:
        """A ModeCommand from a command's raw parameters (p[0] unused, p[1]..p[7]; NaN unset) as it came
        (COMMAND_INT in `frame`, or COMMAND_LONG), p5..p7 read as a local position where they can be."""
        position, error = None, ""
        try:
            position = self.frame.command_position(p[5], p[6], p[7], frame, is_int)
        except ValueError as exc:
            error = str(exc)
        frame = frame if is_int else local_frame.FRAME_GLOBAL  # PX4: COMMAND_LONG positions are AMSL
        return ModeCommand(command, tuple(p), position, frame, error)

    @property
    def mode_commands(self) -> set[int]:
        return {c for mode in self.modes.values() for c in mode.COMMANDS}

    def takeoff(self, altitude: float | None = None) -> CommandResult:
        """Climb to `altitude` m above home (None: MIS_TAKEOFF_ALT), then HOLD."""
        return self.manager.set_mode("TAKEOFF", altitude=altitude)

    def land(self) -> CommandResult:
        return self.manager.set_mode("LAND")

    def rtl(self) -> CommandResult:
        return self.manager.set_mode("RTL")

    def hold(self) -> CommandResult:
        return self.manager.set_mode("HOLD")

    def start_guided(self) -> CommandResult:
        return self.manager.set_mode("GUIDED", preselect=True)

    def goto(self, position, yaw: float | None = None, speed: float | None = None) -> CommandResult:
        """DO_REPOSITION: fly to `position` (local, m) and hold there; yaw: heading psi (rad, thesis)."""
        return self.modes["HOLD"].goto(position, yaw, speed)

    def orbit(self, centre=None, radius: float | None = None, speed: float | None = None,
              yaw_mode: int = 0, total_angle: float = 0.0, clockwise: bool = True) -> CommandResult:
        """DO_ORBIT about `centre` (local, None: here), radius m, tangential speed m/s."""
        return self.manager.set_mode("ORBIT", centre=centre, radius=radius, speed=speed, yaw_mode=yaw_mode,
                                     total_angle=total_angle, clockwise=clockwise)

    def fly_trajectory(self, trajectory) -> CommandResult:
        """Armed at once and flying `trajectory` (TRAJECTORY mode): the in-process runner's scripted flight."""
        return self.manager.start_scripted("TRAJECTORY", trajectory=trajectory)

    def start_in_mode(self, name: str) -> CommandResult:
        """Armed at once (no pre-arm checks), then mode `name` asked for as a ground station's
        DO_SET_MODE asks: the in-process runner's scenario key `mode`."""
        mode, refused = self._selectable(name)
        return refused or self.manager.start_scripted(mode.NAME, preselect=True)

    def change_speed(self, speed: float) -> CommandResult:
        if not math.isfinite(speed) or speed <= 0.0:
            return ACCEPTED  # -1: no change
        if speed > self.params["NAV_SPEED_MAX"]:
            return self.ctx.deny(f"Speed {speed:.1f} m/s above NAV_SPEED_MAX")
        self.ctx.speed_override = speed
        return ACCEPTED

    def set_home(self, position) -> CommandResult:
        """DO_SET_HOME: home at a local point; arming keeps it (PX4's manual home)."""
        if not all(math.isfinite(c) for c in position):
            return self.ctx.deny("Home denied: position is not a number")
        self.frame.home = tuple(position)
        self.frame.home_manual = True
        return ACCEPTED

    def set_origin(self, origin, source: str = "the ground station") -> CommandResult:
        """SET_GPS_GLOBAL_ORIGIN: the local frame's origin at (lat deg, lon deg, alt m AMSL), on the
        ground only (in flight every local target would jump)."""
        if self.armed:
            return self.ctx.deny("Origin not set: armed (set it on the ground)")
        try:
            self.frame.set_origin(origin, source)
        except ValueError as exc:
            return self.ctx.deny(f"Origin not set: {exc}")
        self.ctx.text(Severity.INFO, f"Origin {local_frame.place_text(self.frame.origin)} from {source}")
        return ACCEPTED

    def mission_reference(self):
        """Where mission distances are measured from (local, m): home, or before arming where the
        vehicle is (PX4's MIS_DIST_1WP: from home); None while the origin or the position is unknown."""
        if self.frame.home is not None:
            return self.frame.home
        if self.frame.known and self.health.pose_time is not None and self.ctx.state is not None:
            return tuple(self.ctx.state.p)
        return None

    # ---------------------------------------------------------------- ground maintenance

    def _not_on_the_ground(self, what: str) -> CommandResult | None:
        """The denial of a ground-only job while armed or in the air (None: it may run)."""
        if self.armed or self.in_air:
            return self.ctx.deny(f"{what} denied: " + ("armed" if self.armed else "in the air"))
        return None

    def start_motor_test(self, p) -> CommandResult:
        """DO_MOTOR_TEST (companion/motor_test.py): disarmed, on the ground only."""
        if (denied := self._not_on_the_ground("Motor test")) is not None:
            return denied
        try:
            self.motor_test = MotorTest.from_command(p, len(self.model.rotors), self.t)
        except ValueError as exc:
            return self.ctx.deny(f"Motor test denied: {exc}")
        test = self.motor_test
        self.ctx.text(Severity.INFO, f"Motor test: motor {test.first + 1}"
                      + (f" to {test.first + test.count}" if test.count > 1 else "")
                      + f" at {100 * test.throttle:.0f} % for {test.duration:g} s")
        return ACCEPTED

    def motor_test_commands(self, t: float) -> list[float] | None:
        """Per-rotor commands of a running motor test at flight time t (None: none running)."""
        test = self.motor_test
        if test is None:
            return None
        out = None if self.armed else test.commands(t, len(self.model.rotors))
        if out is None:
            self.motor_test = None
        return out

    @property
    def motors_live(self) -> bool:
        """Armed, or spinning a motor for a motor test: what the bridge's arming flag says."""
        return self.armed or self.motor_test is not None

    def terminate(self) -> CommandResult:
        return self.manager.terminate()

    def start_level_calibration(self) -> CommandResult:
        """PREFLIGHT_CALIBRATION level (companion/level_calibration.py): on the ground, disarmed.
        Progress in QGroundControl's "[cal]" STATUSTEXTs; CAL_LVL_ROLL / CAL_LVL_PITCH when done."""
        if (denied := self._not_on_the_ground("Calibration")) is not None:
            return denied
        self.calibration = level_calibration.LevelCalibration(self.t, self.params["CAL_LVL_TIME"],
                                                              self.params["VEH_ACC_TOL"])
        self._cal_progress = -1
        self.ctx.text(Severity.INFO, "[cal] calibration started: 2 level")
        return ACCEPTED

    def calibration_sample(self, t: float, raw_accel) -> None:
        """The board's own accelerometer sample (before leveling) while a level calibration runs."""
        cal = self.calibration
        if self.armed:
            self.calibration = None
            self.ctx.text(Severity.CRITICAL, "[cal] calibration failed: armed")
            return
        cal.add(t, raw_accel)
        progress = cal.progress(t) // 10 * 10
        if progress != self._cal_progress:
            self._cal_progress = progress
            self.ctx.text(Severity.INFO, f"[cal] progress <{progress}>")
        if not cal.done(t):
            return
        self.calibration = None
        try:
            roll, pitch = cal.result()
        except ValueError as exc:
            self.ctx.text(Severity.CRITICAL, f"[cal] calibration failed: {exc}")
            return
        for name, value in (("CAL_LVL_ROLL", roll), ("CAL_LVL_PITCH", pitch)):
            self.params.set(name, round(value, 3))
            self.ctx.events.append(Event("param", text=name))  # the server saves and announces it
        self.ctx.text(Severity.INFO, f"[cal] level: roll {roll:.2f} deg, pitch {pitch:.2f} deg")
        self.ctx.text(Severity.INFO, "[cal] calibration done: level")

    # ---------------------------------------------------------------- missions

    @property
    def mission(self) -> list[MissionItem]:
        return self.ctx.mission.items

    @property
    def mission_index(self) -> int:
        return self.ctx.mission.index

    @property
    def mission_state(self) -> int:
        return self.ctx.mission.state

    @property
    def mission_current(self) -> int:
        return self.ctx.mission.current

    def set_mission(self, items: list[MissionItem]) -> None:
        """Replace the mission (check_mission first: this trusts its input)."""
        self.ctx.mission.replace(items)
        if self.mode == "MISSION":
            self.manager.force_mode("HOLD")
            self.ctx.text(Severity.WARNING, "Mission changed in flight: holding")
        self.ctx.mission.set_index(0, force=True)

    def clear_mission(self) -> None:
        self.set_mission([])

    def start_mission(self, first: int | None = None) -> CommandResult:
        return self.manager.set_mode("MISSION", preselect=True, first=first)

    def set_mission_current(self, seq: int) -> CommandResult:
        mission = self.ctx.mission
        if not 0 <= seq < max(len(mission), 1) or not len(mission):
            return self.ctx.deny(f"No mission item {seq}")
        mission.set_current(seq)
        return ACCEPTED

    def item_position(self, item: MissionItem):
        return mission_items.item_position(item, self.frame)

    # ---------------------------------------------------------------- the local frame

    def altitude_to_local(self, frame: int, alt: float) -> float:
        return self.frame.altitude_to_local(frame, alt)

    def global_to_local(self, lat: float, lon: float, alt: float, frame: int = local_frame.FRAME_GLOBAL):
        return self.frame.global_to_local(lat, lon, alt, frame)

    def local_point(self, lat: float, lon: float, alt: float):
        return self.frame.local_point(lat, lon, alt)

    def local_to_global(self, p) -> tuple[float, float, float]:
        return self.frame.local_to_global(p)

    # ---------------------------------------------------------------- events

    def drain_events(self) -> list:
        out = list(self.events)
        self.events.clear()
        return out
