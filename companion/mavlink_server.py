"""The MAVLink vehicle a ground station sees: one endpoint per connection string, asyncio + pymavlink.

    server = MavlinkServer(vehicle, ["udpout:127.0.0.1:14550", "udpout:127.0.0.1:14540"],
                           onboard=onboard, sysid=1, state_dir="state/vehicle1")
    await server.start()       # opens the links, restores parameters and mission, starts the tlog
    ...                        # the flight loop calls vehicle.observe / onboard.step(t, vehicle.reference, ...)
    await server.close()

The server presents the Vehicle (companion/vehicle.py) as a PX4 quadrotor (MAV_TYPE_QUADROTOR,
MAV_AUTOPILOT_PX4, PX4's custom-mode encoding: main mode in bits 16-23, sub mode in bits 24-31,
vocabulary/px4_modes.py) so that QGroundControl, MAVProxy and MAVSDK drive it with their PX4 code paths.
It owns no flight logic: commands become Vehicle calls, telemetry is read from the Vehicle (its
last estimate, home, health, mission), and the Vehicle's events become STATUSTEXT,
MISSION_ITEM_REACHED and MISSION_CURRENT.  The mode tables come from the modes' own traits
(`mode_tables`), and so do the commands a mode answers (DO_ORBIT, NAV_TAKEOFF, ...); the
ground-maintenance commands (parameter storage, restart, calibration, motor test, termination) are
companion/maintenance_commands.py's, the vehicle's identity (AUTOPILOT_VERSION ids, uid) is
companion/identity.py's.  A handler that raises is logged, kept in `handler_errors` and told in an
ERROR STATUSTEXT.  Input ignored (bytes that are not MAVLink, bad CRCs, refused values, denied
commands) is counted per reason in `rejections` and summed up in one log line at most every 10 s.  docs/mavlink.md documents the whole interface.

Links (pymavlink's mavutil grammar, vocabulary/connections.py): udpin:HOST:PORT (listen; answers
whoever spoke, port 0 picks a free one: see `addresses`), udpout:HOST:PORT (send to a listening GCS,
as PX4 SITL does to 14550), udpbcast:BROADCAST:PORT (send to a broadcast address, hear whoever
answers; it keeps broadcasting, so every ground station on the network is served), tcpin:HOST:PORT,
tcp:HOST:PORT, and serial DEVICE[:BAUD] (needs pyserial; baud 115200 by default).  A malformed
string is a LinkError with a one-line message, raised by the constructor before anything is opened.

Frames: the Vehicle is in the thesis frame; everything on the wire is NED/FRD, converted here with
firmware_bridge.frames.  Clocks: telemetry, link timeouts and mission-transfer retries run on the
event loop's monotonic clock (the link clock); time_boot_ms is the flight clock (vehicle.t).

Signing (companion/signing.py): every link packs with the shared signing state and each peer's
parser checks what it reads; a refused frame is counted and told in a rate-limited STATUSTEXT.
GCS_ALLOW1..4 (companion/gcs_allow.py) guard the commanding messages.

State directory: params.json (non-default parameters), mission.json (the stored mission),
signing.json (signing timestamps; signing.key after a SETUP_SIGNING without --key) and one
.tlog per run (8-byte big-endian UNIX microseconds, then the raw packet; every packet received and
every packet sent, readable by pymavlink's mavlogdump.py).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import os
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion import gcs_allow, identity, maintenance_commands  # noqa: E402
from companion.battery_telemetry import battery_status  # noqa: E402
from companion.failsafe import battery_level  # noqa: E402
from companion.param_store import (  # noqa: E402
    MAV_PARAM_TYPE_INT32, ParamStore, ParamTable, atomic_write_json, owner_only, private_dir)
from companion.params import ParamError  # noqa: E402
from companion.local_frame import FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_LOCAL_NED, GLOBAL_FRAMES  # noqa: E402
from companion.mission_items import (  # noqa: E402
    MISSION_ACCEPTED, MISSION_DENIED, MISSION_ERROR, MISSION_INVALID_SEQUENCE, MISSION_NO_SPACE,
    MISSION_OPERATION_CANCELLED, MISSION_UNSUPPORTED, MissionError, MissionItem, check_item, check_mission,
    item_from_float)
from companion.rejections import Rejections, frame_reason  # noqa: E402
from companion.reports import (  # noqa: E402
    RESULT_ACCEPTED, RESULT_DENIED, RESULT_FAILED, RESULT_UNSUPPORTED, CommandResult, Severity)
from companion.quat import euler_zyx, heading  # noqa: E402
from companion.signing import LinkSigning  # noqa: E402
from companion.vehicle import Vehicle  # noqa: E402
from vocabulary import mavlink_extra, px4_modes  # noqa: E402
from firmware_bridge.base import ContactReport  # noqa: E402
from firmware_bridge.frames import quat_from_ned, quat_to_ned, vec_from_ned, vec_to_ned  # noqa: E402
from vocabulary.connections import Connection, ConnectionStringError  # noqa: E402
from vocabulary.connections import parse_connection as _parse_connection  # noqa: E402

log = logging.getLogger("quatstack.mavlink")

ARM_FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2: force
FOLLOW_POS, FOLLOW_VEL = 1, 2  # FOLLOW_TARGET.est_capabilities bits: position, velocity valid


def mode_tables(vehicle: Vehicle) -> tuple[dict, dict]:
    """From the vehicle's modes' traits: name -> (PX4 main, sub) shown in HEARTBEAT.custom_mode, and
    (main, sub) a ground station may ask for -> mode name (companion/modes/base.py)."""
    shown = {name: mode.PX4 for name, mode in vehicle.modes.items()}
    selects = {}
    for name, mode in vehicle.modes.items():
        if mode.SELECTABLE:
            for pair in (mode.PX4, *mode.PX4_ALSO):
                selects[pair] = name
    return shown, selects


CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)

# Streams every link starts with (message id -> Hz); SET_MESSAGE_INTERVAL changes them per link.
M = mavlink
DEFAULT_STREAMS = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 10.0,  # the modes' telemetry (NAMED_VALUE_INT too): _mode_values
}
INT32_MAX = 2**31 - 1
UINT16_MAX = 65535
TICK = 0.02  # s, the server's housekeeping period (telemetry scheduling, timeouts)
REPEAT_WINDOW = 3.0  # s: a command repeated (confirmation > 0) this soon is a retransmission


class LinkError(ValueError):
    """A connection string could not be understood or opened; the message is one line."""


def parse_connection(text: str) -> Connection:
    """A mavutil connection string (vocabulary/connections.py) -> Connection; LinkError with a one-line
    reason otherwise.  Every kind opens here: udp:/udpin: answer whoever spoke, udpbcast: sends to the
    broadcast address and hears whoever answers, serial needs pyserial."""
    try:
        return _parse_connection(text)
    except ConnectionStringError as exc:
        raise LinkError(str(exc)) from None


# ---------------------------------------------------------------- tlog


class Tlog:
    """MAVProxy/QGC telemetry log: each packet preceded by its UNIX time in microseconds (>Q)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        private_dir(self.path.parent)
        self._f = open(self.path, "ab", opener=owner_only)  # 0600, as every file of the state directory

    def write(self, packet: bytes) -> None:
        if self._f is not None:
            self._f.write(struct.pack(">Q", int(time.time() * 1e6)) + packet)

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def new_tlog_path(state_dir: Path, sysid: int) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = state_dir / f"{stamp}-sys{sysid}.tlog"
    n = 1
    while path.exists():
        path = state_dir / f"{stamp}-sys{sysid}-{n}.tlog"
        n += 1
    return path


# ---------------------------------------------------------------- links


_SENDING_UDP = ("udpout", "udpbcast")


class _Peer:
    """One remote end of a link (a UDP address, a TCP connection): its own parser."""

    def __init__(self, key, server: "MavlinkServer"):
        self.key = key
        self.parser = server.signing.parser(server.sysid, server.compid)  # checks signatures with a key
        self.last_heard = 0.0
        self.writer = None  # TCP


