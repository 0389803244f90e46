"""Companion killed (kill -9) mid-mission and started again on the same state directory, with real
processes in lockstep (`quatstack sitl` + `quatstack companion`, flown by the ground-station client;
missions/restart_trial.py): the vehicle does not fall, home is kept, the mission goes on to its
landing; parameters and the stored mission survive; the killed run's .tlog reads with pymavlink's
mavlogdump.py. One flight for the whole file (module fixture); each test checks one promise on it."""

import subprocess
import sys
from pathlib import Path

import pytest

from missions.restart_trial import HEIGHT_LOSS_MAX, HOME_DRIFT_MAX, SINK_MAX, process_trial

KILL_AFTER_ITEM = 2  # the companion dies once this item (a waypoint of the square, 3 m up) is reached


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    return process_trial(tmp_path_factory.mktemp("restart"), kill_after_item=KILL_AFTER_ITEM)


def test_the_mission_goes_on_after_the_restart_and_lands(trial):
    reached_after = trial.extra["reached_after"]
    assert "t_kill" in trial.extra, "\n".join(trial.texts)  # it was killed, at item 2
    assert trial.resumed_text.startswith("Restarted in the air: armed, MISSION at item "), "\n".join(trial.texts)
    assert reached_after and min(reached_after) >= KILL_AFTER_ITEM  # it continued, not started over
    assert trial.finished  # to the last item, the landing; landed and disarmed


def test_the_vehicle_does_not_fall_or_touch_the_ground_in_between(trial):
    assert not trial.touched_ground
    assert trial.height_loss <= HEIGHT_LOSS_MAX and trial.sink <= SINK_MAX, (trial.height_loss, trial.sink)


def test_home_is_kept_across_the_restart(trial):
    assert trial.home_drift <= HOME_DRIFT_MAX, (trial.extra["home_before"], trial.extra["home_after"])


def test_parameters_and_the_stored_mission_survive(trial):
    assert trial.extra["cruise_after"] == pytest.approx(1.5)
    key = [(i.command, round(i.x, 6), round(i.y, 6), round(i.z, 2)) for i in trial.extra["mission"].items]
    assert [(i.command, round(i.x, 6), round(i.y, 6), round(i.z, 2)) for i in trial.extra["downloaded"]] == key


def test_state_files_are_owner_only(trial):
    state = trial.extra["state_dir"]
    assert (state.stat().st_mode & 0o777) == 0o700
    files = [p for p in state.iterdir() if p.is_file()]
    assert {"params.json", "mission.json", "flight_state.json"} <= {p.name for p in files}
    for path in files:
        assert (path.stat().st_mode & 0o777) == 0o600, path


def test_the_killed_runs_tlog_reads_with_mavlogdump(trial):
    tlogs = trial.extra["tlogs"]
    assert len(tlogs) == 2  # the killed run's and the restarted one's
    dump = subprocess.run([sys.executable, str(Path(sys.executable).parent / "mavlogdump.py"), "--types",
                           "HEARTBEAT,MISSION_ITEM_REACHED", str(tlogs[0])], capture_output=True, text=True,
                          timeout=30)
    assert dump.returncode == 0 and "Traceback" not in dump.stderr, dump.stderr
    lines = dump.stdout.splitlines()
    assert sum("HEARTBEAT" in line for line in lines) >= 2
    # complete up to the last flush before the kill (the trial waits for one after the reach)
    assert tlogs[0].stat().st_size >= trial.extra["tlog_flushed"]
    reached = [line for line in lines if "MISSION_ITEM_REACHED" in line]
    assert any(f"seq : {KILL_AFTER_ITEM}" in line for line in reached), reached
