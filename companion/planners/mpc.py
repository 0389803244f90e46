"""Baseline: a small linear MPC solved by OSQP (docs/FLEETS.md "Baselines"; the thesis names MPC,
§4.2.3, and gives no formulation, so this one is ours). Pure: no clock, no I/O.

    planner = MpcPlanner(params)
    h = planner.plan(t, own, neighbours, target)

Model: agent i as a point that the local controller moves by h_k each planning step,
p_{k+1} = p_k + h_k, k = 0..N−1 (N = MPC_HORIZON); the neighbours keep their heard velocity,
q_j(k) = q_j + k Δt v_j (Δt = MPC_DT; MPC_PREDICT 0 holds them still). The formation terms of
the PSO's cost (companion/planners/fleet_cost.py: Ξ'_i, δ_j, ρ, a_ij, d_ip, d_ij) are linearised
around the current positions, ‖x − q‖ ≈ d_0 + g·(x − p_0) with g = (p_0 − q)/d_0, which makes
the problem a QP over the N steps and the slacks s_kj >= 0:
    min Σ_k [ρ e_T(k)² + Σ_j δ_j a_ij e_j(k)²] + r Σ_k ‖h_k‖² + s Σ_k ‖h_k − h_{k−1}‖² + M Σ s_kj²
    e_T(k) = d_T0 − d_ip + g_T·(p_k − p_0)
    e_j(k) = d_j0 − d_ij + g_j·(p_k − p_0 − k Δt v_j)
    h_MIN <= h_k <= h_MAX (4.34),   ‖h_k‖ <= ‖h‖_max (an octagon around the circle, in x-y)
    g_j·(p_k − q_j(k)) + s_kj >= c   (safety: the half-plane outside the disc of radius c,
                                      a convex inner approximation; soft, so always feasible)
with h_{−1} the previous tick's h. Its first step h_0, kept in the box and the ball exactly
(clip_step), is h*. The solver starts warm from the previous solution shifted by one step.
"""

from __future__ import annotations

import math

import numpy as np
import osqp
import scipy.sparse as sparse

from companion.params import Param
from companion.planners.base import AgentView, Planner, Vec3
from companion.planners.fleet_cost import FLEET_COST_PARAMS, CostSettings, clip_step, formation_terms, own_param_set

MPC_PARAMS = [
    Param("MPC_HORIZON", 10, "", "N: planning steps in the horizon", min=1, max=50, integer=True),
    Param("MPC_DT", 0.1, "s", "Δt of one model step, the planning period (FRM_DT)", min=0.01, max=5.0),
    Param("MPC_R", 0.05, "1/m^2", "r: weight of each step's length ‖h_k‖²", min=0.0, max=1000.0),
    Param("MPC_S", 0.5, "1/m^2", "s: weight of each change of step ‖h_k − h_k−1‖²", min=0.0, max=1000.0),
    Param("MPC_SLACK", 1000.0, "1/m^2", "M: weight of the safety constraints' slack (soft constraints)",
          min=1.0, max=1e8),
    Param("MPC_PREDICT", 1, "", "1: neighbours move on at their heard velocity over the horizon; 0: held still",
          min=0, max=1, integer=True),
]

PARAMS = FLEET_COST_PARAMS + MPC_PARAMS

_OCTAGON = np.array([[math.cos(a), math.sin(a)] for a in np.arange(8) * math.pi / 4])
_SOLVED = ("solved", "solved inaccurate")


def _gradient(p0: np.ndarray, q: np.ndarray) -> tuple[float, np.ndarray]:
    """(d_0, g): the distance from q to p_0 and its gradient in p (0 where they coincide)."""
    d = float(np.linalg.norm(p0 - q))
    return d, (p0 - q) / d if d > 1e-9 else np.zeros_like(p0)


