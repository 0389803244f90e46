"""The simulator's MAVLink side: the PX4 simulator API (SimulatorMavlink's peer) served over TCP.

Contract (user doc: docs/sitl.md)
---------------------------------
`HilServer(world, base_port=4560, ...)` listens for vehicle i of `world` on TCP `base_port + i`
(`base_port=0`: an ephemeral port per vehicle, see `server.ports`).  A flight stack (PX4, or the
companion's `sitl` bridge) connects as a TCP client and sends a HEARTBEAT; nothing is sent to it
before.  Then, at every sensor tick (`sensor_rate`, default 250 Hz, i.e. every 4 physics steps
of 1 ms) of simulated time t, the server writes to the stack, in one write, HIL_SENSOR last:

    ODOMETRY              when the vehicle has mocap and a mocap sample is due (frame_id
                          MAV_FRAME_LOCAL_NED, child MAV_FRAME_BODY_FRD: velocity and rates in body
                          FRD, rates NaN = not measured; covariances NaN-first = unknown;
                          estimator_type MAV_ESTIMATOR_TYPE_MOCAP)
    HIL_GPS               when the vehicle has GPS and a fix is due
    BATTERY_STATUS        when the vehicle has a battery and a report is due (sitl/battery.py;
                          scenario key `battery.rate`, 10 Hz): id 0, terminal voltage split evenly
                          over the cells, current, mAh and energy consumed, % remaining, the time
                          left at this current; not part of PX4's simulator API (PX4 simulates its
                          battery itself), a stack that does not know it ignores it
    HIL_STATE_QUATERNION  ground truth, after MAV_CMD_SET_MESSAGE_INTERVAL(115, interval_us)
                          (0: every tick, -1: stop) or once after MAV_CMD_REQUEST_MESSAGE(115)
    ground targets        HEARTBEAT (1 Hz), GLOBAL_POSITION_INT and LOCAL_POSITION_NED (10 Hz),
                          each target j from its own system id `target_sysid_base + j`
    HIL_SENSOR            time_usec = round(t * 1e6); body FRD specific force (about -9.81 on z at
                          rest), gyro, mag (gauss); baro (abs_pressure hPa, pressure_alt m,
                          temperature degC) when a baro sample is due; fields_updated = ACCEL | GYRO
                          | MAG, plus BARO on baro samples

HIL_ACTUATOR_CONTROLS from the stack sets the vehicle's motor commands: controls[k] (0..1, PX4
quad-x order) drives rotor `airframe.px4_order()[k]`; `mode` without MAV_MODE_FLAG_SAFETY_ARMED
(128) means motors off, and that flag is the arming state the world is told (SimVehicle.set_armed:
a hand with `after_arming` waits for it).  A message answers the last HIL_SENSOR when its
time_usec is 0 or not older than that HIL_SENSOR's (PX4 stamps it with the lockstep clock, i.e.
echoes it).

Lockstep (default): the world integrates past a sensor tick only when every *locked* stack has
answered it, so a run is deterministic for a seed and as fast as the machine allows (`speed=X`
paces it to X x real time).  Unpaced, a vehicle is integrated to the next tick as soon as its own
stack has answered (the vehicles do not interact: the same physics, bit for bit), while the clock
and the next HIL_SENSORs wait for every answer.  A stack locks with its first lockstep-flagged
(flags bit 0) answer; the very first HIL_SENSOR is waited for up to `first_answer_timeout` s,
after which the stack is served free-running, paced at real time, until it answers (PX4
publishes no actuator outputs before it has booted on our sensor clock, the reason PX4's Gazebo
bridge has the same gate).  A locked stack silent for `answer_timeout` s is dropped back to
free-running, with a warning.  `realtime=True` never waits: the world follows the wall clock
and holds the last commands.  Paced ticks (speed, realtime, free-running stacks) leave within
some tens of µs of their wall-clock time: a Linux timerfd wakes the event loop (asyncio's own
timers are rounded up to whole ms).

Injected faults (sitl/faults.py, `world.faults`): the sensors' faults are applied to what is sampled
here, a cut firmware link gets no messages and its HIL_ACTUATOR_CONTROLS are ignored (the motors hold);
on the targets link the simulator also answers the PARAM protocol for its SIM_* fault parameters as
system 250 (sitl/sim_param_link.py), so a ground station can break things at run time.

Ground targets as MAVLink systems for a ground station (`targets_link`, a pymavlink connection
string, udpin:HOST:PORT or udpout:HOST:PORT): the targets' HEARTBEAT and GLOBAL_POSITION_INT go
there too (udpin: to every address that has sent), and a MANUAL_CONTROL whose `target` is a
target's system id drives it (GroundTarget.drive: full stick = its `joystick_speed`, x north, y
east); a stick not repeated for STICK_HOLD s of wall time is let go.  MANUAL_CONTROL arriving on a
stack's link is obeyed the same way.

The clock starts once every vehicle's stack has sent a HEARTBEAT (`wait_for="all"`), or the
first one (`wait_for="any"`; vehicles without a stack sit with motors off).  On a disconnect the
vehicle's motors stop; in lockstep the clock pauses while no stack is connected.  Commands (COMMAND_LONG / COMMAND_INT) are answered with COMMAND_ACK.
The simulator's own messages come from system 1, component 200 (as PX4's Gazebo bridge does).

Ground truth at every tick (t, p, v, q, w in the thesis frame, the motor commands u_i in
airframe rotor order, `armed`, `in_contact`) is kept per vehicle: `truth_logs()`,
`write_truth_logs(dir)` (one CSV per vehicle, the runner's column names).

Latency (`stats=True`, off by default: two clock reads and an append per tick when on): for every
HIL_SENSOR the wall time (time.perf_counter_ns) from just before its write to the arrival of the
bytes holding the HIL_ACTUATOR_CONTROLS that answers it, i.e. both loopback hops plus the stack's
whole tick.  A HIL_SENSOR still unanswered when the next one is written counts as unanswered.
`stats()` returns steps, ticks, sim s per wall s and per vehicle the latency percentiles (all
answers, and split by whether the answer was armed); `latency_samples(i)` the raw figures.

sitl/ stays independent of companion/: the frame conversions below are this module's own.
"""

from __future__ import annotations

import asyncio
import csv
import logging
import math
import os
import sys
import time
from array import array
from pathlib import Path

import numpy as np

from sitl.quadrotor import physics_step
from sitl.sensors import Barometer, local_to_geodetic
from sitl.sim_param_link import CRC_EXTRA as SIM_PARAM_CRC, SimParamServer
from sitl.targets import TARGET_SYSID, TargetBroadcast
from sitl.world import World
from vocabulary import mavlink_codec as codec
from vocabulary.connections import ConnectionStringError, parse_connection
from vocabulary.mavlink_codec import FrameParser, Packer

log = logging.getLogger("quatstack.sitl")

# HIL_SENSOR fields_updated groups (PX4 SimulatorMavlink SensorSource)
SENSOR_ACCEL = 0b111
SENSOR_GYRO = 0b111000
SENSOR_MAG = 0b111000000
SENSOR_BARO = 0b1101000000000
SENSOR_DIFF_PRESS = 0b10000000000

