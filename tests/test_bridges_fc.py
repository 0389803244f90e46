"""The px4 and ardupilot bridges: the SET_ATTITUDE_TARGET encoding, the FC emulator's logic, and
whole flights over real sockets — `quatstack sitl`, `quatstack fc-emulator` (PX4 or ArduPilot
flavour) and `quatstack companion --bridge px4|ardupilot` as separate processes, flown by the
ground-station client (take-off to 2 m, one waypoint, land) and checked on the simulator's
ground truth."""

import asyncio
import math
import os
import selectors
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from companion.control.base import VehicleState  # noqa: E402
from firmware_bridge import BridgeError, make_bridge  # noqa: E402
from firmware_bridge.frames import quat_to_ned, rotate, vec_to_ned  # noqa: E402
from firmware_bridge.px4 import decode_attitude_target, encode_attitude_target, pose_from_fc  # noqa: E402
from missions.demo import read_truth  # noqa: E402
from missions.fc_emulator import COPTER_MODES, PX4_MODES, FcCore  # noqa: E402
from vocabulary import px4_modes  # noqa: E402
from missions.gcs_client import CommandRejected, GcsClient  # noqa: E402
from missions.mission_files import make_item  # noqa: E402
from missions.runner import vehicle_model  # noqa: E402
from sitl.airframe import load_airframe  # noqa: E402
from vocabulary.geodesy import geodetic_to_local, local_to_geodetic  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ORIGIN = (49.4179, 2.8261, 40.0)  # demo_field's

unit = st.floats(-1.0, 1.0, allow_nan=False)


# ---- the encoding -----------------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(unit, unit, unit, unit, st.floats(-0.5, 1.5, allow_nan=False))
def test_attitude_target_round_trips_through_frd_ned(w, x, y, z, thrust):
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n < 1e-3:
        return
    q = (w / n, x / n, y / n, z / n)
    q_ned, t_wire = encode_attitude_target(q, thrust)
    assert abs(math.sqrt(sum(c * c for c in q_ned)) - 1.0) < 1e-9 and q_ned[0] >= 0.0
    assert t_wire == min(max(thrust, 0.0), 1.0)
    back, t_back = decode_attitude_target(q_ned, t_wire)
    sign = 1.0 if q[0] >= 0.0 else -1.0  # q and -q are one rotation; the wire carries w >= 0
    assert all(abs(b - sign * a) < 1e-9 for a, b in zip(q, back))
    assert t_back == t_wire
    # the wire quaternion rotates FRD vectors into NED exactly as q rotates FLU into NWU
    v = (0.3, -1.2, 2.0)
    assert all(abs(a - b) < 1e-9 for a, b in zip(rotate(q_ned, vec_to_ned(v)), vec_to_ned(rotate(q, v))))


def test_attitude_target_encoding_of_known_attitudes_and_bad_input():
    assert encode_attitude_target((1.0, 0.0, 0.0, 0.0), 0.5) == ((1.0, 0.0, -0.0, -0.0), 0.5)
    # 90 deg yaw left (north -> west) in the thesis frame is 90 deg yaw to the west in NED: -z
    c = math.sqrt(0.5)
    q_ned, _ = encode_attitude_target((c, 0.0, 0.0, c), 0.2)
    assert q_ned == pytest.approx((c, 0.0, 0.0, -c))
    assert encode_attitude_target((2.0, 0.0, 0.0, 0.0), math.nan)[1] == 0.0  # NaN thrust: motors to 0
    with pytest.raises(BridgeError):
        encode_attitude_target((0.0, 0.0, 0.0, 0.0), 0.5)
    with pytest.raises(ValueError):
        decode_attitude_target((math.nan, 0.0, 0.0, 0.0), 0.5)


def test_fc_estimate_becomes_a_thesis_frame_pose():
    pose = pose_from_fc((1.0, 2.0, -3.0), (0.1, 0.2, -0.3), quat_to_ned((1.0, 0.0, 0.0, 0.0)), (0.01, 0.02, 0.03))
    assert pose.p == (1.0, -2.0, 3.0) and pose.v == (0.1, -0.2, 0.3)
    assert pose.q == (1.0, 0.0, 0.0, 0.0) and pose.w == (0.01, -0.02, -0.03)


