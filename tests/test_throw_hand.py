"""THROW flown through `quatstack run`'s runner (missions/runner.py) with the simulated hand
(sitl/hand.py): a vehicle armed in THROW (scenario key `mode`) is thrown and recovers, or is
carried, set down, shaken or dropped from too low and never starts its motors; one never thrown is
disarmed; the literal start (TH_START_LIT) spins the motors in the hand.  The stages are read from
the runner's tm_THR_* columns (contract: docs/modes.md, THROW)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from companion.modes.throw import FREE_FALL, HANDED_OVER, RECOVERED, WAITING  # noqa: E402
from conftest import ORIGIN  # noqa: E402
from missions.runner import run_scenario  # noqa: E402
from missions.scenario import scenario_from_dict  # noqa: E402


def fly(hand: dict, position=(0.0, 0.0, 1.5), attitude_deg=(0.0, 0.0, 0.0), duration=8.0, params=None):
    sc = scenario_from_dict({"origin": list(ORIGIN), "duration": duration, "seed": 3, "vehicles": [{
        "airframe": "ardrone2", "controller": "sliding_mode", "mode": "THROW", "position": list(position),
        "attitude_deg": list(attitude_deg), "mocap": {"rate": 100.0}, "params": dict(params or {}),
        "hand": {"hold": 1.0, **hand}}]}, "throw test")
    result = run_scenario(sc)
    (name,) = result.logs
    return result.logs[name], result.events[name]


def first(log, stage: int):
    """Flight time the stage was first reached (None: never)."""
    hit = np.nonzero(log["tm_THR_STAGE"] >= stage)[0]
    return float(log["t"][hit[0]]) if len(hit) else None


def motors_ran(log) -> bool:
    return bool(np.any(np.column_stack([log[f"u_{i}"] for i in range(4)]) > 0.0))


def tilt_deg(log, i) -> float:
    qx, qy = log["q_x"][i], log["q_y"][i]
    return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy)))))


THROWS = {
    "upside_down": dict(attitude_deg=(180.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)),
    "propellers_down_tumbling": dict(attitude_deg=(170.0, 20.0, 0.0), rates=(2.0, -3.0, 0.0)),
    "yaw_spin_3_rev_s": dict(attitude_deg=(20.0, -15.0, 0.0), rates=(0.0, 0.0, 6.0 * math.pi)),
    "tumble_720_deg_s": dict(attitude_deg=(30.0, 0.0, 0.0), rates=(8.886, 8.886, 0.0)),
}


@pytest.mark.parametrize("name", THROWS)
def test_thrown_by_the_hand_the_ar_drone_recovers_and_hands_over(name):
    """Released 1.8 m up at 5.5 m/s (and 0.5 m/s forward); the spin takes longest: its yaw rate must
    fall below alpha_Omega (pi/4 rad/s) before gamma_R hands over, on the AR.Drone's weak yaw torque."""
    spec = THROWS[name]
    log, events = fly({"profile": "throw", "release_velocity": [0.5, 0.0, 5.5], "release_rates": list(spec["rates"])},
                      position=(0.0, 0.0, 1.8), attitude_deg=spec["attitude_deg"],
                      duration=16.0 if name.startswith("yaw") else 7.0)
    released = next(t for t, e in events if e == "release")
    assert first(log, FREE_FALL) is not None and first(log, FREE_FALL) >= released - 0.01  # not in the hand
    assert not motors_ran({k: v[log["t"] < released] for k, v in log.items()})  # stopped in the hand
    assert first(log, RECOVERED) is not None and first(log, HANDED_OVER) is not None
    after = log["t"] > released
    assert np.min(log["p_z"][after]) > 1.5  # it never fell far below the release point
    assert not any(e == "touchdown" for _, e in events)
    end = len(log["t"]) - 1
    assert tilt_deg(log, end) < 5.0 and abs(log["v_z"][end]) < 0.2  # hovering


@pytest.mark.parametrize("hand", [
    {"profile": "carry", "duration": 6.0},
    {"profile": "set_down"},
    {"profile": "shake", "frequency": 3.0, "peak_g": 3.0},
    {"profile": "shake", "frequency": 5.0, "peak_g": 4.0, "axis": [1.0, 0.0, 1.0]},
], ids=["carry", "set_down", "shake_3hz", "shake_5hz_4g"])
def test_the_hand_carrying_setting_down_or_shaking_it_never_starts_the_motors(hand):
    log, _ = fly(hand, position=(0.0, 0.0, 1.0), duration=9.0)
    assert not motors_ran(log)
    assert set(np.unique(log["tm_THR_STAGE"])) <= {WAITING, WAITING + 1}  # at most "launched" (a push)
    assert first(log, FREE_FALL + 1) is None


def test_a_drop_lower_than_th_drop_h_never_starts_the_motors_and_a_higher_one_does():
    low, _ = fly({"profile": "drop"}, position=(0.0, 0.0, 0.4), duration=3.0)  # TH_DROP_H = 0.5 m
    assert not motors_ran(low)
    high, events = fly({"profile": "drop"}, position=(0.0, 0.0, 3.0), duration=3.0)
    released = next(t for t, e in events if e == "release")
    on = np.nonzero(np.max(np.column_stack([high[f"u_{i}"] for i in range(4)]), axis=1) > 0.0)[0]
    assert len(on) and high["t"][on[0]] - released == pytest.approx(math.sqrt(2 * 0.5 / 9.81), abs=0.03)


