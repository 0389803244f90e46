"""HOPF_TRACK in-process (§5.1; docs/TRACKING.md "HOPF_TRACK"): the drone hears the UGV only as a
MAVLink system (its reports, filtered by the target's Kalman filter), flown by `quatstack run`'s runner
through the one onboard tick; the goals are measured on ground truth (missions/track_metrics.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.modes.hopf_track import HOPF_MAIN, MAV_CMD_USER_4, MAV_CMD_USER_5
from missions.runner import run_scenario
from missions.scenario import resolve_scenario_path, scenario_from_dict
from vocabulary.toml_schema import read_toml

APPROACH, CIRCLE, CENTRE, LAND, LANDED = range(5)


def scenario(name: str, params: dict | None = None, commands=None, target: dict | None = None, **top):
    """A built-in scenario with its drone's params extended and, if given, its commands, target keys and
    top-level keys replaced."""
    path = resolve_scenario_path(name)
    data = read_toml(path)
    drone = data["vehicles"][0]
    drone["params"] = {**drone.get("params", {}), **(params or {})}
    if commands is not None:
        drone["commands"] = commands
    if target is not None:
        data["targets"][0].update(target)
    data.update(top)
    return scenario_from_dict(data, str(path))


def assert_circle(hopf: dict, tolerance: float = 0.05):
    """μ = 1: a 1.00 ± tolerance m circle about the target's true position, clockwise at 1 rad/s, at h."""
    c = hopf["circle"]
    assert abs(c["radius_mean"] - 1.0) < tolerance, c
    assert c["rate"] == pytest.approx(-1.0, abs=0.02)  # negative about +z: clockwise seen from above
    assert c["turns"] >= 1.9
    assert c["height_mean"] == pytest.approx(1.5, abs=0.05)  # above the deck's top


def test_static_ugv_two_stage_circle_then_land_from_the_circle_10_s_after_the_command():
    """Fig. 5.4: circle, then "land" (USER_5, param1 = 0): straight down from the circle 10 s later, onto
    the UGV; touchdown, disarmed."""
    result = run_scenario(scenario("hopf_static"))
    m = result.metrics["drone"]
    hopf = m["hopf"]
    assert not m["crashed"]
    assert_circle(hopf)
    assert hopf["circle"]["radius_max"] - hopf["circle"]["radius_min"] < 0.01  # a circle, not an ellipse
    assert list(hopf["stages"]) == [APPROACH, CIRCLE, LAND, LANDED] and hopf["stage_order_ok"]
    assert hopf["stage_delays"]["land"] == pytest.approx(10.0, abs=0.01)
    landing = hopf["landing"]
    assert landing["landed"] and landing["contact_error"] < 0.10 and landing["touchdown_error"] < 0.10
    log = result.logs["drone"]
    assert math.isnan(log["ref_p_x"][-1])  # motors off at the end: disarmed after the touchdown
    during = (log["t"] > hopf["stages"][LAND]) & (log["t"] < hopf["stages"][LAND] + 1.5)
    assert np.all(log["tm_HOPF_R"][during] > 0.3)  # descending while still off the centre: no centring stage


def test_static_ugv_three_stage_centres_at_altitude_then_lands_vertically():
    """Fig. 5.5: "centre" (USER_4) then "land" (USER_5): centred over the UGV at altitude from T_F1, down
    from T_F2, each 10 s after its command."""
    result = run_scenario(scenario("hopf_static3"))
    hopf = result.metrics["drone"]["hopf"]
    assert list(hopf["stages"]) == [APPROACH, CIRCLE, CENTRE, LAND, LANDED]
    assert hopf["stage_delays"] == {"centre": pytest.approx(10.0, abs=0.01), "land": pytest.approx(10.0, abs=0.01)}
    log = result.logs["drone"]
    i = np.searchsorted(log["t"], hopf["stages"][LAND]) - 1  # the moment before the descent
    assert math.hypot(log["p_x"][i] - log["tgt_true_x"][i], log["p_y"][i] - log["tgt_true_y"][i]) < 0.05
    assert log["p_z"][i] == pytest.approx(0.25 + 1.5, abs=0.05)  # h above the deck
    assert hopf["landing"]["contact_error"] < 0.05
    # the telemetry the ground station is sent: T_F1, T_F2 frozen 10 s after the commands
    assert log["tm_HOPF_TF1"][-1] == pytest.approx(35.0, abs=0.01) and log["tm_HOPF_TF2"][-1] == pytest.approx(43.0, abs=0.01)


