"""The ground-station client (`missions.gcs_client`, `missions.gcs_mavsdk`, `quatstack gcs`)
against a minimal MAVLink vehicle written here: real pymavlink on real loopback UDP sockets.

`Responder` implements exactly the vehicle side of the handshakes the client uses (mission
upload / download / clear, COMMAND_LONG / COMMAND_INT with COMMAND_ACK, the PARAM protocol,
REQUEST_MESSAGE for AUTOPILOT_VERSION as MAVSDK asks) and, for `fly`, a scripted flight that
reports each item as reached.  Its parameter encoding and mode decoding are written again
here, not imported from the client, so that one bug cannot hide in both.
"""

import math
import os
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from pymavlink.generator.mavcrc import x25crc  # noqa: E402

from missions import gcs_cli  # noqa: E402
from missions.gcs_client import (  # noqa: E402
    CommandRejected, GcsClient, GcsError, GcsTimeout, MissionRejected, check_connection,
    decode_param_bytes, encode_param_value, parse_mode,
)
from missions.mission_files import PlanItem, make_item, parse_plan, read_mission, renumber  # noqa: E402
from mavsdk_session import run_session  # noqa: E402

mavlink = mavutil.mavlink
ROOT = Path(__file__).resolve().parents[1]
HOME = (47.3977419, 8.5455938, 488.0)  # lat, lon, alt AMSL of the responder's home
PX4_MAIN_AUTO, PX4_SUB_MISSION = 4, 4


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bytewise_float(value: int, param_type: int) -> bytes:
    """The 4 bytes of PARAM_VALUE.param_value for an integer parameter, PX4 style."""
    fmt = {mavlink.MAV_PARAM_TYPE_INT32: "<i", mavlink.MAV_PARAM_TYPE_UINT8: "<B"}[param_type]
    return struct.pack(fmt, value).ljust(4, b"\0")


