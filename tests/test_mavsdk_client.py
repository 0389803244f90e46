"""The real MAVSDK (mavsdk 4.x, the native binding) flies the vehicle as it would fly PX4 SITL:
the vehicle sends to MAVSDK's udpin port like PX4 to 14540; connect, wait for health, arm, take off,
upload (mission_raw) and start a mission, follow its progress to the end, land.  Telemetry position
and attitude quaternion are checked against ground truth.  Then the whole parameter list, battery,
home, an offboard position setpoint, offboard stop and RTL; and a take-off and landing of the
companion process on each bridge (sitl, and px4 / ardupilot through the FC emulator)."""

import asyncio
import contextlib
import math
import socket
import sys
from pathlib import Path

import pytest

mavsdk = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem  # noqa: E402
from mavsdk.plugins.offboard import PositionNedYaw  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from vehicle_harness import ORIGIN, Harness  # noqa: E402

from vocabulary import geodesy  # noqa: E402
from mavsdk_session import run_session  # noqa: E402

REL_INT = 6  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
MISSION_FRAME = 2


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def first(gen, pred, timeout: float, what: str):
    """The first item of an async generator that satisfies pred, within timeout."""
    async def scan():
        async for item in gen:
            if pred(item):
                return item
    try:
        return await asyncio.wait_for(scan(), timeout)
    except asyncio.TimeoutError:
        raise AssertionError(f"MAVSDK: no {what} within {timeout} s") from None


def waypoint(seq, north, east, alt, radius=0.5, command=16, frame=REL_INT):
    lat, lon, _ = geodesy.local_to_geodetic((north, -east, 0.0), ORIGIN)
    return MissionItem(seq, frame, command, 1 if seq == 0 else 0, 1, 0.0, radius, 0.0, math.nan,
                       int(round(lat * 1e7)), int(round(lon * 1e7)), alt, 0)


@contextlib.asynccontextmanager
async def autopilot(port: int):
    """MAVSDK as a ground station on udpin PORT, and the first autopilot it hears."""
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as mav:
        await mav.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mav.first_autopilot(timeout_s=10.0)
        assert system is not None, "MAVSDK found no autopilot"
        yield system


async def fly(h: Harness, port: int) -> dict:
    report = {}
    async with autopilot(port) as system:
        action, telemetry = ActionAsync(system), TelemetryAsync(system)
        mission, param = MissionRawAsync(system), ParamAsync(system)

        health = await first(telemetry.subscribe_health(), lambda x: x.is_local_position_ok and x.is_global_position_ok
                             and x.is_home_position_ok and x.is_armable, 10.0, "healthy system")
        report["health"] = health
        report["all_ok"] = await telemetry.health_all_ok()
        assert await param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(2.5)
        await param.set_param_float("MIS_TAKEOFF_ALT", 3.0)
        assert h.vehicle.params["MIS_TAKEOFF_ALT"] == 3.0
        assert await param.get_param_int("FS_GCS_ACT") == 0  # INT32, byte-wise like PX4; off by default
        await param.set_param_int("FS_GCS_ACT", 2)
        assert await param.get_param_int("FS_GCS_ACT") == 2 and h.vehicle.params["FS_GCS_ACT"] == 2

        await action.arm()
        await first(telemetry.subscribe_armed(), bool, 5.0, "armed")
        await action.takeoff()
        await first(telemetry.subscribe_in_air(), bool, 10.0, "in air")
        pos = await first(telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 2.9, 10.0, "3 m up")
        await asyncio.sleep(0.2)
        # telemetry against ground truth, hovering
        pos = await first(telemetry.subscribe_position(), lambda p: True, 2.0, "position")
        truth = h.truth()
        lat, lon, alt = geodesy.local_to_geodetic(truth.p, ORIGIN)
        report["position_error_m"] = (
            math.hypot((pos.latitude_deg - lat) * 111_320.0,
                       (pos.longitude_deg - lon) * 111_320.0 * math.cos(math.radians(lat))),
            abs(pos.absolute_altitude_m - alt))
        q = await first(telemetry.subscribe_attitude_quaternion(), lambda x: True, 2.0, "attitude")
        tq = h.truth().q
        report["quaternion_dot"] = abs(q.w * tq[0] + q.x * tq[1] - q.y * tq[2] - q.z * tq[3])  # NED/FRD vs thesis
        mode = await first(telemetry.subscribe_flight_mode(), lambda x: True, 2.0, "flight mode")
        report["mode_after_takeoff"] = FlightMode(int(mode))

        items = [waypoint(0, 4.0, 0.0, 3.0, radius=0.4),
                 MissionItem(1, MISSION_FRAME, 178, 0, 1, 1.0, 3.0, -1.0, 0.0, 0, 0, 0.0, 0),  # DO_CHANGE_SPEED
                 waypoint(2, 4.0, 4.0, 4.0, radius=0.4),
                 waypoint(3, 0.0, 4.0, 3.0, radius=0.4)]
        await mission.upload_mission(items)
        downloaded = await mission.download_mission()
        report["download"] = [(i.seq, i.command, i.x, i.y) for i in downloaded]
        report["upload"] = [(i.seq, i.command, i.x, i.y) for i in items]
        await mission.start_mission()
        progress = await first(mission.subscribe_mission_progress(), lambda p: p.total > 0 and p.current == p.total,
                               30.0, "mission progress to the end")
        report["progress"] = (progress.current, progress.total)
        for _ in range(40):  # MAVSDK may learn "finished" a message after the progress callback
            report["finished"] = await mission.is_mission_finished()
            if report["finished"]:
                break
            await asyncio.sleep(0.05)
        report["mission_targets"] = [h.vehicle.item_position(it) for it in h.vehicle.mission]

        await action.land()
        await first(telemetry.subscribe_armed(), lambda a: not a, 20.0, "disarmed after landing")
        report["landed_state"] = LandedState(int(await telemetry.landed_state()))
    return report