class Link:
    """An open endpoint; `send` packs with the link's own sequence numbers."""

    def __init__(self, server: "MavlinkServer", spec: Connection, index: int):
        self.server, self.spec, self.index = server, spec, index
        self.mav = mavlink.MAVLink(None, srcSystem=server.sysid, srcComponent=server.compid)
        server.signing.attach_sender(self.mav, index)  # signed with the key, when one is set
        self.peers: dict = {}
        self.intervals = {mid: 1.0 / hz for mid, hz in DEFAULT_STREAMS.items()}
        self.next_due: dict[int, float] = {}
        self.address: tuple | None = None
        self._transport = None
        self._tasks: list[asyncio.Task] = []

    # -- opening and closing

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        spec = self.spec
        try:
            if spec.kind == "udpin":
                self._transport, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), local_addr=(spec.host, spec.port))
            elif spec.kind == "udpout":
                self._transport, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), remote_addr=(spec.host, spec.port))
            elif spec.kind == "udpbcast":  # not connected, so replies come from whoever answers
                self._transport, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), local_addr=("0.0.0.0", 0), allow_broadcast=True)
            elif spec.kind == "tcpin":
                self._transport = await asyncio.start_server(self._tcp_client, spec.host, spec.port)
            elif spec.kind == "tcp":
                self._tasks.append(asyncio.create_task(self._tcp_connect_loop()))
            else:
                self._open_serial()
        except OSError as exc:  # port in use, unknown host, no such device
            raise LinkError(f"{spec.text!r}: cannot open ({exc.strerror or exc})") from None
        if spec.kind in _SENDING_UDP:  # one peer: the address we send to
            key = (spec.host, spec.port)
            self.peers[key] = _Peer(key, self.server)
        if spec.kind in ("udpin", *_SENDING_UDP):
            self.address = self._transport.get_extra_info("sockname")[:2]
        elif spec.kind == "tcpin":
            self.address = self._transport.sockets[0].getsockname()[:2]

    def _open_serial(self) -> None:
        try:
            import serial  # noqa: F401
        except ImportError:
            raise LinkError(f"{self.spec.text!r}: serial links need the pyserial package") from None
        from pymavlink import mavutil
        conn = mavutil.mavlink_connection(self.spec.device, baud=self.spec.baud)
        key = self.spec.device
        peer = _Peer(key, self.server)
        peer.writer = conn
        self.peers[key] = peer
        self._serial = conn

        def readable():
            try:
                data = conn.port.read(4096)
            except OSError:
                return
            if data:
                self.received(data, key)

        asyncio.get_running_loop().add_reader(conn.port.fileno(), readable)

    async def close(self) -> None:
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            try:
                await task
            except (asyncio.CancelledError, Exception):
                pass
        for peer in self.peers.values():
            if peer.writer is not None and hasattr(peer.writer, "close"):
                try:
                    peer.writer.close()
                except Exception:
                    pass
        if self._transport is not None:
            self._transport.close()
            if self.spec.kind == "tcpin":
                try:
                    await asyncio.wait_for(self._transport.wait_closed(), 1.0)
                except (asyncio.TimeoutError, Exception):
                    pass
        if self.spec.kind == "serial" and getattr(self, "_serial", None) is not None:
            try:
                asyncio.get_running_loop().remove_reader(self._serial.port.fileno())
            except Exception:
                pass

    async def _tcp_client(self, reader, writer) -> None:
        key = writer.get_extra_info("peername")
        peer = _Peer(key, self.server)
        peer.writer = writer
        self.peers[key] = peer
        try:
            while True:
                data = await reader.read(4096)
                if not data:
                    break
                self.received(data, key)
        except (ConnectionError, asyncio.CancelledError):
            pass
        finally:
            self.peers.pop(key, None)
            writer.close()

    async def _tcp_connect_loop(self) -> None:
        spec = self.spec
        while True:
            try:
                reader, writer = await asyncio.open_connection(spec.host, spec.port)
            except OSError:
                await asyncio.sleep(1.0)
                continue
            await self._tcp_client(reader, writer)
            await asyncio.sleep(1.0)

    # -- traffic

    def received(self, data: bytes, key) -> None:
        peer = self.peers.get(key)
        now = self.server.now()
        if peer is None or now - peer.last_heard >= 10.0:  # someone new (or back): greet at once
            if peer is None:
                peer = self.peers[key] = _Peer(key, self.server)
            self.next_due.clear()
        peer.last_heard = now
        try:
            msgs = peer.parser.parse_buffer(data) or []
        except mavlink.MAVError as exc:
            self.server.rejections.count(frame_reason(str(exc)))
            peer.parser = _Peer(key, self.server).parser
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                if msg.reason == "Invalid signature":
                    self.server.signing_refused(peer, msg)
                self.server.rejections.count(frame_reason(msg.reason))
                continue
            self.server.handle(self, peer, msg)

    def live_peers(self):
        if self.spec.kind == "udpin":  # only those heard in the last 10 s
            now = self.server.now()
            return [p for p in self.peers.values() if now - p.last_heard < 10.0]
        return list(self.peers.values())

    def pack(self, msg, first_bytes: bytes | None = None) -> bytes:
        """The next frame of this link; `first_bytes`: the payload's first 4 bytes as given (a
        byte-wise INT32 parameter whose bit pattern a Python float cannot carry), packed before the
        CRC and the signature are made."""
        if first_bytes is not None:  # pymavlink's own packing, given the payload with those bytes
            pack_payload = msg._pack
            msg._pack = lambda mav, crc_extra, payload, **kw: pack_payload(mav, crc_extra,
                                                                           first_bytes + payload[4:], **kw)
            try:
                buf = msg.pack(self.mav)
            finally:
                del msg._pack  # the class's again
        else:
            buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def write(self, buf: bytes, peer: _Peer | None = None) -> bool:
        """Send to one peer, or to every live peer; False when nobody could be reached."""
        peers = [peer] if peer is not None else self.live_peers()
        sent = False
        for p in peers:
            try:
                if self.spec.kind in ("udpin", "udpbcast"):
                    self._transport.sendto(buf, p.key)
                elif self.spec.kind == "udpout":
                    self._transport.sendto(buf)
                elif self.spec.kind == "serial":
                    p.writer.write(buf)
                else:
                    p.writer.write(buf)
                sent = True
            except (OSError, AttributeError, RuntimeError):
                pass
        return sent


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: Link):
        self.link = link

    def datagram_received(self, data, addr):
        key = addr[:2] if self.link.spec.kind == "udpin" else (self.link.spec.host, self.link.spec.port)
        self.link.received(data, key)

    def error_received(self, exc):
        pass  # ICMP port unreachable while no ground station listens: normal


# ---------------------------------------------------------------- mission transfer


@dataclass
class _Upload:
    link: Link
    peer: _Peer
    target: tuple  # (sysid, compid) of the sender
    count: int
    mission_type: int
    items: list = field(default_factory=list)
    tries: int = 0
    deadline: float = 0.0
    legacy: bool = False  # the client answers MISSION_REQUEST with MISSION_ITEM


@dataclass(frozen=True, slots=True)
class ManualControl:
    """A MANUAL_CONTROL sample as MAVLink defines its axes, scaled from +-1000 to +-1: x forward
    (pitch stick), y right (roll), z thrust (0..1 for a throttle stick), r clockwise yaw; buttons
    a bit field. A mode that reads it (INPUTS "manual_control") maps the axes to the thesis frame."""
    x: float
    y: float
    z: float
    r: float
    buttons: int = 0


@dataclass
class _Cmd:
    """COMMAND_LONG / COMMAND_INT with params p[1..7] (p[5], p[6] degrees or local metres, NaN unset)."""
    command: int
    p: list
    frame: int  # COMMAND_INT's; COMMAND_LONG positions are global (AMSL)
    is_int: bool
    confirmation: int = 0
    source: tuple = (0, 0)  # (sysid, compid) of the sender: the COMMAND_ACK's target


# ---------------------------------------------------------------- the server