def test_make_bridge_builds_the_fc_bridges_and_refuses_what_they_cannot_do():
    for kind in ("px4", "ardupilot"):
        bridge = make_bridge(kind, "/dev/ttyAMA0:921600", px4_order=(0, 1, 2, 3), sysid=1, origin=ORIGIN,
                             request_ground_truth=False)
        assert bridge.wants_attitude and not bridge.lockstep
        with pytest.raises(BridgeError, match="flies its own motors"):
            asyncio.run(bridge.send_motors([0.5] * 4, True))
        with pytest.raises(BridgeError, match="no ground truth"):
            make_bridge(kind, "udpin:127.0.0.1:0", request_ground_truth=True)
        with pytest.raises(BridgeError, match="unknown option"):
            make_bridge(kind, "udpin:127.0.0.1:0", colour="red")


def test_bridge_names_the_autopilot_it_found_when_it_is_the_wrong_one():
    """A real socket: an ArduPilot HEARTBEAT on the link of the px4 bridge."""
    fc = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=1)
    port = fc.port.getsockname()[1]

    async def main():
        bridge = make_bridge("px4", f"udpout:127.0.0.1:{port}", connect_timeout=3.0)
        task = asyncio.create_task(bridge.start())
        deadline = time.monotonic() + 3.0
        while not task.done() and time.monotonic() < deadline:
            if fc.recv_msg() is not None or fc.last_address:
                fc.mav.heartbeat_send(2, 3, 0, 0, 3)  # quadrotor, MAV_AUTOPILOT_ARDUPILOTMEGA
            await asyncio.sleep(0.05)
        with pytest.raises(BridgeError, match="ArduPilot; use --bridge ardupilot"):
            await task
    try:
        asyncio.run(main())
    finally:
        fc.close()


# ---- the emulator's logic (no I/O) --------------------------------------------------------------

def _core(flavour):
    core = FcCore(vehicle_model(load_airframe("thesis_quad")), flavour)
    core.has_estimate = True
    return core


