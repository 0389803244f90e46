"""The world model: other MAVLink systems a companion hears (the simulator's ground targets), kept
by the planner loop; the ground target broadcast of `quatstack sitl` learnt end to end."""

import pytest
from sitl_harness import run_with_companion

from companion.contacts import Contacts

MAV_TYPE_GROUND_ROVER, MAV_STATE_ACTIVE, MAV_STATE_EMERGENCY = 10, 4, 6

FIELD = """
name = "field"
seed = 3
[[vehicles]]
airframe = "thesis_quad"
position = [0.0, 0.0, 0.0]
[vehicles.mocap]
rate = 100.0
[[targets]]
name = "ugv"
position = [1.0, 1.0]
waypoints = [[5.0, 1.0]]
speed = 0.8
"""


def test_contacts_keep_the_last_report_carry_it_forward_and_expire():
    contacts = Contacts()
    contacts.heard(0.0, 200, kind=MAV_TYPE_GROUND_ROVER, status=MAV_STATE_ACTIVE)
    contacts.heard(1.0, 200, p=(1.0, 2.0, 0.0), v=(0.5, 0.0, 0.0))
    c = contacts.get(200)
    assert c.kind == MAV_TYPE_GROUND_ROVER and c.position_at(3.0) == pytest.approx((2.0, 2.0, 0.0))
    assert c.status == MAV_STATE_ACTIVE  # a position report keeps the HEARTBEAT's status
    contacts.heard(1.2, 200, kind=MAV_TYPE_GROUND_ROVER, status=MAV_STATE_EMERGENCY)
    assert c.status == MAV_STATE_EMERGENCY and c.t == 1.0
    contacts.heard(1.5, 201, p=(0.0, 0.0, 0.0))
    assert [x.sysid for x in contacts.fresh(2.0, 0.6)] == [201]
    assert contacts.expire(6.2, 5.0) == [200] and len(contacts) == 1
    assert contacts.expire(0.5, 5.0) == [201]  # a clock that went back: forget, do not keep for ever


def test_a_companion_learns_the_ground_target_from_the_simulators_broadcast(tmp_path):
    seen = []

    def on_tick(frame, vehicle, onboard):
        contact = vehicle.contacts.get(200)
        if contact is not None and contact.p is not None:
            seen.append((frame.t, contact.kind, contact.t, contact.p, contact.v, contact.status))

    run_with_companion(tmp_path, FIELD, 3.0, on_tick=on_tick)
    assert seen, "the target was never heard"
    t, kind, heard, p, v, status = seen[-1]
    assert kind == MAV_TYPE_GROUND_ROVER and t - heard <= 0.11  # 10 Hz position broadcast
    assert status == MAV_STATE_ACTIVE  # its HEARTBEAT's system_status, through the sitl bridge
    assert heard > 2.5
    # on its way from (1, 1) to (5, 1) at 0.8 m/s, on the ground (local thesis frame, about the origin)
    assert p == pytest.approx((1.0 + 0.8 * heard, 1.0, 0.0), abs=0.05)
    assert v == pytest.approx((0.8, 0.0, 0.0), abs=0.02)
