"""ORBIT_PAIR's planner (§5.2.1, (5.20)): each planning step, h_i* = argmin Λ_i(h) of
companion/planners/orbit_cost.py over the search region, by the swarm of companion/pso.py (the
fleet's PSO and its PSO_* parameters; §5.2 gives neither N nor the update law, so §4.2's 80
particles are borrowed). Pure: no clock, no I/O.

    planner = OrbitPlanner(params)
    step = planner.plan(own, peers, target)     # OrbitStep: h (m, horizontal), the terms, Λ_i(h)

The swarm starts with three seed particles: η_i (the optimum in formation, (5.19)), h = 0 and the
previous step's h*, so the answer is never worse than standing or than the tangential step. The
generator is seeded from PSO_SEED and the drone's sysid (drones draw different particles, every run
is repeatable); reset() starts it again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.planners.live_params import LiveParams
from companion.planners.orbit_cost import ORBIT_COST_PARAMS, OrbitCost, OrbitSettings, OrbitTerms, orbit_terms
from companion.planners.pso_planner import PSO_PARAMS, pso_settings
from companion.pso import minimize_box

PARAMS = ORBIT_COST_PARAMS + PSO_PARAMS


@dataclass(frozen=True, slots=True)
class OrbitStep:
    h: tuple[float, float]  # h_i*, m
    terms: OrbitTerms
    cost: float  # Λ_i(h_i*)


class OrbitPlanner:
    PARAMS = PARAMS

    def __init__(self, params):
        self.live = LiveParams(PARAMS, params)  # a bad value is refused now, not at the first step
        self.reset()

    def reset(self) -> None:
        self._rng: np.random.Generator | None = None
        self._previous: np.ndarray | None = None

    def plan(self, sysid: int, own, peers: list, target) -> OrbitStep:
        """own, target: (x, y, ...) m; peers: the other drones' (x, y, ...) heard (non-finite ones left out)."""
        if not all(math.isfinite(c) for c in (*own[:2], *target[:2])):
            raise ValueError(f"orbit planner: own position {own} and target {target} must be finite")
        peers = [q for q in peers if all(math.isfinite(c) for c in q[:2])]
        values = self.live.current()
        settings = OrbitSettings.from_params(values)
        if self._rng is None:
            self._rng = np.random.default_rng([int(values["PSO_SEED"]), int(sysid)])
        terms = orbit_terms(settings, own, peers, target)
        cost = OrbitCost(settings, terms)
        lo, hi, ball = settings.box()
        seeds = [terms.eta, np.zeros(2)]
        if self._previous is not None:
            seeds.append(self._previous)
        h, best = minimize_box(cost, lo, hi, pso_settings(values), self._rng, seed_points=seeds, max_norm=ball)
        self._previous = h
        return OrbitStep((float(h[0]), float(h[1])), terms, best)
