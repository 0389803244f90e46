"""MAVProxy (PyPI `mavproxy`), scripted through its stdin, drives the vehicle as it would PX4 SITL
(`--master=udpin:...`, the vehicle sending to it): fetch the parameter list, set a mode, `param set` /
`param show`, `wp load` a QGC WPL file, `wp list`, arm and disarm, fly the loaded mission (`long
MISSION_START`) to its landing, fly it again and bring it home
(`long NAV_RETURN_TO_LAUNCH`).

MAVProxy 1.8.75 with pymavlink 2.4.50 cannot change a PX4 vehicle's mode with `mode NAME`: pymavlink's
set_mode_px4 is handed the (base, main, sub) tuple of its PX4 mode map and fails with "required argument
is not a float" — against PX4 itself too; its `rtl` fails the same way ("Unknown command 'rtl'" after that
error).  The test sets modes the way that works with PX4: `long DO_SET_MODE 1 MAIN SUB`, and
`long NAV_RETURN_TO_LAUNCH`.
"""

import math
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("MAVProxy")
sys.path.insert(0, str(Path(__file__).parent))
from vehicle_harness import ORIGIN, Harness  # noqa: E402


MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent)) or shutil.which("mavproxy.py")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class MavproxyProcess:
    def __init__(self, port: int, cwd: Path, modules: str = "log,wp,param,arm,mode,cmdlong,misc"):
        self.lines: list[str] = []
        self.proc = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{port}", "--no-state", "--nowait",
             f"--default-modules={modules}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd,
            env={**os.environ, "MAVLINK20": "1"})
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def expect(self, fragment: str, timeout: float = 5.0, start: int = 0) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in self.lines[start:]:
                if fragment in line:
                    return line
            time.sleep(0.05)
        raise AssertionError(f"MAVProxy never printed {fragment!r}; last lines: {self.lines[-8:]}")

    def send(self, command: str, expect: str | None = None, timeout: float = 5.0) -> str | None:
        start = len(self.lines)
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return self.expect(expect, timeout, start) if expect else None

    def close(self):
        try:
            self.proc.stdin.close()
            self.proc.wait(5)
        except (subprocess.TimeoutExpired, BrokenPipeError, OSError):
            self.proc.kill()
            self.proc.wait(5)


