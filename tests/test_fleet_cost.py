"""companion/planners/fleet_cost.py and pso_planner.py: the cost (4.30)-(4.31) with each reading of
docs/thesis.md S6 against its literal form, the dead-band, the bounds, faulty agents, the
neighbourhoods, and fleets of point agents (p <- p + h* each tick, exact tracking) that the
planner brings into formation."""

import math

import numpy as np
import pytest

from companion.params import ParamError, ParamSet
from companion.planners import make_planner
from companion.planners.base import AgentView
from companion.planners.fleet_cost import (CostSettings, agent_cost, clip_step, desired_distances, formation_terms,
                                           neighbourhood)
from companion.planners.pso_planner import PARAMS, PsoPlanner

TARGET = (0.0, 0.0, 0.0)
ALT = 1.0


def at(sysid, x, y, z=ALT, healthy=True):
    return AgentView(sysid, (float(x), float(y), float(z)), healthy=healthy)


def triangle(radius=2.0, turn=0.0):
    """Three agents on a circle around TARGET, 120 degrees apart."""
    return [at(i + 1, radius * math.cos(turn + 2 * math.pi * i / 3), radius * math.sin(turn + 2 * math.pi * i / 3))
            for i in range(3)]


def others(agents, own):
    return [a for a in agents if a.sysid != own.sysid]


def fly(params, starts, ticks=250, faulty_from=None):
    """Point agents that move by h* each tick; faulty_from = (sysid, tick): that agent reports a fault
    from then on and stays where it is. Returns the final positions (n, 3) and the closest pair ever."""
    planners = {a.sysid: PsoPlanner(params) for a in starts}
    agents, closest = list(starts), math.inf
    for tick in range(ticks):
        if faulty_from and tick == faulty_from[1]:
            agents = [AgentView(a.sysid, a.p, healthy=a.sysid != faulty_from[0]) for a in agents]
        moved = []
        for a in agents:
            h = planners[a.sysid].plan(0.1 * tick, a, others(agents, a), TARGET) if a.healthy else (0, 0, 0)
            moved.append(AgentView(a.sysid, tuple(np.add(a.p, h)), healthy=a.healthy))
        agents = moved
        p = np.array([a.p for a in agents])
        closest = min(closest, min(np.linalg.norm(p[i] - p[j]) for i in range(len(p)) for j in range(i)))
    return np.array([a.p for a in agents]), closest


def horizontal(p, q=TARGET):
    return float(np.hypot(p[0] - q[0], p[1] - q[1]))


def random_starts(seed, n=3, half_width=5.0, apart=1.0):
    """n agents uniform in a square around the target, at least `apart` from each other."""
    rng, points = np.random.default_rng(seed), []
    while len(points) < n:
        q = rng.uniform(-half_width, half_width, 2)
        if all(np.linalg.norm(q - r) >= apart for r in points):
            points.append(q)
    return [at(i + 1, *q) for i, q in enumerate(points)]


# --- the cost --------------------------------------------------------------------------------

def test_the_cost_is_zero_in_the_symmetric_formation_and_positive_around_it():
    fleet, settings = triangle(), CostSettings()
    rng = np.random.default_rng(0)
    for own in fleet:
        cost = agent_cost(settings, own, others(fleet, own), TARGET)
        assert cost.at_zero() < 1e-3
        assert np.all(cost(rng.uniform(-0.7, 0.7, (200, 2))) > 0.0)


def test_a_swarm_is_evaluated_in_one_call_whatever_its_width():
    fleet = random_starts(4)
    cost = agent_cost(CostSettings(), fleet[0], fleet[1:], TARGET)
    h2 = np.random.default_rng(1).uniform(-0.5, 0.5, (80, 2))
    h3 = np.hstack([h2, np.full((80, 1), 0.3)])  # h_z is not planned in the plane
    terms = formation_terms(CostSettings(), fleet[0], fleet[1:], TARGET)
    direct = [5.0 * abs(horizontal(np.add(fleet[0].p[:2], h)) - 2.0)
              + sum(w * abs(math.dist(np.add(fleet[0].p[:2], h), n.p[:2]) - 2 * 2.0 * math.sin(math.pi / 3))
                    for n, w in zip(terms.members, terms.weight_now))
              for h in h2]
    assert np.allclose(cost(h2), direct) and np.allclose(cost(h3), direct)


