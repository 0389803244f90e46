"""The sitl firmware bridge against a stand-in PX4-API simulator written here with pymavlink.

The stand-in listens on a free loopback TCP port (or UDP), waits for the bridge's HEARTBEAT as
a PX4 simulator does, plays a script of HIL_SENSOR / HIL_GPS / HIL_STATE_QUATERNION / ODOMETRY
messages and reads the HIL_ACTUATOR_CONTROLS that answer them.  Also: frame conversion round
trips and the bridge factory.
"""

from __future__ import annotations

import asyncio
import math
import os
import socket
import threading
import time

os.environ["MAVLINK20"] = "1"
import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from firmware_bridge import BridgeError, make_bridge  # noqa: E402
from firmware_bridge.frames import quat_from_ned, quat_to_ned, rotate, vec_from_ned, vec_to_ned  # noqa: E402
from firmware_bridge.sitl import SitlBridge  # noqa: E402
from vocabulary.geodesy import local_to_geodetic  # noqa: E402

ORIGIN = (49.4179, 2.8261, 40.0)
ALL_FIELDS = 0x1FFF
IMU_FIELDS = 0b111111
T0 = 1_000_000  # us


# ---- a stand-in PX4-API simulator ------------------------------------------------------------

class Link:
    """Blocking MAVLink over one socket: what the stand-in simulator's script uses."""

    def __init__(self, sock, peer=None):
        self.sock, self.peer = sock, peer
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=51)
        self.mav.robust_parsing = True
        self.pending: list = []
        self.log: list = []  # every message the bridge sent, in order

    def send(self, *msgs):
        data = b"".join(m.pack(self.mav) for m in msgs)
        if self.peer is None:
            self.sock.sendall(data)
        else:
            self.sock.sendto(data, self.peer)

    def recv(self, timeout=5.0):
        """The next message from the bridge, or None at timeout / end of stream."""
        deadline = time.monotonic() + timeout
        while not self.pending:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                if self.peer is None:
                    data = self.sock.recv(65536)
                else:
                    data, addr = self.sock.recvfrom(65536)
                    self.peer = addr
            except (TimeoutError, socket.timeout):
                return None
            if not data:
                return None
            self.pending.extend(m for m in (self.mav.parse_buffer(data) or []) if m.get_type() != "BAD_DATA")
        msg = self.pending.pop(0)
        self.log.append(msg)
        return msg

    def recv_type(self, name, timeout=5.0):
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            msg = self.recv(left)
            if msg is None:
                return None
            if msg.get_type() == name:
                return msg
        return None


class StandInSimulator(threading.Thread):
    """Runs script(link) in a thread on a TCP server socket (or UDP with udp=True)."""

    def __init__(self, script, udp=False, port=0, wait_heartbeat=True):
        super().__init__(daemon=True)
        self.script, self.udp, self.wait_heartbeat = script, udp, wait_heartbeat
        kind = socket.SOCK_DGRAM if udp else socket.SOCK_STREAM
        self.server = socket.socket(socket.AF_INET, kind)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(("127.0.0.1", port))
        if not udp:
            self.server.listen(1)
        self.port = self.server.getsockname()[1]
        self.error: BaseException | None = None
        self.result = None
        self.link: Link | None = None

    def run(self):
        conn = None
        try:
            if self.udp:
                self.link = Link(self.server, peer=("0.0.0.0", 0))
            else:
                self.server.settimeout(10.0)
                conn, _ = self.server.accept()
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self.link = Link(conn)
            if self.wait_heartbeat:
                assert self.link.recv_type("HEARTBEAT") is not None, "no HEARTBEAT from the bridge"
            self.result = self.script(self.link)
        except BaseException as e:  # reported by finish()
            self.error = e
        finally:
            if conn is not None:
                conn.close()
            self.server.close()

    def finish(self):
        self.join(10.0)
        assert not self.is_alive(), "stand-in simulator did not finish"
        if self.error is not None:
            raise self.error
        return self.result


