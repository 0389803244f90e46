"""Bad input that must leave a legal state behind, over real UDP into the real onboard process
(the vehicle harness): PARAM_SET with any value and type leaves a legal value held, and a refused
one gets PARAM_ERROR and a reason naming the parameter; mission transfers from two ground stations,
out of order, duplicated, abandoned, store only whole missions.

Its own module, so that its vehicle does not share the machine with the chaos vehicle of
tests/test_fuzz_mavlink.py (module fixtures live until their module ends).
"""

from __future__ import annotations

import math
import os
import struct
import time

import pytest
from hypothesis import given, strategies as st

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from fuzz_client import Client, fuzz, new_errors  # noqa: E402
from fuzz_frames import FUZZ_SYSID  # noqa: E402
from missions.launcher import free_udp_port  # noqa: E402
from vehicle_harness import Harness  # noqa: E402


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """A vehicle for the PARAM and mission properties (kept sane: every change is undone).
    Paced at real time: nothing here needs flight time, and a vehicle flying as fast as the
    machine allows takes the core its clients need."""
    port = free_udp_port()
    h = Harness(tmp_path_factory.mktemp("clean") / "state", links=[f"udpin:127.0.0.1:{port}"],
                params={"MIS_XFER_TIMEOUT": 0.1, "MIS_XFER_RETRIES": 2}, speed=1.0).start()
    client = Client(port)
    assert client.alive()
    yield h, client
    client.close()
    h.stop()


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


def test_a_refusal_names_a_value_near_the_largest_float32_without_failing():
    """Found by test_param_set_any_value_and_type_leaves_a_legal_value: the shortest text of a value
    near float32's largest rounded past it (3.4e38 -> '4e+38') and packing it raised."""
    from companion.params import Param, ParamError
    largest = struct.unpack("<f", struct.pack("<f", 3.4028e38))[0]
    with pytest.raises(ParamError, match=r"3\.4028e\+38 is above the maximum 10"):
        Param("X_TEST", 1.0, "", "a test parameter", max=10.0).check(largest)


def test_repeated_param_list_requests_restart_the_list_rather_than_multiply_it(clean):
    """Forty PARAM_REQUEST_LISTs in one burst (the fuzzer sent them): the client gets the list about
    once, every index of it, and a PARAM_SET refused right after still gets its PARAM_ERROR."""
    h, client = clean
    n = len(h.server.params)
    request = mavlink.MAVLink_param_request_list_message(1, 1).pack(client.mav)
    client.send(request * 40)
    values = [m for m in client.receive(0.5) if m.get_type() == "PARAM_VALUE"]
    assert {m.param_index for m in values} == set(range(n))
    assert len(values) < 2 * n, f"{len(values)} PARAM_VALUE for a list of {n}"
    client.seen.clear()
    client.send_msg(mavlink.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", math.nan, 9))
    assert client.wait(lambda m: m.get_type() == "PARAM_ERROR" and m.param_id == "MIS_TAKEOFF_ALT")
