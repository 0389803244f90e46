"""FORMATION in-process (§4.2; docs/FLEETS.md "FORMATION mode"): fleets of separate vehicles that
hear each other only through the peer link of missions/peer_channel.py, each planning from what it
heard, flown by `quatstack run`'s runner through the one onboard tick."""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import numpy as np
import pytest

from companion.modes.formation import FORMATION_MAIN, MAV_CMD_USER_2, MAV_CMD_USER_3
from companion.planners import PLANNER_NAMES, planner_class
from companion.vehicle import MAV_STATE_EMERGENCY
from missions.peer_channel import PeerChannel
from missions.runner import run_scenario
from missions.scenario import load_scenario, resolve_scenario_path, scenario_from_dict
from vocabulary.toml_schema import ConfigError, read_toml

D_TGT, D_AGT, SAFETY = 2.0, 3.464, 0.5  # §4.2.3: d_ip, d_ij of the triangle, c


def scenario(name: str, duration: float | None = None, params: dict | None = None, commands=None, **top):
    """A built-in scenario, with its vehicles' params extended, their commands and top-level keys replaced."""
    path = resolve_scenario_path(name)
    data = read_toml(path)
    for v in data["vehicles"]:
        v["params"] = {**v.get("params", {}), **(params or {})}
        if commands is not None:
            v["commands"] = commands
    if duration is not None:
        data["duration"] = duration
    data.update(top)
    return scenario_from_dict(data, str(path))


def positions(result) -> np.ndarray:
    """(vehicles, samples, 3) ground-truth positions."""
    return np.stack([np.stack([log["p_x"], log["p_y"], log["p_z"]], axis=1) for log in result.logs.values()])


def pair_distances(p: np.ndarray, agents) -> dict:
    return {(i, j): np.linalg.norm(p[i] - p[j], axis=1) for i in agents for j in agents if i < j}


def target_distances(p: np.ndarray, target=(0.0, 0.0)) -> np.ndarray:
    return np.hypot(p[:, :, 0] - target[0], p[:, :, 1] - target[1])


def test_three_agents_form_the_triangle_and_never_come_closer_than_c():
    result = run_scenario(scenario("formation3"))
    p = positions(result)
    t = next(iter(result.logs.values()))["t"]
    end = t >= t[-1] - 2.0  # the last 2 s
    d_tgt = target_distances(p)
    assert np.all(np.abs(d_tgt[:, end] - D_TGT) < 0.1), d_tgt[:, -1]
    pairs = pair_distances(p, range(3))
    for pair, d in pairs.items():
        assert np.all(np.abs(d[end] - D_AGT) < 0.15), (pair, d[-1])
        assert d.min() > SAFETY, (pair, d.min())
    assert np.all(np.abs(p[:, end, 2] - p[:, :1, 2] - 1.5) < 0.1)  # at FRM_ALT above where each rested
    for log in result.logs.values():  # the mode's telemetry, logged: two healthy neighbours, the target 2 m off
        assert log["tm_FRM_NEIGH"][-1] == 2
        assert abs(log["tm_FRM_DTGT"][-1] - D_TGT) < 0.1
        assert log["tm_FRM_FAULT"][-1] == 0


def test_a_lossy_slow_link_still_forms_the_triangle_safely():
    """20 % of the peer messages lost, 100 ms late +- 20 ms: the agents plan on older, extrapolated
    positions and still form the triangle without coming closer than c."""
    result = run_scenario(scenario("formation3", peers={"rate": 10.0, "loss": 0.2, "delay": 0.1, "jitter": 0.02}))
    p = positions(result)
    t = result.logs["agent1"]["t"]
    end = t >= t[-1] - 2.0
    assert np.all(np.abs(target_distances(p)[:, end] - D_TGT) < 0.1)
    for pair, d in pair_distances(p, range(3)).items():
        assert np.all(np.abs(d[end] - D_AGT) < 0.15), (pair, d[-1])
        assert d.min() > SAFETY