class Responder(threading.Thread):
    """A minimal vehicle: system 1, component 1, PX4 autopilot, on udpout to the client's port.

    mission_result / reject_at: answer item `reject_at` with MISSION_ACK(mission_result).
    silent: send only HEARTBEATs (a vehicle that never answers).
    ignore_first: number of MISSION_COUNT / COMMAND_LONG messages to drop before answering.
    command_results: {MAV_CMD: MAV_RESULT} instead of ACCEPTED; statustext: sent before a denial.
    legacy_requests: request items with MISSION_REQUEST instead of MISSION_REQUEST_INT.
    home: "streamed" (HOME_POSITION at 10 Hz, and on request), "on request" (only as the answer
    to REQUEST_MESSAGE 242, as a vehicle that streams it slowly) or None (no home: FAILED).
    greeting: a STATUSTEXT (INFO) sent when the ground station is first heard.
    """

    def __init__(self, port, *, connect=None, sysid=1, silent=False, mission_result=None, reject_at=0,
                 ignore_first=0, command_results=None, statustext=None, legacy_requests=False,
                 drop_param_index=None, reach_offset_m=0.3, extra_heartbeat=None, home="streamed", greeting=None):
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(connect or f"udpout:127.0.0.1:{port}",
                                               source_system=sysid, source_component=1)
        self.sysid = sysid
        self.silent, self.mission_result, self.reject_at = silent, mission_result, reject_at
        self.ignore_left = ignore_first
        self.command_results = command_results or {}
        self.statustext, self.legacy_requests = statustext, legacy_requests
        self.drop_param_index, self.reach_offset_m = drop_param_index, reach_offset_m
        self.extra_heartbeat = extra_heartbeat  # (sysid, type, autopilot) of a second system to announce
        self.home, self.greeting = home, greeting
        self.boot_ms = 0  # the vehicle's clock: 2 s per scripted flight step, as a fast lockstep simulation
        self.stop_event = threading.Event()
        self.mission: list = []
        self.upload = None
        self.download_acked = False
        self.commands: list = []
        self.mission_counts = 0
        self.armed, self.custom_mode = False, 0
        self.landed_state = mavlink.MAV_LANDED_STATE_ON_GROUND
        self.position = (HOME[0], HOME[1], 0.0)  # lat, lon, relative alt
        self.flight = None
        self.params = {"MPC_XY_VEL_MAX": (12.0, mavlink.MAV_PARAM_TYPE_REAL32),
                       "COM_RC_IN_MODE": (1, mavlink.MAV_PARAM_TYPE_INT32),
                       "NAV_DLL_ACT": (-1, mavlink.MAV_PARAM_TYPE_INT32),
                       "SYS_BIG_NEG": (-5000000, mavlink.MAV_PARAM_TYPE_INT32),
                       "CTL_KIND": (3, mavlink.MAV_PARAM_TYPE_UINT8)}
        self.seq = 0
        self.peer = (255, 190)

    # -- sending ------------------------------------------------------------------------------
    def heartbeat(self):
        if self.extra_heartbeat:  # first, so that a client must skip it to find system 1
            sysid, mav_type, autopilot = self.extra_heartbeat
            other = mavutil.mavlink.MAVLink(self.conn, srcSystem=sysid, srcComponent=1)
            self.conn.write(other.heartbeat_encode(mav_type, autopilot, 0, 0, 0).pack(other))
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base, self.custom_mode,
                                     mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY)

    def telemetry(self):
        lat, lon, rel = self.position
        m = self.conn.mav
        m.global_position_int_send(self.boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round((HOME[2] + rel) * 1000)),
                                   int(round(rel * 1000)), 0, 0, 0, 0)
        m.extended_sys_state_send(0, self.landed_state)
        if self.home == "streamed":
            self.send_home()

    def send_home(self):
        self.conn.mav.home_position_send(int(HOME[0] * 1e7), int(HOME[1] * 1e7), int(HOME[2] * 1000), 0, 0, 0,
                                         [1, 0, 0, 0], 0, 0, 0)

    def send_param(self, name, index):
        value, ptype = self.params[name]
        raw = struct.pack("<f", value) if ptype == mavlink.MAV_PARAM_TYPE_REAL32 else bytewise_float(value, ptype)
        # built by hand so that any bit pattern (even a signalling NaN) reaches the wire intact
        payload = raw + struct.pack("<HH", len(self.params), index) + name.encode().ljust(16, b"\0") + bytes([ptype])
        self.seq = (self.seq + 1) % 256
        header = bytes([0xFD, len(payload), 0, 0, self.seq, self.sysid, 1]) + (22).to_bytes(3, "little")
        crc = x25crc(header[1:] + payload)
        crc.accumulate(bytes([220]))  # PARAM_VALUE's CRC_EXTRA
        self.conn.write(header + payload + struct.pack("<H", crc.crc))

    def ack(self, command, result):
        self.conn.mav.command_ack_send(command, result, 0, 0, *self.peer)

    # -- the loop -----------------------------------------------------------------------------
    def run(self):
        next_beat = 0.0
        try:
            while not self.stop_event.is_set():
                now = time.monotonic()
                if now >= next_beat:
                    self.heartbeat()
                    if not self.silent:
                        self.telemetry()
                    next_beat = now + 0.1
                msg = self.conn.recv_match(blocking=True, timeout=0.01)
                if msg is not None and msg.get_type() != "BAD_DATA" and not self.silent:
                    self.handle(msg)
                self.fly_step(now)
        finally:
            self.conn.close()

    def stop(self):
        self.stop_event.set()
        self.join(timeout=5)

    def request(self, seq):
        if self.legacy_requests:
            self.conn.mav.mission_request_send(*self.peer, seq, self.upload["type"])
        else:
            self.conn.mav.mission_request_int_send(*self.peer, seq, self.upload["type"])

    def handle(self, msg):
        kind, m = msg.get_type(), self.conn.mav
        self.peer = (msg.get_srcSystem(), msg.get_srcComponent())  # answer whoever asked
        if self.greeting:
            m.statustext_send(mavlink.MAV_SEVERITY_INFO, self.greeting.encode())
            self.greeting = None
        if kind == "MISSION_COUNT":
            self.mission_counts += 1
            if self.ignore_left > 0:
                self.ignore_left -= 1
                return
            self.upload = {"count": msg.count, "items": [], "type": msg.mission_type}
            if msg.count == 0:
                self.mission = []
                m.mission_ack_send(*self.peer, mavlink.MAV_MISSION_ACCEPTED, msg.mission_type)
            else:
                self.request(0)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and self.upload is not None:
            expected = len(self.upload["items"])
            if msg.seq != expected:
                self.request(expected)
                return
            if self.mission_result is not None and msg.seq == self.reject_at:
                m.mission_ack_send(*self.peer, self.mission_result, self.upload["type"])
                self.upload = None  # the stored mission stays as it was
                return
            self.upload["items"].append(msg)
            if len(self.upload["items"]) < self.upload["count"]:
                self.request(len(self.upload["items"]))
            else:
                self.mission = self.upload["items"]
                m.mission_ack_send(*self.peer, mavlink.MAV_MISSION_ACCEPTED, self.upload["type"])
                self.upload = None
        elif kind == "MISSION_REQUEST_LIST":
            m.mission_count_send(*self.peer, len(self.mission), msg.mission_type)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.target_system == self.sysid:
            i = self.mission[msg.seq]
            m.mission_item_int_send(*self.peer, i.seq, i.frame, i.command, i.current, i.autocontinue, i.param1,
                                    i.param2, i.param3, i.param4, i.x, i.y, i.z, i.mission_type)
        elif kind == "MISSION_ACK" and msg.target_system == self.sysid:
            self.download_acked = True
        elif kind == "MISSION_CLEAR_ALL":
            self.mission = []
            m.mission_ack_send(*self.peer, mavlink.MAV_MISSION_ACCEPTED, msg.mission_type)
        elif kind in ("COMMAND_LONG", "COMMAND_INT") and msg.target_system == self.sysid:
            self.command(msg)
        elif kind == "PARAM_REQUEST_LIST":
            for index, name in enumerate(self.params):
                if index == self.drop_param_index:
                    self.drop_param_index = None  # lost once; must be re-requested by index
                    continue
                self.send_param(name, index)
        elif kind == "PARAM_REQUEST_READ":
            names = list(self.params)
            name = msg.param_id if msg.param_index < 0 else names[msg.param_index]
            if name in self.params:
                self.send_param(name, names.index(name))
        elif kind == "PARAM_SET" and msg.param_id in self.params:
            raw = struct.pack("<f", msg.param_value)  # decode the bytewise value like PX4
            if msg.param_type == mavlink.MAV_PARAM_TYPE_REAL32:
                value = struct.unpack("<f", raw)[0]
            elif msg.param_type == mavlink.MAV_PARAM_TYPE_INT32:
                value = struct.unpack("<i", raw)[0]
            else:
                value = raw[0]
            self.params[msg.param_id] = (value, msg.param_type)
            self.send_param(msg.param_id, list(self.params).index(msg.param_id))

    def command(self, msg):
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        self.commands.append((msg.get_type(), msg.command, p, msg))
        if self.ignore_left > 0:
            self.ignore_left -= 1
            return
        result = self.command_results.get(msg.command, mavlink.MAV_RESULT_ACCEPTED)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            self.ack(msg.command, result)
            if self.statustext:  # after the ACK, in 50-byte chunks of one id, as the companion sends it
                data = self.statustext.encode()
                chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
                for i, chunk in enumerate(chunks + ([b""] if len(chunks[-1]) == 50 else [])):
                    self.conn.mav.statustext_send(mavlink.MAV_SEVERITY_CRITICAL, chunk, 7, i)
            return
        if msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = p[0] == 1
        elif msg.command == mavlink.MAV_CMD_DO_SET_MODE:
            self.custom_mode = int(p[1]) << 16 | int(p[2]) << 24
            if (int(p[1]), int(p[2])) == (PX4_MAIN_AUTO, PX4_SUB_MISSION) and self.armed:
                self.start_flight()
        elif msg.command == mavlink.MAV_CMD_MISSION_START:
            self.custom_mode = PX4_MAIN_AUTO << 16 | PX4_SUB_MISSION << 24
            self.start_flight()
        elif msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE and int(p[0]) == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
            self.conn.mav.autopilot_version_send(caps, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1)
        elif msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE and int(p[0]) == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            if self.home is None:
                self.ack(msg.command, mavlink.MAV_RESULT_FAILED)
                return
            self.send_home()
        self.ack(msg.command, mavlink.MAV_RESULT_ACCEPTED)

    # -- a scripted flight: one mission item every 50 ms ----------------------------------------
    def start_flight(self):
        if self.armed and self.mission and self.flight is None:
            self.flight = {"next": 0, "at": time.monotonic() + 0.05}
            self.landed_state = mavlink.MAV_LANDED_STATE_IN_AIR

    def fly_step(self, now):
        if self.flight is None or now < self.flight["at"]:
            return
        seq = self.flight["next"]
        item = self.mission[seq]
        lat, lon, rel = self.position
        if item.frame in (3, 6) and item.command in (16, 22, 21):
            if (item.x, item.y) != (0, 0) and item.x != 2**31 - 1:  # INT32_MAX: "here"
                # arrive reach_offset_m north of the target
                lat, lon = item.x / 1e7 + self.reach_offset_m / 111194.93, item.y / 1e7
            rel = 0.0 if item.command == 21 else item.z
        self.position = (lat, lon, rel)
        self.boot_ms += 2000
        self.telemetry()
        self.conn.mav.mission_current_send(seq)
        self.conn.mav.mission_item_reached_send(seq)
        self.flight = {"next": seq + 1, "at": now + 0.05}
        if seq + 1 == len(self.mission):
            self.flight = None
            self.landed_state = mavlink.MAV_LANDED_STATE_ON_GROUND
            self.armed = False
            self.telemetry()
            self.heartbeat()


