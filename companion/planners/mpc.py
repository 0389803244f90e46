"""Baseline: a small linear MPC solved by OSQP (docs/FLEETS.md "Baselines"; the thesis names MPC,
§4.2.3, and gives no formulation, so this one is ours). Pure: no clock, no I/O.

    planner = MpcPlanner(params)
    h = planner.plan(t, own, neighbours, target)

Model: agent i as a point that the local controller moves by h_k each planning step,
p_{k+1} = p_k + h_k, k = 0..N−1 (N = FMPC_HORIZON); the neighbours keep their heard velocity,
q_j(k) = q_j + k Δt v_j (Δt = FMPC_DT; FMPC_PREDICT 0 holds them still). The formation terms of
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
(clip_step), is h*. The solver starts warm from the previous solution shifted by one step, and is
set up once per problem shape (QpSolver) and updated in place.
"""

from __future__ import annotations

import math

import numpy as np

from companion.params import Param
from companion.planners.base import AgentView, Planner, Vec3
from companion.planners.fleet_cost import FLEET_COST_PARAMS, CostSettings, clip_step, formation_terms
from companion.planners.live_params import LiveParams

MPC_PARAMS = [
    Param("FMPC_HORIZON", 10, "", "N: planning steps in the horizon", min=1, max=50, integer=True),
    Param("FMPC_DT", 0.1, "s", "Δt of one model step, the planning period (FRM_DT)", min=0.01, max=5.0),
    Param("FMPC_R", 0.05, "1/m^2", "r: weight of each step's length ‖h_k‖²", min=0.0, max=1000.0),
    Param("FMPC_S", 0.5, "1/m^2", "s: weight of each change of step ‖h_k − h_k−1‖²", min=0.0, max=1000.0),
    Param("FMPC_SLACK", 1000.0, "1/m^2", "M: weight of the safety constraints' slack (soft constraints)",
          min=1.0, max=1e8),
    Param("FMPC_PREDICT", 1, "", "1: neighbours move on at their heard velocity over the horizon; 0: held still",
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
        n, dims = values["FMPC_HORIZON"], settings.dims
        dt = values["FMPC_DT"] if values["FMPC_PREDICT"] else 0.0
        healthy = [j for j in range(len(terms.members)) if terms.delta[j] > 0.0]
        self.n, self.dims, self.k = n, dims, len(healthy)
        steps, self.size = n * dims, n * dims + n * len(healthy)
        ahead = np.tril(np.ones((n, n)))  # row k−1: p_k − p_0 = Σ_{m<k} h_m
        horizon = np.arange(1, n + 1, dtype=float)
        # residual blocks (rows over the step variables, offsets, weight): Σ weight (rows z + offset)²
        blocks = []
        d_t, g_t = _gradient(terms.p, terms.target)
        blocks.append((np.kron(ahead, g_t[None, :]), np.full(n, d_t - terms.d_target), settings.rho))
        safety_rows, safety_lower = [], []
        for j in healthy:
            d_j, g_j = _gradient(terms.p, terms.points[j])
            drift = float(g_j @ np.asarray(terms.members[j].v[:dims], dtype=float)) * dt
            rows = np.kron(ahead, g_j[None, :])
            blocks.append((rows, d_j - terms.d_agents - horizon * drift, terms.weight_now[j]))
            safety_rows.append(rows)
            safety_lower.append(settings.safety - d_j + horizon * drift)
        blocks.append((np.eye(steps), np.zeros(steps), values["FMPC_R"]))
        change = np.kron(np.eye(n) - np.eye(n, k=-1), np.eye(dims))
        start = np.zeros(steps)
        start[:dims] = -np.asarray(previous[:dims], dtype=float)  # h_0 − h_{−1}
        blocks.append((change, start, values["FMPC_S"]))
        hessian, linear = np.zeros((self.size, self.size)), np.zeros(self.size)
        for rows, offset, weight in blocks:
            hessian[:steps, :steps] += 2.0 * weight * rows.T @ rows
            linear[:steps] += 2.0 * weight * rows.T @ offset
        slacks = slice(steps, self.size)
        hessian[slacks, slacks] += 2.0 * values["FMPC_SLACK"] * np.eye(self.size - steps)
        # constraints: the box, the octagon, safety (+ its slack, slot j of step k at k·K + j), slack >= 0
        octagon = np.zeros((8, dims))
        octagon[:, :2] = _OCTAGON
        blocks_a = [np.hstack([np.eye(steps), np.zeros((steps, self.size - steps))]),
                    np.hstack([np.kron(np.eye(n), octagon), np.zeros((8 * n, self.size - steps))])]
        lower = [np.full(steps, settings.h_min), np.full(8 * n, -np.inf)]
        upper = [np.full(steps, settings.h_max), np.full(8 * n, settings.h_norm)]
        for slot, (rows, low) in enumerate(zip(safety_rows, safety_lower)):
            slack = np.zeros((n, self.size - steps))
            slack[np.arange(n), np.arange(n) * self.k + slot] = 1.0
            blocks_a.append(np.hstack([rows, slack]))
            lower.append(low), upper.append(np.full(n, np.inf))
        blocks_a.append(np.hstack([np.zeros((self.size - steps, steps)), np.eye(self.size - steps)]))
        lower.append(np.zeros(self.size - steps)), upper.append(np.full(self.size - steps, np.inf))
        self.P = np.triu(hessian)  # dense: the solver keeps one sparsity pattern per shape
        self.q = linear
        self.A = np.vstack(blocks_a)
        self.l, self.u = np.concatenate(lower), np.concatenate(upper)

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.n, self.dims, self.k)


def _pattern(dense: np.ndarray) -> tuple["scipy.sparse.csc_matrix", np.ndarray, np.ndarray]:
    """The matrix in CSC, and the (row, col) of its data in order."""
    import scipy.sparse  # here, not at the top: it costs every process's start ~0.4 s, and only MPC needs it
    matrix = scipy.sparse.csc_matrix(dense)
    coo = matrix.tocoo()
    return matrix, coo.row, coo.col


class QpSolver:
    """OSQP set up once per problem shape (N, D, K) and parameter values, then updated in place every
    tick: in OSQP's Python interface a new setup costs far more than the solve. Its sparsity pattern
    is the structural one (every entry the shape can make non-zero, from `structure`), so an entry
    that happens to be zero on one tick is simply a stored zero."""

    SETTINGS = dict(verbose=False, eps_abs=1e-5, eps_rel=1e-5, max_iter=4000, polishing=True)

    def __init__(self, shape: tuple[int, int, int], template: MpcProblem):
        self.shape = shape
        p, self._p_rows, self._p_cols = _pattern(template.P)
        a, self._a_rows, self._a_cols = _pattern(template.A)
        import osqp  # with scipy.sparse (above): loaded by the first MPC planner only
        self.solver = osqp.OSQP()
        self.solver.setup(p, template.q, a, template.l, template.u, **self.SETTINGS)

    def solve(self, problem: MpcProblem, warm: np.ndarray | None) -> tuple[np.ndarray | None, str]:
        self.solver.update(q=problem.q, l=problem.l, u=problem.u, Px=problem.P[self._p_rows, self._p_cols],
                           Ax=problem.A[self._a_rows, self._a_cols])
        if warm is not None and warm.size == problem.size:
            self.solver.warm_start(x=warm)
        result = self.solver.solve(raise_error=False)
        status = str(result.info.status)
        return (np.array(result.x) if status in _SOLVED else None), status


def structure(settings: CostSettings, values, shape: tuple[int, int, int]) -> MpcProblem:
    """A problem of this shape whose matrices are non-zero wherever the shape allows (target and
    neighbours off every axis, the neighbours moving), so that its pattern holds every tick's."""
    n, dims, k = shape
    slant = np.array([0.3, 0.4, 0.5])
    others = [AgentView(j + 1, tuple(slant * (j + 2)), tuple(slant)) for j in range(k)]
    return MpcProblem(settings, {**values, "FMPC_PREDICT": 1}, AgentView(0, (0.0, 0.0, 0.0)), others,
                      tuple(-5.0 * slant), np.ones(3))


class MpcPlanner(Planner):
    NAME = "mpc"
    PARAMS = PARAMS

    def __init__(self, params):
        super().__init__(params)
        self.live = LiveParams(PARAMS, params)  # a bad value is refused now, not at the first tick
        self.reset()

    def reset(self) -> None:
        self._solver: QpSolver | None = None
        self._solver_values: dict = {}
        self._solution: np.ndarray | None = None
        self._previous = np.zeros(3)
        self.last_status = ""  # OSQP's status of the last tick, for telemetry and tests

    def plan(self, t: float, own: AgentView, neighbours: list[AgentView], target: Vec3) -> Vec3:
        values = self.live.current()  # PARAM_SET may have changed them since the last tick
        settings = CostSettings.from_params(values)
        problem = MpcProblem(settings, values, own, neighbours, target, self._previous)
        if self._solver is None or self._solver.shape != problem.shape or self._solver_values != values.values:
            self._solver = QpSolver(problem.shape, structure(settings, values.values, problem.shape))
            self._solver_values = dict(values.values)
        z, self.last_status = self._solver.solve(problem, self._shifted(problem))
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
