"""The `local` bridge: the simulated world in the same process, stepped in lockstep, no sockets.

    sim = LocalSim(world, control_rate=250.0)          # a sitl.world.World (duck-typed here)
    bridge = sim.bridge(0)                             # vehicle 0's end
    frame = bridge.sense()                             # SensorFrame of this control tick
    bridge.answer(commands, armed)                     # per-rotor 0..1; the world steps once every
                                                       # vehicle has answered (as `quatstack sitl` does)
    bridge.hold(commands, armed); sim.step()           # or: set them, and step when the caller says
    async with bridge: frame = await bridge.next_frame(); await bridge.send_motors(commands, armed)

It is the in-process twin of the `sitl` bridge and the HIL server, and the one bridge that
drives the simulator's own objects (a sitl.world.World; its targets' schedule and geodesy are
the simulator's, sitl/targets.py and sitl/sensors.py): the same sensors sampled at
the same instants (IMU, magnetometer and ground truth every tick; motion capture, GPS and baro at
their own rates), the ground targets heard as MAVLink systems 200 + j (HEARTBEAT at 1 Hz,
GLOBAL_POSITION_INT at 10 Hz of simulated time, as ContactReports), the battery at its own rate
(`bridge.battery`, as the sitl bridge has it from BATTERY_STATUS), so that `quatstack run`,
the tests and the onboard process fly the same onboard tick (companion/tick.py). Values stay in
double precision (no MAVLink float32 on the way), so an in-process run is exactly reproducible.

Frames: the world and the frames are both in the thesis frame; GPS fixes and target positions
are geodetic about `origin` (lat deg, lon deg, alt m), as on the wire.
`speed` (bridge option): pace the async `next_frame` to that many times real time (None: as
fast as possible, yielding to the event loop once per frame).
"""

from __future__ import annotations

import asyncio
import time

from firmware_bridge.base import BatteryReport, Bridge, BridgeError, ContactReport, GpsFix, Pose, SensorFrame
from sitl.sensors import local_to_geodetic
from sitl.targets import TARGET_SYSID, TargetBroadcast

MAV_TYPE_GROUND_ROVER = 10


class LocalSim:
    def __init__(self, world, control_rate: float, origin=(0.0, 0.0, 0.0)):
        self.world = world
        self.origin = tuple(origin)
        self.substeps = max(1, int(round(1.0 / (control_rate * world.dt))))
        self.bridges = [LocalBridge(self, i) for i in range(len(world.vehicles))]
        self._answered = 0
        self._broadcast = TargetBroadcast()
        self._target_reports: list[ContactReport] = []
        self._reports_t: float | None = None

    def bridge(self, i: int) -> "LocalBridge":
        return self.bridges[i]

    def step(self) -> None:
        """Integrate to the next control tick with the motor commands every vehicle gave."""
        world = self.world
        for _ in range(self.substeps):
            world.step()
        self._answered = 0

    def _answer(self) -> None:
        self._answered += 1
        if self._answered >= len(self.bridges):
            self.step()

    def target_reports(self, t: float) -> list[ContactReport]:
        """The ground targets' reports due at t (the same list for every vehicle of this tick)."""
        if self._reports_t == t:
            return self._target_reports
        self._reports_t, self._target_reports = t, []
        targets = self.world.targets
        if not targets:
            return self._target_reports
        positions, beat = self._broadcast.due(t)
        if not positions:
            return self._target_reports
        for j, target in enumerate(targets):
            if beat:
                self._target_reports.append(ContactReport(TARGET_SYSID + j, kind=MAV_TYPE_GROUND_ROVER))
            report = target.report(t)  # noisy, or None in a dropout (sitl/targets.py)
            if report is not None:
                lat, lon, alt = local_to_geodetic(report[0], self.origin)
                self._target_reports.append(ContactReport(TARGET_SYSID + j, lat=lat, lon=lon, alt=alt, v=tuple(report[1])))
        return self._target_reports