@pytest.fixture
def vehicle():
    """Start a Responder; yields a factory (port, **options) -> Responder; stops them all."""
    started = []

    def start(port, **options):
        r = Responder(port, **options)
        r.start()
        started.append(r)
        return r

    yield start
    for r in started:
        r.stop()


def client(port, **kwargs) -> GcsClient:
    kwargs.setdefault("timeout", 2.0)
    return GcsClient(f"udpin:127.0.0.1:{port}", **kwargs)


def sample_items():
    lat, lon, _ = HOME
    items = [
        make_item(22, math.nan, math.nan, 5.0, params=(0, 0, 0, math.nan)),               # takeoff
        make_item(16, lat + 0.0001, lon, 5.0, params=(0, 0.5, 0, math.nan)),             # waypoint
        make_item(178, frame=2, params=(1, 2.5, -1, 0)),                                  # change speed
        make_item(16, lat + 0.0001, lon + 0.0001, 6.0, params=(1.5, 0.5, 0, math.nan)),  # waypoint, hold
        make_item(16, 1.5, -2.0, -3.0, frame=1),                                          # LOCAL_NED
        make_item(21, lat, lon, 0.0, params=(0, 0, 0, math.nan)),                         # land
    ]
    return renumber(items)


def same_item(a: PlanItem, b: PlanItem) -> bool:
    def eq(u, v):
        return (math.isnan(u) and math.isnan(v)) or u == v
    return all(eq(getattr(a, f), getattr(b, f)) if isinstance(getattr(a, f), float) else getattr(a, f) == getattr(b, f)
               for f in a.__dataclass_fields__)