def test_a_ugv_that_drives_off_is_circled_at_one_metre_and_landed_on():
    """(5.6)-(5.8) about a UGV that starts from rest at 8 s and drives at 0.3 m/s (its one acceleration is
    what S8 item 4 is about): a 1.00 +- 0.05 m circle about it throughout, and the landing on its deck
    while it drives, at its speed."""
    result = run_scenario(scenario("hopf_moving", target={"waypoints": [[20.0, 1.0]], "speed": 0.3, "loop": False}))
    hopf = result.metrics["drone"]["hopf"]
    assert_circle(hopf)
    assert hopf["circle"]["radius_min"] > 0.95 and hopf["circle"]["radius_max"] < 1.05
    landing = hopf["landing"]
    assert landing["target_speed"] == pytest.approx(0.3, abs=1e-6)
    assert landing["contact_error"] < 0.10 and landing["contact_rel_speed"] < 0.15 and landing["touchdown_error"] < 0.10


def test_random_waypoints_keep_the_circle_on_average_and_land_on_the_ugv():
    """Fig. 5.11: the UGV driven through random points, turning sharply at each: the circle deforms at the
    turns (the estimate lags them) but keeps its radius on average, and the drone lands on it moving."""
    seen = {}
    result = run_scenario(scenario("hopf_moving"), on_tick=lambda t, pilots: seen.setdefault("sim", pilots[0].bridge.sim))
    hopf = result.metrics["drone"]["hopf"]
    assert abs(hopf["circle"]["radius_mean"] - 1.0) < 0.05 and hopf["circle"]["rate"] == pytest.approx(-1.0, abs=0.02)
    assert list(hopf["stages"]) == [APPROACH, CIRCLE, CENTRE, LAND, LANDED]
    landing = hopf["landing"]
    assert landing["contact_error"] < 0.10 and landing["touchdown_error"] < 0.10 and landing["target_speed"] > 0.2
    world = seen["sim"].world  # disarmed on the deck, it rides on with the UGV to the end
    (x, y, z), (gx, gy, _) = world.vehicles[0].body.state.p, world.targets[0].p
    assert math.hypot(x - gx, y - gy) < 0.10 and z == pytest.approx(0.35, abs=0.03)
    assert math.isnan(result.logs["drone"]["ref_p_x"][-1])  # motors off


def test_with_half_a_metre_of_noise_on_both_positions_the_flight_stays_stable():
    """§5.1.4: +-0.5 m uniform noise on the drone's motion capture and on the UGV's reports: it circles,
    centres and lands without a crash; the radius error is reported (docs/TRACKING.md)."""
    result = run_scenario(scenario("hopf_noise"))
    m = result.metrics["drone"]
    hopf = m["hopf"]
    assert not m["crashed"] and list(hopf["stages"]) == [APPROACH, CIRCLE, CENTRE, LAND, LANDED]
    c = hopf["circle"]
    assert c["radius_error"] < 0.15 and c["radius_rms_error"] < 0.15 and c["rate"] == pytest.approx(-1.0, abs=0.05)
    assert hopf["landing"]["contact_error"] < 0.3


def test_the_stage_commands_are_refused_out_of_order():
    commands = [{"at": 1.0, "command": MAV_CMD_USER_4},  # still approaching
                {"at": 12.0, "command": MAV_CMD_USER_5, "params": [2]},  # param1 neither 0 nor 1
                {"at": 13.0, "command": MAV_CMD_USER_5, "params": [1]},  # three-stage: accepted
                {"at": 14.0, "command": MAV_CMD_USER_4},  # already scheduled
                {"at": 15.0, "command": MAV_CMD_USER_5}]
    seen = {}
    result = run_scenario(scenario("hopf_static", commands=commands, duration=16.0, metrics={"start": 0.0}),
                          on_tick=lambda t, pilots: seen.setdefault("pilot", pilots[0]))
    answers = [(t, result_.ok) for t, _, result_ in seen["pilot"].command_results]
    assert answers == [(pytest.approx(1.0), False), (pytest.approx(12.0), False), (pytest.approx(13.0), True),
                       (pytest.approx(14.0), False), (pytest.approx(15.0), False)]
    words = [r.text for _, _, r in seen["pilot"].command_results if not r.ok]
    assert words[0] == "Hopf centre denied: only while circling, once"
    assert words[1] == "Hopf land denied: param1 must be 0 (two-stage) or 1 (three-stage)"
    log = result.logs["drone"]
    assert log["tm_HOPF_TF1"][-1] == pytest.approx(23.0, abs=0.01) and log["tm_HOPF_TF2"][-1] == pytest.approx(33.0, abs=0.01)


