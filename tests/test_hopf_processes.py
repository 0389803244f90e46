"""HOPF_TRACK flown by separate processes, as a user flies it (§5.1; docs/TRACKING.md "HOPF_TRACK"):
`quatstack up` of a static-UGV scenario starts the simulator (the UGV a MAVLink system of its own)
and the companion; a ground station selects HOPF_TRACK (DO_SET_MODE 16:0) and arms; once the drone
circles, `quatstack gcs hopf centre` and then `quatstack gcs hopf land` (real processes, on a second
link of the companion) ask for the three-stage ending. The ground station sees each stage as a
STATUSTEXT and in HOPF_STAGE, the circle in HOPF_R, and the vehicle land on the UGV and disarm."""

from __future__ import annotations

import math
import subprocess
import sys

from companion.modes.hopf_track import HOPF_MAIN
from missions.launcher import Launch, free_udp_port
from missions.scenario import resolve_scenario_path
from test_gesture_e2e import Station
from vocabulary import px4_modes

HOPF = px4_modes.encode(HOPF_MAIN, 0)
SET_MESSAGE_INTERVAL, LOCAL_POSITION_NED = 511, 32
UGV_NED = (2.0, -1.0)  # the scenario's UGV at thesis (2, 1): north 2, east -1


def gcs_process(port: int, *words: str) -> tuple[int, str, str]:
    """`quatstack gcs --connect udpin:127.0.0.1:PORT ...` run to its end: (status, stdout, stderr)."""
    done = subprocess.run([sys.executable, "-m", "missions.cli", "gcs", "--connect", f"udpin:127.0.0.1:{port}",
                           "--timeout", "20", *words], capture_output=True, text=True, timeout=60)
    return done.returncode, done.stdout, done.stderr


def test_a_ground_station_flies_the_three_stage_ending_over_processes(tmp_path):
    text = resolve_scenario_path("hopf_static").read_text()
    scenario = tmp_path / "hopf_gcs.toml"
    scenario.write_text(text.split("[[vehicles.commands]]")[0])  # the stage commands come from the GCS here
    second = free_udp_port()
    with Launch(scenario, gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state",
                extra_links=[f"udpout:127.0.0.1:{second}"], armband=False) as launch:
        with Station(launch.gcs_port) as gcs:
            assert gcs.wait_ready(30.0), "pre-arm checks never passed"
            gcs.command(SET_MESSAGE_INTERVAL, (LOCAL_POSITION_NED, 100_000))
            name, confirmed = gcs.set_mode("HOPF_TRACK")
            assert confirmed and gcs.state.custom_mode == HOPF
            assert gcs.arm()
            gcs.wait_until(lambda: gcs.said("Hopf: lifting and circling"), 30.0, "the generator started")
            gcs.wait_until(lambda: len([r for r in gcs.named("HOPF_R") if abs(r - 1.0) < 0.06]) > 20, 60.0,
                           "circling at 1 m")
            status, out, err = gcs_process(second, "hopf", "centre")
            assert status == 0 and "centre accepted" in out, err
            gcs.wait_until(lambda: gcs.said("Hopf: centring at altitude"), 60.0, "the centring stage")
            status, out, err = gcs_process(second, "hopf", "land")
            assert status == 0 and "land accepted" in out, err
            gcs.wait_until(lambda: gcs.said("Hopf: landed"), 60.0, "the touchdown")
            gcs.wait_until(lambda: not gcs.state.armed, 30.0, "disarmed after the touchdown")
            status, _, err = gcs_process(second, "hopf", "land")  # not in HOPF_TRACK any more: refused
            assert status == 1 and "Hopf denied: not in HOPF_TRACK" in err, err
            assert launch.alive(), launch.exited()
    texts = gcs.state.statustexts
    said = [next(i for i, t in enumerate(texts) if words in t)
            for words in ("Hopf: approaching the target", "Hopf: lifting and circling", "Hopf: centring at altitude",
                          "Hopf: landing on the target", "Hopf: landed")]
    assert said == sorted(said), texts
    stages = gcs.named("HOPF_STAGE")
    assert [s for i, s in enumerate(stages) if i == 0 or s != stages[i - 1]][:5] == [0, 1, 2, 3, 4] or \
        sorted(set(stages)) == [0, 1, 2, 3]  # the last value may be sent just before the mode hands over
    last = gcs.of_type("LOCAL_POSITION_NED")[-1]
    assert math.hypot(last.x - UGV_NED[0], last.y - UGV_NED[1]) < 0.10  # landed on the UGV
    assert 0.25 < -last.z < 0.45  # on its deck (0.25 m high; the legs 0.1 m)
