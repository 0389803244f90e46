"""The fleet's peer link over real sockets: `quatstack peers` (a real process) forwards datagrams
between its members with seeded loss and a delay on the flight clock; onboard processes with
`--peer` tell it their HEARTBEAT + GLOBAL_POSITION_INT and hear each other as contacts;
`quatstack up` of a fleet starts the router and wires every companion to it."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from missions.peer_router import flight_time
from vehicle_harness import Harness
from vocabulary import mavlink_codec as codec

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"}
MAV_TYPE_QUADROTOR, MAV_STATE_STANDBY = 2, 3


def wait_for(pred, timeout: float = 20.0, what: str = "condition"):
    end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < end, f"{what}: not within {timeout} s"
        time.sleep(0.02)


class Router:
    """`quatstack peers --port 0 ...` as a child process; its port from the line it prints."""

    def __init__(self, *options: str):
        self.proc = subprocess.Popen([sys.executable, "-m", "missions.cli", "peers", "--port", "0", *options],
                                     cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        first = self.proc.stdout.readline()
        found = re.match(r"peers: udp 127\.0\.0\.1:(\d+) ", first)
        assert found, first
        self.port = int(found.group(1))
        assert self.proc.stdout.readline().strip() == "ready"

    def stop(self) -> str:
        self.proc.terminate()
        out, _ = self.proc.communicate(timeout=20)
        assert self.proc.returncode == 0, out
        return out


@pytest.fixture
def router_factory():
    routers = []

    def make(*options):
        routers.append(Router(*options))
        return routers[-1]
    yield make
    for r in routers:
        if r.proc.poll() is None:
            r.stop()


def member(port: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.connect(("127.0.0.1", port))
    s.settimeout(10.0)
    return s


def position_at(packer: codec.Packer, t: float) -> bytes:
    """A GLOBAL_POSITION_INT stamped with flight time t (what a companion sends)."""
    return packer.pack(codec.GLOBAL_POSITION_INT, int(round(t * 1000)), 494179000, 28261000, 40000, 0, 0, 0, 0, 0)


def join(sockets) -> None:
    """Each socket sends one datagram, so the router knows them all; drain what that forwards."""
    for s in sockets:
        s.send(b"hello")
    for s in sockets:
        s.settimeout(0.5)
        try:
            while True:
                s.recv(2048)
        except socket.timeout:
            pass
        s.settimeout(10.0)


def test_router_forwards_to_every_other_member_not_back(router_factory):
    router = router_factory()
    a, b, c = member(router.port), member(router.port), member(router.port)
    join([a, b, c])
    a.send(b"from a")
    assert b.recv(2048) == b"from a" and c.recv(2048) == b"from a"
    c.send(b"from c")
    assert a.recv(2048) == b"from c" and b.recv(2048) == b"from c"
    a.settimeout(0.3)
    with pytest.raises(socket.timeout):  # a never gets its own datagrams back
        a.recv(2048)
    summary = router.stop()
    assert "3 member(s)" in summary and "0 lost" in summary


def test_router_loses_the_asked_fraction_for_a_seed(router_factory):
    counts = []
    for _ in range(2):  # the same seed loses the same copies
        router = router_factory("--loss", "0.3", "--seed", "11")
        a, b = member(router.port), member(router.port)
        join([a, b])
        b.settimeout(1.0)
        got = []
        for k in range(300):
            a.send(f"{k}".encode())
            if k % 50 == 49:  # a pause now and then: loopback buffers never overflow
                time.sleep(0.05)
        try:
            while True:
                got.append(int(b.recv(64)))
        except socket.timeout:
            pass
        counts.append(got)
        router.stop()
    assert counts[0] == counts[1]
    assert 0.2 < 1 - len(counts[0]) / 300 < 0.4  # seed 11: about 30 % lost
    assert counts[0] == sorted(counts[0])  # no delay, no jitter: in order


def test_router_delay_counts_on_the_flight_clock(router_factory):
    router = router_factory("--delay", "0.1")
    a, b = member(router.port), member(router.port)
    join([a, b])
    pa, pb = codec.Packer(1, 1), codec.Packer(2, 1)
    first = position_at(pa, 1.00)
    a.send(first)
    b.settimeout(0.5)
    with pytest.raises(socket.timeout):  # held: no flight time has passed, however long we wait
        b.recv(2048)
    b.send(position_at(pb, 1.05))  # the fleet's clock moves to 1.05 s: a's copy (due 1.10) still held
    with pytest.raises(socket.timeout):
        b.recv(2048)
    b.send(position_at(pb, 1.10))  # now 0.1 s of flight later: released
    b.settimeout(10.0)
    assert b.recv(2048) == first
    assert flight_time(first) == pytest.approx(1.0)


def test_onboard_processes_hear_each_other_through_the_router(router_factory, tmp_path):
    """Two onboard processes (each its own simulated vehicle and sockets) with --peer to a real
    router: each hears the other as a quadrotor contact at the other's place, with its status."""
    router = router_factory("--loss", "0.2", "--seed", "3")
    peer = f"udpout:127.0.0.1:{router.port}"
    one = Harness(tmp_path / "one", sysid=1, start_position=(0.0, 0.0, 0.0), speed=1.0, peer=peer).start()
    two = Harness(tmp_path / "two", sysid=2, start_position=(3.0, -2.0, 0.0), speed=1.0, peer=peer).start()
    try:
        def heard(h, sysid):
            c = h.call(lambda: h.vehicle.contacts.get(sysid))
            return c is not None and c.p is not None and c.kind is not None and c.status is not None
        wait_for(lambda: heard(one, 2) and heard(two, 1), what="both contacts")
        for h, o, p in ((one, two, (3.0, -2.0)), (two, one, (0.0, 0.0))):
            c = h.call(lambda: h.vehicle.contacts.get(o.sysid))
            assert c.kind == MAV_TYPE_QUADROTOR and c.status == MAV_STATE_STANDBY  # on the ground, disarmed
            own = o.call(lambda: o.vehicle.state.p)  # the other's own estimate, in our local frame
            assert c.p == pytest.approx(own, abs=0.01) and c.p[:2] == pytest.approx(p, abs=0.05)
            assert h.call(lambda: h.vehicle.contacts.get(h.sysid)) is None  # never ourselves
        link = one.process.peer
        assert link.sent > 0 and link.heard > 0 and link.bad == 0
        rate = one.call(lambda: one.vehicle.params["PEER_RATE"])
        assert rate == 10.0
    finally:
        one.stop()
        two.stop()
    assert "2 member(s)" in router.stop()


