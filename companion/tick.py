"""The one sensor-to-motors tick of a vehicle, shared by the onboard process, the in-process runner
and the tests: a bridge's SensorFrame in, motor commands (or an attitude target) out.

    tick = OnboardTick(onboard, vehicle, link_clock=loop.time, use_truth=False, bridge=bridge)
    commands = tick.commands(frame)        # sitl / local bridges: per-rotor 0..1
    q_d, thrust = tick.attitude(frame)     # px4 / ardupilot bridges: the attitude the FC flies

Per frame (firmware_bridge/base.py SensorFrame, thesis frame): the vehicle hears the sensors'
health, the firmware link, the battery and the other systems on the link (contacts); until they
are settled, the sensors that arrive decide the position source (companion/position_source.py),
hence the estimator `auto` chooses and where the local frame's origin is (companion/local_frame.py:
the bridge's `frame_origin`, the first good GPS fix, or NAV_ORIGIN_* with motion capture), each
announced in a STATUSTEXT and to `announce(text)`; the GPS fix (3-D only) becomes a local position
about that origin, the baro an altitude above it (neither is fused before the origin is known);
when the origin moves, an estimate fed by GPS (and home) moves with it, so they stay on the spot;
the estimator takes every sample; the mode manager (position loop), the controller or the
mode's own attitude law, and the mixer run at their loop rates (companion/onboard.py).
`use_truth` flies on the frame's ground truth instead of its mocap (controller studies).
`link_clock()` is the clock ground stations live on (the event loop's in a process; the flight
clock in lockstep in-process runs). No I/O here: the caller reads frames and sends commands.
"""

from __future__ import annotations

from companion.level_calibration import level
from companion.local_frame import place_text
from companion.onboard import Onboard
from companion.position_source import GPS, MOCAP, PositionSource, good_fix
from companion.reports import Severity
from companion.vehicle import Vehicle
from vocabulary.geodesy import geodetic_to_local

BRIDGE_NEWS_EVERY = 10  # frames between looks at the bridge's origin (an FC reports it at 1 Hz)
READY_CHECK_EVERY = 25  # frames between looks at the pre-arm checks, for the console's "ready to arm"
SOURCE_WORDS = {MOCAP: "motion capture", GPS: "GPS + IMU, no motion capture"}