def hil_sensor(time_usec, acc=(0.5, -0.25, -9.81), gyro=(0.1, 0.2, 0.3), mag=(0.2, 0.05, 0.42),
               baro=(1013.25, 12.5, 21.0), fields=ALL_FIELDS, imu_id=0):
    return mavlink.MAVLink_hil_sensor_message(time_usec, *acc, *gyro, *mag, baro[0], 0.0, baro[1], baro[2],
                                              fields, imu_id)


def lockstep(link, steps):
    """Each step: send its messages, then wait for the one HIL_ACTUATOR_CONTROLS answering it."""
    answers = []
    for msgs in steps:
        link.send(*msgs)
        answer = link.recv_type("HIL_ACTUATOR_CONTROLS")
        assert answer is not None, f"no actuator answer at step {len(answers)}"
        answers.append(answer)
    extra = link.recv_type("HIL_ACTUATOR_CONTROLS", timeout=0.2)
    assert extra is None, "an actuator message that answered no frame"
    return answers


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 20.0))


async def fly(port, n_frames, commands=(0.1, 0.2, 0.3, 0.4), armed=True, **options):
    """Connect a bridge, answer n_frames frames, return them."""
    options.setdefault("connect_timeout", 5.0)
    options.setdefault("frame_timeout", 5.0)
    frames = []
    async with SitlBridge(f"tcp:127.0.0.1:{port}", **options) as bridge:
        for _ in range(n_frames):
            frames.append(await bridge.next_frame())
            await bridge.send_motors(commands, armed)
    return frames


# ---- frames.py -----------------------------------------------------------------------------

finite = st.floats(-1e3, 1e3, allow_nan=False)
vectors = st.tuples(finite, finite, finite)
quats = st.tuples(finite, finite, finite, finite).filter(lambda q: sum(x * x for x in q) > 1e-3).map(
    lambda q: tuple(x / math.sqrt(sum(y * y for y in q)) for x in q))


@given(vectors)
def test_vector_round_trip(v):
    assert vec_from_ned(vec_to_ned(v)) == v


@given(quats)
def test_quaternion_round_trip(q):
    assert quat_from_ned(quat_to_ned(q)) == q


@settings(max_examples=200)
@given(quats, vectors)
def test_conversion_commutes_with_rotation(q, v):
    # one physical vector: rotate in the thesis frames then convert == convert then rotate in NED/FRD
    a = vec_to_ned(rotate(q, v))
    b = rotate(quat_to_ned(q), vec_to_ned(v))
    assert a == pytest.approx(b, abs=1e-9)


def test_named_frames():
    # Nose west (thesis yaw +90 about z up) is heading 270 deg in NED (yaw -90 about z down).
    c = math.sqrt(0.5)
    assert quat_to_ned((c, 0.0, 0.0, c)) == pytest.approx((c, 0.0, 0.0, -c))
    assert rotate((c, 0.0, 0.0, c), (1.0, 0.0, 0.0)) == pytest.approx((0.0, 1.0, 0.0))
    assert vec_to_ned((0.0, 0.0, 9.81)) == (0.0, -0.0, -9.81)  # specific force at rest


# ---- the factory (connection strings: tests/test_connections.py) ---------------------------

def test_make_bridge():
    assert isinstance(make_bridge("sitl", "tcp:127.0.0.1:4560", px4_order=(2, 0, 3, 1)), SitlBridge)
    cases = [
        (("betaflight", "tcp:127.0.0.1:4560"), {}, "unknown firmware bridge 'betaflight'"),
        (("sitl", "tcp:127.0.0.1"), {}, "'tcp:127.0.0.1'"),
        (("px4", "nonsense"), {}, "'nonsense'"),
        (("sitl", "tcp:127.0.0.1:4560"), {"airframe": object()}, "unknown option 'airframe'"),
        (("sitl", "tcpin:0.0.0.0:4560"), {}, "use tcp:HOST:PORT"),
        (("sitl", "/dev/ttyUSB0"), {}, "use tcp:HOST:PORT"),
        (("sitl", "tcp:127.0.0.1:4560"), {"px4_order": (0, 1, 1, 3)}, "not a permutation"),
        (("sitl", "tcp:127.0.0.1:4560"), {"sysid": 0}, "out of range"),
        (("sitl", "tcp:127.0.0.1:4560"), {"sysid": "one"}, "not numbers"),
        (("sitl", "tcp:127.0.0.1:4560"), {"origin": (49.0, 2.0)}, "not (lat deg"),
        (("sitl", "tcp:127.0.0.1:4560"), {"px4_order": "abc"}, "not a sequence"),
    ]
    for args, options, why in cases:
        with pytest.raises(BridgeError, match=why.replace("(", r"\(")):
            make_bridge(*args, **options)


