"""The THROW mode (companion/modes/throw.py): entered from a ground station over MAVLink and from
`quatstack gcs mode THROW`, its stages on the wire (STATUSTEXT, NAMED_VALUE_INT THR_STAGE), and the
disarm of a vehicle never thrown.  Throws with the simulated hand: tests/test_throw_hand.py."""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).parent))

from companion.modes import throw as throw_mode  # noqa: E402
from missions import gcs_cli  # noqa: E402
from vehicle_harness import Harness, MiniGcs  # noqa: E402
from vocabulary import px4_modes  # noqa: E402

THROW = px4_modes.encode(throw_mode.THROW_MAIN, 0)


def test_a_ground_station_selects_throw_by_name_and_number_and_sees_its_stages(tmp_path):
    with Harness(tmp_path / "state", params={"TH_WAIT_TOUT": 3.0}) as h:
        g = MiniGcs(h.port)
        try:
            g.connect()
            g.wait_until(lambda: not h.vehicle.prearm_failures(), 5.0, "ready")
            # `quatstack gcs mode THROW`, disarmed: shown, and entered on arming
            assert gcs_cli.main(["gcs", "--connect", f"udpout:127.0.0.1:{h.port}", "mode", "THROW"]) == 0
            assert h.vehicle.selected == "THROW" and not h.vehicle.armed
            assert g.command(400, 1) == 0  # arm
            hb = g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.base_mode & 128)
            assert hb.custom_mode == THROW and h.vehicle.mode == "THROW"
            g.wait("NAMED_VALUE_INT", lambda m: m.name == "THR_STAGE" and m.value == throw_mode.WAITING)
            g.wait("NAMED_VALUE_FLOAT", lambda m: m.name == "THR_GMU" and m.value < 1e-3)
            g.wait_text("Throw: waiting")
            # nobody throws it: disarmed after TH_WAIT_TOUT (flight clock)
            g.wait_text("Throw: not thrown within 3 s: disarmed", timeout=20.0)
            g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and not m.base_mode & 128)
            # armed on the ground, then DO_SET_MODE with its number; disarming while it waits works
            assert g.command(400, 1) == 0
            g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.base_mode & 128)
            assert g.set_mode(throw_mode.THROW_MAIN, 0) == 0
            g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.custom_mode == THROW)
            assert g.command(400, 0) == 0 and not h.vehicle.armed
        finally:
            g.close()