class OnboardTick:
    def __init__(self, onboard: Onboard, vehicle: Vehicle, link_clock=None, use_truth: bool = False,
                 bridge=None, announce=None):
        self.onboard, self.vehicle, self.use_truth = onboard, vehicle, use_truth
        self.link_clock = link_clock  # None: the frame's own time
        self.bridge = bridge  # read for its battery report (FC bridges) and frame_origin, if it has them
        self.announce = announce  # callable(text): the operator's console (quatstack companion prints)
        self.source = PositionSource()
        self._settled = False  # position source decided and origin known: nothing left to settle
        self._bridge_origin = None  # the last frame_origin the bridge reported
        self._watch_bridge = hasattr(bridge, "frame_origin")  # it may report where its positions are about
        frame = vehicle.frame
        self._origin_version, self._origin_seen, self._origin_known = frame.version, frame.origin, frame.known
        self._had_origin = frame.known  # an origin was in use: the estimate's positions are about _origin_seen
        model = onboard.model
        self.full_thrust = len(model.rotors) * model.max_rotor_thrust  # N: the 1.0 of a normalised thrust
        self._reference, self._law = vehicle.manager.reference, vehicle.attitude_law  # bound once: per frame
        self.ticks, self.t = 0, 0.0
        self._forwarded = None  # the motor test last handed to a flight controller bridge
        self._ready = False  # the console was told "ready to arm" and nothing failed since

    def commands(self, frame, hold: bool = False) -> list[float]:
        """The motor commands answering `frame`; with `hold` the frame only feeds the estimator, the
        vehicle's monitors and fault detectors, and the last commands come back (Onboard.step)."""
        onboard, vehicle = self.onboard, self.vehicle
        t = self.t = frame.t
        accel, gyro = frame.accel, frame.gyro
        if vehicle.calibration is not None and accel is not None:
            vehicle.calibration_sample(t, accel)  # the board's own reading, before leveling
        values = vehicle.params.values  # the dict itself: read per frame
        roll, pitch = values["CAL_LVL_ROLL"], values["CAL_LVL_PITCH"]
        if (roll or pitch) and accel is not None and gyro is not None:  # the level calibration's board offsets
            accel, gyro = level(accel, roll, pitch), level(gyro, roll, pitch)
        pose = frame.truth if self.use_truth else frame.mocap
        mocap = (pose.p, pose.v, pose.q) if pose is not None else None
        out, est = onboard.last_output, onboard.estimator
        # the estimator's health as of the last frame: its last position correction (mocap or GPS)
        vehicle.observe(t, accel=accel, gyro=gyro, pose_time=est.position_time, mag=frame.mag,
                        gps=frame.gps, thrust=out.thrust if out is not None else None,
                        attitude_ok=est.attitude_ok, battery=getattr(self.bridge, "battery", None))
        vehicle.firmware_alive(t if self.link_clock is None else self.link_clock())
        if frame.extra:
            for report in frame.extra.get("contacts", ()):
                vehicle.hear(t, report)
        if not self._settled:
            self._settle(t, mocap is not None, frame.gps)
        if self._watch_bridge and self.ticks % BRIDGE_NEWS_EVERY == 0:
            self._bridge_news()
        if vehicle.frame.version != self._origin_version:
            self._origin_moved()
        gps = baro = None
        if self._origin_known:
            fix = frame.gps
            if fix is not None and fix.fix_type >= 3:  # a 3-D fix, or nothing to fuse
                p = vehicle.local_point(fix.lat, fix.lon, fix.alt)
                if p is not None:
                    gps = (p, fix.v, fix.eph, fix.epv)
            if frame.baro_alt is not None:
                baro = frame.baro_alt - self._origin_seen[2]
        commands, _, _ = onboard.step(t, self._reference, accel, gyro, mocap, None,
                                      gps=gps, baro=baro, mag=frame.mag, law=self._law, hold=hold)
        out, state = onboard.last_output, onboard.last_state  # the fault detectors (companion/fault_detector.py)
        vehicle.manager.failsafes.check_faults(
            t, accel, gyro, pose.q if pose is not None else None, state.q if state is not None else None,
            out.q_d if out is not None else None, out.thrust / self.full_thrust if out is not None else None,
            state.v[2] if state is not None else None)
        self.ticks += 1
        if self.announce is not None and self.ticks % READY_CHECK_EVERY == 0:
            self._readiness()
        if vehicle.motor_test is not None:  # DO_MOTOR_TEST on the ground (vehicle.motors_live goes with it)
            commands = self._motor_test(t, commands)
        return commands

    def _settle(self, t: float, mocap: bool, fix) -> None:
        """Until the position source and the origin are known: decide them from this frame's sensors."""
        onboard, vehicle = self.onboard, self.vehicle
        local = vehicle.frame
        decided = self.source.observe(t, mocap, fix, onboard.params["EST_AUTO_WAIT"],
                                      vehicle.params["NAV_ORIGIN_EPH"])
        if decided is not None:
            chosen = onboard.choose_estimator(decided)
            if chosen is not None:
                self._tell(f"Estimator auto: {chosen} ({SOURCE_WORDS[decided]})")
        kind = self.source.kind
        # motion capture: the configured origin is the room's, unless the bridge (an FC's EKF, a
        # simulator's truth) tells where its positions are about within EST_AUTO_WAIT
        if not local.known and kind == MOCAP and (
                not self._watch_bridge or t - self.source.decided_t >= onboard.params["EST_AUTO_WAIT"]):
            local.use_configured()
            self._tell(f"Origin {place_text(local.origin)} from NAV_ORIGIN_* (motion capture)")
        elif not local.known and kind == GPS and good_fix(fix, vehicle.params["NAV_ORIGIN_EPH"]):
            local.set_origin((fix.lat, fix.lon, fix.alt), "the first GPS fix")
            self._tell(f"Origin {place_text(local.origin)} from the first GPS fix")
        self._settled = kind is not None and local.known

    def _bridge_news(self) -> None:
        """The origin the flight controller or simulator reports for its positions (an FC's EKF may
        place it late, or move it): in auto mode the local frame takes it."""
        bridge = self.bridge
        origin = bridge.frame_origin
        if origin is None or origin == self._bridge_origin or self.vehicle.frame.fixed:
            return
        self._bridge_origin = origin
        words = f"the {bridge.frame_origin_source}"
        self.vehicle.frame.set_origin(origin, words)
        self._tell(f"Origin {place_text(origin)} from {words}")

    def _origin_moved(self) -> None:
        """The origin in use changed: a GPS-fed estimate and home move by where the last known origin
        now lies (positions fused while it was in use are about it), so they stay on the spot."""
        local = self.vehicle.frame
        known = local.known
        if known:
            new = local.origin
            if self._had_origin and self.source.kind != MOCAP and new != self._origin_seen:
                d = geodetic_to_local(*self._origin_seen, new)
                shift = getattr(self.onboard.estimator, "shift_position", None)
                if shift is not None:
                    shift(d)
                if local.home is not None:
                    local.home = tuple(h + dc for h, dc in zip(local.home, d))
            self._origin_seen, self._had_origin = new, True
        else:
            self._settled = False  # NAV_ORIGIN_SRC set back to auto: decide the origin again
        self._origin_version, self._origin_known = local.version, known

    def _readiness(self) -> None:
        """Tell the console when the pre-arm checks first pass, and again after they failed: the
        operator's cue that `arm` will be taken (a ground station shows it from SYS_STATUS)."""
        manager = self.vehicle.manager
        ready = manager.armed or not manager.prearm_failures()
        if ready and not self._ready and not manager.armed:
            self.announce("ready to arm")
        self._ready = ready

    def _tell(self, text: str) -> None:
        self.vehicle.ctx.text(Severity.INFO, text)
        if self.announce is not None:
            self.announce(text)

    def _motor_test(self, t: float, commands):
        """The motor test's commands; a flight controller bridge is asked to run it itself instead."""
        vehicle, bridge = self.vehicle, self.bridge
        if hasattr(bridge, "motor_test"):
            if self._forwarded is not vehicle.motor_test:
                self._forwarded = vehicle.motor_test
                bridge.motor_test(vehicle.motor_test)
            vehicle.motor_test_commands(t)  # ends it here when its time is over
            return commands
        test_commands = vehicle.motor_test_commands(t)
        return test_commands if test_commands is not None else commands

    def attitude(self, frame):
        """(q_d or None, thrust as a fraction of all rotors at full thrust) for an FC bridge."""
        self.commands(frame)
        out = self.onboard.last_output
        if out is None:
            return None, 0.0
        return out.q_d, out.thrust / self.full_thrust