def test_never_thrown_it_is_disarmed_after_th_wait_tout():
    log, events = fly({"profile": "hold"}, duration=4.0, params={"TH_WAIT_TOUT": 2.5})
    assert not motors_ran(log)
    stage = log["tm_THR_STAGE"]
    assert stage[log["t"] < 2.4].max() == WAITING
    armed_until = log["t"][np.nonzero(stage == WAITING)[0][-1]]
    assert armed_until == pytest.approx(2.5, abs=0.05)  # then THROW is left: disarmed
    assert np.all(stage[log["t"] > 2.6] == 0)


def test_the_literal_start_spins_the_motors_in_the_hand_when_it_is_shaken():
    """TH_START_LIT = 1, the thesis's (4.56): rotors at gamma_mu, which the shake's 3 g peaks set to 1."""
    log, _ = fly({"profile": "shake", "frequency": 3.0, "peak_g": 3.0}, position=(0.0, 0.0, 1.0), duration=5.0,
                 params={"TH_START_LIT": 1})
    assert motors_ran(log)  # spinning propellers in the hand that shakes it
    assert np.max(log["tm_THR_GMU"]) > 0.99


def test_a_mission_starts_with_throw_in_the_hand_and_resumes_after_the_handover():
    """[DO_SET_MODE 13:0, NAV_WAYPOINT, NAV_LAND] with TH_NEXT_MODE 2: armed in MISSION, the first item
    puts the vehicle in THROW (motors stopped, no take-off first), the hand throws it, and once
    recovered the mission goes on to the waypoint and lands."""
    from companion.mission_items import DO_SET_MODE, FRAME_LOCAL_NED, NAV_LAND, NAV_WAYPOINT, MissionItem
    from companion.onboard import Onboard
    from companion.tick import OnboardTick
    from companion.vehicle import Vehicle
    from firmware_bridge.local import LocalSim
    from missions.runner import vehicle_model
    from sitl.scenario import build_world

    sc = scenario_from_dict({"origin": list(ORIGIN), "vehicles": [{
        "airframe": "ardrone2", "controller": "sliding_mode", "position": [0.0, 0.0, 1.8], "mocap": {"rate": 100.0},
        "hand": {"profile": "throw", "after_arming": 0.5, "release_velocity": [0.5, 0.0, 5.5]}}]}, "mission toss")
    world = build_world(sc)
    bridge = LocalSim(world, sc.control_rate, ORIGIN).bridge(0)
    onboard = Onboard(vehicle_model(sc.vehicles[0].airframe), "sliding_mode", "mocap")
    v = Vehicle(onboard.model, {"TH_NEXT_MODE": 2, "LOOP_POS_HZ": sc.control_rate})
    tick = OnboardTick(onboard, v)
    waypoint = MissionItem(1, FRAME_LOCAL_NED, NAV_WAYPOINT, x=int(1.0e4), y=0, z=-2.5)
    v.set_mission([MissionItem(0, 0, DO_SET_MODE, param1=1, param2=13, param3=0), waypoint,
                   MissionItem(2, FRAME_LOCAL_NED, NAV_LAND, z=0.0)])
    modes, reached = [], []
    for k in range(int(25.0 * sc.control_rate)):
        frame = bridge.sense()
        bridge.answer(tick.commands(frame), v.armed)
        if k == 1:
            assert v.manager.start_scripted("MISSION").ok
        if not modes or modes[-1] != v.mode:
            modes.append(v.mode)
        reached += [e.seq for e in v.drain_events() if e.kind == "reached"]
        if k > 2 and not v.armed:
            break
    assert modes[:4] == ["DISARMED", "MISSION", "THROW", "MISSION"] and not v.armed
    assert reached[:2] == [0, 1] and 2 in reached  # the DO item, the waypoint after the throw, the landing
    assert "handed_over" in v.modes["THROW"].timeline
    assert world.vehicles[0].body.state.p[2] < 0.2  # landed


def test_the_baseline_flies_the_same_throw_through_th_method_1_and_loses_more_height():
    """TH_METHOD 1: the ArduCopter-like baseline (companion/control/throw_baseline.py) in the same
    mode, on the same upside-down throw: it recovers and hands over too, from lower down (it waits
    for 2.5 m/s of lost climb before spooling up, then uprights at 50 % throttle)."""
    throw = {"profile": "throw", "release_velocity": [0.5, 0.0, 5.5]}
    lows = {}
    for method in (0, 1):
        log, events = fly(throw, position=(0.0, 0.0, 1.8), attitude_deg=(180.0, 0.0, 0.0), duration=9.0,
                          params={"TH_METHOD": method})
        released = next(t for t, e in events if e == "release")
        assert first(log, HANDED_OVER) is not None, method
        lows[method] = np.min(log["p_z"][log["t"] > released])
    assert lows[0] > 1.5 and lows[1] < lows[0] - 0.5


def test_with_th_next_mode_land_it_lands_after_the_recovery():
    log, events = fly({"profile": "throw", "release_velocity": [0.5, 0.0, 5.5]}, position=(0.0, 0.0, 1.8),
                      attitude_deg=(90.0, 0.0, 0.0), duration=14.0, params={"TH_NEXT_MODE": 1})
    handed = first(log, HANDED_OVER)
    touchdowns = [t for t, e in events if e == "touchdown"]
    assert handed is not None and touchdowns and touchdowns[0] > handed  # landed by LAND, not fallen
    end = log["t"] > touchdowns[0] + 2.0
    assert not motors_ran({k: v[end] for k, v in log.items()})  # and disarmed