MAV_MODE_FLAG_SAFETY_ARMED = 128
HIL_FLAG_LOCKSTEP = 1
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED = 0, 2, 3
MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_FRD = 1, 12
MAV_ESTIMATOR_TYPE_MOCAP = 6
MAV_TYPE_GROUND_ROVER, MAV_AUTOPILOT_GENERIC, MAV_STATE_ACTIVE = 10, 0, 4
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_BATTERY_FUNCTION_ALL, MAV_BATTERY_TYPE_LIPO, MAV_BATTERY_CHARGE_STATE_OK = 1, 1, 1
INT16_MAX, UINT16_MAX = 32767, 65535

SIM_SYSID, SIM_COMPID = 1, 200
TARGET_SYSID_BASE = TARGET_SYSID  # ground target j speaks as system 200 + j (sitl/targets.py)
GPS_SATELLITES = 10
STANDARD_GRAVITY = 9.80665  # for mG
MAX_WRITE_BUFFER = 4 << 20  # bytes queued for a stack that does not read before we stop writing
RX_SLICE = 4096  # bytes parsed before the event loop runs again (a stack's tick sends about 100)
DEFAULT_ORIGIN = (49.4179, 2.8261, 40.0)  # sitl/sensors.py's GPS default

TRUTH_COLUMNS = ("t", "p_x", "p_y", "p_z", "v_x", "v_y", "v_z", "q_w", "q_x", "q_y", "q_z",
                 "w_x", "w_y", "w_z")

# Pacing (`speed`, `realtime`, free-running stacks): see HilServer._sleep_until.
PACE_USE_TIMERFD = True  # wake the event loop with a Linux timerfd at the due time (ns resolution)
PACE_SPIN = 0.00005  # s: the wake is set this early and the rest spun (busy-waited), if any is left
PACE_TIMER_SLACK_NS = 1000  # Linux timer slack while pacing (default 50 µs: how late timers may fire)
PACE_LEAD = 0.0015  # without timerfd: s before the due time at which asyncio's sleep hands over to
                    # a blocking time.sleep

STICK_HOLD = 0.5  # s of wall time: a joystick that stops sending lets its target go (GCSs send at 10-50 Hz)
MANUAL_CONTROL = codec.MANUAL_CONTROL

NAN = float("nan")
_ACTUATORS = codec.HIL_ACTUATOR_CONTROLS.record  # decoded by the links' parsers
UNKNOWN_COVARIANCE = (NAN,) + (0.0,) * 20


# --- the boundary: thesis frame (NWU / FLU) -> MAVLink (NED / FRD) -----------------------------
def _frd(v):
    """Inertial NWU -> NED or body FLU -> FRD: a half turn about x."""
    return (v[0], -v[1], -v[2])


def _quat_ned(q):
    """Thesis q (FLU body -> NWU) -> MAVLink q (FRD body -> NED)."""
    return (q[0], q[1], -q[2], -q[3])


def _rotate_inv(q, v):
    """Inertial -> body with q (body -> inertial): q* (x) v (x) q."""
    w, x, y, z = q[0], -q[1], -q[2], -q[3]
    vx, vy, vz = v
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz, vz + w * tz + x * ty - y * tx)


def _clamp_int(x: float, lo: int, hi: int) -> int:
    if x != x:  # NaN
        return 0
    return lo if x <= lo else hi if x >= hi else int(round(x))


def _i16(x):
    return _clamp_int(x, -32768, 32767)


def _u16(x):
    return _clamp_int(x, 0, 65535)


def _i32(x):
    return _clamp_int(x, -2**31, 2**31 - 1)


def _deg_e7(deg: float) -> int:
    return _i32(deg * 1e7)


def _cdeg_heading(north: float, east: float) -> int:
    """Course/heading in centidegrees 0..35999, clockwise from north (NED)."""
    return int(round(math.degrees(math.atan2(east, north)) % 360.0 * 100.0)) % 36000


def _set_timer_slack(ns: int) -> int:
    """Set the calling thread's timer slack (Linux prctl PR_SET_TIMERSLACK): how late the kernel
    may fire its timers, time.sleep's included (50 µs by default).  Returns the previous value to
    restore; 0 where unsupported (then nothing changes)."""
    global _prctl
    if _prctl is None:
        _prctl = False
        if sys.platform.startswith("linux"):
            try:
                import ctypes
                _prctl = ctypes.CDLL(None, use_errno=True).prctl
            except (OSError, AttributeError):
                pass
    if not _prctl:
        return 0
    previous = _prctl(30, 0, 0, 0, 0)  # PR_GET_TIMERSLACK
    if previous <= 0 or _prctl(29, max(1, int(ns)), 0, 0, 0) != 0:  # PR_SET_TIMERSLACK
        return 0
    return previous


_prctl = None  # libc's prctl, False when unavailable; looked up once


class _WallTimer:
    """A Linux timerfd watched by the event loop: `await wait_until(t)` resumes at perf_counter()
    time t (CLOCK_MONOTONIC, ns resolution) while the loop goes on serving the sockets, where
    asyncio's own timers are rounded up to whole milliseconds by epoll.  `make()` returns None
    where timerfd is not available (then the server blocks for the last stretch instead)."""

    TFD_TIMER_ABSTIME = 1
    CLOCK_MONOTONIC = 1  # time.perf_counter's clock on Linux (checked in make)

    def __init__(self, loop, libc, fd: int):
        import ctypes
        self.loop, self.fd = loop, fd
        self._settime = libc.timerfd_settime
        self._spec = (ctypes.c_int64 * 4)()  # struct itimerspec: it_interval, it_value (64-bit time_t)
        self._waiter = None
        loop.add_reader(fd, self._fired)

    @classmethod
    def make(cls, loop):
        if not sys.platform.startswith("linux"):
            return None
        try:
            import ctypes
            if ctypes.sizeof(ctypes.c_long) != 8 or "CLOCK_MONOTONIC" not in time.get_clock_info("perf_counter").implementation:
                return None
            libc = ctypes.CDLL(None, use_errno=True)
            fd = libc.timerfd_create(cls.CLOCK_MONOTONIC, os.O_NONBLOCK | os.O_CLOEXEC)
        except (OSError, AttributeError):
            return None
        return cls(loop, libc, fd) if fd >= 0 else None

    def _fired(self) -> None:
        try:
            os.read(self.fd, 8)
        except BlockingIOError:
            return
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(None)

    async def wait_until(self, t: float) -> None:
        ns = int(t * 1e9)
        spec = self._spec
        spec[2], spec[3] = divmod(ns, 1_000_000_000) if ns > 0 else (0, 1)
        if self._settime(self.fd, self.TFD_TIMER_ABSTIME, spec, None) != 0:
            await asyncio.sleep(max(0.0, t - time.perf_counter()))  # not expected; stay correct
            return
        self._waiter = self.loop.create_future()
        try:
            await self._waiter
        finally:
            self._waiter = None

    def close(self) -> None:
        self.loop.remove_reader(self.fd)
        os.close(self.fd)


