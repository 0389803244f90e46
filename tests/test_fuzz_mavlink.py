"""Bad input on the companion's GCS link, over real UDP into the real onboard process (the vehicle
harness: Onboard + Vehicle + MavlinkServer flying the in-process world).

Property everywhere: the process keeps answering (a PARAM_REQUEST_READ sent after the bad input
gets its PARAM_VALUE: the datagrams before it were handled, and the loop is alive) and no handler
raised (`handler_errors` stays empty).  Per message id: every id pymavlink's common dialect knows,
CRC-valid, with random, truncated, oversize, all-zero and all-ones payloads, in MAVLink 2 and 1.
Per field: for every message the server handles, hypothesis draws each field from its type's
extremes (NaN, +-inf, the integer limits) or its range, addressed to the vehicle so that the
handler is reached.  PARAM_SET: the value held is always a legal one, and a refused value gets
PARAM_ERROR and a reason naming the parameter.  Mission transfers from two ground stations, out of
order, duplicated, abandoned: the stored mission is always a whole one.
"""

from __future__ import annotations

import math
import os
import socket
import struct
import time

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion import mavlink_server  # noqa: E402
from companion.rejections import Rejections  # noqa: E402
from fuzz_frames import (FUZZ_COMPID, FUZZ_SYSID, MESSAGES, field_values, for_us, frame, frame_v1,  # noqa: E402
                         payload_from_fields, payload_size)
from missions.launcher import free_udp_port  # noqa: E402
from vehicle_harness import Harness  # noqa: E402