# ------------------------------------------------------------------------------------------
# pure parts


def test_connection_strings():
    assert check_connection("udpin:0.0.0.0:14550").mavutil_args() == ("udpin:0.0.0.0:14550", {})
    assert check_connection("tcp:127.0.0.1:5760").mavutil_args() == ("tcp:127.0.0.1:5760", {})
    assert check_connection("/dev/ttyAMA0:921600").mavutil_args() == ("/dev/ttyAMA0", {"baud": 921600})
    assert check_connection("/dev/ttyUSB0,57600").mavutil_args() == ("/dev/ttyUSB0", {"baud": 57600})
    for bad, words in [("udpin:14550", "HOST:PORT"), ("udpout:127.0.0.1:99999", "port"),
                       ("udpin:host:abc", "port"), ("14550", "not a connection string"),
                       ("/dev/ttyUSB0:fast", "baud"), ("udpout:127.0.0.1:0", "listened")]:
        with pytest.raises(GcsError, match=words):
            check_connection(bad)


def test_cli_help_default_agrees_with_the_client():
    from missions import gcs_client
    assert gcs_cli.DEFAULT_CONNECTION == gcs_client.DEFAULT_CONNECTION


def test_gcs_loops_sends_the_command_gesture_answers():
    from companion.modes.gesture import Gesture
    assert Gesture.COMMANDS == (gcs_cli.MAV_CMD_USER_1,)