def test_peer_rate_is_on_the_flight_clock(router_factory, tmp_path):
    """PEER_RATE 5: one datagram per 0.2 s of flight, whatever the wall clock does."""
    router = router_factory()
    listener = member(router.port)
    join([listener])
    h = Harness(tmp_path / "v", sysid=4, speed=4.0, params={"PEER_RATE": 5.0},
                peer=f"udpout:127.0.0.1:{router.port}").start()
    try:
        times = []
        while len(times) < 12:
            t = flight_time(listener.recv(2048))
            if t is not None:
                times.append(t)
    finally:
        h.stop()
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert all(g == pytest.approx(0.2, abs=0.005) for g in gaps), gaps


def test_bad_peer_addresses_are_one_line_errors():
    for address, expect in (("tcp:127.0.0.1:5", "udpout:HOST:PORT"), ("udpout:127.0.0.1", "")):
        out = subprocess.run([sys.executable, "-m", "missions.cli", "companion", "--peer", address], cwd=ROOT,
                             env=ENV, capture_output=True, text=True, timeout=60)
        assert out.returncode == 2 and "--peer" in out.stderr and expect in out.stderr
        assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


FLEET = """name = "pair"
[[vehicles]]
position = [0.0, 0.0, 0.0]
[[vehicles]]
position = [3.0, -2.0, 0.0]
"""


def test_up_of_a_fleet_starts_the_router_and_wires_every_companion(tmp_path):
    """`quatstack up`'s Launch of a two-vehicle scenario: a router, and both companions on it,
    each telling its place from its own system id (a member that joins hears them)."""
    from missions.launcher import Launch
    from vocabulary.geodesy import geodetic_to_local
    path = tmp_path / "pair.toml"
    path.write_text(FLEET)
    launch = Launch(path, gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state", armband=False)
    assert launch.peers and launch.peer_port
    with launch:
        assert "the peer router" in launch.names
        listener = member(launch.peer_port)
        places = {}
        deadline = time.monotonic() + 60
        while len(places) < 2:
            assert time.monotonic() < deadline, f"heard only {sorted(places)}"
            listener.send(b"join")  # until the router knows us (it may start after our first send)
            listener.settimeout(1.0)
            try:
                data = listener.recv(2048)
            except socket.timeout:
                continue
            for frame in codec.FrameParser(()).feed(data):
                if frame.msgid == codec.GLOBAL_POSITION_INT.id:
                    m = codec.GLOBAL_POSITION_INT.decode(frame.payload)
                    places[frame.sysid] = geodetic_to_local(m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3,
                                                            launch.scenario.origin)
        assert launch.alive()
    assert places[1][:2] == pytest.approx((0.0, 0.0), abs=0.05)
    assert places[2][:2] == pytest.approx((3.0, -2.0), abs=0.05)
    assert Launch(path, gcs_port=None, api_base=None, peers=False).peer_port is None


def test_a_single_vehicle_gets_no_router():
    from missions.launcher import Launch
    launch = Launch("hover", gcs_port=None, api_base=None)
    assert not launch.peers and launch.peer_port is None


def test_a_datagram_gives_the_other_systems_reports_and_counts_bad_frames():
    from companion.peer_link import reports_of
    other, own, v1 = codec.Packer(7, 1), codec.Packer(3, 1), bytes([codec.MAGIC_V1, 0, 0, 3, 1, 0, 0, 0])
    good = (other.pack(codec.HEARTBEAT, 2, 12, 129, 0, 6, 3)  # MAV_STATE_EMERGENCY: a faulty peer
            + own.pack(codec.HEARTBEAT, 2, 12, 129, 0, 4, 3)  # our own echo
            + other.pack(codec.COMMAND_ACK, 400, 0, 0, 0, 0, 0)  # not read
            + v1
            + other.pack(codec.GLOBAL_POSITION_INT, 1500, 494179000, 28261000, 41500, 1500, 100, -200, 50, 0))
    reports, bad = reports_of(good, own_sysid=3)
    assert bad == 0 and [r.sysid for r in reports] == [7, 7]
    assert (reports[0].kind, reports[0].status) == (MAV_TYPE_QUADROTOR, 6)
    assert (reports[1].lat, reports[1].lon, reports[1].alt) == pytest.approx((49.4179, 2.8261, 41.5))
    assert reports[1].v == pytest.approx((1.0, 2.0, -0.5))  # NED cm/s -> thesis m/s (north, west, up)
    broken = bytearray(good)
    broken[12] ^= 0xFF  # inside the first frame's payload: its CRC fails
    reports, bad = reports_of(bytes(broken), own_sysid=3)
    assert bad == 1 and [r.status for r in reports if r.kind is not None] == []
    assert reports_of(good[:-3], own_sysid=3)[1] == 1  # cut short: the last frame is bad
    assert reports_of(b"not mavlink", own_sysid=3) == ([], 1)