class LocalBridge(Bridge):
    """Vehicle i's end of a LocalSim (the bridge contract of firmware_bridge/base.py)."""

    lockstep = True

    def __init__(self, sim: LocalSim, index: int, speed: float | None = None):
        self.sim, self.index = sim, index
        self.speed = speed
        self.deliver_mocap = True  # False: motion capture cut (samples drawn, not delivered)
        self.armed = False
        self.battery: BatteryReport | None = None
        self._started = False
        self._wall0 = self._sim0 = 0.0

    @property
    def frames_waiting(self) -> int:
        return 0

    def sense(self) -> SensorFrame:
        """The sensors of this control tick (flight clock = the world's)."""
        world = self.sim.world
        t = world.t
        vehicle = world.vehicles[self.index]
        body = vehicle.body
        state = body.state
        imu = vehicle.imu.sample(t, state, body.specific_force())
        sample = vehicle.mocap.maybe_sample(t, state) if vehicle.mocap is not None else None
        fix = vehicle.gps.maybe_sample(t, state) if vehicle.gps is not None else None
        imu, sample, fix = world.faults.sense(self.index, t, imu, sample, fix)  # injected faults (sitl/faults.py)
        frame = SensorFrame(t, imu.accel, imu.gyro, mag=imu.mag,
                            truth=Pose(state.p, state.v, state.q, state.w))
        if sample is not None and self.deliver_mocap:
            frame.mocap = Pose(sample.p, sample.v, sample.q)
        if fix is not None:
            frame.gps = GpsFix(fix.lat, fix.lon, fix.alt, fix.v, fix.eph, fix.epv)
        if vehicle.baro is not None:
            sample = vehicle.baro.maybe_sample(t, state)
            if sample is not None:
                frame.baro_alt, frame.pressure, frame.temperature = sample.altitude, sample.pressure, sample.temperature
        if vehicle.battery is not None:
            world.faults.drain(self.index, t, vehicle.battery)
            b = vehicle.battery.maybe_sample(t, vehicle.airframe.k_torque, body.motor_speeds)
            if b is not None:
                self.battery = BatteryReport(b.voltage, b.remaining * 100.0, b.current, b.consumed, b.cells)
        reports = self.sim.target_reports(t)
        if reports:
            frame.extra["contacts"] = reports
        return frame

    def hold(self, commands, armed: bool) -> None:
        """Set the motor commands (airframe rotor order, 0..1; zeros when disarmed) without
        answering: the caller steps the world itself (LocalSim.step)."""
        self.armed = bool(armed)
        world = self.sim.world
        vehicle = world.vehicles[self.index]
        vehicle.set_armed(self.armed, world.t)  # a hand may wait for it (sitl/hand.py)
        vehicle.commands = list(commands) if armed else [0.0] * len(vehicle.commands)

    def answer(self, commands, armed: bool) -> None:
        """This tick's motor commands; the world steps once every vehicle has answered."""
        self.hold(commands, armed)
        self.sim._answer()

    # -- the async contract (run_onboard)

    async def start(self) -> None:
        self._started = True
        self._wall0, self._sim0 = time.monotonic(), self.sim.world.t

    async def close(self) -> None:
        self._started = False

    def stop(self) -> None:
        """End the link: the next `next_frame` raises BridgeError (an onboard loop then returns)."""
        self._started = False

    async def next_frame(self) -> SensorFrame:
        if not self._started:
            raise BridgeError("local bridge: stopped")
        if self.speed:
            ahead = (self.sim.world.t - self._sim0) / self.speed - (time.monotonic() - self._wall0)
            if ahead > 0.0:
                await asyncio.sleep(ahead)
        await asyncio.sleep(0)  # let the MAVLink server and the other tasks run once per frame
        return self.sense()

    async def send_motors(self, commands, armed: bool) -> None:
        self.answer(commands, armed)