def test_item6_the_inertial_frame_error_of_5_10_crashes_a_vehicle_heading_west():
    """S8 item 6: ln(q (x) q_d*) is the body-frame error turned by the attitude; yawed 90 degrees a roll
    error gives a pitch torque, and the step of the test tumbles the vehicle. ln(q_d* (x) q) holds it."""
    outcomes = {}
    for literal in (0, 1):
        data = {"name": "yawed_step", "duration": 6.0, "vehicles": [{
            "airframe": "thesis_quad", "position": [0.0, 0.0, 1.0], "controller": "hopf_track",
            "params": {"HTC_ERR_LIT": literal},
            "trajectory": {"kind": "step", "start": [0, 0, 1], "end": [1, 0.5, 1], "at": 1.0, "yaw_deg": 90.0}}]}
        result = run_scenario(scenario_from_dict(data, "yawed step"))
        outcomes[literal] = (result.metrics["vehicle1"]["crashed"], result.logs["vehicle1"]["err"][-1])
    assert outcomes[0] == (False, pytest.approx(0.0, abs=0.05))
    assert outcomes[1][0]


def test_item8_the_second_k_pr_of_5_13_is_the_rate_gain():
    """S8 item 8: the experiment's gains on the AR.Drone 2 hold the profile with diag(0.8, 0.8, 1) as K_dr;
    read as a second K_pr (replacing the first, no rate gain) the attitude loop has no damping and the
    vehicle does not fly the circle."""
    good = run_scenario(scenario("hopf_experiment", duration=27.0, metrics={"start": 0.0}))
    assert_circle(good.metrics["drone"]["hopf"])
    literal = {"HTC_KPR_X": 0.8, "HTC_KPR_Y": 0.8, "HTC_KPR_Z": 1.0, "HTC_KDR_X": 0.0, "HTC_KDR_Y": 0.0,
               "HTC_KDR_Z": 0.0}
    bad = run_scenario(scenario("hopf_experiment", params=literal, duration=27.0, metrics={"start": 0.0}))
    assert bad.metrics["drone"]["crashed"] or "circle" not in bad.metrics["drone"]["hopf"]


def test_a_mission_item_do_set_mode_16_starts_hopf_track():
    """A mission [DO_SET_MODE 16:0] started on the ground puts the vehicle in HOPF_TRACK, which takes off
    in its approach and circles the UGV."""
    from companion.mission_items import DO_SET_MODE, MissionItem
    from companion.onboard import Onboard
    from companion.tick import OnboardTick
    from companion.vehicle import Vehicle
    from firmware_bridge.local import LocalSim
    from missions.runner import vehicle_model
    from sitl.scenario import build_world

    sc = scenario_from_dict({"targets": [{"position": [1.0, 0.5]}], "vehicles": [
        {"airframe": "thesis_quad", "controller": "hopf_track", "position": [0.0, 0.0, 0.0]}]}, "mission hopf")
    world = build_world(sc)
    bridge = LocalSim(world, sc.control_rate, sc.origin).bridge(0)
    onboard = Onboard(vehicle_model(sc.vehicles[0].airframe), "hopf_track", "mocap")
    v = Vehicle(onboard.model, {"LOOP_POS_HZ": sc.control_rate})
    tick = OnboardTick(onboard, v, use_truth=True)
    v.set_mission([MissionItem(0, 0, DO_SET_MODE, param1=1, param2=HOPF_MAIN, param3=0)])
    modes, radii = [], []
    for k in range(int(15.0 * sc.control_rate)):
        frame = bridge.sense()
        bridge.answer(tick.commands(frame), v.armed)
        if k == 1:
            assert v.manager.start_scripted("MISSION").ok
        if not modes or modes[-1] != v.mode:
            modes.append(v.mode)
        p = world.vehicles[0].body.state.p
        radii.append(math.hypot(p[0] - 1.0, p[1] - 0.5))
    assert modes[:3] == ["DISARMED", "MISSION", "HOPF_TRACK"]
    assert v.modes["HOPF_TRACK"].stage == CIRCLE
    assert abs(np.mean(radii[-500:]) - 1.0) < 0.05