class MavlinkServer:
    def __init__(self, vehicle: Vehicle, links: list[str], onboard=None, sysid: int = 1, compid: int = 1,
                 state_dir: str | Path | None = None, tlog: bool = True, signing: LinkSigning | None = None):
        if not 1 <= sysid <= 255:
            raise LinkError(f"system id {sysid} is not in 1..255")
        self.specs = [parse_connection(s) for s in links]  # fail before opening anything
        self.vehicle, self.onboard = vehicle, onboard
        self.sysid, self.compid = sysid, compid
        vehicle.ctx.sysid = sysid  # the flight logic's own id (a fleet's planner tells itself from its peers)
        self.state_dir = Path(state_dir) if state_dir is not None else None
        # MAVLink 2 signing of every link (companion/signing.py); without a key, off until a SETUP_SIGNING
        self.signing = signing if signing is not None else LinkSigning.from_state_dir(None, None, self.state_dir)
        sources = []
        if onboard is not None:
            sources.append((onboard.params, onboard.set_param))
        sources.append((vehicle.params, vehicle.set_param))
        store = ParamStore(self.state_dir / "params.json") if self.state_dir is not None else None
        self.params = ParamTable(sources, store)
        self._shown_modes, self._selectable_modes = mode_tables(vehicle)
        self._mode_commands = vehicle.mode_commands
        self.links: list[Link] = []
        self.tlog: Tlog | None = None
        self._want_tlog = tlog
        self._task: asyncio.Task | None = None
        self._param_tasks: dict[tuple, asyncio.Task] = {}  # (link, peer key) -> its PARAM_REQUEST_LIST answer
        self._upload: _Upload | None = None
        self._last_shown = None
        self._frame_shown = None  # (origin version, home) last announced
        self._last_command = None  # (key, MAV_RESULT, link time) of the last command done
        self._statustext_id = 0
        self._last_flush = 0.0
        self._warned: dict[str, float] = {}
        self.boot_wall = time.time()
        self.warnings: list[str] = []
        self.received_count = 0
        self.rejections = Rejections()  # input ignored, by reason (companion/rejections.py): logged every 10 s
        # every exception a handler or the tick raised, as "WHAT: ExcType: text" (tests fail on any)
        self.handler_errors: list[str] = []
        self._uid, self._uid2 = identity.vehicle_uid(sysid)
        self.on_reboot = None  # set by the onboard process: restart it (PREFLIGHT_REBOOT_SHUTDOWN)

    # -- life cycle

    def now(self) -> float:
        return asyncio.get_running_loop().time()

    @property
    def addresses(self) -> list[tuple | None]:
        """Local (host, port) of each link (udpin/udpout/udpbcast/tcpin), in the order given."""
        return [link.address for link in self.links]

    @property
    def tlog_path(self) -> Path | None:
        return self.tlog.path if self.tlog is not None else None

    async def start(self) -> None:
        self.warnings += self.params.restore()
        self._restore_mission()
        if self.state_dir is not None and self._want_tlog:
            self.tlog = Tlog(new_tlog_path(self.state_dir, self.sysid))
        try:
            for i, spec in enumerate(self.specs):
                link = Link(self, spec, i)
                await link.open()
                self.links.append(link)
        except LinkError:
            await self.close()
            raise
        for w in self.warnings:
            log.warning(w)
        self.vehicle.check_links(self.now())
        self._task = asyncio.create_task(self._run())

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except (asyncio.CancelledError, Exception):
                pass
            self._task = None
        for task in list(self._param_tasks.values()):
            task.cancel()
        for link in self.links:
            await link.close()
        self.links = []
        if self.signing.enabled:
            self.signing.save()
        if self.tlog is not None:
            self.tlog.close()

    async def __aenter__(self):
        await self.start()
        return self

    async def __aexit__(self, *exc):
        await self.close()

    # -- periodic work

    async def _run(self) -> None:
        while True:
            try:
                self._tick()
            except Exception as exc:  # never let telemetry kill the vehicle
                self._handler_failed("tick", exc)
            await asyncio.sleep(TICK)

    def _tick(self) -> None:
        now = self.now()
        vehicle = self.vehicle
        vehicle.check_links(now)
        if self.signing.enabled:
            self.signing.refresh()
        self._send_events()
        self._send_frame_news()
        self._check_upload(now)
        news = self._news(vehicle)
        for link in self.links:
            for mid in news:
                link.next_due[mid] = now
            for mid, interval in link.intervals.items():
                if interval is None:
                    continue
                due = link.next_due.get(mid, now)
                if now >= due:
                    msg = self.build(mid)
                    for one in (msg if isinstance(msg, list) else () if msg is None else (msg,)):
                        self.send(one, link)
                    # keep the rate when a tick comes late; resynchronise when far behind
                    link.next_due[mid] = due + interval if now - due < interval else now + interval
        ignored = self.rejections.news(now)
        if ignored is not None:
            log.warning("%s", ignored)
        if self.tlog is not None and now - self._last_flush > 1.0:
            self.tlog.flush()
            self._last_flush = now

    def _news(self, vehicle) -> list[int]:
        """The messages told at once, whatever their stream rate, because what they show changed:
        arming, mode and landed state (HEARTBEAT, EXTENDED_SYS_STATE); the mission paused, resumed or
        finished (MISSION_CURRENT); a new battery level, LOW, CRITICAL... (BATTERY_STATUS)."""
        pct = vehicle.health.battery_pct
        shown = {(M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE):
                 (vehicle.armed, vehicle.nav_mode, vehicle.landed_state),
                 (M.MAVLINK_MSG_ID_MISSION_CURRENT,): (vehicle.mission_state, vehicle.mode == "MISSION"),
                 (M.MAVLINK_MSG_ID_BATTERY_STATUS,): battery_level(pct, vehicle.params) if pct is not None else None,
                 (M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,):  # a mode's stage (its int values) changed
                 tuple(v for v in vehicle.mode_telemetry().values() if isinstance(v, int))}
        last, self._last_shown = self._last_shown, shown
        return [mid for mids, value in shown.items() if last is None or last[mids] != value for mid in mids]

    def _send_events(self) -> None:
        for ev in self.vehicle.drain_events():
            if ev.kind == "text":
                self.statustext(ev.text, ev.severity)
            elif ev.kind == "reached":
                # the position first: in fast lockstep the streams (wall-clock rates) lag the flight,
                # and a ground station judges the reach by the position it last heard
                position = self.build(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
                if position is not None:
                    self.broadcast(position)
                self.broadcast(M.MAVLink_mission_item_reached_message(ev.seq))
            elif ev.kind == "current":
                self.broadcast(self._mission_current())
            elif ev.kind == "param":  # a value the vehicle set itself (a calibration): saved and announced
                self.params.save()
                self.announce_param(ev.text)

    # -- sending

    def send(self, msg, link: Link, peer: _Peer | None = None, log_it: bool = True) -> None:
        buf = link.pack(msg)
        if link.write(buf, peer) and log_it and self.tlog is not None:
            self.tlog.write(buf)

    def broadcast(self, msg) -> None:
        """To every link; the tlog gets one copy."""
        logged = False
        for link in self.links:
            buf = link.pack(msg)
            if link.write(buf) and not logged and self.tlog is not None:
                self.tlog.write(buf)
                logged = True

    def statustext(self, text: str, severity: int = Severity.INFO) -> None:
        data = text.encode("ascii", "replace")
        if len(data) <= 50:
            self.broadcast(M.MAVLink_statustext_message(int(severity), data, 0, 0))
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")  # the text ends with a NUL: a full last chunk needs an empty one
        for i, chunk in enumerate(chunks[:256]):
            self.broadcast(M.MAVLink_statustext_message(int(severity), chunk, self._statustext_id, i))

    def _warn_once(self, key: str, text: str, every: float = 5.0, kind: str | None = None) -> None:
        """A WARNING STATUSTEXT at most every `every` s per key; counted under `kind` (default: the
        text) in `rejections`, so that a text with a value in it does not make a reason per value."""
        self.rejections.count(kind or text)
        now = self.now()
        if now - self._warned.get(key, -1e9) >= every:
            self._warned[key] = now
            self.statustext(text, Severity.WARNING)

    # -- telemetry builders

    def build(self, mid: int):
        """The message with id `mid` from the vehicle's current state (None: nothing to say yet)."""
        builder = _BUILDERS.get(mid)
        return builder(self) if builder is not None else None

    def _time_boot_ms(self) -> int:
        return int(self.vehicle.t * 1000.0) & 0xFFFFFFFF

    def _heartbeat(self):
        v = self.vehicle
        main, sub = self._shown_modes[v.nav_mode]
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if v.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if main in (px4_modes.AUTO, px4_modes.OFFBOARD, px4_modes.POSCTL):
            base |= M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
        if main == px4_modes.AUTO:
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base,
                                           px4_modes.encode(main, sub), v.system_status, 3)

    def _mode_values(self):
        """The modes' telemetry (companion/modes/base.py `telemetry`): NAMED_VALUE_INT for an int (a
        stage), NAMED_VALUE_FLOAT otherwise; a list, or None when no mode has any."""
        values = self.vehicle.mode_telemetry()
        if not values:
            return None
        ms = self._time_boot_ms()
        return [M.MAVLink_named_value_int_message(ms, name.encode(), value) if isinstance(value, int)
                else M.MAVLink_named_value_float_message(ms, name.encode(), float(value))
                for name, value in values.items()]

    def _sensor_bits(self):
        v, h = self.vehicle, self.vehicle.health
        S = mavlink
        present = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL | S.MAV_SYS_STATUS_AHRS
                   | S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                   | S.MAV_SYS_STATUS_SENSOR_YAW_POSITION | S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                   | S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                   | S.MAV_SYS_STATUS_PREARM_CHECK)
        health = 0
        if v.sensors_ok:
            health |= S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
        if v.pose_ok:
            health |= (S.MAV_SYS_STATUS_AHRS | S.MAV_SYS_STATUS_SENSOR_YAW_POSITION
                       | S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL)
        health |= S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        if v.firmware_link_ok:
            health |= S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        if h.mag is not None:
            present |= S.MAV_SYS_STATUS_SENSOR_3D_MAG
            health |= S.MAV_SYS_STATUS_SENSOR_3D_MAG
        if h.baro_alt is not None:
            present |= S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            health |= S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        if h.gps is not None:
            present |= S.MAV_SYS_STATUS_SENSOR_GPS
            if getattr(h.gps, "fix_type", 3) >= 3 and v.t - h.gps_time < 2.0:
                health |= S.MAV_SYS_STATUS_SENSOR_GPS
        if h.pose_time is not None:
            present |= S.MAV_SYS_STATUS_SENSOR_VISION_POSITION
            if v.pose_ok:
                health |= S.MAV_SYS_STATUS_SENSOR_VISION_POSITION
        if v.armed or not v.prearm_failures():
            health |= S.MAV_SYS_STATUS_PREARM_CHECK
        return present, health

    def _sys_status(self):
        present, health = self._sensor_bits()
        h = self.vehicle.health  # the flight controller's battery, when its bridge reports one
        millivolts = UINT16_MAX if h.battery_v is None else max(0, min(UINT16_MAX - 1, round(h.battery_v * 1000)))
        remaining = -1 if h.battery_pct is None else max(0, min(100, round(h.battery_pct)))
        centiamps = -1 if h.battery_a is None else max(0, min(32767, round(h.battery_a * 100)))
        return M.MAVLink_sys_status_message(present, present, health, 0, millivolts, centiamps, remaining,
                                            0, 0, 0, 0, 0, 0)

    def _extended_sys_state(self):
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, int(self.vehicle.landed_state))

    def _attitude(self):
        s = self.vehicle.state
        if s is None:
            return None
        roll, pitch, yaw = euler_zyx(quat_to_ned(s.q))  # MAVLink ATTITUDE: FRD->NED angles
        w = vec_to_ned(s.w)
        return M.MAVLink_attitude_message(self._time_boot_ms(), roll, pitch, yaw, *w)

    def _attitude_quaternion(self):
        s = self.vehicle.state
        if s is None:
            return None
        q = quat_to_ned(s.q)
        w = vec_to_ned(s.w)
        return M.MAVLink_attitude_quaternion_message(self._time_boot_ms(), *q, *w, [0.0, 0.0, 0.0, 0.0])

    def _local_position_ned(self):
        v = self.vehicle
        s = v.state
        if s is None or v.health.pose_time is None:  # no position before the first fix: peers would plan on it
            return None
        return M.MAVLink_local_position_ned_message(self._time_boot_ms(), *vec_to_ned(s.p), *vec_to_ned(s.v))

    def _global_position_int(self):
        v = self.vehicle
        s = v.state
        if s is None or v.health.pose_time is None or not v.frame.known:  # none before a fix and an origin (PX4 too)
            return None
        lat, lon, alt = v.local_to_global(s.p)
        home_z = v.home[2] if v.home else 0.0
        vn = vec_to_ned(s.v)
        hdg = int(round(math.degrees(-heading(s.q)) * 100.0)) % 36000
        return M.MAVLink_global_position_int_message(
            self._time_boot_ms(), _e7(lat), _e7(lon), _mm(alt), _mm(s.p[2] - home_z), *(_i16(c * 100.0) for c in vn),
            hdg)

    def _home_position(self):
        v = self.vehicle
        if v.home is None or not v.frame.known:
            return None
        lat, lon, alt = v.local_to_global(v.home)
        x, y, z = vec_to_ned(v.home)
        return M.MAVLink_home_position_message(_e7(lat), _e7(lon), _mm(alt), x, y, z, [1.0, 0.0, 0.0, 0.0],
                                               0.0, 0.0, 0.0, int(v.t * 1e6))

    def _gps_global_origin(self):
        v = self.vehicle
        if not v.frame.known:
            return None
        lat, lon, alt = v.origin
        return M.MAVLink_gps_global_origin_message(_e7(lat), _e7(lon), _mm(alt), int(v.t * 1e6))

    def _send_frame_news(self) -> None:
        """GPS_GLOBAL_ORIGIN and HOME_POSITION to every link when either changes (as PX4 sends them)."""
        frame = self.vehicle.frame
        news = (frame.version, frame.home)
        if news == self._frame_shown:
            return
        self._frame_shown = news
        for mid in (M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, M.MAVLINK_MSG_ID_HOME_POSITION):
            msg = self.build(mid)
            if msg is not None:
                self.broadcast(msg)

    def _gps_raw_int(self):
        v = self.vehicle
        g = v.health.gps
        if g is None:
            return None
        vn = vec_to_ned(g.v)
        speed = math.hypot(vn[0], vn[1])
        cog = int(round(math.degrees(math.atan2(vn[1], vn[0])) * 100.0)) % 36000 if speed > 0.2 else UINT16_MAX
        return M.MAVLink_gps_raw_int_message(
            int(v.health.gps_time * 1e6), int(getattr(g, "fix_type", 3)), _e7(g.lat), _e7(g.lon), _mm(g.alt), _u16(g.eph * 100.0), _u16(g.epv * 100.0),
            _u16(speed * 100.0), cog, int(getattr(g, "satellites", 10)))

    def _mission_current(self):
        v = self.vehicle
        total = len(v.mission) if v.mission else UINT16_MAX
        return M.MAVLink_mission_current_message(v.mission_current, total, v.mission_state,
                                                 1 if v.mode == "MISSION" else 2)

    def _vfr_hud(self):
        v = self.vehicle
        s = v.state
        if s is None:
            return None
        speed = math.hypot(s.v[0], s.v[1])
        compass = int(round(math.degrees(-heading(s.q)))) % 360
        out = self.onboard.last_output if self.onboard is not None else None
        throttle = int(round(100.0 * out.thrust / v.max_thrust)) if out is not None and v.armed else 0
        _, _, alt = v.local_to_global(s.p)
        return M.MAVLink_vfr_hud_message(speed, speed, compass, max(0, min(100, throttle)), alt, s.v[2])

    def _autopilot_version(self):
        return M.MAVLink_autopilot_version_message(
            CAPABILITIES, identity.flight_sw_version(), 0, 0, 0, list(identity.CUSTOM_VERSION), [0] * 8, [0] * 8,
            identity.VENDOR_ID, identity.PRODUCT_ID, self._uid, self._uid2)

    def _protocol_version(self):
        return mavlink_extra.protocol_version(identity.MAVLINK_VERSION, identity.MAVLINK_MIN_VERSION,
                                              identity.MAVLINK_MAX_VERSION)

    # -- receiving

    def handle(self, link: Link, peer: _Peer, msg) -> None:
        self.received_count += 1
        if self.tlog is not None and msg.get_type() != "SETUP_SIGNING":  # the key is never logged
            self.tlog.write(bytes(msg.get_msgbuf()))
        if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == self.compid:
            return  # our own packets coming back (a loop in the network)
        handler = _HANDLERS.get(msg.get_type())
        if handler is None:
            return
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.sysid):
            return
        if getattr(msg, "target_component", 0) not in (0, self.compid) and msg.get_type() != "HEARTBEAT":
            return
        if msg.get_type() in gcs_allow.GUARDED_MESSAGES and not self._may_command(msg):
            self._deny_sender(link, peer, msg)
            return
        try:
            handler(self, link, peer, msg)
        except Exception as exc:
            self._handler_failed(msg.get_type(), exc)

    def _handler_failed(self, what: str, exc: Exception) -> None:
        """Logged with its traceback, kept in `handler_errors` (the in-process tests fail on any) and
        told to the ground stations (an ERROR STATUSTEXT, at most every 5 s per message type)."""
        log.exception("handling %s failed", what)
        if len(self.handler_errors) < 100:
            self.handler_errors.append(f"{what}: {type(exc).__name__}: {exc}")
        now = self.now()
        if now - self._warned.get("internal:" + what, -1e9) >= 5.0:
            self._warned["internal:" + what] = now
            self.statustext(f"Internal error handling {what}: {type(exc).__name__}", Severity.ERROR)

    # -- who may command (companion/signing.py, companion/gcs_allow.py)

    def signing_refused(self, peer: _Peer, bad) -> None:
        """A frame pymavlink's signing refused: counted, and told at most every 5 s per reason and message."""
        name, sysid, why = self.signing.refusal(bad, peer.parser)
        self._warn_once(f"signing:{why}:{name}", f"Signing: {why} {name} from system {sysid} ignored "
                                          f"({self.signing.refused[why]} so far)")

    def _may_command(self, msg) -> bool:
        return gcs_allow.may_command(self.vehicle.params, msg.get_srcSystem())

    def _deny_sender(self, link, peer, msg) -> None:
        """A guarded message from a station GCS_ALLOW* does not list: DENIED where the protocol has
        an answer (MISSION_ACK, PARAM_ERROR), and a STATUSTEXT with the reason (at most 1 a second)."""
        kind, sysid = msg.get_type(), msg.get_srcSystem()
        target = (sysid, msg.get_srcComponent())
        if kind in ("MISSION_COUNT", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT"):
            self._mission_ack(link, peer, target, MISSION_DENIED, getattr(msg, "mission_type", 0))
        elif kind == "PARAM_SET":
            name = _param_name(msg.param_id)
            index = self.params.index(name) if name in self.params else -1
            self._param_error(link, peer, msg, name, index, M.MAV_PARAM_ERROR_PERMISSION_DENIED)
        self._warn_once(f"allow:{sysid}:{kind}", gcs_allow.denial_text(kind, sysid, self.vehicle.params), every=1.0)

    def _on_setup_signing(self, link, peer, msg) -> None:
        """SETUP_SIGNING (MAVLink's secure setup): accepted by the rule of companion/signing.py."""
        host = peer.key[0] if isinstance(peer.key, tuple) else ""
        setup_link = link.spec.kind == "serial" or str(host).startswith("127.") or host == "::1"
        ok, text = self.signing.setup(msg, setup_link, self.vehicle.params["SIGN_SETUP"] >= 1)
        self.statustext(text, Severity.INFO if ok else Severity.WARNING)

    def _on_heartbeat(self, link, peer, msg) -> None:
        if msg.type == M.MAV_TYPE_GCS and self.signing.trusted(msg):  # an unsigned one does not hold the link
            self.vehicle.gcs_heartbeat(self.now())

    def _on_timesync(self, link, peer, msg) -> None:
        if msg.tc1 == 0:  # a request: our clock in tc1, theirs echoed in ts1 (PX4's Timesync)
            self.send(timesync_reply(int(time.monotonic() * 1e9), msg.ts1, msg.get_srcSystem(),
                                     msg.get_srcComponent()), link, peer)

    # -- commands

    def _on_command_long(self, link, peer, msg) -> None:
        cmd = _Cmd(msg.command, [None, msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                                 msg.param7], FRAME_GLOBAL, False, msg.confirmation,
                   (msg.get_srcSystem(), msg.get_srcComponent()))
        self._command(link, peer, msg, cmd)

    def _on_command_int(self, link, peer, msg) -> None:
        frame = msg.frame
        x = y = math.nan
        if msg.x != INT32_MAX:
            x = msg.x * 1e-7 if frame in GLOBAL_FRAMES else msg.x * 1e-4
        if msg.y != INT32_MAX:
            y = msg.y * 1e-7 if frame in GLOBAL_FRAMES else msg.y * 1e-4
        cmd = _Cmd(msg.command, [None, msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z], frame, True,
                   source=(msg.get_srcSystem(), msg.get_srcComponent()))
        self._command(link, peer, msg, cmd)

    def _command(self, link, peer, msg, cmd: _Cmd) -> None:
        key = (cmd.source, cmd.command, cmd.frame, tuple("nan" if x != x else x for x in cmd.p[1:]))
        last = self._last_command
        if cmd.confirmation > 0 and last is not None and last[0] == key and self.now() - last[2] < REPEAT_WINDOW \
                and cmd.command not in _ANSWERS:
            # a retransmission (its ACK was lost or late): answered again, not done twice (a relative
            # CONDITION_YAW, a motor test, a restart would be)
            self._ack(cmd, last[1], link, peer)
            return
        handler = _COMMANDS.get(cmd.command)
        if cmd.command not in _READ_COMMANDS and not self._may_command(msg):
            text = gcs_allow.denial_text(f"Command {cmd.command}", cmd.source[0], self.vehicle.params)
            self._warn_once(f"allow:{cmd.source[0]}:{cmd.command}", text, every=1.0)
            self._ack(cmd, RESULT_DENIED, link, peer)
            return
        if handler is None and cmd.command not in self._mode_commands:
            result = CommandResult(RESULT_UNSUPPORTED, "")
        else:
            try:
                result = handler(self, cmd, link, peer) if handler is not None else self._mode_command(cmd)
            except (ValueError, OverflowError) as exc:
                result = CommandResult(RESULT_FAILED, f"command {cmd.command} failed: {exc}")
                self.statustext(result.text, Severity.ERROR)
        if result is not None:  # None: the handler answered itself
            self._ack(cmd, result.result, link, peer)
        self._last_command = (key, RESULT_ACCEPTED if result is None else result.result, self.now())
        self._send_events()

    def _ack(self, cmd: _Cmd, result: int, link, peer) -> None:
        self.send(M.MAVLink_command_ack_message(cmd.command, result, 0, 0, *cmd.source), link, peer)

    ack_now = _ack  # for handlers that answer before they act (companion/maintenance_commands.py)

    def announce_param(self, name: str) -> None:
        """PARAM_VALUE of `name` on every link (a value changed by something else than PARAM_SET)."""
        self._param_value(name)

    def _position(self, cmd: _Cmd):
        """Local target of a command's p5/p6/p7 (None components: keep the current one)."""
        return self.vehicle.frame.command_position(cmd.p[5], cmd.p[6], cmd.p[7], cmd.frame, cmd.is_int)

    def _mode_command(self, cmd: _Cmd) -> CommandResult:
        """A command one of the vehicle's modes answers (its COMMANDS trait), with p5..p7 in the local frame."""
        v = self.vehicle
        result = v.command(v.mode_command(cmd.command, tuple(cmd.p), cmd.frame, cmd.is_int))
        return result if result is not None else CommandResult(RESULT_UNSUPPORTED, "")

    def _cmd_arm(self, cmd, link, peer):
        force = int(round(cmd.p[2])) == ARM_FORCE_MAGIC if math.isfinite(cmd.p[2]) else False
        if cmd.p[1] >= 0.5:
            return self.vehicle.arm(force)
        return self.vehicle.disarm(force)

    def _cmd_set_mode(self, cmd, link, peer):
        base = int(cmd.p[1]) if math.isfinite(cmd.p[1]) else 0
        if not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return self._deny("Mode change denied: only PX4 custom modes are supported")
        main = int(cmd.p[2]) if math.isfinite(cmd.p[2]) else 0
        sub = int(cmd.p[3]) if math.isfinite(cmd.p[3]) else 0
        return self._set_px4_mode(main, sub)

    def _set_px4_mode(self, main: int, sub: int) -> CommandResult:
        if main == px4_modes.OFFBOARD:
            sub = 0
        mode = self._selectable_modes.get((main, sub))
        if mode is None:
            if main in px4_modes.RC_MAIN_MODES:
                return self._deny(f"Mode {px4_modes.RC_MAIN_MODES[main]} denied: it needs an RC transmitter")
            return CommandResult(RESULT_UNSUPPORTED, "")
        return self.vehicle.set_mode(mode)

    def _cmd_set_mission_current(self, cmd, link, peer):
        seq = int(cmd.p[1]) if math.isfinite(cmd.p[1]) else -1
        if seq < 0:
            return CommandResult(RESULT_ACCEPTED, "")
        return self.vehicle.set_mission_current(seq)

    def _cmd_change_speed(self, cmd, link, peer):
        return self.vehicle.change_speed(cmd.p[2])

    def _cmd_set_home(self, cmd, link, peer):
        v = self.vehicle
        if cmd.p[1] >= 0.5:
            if v.state is None or v.health.pose_time is None or not v.frame.known:
                return self._deny("Home denied: no position")
            result = v.set_home(tuple(v.state.p))
        else:
            result = self._set_home_at(cmd)
        if result.ok:
            self._send_frame_news()  # the answer: HOME_POSITION (and the origin, if it was placed)
        return result

    def _set_home_at(self, cmd: _Cmd) -> CommandResult:
        v = self.vehicle
        lat, lon, alt = cmd.p[5], cmd.p[6], cmd.p[7]
        if not v.frame.known:  # no origin yet: the home given places it (ArduPilot: "set home and origin here")
            if (cmd.frame if cmd.is_int else FRAME_GLOBAL) not in (FRAME_GLOBAL, FRAME_GLOBAL_INT):
                return self._deny("Home denied: no origin yet; give the home with an AMSL altitude")
            if not all(math.isfinite(c) for c in (lat, lon, alt)):
                return self._deny("Home denied: latitude, longitude and altitude needed")
            result = v.set_origin((lat, lon, alt), "the home position (DO_SET_HOME)")
            if not result.ok:
                return result
        try:
            x, y, z = self._position(cmd)
        except ValueError as exc:
            return self._deny(f"Home denied: {exc}")
        if x is None or y is None or z is None:
            return self._deny("Home denied: latitude, longitude and altitude needed")
        return v.set_home((x, y, z))

    def _on_set_gps_global_origin(self, link, peer, msg) -> None:
        """SET_GPS_GLOBAL_ORIGIN: answered with GPS_GLOBAL_ORIGIN to every link (no ack in the protocol)."""
        self.vehicle.set_origin((msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3))
        self._send_events()
        self._frame_shown = None
        self._send_frame_news()

    def _cmd_message_interval(self, cmd, link, peer):
        mid = int(cmd.p[1]) if math.isfinite(cmd.p[1]) else -1
        interval = cmd.p[2]
        if mid not in _BUILDERS or mid in _ON_REQUEST_ONLY:
            return CommandResult(RESULT_UNSUPPORTED, "")
        if not math.isfinite(interval):
            return CommandResult(RESULT_DENIED, "")
        if interval == 0:  # default rate
            hz = DEFAULT_STREAMS.get(mid)
            link.intervals[mid] = 1.0 / hz if hz else None
        elif interval < 0:
            link.intervals[mid] = None
        else:
            link.intervals[mid] = max(interval * 1e-6, 0.005)
        link.next_due[mid] = self.now()
        return CommandResult(RESULT_ACCEPTED, "")

    def _cmd_get_message_interval(self, cmd, link, peer):
        mid = int(cmd.p[1]) if math.isfinite(cmd.p[1]) else -1
        if mid not in _BUILDERS:
            return CommandResult(RESULT_UNSUPPORTED, "")
        interval = link.intervals.get(mid)
        us = -1 if interval is None else round(interval * 1e6)
        self.send(M.MAVLink_message_interval_message(mid, us), link, peer)
        return CommandResult(RESULT_ACCEPTED, "")

    def _cmd_request_message(self, cmd, link, peer):
        mid = int(cmd.p[1]) if math.isfinite(cmd.p[1]) else -1
        if mid not in _BUILDERS:
            return CommandResult(RESULT_UNSUPPORTED, "")
        msg = self.build(mid)
        if msg is None or msg == []:
            return CommandResult(RESULT_FAILED, "")
        for one in (msg if isinstance(msg, list) else (msg,)):
            self.send(one, link, peer)
        return CommandResult(RESULT_ACCEPTED, "")

    def _cmd_autopilot_capabilities(self, cmd, link, peer):
        self.send(self._autopilot_version(), link, peer)
        return CommandResult(RESULT_ACCEPTED, "")

    def _cmd_protocol_version(self, cmd, link, peer):  # MAV_CMD_REQUEST_PROTOCOL_VERSION (519): ACK first
        self._ack(cmd, RESULT_ACCEPTED, link, peer)
        self.send(self._protocol_version(), link, peer)
        return None

    def _cmd_home(self, cmd, link, peer):
        msg = self._home_position()
        if msg is None:
            return CommandResult(RESULT_FAILED, "")
        self.send(msg, link, peer)
        return CommandResult(RESULT_ACCEPTED, "")

    def _deny(self, text: str) -> CommandResult:
        self.rejections.count(text)
        self.statustext(text, Severity.WARNING)
        return CommandResult(RESULT_DENIED, text)

    def _on_set_mode(self, link, peer, msg) -> None:  # legacy SET_MODE message
        if msg.target_system != self.sysid:
            return
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._set_px4_mode((msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF)
            self._send_events()

    # -- offboard targets

    def _on_set_position_target_local_ned(self, link, peer, msg) -> None:
        if msg.target_system != self.sysid:
            return
        mask = msg.type_mask
        frame = msg.coordinate_frame
        if frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED):
            self._warn_once("posframe", f"SET_POSITION_TARGET_LOCAL_NED: frame {frame} not supported "
                                        "(use LOCAL_NED or BODY_NED)",
                            kind="SET_POSITION_TARGET_LOCAL_NED in a frame not supported")
            return
        p = None if mask & 0b111 else vec_from_ned((msg.x, msg.y, msg.z))
        v = None if mask & 0b111000 else vec_from_ned((msg.vx, msg.vy, msg.vz))
        a = None if mask & 0b111000000 else vec_from_ned((msg.afx, msg.afy, msg.afz))
        if frame == M.MAV_FRAME_BODY_NED:  # velocities and accelerations about the heading
            if p is not None:
                self._warn_once("bodypos", "SET_POSITION_TARGET_LOCAL_NED: BODY_NED positions are ignored")
                p = None
            psi = self.vehicle.yaw.psi
            v = _rotate_z(v, psi) if v is not None else None
            a = _rotate_z(a, psi) if a is not None else None
        yaw = None if mask & 1024 else -msg.yaw
        yaw_rate = None if mask & 2048 else -msg.yaw_rate
        if p is None and v is None and a is None:
            self._warn_once("posnone", "SET_POSITION_TARGET_LOCAL_NED without position or velocity ignored")
            return
        if any(not math.isfinite(c) for vec in (p, v, a) if vec is not None for c in vec):
            self._warn_once("posnan", "SET_POSITION_TARGET_LOCAL_NED with NaN ignored")
            return
        self.vehicle.set_position_target(self.now(), p, v, a, yaw, yaw_rate)

    def _on_follow_target(self, link, peer, msg) -> None:
        """A ground station's follow-me (its tablet's or a tracker's position): a position report of
        its sender, which the tracking modes follow (TGT_SYSID 0). Without a position it says nothing."""
        caps = msg.est_capabilities
        if not caps & FOLLOW_POS or not all(math.isfinite(c) for c in (msg.lat, msg.lon, msg.alt)):
            return
        v = vec_from_ned(tuple(msg.vel)) if caps & FOLLOW_VEL and all(math.isfinite(c) for c in msg.vel) else None
        self.vehicle.hear(self.vehicle.t, ContactReport(msg.get_srcSystem(), lat=msg.lat * 1e-7, lon=msg.lon * 1e-7,
                                                        alt=msg.alt, v=v, follow=True))

    def _on_manual_control(self, link, peer, msg) -> None:
        """A joystick (QGC, MAVProxy): the input stream "manual_control" for the modes that read it."""
        if msg.target != self.sysid:
            return
        self.vehicle.feed("manual_control", self.now(), ManualControl(
            msg.x / 1000.0, msg.y / 1000.0, msg.z / 1000.0, msg.r / 1000.0, msg.buttons))

    def _on_set_attitude_target(self, link, peer, msg) -> None:
        if msg.target_system != self.sysid:
            return
        mask = msg.type_mask
        if mask & 128:
            self._warn_once("attignore", "SET_ATTITUDE_TARGET without attitude ignored (rate-only not supported)")
            return
        q = tuple(msg.q)
        n = math.sqrt(sum(c * c for c in q))
        if not math.isfinite(n) or n < 1e-6:
            self._warn_once("attq", "SET_ATTITUDE_TARGET with a bad quaternion ignored")
            return
        q = quat_from_ned(tuple(c / n for c in q))
        w = None if (mask & 0b111) == 0b111 else vec_from_ned((msg.body_roll_rate, msg.body_pitch_rate,
                                                                msg.body_yaw_rate))
        v = self.vehicle
        thrust = v.hover_thrust / v.max_thrust if mask & 64 else msg.thrust
        v.set_attitude_target(self.now(), q, thrust, w)

    # -- parameters

    def _param_value(self, name: str, link: Link | None = None, peer: _Peer | None = None) -> None:
        value, mav_type = self.params.encode(name)
        msg = M.MAVLink_param_value_message(name.encode(), 0.0 if math.isnan(value) else value, mav_type,
                                            len(self.params), self.params.index(name))
        raw = struct.pack("<i", int(self.params.get(name))) if mav_type == MAV_PARAM_TYPE_INT32 else None
        links = [link] if link is not None else self.links
        logged = False
        for lk in links:
            buf = lk.pack(msg, raw)
            if lk.write(buf, peer) and self.tlog is not None and not logged:
                self.tlog.write(buf)
                logged = True

    def _on_param_request_list(self, link, peer, msg) -> None:
        # A new request restarts the list for that client (as PX4 does): repeated requests must not
        # multiply the stream (40 of them flooded the client until it lost a PARAM_ERROR).
        key = (id(link), getattr(peer, "key", None))
        running = self._param_tasks.pop(key, None)
        if running is not None:
            running.cancel()
        task = self._param_tasks[key] = asyncio.create_task(self._send_all_params(link, peer))

        def forget(done: asyncio.Task) -> None:  # unless a newer request already took its place
            if self._param_tasks.get(key) is done:
                del self._param_tasks[key]
        task.add_done_callback(forget)

    async def _send_all_params(self, link, peer) -> None:
        for i, name in enumerate(self.params.names):
            self._param_value(name, link, peer)
            if i % 20 == 19:
                await asyncio.sleep(0.002)  # let the flight loop and other links breathe

    def _param_error(self, link, peer, msg, name: str, index: int, error: int) -> None:
        """PARAM_ERROR to the client that asked (MAVLink's parameter protocol: for every failed read
        or write, beside the PARAM_VALUE when the parameter exists)."""
        self.send(M.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(), name.encode()[:16],
                                                index, error), link, peer)

    def _on_param_request_read(self, link, peer, msg) -> None:
        if msg.param_index >= 0:
            if msg.param_index < len(self.params):
                self._param_value(self.params.names[msg.param_index], link, peer)
            else:
                self._param_error(link, peer, msg, "", msg.param_index, M.MAV_PARAM_ERROR_DOES_NOT_EXIST)
            return
        name = _param_name(msg.param_id)
        if name in self.params:
            self._param_value(name, link, peer)
        else:
            self._param_error(link, peer, msg, name, -1, M.MAV_PARAM_ERROR_DOES_NOT_EXIST)

    def _on_param_set(self, link, peer, msg) -> None:
        name = _param_name(msg.param_id)
        if name not in self.params:
            self._param_error(link, peer, msg, name, -1, M.MAV_PARAM_ERROR_DOES_NOT_EXIST)
            # one key for every unknown name: a key per name would grow without bound under a flood
            self._warn_once("param:unknown", f"PARAM_SET: unknown parameter {name}", every=1.0,
                            kind="PARAM_SET of an unknown parameter")
            return
        refused = self.vehicle.param_change_refused(name)
        if refused:
            self._param_error(link, peer, msg, name, self.params.index(name), M.MAV_PARAM_ERROR_PERMISSION_DENIED)
            self.statustext(f"{refused}: not changed", Severity.ERROR)
            self._param_value(name)
            return
        # the raw bytes, not the float pymavlink decoded: a Python float cannot carry every int32 pattern
        value = self.params.decode(name, msg.param_value, msg.param_type, _first_payload_bytes(msg))
        try:
            self.params.set(name, value)
        except (ParamError, ValueError) as exc:
            self.rejections.count("PARAM_SET values refused")
            self._param_error(link, peer, msg, name, self.params.index(name), M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
            self.statustext(f"Parameter not set: {exc}", Severity.ERROR)
        self._param_value(name)  # the value now held, to every link
        self._send_events()

    # -- missions

    def _mission_path(self) -> Path | None:
        return self.state_dir / "mission.json" if self.state_dir is not None else None

    def _restore_mission(self) -> None:
        path = self._mission_path()
        if path is None or not path.exists():
            return
        try:
            items = [MissionItem.from_dict(d) for d in json.loads(path.read_text())]
            check_mission(items, self.vehicle.params)
        except (OSError, ValueError, TypeError, KeyError) as exc:
            self.warnings.append(f"{path}: stored mission not loaded ({exc})")
            return
        self.vehicle.set_mission(items)
        self.vehicle.drain_events()  # no MISSION_CURRENT for a restore before anyone listens

    def _save_mission(self) -> None:
        path = self._mission_path()
        if path is not None:
            atomic_write_json(path, [item.to_dict() for item in self.vehicle.mission])

    def _mission_ack(self, link, peer, target, result: int, mission_type: int = 0) -> None:
        self.send(M.MAVLink_mission_ack_message(target[0], target[1], result, mission_type), link, peer)

    def _on_mission_count(self, link, peer, msg) -> None:
        target = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = msg.mission_type
        if mtype != M.MAV_MISSION_TYPE_MISSION:
            # no fences or rally points: an empty list is fine, anything else is not supported
            self._mission_ack(link, peer, target, MISSION_ACCEPTED if msg.count == 0 else MISSION_UNSUPPORTED, mtype)
            return
        up = self._upload
        if up is not None and (up.link is not link or up.peer is not peer) and self.now() < up.deadline:
            self.statustext("Mission upload denied: another upload is in progress", Severity.WARNING)
            self._mission_ack(link, peer, target, MISSION_DENIED, mtype)
            return
        self._upload = None
        if msg.count == 0:
            self.vehicle.clear_mission()
            self._save_mission()
            self._mission_ack(link, peer, target, MISSION_ACCEPTED)
            self._send_events()
            return
        if msg.count > self.vehicle.params["MIS_MAX_ITEMS"]:
            self.statustext(f"Mission rejected: {msg.count} items exceed MIS_MAX_ITEMS", Severity.ERROR)
            self._mission_ack(link, peer, target, MISSION_NO_SPACE)
            return
        self._upload = _Upload(link, peer, target, msg.count, mtype)
        self._request_item(self._upload)

    def _request_item(self, up: _Upload) -> None:
        seq = len(up.items)
        if up.legacy:
            msg = M.MAVLink_mission_request_message(up.target[0], up.target[1], seq, up.mission_type)
        else:
            msg = M.MAVLink_mission_request_int_message(up.target[0], up.target[1], seq, up.mission_type)
        up.deadline = self.now() + self.vehicle.params["MIS_XFER_TIMEOUT"]
        self.send(msg, up.link, up.peer)

    def _check_upload(self, now: float) -> None:
        up = self._upload
        if up is None or now < up.deadline:
            return
        up.tries += 1
        if up.tries >= self.vehicle.params["MIS_XFER_RETRIES"]:
            self._upload = None
            self.statustext(f"Mission upload timed out waiting for item {len(up.items)}: previous mission kept",
                            Severity.ERROR)
            self._mission_ack(up.link, up.peer, up.target, MISSION_OPERATION_CANCELLED)
            return
        self._request_item(up)

    def _on_mission_item(self, link, peer, msg, legacy: bool) -> None:
        up = self._upload
        if up is None or up.link is not link or up.peer is not peer or msg.mission_type != up.mission_type:
            return
        expected = len(up.items)
        if msg.seq < expected:
            self._request_item(up)  # a repeat of an item we have: ask again for the one we need
            return
        if msg.seq > expected:
            self._reject_upload(up, MissionError(MISSION_INVALID_SEQUENCE,
                                                 f"item {msg.seq} arrived while item {expected} was expected"))
            return
        try:
            if legacy:
                up.legacy = True
                item = item_from_float(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue,
                                       msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z,
                                       msg.mission_type)
            else:
                item = MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1,
                                   msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z, msg.mission_type)
            check_item(item, up.count, self.vehicle.params, self.vehicle.frame, self.vehicle.mission_reference())
        except MissionError as exc:
            self._reject_upload(up, exc)
            return
        up.items.append(item)
        up.tries = 0
        if len(up.items) < up.count:
            self._request_item(up)
            return
        self._upload = None
        try:
            check_mission(up.items, self.vehicle.params, self.vehicle.frame, self.vehicle.mission_reference())
        except MissionError as exc:
            self._reject_upload(up, exc)
            return
        self.vehicle.set_mission(up.items)
        self._save_mission()
        self._mission_ack(link, peer, up.target, MISSION_ACCEPTED)
        self.statustext(f"Mission accepted: {len(up.items)} items", Severity.INFO)
        self._send_events()

    def _reject_upload(self, up: _Upload, exc: MissionError) -> None:
        self.rejections.count("mission uploads rejected")
        self._upload = None
        self.statustext(f"Mission rejected: {exc}", Severity.ERROR)
        self._mission_ack(up.link, up.peer, up.target, exc.code)

    def _on_mission_item_int(self, link, peer, msg) -> None:
        self._on_mission_item(link, peer, msg, legacy=False)

    def _on_mission_item_float(self, link, peer, msg) -> None:
        self._on_mission_item(link, peer, msg, legacy=True)

    def _on_mission_request_list(self, link, peer, msg) -> None:
        mtype = msg.mission_type
        count = len(self.vehicle.mission) if mtype == M.MAV_MISSION_TYPE_MISSION else 0
        self.send(M.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), count, mtype),
                  link, peer)

    def _on_mission_request(self, link, peer, msg, legacy: bool) -> None:
        items = self.vehicle.mission if msg.mission_type == M.MAV_MISSION_TYPE_MISSION else []
        target = (msg.get_srcSystem(), msg.get_srcComponent())
        if not 0 <= msg.seq < len(items):
            self._mission_ack(link, peer, target, MISSION_INVALID_SEQUENCE, msg.mission_type)
            return
        it = items[msg.seq]
        current = 1 if msg.seq == self.vehicle.mission_current else 0
        if legacy:
            if it.frame in GLOBAL_FRAMES:
                x, y = it.x * 1e-7, it.y * 1e-7
            elif it.frame == FRAME_LOCAL_NED:
                x, y = it.x * 1e-4, it.y * 1e-4
            else:
                x, y = float(it.x), float(it.y)
            out = M.MAVLink_mission_item_message(target[0], target[1], it.seq, it.frame, it.command, current,
                                                 it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                 x, y, it.z, it.mission_type)
        else:
            out = M.MAVLink_mission_item_int_message(target[0], target[1], it.seq, it.frame, it.command, current,
                                                     it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                     it.x, it.y, it.z, it.mission_type)
        self.send(out, link, peer)

    def _on_mission_request_int(self, link, peer, msg) -> None:
        self._on_mission_request(link, peer, msg, legacy=False)

    def _on_mission_request_float(self, link, peer, msg) -> None:
        self._on_mission_request(link, peer, msg, legacy=True)

    def _on_mission_clear_all(self, link, peer, msg) -> None:
        target = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.mission_type in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_ALL):
            self.vehicle.clear_mission()
            self._save_mission()
            self._send_events()
        self._mission_ack(link, peer, target, MISSION_ACCEPTED, msg.mission_type)

    def _on_mission_set_current(self, link, peer, msg) -> None:
        result = self.vehicle.set_mission_current(msg.seq)
        if not result.ok:
            self._mission_ack(link, peer, (msg.get_srcSystem(), msg.get_srcComponent()), MISSION_ERROR)
        self._send_events()
        self.broadcast(self._mission_current())