# ---- the bridge against the stand-in ---------------------------------------------------------

def test_heartbeat_first_then_ground_truth_request_then_periodic_heartbeats():
    def script(link):
        first = link.log[0]
        command = link.recv_type("COMMAND_LONG", timeout=2.0)
        time.sleep(0.35)  # the bridge keeps beating while the simulator is silent
        while link.recv(timeout=0.05) is not None:
            pass
        beats = [m for m in link.log if m.get_type() == "HEARTBEAT"]
        answers = lockstep(link, [[hil_sensor(T0)]])
        return first, command, beats, answers

    sim = StandInSimulator(script)
    sim.start()
    run(fly(sim.port, 1, request_ground_truth=True, heartbeat_period=0.05, sysid=7, compid=1))
    first, command, beats, _ = sim.finish()
    assert first.get_type() == "HEARTBEAT"
    assert (first.type, first.autopilot, first.get_srcSystem()) == (
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 7)
    assert first.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED == 0
    assert command.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL == 511
    assert (command.param1, command.param2) == (115, 5000)
    assert len(beats) >= 4


def test_sensor_conversions_and_attachments():
    q_thesis = (0.9, 0.1, -0.2, 0.3)
    n = math.sqrt(sum(x * x for x in q_thesis))
    q_thesis = tuple(x / n for x in q_thesis)
    lat, lon, alt = local_to_geodetic((3.0, -4.0, 5.0), ORIGIN)
    c = math.sqrt(0.5)
    gps = mavlink.MAVLink_hil_gps_message(T0, 3, round(49.4179e7), round(2.8261e7), 40500, 150, 65535,
                                          130, 120, -50, 30, 65535, 12, 0, 0)
    truth = mavlink.MAVLink_hil_state_quaternion_message(
        T0, quat_to_ned(q_thesis), 0.1, 0.2, 0.3, round(lat * 1e7), round(lon * 1e7), round(alt * 1e3),
        100, 200, -300, 0, 0, 0, 0, -1000)
    nan4 = [math.nan] * 21
    odometry_body = mavlink.MAVLink_odometry_message(
        T0, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, 1.0, 2.0, -3.0, (c, 0.0, 0.0, c),
        2.0, 0.0, 0.0, 0.01, 0.02, 0.03, nan4, nan4, 0, mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100)
    odometry_local = mavlink.MAVLink_odometry_message(
        T0, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED, 1.0, 2.0, -3.0, (1.0, 0.0, 0.0, 0.0),
        1.0, 2.0, 3.0, math.nan, math.nan, math.nan, nan4, nan4, 0, mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100)
    odometry_enu = mavlink.MAVLink_odometry_message(
        T0, mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_FRAME_LOCAL_ENU, 1.0, 2.0, 3.0, (1.0, 0.0, 0.0, 0.0),
        1.0, 2.0, 3.0, 0, 0, 0, nan4, nan4, 0, mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100)
    steps = [
        [gps, truth, odometry_body, hil_sensor(T0)],
        [hil_sensor(T0 + 4000, acc=(0.0, 0.0, -9.0), fields=IMU_FIELDS)],
        [odometry_local, hil_sensor(T0 + 8000, acc=(7.0, 7.0, 7.0), gyro=(7.0, 7.0, 7.0), fields=0)],
        [odometry_enu, hil_sensor(T0 + 12000, imu_id=1), hil_sensor(T0 + 12000)],
    ]
    sim = StandInSimulator(lambda link: lockstep(link, steps))
    sim.start()
    bridge_stats = {}

    async def go():
        frames = []
        async with SitlBridge(f"tcp:127.0.0.1:{sim.port}", origin=ORIGIN, connect_timeout=5) as bridge:
            for _ in steps:
                frames.append(await bridge.next_frame())
                await bridge.send_motors((0.5,) * 4, True)
            bridge_stats.update(bridge.stats)
        return frames

    f0, f1, f2, f3 = run(go())
    sim.finish()
    approx = lambda v: pytest.approx(v, rel=1e-6, abs=1e-6)  # noqa: E731  float32 on the wire
    assert f0.t == pytest.approx(1.0) and f1.t == pytest.approx(1.004)
    assert f0.accel == approx((0.5, 0.25, 9.81))  # FRD specific force -> FLU, +g up at rest
    assert f0.gyro == approx((0.1, -0.2, -0.3))
    assert f0.mag == approx((0.2, -0.05, -0.42))
    assert (f0.pressure, f0.baro_alt, f0.temperature) == approx((1013.25, 12.5, 21.0))
    # GPS
    assert (f0.gps.lat, f0.gps.lon, f0.gps.alt) == approx((49.4179, 2.8261, 40.5))
    assert f0.gps.v == approx((1.2, 0.5, -0.3))
    assert (f0.gps.eph, f0.gps.epv, f0.gps.fix_type, f0.gps.satellites) == (1.5, math.inf, 3, 12)
    # ground truth: local metres about the origin, q/w in the thesis frame
    assert f0.truth.p == pytest.approx((3.0, -4.0, 5.0), abs=0.02)  # degE7 is ~1 cm
    assert f0.truth.v == approx((1.0, -2.0, 3.0))
    assert f0.truth.q == approx(q_thesis)
    assert f0.truth.w == approx((0.1, -0.2, -0.3))
    # mocap: nose east (NED heading 90 deg), 2 m/s forward in the body -> 2 m/s east = -y (west)
    assert f0.mocap.p == approx((1.0, -2.0, 3.0))
    assert f0.mocap.q == approx((c, 0.0, 0.0, -c))
    assert f0.mocap.v == pytest.approx((0.0, -2.0, 0.0), abs=1e-6)
    assert f0.mocap.w == approx((0.01, -0.02, -0.03))
    # frame 1: IMU only; nothing new attached
    assert f1.accel == approx((0.0, 0.0, 9.0))
    assert f1.mag is None and f1.pressure is None and f1.temperature is None
    assert f1.gps is None and f1.truth is None and f1.mocap is None
    # frame 2: no group updated -> accel and gyro keep their last values; local-NED velocity
    assert f2.accel == f1.accel and f2.gyro == f1.gyro
    assert f2.mocap.v == approx((1.0, -2.0, -3.0)) and f2.mocap.w is None
    # frame 3: the ENU odometry is not read, the second IMU makes no frame
    assert f3.mocap is None and f3.t == pytest.approx(1.012)
    assert bridge_stats["ignored_odometry"] == 1 and bridge_stats["frames"] == 4


