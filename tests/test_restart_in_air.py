"""Companion killed (kill -9) mid-mission and started again on the same state directory, with real
processes in lockstep (`quatstack sitl` + `quatstack companion`, flown by the ground-station client):
the vehicle does not fall, home is kept, the mission goes on to its landing; parameters and the
stored mission survive; the killed run's .tlog reads with pymavlink's mavlogdump.py. One flight for
the whole file (module fixture); each test checks one promise on it."""

import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from missions.demo import PLAN, read_truth
from missions.gcs_client import GcsClient
from missions.launcher import Launch
from missions.mission_files import read_mission

ROOT = Path(__file__).resolve().parents[1]
KILL_AFTER_ITEM = 2  # the companion dies once this item (a waypoint of the square, 3 m up) is reached


class Flight:
    """What the module's one flight left behind."""


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("restart")
    state = tmp / "state"
    out = Flight()
    out.mission = read_mission(PLAN)
    out.texts, out.reached_after = [], []
    launch = Launch("demo_field", gcs_port=None, api_base=None, sim_base=0, state_root=state,
                    truth_dir=tmp / "truth", armband=False)
    restarted = None
    with launch:
        companion = launch.procs[-1]
        with GcsClient(connect=f"udpin:127.0.0.1:{launch.gcs_port}", timeout=20.0) as gcs:
            gcs.param_set("NAV_CRUISE", 1.5)  # a parameter set before the crash
            out.home_before = None

            def on_line(line: str) -> None:
                nonlocal restarted
                out.texts.append(line)
                if restarted is None and line.startswith(f"reached item {KILL_AFTER_ITEM} "):
                    out.home_before = gcs.state.home  # HOME_POSITION as last streamed
                    os.kill(companion.pid, signal.SIGKILL)
                    companion.wait()
                    out.log = state / "companion-sys1-restarted.log"
                    restarted = subprocess.Popen(companion.args, cwd=ROOT, stdout=out.log.open("w"),
                                                 stderr=subprocess.STDOUT,
                                                 env={**os.environ, "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"})
                elif restarted is not None and line.startswith("reached item "):
                    out.reached_after.append(int(line.split()[2]))

            gcs.log = on_line
            out.summary = gcs.fly(out.mission.items, max_time=120)
            out.home_after = gcs.request_home()
            out.cruise = gcs.param_get("NAV_CRUISE").value
            out.downloaded = gcs.download_mission()
        restarted.send_signal(signal.SIGTERM)
        restarted.wait(10)
    out.truth = read_truth(tmp / "truth" / "vehicle1.csv")
    out.state = state / "sys1"
    out.tlogs = sorted(out.state.glob("*.tlog"))
    return out


def test_the_mission_goes_on_after_the_restart_and_lands(flight):
    assert any(line.startswith(f"reached item {KILL_AFTER_ITEM} ") for line in flight.texts)
    assert flight.summary.landed and flight.summary.disarmed
    assert flight.reached_after, "\n".join(flight.texts)  # the restarted process reached items of its own
    assert max(flight.reached_after) == len(flight.mission.items) - 1  # to the last one, the landing
    assert min(flight.reached_after) >= KILL_AFTER_ITEM  # it continued, not started over
    assert any("Restarted in the air: armed, MISSION" in line for line in flight.texts), flight.texts


def test_the_vehicle_does_not_fall_or_touch_the_ground_in_between(flight):
    truth = flight.truth
    z, contact, t = truth["p_z"], truth["in_contact"], truth["t"]
    airborne = np.flatnonzero(contact == 0.0)
    first, last = airborne[0], airborne[-1]  # from lift-off to the final touchdown
    assert not contact[first:last + 1].any()  # never on the ground in between
    vz = np.gradient(z, t)
    cruise_top = np.percentile(z[first:last], 90)
    # the square is flown 3 m up: nothing between lift-off and the landing's descent falls below
    # 2.5 m of it nor sinks faster than 1 m/s (the fall after a restart today: 3 m at 7.6 m/s)
    landing = np.flatnonzero(z[first:last] > cruise_top - 0.5)[-1] + first
    assert z[np.flatnonzero(z[first:landing] > cruise_top - 0.5)[0] + first:landing].min() > cruise_top - 0.5
    assert vz[first:landing].min() > -1.0


def test_home_is_kept_across_the_restart(flight):
    before, after = flight.home_before, flight.home_after
    assert before is not None and after is not None
    assert math.isclose(after[0], before[0], abs_tol=1e-7) and math.isclose(after[1], before[1], abs_tol=1e-7)
    assert abs(after[2] - before[2]) < 0.05


def test_parameters_and_the_stored_mission_survive(flight):
    assert flight.cruise == pytest.approx(1.5)
    got = [(i.command, round(i.x, 6), round(i.y, 6), round(i.z, 2)) for i in flight.downloaded]
    want = [(i.command, round(i.x, 6), round(i.y, 6), round(i.z, 2)) for i in flight.mission.items]
    assert got == want


def test_state_files_are_owner_only(flight):
    assert (flight.state.stat().st_mode & 0o777) == 0o700
    files = [p for p in flight.state.iterdir() if p.is_file()]
    assert {"params.json", "mission.json", "flight_state.json"} <= {p.name for p in files}
    for path in files:
        assert (path.stat().st_mode & 0o777) == 0o600, path


def test_the_killed_runs_tlog_reads_with_mavlogdump(flight):
    assert len(flight.tlogs) == 2  # the killed run's and the restarted one's
    killed = flight.tlogs[0]
    dump = subprocess.run([sys.executable, str(Path(sys.executable).parent / "mavlogdump.py"), "--types",
                           "HEARTBEAT,MISSION_ITEM_REACHED", str(killed)], capture_output=True, text=True,
                          timeout=30)
    assert dump.returncode == 0, dump.stderr
    lines = dump.stdout.splitlines()
    assert sum("HEARTBEAT" in line for line in lines) >= 2
    # written up to the last flush before the kill: items up to the one before the kill were told
    reached = [line for line in lines if "MISSION_ITEM_REACHED" in line]
    assert any("'seq' : 1" in line or "seq : 1" in line for line in reached), reached