# ---------------------------------------------------------------- helpers


_TIMESYNC_TARGETS = "target_system" in M.MAVLink_timesync_message.fieldnames


def timesync_reply(tc1: int, ts1: int, target_system: int, target_component: int):
    """A TIMESYNC answer with whatever fields the installed pymavlink has: MAVLink added
    target_system / target_component as extensions after pymavlink 2.4.x was generated."""
    if _TIMESYNC_TARGETS:
        return M.MAVLink_timesync_message(tc1, ts1, target_system, target_component)
    return M.MAVLink_timesync_message(tc1, ts1)


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0].strip()


def _first_payload_bytes(msg) -> bytes | None:
    """The first 4 payload bytes of a received packet (where PARAM_SET keeps param_value)."""
    buf = bytes(msg.get_msgbuf())
    if not buf:
        return None
    header = 10 if buf[0] == mavlink.PROTOCOL_MARKER_V2 else 6
    payload = buf[header:header + buf[1]] + b"\x00" * 4
    return payload[:4]


def _patch_first_payload_bytes(buf: bytes, raw: bytes, crc_extra: int) -> bytes:
    """Overwrite the first 4 payload bytes and fix the CRC (for byte-wise INT32 parameter values whose
    bit pattern a Python float cannot carry, e.g. signalling NaNs)."""
    out = bytearray(buf)
    header = 10 if out[0] == mavlink.PROTOCOL_MARKER_V2 else 6
    length = out[1]
    out[header:header + 4] = raw
    if length < 4:  # cannot happen for PARAM_VALUE (its name follows), kept for safety
        return bytes(buf)
    crc = mavlink.x25crc(out[1:header + length])
    crc.accumulate(struct.pack("B", crc_extra))
    out[header + length:header + length + 2] = struct.pack("<H", crc.crc)
    return bytes(out)