def test_px4_offboard_needs_a_stream_and_falls_back_to_descent_on_loss():
    core = _core("px4")
    offboard = PX4_MODES["OFFBOARD"]
    assert offboard == px4_modes.encode(6, 0) and core.mode == "AUTO_LOITER"
    assert core.command_mode(0.0, offboard)[0] == 2  # denied: no stream
    core.on_target(0.0, (1.0, 0.0, 0.0, 0.0), 0.3)
    assert core.command_mode(0.1, offboard)[0] == 2  # one target is not a stream
    core.on_target(0.1, (1.0, 0.0, 0.0, 0.0), 0.3)
    assert core.command_mode(0.2, offboard)[0] == 0 and core.mode == "OFFBOARD"
    assert core.command_arm(0.2, True)[0] == 0 and core.armed
    hover = VehicleState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    commands = core.step(0.5, 0.004, hover)
    thrust = sum(core.mixer.rotor_thrusts(0.3 * core.full_thrust, (0.0, 0.0, 0.0)))
    assert sum(commands) > 0.0 and thrust == pytest.approx(0.3 * core.full_thrust)
    core.step(1.05, 0.004, hover)  # 0.95 s after the last target: still offboard
    assert core.mode == "OFFBOARD"
    core.step(1.2, 0.004, hover)  # > COM_OF_LOSS_T
    assert core.mode == "AUTO_LAND" and any("lost" in e for e in core.events)
    resting = VehicleState((0.0, 0.0, 0.1), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for k in range(400):
        core.step(1.2 + 0.004 * k, 0.004, resting)
    assert not core.armed  # landed: disarmed after LANDED_TIME


def test_ardupilot_guided_nogps_holds_the_last_target_then_levels():
    core = _core("ardupilot")
    assert core.mode == "STABILIZE" and COPTER_MODES["GUIDED_NOGPS"] == 20
    assert core.command_mode(0.0, 20)[0] == 0  # no stream needed
    assert core.command_mode(0.0, 4)[0] == 3  # GUIDED (with GPS): not flown here
    assert core.command_arm(0.0, True)[0] == 0
    tilted = (math.cos(0.1), math.sin(0.1), 0.0, 0.0)
    core.on_target(0.0, tilted, 0.4)
    state = VehicleState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert sum(core.step(2.9, 0.004, state)) > 0.0  # 2.9 s < GUID_TIMEOUT: still flying the target
    assert core.mode == "GUIDED_NOGPS" and core.target[0] == tilted
    assert core.command_arm(3.0, False)[0] == 0 and not core.armed


# ---- whole flights ------------------------------------------------------------------------------

def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Processes:
    """Child processes in their own sessions; stopped in reverse order with SIGINT, then killed."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.procs: list[subprocess.Popen] = []

    def spawn(self, name: str, args: list[str], pipe: bool = False) -> subprocess.Popen:
        env = {**os.environ, "MAVLINK20": "1", "PYTHONPATH": str(ROOT)}
        err = open(self.log_dir / f"{name}.err", "w")
        proc = subprocess.Popen([sys.executable, *args], stdout=subprocess.PIPE if pipe else err, stderr=err,
                                env=env, cwd=ROOT, start_new_session=True)
        proc.name = name
        self.procs.append(proc)
        return proc

    @staticmethod
    def read_until(proc, word: str, timeout: float = 15.0, contains: bool = False) -> list[str]:
        """stdout lines up to and including `word` (contains: a line with `word` in it); bounded by
        `timeout` (raw reads: no buffering between select and readline)."""
        lines, buffer, deadline = [], b"", time.monotonic() + timeout
        fd = proc.stdout.fileno()
        with selectors.DefaultSelector() as sel:
            sel.register(fd, selectors.EVENT_READ)
            while time.monotonic() < deadline:
                if not sel.select(timeout=max(0.0, deadline - time.monotonic())):
                    continue
                chunk = os.read(fd, 4096)
                if not chunk:
                    raise RuntimeError(f"{proc.name} exited: {' | '.join(lines)}")
                buffer += chunk
                while b"\n" in buffer:
                    line, buffer = buffer.split(b"\n", 1)
                    lines.append(line.decode(errors="replace").strip())
                    if lines[-1] == word or (contains and word in lines[-1]):
                        return lines
        raise RuntimeError(f"{proc.name}: no {word!r} within {timeout:g} s")

    def sitl(self, scenario: str = "demo_field", *args: str) -> str:
        """`quatstack sitl SCENARIO` until ready; returns its vehicle's flight-stack address."""
        sim = self.spawn("sitl", ["-m", "missions.cli", "sitl", str(scenario), "--base-port", "0", "--quiet", *args],
                         pipe=True)
        return next(l.split()[-1] for l in self.read_until(sim, "ready") if l.startswith("vehicle "))

    def fc(self, sim_address: str, flavour: str, listen: str = "udpin:127.0.0.1:0", *args: str) -> str:
        """The FC emulator on the simulator at `sim_address`; returns its companion link."""
        fc = self.spawn("fc", ["-m", "missions.fc_emulator", "--sim", sim_address, "--listen", listen,
                               "--flavour", flavour, "--quiet", *args], pipe=True)
        return next(l.split()[-1] for l in self.read_until(fc, "ready") if l.startswith("listen "))

    def sitl_and_fc(self, flavour: str = "px4", listen: str = "udpin:127.0.0.1:0", sitl_args=(), fc_args=()) -> str:
        """`quatstack sitl demo_field` and the FC emulator on it; returns the emulator's companion link."""
        return self.fc(self.sitl("demo_field", *sitl_args), flavour, listen, "--airframe", "thesis_quad", *fc_args)

    def stop(self, timeout: float = 8.0) -> None:
        for proc in reversed(self.procs):  # companion, emulator, then the simulator (writes its log)
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
                try:
                    proc.wait(timeout)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
            if proc.stdout:
                proc.stdout.close()
        self.procs.clear()


class SerialCable:
    """Two pseudo-terminals joined by a thread, like a UART cable between a companion board and a
    flight controller: each end is a /dev/pts path that pyserial (mavutil) opens as a serial port."""

    def __init__(self):
        import threading
        import tty

        self.masters, self.paths = [], []
        for _ in range(2):
            master, slave = os.openpty()
            tty.setraw(slave)
            self.masters.append(master)
            self.paths.append(os.ttyname(slave))
            self._slaves = getattr(self, "_slaves", []) + [slave]  # kept open: the line stays up
        self.stopped = False
        self.bytes = 0
        self.thread = threading.Thread(target=self._relay, daemon=True)
        self.thread.start()

    def _relay(self) -> None:
        a, b = self.masters
        with selectors.DefaultSelector() as sel:
            sel.register(a, selectors.EVENT_READ, b)
            sel.register(b, selectors.EVENT_READ, a)
            while not self.stopped:
                for key, _ in sel.select(timeout=0.1):
                    try:
                        data = os.read(key.fd, 4096)
                        os.write(key.data, data)
                        self.bytes += len(data)
                    except OSError:
                        pass

    def close(self) -> None:
        self.stopped = True
        self.thread.join(1.0)
        for fd in self.masters + self._slaves:
            os.close(fd)


def fly_when_armable(gcs, items, max_time: float, wait: float = 10.0):
    """gcs.fly(items), retried while arming is denied for up to `wait` s: the companion answers ground
    stations before its bridge has heard the FC, and arms once it has."""
    deadline = time.monotonic() + wait
    while True:
        try:
            return gcs.fly(items, max_time=max_time)
        except CommandRejected as exc:
            if "Arming denied" not in str(exc) or time.monotonic() > deadline:
                raise
            time.sleep(0.3)


def fly(tmp_path: Path, flavour: str, serial: bool = False):
    """sitl + fc-emulator + companion; take off to 2 m, one waypoint 3 m north, land. serial: the
    companion and the FC talk over a serial line (a pty pair at 921600 baud) instead of UDP."""
    procs = Processes(tmp_path)
    gcs_port = _free_udp_port()
    truth_dir = tmp_path / "truth"
    cable = SerialCable() if serial else None
    try:
        fc_end = f"{cable.paths[0]}:921600" if serial else "udpin:127.0.0.1:0"
        listen = procs.sitl_and_fc(flavour, fc_end, sitl_args=("--truth-log", str(truth_dir)))
        companion_end = f"{cable.paths[1]}:921600" if serial else listen.replace("udpin:", "udpout:")
        procs.spawn("companion", ["-m", "missions.cli", "companion", "--airframe", "thesis_quad",
                                  "--bridge", flavour, "--fc", companion_end,
                                  "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--state-dir", str(tmp_path / "state")])
        lat, lon, _ = ORIGIN
        north, _, _ = local_to_geodetic((3.0, 0.0, 0.0), ORIGIN)  # 3 m north
        items = [make_item(22, lat, lon, 2.0, seq=0),
                 make_item(16, north, lon, 2.0, params=(1.0, 0.3, 0.0, math.nan), seq=1),
                 make_item(21, north, lon, 0.0, params=(0.0, 0.0, 0.0, math.nan), seq=2)]
        with GcsClient(connect=f"udpin:127.0.0.1:{gcs_port}", timeout=10.0) as gcs:
            summary = fly_when_armable(gcs, items, max_time=20.0)
    finally:
        procs.stop()
        if cable is not None:
            assert cable.bytes > 0
            cable.close()
    return summary, read_truth(truth_dir / "vehicle1.csv")


# each flavour once and each transport once: the bridges share one link layer (firmware_bridge/base.py)
@pytest.mark.parametrize("flavour, serial", [("px4", False), ("ardupilot", True)])
def test_fc_bridge_flies_a_hover_and_a_waypoint_against_the_emulated_flight_controller(tmp_path, flavour, serial):
    summary, truth = fly(tmp_path, flavour, serial)
    assert summary.landed and summary.disarmed
    assert [r.seq for r in summary.reached] == [0, 1, 2]
    z = truth["p_z"] - truth["p_z"][0]  # above home, where the vehicle rested
    high = [i for i, h in enumerate(z) if h >= 1.9]
    assert high, f"never reached 2 m (max {z.max():.2f} m)"
    cruise = z[high[0]:high[-1] + 1]  # from reaching 2 m to leaving it for the landing
    assert cruise.min() >= 1.8 and cruise.max() <= 2.2, (cruise.min(), cruise.max())
    d = ((truth["p_x"] - 3.0) ** 2 + truth["p_y"] ** 2 + (z - 2.0) ** 2) ** 0.5
    assert d.min() <= 0.5, d.min()
    assert z[-1] < 0.1 and truth["armed"][-1] == 0.0  # back on the ground, motors off


def test_gps_raw_int_becomes_a_thesis_frame_fix():
    from firmware_bridge.px4 import gps_from_raw

    mav = mavutil.mavlink.MAVLink(None)
    # 3 m/s course 90 deg (east): thesis velocity (0, -3, NaN); h_acc/v_acc in mm win over HDOP
    m = mavutil.mavlink.MAVLink_gps_raw_int_message(5, 3, 494179000, 28261000, 42500, 120, 200, 300, 9000, 11,
                                                    42500, 700, 1100, 0, 0, 0)
    fix = gps_from_raw(mav.decode(bytearray(m.pack(mav))))
    assert (fix.lat, fix.lon, fix.alt) == pytest.approx((49.4179, 2.8261, 42.5))
    assert fix.v[0] == pytest.approx(0.0, abs=1e-9) and fix.v[1] == pytest.approx(-3.0) and math.isnan(fix.v[2])
    assert (fix.eph, fix.epv, fix.fix_type, fix.satellites) == (pytest.approx(0.7), pytest.approx(1.1), 3, 11)
    unknown = mavutil.mavlink.MAVLink_gps_raw_int_message(5, 1, 0, 0, 0, 65535, 65535, 65535, 65535, 255)
    fix = gps_from_raw(mav.decode(bytearray(unknown.pack(mav))))
    assert fix.eph == math.inf and math.isnan(fix.v[0]) and fix.satellites == 0


def test_px4_bridge_hands_the_flight_controllers_gps_to_the_companion(tmp_path):
    """sitl (demo_field: GPS at 10 Hz) + the PX4 FC emulator; the px4 bridge in-process: fixes
    arrive on frames at the receiver's rate, where the vehicle is."""
    procs = Processes(tmp_path)
    try:
        listen = procs.sitl_and_fc("px4")

        async def collect():
            bridge = make_bridge("px4", listen.replace("udpin:", "udpout:"), sysid=1)
            await bridge.start()
            fixes, t0 = [], None
            try:
                while True:
                    frame = await bridge.next_frame()
                    t0 = frame.t if t0 is None else t0
                    if frame.gps is not None:
                        fixes.append((frame.t, frame.gps))
                    await bridge.send_attitude(None, 0.0, False)
                    if frame.t - t0 >= 2.0:
                        return fixes
            finally:
                await bridge.close()

        fixes = asyncio.run(collect())
    finally:
        procs.stop()
    assert 15 <= len(fixes) <= 25  # 10 Hz over 2 s
    for _, fix in fixes:
        north, west, up = geodetic_to_local(fix.lat, fix.lon, fix.alt, ORIGIN)
        assert math.hypot(north, west) < 5.0 and abs(up) < 10.0  # resting at the origin
        assert fix.fix_type >= 3 and math.isfinite(fix.eph)


def test_a_flat_flight_controller_battery_blocks_arming_and_reaches_the_ground_station(tmp_path):
    """The FC emulator reports 10 % in SYS_STATUS; the companion (px4 bridge) shows it to the GCS
    and refuses to arm (VEH_BAT_ARM_PCT 15 %), with the reason."""
    procs = Processes(tmp_path)
    gcs_port = _free_udp_port()
    try:
        listen = procs.sitl_and_fc("px4", fc_args=("--battery", "10"))
        procs.spawn("companion", ["-m", "missions.cli", "companion", "--bridge", "px4",
                                  "--fc", listen.replace("udpin:", "udpout:"),
                                  "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--state-dir", str(tmp_path / "state")])
        with GcsClient(connect=f"udpin:127.0.0.1:{gcs_port}", timeout=10.0) as gcs:
            status = gcs._wait(("SYS_STATUS",), 10.0, lambda m: m.battery_remaining >= 0)
            assert status is not None and status.battery_remaining == 10
            assert 14.0 < status.voltage_battery / 1000.0 < 14.5
            assert not gcs.wait_ready(3.0)  # never "ready to fly"
            with pytest.raises(CommandRejected, match="battery 10 %"):
                gcs.arm()
    finally:
        procs.stop()


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_motor_test_reaches_the_flight_controllers_motors(tmp_path, flavour):
    """DO_MOTOR_TEST from the ground station: the companion hands it to the FC (which owns the
    motors); the simulator's ground truth shows that motor, and only it, turning while disarmed."""
    procs = Processes(tmp_path)
    gcs_port = _free_udp_port()
    truth_dir = tmp_path / "truth"
    try:
        listen = procs.sitl_and_fc(flavour, sitl_args=("--truth-log", str(truth_dir)))
        procs.spawn("companion", ["-m", "missions.cli", "companion", "--airframe", "thesis_quad",
                                  "--bridge", flavour, "--fc", listen.replace("udpin:", "udpout:"),
                                  "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--state-dir", str(tmp_path / "state")])
        with GcsClient(connect=f"udpin:127.0.0.1:{gcs_port}", timeout=10.0) as gcs:
            gcs._wait(("SYS_STATUS",), 10.0, lambda m: m.onboard_control_sensors_health
                      & mavutil.mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)  # the FC link is up
            ack = gcs.command(mavutil.mavlink.MAV_CMD_DO_MOTOR_TEST, [3, 0, 25, 1.0, 1])
            assert ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
            gcs._wait(("HEARTBEAT",), 2.0, lambda m: False)  # 2 s: the test's 1 s runs out on the FC
    finally:
        procs.stop()
    truth = read_truth(truth_dir / "vehicle1.csv")
    spinning = truth["u_2"] > 0.0  # motor 3: rotor index 2
    assert 0.5 <= spinning.sum() * (truth["t"][1] - truth["t"][0]) <= 1.2  # about the test's 1 s
    assert truth["u_2"][spinning] == pytest.approx(0.25)
    for k in (0, 1, 3):
        assert not truth[f"u_{k}"].any()