def test_origin_defaults_to_first_ground_truth():
    def truth(lat_e7, alt_mm, time_usec):
        return mavlink.MAVLink_hil_state_quaternion_message(
            time_usec, (1.0, 0.0, 0.0, 0.0), 0, 0, 0, lat_e7, 28261000, alt_mm, 0, 0, 0, 0, 0, 0, 0, 0)
    steps = [[truth(494179000, 40000, T0), hil_sensor(T0)],
             [truth(494179000 + 100, 42000, T0 + 4000), hil_sensor(T0 + 4000)]]
    sim = StandInSimulator(lambda link: lockstep(link, steps))
    sim.start()
    f0, f1 = run(fly(sim.port, 2))
    sim.finish()
    assert f0.truth.p == pytest.approx((0.0, 0.0, 0.0))
    assert f1.truth.p == pytest.approx((1.113, 0.0, 2.0), abs=1e-3)


def test_motor_order_mapping_and_clipping():
    steps = [[hil_sensor(T0 + 4000 * k)] for k in range(2)]
    sim = StandInSimulator(lambda link: lockstep(link, steps))
    sim.start()

    async def go():
        async with SitlBridge(f"tcp:127.0.0.1:{sim.port}", px4_order=(2, 0, 3, 1), connect_timeout=5) as b:
            await b.next_frame()
            await b.send_motors((0.1, 0.2, 0.3, 0.4), True)  # airframe rotor order
            await b.next_frame()
            await b.send_motors((1.5, -0.2, math.nan, 0.5), True)

    run(go())
    a0, a1 = sim.finish()
    # PX4 output k drives rotor px4_order[k]: controls[k] = commands[px4_order[k]]
    assert list(a0.controls[:4]) == pytest.approx([0.3, 0.1, 0.4, 0.2])
    assert list(a1.controls[:4]) == [0.0, 1.0, 0.5, 0.0]  # nan -> 0, 1.5 -> 1, -0.2 -> 0
    assert list(a0.controls[4:]) == [0.0] * 12


