"""GESTURE over real MAVLink (the onboard process on the in-process bridge, tests/vehicle_harness.py):
a ground station selects it by its PX4 number 14:0, arms, sees it climb locked (STATUSTEXT,
NAMED_VALUE_INT GST_LOCK), asks for loops with MAV_CMD_USER_1 and sees GST_DONE count them, and its
joystick's MANUAL_CONTROL overrides the band."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).parent))

from companion.modes.gesture import GESTURE_MAIN, MAV_CMD_USER_1  # noqa: E402
from vehicle_harness import Harness, MiniGcs  # noqa: E402
from vocabulary import px4_modes  # noqa: E402

GESTURE = px4_modes.encode(GESTURE_MAIN, 0)
DENIED, ACCEPTED = 2, 0


def test_a_ground_station_flies_gesture_loops_and_overrides_with_its_joystick(tmp_path):
    with Harness(tmp_path / "state", airframe="ardrone2", params={"GST_ALT": 4.0}) as h:
        g = MiniGcs(h.port)
        try:
            g.connect()
            g.wait_until(lambda: not h.vehicle.prearm_failures(), 5.0, "ready")
            assert g.command(MAV_CMD_USER_1, 1) == DENIED  # not in GESTURE
            g.wait_text("Gesture loops denied: not in GESTURE mode")
            assert g.set_mode(GESTURE_MAIN, 0) == ACCEPTED  # disarmed: selected, entered on arming
            assert g.command(400, 1) == ACCEPTED
            g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.custom_mode == GESTURE)
            g.wait_text("Gesture: climbing, locked")
            g.wait("NAMED_VALUE_INT", lambda m: m.name == "GST_LOCK" and m.value == 1)
            g.wait_text("Gesture: at altitude", timeout=20.0)
            assert g.command(MAV_CMD_USER_1, 1) == ACCEPTED
            g.wait_text("Gesture: 1 loop")
            g.wait("NAMED_VALUE_INT", lambda m: m.name == "GST_DONE" and m.value == 1, timeout=30.0)
            for _ in range(5):  # a joystick's pitch stick: the override at once
                g.mav.manual_control_send(1, 400, 0, 500, 0, 0)
                g.pump(0.02)
            g.wait_text("Gesture: joystick override")
            g.wait("NAMED_VALUE_INT", lambda m: m.name == "GST_OVR" and m.value == 1)
            g.wait_text("Gesture: back to the band (joystick lost)", timeout=10.0)
        finally:
            g.close()


def test_quatstack_armband_over_udp_unlocks_and_asks_for_a_loop_the_gcs_sees(tmp_path):
    """End to end: `quatstack armband --synthetic` (a real process) sends the band's datagrams to the
    onboard process's armband socket; GESTURE unlocks, a double tap with no gesture asks for one loop,
    the ground station sees the texts and GST_DONE, and the band falling silent locks it again."""
    script = "rest for 0.5; double_tap; rest for 1; double_tap; rest for 2.5"
    with Harness(tmp_path / "state", airframe="ardrone2", params={"GST_ALT": 3.0},
                 armband="udpin:127.0.0.1:0") as h:
        g = MiniGcs(h.port)
        try:
            g.connect()
            g.wait_until(lambda: not h.vehicle.prearm_failures(), 5.0, "ready")
            assert g.set_mode(GESTURE_MAIN, 0) == ACCEPTED and g.command(400, 1) == ACCEPTED
            g.wait_text("Gesture: at altitude", timeout=20.0)
            port = h.process.armband.address[1]
            sender = subprocess.Popen([sys.executable, "-m", "missions.cli", "armband", "--synthetic", script,
                                       "--to", f"udp:127.0.0.1:{port}"], cwd=Path(__file__).parents[1],
                                      env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])},
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:
                g.wait_text("Gesture: unlocked", timeout=15.0)
                g.wait_text("Gesture: 1 loop", timeout=10.0)
                g.wait("NAMED_VALUE_INT", lambda m: m.name == "GST_DONE" and m.value == 1, timeout=30.0)
                out, err = sender.communicate(timeout=20.0)
                assert sender.returncode == 0, err
            finally:
                sender.kill()
            g.wait_text("Gesture: locked (band lost)", timeout=5.0)
            g.wait("NAMED_VALUE_INT", lambda m: m.name == "GST_LOCK" and m.value == 1)
        finally:
            g.close()
