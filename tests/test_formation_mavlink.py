"""FORMATION over real MAVLink (the onboard process on the in-process bridge, tests/vehicle_harness.py):
a ground station selects it by its PX4 number 15:0, arms, sees it climb and plan (STATUSTEXT,
NAMED_VALUE_FLOAT FRM_DTGT), sets the target point with MAV_CMD_USER_2 (COMMAND_INT, local NED),
and declares the vehicle faulty with MAV_CMD_USER_3: it lands and its HEARTBEAT says EMERGENCY."""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).parent))

from companion.modes.formation import FORMATION_MAIN, MAV_CMD_USER_2, MAV_CMD_USER_3  # noqa: E402
from vehicle_harness import Harness, MiniGcs  # noqa: E402
from vocabulary import px4_modes  # noqa: E402

FORMATION = px4_modes.encode(FORMATION_MAIN, 0)
LAND = px4_modes.encode(px4_modes.AUTO, px4_modes.AUTO_LAND)
DENIED, ACCEPTED = 2, 0
MAV_FRAME_LOCAL_NED, MAV_STATE_ACTIVE, MAV_STATE_EMERGENCY = 1, 4, 6


def test_a_ground_station_flies_formation_sets_its_target_and_declares_it_faulty(tmp_path):
    with Harness(tmp_path / "state", airframe="ardrone2", controller="formation_pd",
                 params={"FRM_ALT": 2.0, "FRM_D_TGT": 1.5}) as h:
        g = MiniGcs(h.port)
        try:
            g.connect()
            g.wait_until(lambda: not h.vehicle.prearm_failures(), 5.0, "ready")
            # the target first, while disarmed: 3 m north, 1 m west (local NED: y east)
            assert g.command_int(MAV_CMD_USER_2, MAV_FRAME_LOCAL_NED, x=30000, y=-10000) == ACCEPTED
            g.wait_text("Formation: target set (3.0, 1.0)")
            assert g.command(MAV_CMD_USER_3, 5) == DENIED
            g.wait_text("param1 must be 1 (faulty) or 0 (cleared)")
            assert g.set_mode(FORMATION_MAIN, 0) == ACCEPTED  # disarmed: selected, entered on arming
            assert g.command(400, 1) == ACCEPTED
            g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.custom_mode == FORMATION
                   and m.system_status == MAV_STATE_ACTIVE)
            g.wait_text("Formation: climbing")
            g.wait_text("Formation: at altitude, planning", timeout=20.0)
            # alone, it flies to 1.5 m from the point (no neighbours heard)
            g.wait("NAMED_VALUE_FLOAT", lambda m: m.name == "FRM_DTGT" and abs(m.value - 1.5) < 0.1, timeout=30.0)
            g.wait("NAMED_VALUE_INT", lambda m: m.name == "FRM_NEIGH" and m.value == 0)
            assert g.command(MAV_CMD_USER_3, 1) == ACCEPTED
            g.wait_text("Faulty: declared by a ground station")
            g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.custom_mode == LAND
                   and m.system_status == MAV_STATE_EMERGENCY)
            g.wait("NAMED_VALUE_INT", lambda m: m.name == "FRM_FAULT" and m.value == 1)
            g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and not m.base_mode & 128
                   and m.system_status == MAV_STATE_EMERGENCY, timeout=30.0)  # landed, disarmed: still faulty
            assert g.command(MAV_CMD_USER_3, 0) == ACCEPTED
            g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.system_status != MAV_STATE_EMERGENCY)
        finally:
            g.close()
