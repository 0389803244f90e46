"""ORBIT_PAIR in-process (§5.2; docs/TRACKING.md "ORBIT_PAIR"): drones that hear each other only on
the peer link and the UGV only from its broadcast, each planning its own part, flown by the bounded
law through the one onboard tick; the goals measured on the ground truth (missions/track_metrics.py)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.modes.orbit_pair import ORBIT_PAIR_MAIN, OrbitPair
from companion.modes.registry import MODES
from missions import track_plots
from missions.plots import save_figure
from missions.runner import run_scenario
from missions.scenario import resolve_scenario_path, scenario_from_dict
from vocabulary.toml_schema import read_toml

SAFETY = 0.5  # m, ORB_SAFETY


def scenario(name: str, duration: float | None = None, params: dict | None = None, metrics_start=None):
    path = resolve_scenario_path(name)
    data = read_toml(path)
    for v in data["vehicles"]:
        v["params"] = {**v.get("params", {}), **(params or {})}
    if duration is not None:
        data["duration"] = duration
    if metrics_start is not None:
        data["metrics"] = {"start": metrics_start}
    return scenario_from_dict(data, str(path))


def orbit(result) -> dict:
    return next(iter(result.metrics.values()))["orbit"]


def test_orbit_pair_is_px4_mode_17_selectable_and_entered_on_arming():
    assert OrbitPair in MODES
    assert OrbitPair.PX4 == (ORBIT_PAIR_MAIN, 0) == (17, 0)
    assert OrbitPair.SELECTABLE and OrbitPair.ENTER_ON_ARMING
    assert all(len(name) <= 10 for name in OrbitPair.TELEMETRY)
    assert all(len(p.name) <= 16 for p in OrbitPair.PARAMS)


def test_a_pair_circles_a_static_ugv_opposite_each_other_fronts_on_it(tmp_path):
    """§5.2.5.1 goals in steady state: d_ij = 3.0 ± 0.1 m, d_iT = 1.5 ± 0.1 m, 180 ± 10° apart, each
    front within 5° of the target, turning clockwise; never closer than c. The thesis-style figures
    of the flight are drawn (missions/track_plots.py)."""
    result = run_scenario(scenario("orbit_static", duration=30.0))
    m = orbit(result)
    assert m["planned"] and m["converge_time_s"] is not None
    assert m["steady_target_err_m"] <= 0.1 and m["steady_agents_err_m"] <= 0.1, m
    assert m["steady_phase_err_deg"] <= 10.0 and m["steady_bearing_max_deg"] <= 5.0, m
    assert m["steady_rate_rad_s"] > 0.03, m  # clockwise, and turning
    assert not m["safety_violated"]
    for log in result.logs.values():  # what each drone itself reports agrees
        late = log["t"] > 20.0
        assert np.all(np.abs(log["tm_ORB_PHASE"][late] - 180.0) < 10.0)
        assert np.all(log["tm_ORB_NEIGH"][late] == 1)
        assert np.all(np.abs(log["p_z"][late] - 1.0) < 0.1)  # z_d = ORB_ALT
    for make in (track_plots.orbit_top_view, track_plots.orbit_distances, track_plots.orbit_axes):
        assert save_figure(make(result), tmp_path / f"{make.__name__}.png").stat().st_size > 10_000


def test_item4_the_printed_yaw_of_5_23_turns_the_front_away_from_the_target():
    """S9 item 4 (S3 item 3): (5.23) as printed rotates χ_i onto e_x instead of e_x onto χ_i, so the
    front points at the target's mirror image about x: the cameras lose the UGV while the circling
    goes on unchanged. The canonical yaw keeps it within 5° (the test above)."""
    m = orbit(run_scenario(scenario("orbit_static", duration=24.0, params={"ORB_YAW_LIT": 1}, metrics_start=8.0)))
    assert m["steady_target_err_m"] <= 0.1 and m["steady_phase_err_deg"] <= 10.0
    # the error is twice the drone's bearing about x (wrapped): a quarter turn on, the front looks away
    assert m["steady_bearing_max_deg"] > 90.0 and m["steady_bearing_rms_deg"] > 20.0, m


def test_circling_pauses_while_the_ugv_drives_and_resumes_once_the_formation_is_back():
    """§5.2.5.2: while the UGV moves the formation is off, (5.18) shrinks the step along the circle
    and the drones follow the UGV; once it stops they are back in formation within seconds and
    circle at the full step again."""
    result = run_scenario(scenario("orbit_moving"))
    m = orbit(result)
    omega_d = 0.15  # ORB_OMEGA
    assert m["steady_ok"], m
    for drive in m["disturbances"]:
        assert drive["max_target_err_m"] > 0.1  # the UGV pulled the formation off
        assert drive["recovery_s"] is not None and drive["recovery_s"] < 5.0, drive
        assert drive["min_separation_m"] > SAFETY
    for log in result.logs.values():
        t, step = log["t"], log["tm_ORB_WSTEP"]
        driving = ((t > 14.0) & (t < 20.0)) | ((t > 30.0) & (t < 36.0))
        still = ((t > 25.0) & (t < 28.0)) | (t > 42.0)
        assert np.mean(step[driving]) < 0.9 * omega_d and np.min(step[driving]) < 0.6 * omega_d
        assert np.mean(step[still]) > 0.95 * omega_d


def test_the_formation_recovers_from_each_hand_disturbance_of_5_2_5_3():
    """a) drone 1 pulled 1 m against its path, b) drone 2 pushed 2 m against its path, c) drone 1
    pulled 3 m along it: each time the formation is back within a few seconds and no pair came
    closer than the safety distance."""
    m = orbit(run_scenario(scenario("orbit_shoves")))
    assert m["steady_ok"], m
    assert [d["start"] for d in m["disturbances"]] == [12.0, 22.0, 32.0]
    for shove in m["disturbances"]:
        assert shove["max_target_err_m"] > 0.3 or shove["max_phase_err_deg"] > 20.0  # it was thrown off
        assert shove["recovery_s"] is not None and shove["recovery_s"] < 8.0, shove
        assert shove["min_separation_m"] > SAFETY


@pytest.mark.parametrize("name, drones", [("orbit_ring", 4)])
def test_n_drones_spread_evenly_on_one_circle(name, drones):
    """Beyond the thesis: four drones, each with its two circle neighbours, 90 ± 10° apart, 2.12 m
    from each neighbour, 1.5 m from the UGV, fronts on it."""
    m = orbit(run_scenario(scenario(name, duration=24.0, metrics_start=14.0)))
    assert m["drones"] == drones and m["phase"] == 90.0
    assert m["d_agents"] == pytest.approx(2 * 1.5 * np.sin(np.pi / 4))
    assert m["steady_ok"], m
    assert not m["safety_violated"]


def test_item5_a_velocity_reference_from_the_step_breaks_the_formation():
    """S9 item 5: (5.24) has no desired-velocity term, and that is right for a displacement
    reference: the reference already moves by h* each step. Adding h*/t_δ as a velocity reference
    (ORB_VFF 1) asks for ten times the speed of every correction; the pair overshoots, loses the
    circle and comes closer than c, while the printed law meets the goals (the tests above)."""
    m = orbit(run_scenario(scenario("orbit_static", duration=14.0, params={"ORB_VFF": 1}, metrics_start=6.0)))
    assert not m["steady_ok"]
    assert m["steady_target_err_m"] > 0.5 and m["safety_violated"], m


def test_a_mission_item_do_set_mode_17_starts_orbit_pair():
    """[DO_SET_MODE 17:0] armed in MISSION: the item hands over to ORBIT_PAIR on the ground, which
    climbs to ORB_ALT and plans around the UGV it hears (a lone drone: no peer, so no spacing)."""
    from companion.mission_items import DO_SET_MODE, MissionItem
    from companion.onboard import Onboard
    from companion.tick import OnboardTick
    from companion.vehicle import Vehicle
    from firmware_bridge.local import LocalSim
    from missions.runner import vehicle_model
    from sitl.scenario import build_world

    sc = scenario_from_dict({"vehicles": [{"airframe": "ardrone2", "controller": "bounded", "position": [-2.0, 0.0, 0.0]}],
                             "targets": [{"position": [0.0, 0.0]}]}, "mission orbit")
    world = build_world(sc)
    bridge = LocalSim(world, sc.control_rate, sc.origin).bridge(0)
    onboard = Onboard(vehicle_model(sc.vehicles[0].airframe), "bounded", "mocap")
    v = Vehicle(onboard.model, {"LOOP_POS_HZ": sc.control_rate})
    tick = OnboardTick(onboard, v, use_truth=True)
    v.set_mission([MissionItem(0, 0, DO_SET_MODE, param1=1, param2=ORBIT_PAIR_MAIN, param3=0)])
    modes = []
    for k in range(int(8.0 * sc.control_rate)):
        bridge.answer(tick.commands(bridge.sense()), v.armed)
        if k == 1:
            assert v.manager.start_scripted("MISSION").ok
        if not modes or modes[-1] != v.mode:
            modes.append(v.mode)
    assert modes[:3] == ["DISARMED", "MISSION", "ORBIT_PAIR"] and v.armed
    assert abs(world.vehicles[0].body.state.p[2] - 1.0) < 0.1  # at ORB_ALT
    assert abs(v.modes["ORBIT_PAIR"].telemetry()["ORB_DTGT"] - 1.5) < 0.2  # planning around the UGV
