"""companion/pso.py: the swarm finds known optima, stays in its box and ball, and repeats itself."""

import numpy as np
import pytest

from companion.pso import PsoSettings, initial_swarm, minimize_box


class Recorded:
    """A cost that remembers every swarm it was asked about."""

    def __init__(self, f):
        self.f, self.swarms = f, []

    def __call__(self, x):
        self.swarms.append(x.copy())
        return self.f(x)


def bowl(centre):
    centre = np.asarray(centre, dtype=float)
    return lambda x: np.sum((x - centre) ** 2, axis=1)


def test_finds_the_minimum_of_a_small_convex_case():
    optimum = (0.3, -0.2, 0.1)
    x, f = minimize_box(bowl(optimum), [-1.0] * 3, [1.0] * 3, PsoSettings(particles=40, iterations=60),
                        np.random.default_rng(3))
    assert np.allclose(x, optimum, atol=1e-3)
    assert f < 1e-6


def test_an_optimum_outside_the_box_ends_on_its_wall_and_no_particle_leaves():
    cost = Recorded(bowl((2.0, 0.5)))
    x, _ = minimize_box(cost, [-1.0, -1.0], [1.0, 1.0], PsoSettings(particles=30, iterations=40),
                        np.random.default_rng(0))
    assert np.allclose(x, (1.0, 0.5), atol=1e-3)
    every = np.vstack(cost.swarms)
    assert every.min() >= -1.0 and every.max() <= 1.0
    assert len(cost.swarms) == 41  # the whole swarm in one call per iteration, plus the first


def test_the_ball_bounds_the_norm_inside_a_larger_box():
    cost = Recorded(bowl((1.0, 1.0)))
    x, _ = minimize_box(cost, [-0.7, -0.7], [0.7, 0.7], PsoSettings(particles=40, iterations=40),
                        np.random.default_rng(1), max_norm=0.4)
    assert np.allclose(x, np.full(2, 0.4 / np.sqrt(2.0)), atol=2e-3)
    assert np.linalg.norm(np.vstack(cost.swarms), axis=1).max() <= 0.4 + 1e-12


def test_the_ball_sample_is_uniform_not_heaped_on_its_edge():
    x = initial_swarm(np.full(2, -0.7), np.full(2, 0.7), 4000, np.random.default_rng(2), max_norm=0.4)
    radius = np.linalg.norm(x, axis=1)
    assert radius.max() <= 0.4
    # uniform in a disc: a quarter of the points within half the radius
    assert abs(np.mean(radius < 0.2) - 0.25) < 0.03


def test_the_same_seed_gives_the_same_answer_and_another_seed_another():
    cost, settings = bowl((0.31, -0.52)), PsoSettings(particles=20, iterations=5)
    a = minimize_box(cost, [-1, -1], [1, 1], settings, np.random.default_rng(7))
    b = minimize_box(cost, [-1, -1], [1, 1], settings, np.random.default_rng(7))
    c = minimize_box(cost, [-1, -1], [1, 1], settings, np.random.default_rng(8))
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    assert not np.array_equal(a[0], c[0])


def test_a_seed_point_is_never_lost():
    x, f = minimize_box(bowl((0.25, 0.25)), [-1, -1], [1, 1], PsoSettings(particles=5, iterations=0),
                        np.random.default_rng(0), seed_points=[(0.25, 0.25)])
    assert np.array_equal(x, (0.25, 0.25)) and f == 0.0


@pytest.mark.parametrize("lo, hi, norm", [([0.0, 1.0], [1.0, 0.0], None), ([0.1, -1.0], [1.0, 1.0], 0.5),
                                          ([-1.0], [1.0, 1.0], None)])
def test_a_bad_box_is_refused_in_one_line(lo, hi, norm):
    with pytest.raises(ValueError, match="PSO"):
        minimize_box(bowl((0, 0)), lo, hi, PsoSettings(), np.random.default_rng(0), max_norm=norm)