def test_the_faulty_agent_lands_says_so_and_the_other_two_reform():
    seen = {}
    result = run_scenario(scenario("formation_faulty"), on_tick=lambda t, pilots: seen.setdefault("pilots", pilots))
    pilots = seen["pilots"]
    faulty = pilots[2]
    (at, command, answer), = faulty.command_results
    assert (at, command, answer.ok) == (pytest.approx(20.0, abs=0.01), MAV_CMD_USER_3, True)
    assert faulty.vehicle.system_status == MAV_STATE_EMERGENCY
    assert not faulty.vehicle.armed  # landed, disarmed by the landing detector
    touchdown = [t for t, e in result.events["agent3"] if e == "touchdown"]
    assert touchdown and touchdown[0] > 20.0
    for healthy in pilots[:2]:  # they heard it: its HEARTBEAT's system_status
        assert healthy.vehicle.contacts.get(faulty.sysid).status == MAV_STATE_EMERGENCY
        assert healthy.vehicle.mode == "FORMATION"
    p = positions(result)
    t = result.logs["agent1"]["t"]
    end = t >= t[-1] - 2.0
    assert np.all(np.abs(target_distances(p)[:2, end] - D_TGT) < 0.1)
    d = pair_distances(p, range(2))[(0, 1)]
    assert np.all(np.abs(d[end] - 2 * D_TGT) < 0.15)  # two agents: either side of the target
    assert d.min() > SAFETY
    before = (t > 17.0) & (t < 20.0)  # the triangle held until the fault
    assert np.all(np.abs(d[before] - D_AGT) < 0.15)


def test_the_printed_sign_of_4_28_throws_the_fleet_down_and_the_corrected_one_holds_it():
    """docs/thesis.md S6 item 1: F = -K_pt h* with h* = p_d - p is positive feedback. The fleet starts
    hovering at 1.5 m (home there: the formation height is 3 m)."""
    def flown(sign_lit):
        sc = scenario("formation3", duration=8.0, params={"FPD_SIGN_LIT": sign_lit})
        for v in sc.vehicles:
            v.position = (*v.position[:2], 1.5)
            v.motors_spinning = True
        return run_scenario(sc)

    coherent, literal = flown(0), flown(1)
    p_ok, p_lit = positions(coherent), positions(literal)
    assert np.all(np.abs(p_ok[:, -1, 2] - 3.0) < 0.1)
    assert not any(m["crashed"] for m in coherent.metrics.values())
    assert all(m["crashed"] for m in literal.metrics.values())
    assert np.all(np.max(np.abs(p_lit[:, :, 2] - 3.0), axis=1) > 2.9)  # from 1.5 m below it to the ground


@pytest.mark.parametrize("index", range(len(PLANNER_NAMES)))
def test_the_planner_is_chosen_by_frm_planner(index):
    name = PLANNER_NAMES[index]
    try:
        cls = planner_class(name)
    except ImportError:  # a baseline not in this build: the mode refuses it in a sentence
        seen = {}
        with pytest.raises(ValueError, match=f"Formation denied: planner {name} \\(FRM_PLANNER\\) is not in this build"):
            run_scenario(scenario("formation3", duration=1.0, params={"FRM_PLANNER": index}),
                         on_tick=lambda t, pilots: seen.setdefault("p", pilots))
        return
    seen = {}
    run_scenario(scenario("formation3", duration=6.0, params={"FRM_PLANNER": index}),
                 on_tick=lambda t, pilots: seen.setdefault("p", pilots))
    for pilot in seen["p"]:
        mode = pilot.vehicle.modes["FORMATION"]
        assert type(mode.planner) is cls and mode.planner.NAME == name
        assert pilot.vehicle.mode == "FORMATION"


def test_a_ground_station_point_is_the_target_and_a_bad_fault_flag_is_refused():
    commands = [{"at": 1.0, "command": MAV_CMD_USER_3, "params": [2]},
                {"at": 2.0, "command": MAV_CMD_USER_2, "params": [0, 0, 0, 0, 3.0, -1.0]}]  # local NED: 3 N, 1 W
    sc = scenario("formation3", duration=30.0, commands=commands)
    seen = {}
    result = run_scenario(sc, on_tick=lambda t, pilots: seen.setdefault("p", pilots))
    for pilot in seen["p"]:
        (_, _, bad), (_, _, point) = pilot.command_results
        assert not bad.ok and "param1 must be 1 (faulty) or 0 (cleared)" in bad.text
        assert point.ok
    d = target_distances(positions(result), target=(3.0, 1.0))
    assert np.all(np.abs(d[:, -1] - D_TGT) < 0.1), d[:, -1]


def test_a_timed_command_no_mode_answers_is_refused_when_the_scenario_loads():
    path = resolve_scenario_path("formation3")
    data = read_toml(path)
    data["vehicles"][0]["commands"] = [{"at": 1.0, "command": 31999}]
    with pytest.raises(ConfigError, match=r"vehicles\[0\]\.commands\[0\]\.command: 31999 is not a command a mode"):
        scenario_from_dict(data, str(path))


