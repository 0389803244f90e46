"""The `sitl` bridge: the companion speaks to a simulator exactly as PX4 does (PX4 simulator MAVLink API).

    bridge = SitlBridge("tcp:127.0.0.1:4560", px4_order=airframe.px4_order())
    await bridge.start()
    while True:
        frame = await bridge.next_frame()            # one per HIL_SENSOR, in the thesis frame
        await bridge.send_motors(commands, armed)    # answers that frame (lockstep)

Wire protocol (PX4 src/modules/simulation/simulator_mavlink/SimulatorMavlink.cpp; docs/sitl.md):
- The simulator listens (TCP 4560 + i); the bridge connects as a client and retries until it is
  up, for at most `connect_timeout` seconds.  `udpin:`/`udp:` (bind, answer the sender, as PX4's
  `-u` mode) and `udpout:` (send to a simulator listening on UDP) work too.
- The bridge sends HEARTBEAT first (MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, base_mode bit 128 when
  armed), then every `heartbeat_period` s of wall time.  With request_ground_truth it asks for
  HIL_STATE_QUATERNION every 5000 us with MAV_CMD_SET_MESSAGE_INTERVAL (511), as PX4 does.
- In: HIL_SENSOR (id 0 is the lockstep IMU, as in PX4; other ids are ignored), HIL_GPS,
  HIL_STATE_QUATERNION (-> frame.truth), ODOMETRY (-> frame.mocap).  A sensor group of
  HIL_SENSOR is read only when all its `fields_updated` bits are set (PX4's rule); accel and gyro
  keep their last value otherwise, mag and baro are None.
- Out: HIL_ACTUATOR_CONTROLS, time_usec = the answered frame's time_usec, controls[k] =
  commands[px4_order[k]] clipped to 0..1 (all 0 when disarmed), mode = 1 (custom) | 128 when
  armed, flags = 1 (lockstep), exactly as PX4 fills them.
- BATTERY_STATUS of the simulator (id 0; our extension of the API, sitl/hil_server.py) ->
  `bridge.battery` (BatteryReport: the cells' voltages summed, current, mAh consumed, % left).
- Other systems on the link (the simulator's ground targets, sysid 200 + j): their HEARTBEAT and
  GLOBAL_POSITION_INT ride on the next frame as `frame.extra["contacts"]` (ContactReports).
- A frame carries the GPS fix, odometry and ground truth that arrived after the previous
  HIL_SENSOR and before its own: a simulator should send them before the HIL_SENSOR of the same
  step (RotorPy does); sent after it, they ride on the next frame, 1 step late but deterministic.

Frames: everything out of the bridge is in the thesis frame (firmware_bridge/frames.py).  Ground
truth positions are local metres about `origin` (lat deg, lon deg, alt m); when not given, the
first HIL_STATE_QUATERNION sets it, as PX4 sets its ground-truth reference.

Real time: a frame carries `behind`, the HIL_SENSORs that came after it in the same read (a
stack that fell behind a simulator that does not wait); the onboard process answers only the
newest (companion/process.py).  In lockstep one HIL_SENSOR is in flight at a time: behind is 0.

Lockstep: call send_motors at most once per frame; a second answer to the same frame, or an
answer before any frame, is a BridgeError (a stray actuator message would make a lockstep
simulator step twice, or lag one step for ever).
"""

from __future__ import annotations

import asyncio
import math
import os
import socket

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported anywhere: MAVLink 2 on the wire
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from firmware_bridge.base import (  # noqa: E402
    BatteryReport, Bridge, BridgeError, ContactReport, FrameQueue, GpsFix, Pose, SensorFrame)
from firmware_bridge.frames import quat_from_ned, rotate  # noqa: E402
from vocabulary.geodesy import geodetic_to_local  # noqa: E402
from vocabulary.mavlink_codec import FastLink  # noqa: E402

# HIL_SENSOR fields_updated groups (PX4 SensorSource)
ACCEL_BITS = 0b111
GYRO_BITS = 0b111000
MAG_BITS = 0b111000000
BARO_BITS = 0b1101000000000  # abs_pressure, pressure_alt, temperature
N_CONTROLS = 16
MODE_FLAG_CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # 1, always set by PX4
MODE_FLAG_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # 128
FLAG_LOCKSTEP = 1
UINT16_UNKNOWN = 65535
_INERTIAL_FRAMES = (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_FRD)
_BODY_FRAMES = (mavlink.MAV_FRAME_BODY_FRD, mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)
_SUPPORTED_KINDS = ("tcp", "udpin", "udp", "udpout")


