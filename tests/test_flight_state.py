"""The flight state a restart resumes (companion/flight_state.py, flight_state_store.py), in-process:
the onboard parts are built again on a world that flies on, as a restarted process builds them; the
process-level kill -9 is tests/test_restart_in_air.py."""

import json
import math
import os

from companion import mission_items as MI
from companion.flight_state import Resume, flying, snapshot
from companion.flight_state_store import FlightStateStore
from companion.mission_items import MissionItem
from companion.onboard import Onboard
from companion.tick import OnboardTick
from companion.vehicle import Vehicle
from conftest import Flight


def restart(f: Flight, saved: dict | None) -> None:
    """New onboard parts, as a new process builds them; the world flies on (motors off until it answers)."""
    f.onboard = Onboard(f.onboard.model, "state_feedback", "mocap")
    f.v = Vehicle(f.onboard.model)
    if flying(saved):
        resume = Resume(saved)
        resume.prepare(f.v)
        f.v.manager.resume = resume
    f.onboard_tick = OnboardTick(f.onboard, f.v)
    f.events = []


def through_json(saved: dict) -> dict:
    return json.loads(json.dumps(saved))


def square(z: float = 2.0) -> list[MissionItem]:
    def wp(seq, x, y):  # local NED, x and y in m * 1e4 as MISSION_ITEM_INT carries them
        return MissionItem(seq, MI.FRAME_LOCAL_NED, MI.NAV_WAYPOINT, 0, 1, 0.0, 0.3, 0.0, math.nan,
                           round(x * 1e4), round(-y * 1e4), -z)
    return [wp(0, 3.0, 0.0), wp(1, 3.0, 3.0), wp(2, 0.0, 3.0), wp(3, 0.0, 0.0)]


def test_a_restart_in_hold_rearms_in_the_air_holds_and_keeps_home():
    f = Flight()
    f.take_off(2.0)
    home, saved = f.v.home, through_json(snapshot(f.v))
    restart(f, saved)
    heights = []
    for _ in range(int(3 * f.rate)):
        f.tick()
        heights.append(f.p[2])
    assert f.v.armed and f.v.mode == "HOLD" and f.v.in_air
    assert f.v.home == home
    assert min(heights) > 1.8  # held, not dropped
    assert any(t.startswith("Restarted in the air: armed, HOLD, home kept") for t in f.texts()), f.texts()


def flying_the_square_until(index: int) -> Flight:
    f = Flight()
    f.take_off(2.0)
    f.v.set_mission(square())
    assert f.v.start_mission().ok
    assert f.run(30, lambda: f.v.mission_index == index)
    restart(f, through_json(snapshot(f.v)))
    return f


def test_a_mission_continues_from_its_saved_item_and_finishes():
    f = flying_the_square_until(2)
    f.v.set_mission(square())  # the stored mission, restored from mission.json
    assert f.run(40, lambda: f.v.mission_state == 5)  # MISSION_STATE_COMPLETE
    assert f.reached() == [2, 3]  # went on from item 2, not from the start
    assert any("MISSION at item 2" in t for t in f.texts()), f.texts()


def test_another_stored_mission_is_not_continued_the_vehicle_holds():
    f = flying_the_square_until(1)
    f.v.set_mission(square(z=3.0))  # a different mission in the store
    f.run(1.0)
    assert f.v.armed and f.v.mode == "HOLD"


def test_rtl_carries_on_to_the_landing_at_home():
    f = Flight()
    f.take_off(2.0)
    assert f.v.goto((4.0, 0.0, 2.0)).ok
    f.run(4.0)
    assert f.v.rtl().ok
    f.run(0.5)
    restart(f, through_json(snapshot(f.v)))
    f.run(0.2)
    assert f.v.mode == "RTL"
    assert f.run(40, lambda: not f.v.armed)
    assert math.hypot(f.p[0], f.p[1]) < 0.5 and f.p[2] < 0.2  # home, on the ground


def test_a_vehicle_on_the_ground_is_not_resumed_whatever_the_file_says():
    f = Flight()
    f.run(0.5)  # resting at home
    f.v.arm()
    saved = through_json(snapshot(f.v))
    saved["in_air"] = True  # a state saved in the air, the vehicle since fallen or carried down
    restart(f, saved)
    f.run(1.0)
    assert not f.v.armed
    assert any("not resumed, disarmed" in t for t in f.texts()), f.texts()
    assert f.v.manager.resume is None


def test_the_store_refuses_old_or_broken_files_and_writes_owner_only(tmp_path):
    store = FlightStateStore(tmp_path / "state" / "flight_state.json")
    assert store.load(1000.0, 30.0) == (None, None)
    store.write({"armed": True}, wall=1000.0)
    assert (store.path.stat().st_mode & 0o777) == 0o600 and (store.path.parent.stat().st_mode & 0o777) == 0o700
    assert store.load(1010.0, 30.0)[0]["armed"] is True
    saved, note = store.load(1031.0, 30.0)
    assert saved is None and "31 s ago (STATE_MAX_AGE 30 s)" in note
    store.path.write_text("{half a fi")
    saved, note = store.load(1000.0, 30.0)
    assert saved is None and "unreadable flight state ignored" in note
    assert not [p for p in os.listdir(store.path.parent) if p.endswith(".tmp")]


def test_writes_are_bounded_by_state_rate_and_skip_an_unchanged_disarmed_state():
    store = FlightStateStore("unused")
    disarmed, armed = {"armed": False}, {"armed": True}
    assert store.due(disarmed, 0.0, 5.0)
    store.mark(disarmed, 0.0)
    assert not store.due(disarmed, 10.0, 5.0)  # nothing new on the ground: no write
    assert not store.due(armed, 0.1, 5.0)  # changed, but within 1 / STATE_RATE of the last write
    assert store.due(armed, 0.2, 5.0)
    store.mark(armed, 0.2)
    assert store.due(armed, 0.4, 5.0)  # armed: rewritten at STATE_RATE, its age tells it is fresh


def test_a_damaged_or_hand_edited_state_is_ignored_not_flown():
    f = Flight()
    f.take_off(2.0)
    good = through_json(snapshot(f.v))
    assert flying(good)
    for key, bad in (("home", [0.0, "x", 1.0]), ("home", [0.0, 1.0]), ("origin", [float("nan"), 0.0, 0.0]),
                     ("mission", {"index": "2"}), ("armed", 1), ("mode", None)):
        assert not flying({**good, key: bad}), (key, bad)
