"""Particle swarm optimisation over a box, vectorised over the swarm (pure numpy, no clock, no I/O).

    x, f = minimize_box(cost, lo, hi, PsoSettings(particles=80), rng)

`cost(X)` takes the whole swarm, X of shape (P, D), and returns the P costs: one numpy call per
iteration evaluates every particle, which is where the speed comes from (docs/BENCHMARKS.md).

The update is the global-best PSO with an inertia weight (Shi & Eberhart's form):
    v <- w v + c1 r1 (pbest - x) + c2 r2 (gbest - x),   |v_k| <= vmax (hi_k - lo_k)
    x <- x + v, then kept inside the box (a coordinate that leaves it is put on the wall; its
         velocity is kept, the pulls bring it back) and, with max_norm, inside the ball
         |x| <= max_norm (pulled in radially; the box must then contain the origin, so the pulled
         point stays in it)
with r1, r2 uniform in [0, 1) per particle and coordinate. The thesis gives none of this (docs/
thesis.md S6): the defaults w = 0.7298, c1 = c2 = 1.49618 are the usual constriction-equivalent
coefficients (Clerc and Kennedy), which converge without a velocity limit, so vmax = 0 (none) by
default. Particles start uniform in the box (uniform in the ball, clipped
to the box, when max_norm is given) with zero velocity; `seed_points` (a warm start, the origin)
replace the first particles, so the result is never worse than the best of them.

Deterministic for a seeded numpy.random.Generator: the same generator state, cost and settings
give the same answer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

Cost = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True, slots=True)
class PsoSettings:
    particles: int = 80  # the thesis's swarm size (§4.2.4)
    iterations: int = 8
    inertia: float = 0.7298  # w
    c1: float = 1.49618  # cognitive: pull to the particle's own best
    c2: float = 1.49618  # social: pull to the swarm's best
    vmax: float = 0.0  # velocity limit per coordinate, a fraction of the box width; 0: none

    def __post_init__(self):
        if self.particles < 1 or self.iterations < 0:
            raise ValueError(f"PSO needs at least one particle and no negative iteration count, "
                             f"got {self.particles} particles, {self.iterations} iterations")
        if self.vmax < 0.0:
            raise ValueError(f"PSO vmax must be 0 (no limit) or positive, got {self.vmax}")


def _norms(x: np.ndarray) -> np.ndarray:
    """The norm of each row of x (P, D), in as few numpy calls as the shape allows."""
    if x.shape[1] == 2 and x.flags.c_contiguous:
        return np.abs(x.view(np.complex128)[:, 0])  # a row (a, b) read as a + ib
    square = x[:, 0] * x[:, 0]
    for axis in range(1, x.shape[1]):
        square += x[:, axis] * x[:, axis]
    return np.sqrt(square, out=square)


def _into_ball(x: np.ndarray, radius: float) -> None:
    """Pull the rows of x (P, D) with norm above radius radially onto the ball (in place)."""
    norm = _norms(x)
    np.maximum(norm, radius, out=norm)
    x *= (radius / norm)[:, None]


def initial_swarm(lo: np.ndarray, hi: np.ndarray, particles: int, rng: np.random.Generator,
                  max_norm: float | None = None) -> np.ndarray:
    """P points (P, D) uniform in the box, or uniform in the ball of max_norm and clipped to the box."""
    d = lo.size
    if max_norm is None:
        return lo + (hi - lo) * rng.random((particles, d))
    direction = rng.standard_normal((particles, d))
    length = _norms(direction)
    length /= max_norm * rng.random(particles) ** (1.0 / d)  # radius: uniform in volume
    direction /= np.maximum(length, 1e-300)[:, None]
    return np.clip(direction, lo, hi)


def minimize_box(cost: Cost, lo, hi, settings: PsoSettings, rng: np.random.Generator,
                 seed_points=None, max_norm: float | None = None) -> tuple[np.ndarray, float]:
    """The best point found in lo <= x <= hi (and |x| <= max_norm) and its cost."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    if lo.shape != hi.shape or lo.ndim != 1 or np.any(lo > hi):
        raise ValueError(f"PSO box: lo {lo.tolist()} and hi {hi.tolist()} must be vectors of one length with lo <= hi")
    if max_norm is not None and (max_norm < 0.0 or np.any(lo > 0.0) or np.any(hi < 0.0)):
        raise ValueError("PSO ball: max_norm must be >= 0 and the box must contain the origin")
    s = settings
    x = initial_swarm(lo, hi, s.particles, rng, max_norm)
    if seed_points is not None:
        seeds = np.atleast_2d(np.asarray(seed_points, dtype=float))[:s.particles]
        x[:len(seeds)] = np.clip(seeds, lo, hi)
    if max_norm is not None:
        _into_ball(x, max_norm)
    # numpy's price here is per call, not per number: the loop makes as few calls as it can (in
    # place, no clip when the ball keeps the swarm off the walls, every random number drawn at once)
    walls = max_norm is None or max_norm > min(float(np.min(-lo)), float(np.min(hi)))
    v = np.zeros_like(x)
    vmax = s.vmax * (hi - lo) if s.vmax > 0.0 else None
    pulls = rng.random((s.iterations, 2) + x.shape)  # every iteration's r1, r2
    pulls[:, 0] *= s.c1
    pulls[:, 1] *= s.c2
    best_f = np.asarray(cost(x), dtype=float)
    best_x = x.copy()
    g = int(best_f.argmin())
    for r in pulls:
        pull = best_x - x
        pull *= r[0]
        v *= s.inertia
        v += pull
        pull = best_x[g] - x
        pull *= r[1]
        v += pull
        if vmax is not None:
            np.minimum(v, vmax, out=v)
            np.maximum(v, -vmax, out=v)
        x += v
        if walls:
            np.maximum(x, lo, out=x)
            np.minimum(x, hi, out=x)
        if max_norm is not None:
            _into_ball(x, max_norm)
        f = cost(x)
        better = f < best_f
        np.copyto(best_x, x, where=better[:, None])
        np.copyto(best_f, f, where=better)
        g = int(best_f.argmin())
    return best_x[g].copy(), float(best_f[g])