def test_mode_help_lists_every_name_the_client_takes():
    from missions.gcs_client import MODE_NAMES
    out = subprocess.run([sys.executable, "-m", "missions.cli", "gcs", "mode", "--help"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0
    words = out.stdout.split()
    for name in MODE_NAMES:  # the companion's selectable modes, PX4's names among them
        numbers = words[words.index(name) + 1]
        assert parse_mode(numbers) == parse_mode(name), name
    assert "LOITER" in words and "PRECLAND" in words


def test_px4_mode_names():
    assert parse_mode("POSCTL") == (3, 0)
    assert parse_mode("hold") == parse_mode("LOITER") == (4, 3)
    assert parse_mode("Return") == (4, 5)
    assert parse_mode("mission") == (4, 4)
    assert parse_mode("auto.mission") == (4, 4)
    assert parse_mode("Precision Land") == (4, 9)
    assert parse_mode("4:3") == (4, 3)
    with pytest.raises(GcsError, match="unknown"):
        parse_mode("FLYAWAY")


def test_the_ground_station_names_the_companions_modes_as_its_server_numbers_them():
    from companion.mavlink_server import mode_tables
    from companion.vehicle import Vehicle
    from missions.gcs_client import mode_name
    from conftest import model
    _, selects = mode_tables(Vehicle(model()))
    for pair, name in selects.items():
        if pair != (4, 1):  # AUTO.READY also selects HOLD
            assert parse_mode(name) == pair
    assert parse_mode("guided") == (6, 0)  # the companion's own name for OFFBOARD
    assert mode_name(mavlink.MAV_AUTOPILOT_PX4, 1, 3 << 16 | 1 << 24) == "ORBIT"


def test_bytewise_parameter_encoding_matches_px4():
    int32 = mavlink.MAV_PARAM_TYPE_INT32
    for value in (0, 1, 7, -1, 123456789, -2**31):
        raw = struct.pack("<f", encode_param_value(value, int32))
        assert raw == struct.pack("<i", value)
        assert decode_param_bytes(raw, int32) == value
    assert decode_param_bytes(struct.pack("<i", -5000000), int32) == -5000000  # a signalling-NaN pattern
    with pytest.raises(GcsError, match="signalling NaN"):
        encode_param_value(-5000000, int32)
    with pytest.raises(GcsError, match="not an integer"):
        encode_param_value(1.5, int32)
    assert decode_param_bytes(struct.pack("<f", 0.25), mavlink.MAV_PARAM_TYPE_REAL32) == 0.25


# ------------------------------------------------------------------------------------------
# over sockets


def test_wait_for_vehicle_times_out_clearly():
    port = free_udp_port()
    t0 = time.monotonic()
    with pytest.raises(GcsTimeout, match="no HEARTBEAT from any vehicle"):
        client(port, timeout=0.5).open()
    assert time.monotonic() - t0 < 2.0


def test_picks_sysid_and_skips_non_autopilots(vehicle):
    port = free_udp_port()
    vehicle(port, extra_heartbeat=(7, mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID))
    with client(port) as gcs:
        assert gcs.sysid == 1
    port = free_udp_port()
    vehicle(port, extra_heartbeat=(2, mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4))
    with client(port, sysid=2) as gcs:
        assert gcs.sysid == 2


def test_upload_download_clear_round_trip(vehicle):
    port = free_udp_port()
    v = vehicle(port)
    items = sample_items()
    with client(port) as gcs:
        gcs.upload_mission(items)
        assert [m.seq for m in v.mission] == list(range(len(items)))
        stored = v.mission[1]
        assert stored.x == int(round(items[1].x * 1e7)) and stored.frame == 3  # degE7 on the wire
        assert (v.mission[4].x, v.mission[4].y) == (15000, -20000)  # LOCAL_NED: m * 1e4
        assert v.mission[0].x == 2**31 - 1  # NaN latitude: INT32_MAX ("unset")
        back = gcs.download_mission()
        assert all(same_item(a, b) for a, b in zip(back, items)) and len(back) == len(items)
        deadline = time.monotonic() + 1
        while not v.download_acked and time.monotonic() < deadline:
            time.sleep(0.01)
        assert v.download_acked  # the GCS closed the download with MISSION_ACK
        gcs.clear_mission()
        assert v.mission == []
        assert gcs.download_mission() == []


def test_upload_answers_legacy_mission_request(vehicle):
    port = free_udp_port()
    v = vehicle(port, legacy_requests=True)
    with client(port) as gcs:
        gcs.upload_mission(sample_items())
    assert len(v.mission) == 6 and all(m.get_type() == "MISSION_ITEM_INT" for m in v.mission)


def test_upload_retries_a_lost_mission_count(vehicle):
    port = free_udp_port()
    v = vehicle(port, ignore_first=2)
    with client(port, timeout=2.0, retry_interval=0.1) as gcs:
        gcs.upload_mission(sample_items())
    assert v.mission_counts >= 3 and len(v.mission) == 6


def test_upload_rejected_reports_mission_result_by_name(vehicle):
    port = free_udp_port()
    v = vehicle(port, mission_result=mavlink.MAV_MISSION_UNSUPPORTED, reject_at=2)
    with client(port) as gcs:
        with pytest.raises(MissionRejected) as err:
            gcs.upload_mission(sample_items())
    assert err.value.result_name == "MAV_MISSION_UNSUPPORTED"
    assert "MAV_MISSION_UNSUPPORTED" in str(err.value) and "item 2" in str(err.value)
    assert v.mission == []


def test_silent_vehicle_times_out_with_a_clear_message(vehicle):
    port = free_udp_port()
    vehicle(port, silent=True)
    with client(port, timeout=0.6, retry_interval=0.15) as gcs:
        t0 = time.monotonic()
        with pytest.raises(GcsTimeout, match=r"no MISSION_REQUEST from system 1 after \d+ MISSION_COUNT in 0.6 s"):
            gcs.upload_mission(sample_items())
        with pytest.raises(GcsTimeout, match="download: no MISSION_COUNT from system 1"):
            gcs.download_mission()
        with pytest.raises(GcsTimeout, match=r"arm: no COMMAND_ACK from system 1 after \d+ tries"):
            gcs.arm()
        with pytest.raises(GcsTimeout, match="param get X: no PARAM_VALUE"):
            gcs.param_get("X")
        assert time.monotonic() - t0 < 4.0


def test_commands_are_acked_and_take_effect(vehicle):
    port = free_udp_port()
    v = vehicle(port)
    with client(port) as gcs:
        assert gcs.arm() is True and gcs.state.armed
        assert v.commands[-1][1:3] == (400, [1.0, 0.0, 0.0, 0.0])
        assert gcs.disarm(force=True) is True
        assert v.commands[-1][2][:2] == [0.0, 21196.0]
        assert gcs.set_mode("Position") == ("POSCTL", True)
        assert v.commands[-1][2][:3] == [1.0, 3.0, 0.0]  # custom-mode flag, main, sub
        assert gcs.set_mode("HOLD") == ("LOITER", True) and gcs.state.mode == "LOITER"
        form = gcs.takeoff(5.0)
        kind, command, params, msg = v.commands[-1]
        assert (kind, command) == ("COMMAND_LONG", 22) and "AMSL" in form
        assert msg.param7 == pytest.approx(HOME[2] + 5.0)  # PX4 takes param7 as AMSL
        gcs.land()
        assert v.commands[-1][1] == 21 and math.isnan(v.commands[-1][3].param5)
        gcs.rtl()
        gcs.start_mission()
        assert [c[1] for c in v.commands[-2:]] == [20, 300]


def test_command_retries_count_confirmation(vehicle):
    port = free_udp_port()
    v = vehicle(port, ignore_first=2)
    with client(port, retry_interval=0.1) as gcs:
        gcs.arm()
    assert [c[3].confirmation for c in v.commands] == [0, 1, 2]


def test_command_denied_reports_result_and_vehicle_text(vehicle):
    port = free_udp_port()
    text = "Arming denied: no position estimate; no link to the flight controller; no IMU data"
    vehicle(port, command_results={400: mavlink.MAV_RESULT_DENIED}, statustext=text)
    lines = []
    with client(port, log=lines.append) as gcs:
        with pytest.raises(CommandRejected) as err:
            gcs.arm()
    assert err.value.result_name == "MAV_RESULT_DENIED"
    assert str(err.value) == f"arm: MAV_RESULT_DENIED (vehicle says: {text})"  # chunks joined
    assert lines == []  # said once, in the error


def test_cli_refusal_is_one_line_quoting_the_vehicle(vehicle, capsys):
    port = free_udp_port()
    text = "Arming denied: no position estimate"
    vehicle(port, command_results={400: mavlink.MAV_RESULT_DENIED}, statustext=text)
    assert run_cli("--connect", f"udpin:127.0.0.1:{port}", "--timeout", "2", "arm") == 1
    out = capsys.readouterr()
    assert out.err.splitlines() == [f"quatstack gcs: error: arm: MAV_RESULT_DENIED (vehicle says: {text})"]
    assert out.out == ""


def test_params_list_get_set_with_types(vehicle):
    port = free_udp_port()
    v = vehicle(port, drop_param_index=2)
    with client(port, retry_interval=0.1) as gcs:
        params = {p.name: p for p in gcs.param_list()}  # index 2 was lost once: re-requested
        assert set(params) == set(v.params)
        assert params["MPC_XY_VEL_MAX"].value == 12.0 and params["MPC_XY_VEL_MAX"].type_name == "REAL32"
        assert params["COM_RC_IN_MODE"].value == 1 and isinstance(params["COM_RC_IN_MODE"].value, int)
        assert params["NAV_DLL_ACT"].value == -1
        assert params["SYS_BIG_NEG"].value == -5000000  # survives although it is a NaN pattern
        assert params["CTL_KIND"].value == 3 and params["CTL_KIND"].type_name == "UINT8"
        assert gcs.param_set("COM_RC_IN_MODE", "4").value == 4
        assert v.params["COM_RC_IN_MODE"] == (4, mavlink.MAV_PARAM_TYPE_INT32)
        assert gcs.param_set("NAV_DLL_ACT", -3).value == -3 and v.params["NAV_DLL_ACT"][0] == -3
        assert gcs.param_set("MPC_XY_VEL_MAX", "7.5").value == 7.5
        assert gcs.param_set("CTL_KIND", 9).value == 9 and v.params["CTL_KIND"][0] == 9
        with pytest.raises(GcsError, match="not an integer"):
            gcs.param_set("COM_RC_IN_MODE", "2.5")
        assert gcs.param_get("MPC_XY_VEL_MAX").value == 7.5


def test_fly_follows_the_mission_to_landing(vehicle):
    port = free_udp_port()
    v = vehicle(port, reach_offset_m=0.3)
    lines = []
    items = [i for i in sample_items() if i.frame != 1]  # the responder flies global items only
    items = renumber(items)
    with client(port, log=lines.append) as gcs:
        summary = gcs.fly(items, max_time=10)
    assert [r.seq for r in summary.reached] == list(range(len(items)))
    assert summary.landed and summary.disarmed
    worst = summary.max_distance
    assert worst.distance == pytest.approx(0.3, abs=0.05) and worst.command in (16, 21)
    assert any("reached item 1 of 5" in line for line in lines) and "disarmed" in lines
    text = "\n".join(summary.lines())
    assert "items reached : 5 of 5" in text and "landed, disarmed" in text
    # times on the vehicle's clock (time_boot_ms: 2 s per item here), the wall clock's beside them
    assert [r.t for r in summary.reached] == pytest.approx([2, 4, 6, 8, 10])
    assert summary.vehicle_duration == pytest.approx(10.0) and summary.armed_time == pytest.approx(10.0)
    assert f"10.0 s flight time (vehicle's time_boot_ms), 10.0 s armed; {summary.duration:.1f} s wall clock" in text
    assert [c[1] for c in v.commands][-2:] == [400, 300]


def test_monitor_prints_status_lines(vehicle):
    port = free_udp_port()
    vehicle(port)
    lines = []
    with client(port) as gcs:
        gcs.monitor(0.6, lines.append, period=0.25)
    assert len(lines) >= 2
    assert "sys 1" in lines[-1] and "lat 47.3977419" in lines[-1] and "ON_GROUND" in lines[-1]


# ------------------------------------------------------------------------------------------
# the command line


def run_cli(*argv):
    return gcs_cli.main(["gcs", *argv])


def test_cli_upload_download_and_fly(vehicle, tmp_path, capsys):
    port = free_udp_port()
    v = vehicle(port)
    plan = tmp_path / "m.plan"
    from missions.mission_files import Mission, write_mission
    items = renumber([i for i in sample_items() if i.frame != 1])
    write_mission(Mission(items=items), plan)
    conn = ["--connect", f"udpin:127.0.0.1:{port}", "--timeout", "2"]
    assert run_cli(*conn, "upload", str(plan)) == 0
    assert "uploaded 5 items" in capsys.readouterr().out
    out_wpl = tmp_path / "back.waypoints"
    assert run_cli(*conn, "download", "-o", str(out_wpl)) == 0
    back = read_mission(out_wpl)
    assert all(same_item(a, b) for a, b in zip(back.items, items)) and len(back.items) == 5
    assert back.home_position == pytest.approx(HOME)
    assert run_cli(*conn, "param", "set", "COM_RC_IN_MODE", "2") == 0
    assert "COM_RC_IN_MODE" in capsys.readouterr().out and v.params["COM_RC_IN_MODE"][0] == 2
    assert run_cli(*conn, "mode", "hold") == 0
    assert run_cli(*conn, "fly", str(plan)) == 0
    out = capsys.readouterr().out
    assert "items reached : 5 of 5" in out and "landed, disarmed" in out


def test_download_asks_for_the_home_and_writes_it(vehicle, tmp_path, capsys):
    port = free_udp_port()
    v = vehicle(port, home="on request")  # no HOME_POSITION unless asked for
    items = renumber([i for i in sample_items() if i.frame != 1])
    conn = ["--connect", f"udpin:127.0.0.1:{port}", "--timeout", "2"]
    plan = tmp_path / "m.plan"
    from missions.mission_files import Mission, write_mission
    write_mission(Mission(items=items), plan)
    assert run_cli(*conn, "upload", str(plan)) == 0
    for name in ("back.waypoints", "back.plan"):
        assert run_cli(*conn, "download", "-o", str(tmp_path / name)) == 0
        assert read_mission(tmp_path / name).home_position == pytest.approx(HOME)  # AMSL, not an item's
    requests = [c for c in v.commands if c[1] == mavlink.MAV_CMD_REQUEST_MESSAGE]
    assert len(requests) == 2 and all(c[2][0] == mavlink.MAVLINK_MSG_ID_HOME_POSITION for c in requests)
    capsys.readouterr()


def test_download_from_a_vehicle_without_home_says_so(vehicle, tmp_path, capsys):
    port = free_udp_port()
    vehicle(port, home=None)
    conn = ["--connect", f"udpin:127.0.0.1:{port}", "--timeout", "2"]
    assert run_cli(*conn, "download", "-o", str(tmp_path / "m.waypoints")) == 0
    assert read_mission(tmp_path / "m.waypoints").home_position == (0.0, 0.0, 0.0)
    assert "system 1 has no home position" in capsys.readouterr().err


def test_download_to_stdout_is_data_only_and_uploads_again(vehicle, tmp_path, capsys):
    port = free_udp_port()
    v = vehicle(port)
    items = renumber([i for i in sample_items() if i.frame != 1])
    conn = ["--connect", f"udpin:127.0.0.1:{port}", "--timeout", "2"]
    plan = tmp_path / "m.plan"
    from missions.mission_files import Mission, write_mission
    write_mission(Mission(items=items), plan)
    assert run_cli(*conn, "upload", str(plan)) == 0
    capsys.readouterr()
    v.greeting = "GCS link regained"  # what a vehicle says when the next command connects
    assert run_cli(*conn, "download") == 0  # as `quatstack gcs download > m.waypoints`
    out = capsys.readouterr()
    assert out.err.strip() == "vehicle: INFO: GCS link regained"
    saved = tmp_path / "m.waypoints"
    saved.write_text(out.out)
    back = read_mission(saved)
    assert all(same_item(a, b) for a, b in zip(back.items, items)) and len(back.items) == len(items)
    v.mission = []
    assert run_cli(*conn, "upload", str(saved)) == 0
    assert [(i.command, i.x, i.y) for i in v.mission] == [(w["command"], w["x"], w["y"]) for w in map(PlanItem.to_wire, items)]


def test_cli_errors_are_one_line(vehicle, tmp_path, capsys):
    port = free_udp_port()
    vehicle(port, mission_result=mavlink.MAV_MISSION_INVALID_PARAM5_X, reject_at=1)
    bad = tmp_path / "bad.plan"
    bad.write_text('{"fileType": "Plan", "version": 1, "mission": {"items": [{"type": "SimpleItem"}]}}')
    conn = ["--connect", f"udpin:127.0.0.1:{port}", "--timeout", "1"]
    assert run_cli(*conn, "upload", str(bad)) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "mission.items[0].command" in err
    good = tmp_path / "good.waypoints"
    from missions.mission_files import Mission, write_mission
    write_mission(Mission(items=sample_items()), good)
    assert run_cli(*conn, "upload", str(good)) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "MAV_MISSION_INVALID_PARAM5_X" in err
    assert run_cli("--connect", "udpin:nonsense", "clear") == 2
    assert "HOST:PORT" in capsys.readouterr().err
    assert run_cli("--client", "mavsdk", *conn, "param", "list") == 2
    assert "mavsdk" in capsys.readouterr().err


def test_cli_as_a_process_prints_no_traceback(tmp_path):
    bad = tmp_path / "x.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n1\t0\t3\t16\t0\t0\t0\t0\tabc\t8.5\t10\t1\n")
    proc = subprocess.run([sys.executable, "-m", "missions.gcs_cli", "gcs", "--timeout", "0.3", "upload", str(bad)],
                          cwd=ROOT, capture_output=True, text=True, timeout=20)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.strip().count("\n") == 0
    assert "x.waypoints:3: field x = 'abc' is not a number" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "missions.gcs_cli", "gcs", "--connect",
                           f"udpin:127.0.0.1:{free_udp_port()}", "--timeout", "0.3", "clear"],
                          cwd=ROOT, capture_output=True, text=True, timeout=20)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "no HEARTBEAT from any vehicle" in proc.stderr


