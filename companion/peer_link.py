"""The companion's peer link: the other drones of a fleet, over one UDP MAVLink socket.

    link = await open_peer_link("udpout:127.0.0.1:14600", process, sysid=2)
    link.send_due(t)        # every frame: our HEARTBEAT + GLOBAL_POSITION_INT when PEER_RATE says so
    link.address            # (host, port) bound
    link.sent, link.received, link.heard, link.bad    # counters
    link.close()

What goes out: at `PEER_RATE` Hz of flight clock (the frame time, so a lockstep fleet running at
20x real time still tells its peers 10 times per simulated second), one datagram holding the
vehicle's own HEARTBEAT (its system_status: a drone declared faulty says so here) and its
GLOBAL_POSITION_INT, as the MAVLink server builds them for the ground stations, from system
`sysid`, component 1.  Nothing is sent before the vehicle has an estimate and a placed origin
(the server builds no GLOBAL_POSITION_INT then); the HEARTBEAT goes anyway.

What comes in: every other system's HEARTBEAT and GLOBAL_POSITION_INT becomes a ContactReport
handed to the vehicle (`vehicle.hear`), exactly the path the bridge's contacts take, stamped with
the flight clock of the vehicle's last frame.  Our own system id (an echo) and every other message
are ignored; a datagram with bad bytes is counted in `bad`.  Never raising.

Signing: with a key (the process's `signing`, companion/signing.py) what goes out is signed by
pymavlink with the peer link's own link id, and only frames signed with the key are heard (read by
pymavlink's checking parser, replays refused); the rest count in `bad`.

Transports (pymavlink grammar): `udpout:HOST:PORT` sends to a router (`quatstack peers`) and hears
what it forwards on the same socket; `udpin:HOST:PORT` listens and sends to every address that has
spoken to it (two companions can pair without a router).  The process (OnboardProcess) is asked for
its vehicle, server and tick at each use, so a companion restart's new vehicle is the one fed.
"""

from __future__ import annotations

import asyncio
import socket

from companion.signing import PEER_LINK_ID
from firmware_bridge.base import ContactReport
from vocabulary import mavlink_codec as codec
from vocabulary.connections import ConnectionStringError, parse_connection

PEER_COMPID = 1  # MAV_COMP_ID_AUTOPILOT1: the vehicle itself speaks
_HEARD = {m.id: bytes([m.crc_extra]) for m in (codec.HEARTBEAT, codec.GLOBAL_POSITION_INT)}  # id -> CRC extra


class PeerLinkError(ValueError):
    """A bad --peer address, or one that cannot be opened; one line."""


def peer_address(text: str):
    """The parsed --peer connection (udpout: or udpin:); PeerLinkError otherwise."""
    try:
        return parse_connection(text, supported=("udpout", "udpin"),
                                instead="udpout:HOST:PORT (a router) or udpin:HOST:PORT (listen)")
    except ConnectionStringError as exc:
        raise PeerLinkError(f"--peer {exc}") from None


def reports_of(data: bytes, own_sysid: int) -> tuple[list[ContactReport], int]:
    """The ContactReports of one datagram (other systems' HEARTBEAT / GLOBAL_POSITION_INT) and the
    number of frames in it that were not good MAVLink.  A lean walk over the frames by their length
    bytes (a datagram holds whole frames; a fleet's companion reads 19 of them per report period),
    CRC-checked only for the two messages read, our own echo skipped before that."""
    reports = []
    bad = 0
    pos, end = 0, len(data)
    crc, heard = codec.crc16_mcrf4xx, _HEARD
    while pos < end:
        magic = data[pos]
        if magic == codec.MAGIC_V1 and pos + 8 <= end:  # a MAVLink 1 frame: not what peers send
            pos += 8 + data[pos + 1]
            continue
        if magic != codec.MAGIC_V2 or pos + 12 > end:
            return reports, bad + 1
        n, incompat, sysid = data[pos + 1], data[pos + 2], data[pos + 5]
        size = 12 + n + (codec.SIGNATURE_LEN if incompat & codec.INCOMPAT_SIGNED else 0)
        if pos + size > end:
            return reports, bad + 1
        msgid = data[pos + 7] | data[pos + 8] << 8 | data[pos + 9] << 16
        extra = heard.get(msgid)
        if extra is not None and sysid != own_sysid:
            crc_at = pos + 10 + n
            if crc(data[pos + 1:crc_at] + extra) != data[crc_at] | data[crc_at + 1] << 8:
                bad += 1
            elif msgid == codec.HEARTBEAT.id:
                m = codec.HEARTBEAT.decode(data[pos + 10:crc_at])
                reports.append(ContactReport(sysid, kind=m.type, status=m.system_status))
            else:
                m = codec.GLOBAL_POSITION_INT.decode(data[pos + 10:crc_at])
                reports.append(ContactReport(sysid, lat=m.lat * 1e-7, lon=m.lon * 1e-7, alt=m.alt * 1e-3,
                                             v=(m.vx * 0.01, -m.vy * 0.01, -m.vz * 0.01)))  # NED -> thesis
        pos += size
    return reports, bad


