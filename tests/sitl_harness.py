"""The simulator's HIL server and the real companion loop (run_onboard + the sitl bridge) in one
event loop, for tests that need both sides of the PX4 simulator API without spawning processes
(run_with_companion); and a fleet flown by processes under `quatstack up`'s Launch (fly_fleet)."""

import asyncio
import csv
import time

import numpy as np

from companion.process import run_onboard
from firmware_bridge import make_bridge
from missions.gcs_client import GcsClient
from missions.launcher import Launch
from missions.runner import vehicle_model
from missions.scenario import load_scenario
from sitl.airframe import load_airframe
from sitl.hil_server import HilServer
from sitl.scenario import build_world


def run_with_companion(tmp_path, scenario_text: str, duration: float, stats: bool = False, on_tick=None):
    """Fly `duration` simulated seconds of the scenario (its first vehicle, thesis quad) in
    lockstep with one companion; returns the HilServer (for its stats)."""
    path = tmp_path / "scenario.toml"
    path.write_text(scenario_text)
    scenario = load_scenario(path)
    world = build_world(scenario)
    airframe = load_airframe("thesis_quad")

    async def main():
        server = HilServer(world, base_port=0, origin=scenario.origin, stats=stats)
        ports = await server.start()
        bridge = make_bridge("sitl", f"tcp:127.0.0.1:{ports[0]}", px4_order=airframe.px4_order(),
                             origin=tuple(scenario.origin))
        companion = asyncio.ensure_future(run_onboard(
            vehicle_model(airframe), bridge, ["udpin:127.0.0.1:0"], state_dir=tmp_path / "state",
            origin=tuple(scenario.origin), on_tick=on_tick))
        try:
            await asyncio.wait_for(server.run(duration, start_timeout=10.0), 60.0)
        finally:
            companion.cancel()
            try:
                await companion
            except (asyncio.CancelledError, Exception):
                pass
            await server.close()
        return server
    return asyncio.run(main())


def fly_fleet(scenario_path, tmp_path, mode: str, duration: float) -> tuple[dict, dict]:
    """`quatstack up`'s Launch of a fleet scenario flown to its end as a user flies it: a ground
    station per vehicle selects `mode` and arms, then keeps listening and sending its heartbeat
    (a vehicle that lost its GCS says MAV_STATE_CRITICAL, which its peers take for faulty) until
    the simulator ends at `duration` and writes the truth. The truth logs {vehicle: {column: array}}
    and every child's log file {"the peer router": Path, ...}."""
    launch = Launch(scenario_path, gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state",
                    truth_dir=tmp_path / "truth", duration=duration, armband=False)
    assert launch.peers
    with launch:
        stations = []
        try:
            for i, port in enumerate(launch.api_ports):
                gcs = GcsClient(f"udpin:127.0.0.1:{port}", sysid=i + 1, timeout=30.0)
                gcs.open()
                stations.append(gcs)
                assert gcs.wait_ready(30.0), f"vehicle {i + 1}: pre-arm checks never passed"
                name, confirmed = gcs.set_mode(mode)  # DO_SET_MODE with the mode's custom mode
                assert confirmed and name == mode, name
                assert gcs.arm()
            simulator, deadline = launch.procs[0], time.monotonic() + 300
            while simulator.poll() is None:
                assert time.monotonic() < deadline, "the simulator never reached the end"
                for gcs in stations:
                    for _ in gcs._pump(time.monotonic() + 0.05):
                        pass
        finally:
            for gcs in stations:
                gcs.close()
        child_logs = dict(zip(launch.names, launch.logs))  # the launch forgets its children once stopped
    logs = {}
    for spec in launch.scenario.vehicles:
        with (tmp_path / "truth" / f"{spec.name}.csv").open() as f:
            rows = list(csv.DictReader(f))
        logs[spec.name] = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    return logs, child_logs