class MpcProblem:
    """The QP of one tick. Variables z = [h_0 .. h_{N−1}, s_11 .. s_NK] (N·D + N·K)."""

    def __init__(self, settings: CostSettings, values, own: AgentView, neighbours: list[AgentView],
                 target: Vec3, previous: np.ndarray):
        terms = formation_terms(settings, own, neighbours, target)
        n, dims = values["MPC_HORIZON"], settings.dims
        dt = values["MPC_DT"] if values["MPC_PREDICT"] else 0.0
        healthy = [j for j in range(len(terms.members)) if terms.delta[j] > 0.0]
        self.n, self.dims, self.k = n, dims, len(healthy)
        self.size = n * dims + n * self.k
        rows, weights, offsets = [], [], []

        def residual(weight: float, offset: float, entries) -> None:  # weight (a·z + offset)²
            a = np.zeros(self.size)
            for index, value in entries:
                a[index] += value
            rows.append(a), weights.append(weight), offsets.append(offset)

        def upto(k: int, g: np.ndarray):  # g·(p_k − p_0) = g·Σ_{m<k} h_m
            return [(m * dims + c, g[c]) for m in range(k) for c in range(dims)]

        d_t, g_t = _gradient(terms.p, terms.target)
        agents = []
        for j in healthy:
            q = terms.points[j]
            v = np.asarray(terms.members[j].v[:dims], dtype=float)
            d_j, g_j = _gradient(terms.p, q)
            agents.append((d_j, g_j, float(g_j @ v) * dt, terms.weight_now[j]))
        lower, upper, constraints = [], [], []
        for k in range(1, n + 1):
            residual(settings.rho, d_t - terms.d_target, upto(k, g_t))
            for slot, (d_j, g_j, drift, a_ij) in enumerate(agents):
                residual(a_ij, d_j - terms.d_agents - k * drift, upto(k, g_j))
                slack = n * dims + (k - 1) * self.k + slot
                residual(values["MPC_SLACK"], 0.0, [(slack, 1.0)])
                constraints.append(upto(k, g_j) + [(slack, 1.0)])
                lower.append(settings.safety - d_j + k * drift), upper.append(np.inf)
        for m in range(n):
            for c in range(dims):
                here = m * dims + c
                residual(values["MPC_R"], 0.0, [(here, 1.0)])
                if m == 0:
                    residual(values["MPC_S"], -float(previous[c]), [(here, 1.0)])
                else:
                    residual(values["MPC_S"], 0.0, [(here, 1.0), (here - dims, -1.0)])
                constraints.append([(here, 1.0)])
                lower.append(settings.h_min), upper.append(settings.h_max)
            for direction in _OCTAGON:
                constraints.append([(m * dims + c, direction[c]) for c in range(2)])
                lower.append(-np.inf), upper.append(settings.h_norm)
        for slack in range(n * dims, self.size):
            constraints.append([(slack, 1.0)])
            lower.append(0.0), upper.append(np.inf)
        r, w, b = np.array(rows), np.array(weights), np.array(offsets)
        self.P = sparse.csc_matrix(2.0 * (r.T * w) @ r)
        self.q = 2.0 * (r.T * w) @ b
        a = np.zeros((len(constraints), self.size))
        for row, entries in enumerate(constraints):
            for index, value in entries:
                a[row, index] += value
        self.A, self.l, self.u = sparse.csc_matrix(a), np.array(lower), np.array(upper)

    def solve(self, warm: np.ndarray | None) -> tuple[np.ndarray | None, str]:
        solver = osqp.OSQP()
        solver.setup(self.P, self.q, self.A, self.l, self.u, verbose=False, eps_abs=1e-5, eps_rel=1e-5,
                     max_iter=4000, polishing=True)
        if warm is not None and warm.size == self.size:
            solver.warm_start(x=warm)
        result = solver.solve(raise_error=False)
        status = str(result.info.status)
        return (np.array(result.x) if status in _SOLVED else None), status


class MpcPlanner(Planner):
    NAME = "mpc"
    PARAMS = PARAMS

    def __init__(self, params):
        super().__init__(params)
        own_param_set(PARAMS, params)  # a bad value is refused now, not at the first tick
        self.reset()

    def reset(self) -> None:
        self._solution: np.ndarray | None = None
        self._previous = np.zeros(3)
        self.last_status = ""  # OSQP's status of the last tick, for telemetry and tests

    def plan(self, t: float, own: AgentView, neighbours: list[AgentView], target: Vec3) -> Vec3:
        values = own_param_set(PARAMS, self.params)  # read each tick: PARAM_SET may change them
        settings = CostSettings.from_params(values)
        problem = MpcProblem(settings, values, own, neighbours, target, self._previous)
        z, self.last_status = problem.solve(self._shifted(problem))
        if z is None:  # no answer from the solver: stay, and start cold next tick
            self._solution, self._previous = None, np.zeros(3)
            return (0.0, 0.0, 0.0)
        self._solution = z
        h = clip_step(settings, z[:problem.dims])
        self._previous = np.array(h)
        return h

    def _shifted(self, problem: MpcProblem) -> np.ndarray | None:
        """The previous solution one step on (its last step repeated), as the warm start."""
        z = self._solution
        if z is None or z.size != problem.size:
            return None
        steps = z[:problem.n * problem.dims].reshape(problem.n, problem.dims)
        slacks = z[problem.n * problem.dims:].reshape(problem.n, problem.k)
        return np.concatenate([np.vstack([steps[1:], steps[-1:]]).ravel(),
                               np.vstack([slacks[1:], slacks[-1:]]).ravel()])
