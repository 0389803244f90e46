"""The HIL server (sitl/hil_server.py) end to end over real TCP sockets, with pymavlink clients
playing PX4's simulator_mavlink: heartbeat first, then one HIL_ACTUATOR_CONTROLS per HIL_SENSOR."""

import asyncio
import math
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"

import numpy as np
import pytest
from pymavlink import mavutil

from sitl.hil_server import (SENSOR_ACCEL, SENSOR_BARO, SENSOR_GYRO, SENSOR_MAG, HilServer)
from sitl.scenario import build_world, load_world
from sitl.sensors import MAG_FIELD

ROOT = Path(__file__).resolve().parents[1]
ARMED, LOCKSTEP = 128 | 1, 1


def scenario_world(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    scenario = load_world(path)
    return build_world(scenario), scenario


HOVER = """
name = "h"
seed = 3
[[vehicles]]
position = [0.0, 0.0, 1.0]
"""


class Px4Client(threading.Thread):
    """A pymavlink TCP client playing PX4: HEARTBEAT, then answer each HIL_SENSOR.

    `controls(msg)` returns the 4 motor commands (PX4 order) answering a HIL_SENSOR, or None to
    stay silent; every received message is kept in `messages` as (type, msg)."""

    def __init__(self, port, controls, mode=ARMED, flags=LOCKSTEP, sysid=1, request_state_after=None):
        super().__init__(daemon=True)
        self.port, self.controls, self.mode, self.flags, self.sysid = port, controls, mode, flags, sysid
        self.request_state_after = request_state_after  # HIL_SENSOR count, or None
        self.messages = []
        self.stop = threading.Event()
        self.error = None

    def run(self):
        try:
            conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{self.port}", source_system=self.sysid,
                                              source_component=1)
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR, mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0)
            sensors = 0
            while not self.stop.is_set():
                msg = conn.recv_match(blocking=True, timeout=0.05)
                if msg is None:
                    continue
                kind = msg.get_type()
                self.messages.append((kind, msg))
                if kind != "HIL_SENSOR":
                    continue
                sensors += 1
                if sensors == self.request_state_after:
                    conn.mav.command_long_send(0, 0, 511, 0, 115, 5000, 0, 0, 0, 0, 0)
                u = self.controls(msg)
                if u is not None:
                    conn.mav.hil_actuator_controls_send(msg.time_usec, list(u) + [0.0] * 12, self.mode, self.flags)
            conn.close()
        except Exception as exc:  # surfaced by the test
            self.error = exc

    def of(self, kind):
        return [m for k, m in self.messages if k == kind]


def fly(world, clients_for_ports, duration, timeout=20.0, **server_kw):
    """Start a HilServer on ephemeral ports, start the clients, run `duration` s of sim time."""
    async def main():
        server = HilServer(world, base_port=0, **server_kw)
        await server.start()
        clients = clients_for_ports(server.ports)
        for c in clients:
            c.start()
        try:
            await asyncio.wait_for(server.run(duration, start_timeout=10.0), timeout)
        finally:
            for c in clients:
                c.stop.set()
            await server.close()
            for c in clients:
                c.join(5.0)
        for c in clients:
            assert c.error is None, c.error
            assert not c.is_alive()
        return server, clients
    return asyncio.run(main())


def hover_controls(world, i=0):
    u = world.vehicles[i].airframe.hover_command
    return lambda msg: [u] * 4


def test_open_loop_hover_command_holds_altitude_in_lockstep(tmp_path):
    world, _ = scenario_world(tmp_path, HOVER)
    server, (client,) = fly(world, lambda ports: [Px4Client(ports[0], hover_controls(world))], 5.0)
    log = server.truth_logs()["vehicle1"]
    assert log["t"][-1] == pytest.approx(4.996)
    assert len(log["t"]) == 1250 == len(client.of("HIL_SENSOR"))
    assert np.ptp(log["p_z"]) < 0.01 and abs(log["p_z"][0] - 1.0) < 1e-9
    assert np.all(log["armed"] == 1.0)
    assert np.allclose(log["u_0"], world.vehicles[0].airframe.hover_command)


