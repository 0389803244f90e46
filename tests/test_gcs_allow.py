"""GCS_ALLOW1..4 (companion/gcs_allow.py) over real loopback UDP: a station the list does not name is
answered DENIED (COMMAND_ACK, MISSION_ACK, PARAM_ERROR) with a STATUSTEXT saying why, may still read,
and cannot empty the list; a listed station commands."""

from __future__ import annotations

import os

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as m  # noqa: E402

from companion import gcs_allow  # noqa: E402
from companion.params import ParamSet  # noqa: E402
from vehicle_harness import Harness, MiniGcs  # noqa: E402

ARM = m.MAV_CMD_COMPONENT_ARM_DISARM


class StationAs(MiniGcs):
    """The test ground station speaking as system `sysid` (the product's is 255)."""

    def __init__(self, port: int, sysid: int):
        super().__init__(port, timeout=2.0)
        self.mav.srcSystem = sysid

    def _for_us(self, msg) -> bool:
        return getattr(msg, "target_system", 0) in (0, self.mav.srcSystem)


def test_the_rule():
    params = ParamSet(gcs_allow.PARAMS)
    assert gcs_allow.may_command(params, 255) and gcs_allow.may_command(params, 7)  # all 0: anyone
    params.set("GCS_ALLOW3", 200)
    assert gcs_allow.may_command(params, 200) and not gcs_allow.may_command(params, 255)
    assert gcs_allow.denial_text("Arm", 255, params) == "Arm denied: system 255 is not allowed (GCS_ALLOW: 200)"


@pytest.fixture(scope="module")
def allow_200(tmp_path_factory):
    h = Harness(tmp_path_factory.mktemp("allow") / "state", params={"GCS_ALLOW1": 200}).start()
    yield h
    h.stop()


def test_an_unlisted_station_is_denied_with_a_reason(allow_200):
    h = allow_200
    g = StationAs(h.port, 255)
    try:
        g.connect()
        assert g.command(ARM, 1) == m.MAV_RESULT_DENIED and not h.vehicle.armed
        g.wait_text("Command 400 denied: system 255 is not allowed (GCS_ALLOW: 200)")
        assert g.set_mode(4, 6) == m.MAV_RESULT_DENIED and h.vehicle.nav_mode != "LAND"  # DO_SET_MODE AUTO.LAND
        assert g.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0) == m.MAV_RESULT_DENIED
        g.mav.mission_count_send(1, 1, 1, 0)
        assert g.wait("MISSION_ACK").type == m.MAV_MISSION_DENIED
        g.wait_text("MISSION_COUNT denied: system 255")
        g.mav.param_set_send(1, 1, b"GCS_ALLOW1", 0.0, m.MAV_PARAM_TYPE_INT32)
        assert g.wait("PARAM_ERROR").error == m.MAV_PARAM_ERROR_PERMISSION_DENIED
        assert h.vehicle.params["GCS_ALLOW1"] == 200
        # reading is not commanding: messages on request, parameters, the mission list
        assert g.command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == m.MAV_RESULT_ACCEPTED
        assert g.param_get("GCS_ALLOW1").param_id == "GCS_ALLOW1"
        g.mav.mission_request_list_send(1, 1, 0)
        assert g.wait("MISSION_COUNT").count == len(h.vehicle.mission)
    finally:
        g.close()


def test_a_listed_station_commands(allow_200):
    h = allow_200
    g = StationAs(h.port, 200)
    try:
        g.connect()
        assert g.command(ARM, 1) == m.MAV_RESULT_ACCEPTED and h.vehicle.armed
        assert g.command(ARM, 0) == m.MAV_RESULT_ACCEPTED and not h.vehicle.armed
        assert g.set_mode(4, 3) == m.MAV_RESULT_ACCEPTED  # AUTO.LOITER (Hold)
        g.mav.mission_count_send(1, 1, 0, 0)  # an empty mission: a write, accepted
        assert g.wait("MISSION_ACK").type == m.MAV_MISSION_ACCEPTED
    finally:
        g.close()