def test_item2_without_the_absolute_values_the_cost_goes_negative_and_pulls_agents_in():
    fleet = triangle()
    coherent = PsoPlanner({})
    literal = PsoPlanner({"FRM_COST_LIT": 1, "FRM_LMIN": 0.0})
    own = fleet[0]
    assert coherent.plan(0.0, own, others(fleet, own), TARGET) == (0.0, 0.0, 0.0)
    h = literal.plan(0.0, own, others(fleet, own), TARGET)
    assert literal.last_cost < 0.0  # a "positive cost" below zero
    # the whole step goes at the target: the agent leaves its place on the circle inwards
    assert horizontal(np.add(own.p, h)) < 2.0 - 0.35


def test_item3_a_weight_from_todays_distance_lets_an_agent_fly_through_its_neighbour():
    """j holds its place on the circle; i comes in from outside on the line through j. With a_ij of
    d_ij(t) every candidate sees the same weight, the target term wins and i passes within c of j;
    with a_ij at the candidate's distance it goes round."""
    j = at(2, 2.0, 0.0)
    closest = {}
    for at_candidate in (0, 1):
        planner = PsoPlanner({"FRM_AIJ_CAND": at_candidate, "FRM_D_AGT": 3.464})
        i, closest[at_candidate] = at(1, 5.0, 0.0), math.inf
        for tick in range(80):
            i = at(1, *np.add(i.p, planner.plan(0.1 * tick, i, [j], TARGET))[:2])
            closest[at_candidate] = min(closest[at_candidate], horizontal(i.p, j.p))
        assert horizontal(i.p) == pytest.approx(2.0, abs=0.05)  # both arrive
    assert closest[0] < 0.5 < closest[1]


def test_item4_the_metric_and_topological_neighbourhoods():
    own = at(1, 0.0, 0.0)
    near, middle, far = at(2, 1.0, 0.0), at(3, 0.0, -2.5), at(4, 20.0, 0.0)
    crowd = [far, middle, near]
    assert neighbourhood(CostSettings(neighbours=0), own, crowd) == [near, middle]  # far is beyond l = 10
    assert neighbourhood(CostSettings(neighbours=1), own, crowd) == [near]
    assert neighbourhood(CostSettings(neighbours=0, scope=30.0), own, crowd) == [near, middle, far]
    # an agent beyond the scope changes nothing
    h = np.random.default_rng(0).uniform(-0.4, 0.4, (50, 2))
    settings = CostSettings(d_agents=3.0)
    assert np.array_equal(agent_cost(settings, own, [near, middle, far], TARGET)(h),
                          agent_cost(settings, own, [near, middle], TARGET)(h))


def test_item5_distances_from_the_formation_and_the_printed_pair_that_no_formation_meets():
    assert desired_distances(CostSettings(), 3) == (2.0, pytest.approx(3.464, abs=1e-3))
    assert desired_distances(CostSettings(d_target=1.9), 3)[1] == pytest.approx(3.29, abs=5e-3)  # §4.2.4
    assert desired_distances(CostSettings(), 2)[1] == pytest.approx(4.0)  # two face each other
    assert desired_distances(CostSettings(d_agents=3.0), 3) == (2.0, 3.0)
    assert desired_distances(CostSettings(distances_literal=True), 3) == (3.464, 1.732)
    # the best symmetric triangle around the target, radius 0.5 .. 5 m:
    radii = np.linspace(0.5, 5.0, 451)

    def best(settings):
        return min(agent_cost(settings, own, others(fleet, own), TARGET).at_zero()
                   for fleet in (triangle(r) for r in radii) for own in fleet[:1])
    assert best(CostSettings()) < 1e-3
    assert best(CostSettings(distances_literal=True)) > 50 * CostSettings().cost_min  # never settles