def test_mavsdk_flies_arm_takeoff_mission_land(tmp_path):
    port = free_udp_port()
    h = Harness(tmp_path / "state", links=[f"udpout:127.0.0.1:{port}"]).start()
    try:
        report = run_session(lambda: fly(h, port), 60.0)
    finally:
        h.stop()
    assert report["all_ok"]
    assert report["position_error_m"][0] < 0.1 and report["position_error_m"][1] < 0.1
    assert report["quaternion_dot"] > 0.999
    assert report["mode_after_takeoff"] == FlightMode.HOLD
    assert report["download"] == report["upload"]
    assert report["progress"] == (4, 4) and report["finished"]
    path = [p for _, p in h.truth_log]
    for seq in (0, 2, 3):
        target = report["mission_targets"][seq]
        assert min(math.dist(p, target) for p in path) <= 0.4, seq
    assert report["landed_state"] == LandedState.ON_GROUND
    assert h.vehicle.mode == "DISARMED"


async def offboard_and_home(h: Harness, port: int) -> dict:
    """The whole parameter list, battery and home; take off, fly an offboard position setpoint,
    stop offboard (Hold), return to launch."""
    report = {}
    async with autopilot(port) as system:
        action, telemetry = ActionAsync(system), TelemetryAsync(system)
        offboard, param = OffboardAsync(system), ParamAsync(system)
        await first(telemetry.subscribe_health(), lambda x: x.is_armable, 10.0, "armable")
        every = await param.get_all_params()
        report["params"] = {p.name: p.value for p in every.float_params} | {p.name: p.value for p in every.int_params}
        report["battery"] = await first(telemetry.subscribe_battery(), lambda b: b.voltage_v > 0, 5.0, "battery")
        report["home"] = await first(telemetry.subscribe_home(), lambda x: True, 5.0, "home")

        await action.arm()
        await action.takeoff()
        await first(telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 2.4, 10.0, "2.5 m up")
        target = PositionNedYaw(2.0, 1.0, -2.5, 0.0)  # local NED about the origin: thesis (2, -1, 2.5)
        await offboard.set_position_ned(target)  # MAVSDK streams it from here on, as PX4 needs
        await offboard.start()
        report["offboard_mode"] = FlightMode(int(await first(telemetry.subscribe_flight_mode(), lambda x: True, 2.0,
                                                             "flight mode")))
        await first(telemetry.subscribe_position_velocity_ned(),
                    lambda pv: math.dist((pv.position.north_m, pv.position.east_m, pv.position.down_m),
                                         (2.0, 1.0, -2.5)) < 0.15, 15.0, "at the offboard setpoint")
        report["at_target"] = h.truth().p
        await offboard.stop()
        report["after_stop"] = FlightMode(int(await first(telemetry.subscribe_flight_mode(),
                                                          lambda x: x != FlightMode.OFFBOARD, 3.0, "out of offboard")))
        await action.return_to_launch()
        report["rtl_mode"] = FlightMode(int(await first(telemetry.subscribe_flight_mode(),
                                                        lambda x: x == FlightMode.RETURN_TO_LAUNCH, 3.0, "RTL")))
        await first(telemetry.subscribe_armed(), lambda a: not a, 30.0, "disarmed at home")
        report["landed_at"] = h.truth().p
    return report