def test_hil_sensor_fields_at_rest(tmp_path):
    world, _ = scenario_world(tmp_path, """
seed = 1
[[vehicles]]
[vehicles.baro]
rate = 50.0
""")
    server, (client,) = fly(world, lambda ports: [Px4Client(ports[0], lambda m: [0.0] * 4, mode=1)], 0.2)
    sensors = client.of("HIL_SENSOR")
    assert len(sensors) == 50
    times = [m.time_usec for m in sensors]
    assert times[0] == 0 and set(np.diff(times)) == {4000}
    for m in sensors:
        assert (m.xacc, m.yacc) == pytest.approx((0.0, 0.0), abs=0.05)
        assert m.zacc == pytest.approx(-9.81, abs=0.05)  # specific force, FRD, resting on its legs
        assert (m.xgyro, m.ygyro, m.zgyro) == pytest.approx((0.0, 0.0, 0.0), abs=1e-3)
        assert (m.xmag, m.ymag, m.zmag) == pytest.approx((MAG_FIELD[0], -MAG_FIELD[1], -MAG_FIELD[2]), abs=1e-3)
        basic = SENSOR_ACCEL | SENSOR_GYRO | SENSOR_MAG
        assert m.fields_updated & basic == basic and m.id == 0
    baro = [m for m in sensors if m.fields_updated & SENSOR_BARO == SENSOR_BARO]
    assert [m.time_usec for m in baro][:3] == [0, 20000, 40000]  # 50 Hz
    assert baro[0].abs_pressure == pytest.approx(1013.25 * (1 - 2.25577e-5 * 40.0) ** 5.25588, rel=1e-4)
    assert baro[0].pressure_alt == pytest.approx(40.0 + world.vehicles[0].body.state.p[2], abs=0.01)


def test_hil_state_quaternion_after_set_message_interval_equals_truth_in_ned(tmp_path):
    world, _ = scenario_world(tmp_path, """
[[vehicles]]
position = [1.0, 2.0, 3.0]
attitude_deg = [10.0, -20.0, 130.0]
rates = [0.3, -0.2, 0.5]
velocity = [0.5, -1.0, 0.2]
""")
    client_box = []

    def clients(ports):
        client_box.append(Px4Client(ports[0], hover_controls(world), request_state_after=5))
        return client_box

    server, (client,) = fly(world, clients, 0.4)
    kinds = [k for k, _ in client.messages]
    first_state = kinds.index("HIL_STATE_QUATERNION")
    assert kinds.index("COMMAND_ACK") < first_state and kinds[:first_state].count("HIL_SENSOR") >= 5
    (ack,) = client.of("COMMAND_ACK")
    assert (ack.command, ack.result, ack.target_system) == (511, 0, 1)
    states = client.of("HIL_STATE_QUATERNION")
    dts = np.diff([m.time_usec for m in states])
    assert 4000 <= dts.min() and dts.max() <= 8000 and abs(dts.mean() - 5000) < 400  # asked: every 5 ms
    log = server.truth_logs()["vehicle1"]
    row_of = {int(round(t * 1e6)): k for k, t in enumerate(log["t"])}
    for m in states:
        k = row_of[m.time_usec]
        q = (log["q_w"][k], log["q_x"][k], -log["q_y"][k], -log["q_z"][k])
        assert tuple(m.attitude_quaternion) == pytest.approx(q, abs=1e-6)
        assert (m.rollspeed, m.pitchspeed, m.yawspeed) == pytest.approx(
            (log["w_x"][k], -log["w_y"][k], -log["w_z"][k]), abs=1e-5)
        assert (m.vx, m.vy, m.vz) == pytest.approx(
            (100 * log["v_x"][k], -100 * log["v_y"][k], -100 * log["v_z"][k]), abs=0.51)
        assert m.alt == pytest.approx(1000 * (40.0 + log["p_z"][k]), abs=1)