def test_item6_box_bounds_and_the_norm_bound_act_separately():
    far_west = (0.0, -30.0, 0.0)  # thesis frame: y west; the target pulls along -y
    planner = PsoPlanner({"FRM_H_MIN": -0.1, "FRM_H_MAX": 0.7, "FRM_H_NORM": 0.4})
    h = planner.plan(0.0, at(1, 0.0, 0.0), [], far_west)
    assert h[1] == pytest.approx(-0.1, abs=2e-3) and abs(h[0]) < 0.01  # the box's lower wall
    far_diagonal = (30.0, 30.0, 0.0)
    h = PsoPlanner({}).plan(0.0, at(1, 0.0, 0.0), [], far_diagonal)
    assert math.hypot(*h) == pytest.approx(0.4, abs=2e-3)  # the norm, inside the 0.7 box
    assert h[0] == pytest.approx(h[1], abs=0.01)
    h = PsoPlanner({"FRM_H_NORM": 2.0}).plan(0.0, at(1, 0.0, 0.0), [], far_diagonal)
    assert h[:2] == pytest.approx((0.7, 0.7), abs=5e-3)  # now the box's corner
    assert clip_step(CostSettings(h_norm=0.4), (1.0, 0.0, 5.0)) == pytest.approx((0.4, 0.0, 0.0))


def test_h_z_is_zero_in_the_plane_and_bounded_by_the_box_in_3d():
    high_target = (10.0, 0.0, 8.0)
    assert PsoPlanner({}).plan(0.0, at(1, 0, 0), [], high_target)[2] == 0.0
    h = PsoPlanner({"FRM_PLAN_3D": 1, "FRM_D_TGT": 0.0, "FRM_H_NORM": 5.0}).plan(0.0, at(1, 0, 0), [], high_target)
    assert h == pytest.approx((0.7, 0.0, 0.7), abs=5e-3)


def test_item7_the_dead_band_is_tested_where_the_agent_stands():
    """An agent 0.3 m inside its place. Tested at h = 0 (Λ_i ≈ 2): it moves, then stops there.
    Tested at h*: one step reaches Λ_i < Λ_iMIN, so it never takes that step."""
    fleet = triangle()
    own = at(1, 1.7, 0.0)
    mates = others(fleet, fleet[0])
    stays = PsoPlanner({"FRM_DBAND_LIT": 1})
    assert agent_cost(CostSettings(), own, mates, TARGET).at_zero() > 10 * CostSettings().cost_min
    assert stays.plan(0.0, own, mates, TARGET) == (0.0, 0.0, 0.0)
    moves, agent = PsoPlanner({}), own
    for tick in range(5):
        agent = at(1, *np.add(agent.p, moves.plan(0.1 * tick, agent, mates, TARGET))[:2])
    assert agent_cost(CostSettings(), agent, mates, TARGET).at_zero() < CostSettings().cost_min
    assert moves.plan(1.0, agent, mates, TARGET) == (0.0, 0.0, 0.0)  # and then it rests


def test_a_faulty_neighbour_drops_out_of_the_cost():
    own, good, bad = at(1, 3.0, 0.0), at(2, -1.0, 2.0), at(3, -0.5, -0.5, healthy=False)
    h = np.random.default_rng(0).uniform(-0.4, 0.4, (50, 2))
    settings = CostSettings(d_agents=3.464)
    with_bad = agent_cost(settings, own, [good, bad], TARGET)
    assert np.array_equal(formation_terms(settings, own, [good, bad], TARGET).delta, [0.0, 1.0])  # bad is nearer
    assert np.allclose(with_bad(h), agent_cost(settings, own, [good], TARGET)(h))
    healthy = agent_cost(settings, own, [good, at(3, -0.5, -0.5)], TARGET)
    assert not np.allclose(with_bad(h), healthy(h))