def test_lockstep_alternation_echoes_time():
    n = 200
    times = [T0 + 4000 * k for k in range(n)]
    sim = StandInSimulator(lambda link: lockstep(link, [[hil_sensor(t)] for t in times]))
    sim.start()
    frames = run(fly(sim.port, n))
    answers = sim.finish()
    assert [a.time_usec for a in answers] == times
    assert [f.t for f in frames] == pytest.approx([t * 1e-6 for t in times])
    assert all(a.flags == 1 and a.mode == 1 | 128 for a in answers)


def test_disarmed_sends_zeros():
    sim = StandInSimulator(lambda link: lockstep(link, [[hil_sensor(T0)]]))
    sim.start()
    run(fly(sim.port, 1, commands=(0.7,) * 4, armed=False))
    (answer,) = sim.finish()
    assert list(answer.controls) == [0.0] * 16
    assert answer.mode == 1 and answer.flags == 1  # PX4: custom flag always, armed flag off


def test_one_answer_per_frame_is_enforced():
    sim = StandInSimulator(lambda link: lockstep(link, [[hil_sensor(T0)]]))
    sim.start()

    async def go():
        async with SitlBridge(f"tcp:127.0.0.1:{sim.port}", connect_timeout=5) as bridge:
            with pytest.raises(BridgeError, match="before the first frame"):
                await bridge.send_motors((0.5,) * 4, True)
            await bridge.next_frame()
            with pytest.raises(BridgeError, match="4 rotors"):
                await bridge.send_motors((0.5,) * 3, True)
            await bridge.send_motors((0.5,) * 4, True)
            with pytest.raises(BridgeError, match="already answered"):
                await bridge.send_motors((0.5,) * 4, True)
            with pytest.raises(BridgeError, match="use send_motors"):
                await bridge.send_attitude((1.0, 0.0, 0.0, 0.0), 0.5, True)

    run(go())
    sim.finish()


def test_connect_retries_until_the_simulator_is_up():
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    started = {}

    def late_start():
        time.sleep(0.4)
        started["sim"] = StandInSimulator(lambda link: lockstep(link, [[hil_sensor(T0)]]), port=port)
        started["sim"].start()

    starter = threading.Thread(target=late_start, daemon=True)
    starter.start()
    (frame,) = run(fly(port, 1))
    starter.join(5.0)
    started["sim"].finish()
    assert frame.t == pytest.approx(1.0)


def test_connect_timeout_is_a_clear_error():
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    t = time.monotonic()
    with pytest.raises(BridgeError, match=f"tcp:127.0.0.1:{port}.*within 0.3 s"):
        run(fly(port, 1, connect_timeout=0.3))
    assert time.monotonic() - t < 3.0


