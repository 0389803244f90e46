"""The companion's armband input: a UDP socket where each datagram is one armband sample.

    link = await open_armband_link("udpin:127.0.0.1:14650", lambda: process.vehicle)
    link.address            # (host, port) bound
    link.received, link.fed, link.rejected, link.stale, link.waiting   # counters
    link.close()

Each datagram is one JSON record (companion/armband.py, docs/GESTURES.md "Data format"), as the
thesis's armband program sent its output to the vehicle over Wi-Fi.  A good one is completed by
ArmbandAttitude (raw IMU -> q; parameters ARM_*) and fed to the vehicle as the "armband" stream
at the event loop's clock, `vehicle.feed("armband", loop.time(), sample)`: the link clock the
onboard tick runs its input timeouts on (GST_TIMEOUT for the GESTURE mode).

Never raising: a bad datagram is counted in `rejected` and told once to the ground stations (a
WARNING STATUSTEXT with its reason); a sample older than the last one fed (UDP reorders) by
less than NEW_STREAM_GAP is dropped (`stale`); one older by more starts a new stream (a sender
restarted).  Raw-IMU samples before the attitude filter has aligned are counted in `waiting`.
The vehicle is asked for at each datagram (a callable), so a companion restart's new vehicle is
the one fed.
"""

from __future__ import annotations

import asyncio
import socket

from companion.armband import STREAM, ArmbandAttitude, decode_datagram
from companion.reports import Severity
from vocabulary.connections import ConnectionStringError, parse_connection

NEW_STREAM_GAP = 1.0  # s: a sample this much older than the last one is a new stream, not a late one


class ArmbandLinkError(ValueError):
    """A bad --armband address, or one that cannot be bound; one line."""


def armband_address(text: str) -> tuple[str, int]:
    """(host, port) of an armband listening address `udpin:HOST:PORT` (pymavlink grammar; udp: too)."""
    try:
        conn = parse_connection(text, supported=("udpin",), instead="udpin:HOST:PORT (the companion listens)")
    except ConnectionStringError as exc:
        raise ArmbandLinkError(f"--armband {exc}") from None
    return conn.host, conn.port


class ArmbandLink(asyncio.DatagramProtocol):
    def __init__(self, vehicle):
        self._vehicle = vehicle if callable(vehicle) else (lambda: vehicle)
        self._attitude: tuple | None = None  # (vehicle, its ArmbandAttitude): a restart's new vehicle gets its own
        self.transport = None
        self.received = self.fed = self.rejected = self.stale = self.waiting = 0
        self.last_error: str | None = None
        self._last_t: float | None = None

    # ---------------------------------------------------------------- asyncio
    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        self.received += 1
        vehicle = self._vehicle()
        try:
            sample = decode_datagram(data)
        except ValueError as exc:
            self._reject(vehicle, str(exc))
            return
        last = self._last_t
        if last is not None and sample.t <= last and last - sample.t < NEW_STREAM_GAP:
            self.stale += 1
            return
        if self._attitude is None or self._attitude[0] is not vehicle:
            self._attitude = (vehicle, ArmbandAttitude(vehicle.params))  # reads ARM_* live
        sample = self._attitude[1].fill(sample)
        self._last_t = None if sample is None else sample.t
        if sample is None:
            self.waiting += 1
            return
        vehicle.feed(STREAM, asyncio.get_running_loop().time(), sample)
        self.fed += 1

    def error_received(self, exc) -> None:  # an ICMP error of some earlier send: nothing to do
        pass

    def _reject(self, vehicle, reason: str) -> None:
        self.rejected += 1
        self.last_error = reason
        if self.rejected == 1:
            vehicle.ctx.text(Severity.WARNING, f"Armband: bad datagram ignored: {reason[:120]}")

    # ---------------------------------------------------------------- the socket
    @property
    def address(self) -> tuple[str, int]:
        return self.transport.get_extra_info("sockname")[:2]

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()


async def open_armband_link(address: str, vehicle) -> ArmbandLink:
    """Listen for armband datagrams on `address` (udpin:HOST:PORT, port 0: any free port) and feed
    `vehicle` (a Vehicle, or a callable returning the current one)."""
    host, port = armband_address(address)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as exc:  # bound here, not by asyncio, for the system's own reason ("Address already in use")
        sock.close()
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise ArmbandLinkError(f"--armband {address}: cannot listen: {reason}") from None
    _, link = await asyncio.get_running_loop().create_datagram_endpoint(lambda: ArmbandLink(vehicle), sock=sock)
    return link