FLEET = """
seed = 11
[[vehicles]]
name = "a"
position = [0.0, 0.0, 1.0]
[vehicles.imu]
gyro_noise = 0.01
accel_noise = 0.05
[vehicles.mocap]
rate = 100.0
position_noise = 0.01
[[vehicles]]
name = "b"
position = [2.0, 0.0, 1.5]
attitude_deg = [5.0, 0.0, 0.0]
[vehicles.imu]
gyro_noise = 0.01
[[targets]]
name = "ugv"
position = [1.0, 1.0]
waypoints = [[5.0, 1.0], [5.0, -3.0]]
speed = 0.8
"""


def wobbling_controls(hover):
    """Commands that depend on the sensor data and the time, so that any slip in lockstep shows."""
    def controls(msg):
        t = msg.time_usec * 1e-6
        d = 0.02 * math.sin(7.0 * t) - 0.05 * msg.xgyro
        return [hover + d, hover - d, hover - d, hover + d]  # right side vs left: roll
    return controls


def fly_fleet(tmp_path):
    world, _ = scenario_world(tmp_path, FLEET)
    hover = [v.airframe.hover_command for v in world.vehicles]
    server, clients = fly(world, lambda ports: [Px4Client(p, wobbling_controls(hover[i]), sysid=i + 1)
                                               for i, p in enumerate(ports)], 2.0)
    return server, clients


def test_two_vehicles_lockstep_deterministically(tmp_path):
    first, _ = fly_fleet(tmp_path)
    second, _ = fly_fleet(tmp_path)
    a, b = first.truth_logs(), second.truth_logs()
    assert set(a) == {"a", "b"}
    for name in a:
        assert len(a[name]["t"]) == 500
        for column in a[name]:
            assert np.array_equal(a[name][column], b[name][column]), (name, column)
    assert np.ptp(a["a"]["w_x"]) > 0.01  # the commands did move the vehicles
    paths = first.write_truth_logs(tmp_path / "truth")
    assert [p.name for p in paths] == ["a.csv", "b.csv"]
    header = paths[0].read_text().splitlines()[0].split(",")
    assert header[:14] == ["t", "p_x", "p_y", "p_z", "v_x", "v_y", "v_z", "q_w", "q_x", "q_y", "q_z",
                           "w_x", "w_y", "w_z"]
    assert header[14:] == ["u_0", "u_1", "u_2", "u_3", "armed", "in_contact"]


def test_ground_target_is_its_own_system_on_every_vehicle_link(tmp_path):
    server, clients = fly_fleet(tmp_path)
    target = server.world.targets[0]
    for client in clients:
        positions = [m for m in client.of("GLOBAL_POSITION_INT")]
        assert positions and all(m.get_srcSystem() == 200 for m in positions)
        assert len(positions) == 20  # 10 Hz over 2 s
        beats = [m for m in client.of("HEARTBEAT") if m.get_srcSystem() == 200]
        assert len(beats) == 2 and beats[0].type == mavutil.mavlink.MAV_TYPE_GROUND_ROVER
        local = client.of("LOCAL_POSITION_NED")
        assert all(m.get_srcSystem() == 200 for m in local)
        last = local[-1]
        # the last broadcast is at t = 1.9 s; the target moves north (+x) at 0.8 m/s
        assert (last.x, last.y, last.z) == pytest.approx((1.0 + 0.8 * 1.9, -1.0, 0.0), abs=1e-3)
        assert (last.vx, last.vy) == pytest.approx((0.8, 0.0), abs=1e-6)
        assert positions[-1].hdg == 0 and positions[-1].vx == 80
    assert target.p[0] == pytest.approx(1.0 + 0.8 * 2.0, abs=1e-6)


def test_mocap_odometry_frames_and_values(tmp_path):
    server, clients = fly_fleet(tmp_path)
    odometry = clients[0].of("ODOMETRY")
    assert not clients[1].of("ODOMETRY")  # vehicle b has no mocap
    assert 190 <= len(odometry) <= 201  # 100 Hz sampled on 250 Hz ticks over 2 s
    log = server.truth_logs()["a"]
    row_of = {int(round(t * 1e6)): k for k, t in enumerate(log["t"])}
    for m in odometry:
        assert (m.frame_id, m.child_frame_id, m.estimator_type) == (1, 12, 6)
        assert math.isnan(m.pose_covariance[0]) and math.isnan(m.velocity_covariance[0])
        k = row_of[m.time_usec]
        assert (m.x, m.y, m.z) == pytest.approx((log["p_x"][k], -log["p_y"][k], -log["p_z"][k]), abs=0.06)
        assert tuple(m.q) == pytest.approx((log["q_w"][k], log["q_x"][k], -log["q_y"][k], -log["q_z"][k]), abs=1e-6)


