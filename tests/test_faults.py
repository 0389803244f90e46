"""Injected faults and the failsafes they must trigger (sitl/faults.py, companion/fault_detector.py,
missions/fault_trials.py): every case of the fault table flown in-process lockstep over a few seeds
(bench/faults.py runs 20 and more), the scenario's [[faults]] checked, and the simulator's SIM_*
parameters set over MAVLink on its targets link, with a fault they switch seen on the HIL link, and a
simulator killed under a running companion (real processes: that fault is about processes)."""

from __future__ import annotations

import asyncio
import math
import os
import re
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink import mavutil

from missions.fault_trials import CASES, run_trial
from sitl.faults import KINDS, SIM_PARAMS, Fault, Faults, SimParamError
from sitl.scenario import world_from_dict
from sitl.sensors import ImuSample
from vocabulary.toml_schema import ConfigError

# every case over 2 seeds; a fault flown at three durations (dropouts) takes one seed per duration
_VARIANTS = ("dropout 1 s", "dropout 10 s", "dropout permanent")
TRIALS = [(case, seed) for case in CASES
          for seed in ((_VARIANTS.index(next(v for v in _VARIANTS if v in case.name)) + 1,)
                       if any(v in case.name for v in _VARIANTS) else (1, 2))]


@pytest.mark.parametrize("case,seed", TRIALS, ids=[f"{c.name}-seed{s}" for c, s in TRIALS])
def test_fault_is_detected_and_acted_on(case, seed):
    result = run_trial(case, seed)
    assert result.ok, f"{case.name}, seed {seed}: {result.why} (texts: {result.text!r})"
    assert result.detected <= case.deadline
    if "landed" in case.outcome and result.outcome == "landed":
        assert result.touchdown_speed <= 1.5


def test_the_documented_faults_table_loads():
    doc = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text()
    section = doc.split("## Faults (`[[faults]]`)\n", 1)[1].split("\n## ", 1)[0]
    (block,) = re.findall(r"```toml\n(.*?)```", section, re.S)
    world = world_from_dict(tomllib.loads('[[vehicles]]\nposition = [0.0, 0.0, 0.0]\n' + block), "doc")
    assert [f.kind for f in world.faults] == ["mocap_dropout", "motor_off"]
    assert world.faults[1].args == {"motor": 1, "multiplier": 0.0} and world.faults[1].vehicle == 0
    kinds = set(re.findall(r"^\| `(\w+)`(?:, `(\w+)`)? \|", section, re.M))
    assert {k for pair in kinds for k in pair if k} == set(KINDS)


def test_scenario_faults_are_checked_with_one_line_errors():
    base = {"vehicles": [{"position": [0.0, 0.0, 0.0]}]}
    world = world_from_dict({**base, "faults": [{"kind": "motor_off", "at": 2.0, "motor": 3, "duration": 1.0}]}, "s")
    assert world.faults == [Fault("motor_off", 2.0, 1.0, None, {"motor": 3})]
    for faults, words in (([{"kind": "motor_off", "charge": 5.0}], "unknown argument 'charge'"),
                          ([{"kind": "gps_dropout", "vehicle": 1}], "only 1 vehicle"),
                          ([{"kind": "engine"}], "kind")):
        with pytest.raises(ConfigError) as err:
            world_from_dict({**base, "faults": faults}, "s.toml")
        assert words in str(err.value) and "\n" not in str(err.value)


def test_faults_apply_only_while_active_and_only_to_their_vehicle():
    faults = Faults([Fault("motor_stuck", at=1.0, duration=1.0, vehicle=0, args={"motor": 2}),
                     Fault("imu_stuck", at=1.0, vehicle=1)])
    assert faults.motors(0, 0.5, [0.4, 0.4, 0.4, 0.4]) == [0.4, 0.4, 0.4, 0.4]
    assert faults.motors(0, 1.0, [0.4, 0.5, 0.4, 0.4])[1] == 0.5  # stuck at its command of the onset
    assert faults.motors(0, 1.5, [0.1, 0.9, 0.1, 0.1]) == [0.1, 0.5, 0.1, 0.1]
    assert faults.motors(1, 1.5, [0.1, 0.9, 0.1, 0.1]) == [0.1, 0.9, 0.1, 0.1]
    assert faults.motors(0, 2.0, [0.1, 0.9, 0.1, 0.1]) == [0.1, 0.9, 0.1, 0.1]  # over
    first = ImuSample(1.0, (0.0, 0.0, 9.8), (0.1, 0.0, 0.0), (0.2, 0.0, -0.4))
    later = ImuSample(1.1, (1.0, 0.0, 9.8), (0.5, 0.0, 0.0), (0.2, 0.0, -0.4))
    assert faults.sense(1, 1.0, first, None, None)[0].gyro == first.gyro
    held = faults.sense(1, 1.1, later, None, None)[0]
    assert (held.t, held.accel, held.gyro) == (1.1, first.accel, first.gyro)
    assert faults.sense(0, 1.1, later, None, None)[0] is later