def _finite(values) -> bool:
    return all(map(_isfinite, values))


_isfinite = math.isfinite
_CONTROLS_OFF = (0.0,) * N_CONTROLS  # the answer of a disarmed vehicle

class _StreamProtocol(asyncio.Protocol):
    def __init__(self, bridge: SitlBridge):
        self.bridge = bridge

    def data_received(self, data: bytes) -> None:
        self.bridge._on_bytes(data)

    def connection_lost(self, exc) -> None:
        self.bridge._on_lost("the simulator closed the connection" if exc is None else str(exc))


class _DatagramProtocol(asyncio.DatagramProtocol):
    def __init__(self, bridge: SitlBridge):
        self.bridge = bridge

    def datagram_received(self, data: bytes, addr) -> None:
        self.bridge._peer = addr
        self.bridge._on_bytes(data)

    def error_received(self, exc) -> None:
        pass  # ICMP "port unreachable" before the simulator is up: keep sending heartbeats

    def connection_lost(self, exc) -> None:
        self.bridge._on_lost("the UDP socket closed" if exc is None else str(exc))


class SitlBridge(Bridge):
    """The PX4-simulator-API bridge (see the module docstring for the wire contract).

    connection          mavutil string: tcp:HOST:PORT (PX4's default), udpin:/udp:, udpout:
    px4_order           PX4 output k drives airframe rotor px4_order[k] (Airframe.px4_order())
    sysid, compid       our MAVLink identity (PX4: MAV_SYS_ID 1, MAV_COMP_ID 1)
    request_ground_truth  ask for HIL_STATE_QUATERNION (PX4 always does; RotorPy sends it anyway)
    origin              (lat deg, lon deg, alt m) of the local frame of frame.truth.p
    connect_timeout     s to wait for the simulator to accept (tcp) or to speak first (udpin)
    frame_timeout       s to wait for a HIL_SENSOR in next_frame (None: for ever)
    heartbeat_period    s of wall time between heartbeats
    max_queued_frames   a free-running simulator that outpaces us loses its oldest frames
    """

    lockstep = True
    frame_origin_source = "simulator's ground truth"  # what placed frame_origin, for the operator

    @property
    def frame_origin(self):
        """Where frame.truth positions are about (lat deg, lon deg, alt m), when ground truth is asked for
        (and known: given, or taken from the first HIL_STATE_QUATERNION); None otherwise (motion capture
        positions are the room's, about no place the bridge knows)."""
        return self.origin if self.request_ground_truth else None

    def __init__(self, connection: str = "tcp:127.0.0.1:4560", px4_order=(0, 1, 2, 3), sysid: int = 1,
                 compid: int = 1, request_ground_truth: bool = False, origin=None,
                 connect_timeout: float = 10.0, frame_timeout: float | None = 10.0,
                 heartbeat_period: float = 1.0, max_queued_frames: int = 64):
        from firmware_bridge import parse_connection

        self.connection = parse_connection(connection)
        if self.connection.kind not in _SUPPORTED_KINDS:
            raise BridgeError(f"sitl bridge: {connection!r}: connects like PX4 to a simulator, "
                              f"use tcp:HOST:PORT (or udpin:, udpout:)")
        self.px4_order = self._check_order(px4_order)
        try:
            self.sysid, self.compid = int(sysid), int(compid)
        except (TypeError, ValueError):
            raise BridgeError(f"sitl bridge: sysid {sysid!r} / compid {compid!r} are not numbers") from None
        if not (1 <= self.sysid <= 255 and 0 <= self.compid <= 255):
            raise BridgeError(f"sitl bridge: sysid {sysid} / compid {compid} out of range 1..255 / 0..255")
        self.request_ground_truth = bool(request_ground_truth)
        try:
            self.origin = None if origin is None else tuple(float(x) for x in origin)
        except (TypeError, ValueError):
            self.origin = ()
        if self.origin is not None and (len(self.origin) != 3 or not _finite(self.origin)):
            raise BridgeError(f"sitl bridge: origin {origin!r} is not (lat deg, lon deg, alt m)")
        self.connect_timeout = float(connect_timeout)
        self.frame_timeout = frame_timeout
        self.heartbeat_period = float(heartbeat_period)
        self.max_queued_frames = int(max_queued_frames)

        self._mav = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        self._mav.robust_parsing = True  # bad bytes become BAD_DATA, not exceptions
        handlers = {
            mavlink.MAVLink_hil_sensor_message: self._on_hil_sensor,
            mavlink.MAVLink_hil_gps_message: self._on_hil_gps,
            mavlink.MAVLink_hil_state_quaternion_message: self._on_hil_state_quaternion,
            mavlink.MAVLink_odometry_message: self._on_odometry,
            mavlink.MAVLink_heartbeat_message: self._on_heartbeat,
            mavlink.MAVLink_global_position_int_message: self._on_global_position_int,
            mavlink.MAVLink_battery_status_message: self._on_battery_status,
        }
        # the per-step messages take the fast path (records named like pymavlink's objects)
        hot = [mavlink.MAVLink_hil_sensor_message, mavlink.MAVLink_hil_gps_message,
               mavlink.MAVLink_hil_state_quaternion_message, mavlink.MAVLink_odometry_message,
               mavlink.MAVLink_battery_status_message]
        self._fast = FastLink(self._mav, hot + [mavlink.MAVLink_hil_actuator_controls_message],
                              bad_data=self._on_bad_data)
        self._handlers = {**handlers, **{self._fast.messages[cls.id].record: h for cls, h in handlers.items()
                                         if cls in hot}}
        self._transport = None
        self._datagram = False
        self._udp_connected = False  # udpout: the socket is connected to the simulator
        self._peer = None  # udpin: the address the simulator last sent from
        self._heartbeat_task: asyncio.Task | None = None
        self._accel = (0.0, 0.0, 0.0)
        self._gyro = (0.0, 0.0, 0.0)
        self._gps = self._mocap = self._truth = None
        self._contacts: list[ContactReport] = []  # other systems heard since the last frame
        self._frame_time_usec: int | None = None
        self._sensor_types = {mavlink.MAVLink_hil_sensor_message,
                              self._fast.messages[mavlink.MAVLink_hil_sensor_message.id].record}
        self._sensors_ahead = 0  # HIL_SENSORs (IMU 0) of the current read not yet made frames
        self._answered = True
        self.armed = False
        self.simulator_heartbeat = None  # the last HEARTBEAT the simulator sent, if any
        self.battery: BatteryReport | None = None  # the simulator's last BATTERY_STATUS
        self.stats = {"frames": 0, "dropped_frames": 0, "bad_packets": 0, "ignored_odometry": 0}
        self._queue = FrameQueue("sitl bridge", self.max_queued_frames, self.stats)
        self._silence = (f"no HIL_SENSOR from {self.connection.text} for {self.frame_timeout:g} s"
                         if self.frame_timeout is not None else "")

    @staticmethod
    def _check_order(order) -> tuple[int, ...]:
        try:
            order = tuple(int(k) for k in order)
        except (TypeError, ValueError):
            raise BridgeError(f"sitl bridge: px4_order {order!r} is not a sequence of rotor indices") from None
        if not 1 <= len(order) <= N_CONTROLS or sorted(order) != list(range(len(order))):
            raise BridgeError(f"sitl bridge: px4_order {order!r} is not a permutation of 0..n-1 (n <= 16)")
        return order

    # ---- lifecycle -------------------------------------------------------------------------

    async def start(self) -> None:
        """Connect (retrying until the simulator is up), send HEARTBEAT, ask for ground truth."""
        if self._transport is not None:
            raise BridgeError("sitl bridge: already started")
        loop = asyncio.get_running_loop()
        kind, host, port = self.connection.kind, self.connection.host, self.connection.port
        if kind == "tcp":
            await self._connect_tcp(loop, host, port)
        else:
            self._datagram = True
            try:
                if kind == "udpout":
                    self._udp_connected = True
                    self._transport, _ = await loop.create_datagram_endpoint(
                        lambda: _DatagramProtocol(self), remote_addr=(host, port))
                else:
                    self._transport, _ = await loop.create_datagram_endpoint(
                        lambda: _DatagramProtocol(self), local_addr=(host, port))
            except OSError as e:
                raise BridgeError(f"sitl bridge: cannot open {self.connection.text}: {e.strerror or e}") from None
            if kind != "udpout":
                await self._wait_for_peer(loop)
        self._send_heartbeat()
        if self.request_ground_truth:
            self._send(mavlink.MAVLink_command_long_message(
                0, 0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 5000, 0, 0, 0, 0, 0))
        self._heartbeat_task = loop.create_task(self._heartbeat_loop())

    async def _connect_tcp(self, loop, host: str, port: int) -> None:
        deadline = loop.time() + self.connect_timeout
        last_error = "no answer"
        while True:
            remaining = deadline - loop.time()
            try:
                async with asyncio.timeout(max(remaining, 0.05)):
                    self._transport, _ = await loop.create_connection(lambda: _StreamProtocol(self), host, port)
                sock = self._transport.get_extra_info("socket")
                if sock is not None:  # asyncio sets it already; PX4 insists on it, so do we
                    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                return
            except socket.gaierror as e:
                raise BridgeError(f"sitl bridge: cannot resolve host {host!r} of {self.connection.text}: "
                                  f"{e.strerror}") from None
            except (OSError, TimeoutError) as e:
                last_error = getattr(e, "strerror", None) or type(e).__name__
            if loop.time() >= deadline:
                raise BridgeError(f"sitl bridge: no simulator accepted {self.connection.text} within "
                                  f"{self.connect_timeout:g} s ({last_error}); is it running?")
            await asyncio.sleep(min(0.05, max(deadline - loop.time(), 0.0)))

    async def _wait_for_peer(self, loop) -> None:
        deadline = loop.time() + self.connect_timeout
        while self._peer is None:
            if loop.time() >= deadline:
                self._transport.close()
                raise BridgeError(f"sitl bridge: no simulator sent anything to {self.connection.text} "
                                  f"within {self.connect_timeout:g} s")
            await asyncio.sleep(0.01)

    async def close(self) -> None:
        """Stop the heartbeat and close the link; safe to call twice."""
        task, self._heartbeat_task = self._heartbeat_task, None
        if task is not None:
            task.cancel()
            try:
                await task
            except (asyncio.CancelledError, Exception):
                pass
        self._on_lost("the bridge was closed")
        transport, self._transport = self._transport, None
        if transport is not None:
            transport.close()
            await asyncio.sleep(0)  # let connection_lost run

    # ---- the contract ----------------------------------------------------------------------

    async def next_frame(self) -> SensorFrame:
        """The next sensor frame (one per HIL_SENSOR); BridgeError on timeout or a lost link."""
        time_usec, frame = await self._queue.pop(self._transport is not None, self.frame_timeout, self._silence)
        self._frame_time_usec = time_usec
        self._answered = False
        return frame

    async def run_frames(self, on_frame) -> None:
        """Drive `on_frame(frame)` from the socket reader, synchronously, for every frame until it
        returns True; it answers each with answer_motors().  The lockstep fast path of the onboard
        process: no asyncio task wake-up between a HIL_SENSOR and its answer.  Frames already
        queued go first.  BridgeError on a lost link or `frame_timeout` s without a frame; an
        exception of on_frame is raised here."""
        loop = asyncio.get_running_loop()
        done = loop.create_future()
        queue = self._queue

        def deliver(time_usec: int, frame: SensorFrame) -> None:
            if done.done():  # finished within this chunk: leave the rest for next_frame()
                queue.items.append((time_usec, frame))
                return
            self._frame_time_usec, self._answered = time_usec, False
            try:
                if on_frame(frame):
                    done.set_result("stopped")
            except BaseException as e:  # noqa: BLE001 - re-raised in run_frames
                done.set_exception(e)

        def lost() -> None:
            if not done.done():
                done.set_result("lost")

        while queue.items and not done.done():
            deliver(*queue.items.popleft())
        queue.handler, queue.on_lost = deliver, lost
        try:
            while not done.done():
                if queue.lost is not None:
                    raise BridgeError(f"sitl bridge: {queue.lost}")
                seen = self.stats["frames"]
                try:
                    await asyncio.wait_for(asyncio.shield(done), self.frame_timeout)
                except TimeoutError:
                    if self.stats["frames"] == seen:
                        raise BridgeError(f"sitl bridge: {self._silence}") from None
        finally:
            queue.handler = queue.on_lost = None
        if done.result() == "lost":
            raise BridgeError(f"sitl bridge: {queue.lost}")

    async def send_motors(self, commands, armed: bool) -> None:
        """Answer the last frame with HIL_ACTUATOR_CONTROLS; commands 0..1 in airframe rotor order."""
        self.answer_motors(commands, armed)

    def answer_motors(self, commands, armed: bool) -> None:
        """send_motors without the coroutine: for on_frame handlers of run_frames()."""
        if self._frame_time_usec is None:
            raise BridgeError("sitl bridge: send_motors before the first frame (lockstep answers frames)")
        if self._answered:
            raise BridgeError(f"sitl bridge: the frame at t = {self._frame_time_usec * 1e-6:.6f} s "
                              f"was already answered; call send_motors once per frame")
        if self._transport is None:
            raise BridgeError(f"sitl bridge: {self._lost or 'not started'}")
        order = self.px4_order
        if len(commands) < len(order):
            raise BridgeError(f"sitl bridge: {len(commands)} motor commands for {len(order)} rotors")
        if armed:
            controls = [0.0] * N_CONTROLS
            for k, rotor in enumerate(order):
                c = commands[rotor]
                # NaN and negatives -> 0: never spin a motor on a bad number
                controls[k] = 0.0 if not c > 0.0 else (1.0 if c > 1.0 else float(c))
            mode = MODE_FLAG_CUSTOM | MODE_FLAG_ARMED
        else:
            controls, mode = _CONTROLS_OFF, MODE_FLAG_CUSTOM
        self._write(self._fast.pack(mavlink.MAVLink_hil_actuator_controls_message,
                                    self._frame_time_usec, controls, mode, FLAG_LOCKSTEP))
        self._answered = True
        self.armed = bool(armed)

    async def send_attitude(self, q_d, thrust: float, armed: bool) -> None:
        raise BridgeError("sitl bridge: the simulator takes motor commands; use send_motors "
                          "(send_attitude is for the px4 and ardupilot bridges)")

    # ---- wire out --------------------------------------------------------------------------

    def _send(self, msg) -> None:
        self._write(self._fast.pack_message(msg))

    def _write(self, data: bytes) -> None:
        if self._transport is None or self._transport.is_closing():
            raise BridgeError(f"sitl bridge: {self._lost or 'the link is closed'}")
        if self._datagram:
            if self._udp_connected:
                self._transport.sendto(data)
            elif self._peer is not None:
                self._transport.sendto(data, self._peer)
        else:
            self._transport.write(data)

    def _send_heartbeat(self) -> None:
        base_mode = MODE_FLAG_ARMED if self.armed else 0
        self._send(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base_mode, 0,
            mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY, 3))

    async def _heartbeat_loop(self) -> None:
        while True:
            await asyncio.sleep(self.heartbeat_period)
            if self._transport is None or self._transport.is_closing():
                return
            self._send_heartbeat()

    # ---- wire in ---------------------------------------------------------------------------

    @property
    def _lost(self) -> str | None:
        return self._queue.lost

    def _on_lost(self, why: str) -> None:
        self._queue.lose(why)

    def _on_bad_data(self, data: bytes) -> None:
        self.stats["bad_packets"] += 1

    def _on_bytes(self, data: bytes) -> None:
        msgs = self._fast.feed(data)
        if msgs:
            sensors = self._sensor_types
            self._sensors_ahead = sum(1 for msg in msgs if type(msg) in sensors and msg.id == 0)
            handlers = self._handlers
            for msg in msgs:
                handler = handlers.get(type(msg))
                if handler is not None:
                    handler(msg)
                elif type(msg) is mavlink.MAVLink_bad_data:
                    self.stats["bad_packets"] += 1
        self._queue.wake()

    def _on_heartbeat(self, msg) -> None:
        self.simulator_heartbeat = msg
        self._contacts.append(ContactReport(msg.get_srcSystem(), kind=msg.type, status=msg.system_status))

    def _on_global_position_int(self, m) -> None:
        """Another system's position (a ground target, a peer): rides on the next frame."""
        self._contacts.append(ContactReport(m.get_srcSystem(), lat=m.lat * 1e-7, lon=m.lon * 1e-7, alt=m.alt * 1e-3,
                                            v=(m.vx * 0.01, -m.vy * 0.01, -m.vz * 0.01)))

    def _on_battery_status(self, m) -> None:
        if m.id != 0:  # the flight pack; other instances are not ours to watch
            return
        cells = [mv for mv in m.voltages if mv != UINT16_UNKNOWN]
        cells += [mv for mv in (getattr(m, "voltages_ext", None) or ()) if mv not in (0, UINT16_UNKNOWN)]
        self.battery = BatteryReport(
            voltage=sum(cells) * 1e-3 if cells else None,
            remaining=None if m.battery_remaining < 0 else float(m.battery_remaining),
            current=None if m.current_battery < 0 else m.current_battery * 0.01,
            consumed=None if m.current_consumed < 0 else float(m.current_consumed),
            cells=len(cells) or None)

    def _on_hil_sensor(self, m) -> None:
        if m.id != 0:  # the instance field `id` (IMU index); PX4 locksteps on IMU 0 only
            return
        self._sensors_ahead = max(self._sensors_ahead - 1, 0)
        fields = m.fields_updated
        if fields & ACCEL_BITS == ACCEL_BITS:
            self._accel = (m.xacc, -m.yacc, -m.zacc)  # FRD -> FLU specific force
        if fields & GYRO_BITS == GYRO_BITS:
            self._gyro = (m.xgyro, -m.ygyro, -m.zgyro)
        mag = (m.xmag, -m.ymag, -m.zmag) if fields & MAG_BITS == MAG_BITS else None
        if fields & BARO_BITS == BARO_BITS:
            pressure, baro_alt, temperature = m.abs_pressure, m.pressure_alt, m.temperature
        else:
            pressure = baro_alt = temperature = None
        frame = SensorFrame(m.time_usec * 1e-6, self._accel, self._gyro, mag, pressure, baro_alt,
                            temperature, self._gps, self._mocap, self._truth)
        self._gps = self._mocap = self._truth = None
        if self._contacts:
            frame.extra["contacts"], self._contacts = self._contacts, []
        frame.behind = self._sensors_ahead
        self._queue.push(m.time_usec, frame)

    def _on_hil_gps(self, m) -> None:
        self._gps = GpsFix(
            lat=m.lat * 1e-7, lon=m.lon * 1e-7, alt=m.alt * 1e-3,
            v=(m.vn * 0.01, -m.ve * 0.01, -m.vd * 0.01),
            eph=math.inf if m.eph == UINT16_UNKNOWN else m.eph * 0.01,
            epv=math.inf if m.epv == UINT16_UNKNOWN else m.epv * 0.01,
            fix_type=m.fix_type, satellites=0 if m.satellites_visible == 255 else m.satellites_visible)

    def _on_hil_state_quaternion(self, m) -> None:
        lat, lon, alt = m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3
        if self.origin is None:
            self.origin = (lat, lon, alt)
        self._truth = Pose(
            p=geodetic_to_local(lat, lon, alt, self.origin),
            v=(m.vx * 0.01, -m.vy * 0.01, -m.vz * 0.01),
            q=quat_from_ned(tuple(m.attitude_quaternion)),
            w=(m.rollspeed, -m.pitchspeed, -m.yawspeed))

    def _on_odometry(self, m) -> None:
        p_ned, q_ned = (m.x, m.y, m.z), tuple(m.q)
        if m.frame_id not in _INERTIAL_FRAMES or not (_finite(p_ned) and _finite(q_ned)):
            self.stats["ignored_odometry"] += 1
            return
        q = quat_from_ned(q_ned)
        v = (m.vx, -m.vy, -m.vz)  # NED/FRD -> thesis; NaN stays NaN ("unknown")
        if m.child_frame_id in _BODY_FRAMES:
            v = rotate(q, v)  # body FLU -> inertial
        elif m.child_frame_id not in _INERTIAL_FRAMES:
            v = (math.nan, math.nan, math.nan)
        rates = (m.rollspeed, -m.pitchspeed, -m.yawspeed)
        self._mocap = Pose(p=(m.x, -m.y, -m.z), v=v, q=q, w=rates if _finite(rates) else None)
