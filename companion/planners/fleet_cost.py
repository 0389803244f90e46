"""The formation cost Λ_i of §4.2.2, (4.30)-(4.31) and (4.36)-(4.37), for a whole swarm of
candidate displacements at once (pure numpy: no clock, no I/O).

    settings = CostSettings.from_params(params)             # the FRM_* values below
    cost = agent_cost(settings, own, neighbours, target)     # this tick's Λ_i as a function of h
    cost(H)                                                  # H (P, 3) or (P, 2) -> Λ_i, shape (P,)
    cost.at_zero()                                           # Λ_i(h = 0), the dead-band's test

with, for agent i at p_i, candidate h and x = p_i + h (docs/thesis.md S6 items 2-5):
    Λ_i(h) = ρ |‖p_T − x‖ − d_ip| + Σ_{j ∈ Ξ'_i} δ_j a_ij |‖p_j − x‖ − d_ij|
    a_ij   = 1 + exp((c − d_ij(t)) / σ),   d_ij(t) = ‖p_j − p_i‖ today (FRM_AIJ_CAND 1: ‖p_j − x‖)
    Ξ_i    = {j : ‖p_j − p_i‖ <= l} (4.22), Ξ'_i its λ nearest (λ = FRM_LAMBDA, 0: all of Ξ_i)
    δ_j    = 0 for a neighbour that reports itself faulty (AgentView.healthy False), else 1
The faulty stay in Ξ'_i, as in (4.35) A' = A diag(δ): they hold a place and add nothing.

FRM_PLAN_3D 0 (default): every distance is horizontal and h_z = 0 — the thesis's fleet flies at
one height (the FORMATION mode holds FRM_ALT) around a target that may sit on the ground, and its
figures are top views. 1: distances and h in 3-D, bounded by the same box.

The APF and MPC baselines build on the same pieces: `formation_terms` (who counts, where they
are, the distances wanted, their weights) and `clip_step` (the box (4.34) and ‖h‖_max).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.params import Param, ParamSet
from companion.planners.base import AgentView, Vec3

# The printed Table 4.3 pair, d_ij^d = 1.732 and d_d = 3.464 (docs/thesis.md S6 item 5).
LITERAL_D_TARGET, LITERAL_D_AGENTS = 3.464, 1.732

FLEET_COST_PARAMS = [
    Param("FRM_RHO", 5.0, "", "target weight ρ of (4.30)", min=0.0, thesis="Table 4.3"),
    Param("FRM_SIGMA", 0.4, "m", "collision weight width σ of (4.31)", min=0.01, max=100.0, thesis="Table 4.3"),
    Param("FRM_SAFETY", 0.5, "m", "safety distance c of (4.25), (4.31)", min=0.0, max=5.0, thesis="Table 4.3"),
    Param("FRM_SCOPE", 10.0, "m", "formation scope l: the metric neighbourhood radius of (4.22)", min=0.0),
    Param("FRM_LAMBDA", 2, "", "λ: the topological neighbourhood keeps the λ nearest of the metric one "
          "(0: all of them)", min=0, max=255, integer=True),
    Param("FRM_LMIN", 0.1, "", "dead-band Λ_iMIN: Λ_i(h = 0) below it gives h* = 0 (docs/thesis.md S6 item 7)",
          min=0.0, thesis="Table 4.3"),
    Param("FRM_DBAND_LIT", 0, "", "1: test the dead-band at the optimum h* instead of at h = 0 (an agent one "
          "step from its place then never takes it: docs/thesis.md S6 item 7)", min=0, max=1, integer=True),
    Param("FRM_D_TGT", 2.0, "m", "desired distance to the target d_ip (§4.2.3 emulation; the experiments "
          "used 1.9)", min=0.0, thesis="Fig. 4.20B"),
    Param("FRM_D_AGT", 0.0, "m", "desired distance between agents d_ij; 0: the side of the regular polygon "
          "of the n healthy agents heard around the target, 2 d_ip sin(π/n) (3.464 for 3 agents at 2 m)",
          min=0.0),
    Param("FRM_DIST_LIT", 0, "", "1: the printed Table 4.3 pair d_ip = 3.464, d_ij = 1.732, which no "
          "symmetric formation meets (docs/thesis.md S6 item 5)", min=0, max=1, integer=True),
    Param("FRM_COST_LIT", 0, "", "1: (4.30) as printed, without the absolute values (negative, and its "
          "minimum pulls agents onto the target: docs/thesis.md S6 item 2)", min=0, max=1, integer=True),
    Param("FRM_AIJ_CAND", 0, "", "1: a_ij of (4.31) at the candidate's distance ‖p_j - (p_i + h)‖ instead of "
          "today's d_ij(t), so a colliding candidate costs more (docs/thesis.md S6 item 3)",
          min=0, max=1, integer=True),
    Param("FRM_H_MIN", -0.7, "m", "lower bound h_MIN of the search box (4.34), each axis", max=0.0,
          thesis="Table 4.3, docs/thesis.md S6 item 6"),
    Param("FRM_H_MAX", 0.7, "m", "upper bound h_MAX of the search box (4.34), each axis", min=0.0,
          thesis="Table 4.3, docs/thesis.md S6 item 6"),
    Param("FRM_H_NORM", 0.4, "m", "‖h‖_max, the longest displacement per planning step", min=0.0,
          thesis="Table 4.3"),
    Param("FRM_PLAN_3D", 0, "", "1: plan h and measure distances in 3-D; 0: in the horizontal plane, h_z = 0",
          min=0, max=1, integer=True),
]


def own_param_set(specs: list[Param], params) -> ParamSet:
    """The values of `specs` out of `params`: None (defaults), a ParamSet (which may hold other
    names too) or a dict (other names are ignored; a bad value of ours raises ParamError)."""
    names = {p.name for p in specs}
    source = params.values if isinstance(params, ParamSet) else dict(params or {})
    return ParamSet(specs, {k: v for k, v in source.items() if k in names})


@dataclass(frozen=True, slots=True)
class CostSettings:
    rho: float = 5.0
    sigma: float = 0.4
    safety: float = 0.5
    scope: float = 10.0
    neighbours: int = 2  # λ; 0 = all of Ξ_i
    cost_min: float = 0.1  # Λ_iMIN
    deadband_at_best: bool = False
    d_target: float = 2.0
    d_agents: float = 0.0  # 0 = derived from the formation
    distances_literal: bool = False
    cost_literal: bool = False
    aij_at_candidate: bool = False
    h_min: float = -0.7
    h_max: float = 0.7
    h_norm: float = 0.4
    plan_3d: bool = False

    @classmethod
    def from_params(cls, params) -> CostSettings:
        p = own_param_set(FLEET_COST_PARAMS, params)
        return cls(rho=p["FRM_RHO"], sigma=p["FRM_SIGMA"], safety=p["FRM_SAFETY"], scope=p["FRM_SCOPE"],
                   neighbours=p["FRM_LAMBDA"], cost_min=p["FRM_LMIN"], deadband_at_best=bool(p["FRM_DBAND_LIT"]),
                   d_target=p["FRM_D_TGT"], d_agents=p["FRM_D_AGT"], distances_literal=bool(p["FRM_DIST_LIT"]),
                   cost_literal=bool(p["FRM_COST_LIT"]), aij_at_candidate=bool(p["FRM_AIJ_CAND"]),
                   h_min=p["FRM_H_MIN"], h_max=p["FRM_H_MAX"], h_norm=p["FRM_H_NORM"],
                   plan_3d=bool(p["FRM_PLAN_3D"]))

    @property
    def dims(self) -> int:
        """How many coordinates of h are planned: 3, or 2 (x, y) in the plane."""
        return 3 if self.plan_3d else 2

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """The search box (4.34) of the planned coordinates."""
        return np.full(self.dims, self.h_min), np.full(self.dims, self.h_max)


def polygon_side(d_target: float, agents: int) -> float:
    """Side of the regular polygon of `agents` vertices on the circle of radius d_target (for two,
    the diameter: they face each other across the target)."""
    return 2.0 * d_target * math.sin(math.pi / agents) if agents >= 2 else 0.0


def desired_distances(settings: CostSettings, agents: int) -> tuple[float, float]:
    """(d_ip, d_ij) for a formation of `agents` healthy agents (this one included)."""
    if settings.distances_literal:
        return LITERAL_D_TARGET, LITERAL_D_AGENTS
    d_ij = settings.d_agents if settings.d_agents > 0.0 else polygon_side(settings.d_target, agents)
    return settings.d_target, d_ij


def _flat(p, dims: int) -> tuple[float, ...]:
    return tuple(float(c) for c in p[:dims])


def neighbourhood(settings: CostSettings, own: AgentView, neighbours: list[AgentView]) -> list[AgentView]:
    """Ξ'_i: the λ nearest of the neighbours within the scope l (4.22), nearest first."""
    here = _flat(own.p, settings.dims)
    ranked = sorted((math.dist(here, _flat(n.p, settings.dims)), j) for j, n in enumerate(neighbours))
    members = [neighbours[j] for d, j in ranked if d <= settings.scope]
    return members[:settings.neighbours] if settings.neighbours > 0 else members