class _Link(asyncio.Protocol):
    """One flight stack's TCP connection (vehicle `index`); parsing happens as bytes arrive."""

    NEW, LOCKED, FREE = "new", "locked", "free"  # lockstep phase

    def __init__(self, server: "HilServer", index: int):
        self.server, self.index = server, index
        self.transport = None
        self.parser = FrameParser((codec.HIL_ACTUATOR_CONTROLS,), server._crc_table)
        self.packer = Packer(server.sim_sysid, server.sim_compid)
        self.target_packers = [Packer(server.target_sysid_base + j, MAV_COMP_ID_AUTOPILOT1)
                               for j in range(len(server.world.targets))]
        self.active = False  # a HEARTBEAT was seen
        self.closed = False
        self.phase = self.NEW
        self.pending = False  # an answer to the last HIL_SENSOR is awaited
        self.sent_time_us = -1
        self.last_cmd_time_us = 0
        self.stack_sysid = self.stack_compid = None
        self.state_interval_us = None  # HIL_STATE_QUATERNION interval; None: not asked
        self.next_state_us = 0
        self.state_once = False
        self.write_stalled = False
        self.peer = None
        self.stat_sent_ns = 0  # stats: perf_counter_ns at the write of an unanswered HIL_SENSOR; 0: none
        self.stat_rx_ns = 0  # stats: perf_counter_ns at the arrival of the bytes being parsed
        self.backlog = b""  # bytes received and not parsed yet (a flood; see _drain)
        self.draining = False  # reading paused while the backlog is parsed

    # asyncio.Protocol
    def connection_made(self, transport) -> None:
        self.transport = transport
        self.peer = transport.get_extra_info("peername")
        self.server._on_connect(self)

    def data_received(self, data: bytes) -> None:
        if self.server._stats:
            self.stat_rx_ns = time.perf_counter_ns()
        if self.backlog or len(data) > RX_SLICE:  # a flood: parsed in slices, the loop served between
            self.backlog += data
            if not self.draining:
                self._drain()
            return
        on_frame = self.server._on_frame
        for frame in self.parser.feed(data):
            on_frame(self, frame)

    def _drain(self) -> None:
        """Parse RX_SLICE bytes of the backlog, then let the event loop run (the other vehicles' links,
        the tick's timer) before the next slice; the socket is not read meanwhile, so a stack that
        writes faster than it can be parsed is slowed by TCP's own flow control, not the simulator."""
        if self.closed:
            self.backlog = b""
            return
        chunk, self.backlog = self.backlog[:RX_SLICE], self.backlog[RX_SLICE:]
        on_frame = self.server._on_frame
        for frame in self.parser.feed(chunk):
            on_frame(self, frame)
        if self.backlog:
            if not self.draining:
                self.draining = True
                self.transport.pause_reading()
            asyncio.get_running_loop().call_soon(self._drain)
        elif self.draining:
            self.draining = False
            if not self.closed:
                self.transport.resume_reading()

    def connection_lost(self, exc) -> None:
        self.closed = True
        self.server._on_disconnect(self)

    def send(self, data: bytes) -> None:
        transport = self.transport
        if transport is None or self.closed:
            return
        if transport.get_write_buffer_size() > MAX_WRITE_BUFFER:
            if not self.write_stalled:
                log.warning("vehicle %d: the flight stack is not reading; dropping messages", self.index)
            self.write_stalled = True
            return
        self.write_stalled = False
        transport.write(data)


class _TargetsLink(asyncio.DatagramProtocol):
    """The ground targets' own UDP link to ground stations (HilServer `targets_link`)."""

    def __init__(self, server: "HilServer", remote):
        self.server, self.remote = server, remote  # remote: udpout's address; None: whoever sent
        self.listeners: set = set()
        self.transport = None
        self.packers = [Packer(server.target_sysid_base + j, MAV_COMP_ID_AUTOPILOT1)
                        for j in range(len(server.world.targets))]
        self._crc = {codec.HEARTBEAT.id: codec.HEARTBEAT.crc_extra, MANUAL_CONTROL.id: MANUAL_CONTROL.crc_extra,
                     **SIM_PARAM_CRC}
        self.params = SimParamServer(server.world)  # the SIM_* fault parameters (sitl/sim_param_link.py)

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        if self.remote is None:
            self.listeners.add(addr)
        for frame in FrameParser((), self._crc).feed(data):
            if frame.msgid == MANUAL_CONTROL.id:
                m = MANUAL_CONTROL.decode(frame.payload)
                self.server.manual_control(m.target, m.x, m.y)
            elif frame.msgid in SIM_PARAM_CRC:
                replies = self.params.handle(frame)
                if replies and self.transport is not None and not self.transport.is_closing():
                    self.transport.sendto(b"".join(replies), addr)

    def error_received(self, exc) -> None:  # a ground station went away
        pass

    def send(self, target_parts) -> None:
        addresses = (self.remote,) if self.remote is not None else tuple(self.listeners)
        if not addresses or self.transport is None or self.transport.is_closing():
            return
        data = b"".join(self.packers[j].pack(message, *fields)
                        for j, messages in target_parts for message, fields in messages
                        if message is not codec.LOCAL_POSITION_NED)
        for address in addresses:
            self.transport.sendto(data, address)