def test_silent_simulator_times_out_and_closed_link_is_reported():
    sim = StandInSimulator(lambda link: time.sleep(1.0))
    sim.start()
    with pytest.raises(BridgeError, match="no HIL_SENSOR .* for 0.3 s"):
        run(fly(sim.port, 1, frame_timeout=0.3))
    sim.finish()

    def one_then_close(link):
        link.send(hil_sensor(T0))
        link.recv_type("HIL_ACTUATOR_CONTROLS")

    sim = StandInSimulator(one_then_close)
    sim.start()

    async def go():
        async with SitlBridge(f"tcp:127.0.0.1:{sim.port}", connect_timeout=5, frame_timeout=5) as bridge:
            await bridge.next_frame()
            await bridge.send_motors((0.5,) * 4, True)
            with pytest.raises(BridgeError, match="closed the connection"):
                await bridge.next_frame()

    run(go())
    sim.finish()


def test_udpout_and_udpin():
    sim = StandInSimulator(lambda link: lockstep(link, [[hil_sensor(T0 + 4000 * k)] for k in range(5)]), udp=True)
    sim.start()

    async def go(connection):
        async with SitlBridge(connection, connect_timeout=5, frame_timeout=5) as bridge:
            ts = []
            for _ in range(5):
                ts.append((await bridge.next_frame()).t)
                await bridge.send_motors((0.5,) * 4, True)
            return ts

    assert run(go(f"udpout:127.0.0.1:{sim.port}")) == pytest.approx([1.0, 1.004, 1.008, 1.012, 1.016])
    assert len(sim.finish()) == 5

    # udpin: the bridge binds and the simulator speaks first, as in PX4's UDP mode
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()

    def simulator_speaks_first(link):
        link.peer = ("127.0.0.1", port)
        hello = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID,
                                                  0, 0, 0, 3)
        for _ in range(100):
            link.send(hello)
            if link.recv_type("HEARTBEAT", timeout=0.05) is not None:
                return lockstep(link, [[hil_sensor(T0 + 4000 * k)] for k in range(5)])
        raise AssertionError("the bridge never answered on UDP")

    sim = StandInSimulator(simulator_speaks_first, udp=True, wait_heartbeat=False)
    sim.start()
    assert run(go(f"udpin:127.0.0.1:{port}")) == pytest.approx([1.0, 1.004, 1.008, 1.012, 1.016])
    assert len(sim.finish()) == 5


# ---- a companion behind a real-time simulator -------------------------------------------------

def test_a_companion_behind_answers_only_the_newest_frame_of_a_backlog(tmp_path):
    """A real-time simulator does not wait: a companion whose loop stalled reads the frames queued
    meanwhile in one go. Each stale one feeds the estimator; only the newest is ticked and answered
    (answering all in turn flies on old states, and a loop slower than its period never catches up:
    the soak's traced vehicle oscillated and flipped that way)."""
    from companion.process import OnboardProcess
    from missions.runner import vehicle_model
    from sitl.airframe import load_airframe

    backlog = [T0 + 4000 * k for k in range(1, 26)]  # 100 ms of frames written while the loop stalled

    def script(link):
        link.send(hil_sensor(T0))
        first = link.recv_type("HIL_ACTUATOR_CONTROLS")
        link.send(*[hil_sensor(t) for t in backlog])  # one write: what the stalled loop reads at once
        answers = [first]
        while (answer := link.recv_type("HIL_ACTUATOR_CONTROLS", timeout=1.0)) is not None:
            answers.append(answer)
        return [a.time_usec for a in answers if a is not None]

    sim = StandInSimulator(script)
    sim.start()
    airframe = load_airframe("thesis_quad")
    bridge = SitlBridge(f"tcp:127.0.0.1:{sim.port}", px4_order=airframe.px4_order(), connect_timeout=5.0,
                        frame_timeout=5.0)
    process = OnboardProcess(vehicle_model(airframe), bridge, ["udpin:127.0.0.1:0"], state_dir=tmp_path)
    answered = []

    async def go():
        await process.start()
        try:
            await process.fly(on_tick=lambda frame, vehicle, onboard: answered.append(round(frame.t * 1e6)))
        except BridgeError:
            pass  # the stand-in closed the link: the end of its script

    run(go())
    assert sim.finish() == [T0, backlog[-1]]  # the newest frame answered, none of the stale ones
    assert answered == [T0, backlog[-1]]
    assert process.tick.ticks == 1 + len(backlog)  # every frame's samples went to the estimator
