"""Baseline: artificial potential fields (docs/FLEETS.md "Baselines"; the thesis names APF, §4.2.3,
and gives no formulation, so this one is ours). Pure: no clock, no I/O.

    planner = ApfPlanner(params)
    h = planner.plan(t, own, neighbours, target)

One gradient step on a potential U(p) built from the same formation terms as the PSO's cost
(companion/planners/fleet_cost.py: Ξ'_i, δ_j, d_ip, d_ij), with e = distance − desired:
    U = ½ k_T e_T² + Σ_j δ_j [½ k_A e_j² + U_rep(d_j)]
    U_rep(d) = ½ k_R (1/d − 1/r_0)²  for d < r_0, else 0   (Khatib's repulsion)
    h = −∇U = k_T e_T u_T + Σ_j δ_j [k_A e_j u_j + k_R (1/d_j − 1/r_0) / d_j² (−u_j)]
where u_T, u_j are the unit vectors from p_i towards the target and towards p_j. k_T and k_A are
the fractions of the distance errors corrected per planning step, so h is in metres; then h is
kept in the box (4.34) and shortened to ‖h‖_max like every planner's. No dead-band: the step
shrinks with the errors.
"""

from __future__ import annotations

import numpy as np

from companion.params import Param
from companion.planners.base import AgentView, Planner, Vec3
from companion.planners.fleet_cost import FLEET_COST_PARAMS, CostSettings, clip_step, formation_terms
from companion.planners.live_params import LiveParams

APF_PARAMS = [
    Param("APF_K_TGT", 0.5, "", "k_T: fraction of the distance-to-target error corrected per planning step",
          min=0.0, max=1.0),
    Param("APF_K_AGT", 0.2, "", "k_A: fraction of each inter-agent distance error corrected per planning step",
          min=0.0, max=1.0),
    Param("APF_K_REP", 0.05, "m^3", "k_R: strength of the repulsion between agents closer than APF_R0",
          min=0.0, max=10.0),
    Param("APF_R0", 1.0, "m", "r_0: distance below which agents repel each other (above the safety c)",
          min=0.01, max=100.0),
]

PARAMS = FLEET_COST_PARAMS + APF_PARAMS


def _unit_towards(points: np.ndarray, here: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distances (k,), unit vectors (k, dims)) from here to each point; a coincident point gives u = 0."""
    diff = points - here[None, :]
    dist = np.linalg.norm(diff, axis=1)
    unit = np.divide(diff, dist[:, None], out=np.zeros_like(diff), where=dist[:, None] > 1e-9)
    return dist, unit


def apf_step(settings: CostSettings, values, own: AgentView, neighbours: list[AgentView], target: Vec3) -> np.ndarray:
    """−∇U at p_i (dims,), before the bounds."""
    terms = formation_terms(settings, own, neighbours, target)
    d_t, u_t = _unit_towards(terms.target[None, :], terms.p)
    h = values["APF_K_TGT"] * (d_t[0] - terms.d_target) * u_t[0]
    if len(terms.points):
        d_j, u_j = _unit_towards(terms.points, terms.p)
        r0 = values["APF_R0"]
        close = np.maximum(d_j, 1e-3)
        repulsion = np.where(d_j < r0, values["APF_K_REP"] * (1.0 / close - 1.0 / r0) / close ** 2, 0.0)
        pull = values["APF_K_AGT"] * (d_j - terms.d_agents) - repulsion
        h = h + (terms.delta * pull) @ u_j
    return h


class ApfPlanner(Planner):
    NAME = "apf"
    PARAMS = PARAMS

    def __init__(self, params):
        super().__init__(params)
        self.live = LiveParams(PARAMS, params)  # a bad value is refused now, not at the first tick

    def plan(self, t: float, own: AgentView, neighbours: list[AgentView], target: Vec3) -> Vec3:
        values = self.live.current()  # PARAM_SET may have changed them since the last tick
        settings = CostSettings.from_params(values)
        return clip_step(settings, apf_step(settings, values, own, neighbours, target))