def test_gps_fixes_and_px4_motor_order(tmp_path):
    world, scenario = scenario_world(tmp_path, """
[[vehicles]]
position = [10.0, -20.0, 5.0]
[vehicles.gps]
rate = 10.0
""")
    order = world.vehicles[0].airframe.px4_order()
    controls = [0.61, 0.62, 0.63, 0.64]
    server, (client,) = fly(world, lambda ports: [Px4Client(ports[0], lambda m: controls)], 0.3)
    log = server.truth_logs()["vehicle1"]
    for k, rotor in enumerate(order):
        assert log[f"u_{rotor}"][-1] == pytest.approx(controls[k], abs=1e-6)
    fixes = client.of("HIL_GPS")
    assert [m.time_usec for m in fixes] == [0, 100000, 200000]
    first = fixes[0]
    lat0, lon0, alt0 = scenario.origin
    assert first.fix_type == 3 and first.satellites_visible >= 6
    assert first.lat / 1e7 == pytest.approx(lat0 + math.degrees(10.0 / 6378137.0), abs=2e-7)
    # y = -20 m is 20 m east
    assert first.lon / 1e7 == pytest.approx(lon0 + math.degrees(20.0 / (6378137.0 * math.cos(math.radians(lat0)))),
                                            abs=2e-7)
    assert first.alt == pytest.approx(1000 * (alt0 + 5.0), abs=1)
    assert first.cog == 65535  # not moving: course unknown


def test_disarmed_controls_keep_motors_off(tmp_path):
    world, _ = scenario_world(tmp_path, "[[vehicles]]\n")
    z0 = world.vehicles[0].body.state.p[2]
    server, _ = fly(world, lambda ports: [Px4Client(ports[0], lambda m: [0.9] * 4, mode=1)], 0.5)
    log = server.truth_logs()["vehicle1"]
    for k in range(4):
        assert np.all(log[f"u_{k}"] == 0.0)
    assert np.all(log["armed"] == 0.0)
    assert max(world.vehicles[0].body.motor_speeds) == 0.0
    assert abs(world.vehicles[0].body.state.p[2] - z0) < 1e-3


def test_disarm_in_flight_stops_the_motors(tmp_path):
    world, _ = scenario_world(tmp_path, HOVER)
    hover = world.vehicles[0].airframe.hover_command
    client_box = []

    def clients(ports):
        client = Px4Client(ports[0], lambda m: [hover] * 4 if m.time_usec < 200000 else [0.0] * 4)
        client_box.append(client)
        return client_box

    server, _ = fly(world, clients, 0.6)
    log = server.truth_logs()["vehicle1"]
    assert log["u_0"][0] == pytest.approx(hover, abs=1e-6) and log["u_0"][-1] == 0.0
    assert log["v_z"][-1] < -2.0  # falling


def test_a_booting_stack_is_served_free_running_then_locks(tmp_path):
    """Like PX4: no actuator outputs until it has booted on our sensor clock."""
    world, _ = scenario_world(tmp_path, HOVER)
    hover = world.vehicles[0].airframe.hover_command
    started = time.monotonic()
    silent_for = 0.5  # s of wall time

    def controls(msg):
        return [hover] * 4 if time.monotonic() - started > silent_for else None

    server, (client,) = fly(world, lambda ports: [Px4Client(ports[0], controls)], 1.5,
                            first_answer_timeout=0.1)
    assert server.link_info()[0]["connected"] is False  # closed after the run
    log = server.truth_logs()["vehicle1"]
    # free-running at real time while silent: the first armed tick came after about silent_for of sim time
    first_armed = log["t"][np.argmax(log["armed"] > 0)]
    assert 0.2 < first_armed < 1.2
    # once locked, every later tick was answered: armed through to the end
    assert np.all(log["armed"][log["t"] > first_armed + 0.1] == 1.0)