def fuzz(examples: int):
    """hypothesis settings of these tests: no deadline (a real process answers), the same examples
    every run (derandomize: a failure is reproduced by running the test again)."""
    return settings(max_examples=examples, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
HANDLED = sorted(mavlink.mavlink_map[mid].msgname for mid in MESSAGES
                 if mavlink.mavlink_map[mid].msgname in mavlink_server._HANDLERS)
MSGID = {cls.msgname: mid for mid, cls in MESSAGES.items()}
# a transfer in progress, so that the items' checks are reached
BEFORE = {"MISSION_ITEM": mavlink.MAVLink_mission_count_message(1, 1, 3, 0),
          "MISSION_ITEM_INT": mavlink.MAVLink_mission_count_message(1, 1, 3, 0)}


class Client:
    """A raw UDP client of the vehicle's link: sends bytes, parses what comes back."""

    def __init__(self, port: int, sysid: int = FUZZ_SYSID):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(("127.0.0.1", port))
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=FUZZ_COMPID)
        self.mav.robust_parsing = True
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.seen: list = []  # messages the last `wait` went through
        self.nonce = 0

    def send(self, data: bytes) -> None:
        self.sock.send(data)

    def send_msg(self, msg) -> None:
        self.sock.send(msg.pack(self.mav))

    def receive(self, timeout: float):
        """Messages from the vehicle until `timeout` s pass with nothing more."""
        self.sock.settimeout(timeout)
        out = []
        try:
            while True:
                data = self.sock.recv(65536)
                out += [m for m in (self.parser.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
        except (socket.timeout, ConnectionRefusedError):
            return out

    def wait(self, match, timeout: float = 5.0, resend=None):
        """The first message `match(msg)` accepts; `resend()` every 0.5 s meanwhile (a restart
        may swallow a request); None after `timeout`."""
        end = time.monotonic() + timeout
        next_send = 0.0
        while time.monotonic() < end:
            if resend is not None and time.monotonic() >= next_send:
                resend()
                next_send = time.monotonic() + 0.5
            self.sock.settimeout(0.05)
            try:
                data = self.sock.recv(65536)
            except (socket.timeout, ConnectionRefusedError):
                continue
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA":
                    self.seen.append(m)
                    if match(m):
                        return m
        return None

    def alive(self) -> bool:
        """A PARAM_REQUEST_READ answered: everything sent before it was handled.  Each asks for the
        next index in turn, so a late answer to an earlier one cannot pass for this one's."""
        self.seen.clear()
        self.nonce = (self.nonce + 1) % 50
        index = self.nonce
        request = mavlink.MAVLink_param_request_read_message(1, 1, b"", index)
        return self.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_index == index,
                         resend=lambda: self.send_msg(request)) is not None

    def close(self) -> None:
        self.sock.close()


def new_errors(h, before: int) -> list[str]:
    return h.process.handler_errors[before:]


@pytest.fixture(scope="module")
def chaos(tmp_path_factory):
    """A vehicle that takes every kind of bad input; a fixed port, so a fuzzed reboot keeps it.
    SIGN_SETUP 0: a fuzzed SETUP_SIGNING from this computer would otherwise give it a random key
    (as the operator's first setup may, docs/mavlink.md), and every unsigned frame after would be
    refused (tests/test_signing.py covers the setup)."""
    port = free_udp_port()
    h = Harness(tmp_path_factory.mktemp("chaos") / "state", links=[f"udpin:127.0.0.1:{port}"],
                params={"SIGN_SETUP": 0}).start()
    client = Client(port)
    assert client.alive()
    yield h, client
    client.close()
    h.stop()


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """A vehicle for the PARAM and mission properties (kept sane: every change is undone)."""
    port = free_udp_port()
    h = Harness(tmp_path_factory.mktemp("clean") / "state", links=[f"udpin:127.0.0.1:{port}"],
                params={"MIS_XFER_TIMEOUT": 0.1, "MIS_XFER_RETRIES": 2}).start()
    client = Client(port)
    assert client.alive()
    yield h, client
    client.close()
    h.stop()


def test_timesync_requests_are_answered_with_our_clock_and_their_stamp(chaos):
    h, client = chaos
    before = len(h.process.handler_errors)
    for ts1 in (1, 123456789, 2**63 - 1, -2**63):
        client.send_msg(mavlink.MAVLink_timesync_message(0, ts1))
        reply = client.wait(lambda m, ts1=ts1: m.get_type() == "TIMESYNC" and m.ts1 == ts1)
        assert reply is not None and reply.tc1 > 0
    client.send_msg(mavlink.MAVLink_timesync_message(5, 7))  # an answer to someone: not answered again
    assert client.wait(lambda m: m.get_type() == "TIMESYNC" and m.ts1 == 7, timeout=0.3) is None
    assert new_errors(h, before) == []


def test_every_message_id_with_random_truncated_and_oversize_payloads(chaos):
    """Every id pymavlink knows: 12 CRC-valid frames each (random, truncated, oversize, zeros, ones,
    MAVLink 1), a burst per id, then the vehicle must answer; no handler may raise."""
    h, client = chaos
    import random
    rng = random.Random(14)
    failures = {}
    for i, (msgid, cls) in enumerate(MESSAGES.items()):
        size = payload_size(msgid)
        before = len(h.process.handler_errors)
        payloads = [for_us(msgid, rng.randbytes(size)) for _ in range(4)]
        payloads += [for_us(msgid, rng.randbytes(rng.randint(1, size))) for _ in range(3)]  # truncated
        payloads += [rng.randbytes(rng.randint(size, 255)) for _ in range(2)]  # oversize
        payloads += [bytes(size), for_us(msgid, b"\xff" * size)]
        burst = b"".join(frame(msgid, p, seq) for seq, p in enumerate(payloads))
        if msgid < 256:
            burst += frame_v1(msgid, for_us(msgid, rng.randbytes(size)))
        client.send(burst)
        assert client.alive(), f"no answer after {cls.msgname}"
        errors = new_errors(h, before)
        if errors:
            failures[cls.msgname] = errors
    assert not failures, failures
    assert h.server.received_count > 2000, (h.server.received_count, h.process.restarts)


@pytest.mark.parametrize("name", HANDLED)
def test_every_field_of_every_handled_message(chaos, name):
    """hypothesis over the fields of each message the server acts on (targets mostly the vehicle's,
    commands mostly ones it answers): the handler never raises and the vehicle answers after."""
    h, client = chaos
    msgid = MSGID[name]
    likely = {"command": set(mavlink_server._COMMANDS) | set(h.vehicle.mode_commands),
              "param_id": [n.encode() for n in h.server.params.names], "seq": range(3),
              "mission_type": (0, 255)}

    @fuzz(40)
    @given(values=field_values(msgid, likely), trim=st.integers(0, payload_size(msgid)))
    def one(values, trim):
        before = len(h.process.handler_errors)
        payload = payload_from_fields(msgid, values)
        payload = payload[:len(payload) - trim] or payload[:1]
        if name in BEFORE:
            client.send_msg(BEFORE[name])
        client.send(frame(msgid, payload))
        assert client.alive(), f"{name} {values}: no answer"
        assert new_errors(h, before) == [], values

    one()


def held_value(h, name):
    return h.call(lambda: h.server.params.get(name))


@fuzz(60)
@given(data=st.data())
def test_param_set_any_value_and_type_leaves_a_legal_value(clean, data):
    """PARAM_SET with NaN, inf, out-of-range, fractional or byte-wise values and any param_type:
    the value held afterwards is legal (spec.check passes), a refused one is answered with
    PARAM_ERROR and a STATUSTEXT naming the parameter, and every change is undone after."""
    h, client = clean
    names = h.call(lambda: list(h.server.params.names))
    name = data.draw(st.sampled_from(names), label="name")
    spec = h.call(lambda: h.server.params.spec(name))
    edges = [v for v in (spec.min, spec.max) if v is not None]
    value = data.draw(st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 0.5, -1.0, 1e30]),
                                st.sampled_from([e + d for e in edges for d in (-1.0, -0.5, 0.0, 0.5, 1.0)] or [0.0]),
                                st.floats(width=32)), label="value")
    param_type = data.draw(st.sampled_from([6, 9, 0, 1, 5, 10, 200]), label="param_type")
    old = held_value(h, name)
    before = len(h.process.handler_errors)
    client.seen.clear()
    client.send_msg(mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, param_type))
    answer = client.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name)
    assert answer is not None, f"PARAM_SET {name} {value!r} not answered"
    held = held_value(h, name)
    spec.check(held)  # raises if the vehicle holds an illegal value
    refused = [m for m in client.seen if m.get_type() == "PARAM_ERROR" and m.param_id == name]
    texts = [m.text for m in client.receive(0.02) + client.seen if m.get_type() == "STATUSTEXT"]
    if refused:
        assert held == old
        assert any(name in t for t in texts), (name, value, texts)
    assert new_errors(h, before) == []
    if held != old:
        h.call(lambda: h.server.params.set(name, old))