# --- fleets ----------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(4))
def test_three_agents_from_random_starts_form_the_triangle_without_coming_closer_than_c(seed):
    p, closest = fly({}, random_starts(seed))
    d_target = [horizontal(q) for q in p]
    d_agents = [horizontal(p[i], p[j]) for i in range(3) for j in range(i)]
    assert np.allclose(d_target, 2.0, atol=0.1)
    assert np.allclose(d_agents, 3.464, atol=0.15)
    assert closest > 0.5


def test_when_one_agent_reports_a_fault_the_other_two_re_form_across_the_target():
    p, _ = fly({}, random_starts(5), ticks=300, faulty_from=(3, 150))
    assert [horizontal(q) for q in p[:2]] == pytest.approx([2.0, 2.0], abs=0.1)
    assert horizontal(p[0], p[1]) == pytest.approx(4.0, abs=0.15)


def test_the_planner_repeats_itself_for_a_seed():
    fleet = random_starts(6)

    def steps(params):
        planner = PsoPlanner(params)
        return [planner.plan(0.1 * k, fleet[0], fleet[1:], TARGET) for k in range(3)]
    assert steps({"PSO_SEED": 4}) == steps({"PSO_SEED": 4})
    assert steps({"PSO_SEED": 4}) != steps({"PSO_SEED": 5})
    planner = PsoPlanner({})
    first = [planner.plan(0.0, fleet[0], fleet[1:], TARGET) for _ in range(2)]
    planner.reset()
    assert [planner.plan(0.0, fleet[0], fleet[1:], TARGET) for _ in range(2)] == first


def test_the_registry_builds_it_and_a_live_parameter_change_reaches_it():
    params = ParamSet(PARAMS)
    planner = make_planner("pso", params)
    assert isinstance(planner, PsoPlanner)
    lone = at(1, 2.0, 0.0)
    assert planner.plan(0.0, lone, [], TARGET) == (0.0, 0.0, 0.0)  # on its circle
    params.set("FRM_D_TGT", 3.0)  # as PARAM_SET would
    assert planner.plan(0.1, lone, [], TARGET)[0] == pytest.approx(0.4, abs=5e-3)


def test_bad_values_are_refused_when_the_planner_is_built():
    with pytest.raises(ParamError, match="FRM_H_MIN"):
        PsoPlanner({"FRM_H_MIN": 0.2})
    with pytest.raises(ParamError, match="PSO_PARTICLES"):
        PsoPlanner({"PSO_PARTICLES": 0})


@pytest.mark.parametrize("readings", [{}, {"cost_literal": True}, {"aij_at_candidate": True}, {"plan_3d": True}])
def test_the_cost_where_the_agent_stands_is_the_swarm_cost_at_h_0(readings):
    fleet = random_starts(7, n=4) + [at(9, 0.5, 0.5, healthy=False)]
    cost = agent_cost(CostSettings(neighbours=0, **readings), fleet[0], fleet[1:], TARGET)
    assert cost.at_zero() == pytest.approx(float(cost(np.zeros((1, 3)))[0]), rel=1e-12)


def test_a_garbled_neighbour_is_left_out_and_a_garbled_own_position_refused():
    fleet = random_starts(8)
    nan = at(4, math.nan, 0.0)
    assert PsoPlanner({}).plan(0.0, fleet[0], fleet[1:] + [nan], TARGET) == PsoPlanner({}).plan(
        0.0, fleet[0], fleet[1:], TARGET)
    with pytest.raises(ValueError, match="finite"):
        PsoPlanner({}).plan(0.0, nan, fleet, TARGET)
    with pytest.raises(ValueError, match="finite"):
        PsoPlanner({}).plan(0.0, fleet[0], fleet[1:], (math.inf, 0.0, 0.0))