class HilServer:
    """Serve `world`'s vehicles to PX4-API flight stacks; see the module docstring."""

    def __init__(self, world: World, base_port: int = 4560, lockstep: bool = True,
                 speed: float | None = None, realtime: bool = False, sensor_rate: float = 250.0,
                 origin=DEFAULT_ORIGIN, host: str = "127.0.0.1", wait_for: str = "all",
                 first_answer_timeout: float = 1.0, answer_timeout: float = 10.0,
                 target_sysid_base: int = TARGET_SYSID_BASE, sim_sysid: int = SIM_SYSID,
                 sim_compid: int = SIM_COMPID, default_baro: bool = True, record_truth: bool = True,
                 stats: bool = False, targets_link: str | None = None):
        if speed is not None and not (speed > 0.0 and math.isfinite(speed)):
            raise ValueError(f"speed must be a positive number, got {speed}")
        if wait_for not in ("all", "any"):
            raise ValueError(f"wait_for must be 'all' or 'any', got {wait_for!r}")
        if not world.vehicles:
            raise ValueError("the world has no vehicles to serve")
        if not 0 <= base_port <= 65535 - len(world.vehicles) + 1 or (0 < base_port < 1024):
            raise ValueError(f"base port {base_port} is not a usable TCP port for {len(world.vehicles)} vehicle(s)")
        if not (0 < target_sysid_base and target_sysid_base + len(world.targets) - 1 <= 255):
            raise ValueError(f"target system ids {target_sysid_base}.. do not fit in 1..255")
        ratio = 1.0 / (sensor_rate * world.dt) if sensor_rate > 0 else 0.0
        if sensor_rate <= 0 or ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(f"sensor rate {sensor_rate:g} Hz is not a whole divisor of the physics rate "
                             f"{1.0 / world.dt:g} Hz")
        for vehicle in world.vehicles:
            vehicle.airframe.px4_order()  # fails early (ConfigError) for a non-quad-x airframe
        self.world = world
        self.base_port, self.host = base_port, host
        self.realtime = realtime
        self.lockstep = lockstep and not realtime
        self.speed = speed if speed is not None else (1.0 if realtime else None)
        self.sensor_every = int(round(ratio))
        self.origin = tuple(origin)
        self.wait_for = wait_for
        self.first_answer_timeout, self.answer_timeout = first_answer_timeout, answer_timeout
        self.target_sysid_base, self.sim_sysid, self.sim_compid = target_sysid_base, sim_sysid, sim_compid
        self.record_truth = record_truth
        if targets_link is not None:
            try:
                self._targets_conn = parse_connection(targets_link, supported=("udpin", "udpout"),
                                                      instead="udpin:HOST:PORT or udpout:HOST:PORT")
            except ConnectionStringError as exc:
                raise ValueError(f"targets link {exc}") from None
        else:
            self._targets_conn = None
        self.targets_link: _TargetsLink | None = None
        self.targets_address: tuple[str, int] | None = None
        self._stick_wall = [None] * len(world.targets)  # time.monotonic() of each target's last stick
        self._crc_table = codec.crc_extra_table()
        self._px4_order = [v.airframe.px4_order() for v in world.vehicles]
        self._links: list[_Link | None] = [None] * len(world.vehicles)
        self._armed = [False] * len(world.vehicles)
        self._servers: list[asyncio.base_events.Server] = []
        self.ports: list[int] = []
        self._baros = [v.baro if v.baro is not None else
                       (Barometer(world.sensor_seed(i, 3), origin_alt=self.origin[2]) if default_baro else None)
                       for i, v in enumerate(world.vehicles)]
        self._last_baro = [None] * len(world.vehicles)
        self._rows: list[list] = [[] for _ in world.vehicles]
        self._target_broadcast = TargetBroadcast()
        self._answered: asyncio.Future | None = None  # the tick being awaited is answered
        self._plan: list | None = None  # the steps to the next tick, while vehicles are integrated ahead
        self._ahead = [False] * len(world.vehicles)  # vehicle i integrated to the next tick already
        self._end_steps: int | None = None  # where run() stops
        self._wait_started = 0.0
        self._answer_time: float | None = None  # perf_counter() at the last awaited answer
        self._n_pending = 0
        self._link_event: asyncio.Event | None = None
        self._pace_origin: tuple[float, float, float | None] | None = None  # (wall, sim, speed)
        self._stop = False
        self._warned_behind = False
        self._timer_slack_saved: int | None = None  # the thread's timer slack before pacing lowered it
        self._wall_timer: _WallTimer | bool | None = None  # pacing's timerfd; False: unavailable
        self.started = False
        # counters for benchmarks and tests
        self.ticks = 0
        self.wall_time = 0.0
        self.wait_time = 0.0
        # sensor-to-actuator latency (stats=True): per vehicle, ns per answered HIL_SENSOR and
        # whether that answer was armed; HIL_SENSORs left unanswered
        self._stats = bool(stats)
        self._latency_ns = [array("q") for _ in world.vehicles]
        self._latency_armed = [bytearray() for _ in world.vehicles]
        self._unanswered = [0] * len(world.vehicles)

    # --- lifecycle -----------------------------------------------------------------------------
    async def start(self) -> list[int]:
        """Bind one TCP server per vehicle; returns the ports."""
        if self._servers:
            return self.ports
        loop = asyncio.get_running_loop()
        self._link_event = asyncio.Event()
        try:
            for i in range(len(self.world.vehicles)):
                port = 0 if self.base_port == 0 else self.base_port + i
                server = await loop.create_server(lambda i=i: _Link(self, i), self.host, port)
                self._servers.append(server)
                self.ports.append(server.sockets[0].getsockname()[1])
        except OSError as exc:
            await self.close()
            raise OSError(f"cannot listen on {self.host}:{port} ({exc.strerror or exc})") from None
        for i, port in enumerate(self.ports):
            log.info("vehicle %d (%s): waiting for a flight stack on tcp:%s:%d",
                     i, self.world.vehicles[i].name, self.host, port)
        conn = self._targets_conn
        if conn is not None:
            try:
                if conn.kind == "udpin":
                    transport, self.targets_link = await loop.create_datagram_endpoint(
                        lambda: _TargetsLink(self, None), local_addr=(conn.host, conn.port))
                else:
                    transport, self.targets_link = await loop.create_datagram_endpoint(
                        lambda: _TargetsLink(self, (conn.host, conn.port)), local_addr=("127.0.0.1", 0))
            except OSError as exc:
                await self.close()
                raise OSError(f"cannot open the targets link {conn.text} ({exc.strerror or exc})") from None
            self.targets_address = transport.get_extra_info("sockname")[:2]
        return self.ports

    def manual_control(self, target_sysid: int, x: float, y: float) -> None:
        """A joystick's MANUAL_CONTROL addressed to `target_sysid`: drive that ground target."""
        j = target_sysid - self.target_sysid_base
        if 0 <= j < len(self.world.targets):
            self.world.targets[j].drive(x, y)
            self._stick_wall[j] = time.monotonic()

    async def close(self, timeout: float = 2.0) -> None:
        """Close every connection (queued bytes are flushed first) and stop listening."""
        for server in self._servers:
            server.close()
        if self.targets_link is not None and self.targets_link.transport is not None:
            self.targets_link.transport.close()
        links = [link for link in self._links if link is not None and link.transport is not None]
        for link in links:
            link.transport.close()
        deadline = time.monotonic() + timeout
        while any(not link.closed for link in links) and time.monotonic() < deadline:
            await asyncio.sleep(0.005)  # connection_lost runs on the loop
        for link in links:
            if not link.closed:
                link.transport.abort()
        for server in self._servers:
            await server.wait_closed()
        self._servers.clear()

    async def wait_for_stacks(self, timeout: float | None = None) -> None:
        """Until every vehicle's stack (wait_for='all') or one (wait_for='any') has sent a HEARTBEAT;
        TimeoutError after `timeout` seconds."""
        await self.start()
        enough = all if self.wait_for == "all" else any
        deadline = None if timeout is None else time.monotonic() + timeout
        while not enough(link is not None and link.active for link in self._links):
            if self._stop:
                return
            self._link_event.clear()
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                missing = [i for i, link in enumerate(self._links) if link is None or not link.active]
                raise TimeoutError(f"no flight stack heartbeat for vehicle(s) {missing} within {timeout:g} s")
            try:
                await asyncio.wait_for(self._link_event.wait(), remaining)
            except asyncio.TimeoutError:
                pass

    def stop(self) -> None:
        """Make `run` return after the current tick (or stop waiting for the stacks)."""
        self._stop = True
        if self._link_event is not None:
            self._link_event.set()

    async def run(self, duration: float | None = None, start_timeout: float | None = None) -> None:
        """Serve until simulated time reaches `duration` (None: until stop() or cancellation)."""
        self._stop = False
        if not self.started:  # a later run() continues the same clock without waiting again
            await self.wait_for_stacks(start_timeout)
            if self._stop:
                return
            self.started = True
            log.info("clock started (%s)", "lockstep" if self.lockstep else f"free-running at {self.speed:g}x")
        world, every = self.world, self.sensor_every
        end_steps = self._end_steps = None if duration is None else int(round(duration / world.dt))
        wall0 = time.perf_counter()
        watchdog = asyncio.ensure_future(self._watchdog())
        try:
            while not self._stop and (end_steps is None or world.steps < end_steps):
                if world.steps % every == 0:
                    if self.lockstep and not any(l is not None and l.active for l in self._links):
                        await self._wait_any_link()
                        continue
                    await self._pace()
                    self._send_tick()
                    if self._n_pending:
                        # Answers come in through the links' data_received; in plain lockstep each
                        # vehicle is integrated as its answer comes and the last answer runs the
                        # next ticks there (_on_all_answered) until one needs this loop again.
                        # Then the tick at world.t now is answered, or (True) already finished
                        # and integrated up to the next tick.
                        self._answered = asyncio.get_running_loop().create_future()
                        try:
                            integrated = await self._answered
                        finally:
                            self._answered = None
                        if integrated:
                            continue
                    self._finish_tick()
                world.step()
        finally:
            watchdog.cancel()
            if self._plan is not None:  # left mid-tick (cancelled): bring every vehicle to the next tick
                self._complete_tick()
            self.wall_time += time.perf_counter() - wall0
            self._end_pacing()

    # --- one sensor tick -----------------------------------------------------------------------
    def _send_tick(self) -> None:
        """Sample every vehicle's sensors at world.t and write each connected stack its messages;
        count the answers lockstep awaits (self._n_pending)."""
        world = self.world
        t = world.t
        t_us = int(round(t * 1e6))
        target_parts = self._target_messages(t)  # (j, [(Message, fields)]) or []
        if target_parts and self.targets_link is not None:
            self.targets_link.send(target_parts)
        self._n_pending = 0
        for i, vehicle in enumerate(world.vehicles):
            body = vehicle.body
            state = body.state
            imu = vehicle.imu.sample(t, state, body.specific_force())
            baro = self._baros[i].maybe_sample(t, state) if self._baros[i] is not None else None
            if baro is not None:
                self._last_baro[i] = baro
            mocap = vehicle.mocap.maybe_sample(t, state) if vehicle.mocap is not None else None
            gps = vehicle.gps.maybe_sample(t, state) if vehicle.gps is not None else None
            faults = world.faults  # injected (sitl/faults.py): the scenario's and the SIM_* parameters'
            imu, mocap, gps = faults.sense(i, t, imu, mocap, gps)
            faults.drain(i, t, vehicle.battery)
            battery = (vehicle.battery.maybe_sample(t, vehicle.airframe.k_torque, body.motor_speeds)
                       if vehicle.battery is not None else None)
            link = self._links[i]
            if link is None or not link.active or link.closed or faults.link_cut(i, t, "firmware"):
                continue
            parts = []
            packer = link.packer
            if mocap is not None:
                parts.append(self._odometry(packer, t_us, mocap))
            if gps is not None:
                parts.append(self._hil_gps(packer, t_us, gps))
            if battery is not None:
                parts.append(self._battery_status(packer, battery))
            if link.state_interval_us is not None or link.state_once:
                if link.state_once or t_us >= link.next_state_us:
                    parts.append(self._hil_state_quaternion(packer, t_us, state, body.specific_force()))
                    if link.state_interval_us is not None:
                        link.next_state_us += link.state_interval_us
                        if link.next_state_us <= t_us:
                            link.next_state_us = t_us + link.state_interval_us
                    link.state_once = False
            for j, messages in target_parts:
                tp = link.target_packers[j]
                for message, fields in messages:
                    parts.append(tp.pack(message, *fields))
            parts.append(self._hil_sensor(packer, t_us, imu, baro, self._last_baro[i]))
            link.sent_time_us = t_us
            if self.lockstep and link.phase != _Link.FREE:
                link.pending = True
                self._n_pending += 1
            if self._stats:
                if link.stat_sent_ns:
                    self._unanswered[i] += 1
                link.stat_sent_ns = time.perf_counter_ns()
            link.send(b"".join(parts) if len(parts) > 1 else parts[0])
        self._wait_started = time.perf_counter()

    def _finish_tick(self) -> None:
        """After the tick's answers: count it and keep the ground truth (with the new commands)."""
        self.ticks += 1
        for i in range(len(self.world.vehicles)):
            self._record_truth(i)

    def _record_truth(self, i: int) -> None:
        """Vehicle i's ground-truth row at world.t, with the commands that answer this tick."""
        if self.record_truth:
            vehicle = self.world.vehicles[i]
            s = vehicle.body.state
            self._rows[i].append((self.world.t, *s.p, *s.v, *s.q, *s.w, *vehicle.commands,
                                  float(self._armed[i]), float(self.world.in_contact(vehicle))))

    def _fast_path_holds(self) -> bool:
        """Plain lockstep at a tick: no stop, no pacing, every connected stack locked or booting,
        and run() would reach the next tick."""
        world, every, end = self.world, self.sensor_every, self._end_steps
        return not (self._stop or self.speed is not None or (end is not None and world.steps + every >= end)
                    or world.steps % every or not self._links_all_locking())

    def _integrate_ahead(self, i: int) -> None:
        """Vehicle i has answered this tick: record its truth and integrate it to the next tick
        now, while the other stacks still compute (World.step_vehicle; the clock moves once all
        are integrated, in _complete_tick)."""
        if self._ahead[i]:
            return
        if self._plan is None:
            if not self._fast_path_holds():
                return
            self._plan = self.world.begin_steps(self.sensor_every)
        self._record_truth(i)
        self.world.step_vehicle(i, self._plan)
        self._ahead[i] = True

    def _complete_tick(self) -> None:
        """Integrate the vehicles not integrated yet (no stack, or no answer) and move the clock."""
        plan, ahead = self._plan, self._ahead
        for i in range(len(ahead)):
            if not ahead[i]:
                self._record_truth(i)
                self.world.step_vehicle(i, plan)
        self.world.end_steps(plan)
        self.ticks += 1
        self._plan = None
        self._ahead = [False] * len(ahead)

    def _answer_awaited(self, count: int = 1) -> None:
        """Awaited answers came (or will not come): when they were the last, the tick is answered."""
        self._n_pending -= count
        if self._n_pending <= 0 and self._answered is not None and not self._answered.done():
            self._on_all_answered()

    def _on_all_answered(self) -> None:
        """The lockstep fast path: in plain lockstep (no pacing, every connected stack locked or
        booting, the run not ending) finish this tick, integrate to the next and send it from here,
        in the socket reader, with no task wake-up per tick; else hand the tick back to run()."""
        answered = self._answered
        self.wait_time += (self._answer_time or time.perf_counter()) - self._wait_started
        self._answer_time = None
        try:
            integrated = self._plan is not None
            if integrated:  # begun as the answers came: finish it whatever happens next
                self._complete_tick()
            if not self._fast_path_holds():
                answered.set_result(integrated)
                return
            if not integrated:
                self._finish_tick()
                step = self.world.step
                for _ in range(self.sensor_every):
                    step()
            self._pace_origin = None  # as _pace() leaves it at an unpaced tick
            self._send_tick()
            if not self._n_pending:  # nothing to await (a stack left): run() finishes the tick
                answered.set_result(False)
        except BaseException as exc:  # noqa: BLE001 - handed to run(), which raises it
            if not answered.done():
                answered.set_exception(exc)

    def _links_all_locking(self) -> bool:
        """Some stack is connected, and none is served free-running (those are paced at real time)."""
        active = False
        for link in self._links:
            if link is not None and link.active:
                if link.phase == _Link.FREE:
                    return False
                active = True
        return active

    async def _watchdog(self) -> None:
        """Time out unanswered HIL_SENSORs (cheaper than a timer per tick)."""
        while True:
            await asyncio.sleep(0.02)
            if self._answered is None or self._answered.done():
                continue
            waited = time.perf_counter() - self._wait_started
            if waited >= self.first_answer_timeout:
                self._on_answer_timeout(_Link.NEW)
            if waited >= self.answer_timeout:
                self._on_answer_timeout(_Link.LOCKED)

    def _on_answer_timeout(self, phase: str) -> None:
        """Stop waiting for the stacks of `phase` that have not answered: serve them free-running."""
        dropped = 0
        for link in self._links:
            if link is not None and link.pending and link.phase == phase:
                link.pending = False
                dropped += 1
                if link.phase == _Link.NEW:
                    log.info("vehicle %d: no HIL_ACTUATOR_CONTROLS yet; free-running at real time until "
                             "the flight stack answers (a booting PX4)", link.index)
                else:
                    log.warning("vehicle %d: no HIL_ACTUATOR_CONTROLS for %.1f s; leaving lockstep for this "
                                "stack until it answers again", link.index, self.answer_timeout)
                link.phase = _Link.FREE
        if dropped:
            self._answer_awaited(dropped)

    async def _pace(self) -> None:
        """Hold simulated time to `speed` x the wall clock when pacing applies."""
        speed = self.speed
        if speed is None and any(l is not None and l.active and l.phase == _Link.FREE for l in self._links):
            speed = 1.0  # a stack we cannot lock to (booting, or not lockstep) runs at real time
        now = time.perf_counter()
        sim = self.world.t
        origin = self._pace_origin
        if speed is None:
            self._pace_origin = None
            return
        if origin is None or origin[2] != speed:
            self._pace_origin = (now, sim, speed)
            return
        wall0, sim0, _ = origin
        target = wall0 + (sim - sim0) / speed
        if target > now:
            await self._sleep_until(target, now)
            return
        if not self._tick_waits():
            await asyncio.sleep(0)  # late, and the tick will not wait: still serve the sockets
        if now - target > 0.25:  # fell behind (slow machine, paused debugger): do not burst
            if not self._warned_behind:
                log.warning("cannot keep up with %gx real time; running as fast as possible", speed)
                self._warned_behind = True
            self._pace_origin = (now, sim, speed)

    async def _sleep_until(self, target: float, now: float) -> None:
        """Wait until time.perf_counter() reaches `target`, to within some tens of µs.

        asyncio.sleep alone is 0-1 ms late: the epoll selector rounds every timeout up to whole
        milliseconds.  On Linux a timerfd in the event loop wakes it PACE_SPIN before the due time
        (ns resolution; the thread's timer slack lowered to PACE_TIMER_SLACK_NS while the server
        runs) and the rest, if the wake-up left any, is spun; the loop serves the sockets all along.
        Elsewhere: asyncio's sleep until PACE_LEAD before the due time, then a blocking time.sleep
        (ns clock), two non-blocking passes of the loop to read what came in, and the spin."""
        if self._timer_slack_saved is None:
            self._timer_slack_saved = _set_timer_slack(PACE_TIMER_SLACK_NS)
        clock = time.perf_counter
        if self._wall_timer is None:
            self._wall_timer = _WallTimer.make(asyncio.get_running_loop()) or False
        if self._wall_timer and PACE_USE_TIMERFD:
            await self._wall_timer.wait_until(target - PACE_SPIN)
        else:
            early = target - now - PACE_LEAD
            if early > 0.0:
                await asyncio.sleep(early)
            rest = target - clock() - PACE_SPIN
            if rest > 0.0:
                time.sleep(rest)
            # Non-blocking passes of the loop: what arrived during the block (a late answer) is
            # read before this tick, as when asyncio's sleep ran to the end.  Two passes: the first
            # resumes this task before the read callbacks its select() queued (ready handles run
            # in order).  The spin absorbs their few µs.
            await asyncio.sleep(0)
            await asyncio.sleep(0)
        while clock() < target:
            pass

    def _end_pacing(self) -> None:
        """Put the thread's timer slack back (0: it was not changed) and close the timerfd."""
        if self._timer_slack_saved:
            _set_timer_slack(self._timer_slack_saved)
        self._timer_slack_saved = None
        if self._wall_timer:
            self._wall_timer.close()
        self._wall_timer = None

    def _tick_waits(self) -> bool:
        """Whether the coming tick awaits a lockstep answer (and so runs the event loop anyway)."""
        return self.lockstep and any(l is not None and l.active and l.phase != _Link.FREE for l in self._links)

    async def _wait_any_link(self) -> None:
        self._pace_origin = None
        while not any(l is not None and l.active for l in self._links) and not self._stop:
            self._link_event.clear()
            try:
                await asyncio.wait_for(self._link_event.wait(), 0.5)
            except asyncio.TimeoutError:
                pass

    # --- messages out ----------------------------------------------------------------------------
    @staticmethod
    def _hil_sensor(packer: Packer, t_us: int, imu, baro, last_baro) -> bytes:
        ax, ay, az = imu.accel
        gx, gy, gz = imu.gyro
        mx, my, mz = imu.mag
        fields = SENSOR_ACCEL | SENSOR_GYRO | SENSOR_MAG
        if baro is not None:
            fields |= SENSOR_BARO
        b = baro or last_baro
        pressure, alt, temp = (b.pressure, b.altitude, b.temperature) if b is not None else (0.0, 0.0, 0.0)
        return packer.pack(codec.HIL_SENSOR, t_us, ax, -ay, -az, gx, -gy, -gz, mx, -my, -mz,
                           pressure, 0.0, alt, temp, fields, 0)

    @staticmethod
    def _hil_gps(packer: Packer, t_us: int, gps) -> bytes:
        vn, ve, vd = _frd(gps.v)
        ground = math.hypot(vn, ve)
        cog = _cdeg_heading(vn, ve) if ground > 0.01 else 65535
        return packer.pack(codec.HIL_GPS, t_us, 3, _deg_e7(gps.lat), _deg_e7(gps.lon), _i32(gps.alt * 1000.0),
                           _u16(gps.eph * 100.0), _u16(gps.epv * 100.0), _u16(ground * 100.0),
                           _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0), cog, GPS_SATELLITES, 0, 0)

    @staticmethod
    def _battery_status(packer: Packer, b) -> bytes:
        cell_mv = _u16(b.voltage * 1000.0 / b.cells)
        cells = [cell_mv if k < b.cells else UINT16_MAX for k in range(10)]
        ext = [cell_mv if 10 + k < b.cells else 0 for k in range(4)]  # 0 here: no such cell
        left = b.remaining * b.capacity * 3.6 / b.current if b.current > 0.0 else 0.0
        return packer.pack(codec.BATTERY_STATUS, 0, MAV_BATTERY_FUNCTION_ALL, MAV_BATTERY_TYPE_LIPO, INT16_MAX, cells,
                           _i16(b.current * 100.0), _i32(b.consumed), _i32(b.energy / 100.0),
                           _clamp_int(b.remaining * 100.0, 0, 100), _i32(left), MAV_BATTERY_CHARGE_STATE_OK,
                           ext, 0, 0)

    def _hil_state_quaternion(self, packer: Packer, t_us: int, state, specific_force) -> bytes:
        lat, lon, alt = local_to_geodetic(state.p, self.origin)
        vn, ve, vd = _frd(state.v)
        wx, wy, wz = _frd(state.w)
        fx, fy, fz = (_i16(c * 1000.0 / STANDARD_GRAVITY) for c in _frd(specific_force))
        speed = _u16(math.sqrt(vn * vn + ve * ve + vd * vd) * 100.0)
        return packer.pack(codec.HIL_STATE_QUATERNION, t_us, _quat_ned(state.q), wx, wy, wz, _deg_e7(lat),
                           _deg_e7(lon), _i32(alt * 1000.0), _i16(vn * 100.0), _i16(ve * 100.0),
                           _i16(vd * 100.0), speed, speed, fx, fy, fz)

    @staticmethod
    def _odometry(packer: Packer, t_us: int, mocap) -> bytes:
        x, y, z = _frd(mocap.p)
        vx, vy, vz = _frd(_rotate_inv(mocap.q, mocap.v))  # child frame BODY_FRD
        return packer.pack(codec.ODOMETRY, int(round(mocap.t * 1e6)), MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_FRD,
                           x, y, z, _quat_ned(mocap.q), vx, vy, vz, NAN, NAN, NAN, UNKNOWN_COVARIANCE,
                           UNKNOWN_COVARIANCE, 0, MAV_ESTIMATOR_TYPE_MOCAP, 100)

    def _target_messages(self, t: float):
        """Per target j, the (Message, fields) due at t; packed per link (own seq per link)."""
        targets = self.world.targets
        if not targets:
            return []
        positions, beat = self._target_broadcast.due(t)
        if not positions:
            return []
        now = None
        for j, since in enumerate(self._stick_wall):  # a joystick fallen silent lets go
            if since is not None:
                now = time.monotonic() if now is None else now
                if now - since > STICK_HOLD:
                    targets[j].release()
                    self._stick_wall[j] = None
        ms = int(round(t * 1000.0)) & 0xFFFFFFFF
        out = []
        for j, target in enumerate(targets):
            messages = []
            if beat:
                messages.append((codec.HEARTBEAT, (MAV_TYPE_GROUND_ROVER, MAV_AUTOPILOT_GENERIC, 0, 0, MAV_STATE_ACTIVE, 3)))
            report = target.report(t)  # noisy, or None in a dropout (sitl/targets.py)
            if report is not None:
                p, v = report
                x, y, z = _frd(p)
                vx, vy, vz = _frd(v)
                lat, lon, alt = local_to_geodetic(p, self.origin)
                hdg = int(round(math.degrees(-target.heading) % 360.0 * 100.0)) % 36000
                messages.append((codec.GLOBAL_POSITION_INT, (ms, _deg_e7(lat), _deg_e7(lon), _i32(alt * 1000.0),
                                                         _i32(p[2] * 1000.0), _i16(vx * 100.0),
                                                         _i16(vy * 100.0), _i16(vz * 100.0), hdg)))
                messages.append((codec.LOCAL_POSITION_NED, (ms, x, y, z, vx, vy, vz)))
            if messages:
                out.append((j, messages))
        return out

    # --- messages in -----------------------------------------------------------------------------
    def _on_connect(self, link: _Link) -> None:
        old = self._links[link.index]
        if old is not None and not old.closed:
            log.warning("vehicle %d: a second flight stack connected from %s; refusing it (one per vehicle)",
                        link.index, link.peer)
            link.closed = True
            link.transport.close()
            return
        self._links[link.index] = link
        log.info("vehicle %d: flight stack connected from %s", link.index, link.peer)

    def _on_disconnect(self, link: _Link) -> None:
        if self._links[link.index] is not link:
            return
        self._links[link.index] = None
        vehicle = self.world.vehicles[link.index]
        vehicle.commands = [0.0] * len(vehicle.commands)  # the stack is gone: motors off
        self._armed[link.index] = False
        vehicle.set_armed(False, self.world.t)
        log.info("vehicle %d: flight stack disconnected; motors off", link.index)
        if link.pending:
            link.pending = False
            self._answer_awaited()
        if self._link_event is not None:
            self._link_event.set()

    def _on_frame(self, link: _Link, frame) -> None:
        if type(frame) is not _ACTUATORS:
            if frame.msgid != codec.HIL_ACTUATOR_CONTROLS.id:
                self._on_other_frame(link, frame)
                return
            frame = codec.HIL_ACTUATOR_CONTROLS.decode(frame.payload)  # a signed one
        self._on_actuators(link, frame.time_usec, frame.controls, frame.mode, frame.flags)

    def _on_other_frame(self, link: _Link, frame) -> None:
        msgid = frame.msgid
        if msgid == codec.HEARTBEAT.id:
            if frame.compid == self.sim_compid and frame.sysid == self.sim_sysid:
                return  # our own echo, should a router loop it back
            if not link.active:
                link.active = True
                link.stack_sysid, link.stack_compid = frame.sysid, frame.compid
                log.info("vehicle %d: heartbeat from system %d component %d", link.index, frame.sysid, frame.compid)
                if self._link_event is not None:
                    self._link_event.set()
        elif msgid == MANUAL_CONTROL.id:
            m = MANUAL_CONTROL.decode(frame.payload)
            self.manual_control(m.target, m.x, m.y)
        elif msgid in (codec.COMMAND_LONG.id, codec.COMMAND_INT.id):
            m = (codec.COMMAND_LONG if msgid == codec.COMMAND_LONG.id else codec.COMMAND_INT).decode(frame.payload)
            self._on_command(link, frame, m.command, m.param1, m.param2)

    def _on_actuators(self, link: _Link, time_usec: int, controls, mode: int, flags: int) -> None:
        if time_usec and time_usec < link.last_cmd_time_us:
            return  # older than what is applied already
        if time_usec:
            link.last_cmd_time_us = time_usec
        i = link.index
        vehicle = self.world.vehicles[i]
        if self.world.faults.link_cut(i, self.world.t, "firmware"):
            return  # the link is cut (an injected fault): the motors hold the last commands
        armed = bool(mode & MAV_MODE_FLAG_SAFETY_ARMED)
        commands = [0.0] * len(vehicle.commands)
        if armed:
            for k, rotor in enumerate(self._px4_order[i]):
                u = controls[k]
                commands[rotor] = 0.0 if not u > 0.0 else (1.0 if u > 1.0 else u)  # NaN -> 0
        vehicle.commands = commands
        self._armed[i] = armed
        vehicle.set_armed(armed, self.world.t)  # a hand may wait for it (sitl/hand.py)
        answers = time_usec == 0 or time_usec >= link.sent_time_us
        if self._stats and answers and link.stat_sent_ns:
            self._latency_ns[i].append(link.stat_rx_ns - link.stat_sent_ns)
            self._latency_armed[i].append(armed)
            link.stat_sent_ns = 0
        if self.lockstep:
            if flags & HIL_FLAG_LOCKSTEP:
                if answers and link.phase != _Link.LOCKED:
                    if link.phase == _Link.FREE:
                        log.info("vehicle %d: flight stack in lockstep", i)
                    link.phase = _Link.LOCKED
            elif link.phase != _Link.FREE:
                log.info("vehicle %d: the flight stack does not run lockstep (flags bit 0 clear); "
                         "serving it at real time", i)
                link.phase = _Link.FREE
        if link.pending and answers:
            link.pending = False
            if self._answered is not None and not self._answered.done():
                if self._n_pending == 1:  # the last awaited answer: the wait ends here, not after its physics
                    self._answer_time = time.perf_counter()
                try:
                    self._integrate_ahead(i)
                except BaseException as exc:  # noqa: BLE001 - handed to run(), which raises it
                    self._answered.set_exception(exc)
                    return
            self._answer_awaited()

    def _on_command(self, link: _Link, frame, command: int, p1: float, p2: float) -> None:
        result = MAV_RESULT_UNSUPPORTED
        if command in (MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE) and not (
                math.isfinite(p1) and (math.isfinite(p2) or command == MAV_CMD_REQUEST_MESSAGE)):
            # NaN / inf where a message id or an interval belongs: refused (int() of it would raise,
            # and asyncio closes a connection whose protocol raised: the stack would lose its vehicle)
            result = MAV_RESULT_DENIED
            log.warning("vehicle %d: command %d with a non-finite message id or interval (%r, %r) denied",
                        link.index, command, p1, p2)
        elif command == MAV_CMD_SET_MESSAGE_INTERVAL:
            if int(p1) == codec.HIL_STATE_QUATERNION.id:
                if p2 < 0:
                    link.state_interval_us = None
                else:
                    link.state_interval_us = int(p2)  # 0: every sensor tick
                    link.next_state_us = 0
                result = MAV_RESULT_ACCEPTED
            else:
                result = MAV_RESULT_DENIED
        elif command == MAV_CMD_REQUEST_MESSAGE:
            if int(p1) == codec.HIL_STATE_QUATERNION.id:
                link.state_once = True
                result = MAV_RESULT_ACCEPTED
            else:
                result = MAV_RESULT_DENIED
        link.send(link.packer.pack(codec.COMMAND_ACK, command, result, 0, 0, frame.sysid, frame.compid))

    # --- ground truth ------------------------------------------------------------------------------
    def _columns(self, i: int) -> list[str]:
        n = len(self.world.vehicles[i].commands)
        return [*TRUTH_COLUMNS, *(f"u_{k}" for k in range(n)), "armed", "in_contact"]

    def truth_logs(self) -> dict[str, dict[str, np.ndarray]]:
        """Per vehicle name: column -> array, one row per sensor tick."""
        out = {}
        for i, vehicle in enumerate(self.world.vehicles):
            columns = self._columns(i)
            rows = self._rows[i]
            data = np.array(rows, dtype=float) if rows else np.zeros((0, len(columns)))
            out[vehicle.name] = {c: data[:, k] for k, c in enumerate(columns)}
        return out

    def write_truth_logs(self, directory) -> list[Path]:
        """One CSV per vehicle, `<directory>/<vehicle name>.csv`, full float precision."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        paths = []
        for i, vehicle in enumerate(self.world.vehicles):
            path = directory / f"{vehicle.name}.csv"
            with path.open("w", newline="") as handle:
                writer = csv.writer(handle)
                writer.writerow(self._columns(i))
                writer.writerows([repr(v) for v in row] for row in self._rows[i])
            paths.append(path)
        return paths

    # --- statistics (stats=True) --------------------------------------------------------------------
    def latency_samples(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle i's sensor-to-actuator latencies (ns, one per answered HIL_SENSOR, in order) and
        whether each answer was armed (bool); empty unless the server was built with stats=True."""
        return (np.frombuffer(self._latency_ns[i], dtype=np.int64).copy() if self._latency_ns[i]
                else np.zeros(0, dtype=np.int64),
                np.frombuffer(bytes(self._latency_armed[i]), dtype=np.uint8).astype(bool))

    @staticmethod
    def latency_summary(ns) -> dict | None:
        """count, mean, min, p50, p90, p99, max in µs of an array of ns; None when empty."""
        ns = np.asarray(ns, dtype=np.int64)
        if ns.size == 0:
            return None
        us = ns * 1e-3
        p50, p90, p99 = np.percentile(us, (50.0, 90.0, 99.0))
        return {"count": int(us.size), "mean": float(us.mean()), "min": float(us.min()), "p50": float(p50),
                "p90": float(p90), "p99": float(p99), "max": float(us.max())}

    def stats(self) -> dict:
        """Steps, sensor ticks, sim and wall time of run(), sim s per wall s, the share of that wall
        time spent waiting for lockstep answers, the built-in body's step (physics_step() of
        sitl/quadrotor.py) and, per vehicle, the latency summaries (µs) of all answers, armed
        answers and disarmed answers (None when there are none), and the count of HIL_SENSORs
        left unanswered.  Latency figures need stats=True."""
        vehicles = []
        for i, vehicle in enumerate(self.world.vehicles):
            ns, armed = self.latency_samples(i)
            vehicles.append({"index": i, "name": vehicle.name, "answered": int(ns.size),
                             "unanswered": self._unanswered[i],
                             "latency_us": self.latency_summary(ns),
                             "armed_latency_us": self.latency_summary(ns[armed]),
                             "disarmed_latency_us": self.latency_summary(ns[~armed])})
        wall = self.wall_time
        return {"mode": "realtime" if self.realtime else "lockstep" if self.lockstep else "free-running",
                "sensor_rate": 1.0 / (self.sensor_every * self.world.dt), "physics_rate": 1.0 / self.world.dt,
                "steps": int(self.world.steps), "ticks": self.ticks, "sim_time": float(self.world.t),
                "wall_time": wall, "sim_per_wall": float(self.world.t) / wall if wall > 0 else None,
                "wait_time": self.wait_time, "latency_recorded": self._stats, "physics_step": physics_step(),
                "vehicles": vehicles}

    def link_info(self) -> list[dict]:
        """Per vehicle: connected, heartbeat seen, lockstep phase, stack system id (for tests and logs)."""
        info = []
        for link in self._links:
            if link is None:
                info.append({"connected": False})
            else:
                info.append({"connected": not link.closed, "active": link.active, "phase": link.phase,
                             "sysid": link.stack_sysid, "compid": link.stack_compid})
        return info