@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py not installed")
def test_mavproxy_scripted_session(tmp_path):
    port = free_udp_port()
    lat1 = ORIGIN[0] + 3e-5  # ~3.3 m north
    wpl = tmp_path / "mission.waypoints"
    wpl.write_text(
        "QGC WPL 110\n"
        f"0\t1\t0\t16\t0\t0\t0\t0\t{ORIGIN[0]}\t{ORIGIN[1]}\t{ORIGIN[2]}\t1\n"
        "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t2.5\t1\n"
        f"2\t0\t3\t16\t0\t0.5\t0\t0\t{lat1:.7f}\t{ORIGIN[1]}\t3.0\t1\n"
        "3\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1\n")
    h = Harness(tmp_path / "state", links=[f"udpout:127.0.0.1:{port}"]).start()
    mp = MavproxyProcess(port, tmp_path)
    try:
        mp.expect("Detected vehicle 1:1", 15.0)
        fetched = mp.expect("Received", 15.0)  # the whole parameter list, fetched on connect
        assert re.search(r"Received (\d+) parameters", fetched).group(1) == str(len(h.server.params))
        v = h.vehicle

        mp.send("long DO_SET_MODE 1 4 6", "DO_SET_MODE: ACCEPTED")  # AUTO.LAND
        mp.expect("Mode LAND")
        assert v.nav_mode == "LAND"
        mp.send("long DO_SET_MODE 1 4 3", "DO_SET_MODE: ACCEPTED")  # AUTO.LOITER (Hold)
        mp.expect("Mode LOITER")
        assert v.nav_mode == "HOLD"

        def param_set(name, value):
            mp.send(f"param set {name} {value}")
            end = time.monotonic() + 5.0
            while v.params[name] != value and time.monotonic() < end:
                time.sleep(0.05)
            assert v.params[name] == value
            time.sleep(0.2)  # MAVProxy updates its copy from the PARAM_VALUE answer
            line = mp.send(f"param show {name}", f"{name} ")
            return re.search(rf"{name}\s+([-+0-9.eE]+)", line).group(1)  # the prompt may share the line

        assert param_set("MIS_TAKEOFF_ALT", 4.5) == "4.5"
        assert param_set("FS_GCS_ACT", 2) == "2"  # INT32 (MAVProxy's encoding is recognised)

        mp.send(f"wp load {wpl}", "MISSION_ACK: TYPE_MISSION: ACCEPTED")
        assert [item.command for item in v.mission] == [16, 22, 16, 21]
        start = len(mp.lines)
        mp.send("wp list")
        mp.expect("21 3 ", 5.0, start)  # the last item printed: NAV_LAND, relative-altitude frame
        listed = [line for line in mp.lines[start:] if " cur=" in line and " auto=" in line]
        assert len(listed) == 4 and f"{lat1:.7f}" in listed[2]

        mp.send("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED")
        assert v.armed
        mp.send("disarm", "COMPONENT_ARM_DISARM: ACCEPTED")
        assert not v.armed

        # fly the loaded mission: take off, the waypoint, land where it is, disarm
        mp.send("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED")
        start = len(h.truth_log)
        mp.send("long MISSION_START 0 0", "MISSION_START: ACCEPTED")
        end = time.monotonic() + 30.0
        while v.armed and time.monotonic() < end:
            time.sleep(0.05)
        assert not v.armed, "the mission never ended"
        mp.expect("Mission finished", 5.0)
        path = [p for _, p in h.truth_log[start:]]
        waypoint = v.item_position(v.mission[2])
        assert min(math.dist(p, waypoint) for p in path) <= 0.5  # the item's acceptance radius
        assert path[-1][2] < 0.15

        # the finished mission starts over; past the waypoint, RTL brings it home instead of landing there
        mp.send("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED")
        mp.send("long MISSION_START 0 0", "MISSION_START: ACCEPTED")
        end = time.monotonic() + 30.0
        while v.mission_current < 3 and time.monotonic() < end:
            time.sleep(0.02)
        assert v.mission_current == 3, "never passed the waypoint"
        mp.send("long NAV_RETURN_TO_LAUNCH", "NAV_RETURN_TO_LAUNCH: ACCEPTED")
        mp.expect("RTL>")  # MAVProxy's prompt names the mode it sees in the HEARTBEAT
        end = time.monotonic() + 30.0
        while v.armed and time.monotonic() < end:
            time.sleep(0.05)
        assert not v.armed, "never came home"
        home = h.truth().p
        assert math.hypot(home[0] - v.home[0], home[1] - v.home[1]) < 0.5 and home[2] < 0.15
    finally:
        mp.close()
        h.stop()


@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py not installed")
def test_mavproxy_flies_gesture_loops_by_user_1(tmp_path):
    """MAVProxy selects GESTURE (`long DO_SET_MODE 1 14 0`), arms, and asks for two loops with
    `long USER_1 2` (MAV_CMD_USER_1, docs/GESTURES.md); the vehicle flies them and says so."""
    port = free_udp_port()
    h = Harness(tmp_path / "state", airframe="ardrone2", params={"GST_ALT": 3.0},
                links=[f"udpout:127.0.0.1:{port}"]).start()
    mp = MavproxyProcess(port, tmp_path)
    try:
        mp.expect("Detected vehicle 1:1", 15.0)
        mp.send("long USER_1 2", "USER_1: DENIED")  # not in GESTURE yet
        mp.send("long DO_SET_MODE 1 14 0", "DO_SET_MODE: ACCEPTED")
        mp.send("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED")
        mp.expect("Gesture: at altitude", 30.0)
        mp.send("long USER_1 2", "USER_1: ACCEPTED")
        mp.expect("Gesture: 2 loops")
        mp.expect("Gesture: loops done (2 in all), hovering", 30.0)
        gesture = h.vehicle.manager.modes["GESTURE"]
        assert gesture.loops_done == 2 and h.vehicle.nav_mode == "GESTURE"
        assert abs(h.truth().p[2] - 3.0) < 0.3  # hovering again at GST_ALT
    finally:
        mp.close()
        h.stop()
