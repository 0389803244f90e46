"""Bad input on the companion's GCS link, over real UDP into the real onboard process (the vehicle
harness: Onboard + Vehicle + MavlinkServer flying the in-process world).

Property everywhere: the process keeps answering (a PARAM_REQUEST_READ sent after the bad input
gets its PARAM_VALUE: the datagrams before it were handled, and the loop is alive) and no handler
raised (`handler_errors` stays empty).  Per message id: every id pymavlink's common dialect knows,
CRC-valid, with random, truncated, oversize, all-zero and all-ones payloads, in MAVLink 2 and 1.
Per field: for every message the server handles, hypothesis draws each field from its type's
extremes (NaN, +-inf, the integer limits) or its range, addressed to the vehicle so that the
handler is reached.  (PARAM_SET values and mission transfers: tests/test_fuzz_transfers.py.)
"""

from __future__ import annotations

import math
import os
import socket
import struct
import time

import pytest
from hypothesis import given, strategies as st

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion import mavlink_server  # noqa: E402
from companion.rejections import Rejections  # noqa: E402
from fuzz_client import Client, fuzz, new_errors  # noqa: E402
from fuzz_frames import (MESSAGES, field_values, for_us, frame, frame_v1, payload_from_fields,  # noqa: E402
                         payload_size)
from missions.launcher import free_udp_port  # noqa: E402
from vehicle_harness import Harness  # noqa: E402

HANDLED = sorted(mavlink.mavlink_map[mid].msgname for mid in MESSAGES
                 if mavlink.mavlink_map[mid].msgname in mavlink_server._HANDLERS)
MSGID = {cls.msgname: mid for mid, cls in MESSAGES.items()}
# a transfer in progress, so that the items' checks are reached
BEFORE = {"MISSION_ITEM": mavlink.MAVLink_mission_count_message(1, 1, 3, 0),
          "MISSION_ITEM_INT": mavlink.MAVLink_mission_count_message(1, 1, 3, 0)}


@pytest.fixture(scope="module")
def chaos(tmp_path_factory):
    """A vehicle that takes every kind of bad input; a fixed port, so a fuzzed reboot keeps it.
    SIGN_SETUP 0: a fuzzed SETUP_SIGNING from this computer would otherwise give it a random key
    (as the operator's first setup may, docs/mavlink.md), and every unsigned frame after would be
    refused (tests/test_signing.py covers the setup).
    Paced at real time: nothing here needs flight time, and a vehicle flying as fast as the
    machine allows takes the core its clients need."""
    port = free_udp_port()
    h = Harness(tmp_path_factory.mktemp("chaos") / "state", links=[f"udpin:127.0.0.1:{port}"],
                params={"SIGN_SETUP": 0}, speed=1.0).start()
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