@dataclass(frozen=True, slots=True)
class FormationTerms:
    """What agent i's cost is made of this tick, in the planned coordinates (dims = 2 or 3)."""
    p: np.ndarray  # own position p_i
    target: np.ndarray  # p_T
    d_target: float  # d_ip
    members: tuple[AgentView, ...]  # Ξ'_i, nearest first
    points: np.ndarray  # (k, dims) their positions p_j
    d_agents: float  # d_ij
    delta: np.ndarray  # (k,) δ_j: 1 healthy, 0 faulty (4.35)-(4.37)
    distance_now: np.ndarray  # (k,) today's d_ij(t) = ‖p_j − p_i‖
    weight_now: np.ndarray  # (k,) a_ij at today's d_ij(t) (4.31)


def formation_terms(settings: CostSettings, own: AgentView, neighbours: list[AgentView],
                    target: Vec3) -> FormationTerms:
    dims = settings.dims
    members = neighbourhood(settings, own, neighbours)
    d_ip, d_ij = desired_distances(settings, 1 + sum(1 for n in neighbours if n.healthy))
    here = _flat(own.p, dims)
    points = [_flat(n.p, dims) for n in members]
    now = [math.dist(here, q) for q in points]
    weight_now = [1.0 + math.exp((settings.safety - d) / settings.sigma) for d in now]
    return FormationTerms(np.array(here), np.array(_flat(target, dims)), d_ip, tuple(members),
                          np.array(points).reshape(len(members), dims), d_ij,
                          np.array([1.0 if n.healthy else 0.0 for n in members]), np.array(now), np.array(weight_now))


