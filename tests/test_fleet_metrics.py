"""Fleet metrics (missions/fleet_metrics.py) on flights whose answers are known by construction,
and on a real in-process formation flight (the runner's `fleet` metrics)."""

import math

import numpy as np
import pytest

from missions.fleet_metrics import (FormationGoal, convergence_time, fleet_metrics, fleet_series, overshoot,
                                    planning_start, sign_changes)

GOAL = FormationGoal(d_target=2.0, d_agents=2.0 * math.sqrt(3.0), safety=0.5)
CORNERS = 2.0 * np.array([[math.cos(a), math.sin(a)] for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)])


def radial_flight(radius: np.ndarray) -> np.ndarray:
    """Three agents on the triangle's bearings at a common distance radius(t) from the origin."""
    return radius[:, None, None] * (CORNERS / 2.0)[None, :, :]


def test_a_fleet_that_arrives_without_overshoot_converges_when_it_enters_the_tolerances():
    t = np.linspace(0.0, 20.0, 2001)
    radius = 2.0 + 4.0 * np.exp(-t / 2.0)  # from 6 m, monotone to 2 m
    m = fleet_metrics(fleet_series(t, radial_flight(radius), (0.0, 0.0)), GOAL)
    # d_T error 4 e^{-t/2} <= 0.1 from t = 2 ln 40; the pairs' error is √3 times it, <= 0.15 from 2 ln(40√3/1.5)
    expected = max(2.0 * math.log(40.0), 2.0 * math.log(4.0 * math.sqrt(3.0) / 0.15))
    assert m["converged"] and m["converge_time_s"] == pytest.approx(expected, abs=0.02)
    assert m["overshoot_target_m"] == 0.0 and m["sign_changes_target"] == 0 and m["sign_changes_agents"] == 0
    assert m["min_separation_m"] == pytest.approx(2.0 * math.sqrt(3.0), abs=1e-3) and not m["safety_violated"]
    assert m["path_m"] == pytest.approx(4.0 * (1.0 - math.exp(-10.0)), rel=1e-3)


def test_oscillation_is_the_overshoot_and_the_sign_changes_beyond_the_band():
    t = np.linspace(0.0, 30.0, 3001)
    radius = 2.0 + 3.0 * np.exp(-t / 4.0) * np.cos(t)  # a damped ring: crosses 2 m again and again
    m = fleet_metrics(fleet_series(t, radial_flight(radius), (0.0, 0.0)), GOAL)
    error = 3.0 * np.exp(-t / 4.0) * np.cos(t)
    crossings = sum(1 for k in range(1, 40) if 3.0 * math.exp(-(k * math.pi) / 4.0) > GOAL.band)  # peaks past 5 cm
    assert m["sign_changes_target"] == 3 * crossings  # each of three agents
    assert m["overshoot_target_m"] == pytest.approx(-error.min(), abs=1e-3)
    assert m["overshoot_target_m"] > 1.0


def test_a_pair_that_comes_too_close_is_a_safety_violation_and_the_fleet_is_not_converged_if_it_ends_away():
    t = np.linspace(0.0, 10.0, 101)
    p = np.repeat(CORNERS[None], len(t), axis=0).copy()
    p[:, 1] = CORNERS[0] + np.linspace(3.0, 0.3, len(t))[:, None] * (CORNERS[1] - CORNERS[0]) / np.linalg.norm(
        CORNERS[1] - CORNERS[0])  # agent 2 slides to 0.3 m of agent 1
    m = fleet_metrics(fleet_series(t, p, (0.0, 0.0)), GOAL)
    assert m["min_separation_m"] == pytest.approx(0.3, abs=1e-6) and m["safety_violated"]
    assert not m["converged"] and m["converge_time_s"] is None


def test_the_pieces():
    t = np.arange(6.0)
    assert convergence_time(t, np.array([0, 1, 0, 1, 1, 1], bool)) == 3.0
    assert convergence_time(t, np.array([1, 1, 1, 1, 1, 0], bool)) is None
    assert sign_changes(np.array([0.2, 0.04, -0.04, 0.03, 0.2, -0.2, -0.01, 0.1]), 0.05) == 2  # noise in the band is not one
    assert overshoot(np.array([1.0, 0.5, -0.3, 0.1])) == pytest.approx(0.3)
    assert overshoot(np.array([-1.0, 0.2])) == pytest.approx(0.2)
    assert planning_start(t, [np.array([0, 0, np.nan, 3, 3, 3.]), np.array([0, 1, 1, 1, 1, 1.])]) == 3.0
    assert planning_start(t, [np.zeros(6)]) is None
    with pytest.raises(ValueError, match="positions"):
        fleet_series(t, np.zeros((6, 1, 2)), (0.0, 0.0))


def test_an_in_process_formation_flight_reports_its_fleet_metrics():
    """formation3 (three AR.Drone 2, PSO): the runner adds the same `fleet` metrics to every vehicle."""
    from missions.runner import run_scenario
    from missions.scenario import load_scenario
    result = run_scenario(load_scenario("formation3"), duration=25.0)
    fleets = [m["fleet"] for m in result.metrics.values()]
    assert all(f == fleets[0] for f in fleets)
    fleet = fleets[0]
    assert fleet["planned"] and 1.0 < fleet["start_s"] < 5.0  # after the climb
    assert fleet["converged"] and fleet["converge_time_s"] < 20.0
    assert fleet["final_target_error_m"] < 0.1 and fleet["final_agents_error_m"] < 0.15
    assert fleet["min_separation_m"] > 0.5 and not fleet["safety_violated"]