def _rotate_z(v, psi: float):
    """A FRD-body-NED vector (forward, right, down) already flipped to (forward, left, up), turned by psi."""
    c, s = math.cos(psi), math.sin(psi)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def _i16(x: float) -> int:
    return int(max(-32768, min(32767, round(x))))


def _u16(x: float) -> int:
    return int(max(0, min(65534, round(x))))


def _i32(x: float) -> int:
    """An int32 field, clamped: a vehicle far from its origin must not stop all telemetry."""
    return int(max(-INT32_MAX - 1, min(INT32_MAX, round(x))))


def _e7(degrees: float) -> int:
    return _i32(degrees * 1e7)


def _mm(metres: float) -> int:
    return _i32(metres * 1000.0)


_BUILDERS = {
    M.MAVLINK_MSG_ID_HEARTBEAT: MavlinkServer._heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: MavlinkServer._sys_status,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: MavlinkServer._extended_sys_state,
    M.MAVLINK_MSG_ID_ATTITUDE: MavlinkServer._attitude,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: MavlinkServer._attitude_quaternion,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: MavlinkServer._local_position_ned,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: MavlinkServer._global_position_int,
    M.MAVLINK_MSG_ID_HOME_POSITION: MavlinkServer._home_position,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: MavlinkServer._gps_global_origin,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: MavlinkServer._gps_raw_int,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: MavlinkServer._mission_current,
    M.MAVLINK_MSG_ID_VFR_HUD: MavlinkServer._vfr_hud,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: MavlinkServer._autopilot_version,
    mavlink_extra.MAVLINK_MSG_ID_PROTOCOL_VERSION: MavlinkServer._protocol_version,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: lambda server: battery_status(server.vehicle.health, server.vehicle.params),
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: MavlinkServer._mode_values,
}
# commands whose work is the answer: a retransmission asks for it again
_ANSWERS = {M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_REQUEST_PROTOCOL_VERSION,
            M.MAV_CMD_GET_HOME_POSITION, M.MAV_CMD_GET_MESSAGE_INTERVAL}