class AgentCost:
    """Λ_i(h) of one agent for one tick; call it on a swarm of candidates H, (P, dims or 3)."""

    def __init__(self, settings: CostSettings, terms: FormationTerms):
        self.settings, self.terms = settings, terms
        # the target first, then the neighbours: one distance matrix for all the terms
        self._desired = np.array([terms.d_target] + [terms.d_agents] * len(terms.points))[:, None]
        self._weights = np.concatenate([[settings.rho], terms.delta * terms.weight_now])
        self._delta = terms.delta
        self._dims = settings.dims
        # (1 + k, dims): the points relative to p_i, so that a candidate h is compared with them directly
        self._relative = np.vstack([terms.target[None, :], terms.points]) - terms.p
        self._relative_c = (self._relative[:, 0] + 1j * self._relative[:, 1])[:, None]

    def distances(self, h: np.ndarray) -> np.ndarray:
        """(1 + k, P): the candidates' distances to the target, then to each member of Ξ'_i."""
        if self._dims == 2 and h.shape[1] == 2 and h.dtype == np.float64 and h.flags.c_contiguous:
            # in the plane a point is a complex number: one subtraction and one abs() for all distances
            return np.abs(self._relative_c - h.view(np.complex128)[:, 0])
        d = self._relative[:, 0, None] - h[:, 0]
        square = d * d
        for axis in range(1, self._dims):
            d = self._relative[:, axis, None] - h[:, axis]
            d *= d
            square += d
        return np.sqrt(square, out=square)

    def __call__(self, h: np.ndarray) -> np.ndarray:
        distance = self.distances(h)
        error = distance - self._desired if self.settings.aij_at_candidate else distance
        if error is distance:
            error -= self._desired  # distance is not needed again: in place
        if not self.settings.cost_literal:
            np.abs(error, out=error)
        if not self.settings.aij_at_candidate:
            return self._weights.dot(error)
        s = self.settings
        weights = np.exp((s.safety - distance[1:]) / s.sigma)
        weights += 1.0
        weights *= error[1:]
        return s.rho * error[0] + self._delta.dot(weights)

    def at_zero(self) -> float:
        """Λ_i(h = 0): where the agent stands (there a_ij is today's in either reading), on floats."""
        t, literal = self.terms, self.settings.cost_literal
        error = [math.dist(t.target.tolist(), t.p.tolist()) - t.d_target]
        error += [d - t.d_agents for d in t.distance_now.tolist()]
        if not literal:
            error = [abs(e) for e in error]
        weights = [self.settings.rho] + (t.delta * t.weight_now).tolist()
        return math.fsum(w * e for w, e in zip(weights, error))


def agent_cost(settings: CostSettings, own: AgentView, neighbours: list[AgentView], target: Vec3) -> AgentCost:
    return AgentCost(settings, formation_terms(settings, own, neighbours, target))


def clip_step(settings: CostSettings, h) -> Vec3:
    """h kept in the box (4.34) and shortened to ‖h‖_max, as a 3-vector (h_z = 0 in the plane)."""
    v = np.zeros(3)
    v[:settings.dims] = np.clip(np.asarray(h, dtype=float)[:settings.dims], settings.h_min, settings.h_max)
    norm = math.hypot(*v)
    if norm > settings.h_norm:
        v *= settings.h_norm / norm
    return (float(v[0]), float(v[1]), float(v[2]))