# ---------------------------------------------------------------- mission transfers

def _item(seq: int, tag: int):
    """Item `seq` of the mission tagged `tag` (its altitude): takeoff, then waypoints north."""
    command = mavlink.MAV_CMD_NAV_TAKEOFF if seq == 0 else mavlink.MAV_CMD_NAV_WAYPOINT
    lat, lon = 479397742 + seq * 200, 85455936
    return (seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, 0, 1, 0.0, 0.0, 0.0, math.nan, lat, lon,
            float(tag))


STEP = st.one_of(
    st.tuples(st.just("count"), st.integers(0, 1), st.integers(0, 5)),
    st.tuples(st.just("answer"), st.integers(0, 1), st.integers(1, 6)),  # answer the next k requests in order
    st.tuples(st.just("item"), st.integers(0, 1), st.integers(-1, 6)),  # an unrequested item (out of order)
    st.tuples(st.just("repeat"), st.integers(0, 1), st.just(0)),  # the last item again (duplicate)
    st.tuples(st.just("clear"), st.integers(0, 1), st.just(0)),
    st.tuples(st.just("abandon"), st.integers(0, 1), st.just(0)),  # go silent: the transfer times out
)


@fuzz(15)
@given(steps=st.lists(STEP, min_size=1, max_size=12))
def test_mission_transfers_from_two_ground_stations_store_only_whole_missions(clean, steps):
    h, first = clean
    second = Client(h.port, sysid=FUZZ_SYSID + 1)
    clients = (first, second)
    try:
        before = len(h.process.handler_errors)
        initial = h.call(lambda: [(float(it.x), float(it.y), float(it.z), it.command) for it in h.vehicle.mission])
        whole = {tuple(initial)}  # every mission the vehicle may hold afterwards
        plan = [None, None]  # per ground station: (count, tag) of its transfer
        requested = [[], []]
        last_item = [None, None]
        for n, (kind, who, k) in enumerate(steps):
            client = clients[who]
            requested[who] += [m.seq for m in client.receive(0.005) if m.get_type() == "MISSION_REQUEST_INT"]
            if kind == "count":
                tag = 10 + n
                plan[who] = (k, tag)
                requested[who] = []
                whole.add(tuple((float(_item(s, tag)[9]), float(_item(s, tag)[10]), float(tag), _item(s, tag)[2])
                                for s in range(k)))
                client.send_msg(mavlink.MAVLink_mission_count_message(1, 1, k, 0))
            elif kind == "clear":
                whole.add(())
                client.send_msg(mavlink.MAVLink_mission_clear_all_message(1, 1, 0))
            elif plan[who] is not None and kind in ("answer", "item", "repeat"):
                count, tag = plan[who]
                if kind == "answer":
                    end = time.monotonic() + 0.3
                    for _ in range(k):
                        while not requested[who] and time.monotonic() < end:
                            requested[who] += [m.seq for m in client.receive(0.01)
                                               if m.get_type() == "MISSION_REQUEST_INT"]
                        if not requested[who]:
                            break
                        seqs = [requested[who].pop(0)]
                        for seq in seqs:
                            if 0 <= seq < count:
                                last_item[who] = _item(seq, tag)
                                client.send_msg(mavlink.MAVLink_mission_item_int_message(1, 1, *last_item[who], 0))
                elif kind == "item" and 0 <= k < max(count, 1):
                    last_item[who] = _item(k, tag)
                    client.send_msg(mavlink.MAVLink_mission_item_int_message(1, 1, *last_item[who], 0))
                elif kind == "repeat" and last_item[who] is not None:
                    client.send_msg(mavlink.MAVLink_mission_item_int_message(1, 1, *last_item[who], 0))
        time.sleep(0.25)  # past MIS_XFER_TIMEOUT x MIS_XFER_RETRIES: every abandoned transfer ends
        assert first.alive()
        held = tuple(h.call(lambda: [(float(it.x), float(it.y), float(it.z), it.command) for it in h.vehicle.mission]))
        assert held in whole, f"a partial or mixed mission was stored: {held}"
        # what a ground station downloads is what is held
        first.seen.clear()
        first.send_msg(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
        count = first.wait(lambda m: m.get_type() == "MISSION_COUNT")
        assert count is not None and count.count == len(held)
        assert new_errors(h, before) == []
    finally:
        second.close()


def test_ignored_input_is_counted_per_reason(chaos):
    h, client = chaos
    before = dict(h.server.rejections.counts)
    good = frame(mavlink.MAVLINK_MSG_ID_HEARTBEAT, bytes(9))
    for i in range(20):
        client.send(b"hello, not MAVLink %d" % i)
        client.send(good[:-1] + bytes([good[-1] ^ 0xFF]))  # the CRC broken
    assert client.alive()
    client.send_msg(mavlink.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", math.nan, 9))
    assert client.wait(lambda m: m.get_type() == "PARAM_ERROR" and m.param_id == "MIS_TAKEOFF_ALT")
    client.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "MIS_TAKEOFF_ALT")
    told = "".join(m.text for m in client.seen if m.get_type() == "STATUSTEXT")
    assert "Parameter not set: MIS_TAKEOFF_ALT: expected a finite number, got nan" in told, told
    after = h.server.rejections.counts
    assert after["bytes that are not MAVLink"] - before.get("bytes that are not MAVLink", 0) >= 20
    assert after["frames with a bad CRC"] - before.get("frames with a bad CRC", 0) >= 20
    assert after["PARAM_SET values refused"] - before.get("PARAM_SET values refused", 0) == 1


def test_rejections_are_told_in_one_line_at_most_every_period():
    r = Rejections(every=10.0)
    assert r.news(0.0) is None
    r.count("frames with a bad CRC", 1200)
    r.count("bytes that are not MAVLink", 34)
    assert r.news(1.0) == "ignored since start: 1200 frames with a bad CRC, 34 bytes that are not MAVLink"
    r.count("frames with a bad CRC", 5)
    assert r.news(5.0) is None  # too soon
    assert r.news(11.0) == "ignored since the last 10 s: 5 frames with a bad CRC"
    assert r.news(30.0) is None  # nothing new
    assert r.total == 1239


def test_a_refusal_names_a_value_near_the_largest_float32_without_failing():
    """Found by test_param_set_any_value_and_type_leaves_a_legal_value: the shortest text of a value
    near float32's largest rounded past it (3.4e38 -> '4e+38') and packing it raised."""
    from companion.params import Param, ParamError
    largest = struct.unpack("<f", struct.pack("<f", 3.4028e38))[0]
    with pytest.raises(ParamError, match=r"3\.4028e\+38 is above the maximum 10"):
        Param("X_TEST", 1.0, "", "a test parameter", max=10.0).check(largest)
