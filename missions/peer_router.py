"""`quatstack peers`: the fleet's peer link in SITL, a UDP router that plays a radio.

    router = PeerRouter(loss=0.2, delay=0.1, jitter=0.02, seed=1)
    transport, _ = await loop.create_datagram_endpoint(lambda: router, local_addr=("127.0.0.1", 14600))
    router.members, router.stats()

Every companion started with `--peer udpout:HOST:PORT` sends its datagrams here; each datagram is
forwarded, whole and unchanged, to every *other* address that has sent one (a member: the first
datagram makes a sender one).  On the way each copy, per receiver, is lost with probability `loss`
and otherwise held for `delay` + U(-`jitter`, `jitter`) seconds, never below 0 (copies may so
overtake each other, as on a radio; the in-process peer channel's law, missions/peer_channel.py),
all drawn from one random.Random(seed).

Which clock the delay is on (`clock`):
- "flight" (default): the fleet's flight clock, the largest `time_boot_ms` of the GLOBAL_POSITION_INT
  seen so far (the companions stamp it with their frame time, the simulator's in lockstep).  A
  lockstep fleet runs at whatever speed the machine allows, so a delay in wall time would mean a
  different delay in flight for every speed; on the flight clock 0.1 s is 0.1 s of flight.  A held
  copy leaves with the first datagram that moves the clock past its due time (to a resolution of
  one peer report: 1 / (PEER_RATE x members) s).
- "wall": wall-clock seconds (a free-running, real-time fleet: `quatstack up --realtime`).
Without delay and jitter a copy leaves at once on either clock.

Nothing in a datagram is checked beyond finding its GLOBAL_POSITION_INT's time: the router carries
any MAVLink (a GCS could join the same way).
"""

from __future__ import annotations

import asyncio
import heapq
import random
import struct

MAGIC_V2 = 0xFD
MSGID_GLOBAL_POSITION_INT = 33
CLOCKS = ("flight", "wall")


def flight_time(data: bytes) -> float | None:
    """The time_boot_ms (s) of the first MAVLink 2 GLOBAL_POSITION_INT in a datagram, if any.
    Frames are walked by their length bytes; no CRC check (the receivers check)."""
    pos, end = 0, len(data)
    while pos + 12 <= end and data[pos] == MAGIC_V2:
        n = data[pos + 1]
        msgid = data[pos + 7] | data[pos + 8] << 8 | data[pos + 9] << 16
        if msgid == MSGID_GLOBAL_POSITION_INT and n >= 1:
            payload = data[pos + 10:pos + 10 + min(n, 4)].ljust(4, b"\0")  # trailing zeros may be cut
            return struct.unpack("<I", payload)[0] * 1e-3
        pos += 12 + n + (13 if data[pos + 2] & 1 else 0)
    return None


class PeerRouter(asyncio.DatagramProtocol):
    def __init__(self, loss: float = 0.0, delay: float = 0.0, jitter: float = 0.0, seed: int = 0,
                 clock: str = "flight"):
        if not 0.0 <= loss <= 1.0:
            raise ValueError(f"loss {loss:g} is not a fraction 0..1")
        if delay < 0.0 or jitter < 0.0:
            raise ValueError(f"delay {delay:g} s / jitter {jitter:g} s must not be negative")
        if clock not in CLOCKS:
            raise ValueError(f"clock {clock!r} is not one of {', '.join(CLOCKS)}")
        self.loss, self.delay, self.jitter, self.clock = float(loss), float(delay), float(jitter), clock
        self.rng = random.Random(seed)
        self.members: dict = {}  # address -> datagrams received from it, in order of first datagram
        self.transport = None
        self.now = 0.0  # the flight clock: the latest time_boot_ms seen, s
        self._held: list = []  # heap of (due on the flight clock, order, data, address)
        self._order = 0
        self.received = self.forwarded = self.lost = 0

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        self.received += 1
        self.members[addr] = self.members.get(addr, 0) + 1
        flight = self.clock == "flight"
        if flight:
            t = flight_time(data)
            if t is not None and t > self.now:
                self.now = t
        rng, loss, delay, jitter = self.rng, self.loss, self.delay, self.jitter
        for other in self.members:
            if other == addr:
                continue
            if loss and rng.random() < loss:
                self.lost += 1
                continue
            wait = delay + rng.uniform(-jitter, jitter) if jitter else delay
            if wait <= 0.0:
                self._send(data, other)
            elif flight:
                heapq.heappush(self._held, (self.now + wait, self._order, data, other))
                self._order += 1
            else:
                asyncio.get_running_loop().call_later(wait, self._send, data, other)
        if flight:
            held = self._held
            while held and held[0][0] <= self.now:
                _, _, late, to = heapq.heappop(held)
                self._send(late, to)

    def _send(self, data: bytes, addr) -> None:
        if self.transport is not None and not self.transport.is_closing():
            self.transport.sendto(data, addr)
            self.forwarded += 1

    def error_received(self, exc) -> None:  # a member went away (ICMP port unreachable)
        pass

    @property
    def held(self) -> int:
        return len(self._held)

    def stats(self) -> dict:
        return {"members": len(self.members), "received": self.received, "forwarded": self.forwarded,
                "lost": self.lost, "held": self.held, "flight_clock": self.now}

    def summary(self) -> str:
        copies = self.forwarded + self.lost + self.held
        share = f" ({100.0 * self.lost / copies:.1f} % of {copies} copies)" if copies else ""
        return (f"peers: {len(self.members)} member(s), {self.received} datagrams in, {self.forwarded} forwarded, "
                f"{self.lost} lost{share}, {self.held} still held")


async def open_router(host: str, port: int, **settings) -> tuple[PeerRouter, tuple[str, int]]:
    """Bind a PeerRouter on host:port (0: any free port); OSError with the system's reason."""
    router = PeerRouter(**settings)
    transport, _ = await asyncio.get_running_loop().create_datagram_endpoint(lambda: router, local_addr=(host, port))
    return router, transport.get_extra_info("sockname")[:2]