def test_mavsdk_reads_every_parameter_battery_home_and_flies_offboard_then_rtl(tmp_path):
    port = free_udp_port()
    h = Harness(tmp_path / "state", links=[f"udpout:127.0.0.1:{port}"]).start()
    try:
        report = run_session(lambda: offboard_and_home(h, port), 60.0)
    finally:
        h.stop()
    assert set(report["params"]) == set(h.server.params.names)
    assert report["params"]["MIS_TAKEOFF_ALT"] == pytest.approx(2.5) and report["params"]["FS_GCS_ACT"] == 0
    battery = report["battery"]  # the simulated default pack: 4 cells, full
    assert 16.0 < battery.voltage_v < 16.85 and battery.remaining_percent > 95.0
    home = report["home"]
    assert (home.latitude_deg, home.longitude_deg) == pytest.approx(ORIGIN[:2], abs=1e-6)
    assert report["offboard_mode"] == FlightMode.OFFBOARD
    assert math.dist(report["at_target"], (2.0, -1.0, 2.5)) < 0.2
    assert report["after_stop"] == FlightMode.HOLD
    assert report["rtl_mode"] == FlightMode.RETURN_TO_LAUNCH
    assert math.hypot(*report["landed_at"][:2]) < 0.3 and report["landed_at"][2] < 0.15


async def take_off_and_land(port: int) -> dict:
    report = {}
    async with autopilot(port) as system:
        action, telemetry, param = ActionAsync(system), TelemetryAsync(system), ParamAsync(system)
        await first(telemetry.subscribe_health(), lambda x: x.is_armable and x.is_local_position_ok, 20.0, "armable")
        report["takeoff_alt"] = await param.get_param_float("MIS_TAKEOFF_ALT")
        await action.arm()
        await action.takeoff()
        await first(telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 2.3, 20.0, "2.5 m up")
        await first(telemetry.subscribe_flight_mode(), lambda x: FlightMode(int(x)) == FlightMode.HOLD, 10.0,
                    "Hold after the take-off")
        await action.land()
        await first(telemetry.subscribe_armed(), lambda a: not a, 30.0, "disarmed after landing")
        report["landed_state"] = LandedState(int(await telemetry.landed_state()))
    return report


@pytest.mark.parametrize("bridge", ["sitl", "px4", "ardupilot"])
def test_mavsdk_takes_off_and_lands_the_companion_process_on_each_bridge(tmp_path, bridge):
    """`quatstack sitl` (and `quatstack fc-emulator` for the px4 / ardupilot bridges) and `quatstack
    companion` as processes, MAVSDK on the companion's ground-station link: healthy, a parameter, arm,
    take off, Hold, land; checked on the simulator's ground truth."""
    from missions.demo import read_truth
    from test_bridges_fc import Processes

    procs = Processes(tmp_path)
    port = free_udp_port()
    truth_dir = tmp_path / "truth"
    try:
        if bridge == "sitl":
            sim = procs.spawn("sitl", ["-m", "missions.cli", "sitl", "demo_field", "--base-port", "0", "--quiet",
                                       "--truth-log", str(truth_dir)], pipe=True)
            fc = next(line.split()[-1] for line in procs.read_until(sim, "ready") if line.startswith("vehicle "))
        else:
            fc = procs.sitl_and_fc(bridge, sitl_args=("--truth-log", str(truth_dir))).replace("udpin:", "udpout:")
        procs.spawn("companion", ["-m", "missions.cli", "companion", "--airframe", "thesis_quad", "--bridge", bridge,
                                  "--fc", fc, "--gcs", f"udpout:127.0.0.1:{port}",
                                  "--state-dir", str(tmp_path / "state")])
        report = run_session(lambda: take_off_and_land(port), 90.0)
    finally:
        procs.stop()
    assert report["takeoff_alt"] == pytest.approx(2.5)
    assert report["landed_state"] == LandedState.ON_GROUND
    truth = read_truth(truth_dir / "vehicle1.csv")
    z = truth["p_z"] - truth["p_z"][0]
    assert 2.3 < z.max() < 2.8, z.max()
    assert z[-1] < 0.1 and truth["armed"][-1] == 0.0