# ------------------------------------------------------------------------------------------
# MAVSDK (native v4 binding) against the same responder


def test_mavsdk_mission_raw_upload_start_monitor(vehicle, tmp_path):
    from missions.gcs_mavsdk import MavsdkGcs
    port = free_udp_port()
    v = vehicle(port)
    items = renumber([i for i in sample_items() if i.frame != 1])
    lines = []

    async def scenario():
        async with MavsdkGcs(f"udpin:127.0.0.1:{port}", timeout=10.0, log=lines.append) as gcs:
            await gcs.upload(items)
            back = await gcs.download()
            plan_items = await gcs.import_plan_text(_plan_text(items))
            await gcs.monitor(0.5, lines.append, period=0.2)
            return back, plan_items

    back, plan_items = run_session(scenario, 20.0)
    wire = [i.to_wire() for i in items]
    assert [(m.seq, m.command, m.frame, m.x, m.y) for m in v.mission] == \
           [(w["seq"], w["command"], w["frame"], w["x"], w["y"]) for w in wire]
    assert all(same_item(a, b) for a, b in zip(back, items))
    # MAVSDK's own .plan importer reads what format_plan writes as the same wire items, except
    # that it sends a null (NaN) latitude / longitude as 0 where we send INT32_MAX ("unset")
    unset = lambda v: 0 if v == 2**31 - 1 else v  # noqa: E731
    assert [(p.command, p.frame, p.x, p.y) for p in plan_items] == \
           [(w["command"], w["frame"], unset(w["x"]), unset(w["y"])) for w in wire]
    assert any("lat 47.39774" in line for line in lines)