def test_the_peer_link_loses_delays_and_jitters_as_told_and_repeats_for_a_seed():
    def traffic(seed):
        link = PeerChannel(3, rate=10.0, loss=0.2, delay=0.1, jitter=0.02, seed=seed)
        arrivals = []
        for k in range(2001):  # 20 s at 100 Hz
            t = k * 0.01
            for i in range(3):
                if link.due(t, i):
                    link.send(t, i, [("from", i, t)])
            for j in range(3):
                arrivals += [(j, i, sent_t, t) for _, i, sent_t in link.receive(t, j)]
        return link, arrivals

    link, arrivals = traffic(7)
    assert link.sent == 3 * 2 * 201  # every vehicle at 10 Hz to the two others
    assert 0.17 < link.lost / link.sent < 0.23
    assert all(sender != receiver for receiver, sender, _, _ in arrivals)  # never its own
    latencies = np.array([got - sent for _, _, sent, got in arrivals])
    assert latencies.min() >= 0.08 - 1e-9 and latencies.max() <= 0.12 + 0.01 + 1e-9
    assert traffic(7)[1] == arrivals and traffic(8)[1] != arrivals


def test_formation_is_px4_mode_15_and_answers_user_2_and_user_3():
    from companion.modes.registry import MODES
    (mode,) = [m for m in MODES if m.NAME == "FORMATION"]
    assert mode.PX4 == (FORMATION_MAIN, 0) == (15, 0) and mode.SELECTABLE and mode.ENTER_ON_ARMING
    assert set(mode.COMMANDS) == {31011, 31012}
    assert all(len(name) <= 10 for name in mode.TELEMETRY)


def test_the_documented_fleet_tables_load_and_fly():
    """docs/scenarios.md's `[peers]` and `[[vehicles.commands]]` examples, in a two-vehicle file."""
    doc = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text()
    blocks = {b.splitlines()[0]: b for b in re.findall(r"^```toml\n(.*?)^```", doc, re.S | re.M)}
    vehicle = '[[vehicles]]\nairframe = "ardrone2"\nposition = [{x}, 0.0, 0.0]\nmode = "FORMATION"\n'
    text = ("duration = 2.0\n[[targets]]\nposition = [0.0, 0.0]\n" + blocks["[peers]"] + vehicle.format(x=-2.0)
            + blocks["[[vehicles.commands]]"] + vehicle.format(x=2.0))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder, "fleet.toml")
        path.write_text(text)
        sc = load_scenario(path)
    assert sc.peers == {"rate": 10.0, "loss": 0.2, "delay": 0.1, "jitter": 0.02}
    assert [(c["at"], c["command"], c["params"]) for c in sc.vehicles[0].commands] == [
        (20.0, MAV_CMD_USER_3, (1.0,)), (25.0, MAV_CMD_USER_2, (0.0, 0.0, 0.0, 0.0, 4.0, -4.0))]
    seen = {}
    run_scenario(sc, on_tick=lambda t, pilots: seen.setdefault("p", pilots))
    first, second = seen["p"]
    assert first.vehicle.contacts.get(2).kind == 2 and second.vehicle.contacts.get(1).kind == 2  # they hear each other


def test_a_peer_in_a_failsafe_is_still_kept_clear_only_a_declared_fault_drops_it():
    """A peer whose GCS link is lost says MAV_STATE_CRITICAL and still flies: dropping its terms would
    let the others fly into it. Only EMERGENCY (declared faulty, MAV_CMD_USER_3) or worse is δ_j = 0."""
    from companion.vehicle import Vehicle
    from missions.runner import vehicle_model
    from sitl.airframe import load_airframe
    vehicle = Vehicle(vehicle_model(load_airframe("ardrone2")), {})
    for sysid, status in ((2, None), (3, 5), (4, MAV_STATE_EMERGENCY), (5, 8)):  # 5: CRITICAL, 8: TERMINATION
        vehicle.contacts.heard(1.0, sysid, kind=2, p=(float(sysid), 0.0, 1.0), v=(0.0, 0.0, 0.0), status=status)
    views = {n.sysid: n.healthy for n in vehicle.modes["FORMATION"].neighbours(1.0)}
    assert views == {2: True, 3: True, 4: False, 5: False}
