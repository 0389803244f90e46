"""The APF and MPC baselines (docs/FLEETS.md "Baselines") on a point-mass fleet of three agents:
they bring it to the formation around the target, keep every step inside the bounds, keep the
safety distance, drop a faulty neighbour's terms, and refuse bad parameters."""

import itertools
import math

import numpy as np
import pytest

from companion.params import ParamError
from companion.planners import make_planner
from companion.planners.apf import ApfPlanner
from companion.planners.base import AgentView
from companion.planners.mpc import MpcPlanner
from missions.point_fleet import PointFleetSettings, fly_point_fleet

D_TARGET, D_AGENTS, SAFETY = 2.0, 2.0 * math.sqrt(3.0), 0.5
STARTS = {
    "scattered": [(5.0, -4.0, 0.0), (-6.0, 1.0, 0.0), (1.0, 5.5, 0.0)],
    "bunched on one side": [(4.0, 0.0, 0.0), (4.8, 0.6, 0.0), (4.8, -0.6, 0.0)],  # ~1 m apart
}


def pair_distances(p: np.ndarray) -> np.ndarray:
    return np.array([np.linalg.norm(p[:, a, :2] - p[:, b, :2], axis=-1)
                     for a, b in itertools.combinations(range(p.shape[1]), 2)]).T


@pytest.mark.parametrize("name", ["apf", "mpc"])
@pytest.mark.parametrize("start", list(STARTS))
def test_baseline_brings_three_agents_to_the_formation_safely_within_the_bounds(name, start):
    trace = fly_point_fleet([make_planner(name, {}) for _ in range(3)], STARTS[start], (0.0, 0.0, 0.0),
                            PointFleetSettings(duration=30.0))
    to_target = np.linalg.norm(trace.p[:, :, :2], axis=-1)
    between = pair_distances(trace.p)
    assert np.all(np.abs(to_target[-1] - D_TARGET) < 0.1), to_target[-1]
    assert np.all(np.abs(between[-1] - D_AGENTS) < 0.15), between[-1]
    assert between.min() > SAFETY
    # the box (4.34) FRM_H_MIN/MAX = ∓0.7 m and ‖h‖_max = FRM_H_NORM = 0.4 m, in the plane
    assert np.all(np.linalg.norm(trace.h, axis=-1) <= 0.4 + 1e-9)
    assert np.all(trace.h[..., 2] == 0.0)
    assert np.linalg.norm(trace.h[0], axis=-1).max() > 0.39  # far from the formation, the bound is what holds it


@pytest.mark.parametrize("name", ["apf", "mpc"])
def test_tighter_bounds_are_kept(name):
    planner = make_planner(name, {"FRM_H_MIN": -0.1, "FRM_H_MAX": 0.05, "FRM_H_NORM": 0.3})
    h = planner.plan(0.0, AgentView(1, (8.0, -8.0, 0.0)), [AgentView(2, (-8.0, 8.0, 0.0))], (-10.0, 10.0, 0.0))
    assert -0.1 - 1e-9 <= min(h[:2]) and max(h[:2]) <= 0.05 + 1e-9
    assert h[0] == pytest.approx(-0.1, abs=1e-3) and h[1] == pytest.approx(0.05, abs=1e-3)  # towards the target


@pytest.mark.parametrize("name", ["apf", "mpc"])
def test_a_faulty_neighbour_leaves_the_plan(name):
    """δ_j = 0 (4.35)-(4.37): a faulty agent right beside this one changes nothing; a healthy one does."""
    own, other = AgentView(1, (3.0, 0.0, 0.0)), AgentView(2, (-2.0, 1.0, 0.0))
    alone = make_planner(name, {}).plan(0.0, own, [other], (0.0, 0.0, 0.0))
    faulty = make_planner(name, {}).plan(0.0, own, [other, AgentView(3, (3.3, 0.2, 0.0), healthy=False)],
                                         (0.0, 0.0, 0.0))
    healthy = make_planner(name, {}).plan(0.0, own, [other, AgentView(3, (3.3, 0.2, 0.0))], (0.0, 0.0, 0.0))
    assert faulty == pytest.approx(alone, abs=1e-4)
    assert math.dist(healthy, alone) > 0.05


def test_mpc_keeps_the_safety_distance_from_an_agent_coming_at_it():
    """Two agents swapping sides through each other's place: the MPC's safety constraint (the
    half-plane outside the disc of radius c, predicted with the heard velocity) keeps them apart."""
    params = {"FRM_D_TGT": 3.0, "FRM_D_AGT": 6.0}
    trace = fly_point_fleet([MpcPlanner(params), MpcPlanner(params)], [(-0.6, 0.0, 0.0), (0.6, 0.05, 0.0)],
                            (0.0, 0.0, 0.0), PointFleetSettings(duration=15.0))
    between = pair_distances(trace.p)
    assert between.min() > SAFETY
    assert between[-1, 0] == pytest.approx(6.0, abs=0.15)


@pytest.mark.parametrize("cls, bad, message", [
    (ApfPlanner, {"APF_R0": 0.0}, "APF_R0"),
    (ApfPlanner, {"APF_K_TGT": 1.5}, "APF_K_TGT"),
    (ApfPlanner, {"FRM_H_NORM": -0.1}, "FRM_H_NORM"),
    (MpcPlanner, {"FMPC_HORIZON": 0}, "FMPC_HORIZON"),
    (MpcPlanner, {"FMPC_HORIZON": 2.5}, "FMPC_HORIZON"),
    (MpcPlanner, {"FMPC_DT": float("nan")}, "FMPC_DT"),
    (MpcPlanner, {"FRM_SIGMA": 0.0}, "FRM_SIGMA"),
])
def test_bad_parameters_are_refused_by_name(cls, bad, message):
    with pytest.raises(ParamError, match=message):
        cls(bad)


def test_the_registry_gives_the_baselines_with_their_parameters():
    assert isinstance(make_planner("apf", {}), ApfPlanner) and isinstance(make_planner("mpc", {}), MpcPlanner)
    for cls, prefix in ((ApfPlanner, "APF_"), (MpcPlanner, "FMPC_")):
        names = [p.name for p in cls.PARAMS]
        assert len(names) == len(set(names)) and any(n.startswith(prefix) for n in names)
        assert "FRM_H_NORM" in names  # the same bounds as the PSO's


@pytest.mark.parametrize("name", ["apf", "mpc"])
def test_a_parameter_changed_between_ticks_takes_effect(name):
    """The vehicle's ParamSet is live (PARAM_SET): the next plan uses the new ‖h‖_max."""
    from companion.params import ParamSet
    from companion.planners import planner_class
    params = ParamSet(planner_class(name).PARAMS)
    planner = make_planner(name, params)
    own, target = AgentView(1, (8.0, 0.0, 0.0)), (0.0, 0.0, 0.0)
    assert math.hypot(*planner.plan(0.0, own, [], target)) == pytest.approx(0.4, abs=1e-6)
    params.set("FRM_H_NORM", 0.25)
    assert math.hypot(*planner.plan(0.1, own, [], target)) == pytest.approx(0.25, abs=1e-6)