# commands anyone may send (GCS_ALLOW*): they only read, or tune the asking link's streams
_READ_COMMANDS = _ANSWERS | {M.MAV_CMD_SET_MESSAGE_INTERVAL}
_ON_REQUEST_ONLY = {M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, mavlink_extra.MAVLINK_MSG_ID_PROTOCOL_VERSION}  # never streamed

_HANDLERS = {
    "HEARTBEAT": MavlinkServer._on_heartbeat,
    "TIMESYNC": MavlinkServer._on_timesync,
    "COMMAND_LONG": MavlinkServer._on_command_long,
    "COMMAND_INT": MavlinkServer._on_command_int,
    "SET_MODE": MavlinkServer._on_set_mode,
    "SET_POSITION_TARGET_LOCAL_NED": MavlinkServer._on_set_position_target_local_ned,
    "SET_ATTITUDE_TARGET": MavlinkServer._on_set_attitude_target,
    "SET_GPS_GLOBAL_ORIGIN": MavlinkServer._on_set_gps_global_origin,
    "MANUAL_CONTROL": MavlinkServer._on_manual_control,
    "FOLLOW_TARGET": MavlinkServer._on_follow_target,
    "PARAM_REQUEST_LIST": MavlinkServer._on_param_request_list,
    "PARAM_REQUEST_READ": MavlinkServer._on_param_request_read,
    "PARAM_SET": MavlinkServer._on_param_set,
    "MISSION_COUNT": MavlinkServer._on_mission_count,
    "MISSION_ITEM_INT": MavlinkServer._on_mission_item_int,
    "MISSION_ITEM": MavlinkServer._on_mission_item_float,
    "MISSION_REQUEST_LIST": MavlinkServer._on_mission_request_list,
    "MISSION_REQUEST_INT": MavlinkServer._on_mission_request_int,
    "MISSION_REQUEST": MavlinkServer._on_mission_request_float,
    "MISSION_CLEAR_ALL": MavlinkServer._on_mission_clear_all,
    "MISSION_SET_CURRENT": MavlinkServer._on_mission_set_current,
    "SETUP_SIGNING": MavlinkServer._on_setup_signing,
}

_COMMANDS = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: MavlinkServer._cmd_arm,
    M.MAV_CMD_DO_SET_MODE: MavlinkServer._cmd_set_mode,
    M.MAV_CMD_DO_SET_MISSION_CURRENT: MavlinkServer._cmd_set_mission_current,
    M.MAV_CMD_DO_CHANGE_SPEED: MavlinkServer._cmd_change_speed,
    M.MAV_CMD_DO_SET_HOME: MavlinkServer._cmd_set_home,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: MavlinkServer._cmd_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: MavlinkServer._cmd_get_message_interval,
    M.MAV_CMD_REQUEST_MESSAGE: MavlinkServer._cmd_request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: MavlinkServer._cmd_autopilot_capabilities,
    M.MAV_CMD_REQUEST_PROTOCOL_VERSION: MavlinkServer._cmd_protocol_version,
    M.MAV_CMD_GET_HOME_POSITION: MavlinkServer._cmd_home,
    **maintenance_commands.COMMANDS,
}