def test_realtime_mode_follows_the_wall_clock_and_survives_a_chatty_stack(tmp_path):
    world, _ = scenario_world(tmp_path, HOVER)
    hover = world.vehicles[0].airframe.hover_command
    started = time.perf_counter()
    server, (client,) = fly(world, lambda ports: [Px4Client(ports[0], lambda m: [hover] * 4, flags=0)], 0.6,
                            realtime=True)
    wall = time.perf_counter() - started
    assert 0.55 < wall < 3.0
    # 0.6 s at 250 Hz: 150 frames sent; the last may still be in flight when the client stops reading
    assert 149 <= len(client.of("HIL_SENSOR")) <= 150


def test_realtime_holds_commands_when_the_stack_writes_without_reading(tmp_path):
    """A stack that streams actuator messages unasked (no lockstep) and never waits."""
    world, _ = scenario_world(tmp_path, HOVER)
    hover = world.vehicles[0].airframe.hover_command

    async def main():
        server = HilServer(world, base_port=0, realtime=True)
        await server.start()
        reader, writer = await asyncio.open_connection("127.0.0.1", server.ports[0])
        from vocabulary.mavlink_codec import HEARTBEAT, HIL_ACTUATOR_CONTROLS, Packer
        p = Packer(1, 1)
        writer.write(p.pack(HEARTBEAT, 2, 12, 0, 0, 4, 3))
        run = asyncio.ensure_future(server.run(0.4, start_timeout=5))
        while not run.done():
            writer.write(b"".join(p.pack(HIL_ACTUATOR_CONTROLS, 0, [hover] * 4 + [0.0] * 12, ARMED, 0)
                                  for _ in range(20)))
            await asyncio.sleep(0.001)
        await run
        writer.close()
        await server.close()
        return server

    server = asyncio.run(asyncio.wait_for(main(), 20))
    log = server.truth_logs()["vehicle1"]
    assert np.all(log["u_0"][5:] == pytest.approx(hover))
    assert np.ptp(log["p_z"]) < 0.01


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_cli_serves_a_scenario_and_writes_truth(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "sitl.cli", "hover", "--base-port", "0", "--duration", "1",
                             "--truth-log", str(tmp_path / "truth"), "--start-timeout", "10"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline().split()
        assert line[:3] == ["vehicle", "0", "vehicle1"], line
        port = int(line[3].rsplit(":", 1)[1])
        assert proc.stdout.readline().strip() == "ready"
        client = Px4Client(port, lambda m: [0.5] * 4)
        client.start()
        out, err = proc.communicate(timeout=20)
        client.stop.set()
        client.join(5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "simulated 1.000 s" in out
    rows = (tmp_path / "truth" / "vehicle1.csv").read_text().splitlines()
    assert len(rows) == 1 + 250
    assert len(client.of("HIL_SENSOR")) == 250


def test_cli_reports_a_busy_port_in_one_line():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = subprocess.run([sys.executable, "-m", "sitl.cli", "hover", "--base-port", str(port),
                                 "--duration", "1"], cwd=ROOT, capture_output=True, text=True, timeout=20)
    assert result.returncode == 2
    errors = [l for l in result.stderr.splitlines() if "error" in l]
    assert len(errors) == 1 and f"127.0.0.1:{port}" in errors[0] and "Traceback" not in result.stderr


def test_cli_bad_scenario_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[[vehicles]]\nairframe = 'nope'\n")
    result = subprocess.run([sys.executable, "-m", "sitl.cli", str(bad)], cwd=ROOT, capture_output=True,
                            text=True, timeout=20)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "airframe" in result.stderr


def test_wait_for_all_stacks_times_out_with_a_clear_message(tmp_path):
    world, _ = scenario_world(tmp_path, HOVER)

    async def main():
        server = HilServer(world, base_port=0)
        try:
            with pytest.raises(TimeoutError, match=r"vehicle\(s\) \[0\]"):
                await server.run(1.0, start_timeout=0.2)
        finally:
            await server.close()
    asyncio.run(main())


async def lean_stack(port, answers, hover, sysid=1):
    """A flight stack on the fast codec (vocabulary/mavlink_codec.py) over asyncio: answer `answers` HIL_SENSORs, then hang up."""
    from vocabulary import mavlink_codec as codec
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    packer, parser = codec.Packer(sysid, 1), codec.FrameParser([codec.HIL_SENSOR])
    writer.write(packer.pack(codec.HEARTBEAT, 2, 12, 0, 0, 4, 3))
    seen = 0
    while seen < answers:
        data = await asyncio.wait_for(reader.read(65536), 10.0)
        if not data:
            break
        for item in parser.feed(data):
            if type(item) is codec.HIL_SENSOR.record and seen < answers:
                seen += 1
                writer.write(packer.pack(codec.HIL_ACTUATOR_CONTROLS, item.time_usec, [hover] * 4 + [0.0] * 12,
                                         ARMED, LOCKSTEP))
    writer.close()
    await writer.wait_closed()


def test_disconnect_stops_motors_pauses_lockstep_and_a_new_stack_resumes(tmp_path):
    world, _ = scenario_world(tmp_path, HOVER)
    hover = world.vehicles[0].airframe.hover_command

    async def main():
        server = HilServer(world, base_port=0)
        await server.start()
        first = asyncio.ensure_future(lean_stack(server.ports[0], 50, hover))
        run = asyncio.ensure_future(server.run(1.0, start_timeout=5))
        await asyncio.wait_for(first, 10)
        await asyncio.sleep(0.3)
        paused_at = world.t
        assert not run.done() and paused_at == pytest.approx(0.2, abs=0.0041)  # 50 ticks, then paused
        assert world.vehicles[0].commands == [0.0] * 4
        second = asyncio.ensure_future(lean_stack(server.ports[0], 10_000, hover))  # answers until closed
        await asyncio.wait_for(run, 10)
        await server.close()
        await asyncio.wait_for(second, 5)
        return server

    server = asyncio.run(main())
    log = server.truth_logs()["vehicle1"]
    assert log["t"][-1] == pytest.approx(0.996)
    assert np.all(log["armed"][log["t"] > 0.25] == 1.0)


def test_wait_for_any_starts_with_one_stack(tmp_path):
    world, _ = scenario_world(tmp_path, FLEET)
    hover = world.vehicles[0].airframe.hover_command
    server, _ = fly(world, lambda ports: [Px4Client(ports[0], lambda m: [hover] * 4)], 0.5, wait_for="any")
    logs = server.truth_logs()
    assert np.all(logs["a"]["armed"] == 1.0) and np.all(logs["b"]["u_0"] == 0.0)
    assert logs["b"]["v_z"][-1] < -3.0  # nobody flies b: it falls
    assert server.link_info()[1] == {"connected": False}


def test_cli_stops_cleanly_on_sigterm_and_writes_truth(tmp_path):
    import signal
    proc = subprocess.Popen([sys.executable, "-m", "sitl.cli", "hover", "--base-port", "0", "--speed", "1",
                             "--truth-log", str(tmp_path)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    client = None
    try:
        port = int(proc.stdout.readline().split()[3].rsplit(":", 1)[1])
        assert proc.stdout.readline().strip() == "ready"
        client = Px4Client(port, lambda m: [0.5] * 4)
        client.start()
        deadline = time.monotonic() + 10
        while len(client.of("HIL_SENSOR")) < 50 and time.monotonic() < deadline:
            time.sleep(0.02)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
    finally:
        if client is not None:
            client.stop.set()
            client.join(5)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    rows = (tmp_path / "vehicle1.csv").read_text().splitlines()
    assert len(rows) > 50 and "truth:" in out


def test_a_resting_vehicle_sleeps_reads_its_weight_and_wakes_on_the_first_command(tmp_path):
    """sitl/quadrotor.py's sleep seen through the server: frozen truth, IMU still at rest, exact wake."""
    world, _ = scenario_world(tmp_path, "seed = 2\n[[vehicles]]\n")
    climb = 0.7

    def controls(msg):
        return [climb] * 4 if msg.time_usec >= 1_000_000 else [0.0] * 4

    server, (client,) = fly(world, lambda ports: [Px4Client(ports[0], controls)], 1.6)
    body = world.vehicles[0].body
    assert body.sleep_steps >= 600 and not body.sleeping
    log = server.truth_logs()["vehicle1"]
    t = log["t"]
    asleep = (t >= 0.3) & (t < 1.0)
    for column in ("p_x", "p_y", "p_z", "v_x", "v_y", "v_z", "q_w", "q_x", "q_y", "q_z", "w_x", "w_y", "w_z"):
        assert np.ptp(log[column][asleep]) == 0.0, column  # bit-identical while asleep
    for m in client.of("HIL_SENSOR"):
        if 300_000 <= m.time_usec < 1_000_000:
            assert m.zacc == pytest.approx(-9.81, abs=1e-3) and abs(m.xacc) < 1e-3 and abs(m.yacc) < 1e-3
    assert log["p_z"][-1] > log["p_z"][asleep][0] + 0.05  # woke at the first command and climbed


def _timer_slack():
    import ctypes
    return ctypes.CDLL(None).prctl(30, 0, 0, 0, 0)  # PR_GET_TIMERSLACK


@pytest.mark.parametrize("timerfd", [True, False], ids=["timerfd", "blocking-fallback"])
def test_pacing_wait_never_returns_early_serves_the_loop_and_reads_what_came_in(tmp_path, monkeypatch, timerfd):
    """HilServer._sleep_until, with the Linux timerfd and with the fallback (asyncio sleep, then a
    blocking wait, then the loop reads the sockets)."""
    import sitl.hil_server as hs
    monkeypatch.setattr(hs, "PACE_USE_TIMERFD", timerfd)
    world, _ = scenario_world(tmp_path, HOVER)
    server = HilServer(world, base_port=0, realtime=True)

    class Recorder(asyncio.Protocol):
        got = []

        def data_received(self, data):
            Recorder.got.append(data)

    async def main():
        beats = []

        async def other_work():  # runs while the pacing sleeps with asyncio
            while True:
                beats.append(time.perf_counter())
                await asyncio.sleep(0.002)

        worker = asyncio.ensure_future(other_work())
        await asyncio.sleep(0)
        for delay in (0.0, 0.0004, 0.003, 0.03):  # below and above PACE_LEAD
            now = time.perf_counter()
            target = now + delay
            await server._sleep_until(target, now)
            assert time.perf_counter() >= target
        assert len(beats) >= 2  # the loop ran other tasks during the 30 ms wait
        worker.cancel()
        # bytes that arrive while the wait blocks are read before it returns
        a, b = socket.socketpair()
        await asyncio.get_running_loop().connect_accepted_socket(Recorder, a)
        monkeypatch.setattr(hs, "PACE_LEAD", 1.0)  # without timerfd, the whole wait blocks
        now = time.perf_counter()
        b.send(b"late answer")
        await server._sleep_until(now + 0.01, now)
        assert Recorder.got == [b"late answer"]
        b.close()
        server._end_pacing()

    asyncio.run(main())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="timer slack is a Linux setting")
def test_pacing_lowers_the_timer_slack_only_while_the_server_runs(tmp_path):
    import sitl.hil_server as hs
    world, _ = scenario_world(tmp_path, HOVER)
    hover = world.vehicles[0].airframe.hover_command
    before = _timer_slack()
    during = []

    async def main():
        server = HilServer(world, base_port=0, realtime=True)
        await server.start()
        client = Px4Client(server.ports[0], lambda m: [hover] * 4, flags=0)
        client.start()

        async def probe():
            await asyncio.sleep(0.1)
            during.append(_timer_slack())  # the loop's thread, mid-run

        probing = asyncio.ensure_future(probe())
        await server.run(0.2, start_timeout=10)
        assert server._wall_timer is None  # the pacing's timerfd is closed with the run
        await probing
        client.stop.set()
        await asyncio.get_running_loop().run_in_executor(None, client.join, 5)  # the stack hangs up first
        await server.close()
        assert client.error is None

    asyncio.run(asyncio.wait_for(main(), 20))
    assert during == [hs.PACE_TIMER_SLACK_NS]
    assert _timer_slack() == before
