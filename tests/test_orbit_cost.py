"""companion/planners/orbit_cost.py and orbit_planner.py: the circling cost (5.14)-(5.19), each
reading of docs/thesis.md S9 that lives in the planner against its literal form, and drones as
points moved by h* each planning step (exact tracking) that the planner brings onto one circle."""

import math

import numpy as np
import pytest

from companion.params import ParamError
from companion.planners.orbit_cost import (OrbitCost, OrbitSettings, circle_neighbours, kinematic_rate,
                                           orbit_terms)
from companion.planners.orbit_planner import OrbitPlanner

TARGET = (0.0, 0.0)


def on_circle(n, radius=1.5, turn=0.0):
    return [(radius * math.cos(turn + 2 * math.pi * k / n), radius * math.sin(turn + 2 * math.pi * k / n))
            for k in range(n)]


def fly(params, starts, steps):
    """Point drones moved by h* each step; returns the positions over time (steps + 1, n, 2)."""
    planners = [OrbitPlanner(params) for _ in starts]
    p = [tuple(map(float, s)) for s in starts]
    track = [p]
    for _ in range(steps):
        moved = []
        for i, own in enumerate(p):
            h = planners[i].plan(i + 1, own, [q for j, q in enumerate(p) if j != i], TARGET).h
            moved.append((own[0] + h[0], own[1] + h[1]))
        p = moved
        track.append(p)
    return np.array(track)


def angles(track):
    return np.unwrap(np.arctan2(track[..., 1], track[..., 0]), axis=0)


def test_in_formation_the_optimum_is_the_tangential_step_clockwise():
    """(5.19): opposite each other at d_iT, Λ_i = 0 exactly at h = η_i, a step of ω_d along the
    circle, clockwise seen from above for ω_d > 0; anywhere else it costs more."""
    settings = OrbitSettings()
    own, other = on_circle(2)
    terms = orbit_terms(settings, own, [other], TARGET)
    assert terms.omega == pytest.approx(settings.omega)  # (5.18) at zero error
    assert np.allclose(terms.eta, (0.0, -settings.omega))  # at (1.5, 0): −y is clockwise
    cost = OrbitCost(settings, terms)
    assert cost.at(terms.eta) == pytest.approx(0.0, abs=1e-12)
    assert cost.at((0.0, 0.0)) > 0.01 and cost.at(-terms.eta) > cost.at((0.0, 0.0))
    h = OrbitPlanner({}).plan(1, own, [other], TARGET).h
    assert np.allclose(h, terms.eta, atol=0.01)


def test_the_turning_step_shrinks_exponentially_off_the_formation():
    """(5.18): ω_i = ω_d exp(−|d_ij − d_ij^d| − |d_iT − d_iT^d|): 1 m off in all gives ω_d e^−1."""
    settings = OrbitSettings()
    terms = orbit_terms(settings, (2.5, 0.0), [(-1.5, 0.0)], TARGET)  # d_iT 1 m long, d_ij 1 m long
    assert terms.formation_error == pytest.approx(2.0)
    assert terms.omega == pytest.approx(settings.omega * math.exp(-2.0))


def test_item1_omega_is_a_length_per_step_and_the_rate_follows_from_the_planning_step():
    """S9 item 1: η_i is added to a displacement, so ω_d is metres per planning step. Points moved by
    h* turn at ω_d/(t_δ d_iT) rad/s: the same ORB_OMEGA planned twice as often turns twice as fast,
    while ORB_RATE (the rad/s form) keeps the rate whatever the planning step. Three drones: for a
    pair the two circles of (5.16) touch (d_ij = 2 d_iT), the step along the circle is ill-conditioned
    and the mean rate is lower (docs/TRACKING.md "ORBIT_PAIR")."""
    def rate(params):
        dt = params.get("ORB_DT", 0.1)
        track = fly(params, on_circle(3), 60)
        return -(angles(track)[-1, 0] - angles(track)[0, 0]) / (60 * dt)

    omega = 0.05
    slow, fast = rate({"ORB_OMEGA": omega, "ORB_DT": 0.2}), rate({"ORB_OMEGA": omega, "ORB_DT": 0.1})
    assert fast == pytest.approx(kinematic_rate(omega, 0.1, 1.5), rel=0.05)
    assert fast == pytest.approx(2.0 * slow, rel=0.05)
    by_rate = [rate({"ORB_RATE": 0.3, "ORB_DT": dt}) for dt in (0.1, 0.2)]
    assert by_rate == pytest.approx([0.3, 0.3], rel=0.05)