def test_mavsdk_cli_upload_and_start(vehicle, tmp_path, capsys):
    port = free_udp_port()
    v = vehicle(port)
    plan = tmp_path / "m.plan"
    from missions.mission_files import Mission, write_mission
    items = renumber([i for i in sample_items() if i.frame != 1])
    write_mission(Mission(items=items), plan)
    conn = ["--client", "mavsdk", "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "10"]
    assert run_cli(*conn, "upload", str(plan)) == 0
    assert len(v.mission) == 5
    v.armed = True
    assert run_cli(*conn, "start") == 0
    out = capsys.readouterr()
    assert "mission started on system 1 (MAVSDK)" in out.out and "Info" not in out.err  # MAVSDK's chatter muted
    # MAVSDK starts a PX4 mission by switching to AUTO.MISSION (DO_SET_MODE 4, 4), not MISSION_START
    # (MAVSDK may ask for a message, REQUEST_MESSAGE, after it: the last DO_SET_MODE is the one)
    modes = [params for kind, command, params, _ in v.commands if command == mavlink.MAV_CMD_DO_SET_MODE]
    assert modes and modes[-1][1:3] == [4.0, 4.0]
    assert not [c for _, c, _, _ in v.commands if c == mavlink.MAV_CMD_MISSION_START]
    assert run_cli(*conn, "monitor", "--duration", "0.5") == 0
    assert "sys 1 | MISSION" in capsys.readouterr().out


def _plan_text(items):
    from missions.mission_files import Mission, format_plan
    return format_plan(Mission(items=items))


def test_plan_written_for_mavsdk_parses_back():
    items = renumber([i for i in sample_items() if i.frame != 1])
    mission = parse_plan(_plan_text(items))
    assert all(same_item(a, b) for a, b in zip(mission.items, items))


def test_mavsdk_cli_sets_a_custom_mode_through_mavlink_direct(vehicle, capsys):
    """MAVSDK's flight-mode calls know only PX4's own modes: `mode` sends DO_SET_MODE through the
    mavlink_direct plugin and waits for the HEARTBEAT to show it."""
    port = free_udp_port()
    v = vehicle(port)
    conn = ["--client", "mavsdk", "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "10"]
    assert run_cli(*conn, "mode", "12:3") == 0
    assert "mode 12:3 (12:3) (HEARTBEAT confirms, MAVSDK)" in capsys.readouterr().out
    kind, command, params, _ = v.commands[-1]
    assert command == mavlink.MAV_CMD_DO_SET_MODE and params[:3] == [1.0, 12.0, 3.0]
    assert v.custom_mode == 12 << 16 | 3 << 24
    assert run_cli(*conn, "mode", "Hold") == 0
    assert v.custom_mode == 4 << 16 | 3 << 24
