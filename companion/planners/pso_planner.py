"""The thesis's planner (§4.2.1-4.2.2): each tick, h_i* = argmin Λ_i(h) over the box (4.34) and
the ball ‖h‖ <= ‖h‖_max, by the swarm of companion/pso.py (docs/FLEETS.md "Planner").

    planner = PsoPlanner(params)
    h = planner.plan(t, own, neighbours, target)

Dead-band (docs/thesis.md S6 item 7): when Λ_i(h = 0) < Λ_iMIN the agent stays, h* = 0, and no
swarm is flown. Otherwise the swarm starts with two seed particles, h = 0 (so the answer is never
worse than staying) and the previous tick's h* (the fleet moves smoothly, so it is a good guess).
A neighbour whose position is not finite is left out; a non-finite own position or target is
refused (ValueError), for the mode to decide. The generator is seeded from PSO_SEED and the
agent's sysid (agents of one fleet draw different particles, each run is repeatable); reset()
starts it again.
"""

from __future__ import annotations

import math

import numpy as np

from companion.params import Param, ParamSet
from companion.planners.base import AgentView, Planner, Vec3
from companion.planners.fleet_cost import FLEET_COST_PARAMS, CostSettings, agent_cost, clip_step, own_param_set
from companion.pso import PsoSettings, minimize_box

PSO_PARAMS = [
    Param("PSO_PARTICLES", 80, "", "particles in the swarm", min=1, max=10000, integer=True, thesis="§4.2.4"),
    Param("PSO_ITERS", 8, "", "swarm iterations per planning step", min=0, max=10000, integer=True),
    Param("PSO_W", 0.7298, "", "inertia weight w", min=0.0, max=2.0),
    Param("PSO_C1", 1.49618, "", "cognitive coefficient c1 (pull to a particle's own best)", min=0.0, max=10.0),
    Param("PSO_C2", 1.49618, "", "social coefficient c2 (pull to the swarm's best)", min=0.0, max=10.0),
    Param("PSO_VMAX", 0.0, "", "velocity limit per coordinate, a fraction of the box width (0: none)",
          min=0.0, max=10.0),
    Param("PSO_SEED", 0, "", "seed of the particles' generator, with the agent's sysid (read when the planner "
          "starts or is reset)", min=0, max=2**31 - 1, integer=True),
]

PARAMS = FLEET_COST_PARAMS + PSO_PARAMS


def pso_settings(p) -> PsoSettings:
    """The swarm of the PSO_* values in p (shared by every PSO planner: FORMATION's, ORBIT_PAIR's)."""
    return PsoSettings(particles=p["PSO_PARTICLES"], iterations=p["PSO_ITERS"], inertia=p["PSO_W"],
                       c1=p["PSO_C1"], c2=p["PSO_C2"], vmax=p["PSO_VMAX"])


class PsoPlanner(Planner):
    NAME = "pso"
    PARAMS = PARAMS

    def __init__(self, params):
        super().__init__(params)
        self._given = own_param_set(PARAMS, params)  # a bad value is refused now, not at the first tick
        self._snapshot = None
        self.reset()

    def reset(self) -> None:
        self._rng: np.random.Generator | None = None
        self._previous: np.ndarray | None = None
        self.last_cost = float("nan")  # Λ_i at the chosen h*, for telemetry (FRM_COST)

    def _settings(self) -> tuple[CostSettings, PsoSettings, int]:
        """The current values: a live ParamSet (the vehicle's) may have changed over PARAM_SET since
        the last tick; the settings are rebuilt only when one did."""
        given = self._given.values
        live = self.params.values if isinstance(self.params, ParamSet) else given
        snapshot = tuple(live.get(name, value) for name, value in given.items())
        if snapshot != self._snapshot:
            p = own_param_set(PARAMS, dict(zip(given, snapshot)))
            self._snapshot = snapshot
            self._cached = (CostSettings.from_params(p), pso_settings(p), p["PSO_SEED"])
        return self._cached

    def plan(self, t: float, own: AgentView, neighbours: list[AgentView], target: Vec3) -> Vec3:
        if not all(math.isfinite(c) for c in (*own.p, *target)):
            raise ValueError(f"pso planner: own position {own.p} and target {target} must be finite")
        neighbours = [n for n in neighbours if all(math.isfinite(c) for c in n.p)]  # a garbled report
        settings, swarm, seed = self._settings()
        if self._rng is None:
            self._rng = np.random.default_rng([seed, own.sysid])
        cost = agent_cost(settings, own, neighbours, target)
        standing = cost.at_zero()
        if standing < settings.cost_min:
            return self._stay(standing)
        lo, hi = settings.box()
        seeds = [np.zeros(settings.dims)]
        if self._previous is not None and self._previous.size == settings.dims:
            seeds.append(self._previous)
        h, best = minimize_box(cost, lo, hi, swarm, self._rng, seed_points=seeds, max_norm=settings.h_norm)
        if settings.deadband_at_best and best < settings.cost_min:
            return self._stay(standing)
        self._previous, self.last_cost = h, best
        return clip_step(settings, h)

    def _stay(self, cost: float) -> Vec3:
        self._previous, self.last_cost = None, cost
        return (0.0, 0.0, 0.0)