def test_item3_positive_only_steps_never_reach_a_formation_on_the_far_side():
    """S9 item 3: (5.20)'s 0 < h < h_imax read per component allows only steps toward +x, +y: drones
    that start on the +x, +y side of the target can never come round to it. The [P] region ‖h‖ <=
    h_imax brings them onto the circle, opposite each other."""
    starts = [(3.0, 2.0), (2.0, 3.5)]
    literal = fly({"ORB_H_LIT": 1}, starts, 150)
    assert np.all(np.diff(literal[..., 0], axis=0) >= -1e-12) and np.all(np.diff(literal[..., 1], axis=0) >= -1e-12)
    assert np.all(np.hypot(*literal[-1].T) > 3.0)  # moved away, never near the 1.5 m circle
    read = fly({}, starts, 150)[-1]
    assert np.hypot(*read.T) == pytest.approx([1.5, 1.5], abs=0.05)
    assert np.hypot(*(read[0] - read[1])) == pytest.approx(3.0, abs=0.1)


def test_two_drones_are_the_thesis_and_n_drones_take_their_two_circle_neighbours():
    """n = 2: one neighbour, d_ij = 2 d_iT (the thesis's cost). n = 4: the drones on either side by
    bearing about the target (not the nearest by distance), d_ij = 2 d_iT sin(π/4)."""
    settings = OrbitSettings()
    own, other = on_circle(2)
    assert orbit_terms(settings, own, [other], TARGET).d_agents == pytest.approx(3.0)
    assert len(orbit_terms(settings, own, [other], TARGET).neighbours) == 1
    # one peer right behind on the circle, one across, one ahead: the across one is no neighbour
    here, behind, across, ahead = on_circle(4)
    peers = [across, ahead, behind]
    assert sorted(circle_neighbours(here, peers, TARGET)) == [1, 2]
    assert orbit_terms(settings, here, peers, TARGET).d_agents == pytest.approx(2 * 1.5 * math.sin(math.pi / 4))


@pytest.mark.parametrize("n", [3, 5])
def test_n_drones_spread_evenly_on_one_circle_and_turn_together(n):
    rng = np.random.default_rng(n)
    starts = rng.uniform(-4.0, 4.0, size=(n, 2))
    track = fly({}, starts, 300)
    end = track[-1]
    assert np.hypot(*end.T) == pytest.approx([1.5] * n, abs=0.06)
    theta = np.sort(np.arctan2(end[:, 1], end[:, 0]))
    gaps = np.degrees(np.diff(np.append(theta, theta[0] + 2 * math.pi)))
    assert np.all(np.abs(gaps - 360.0 / n) < 10.0), gaps
    turned = angles(track[-50:])
    assert np.all(turned[-1] < turned[0])  # every one still turning clockwise


def test_bad_positions_and_parameters_are_refused():
    planner = OrbitPlanner({})
    with pytest.raises(ValueError, match="finite"):
        planner.plan(1, (math.nan, 0.0), [], TARGET)
    h = planner.plan(1, (1.5, 0.0), [(math.inf, 0.0)], TARGET).h  # a garbled peer is left out
    assert all(math.isfinite(c) for c in h)
    with pytest.raises(ParamError):
        OrbitPlanner({"ORB_D_TGT": -1.0})