class PeerLink(asyncio.DatagramProtocol):
    def __init__(self, process, sysid: int, remote: tuple[str, int] | None):
        self.process, self.sysid = process, int(sysid)
        self.remote = remote  # udpout: where every datagram goes; None (udpin): to whoever spoke
        self.listeners: set = set()
        self.packer = codec.Packer(self.sysid, PEER_COMPID)
        self.signing = getattr(process, "signing", None)  # companion/signing.py; None or no key: unsigned
        self._signed_packer = None
        if self.signing is not None:
            self._signed_packer = self.signing.parser(self.sysid, PEER_COMPID)
            self.signing.attach_sender(self._signed_packer, PEER_LINK_ID)
        self.transport = None
        self.sent = self.received = self.heard = self.bad = 0
        self._next = 0.0  # flight time of the next send

    # ---------------------------------------------------------------- out
    def send_due(self, t: float) -> None:
        """Called with every frame's time: send our state when PEER_RATE says it is due."""
        if t < self._next:
            return
        rate = self.process.vehicle.params.values["PEER_RATE"]
        if rate <= 0.0:
            self._next = t + 1.0  # listen only; look at the rate again in a second
            return
        period = 1.0 / rate
        self._next = self._next + period if self._next + period > t else t + period
        self.send_now()

    def send_now(self) -> None:
        server = self.process.server
        parts = []
        signed = self._signed()
        for mid in (codec.HEARTBEAT, codec.GLOBAL_POSITION_INT):
            msg = server.build(mid.id)
            if msg is None:
                continue
            if signed:
                parts.append(msg.pack(self._signed_packer))
                self._signed_packer.seq = (self._signed_packer.seq + 1) % 256
            else:
                parts.append(self.packer.pack(mid, *(getattr(msg, name) for name in msg.fieldnames)))
        if not parts or self.transport is None or self.transport.is_closing():
            return
        data = b"".join(parts)
        targets = (self.remote,) if self.remote is not None else tuple(self.listeners)
        for addr in targets:
            self.transport.sendto(data, addr)
            self.sent += 1

    # ---------------------------------------------------------------- in
    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        self.received += 1
        if self.remote is None:
            self.listeners.add(addr)
        reports, bad = self._signed_reports(data) if self._signed() else reports_of(data, self.sysid)
        if bad:
            self.bad += 1
        if not reports:
            return
        process = self.process
        tick = process.tick
        t = tick.t if tick is not None else 0.0
        vehicle = process.vehicle
        for report in reports:
            vehicle.hear(t, report)
        self.heard += len(reports)

    def _signed(self) -> bool:
        return self.signing is not None and self.signing.enabled

    def _signed_reports(self, data: bytes) -> tuple[list[ContactReport], int]:
        """reports_of for a signed fleet: pymavlink's checking parser (a fresh one per datagram, which
        holds whole frames), other systems' HEARTBEAT and GLOBAL_POSITION_INT signed with the key."""
        reports, bad = [], 0
        for msg in self.signing.parser(self.sysid, PEER_COMPID).parse_buffer(data) or ():
            kind = msg.get_type()
            if kind == "BAD_DATA":
                bad += 1
            elif msg.get_srcSystem() == self.sysid or not msg.get_signed():
                continue
            elif kind == "HEARTBEAT":
                reports.append(ContactReport(msg.get_srcSystem(), kind=msg.type, status=msg.system_status))
            elif kind == "GLOBAL_POSITION_INT":
                reports.append(ContactReport(msg.get_srcSystem(), lat=msg.lat * 1e-7, lon=msg.lon * 1e-7,
                                             alt=msg.alt * 1e-3, v=(msg.vx * 0.01, -msg.vy * 0.01, -msg.vz * 0.01)))
        return reports, bad

    def error_received(self, exc) -> None:  # ICMP "port unreachable": the router is not up yet
        pass

    # ---------------------------------------------------------------- the socket
    @property
    def address(self) -> tuple[str, int]:
        return self.transport.get_extra_info("sockname")[:2]

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()


async def open_peer_link(address: str, process, sysid: int) -> PeerLink:
    """Open the peer link `address` (udpout:HOST:PORT or udpin:HOST:PORT) for `process` (anything
    with .vehicle, .server and .tick, looked up at each use) speaking as system `sysid`."""
    conn = peer_address(address)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        if conn.kind == "udpin":
            sock.bind((conn.host, conn.port))
            remote = None
        else:
            sock.bind(("0.0.0.0" if conn.host not in ("127.0.0.1", "localhost") else "127.0.0.1", 0))
            remote = (socket.gethostbyname(conn.host), conn.port)
    except OSError as exc:
        sock.close()
        reason = exc.strerror if exc.strerror else exc
        raise PeerLinkError(f"--peer {address}: cannot open: {reason}") from None
    sock.setblocking(False)
    _, link = await asyncio.get_running_loop().create_datagram_endpoint(
        lambda: PeerLink(process, sysid, remote), sock=sock)
    return link
