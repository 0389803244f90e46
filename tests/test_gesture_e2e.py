"""GESTURE end to end, as a user flies it from two terminals: `quatstack up gesture_session --speed 1`
starts the simulator and the companion process (its armband socket on loopback); a ground station
selects GESTURE and arms; the vehicle climbs, locked; then `quatstack armband --synthetic` (a real
process) sends the band's datagrams over UDP: a double tap unlocks, a tilt steers, and a double tap
followed by up-down-up asks for two loops; then `quatstack gcs loops 1` (a second ground station, on
a second link of the companion) asks for one more. The ground station sees the mode in the
HEARTBEAT, every stage as STATUSTEXT, the loops counted in GST_DONE, and three full pitch turns in
the attitude it is sent (ATTITUDE_QUATERNION at 50 Hz, counted by missions/gesture_metrics.py), the
vehicle hovering at its height between them."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np

from companion.modes.gesture import GESTURE_MAIN
from firmware_bridge.frames import quat_from_ned
from missions.gcs_client import GcsClient
from missions.gesture_metrics import count_loops
from missions.launcher import Launch, free_udp_port
from vocabulary import px4_modes

GESTURE = px4_modes.encode(GESTURE_MAIN, 0)
SET_MESSAGE_INTERVAL, ATTITUDE_QUATERNION, LOCAL_POSITION_NED = 511, 31, 32
SCRIPT = ("rest for 1; double_tap; rest for 1; tilt right 30 for 2; rest for 1.5; "
          "double_tap; up_down_up; rest for 3")


class Station(GcsClient):
    """The product's ground station, keeping every message it hears."""

    def __init__(self, port: int):
        super().__init__(f"udpin:127.0.0.1:{port}", sysid=1, timeout=20.0)
        self.received = []
        self._on_message = lambda msg, now: self.received.append(msg)

    def wait_until(self, done, seconds: float, what: str) -> None:
        for _ in self._pump(time.monotonic() + seconds):
            if done():
                return
        raise AssertionError(f"{what}: not within {seconds} s; the vehicle said {self.state.statustexts[-6:]}")

    def said(self, words: str) -> bool:
        return any(words in text for text in self.state.statustexts)

    def named(self, name: str) -> list:
        return [m.value for m in self.received if m.get_type().startswith("NAMED_VALUE") and m.name == name]

    def of_type(self, kind: str) -> list:
        return [m for m in self.received if m.get_type() == kind]


def test_quatstack_up_and_quatstack_armband_fly_a_gesture_session_with_two_loops(tmp_path):
    second = free_udp_port()  # where `quatstack gcs` listens, as a second ground station
    with Launch("gesture_session", speed=1.0, gcs_port=None, api_base=None, sim_base=0,
                state_root=tmp_path / "state", extra_links=[f"udpout:127.0.0.1:{second}"]) as launch:
        with Station(launch.gcs_port) as gcs:
            assert gcs.wait_ready(30.0), "pre-arm checks never passed"
            for msg_id in (ATTITUDE_QUATERNION, LOCAL_POSITION_NED):
                gcs.command(SET_MESSAGE_INTERVAL, (msg_id, 20_000))  # 50 Hz: a loop is ~0.5 s
            name, confirmed = gcs.set_mode("GESTURE")
            assert confirmed and gcs.state.custom_mode == GESTURE
            assert gcs.arm()
            gcs.wait_until(lambda: gcs.said("Gesture: at altitude"), 30.0, "the climb to GST_ALT")
            sender = subprocess.Popen(  # another terminal: the band's program
                [sys.executable, "-m", "missions.cli", "armband", "--synthetic", SCRIPT,
                 "--to", f"udp:127.0.0.1:{launch.armband_ports[0]}", "--quiet"],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:  # the ground station keeps listening (and sending its heartbeat) meanwhile
                gcs.wait_until(lambda: sender.poll() is not None, 60.0, "the band's script sent")
            finally:
                sender.kill()
            assert sender.returncode == 0, sender.stderr.read()
            gcs.wait_until(lambda: 2 in gcs.named("GST_DONE"), 30.0, "two loops flown")
            gcs.wait_until(lambda: gcs.said("Gesture: locked (band lost)"), 5.0, "the band's silence locks")
            other = subprocess.Popen([sys.executable, "-m", "missions.cli", "gcs", "--connect",
                                      f"udpin:127.0.0.1:{second}", "--timeout", "20", "loops", "1"],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:
                gcs.wait_until(lambda: other.poll() is not None, 60.0, "quatstack gcs loops 1 answered")
            finally:
                other.kill()
            out, err = other.communicate()
            assert other.returncode == 0 and "1 loop accepted" in out, err
            gcs.wait_until(lambda: 3 in gcs.named("GST_DONE"), 30.0, "the third loop flown")
            assert launch.alive(), launch.exited()
            assert gcs.state.custom_mode == GESTURE
    texts = gcs.state.statustexts
    said = [next(i for i, t in enumerate(texts) if words in t)
            for words in ("Gesture: climbing, locked", "Gesture: at altitude", "Gesture: unlocked",
                          "Gesture: 2 loops")]
    assert said == sorted(said), texts
    assert max(gcs.named("GST_PHR")) > 3.0  # the tilt right steered the reference (deg)
    assert max(gcs.named("GST_LOOPS")) == 2 and gcs.named("GST_LOOPS")[-1] == 1
    quats = np.array([quat_from_ned((m.q1, m.q2, m.q3, m.q4)) for m in gcs.of_type("ATTITUDE_QUATERNION")])  # thesis frame
    assert count_loops(quats) == 3
    heights = [-m.z for m in gcs.of_type("LOCAL_POSITION_NED")]
    assert min(heights[len(heights) // 2:]) > 1.5 - 0.25  # no height lost below GST_ALT's hover
    assert all(math.isfinite(h) for h in heights)