def test_sim_params_switch_faults_and_refuse_bad_values():
    faults = Faults()
    assert not faults
    faults.set_param("SIM_VEHICLE", 2, 0.0)
    faults.set_param("SIM_GYR_BIAS_Z", 0.5, 3.0)  # FRD z is the thesis frame's -z
    sample = ImuSample(3.0, (0.0, 0.0, 9.8), (0.0, 0.0, 0.0), (0.2, 0.0, -0.4))
    assert faults.sense(1, 3.0, sample, None, None)[0].gyro == (0.0, 0.0, -0.5)
    assert faults.sense(0, 3.0, sample, None, None)[0] is sample  # SIM_VEHICLE 2: the second vehicle only
    faults.set_param("SIM_GYR_BIAS_Z", 0.0, 4.0)
    assert not faults
    for name, value in (("SIM_ENGINE_FAIL", 1.5), ("SIM_GYR_RND", math.nan), ("SIM_NOPE", 1), ("SIM_FC_CUT", 2)):
        with pytest.raises(SimParamError):
            faults.set_param(name, value, 0.0)


SCENARIO = """
duration = 30.0
[[vehicles]]
position = [0.0, 0.0, 0.0]
[vehicles.gps]
rate = 10.0
"""


def test_sim_params_over_mavlink_on_the_targets_link(tmp_path):
    """A ground station reaches the simulator's SIM_* parameters on its targets link (PARAM protocol,
    system SIM_SYSID); SIM_GPS_DISABLE 1 stops the HIL_GPS the flight stack gets on the HIL link."""
    from sitl.hil_server import HilServer
    from sitl.sim_param_link import SIM_PARAM_COMPID, SIM_PARAM_SYSID as SIM_SYSID
    from sitl.scenario import build_world

    world = build_world(world_from_dict(tomllib.loads(SCENARIO), "s"))

    async def main():
        server = HilServer(world, base_port=0, lockstep=False, realtime=True, targets_link="udpin:127.0.0.1:0")
        ports = await server.start()
        gcs_port = server.targets_link.transport.get_extra_info("sockname")[1]
        loop = asyncio.get_running_loop()
        stack = mavutil.mavlink_connection(f"tcp:127.0.0.1:{ports[0]}", source_system=1, source_component=1)
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs_port}", source_system=255, source_component=190)
        runner = asyncio.ensure_future(server.run(20.0, start_timeout=10.0))

        def exchange():
            stack.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR, mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0)
            gps_before = stack.recv_match(type="HIL_GPS", blocking=True, timeout=5)
            gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            gcs.mav.param_request_list_send(SIM_SYSID, SIM_PARAM_COMPID)
            names = set()
            while len(names) < len(SIM_PARAMS):
                msg = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
                assert msg is not None, f"only {sorted(names)}"
                assert (msg.get_srcSystem(), msg.param_count) == (SIM_SYSID, len(SIM_PARAMS))
                names.add(msg.param_id)
            gcs.mav.param_set_send(SIM_SYSID, SIM_PARAM_COMPID, b"SIM_GPS_DISABLE", 1.0,
                                   mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            echo = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
            gcs.mav.param_set_send(SIM_SYSID, SIM_PARAM_COMPID, b"SIM_GPS_DISABLE", 7.0,
                                   mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            refused = gcs.recv_match(type=["PARAM_VALUE", "STATUSTEXT"], blocking=True, timeout=5)
            stack.recv_match(type="HIL_SENSOR", blocking=True, timeout=5)  # drain what was sent before
            stack.port.settimeout(0.05)
            gps_after = stack.recv_match(type="HIL_GPS", blocking=True, timeout=1.0)
            return gps_before, names, echo, refused, gps_after

        try:
            return await loop.run_in_executor(None, exchange)
        finally:
            server.stop()
            await asyncio.wait_for(runner, 10)
            await server.close()
            stack.close()
            gcs.close()

    gps_before, names, echo, refused, gps_after = asyncio.run(main())
    assert gps_before is not None
    assert names == {p.name for p in SIM_PARAMS}
    assert (echo.param_id, echo.param_value) == ("SIM_GPS_DISABLE", 1.0)
    assert refused.get_type() == "STATUSTEXT" and "SIM_GPS_DISABLE" in refused.text
    assert gps_after is None
    assert world.faults.params["SIM_GPS_DISABLE"] == 1


def test_simulator_killed_the_companion_stops_with_a_one_line_error(tmp_path):
    """kill -9 of the simulator under a flying companion: the firmware link closes, and the companion
    stops at once with one line naming the lost link (exit 1), no traceback, no hang."""
    root = Path(__file__).resolve().parents[1]
    sim = subprocess.Popen([sys.executable, "-m", "missions.cli", "sitl", "hover_noise", "--base-port", "0", "--speed", "1"],
                           cwd=root, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    companion = None
    try:
        port = int(sim.stdout.readline().split()[3].rsplit(":", 1)[1])
        companion = subprocess.Popen(
            [sys.executable, "-m", "missions.cli", "companion", "--fc", f"tcp:127.0.0.1:{port}", "--gcs",
             "udpin:127.0.0.1:0", "--state-dir", str(tmp_path / "state")],
            cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for line in companion.stdout:  # motion capture has come in: it has chosen its estimator
            if "Estimator auto" in line:
                break
        sim.send_signal(signal.SIGKILL)
        sim.wait(10)
        _, err = companion.communicate(timeout=20)
    finally:
        for proc in (sim, companion):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(10)
    assert companion.returncode == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quatstack companion: error: sitl bridge:"), err
