"""A small planner for the FORMATION tests (not a product planner): the thesis's cost (4.30)-(4.31)
with its absolute values, minimised by random search in the ball ||h|| <= 0.4 m (h = 0 included),
the dead-band Lambda_i(0) < 0.1 -> h* = 0. The distances: d_ip = 2 m, d_ij of a regular polygon of
the agents heard."""

from __future__ import annotations

import math

import numpy as np

from companion.planners.base import Planner

RHO, SIGMA, C, LAMBDA_MIN, H_NORM, D_TGT = 5.0, 0.4, 0.5, 0.1, 0.4, 2.0


class SearchPlanner(Planner):
    NAME = "pso"
    PARAMS = []

    def reset(self):
        self.rng = None
        self.last_cost = math.nan

    def __init__(self, params):
        super().__init__(params)
        self.reset()

    def plan(self, t, own, neighbours, target):
        if self.rng is None:
            self.rng = np.random.default_rng(own.sysid)
        n = 1 + len(neighbours)
        d_ij = 2.0 * D_TGT * math.sin(math.pi / n) if n > 1 else 0.0
        p = np.array(own.p)
        peers = [(np.array(j.p), 1.0 + math.exp((C - math.dist(own.p, j.p)) / SIGMA)) for j in neighbours if j.healthy]
        tgt = np.array(target)

        def cost(h):  # (P, 3) -> (P,)
            q = p + h
            out = RHO * np.abs(np.linalg.norm(tgt - q, axis=1) - D_TGT)
            for pj, a in peers:
                out += a * np.abs(np.linalg.norm(pj - q, axis=1) - d_ij)
            return out

        zero = cost(np.zeros((1, 3)))[0]
        if zero < LAMBDA_MIN:
            self.last_cost = zero
            return (0.0, 0.0, 0.0)
        h = self.rng.uniform(-H_NORM, H_NORM, (400, 3))
        h[:, 2] = 0.0
        h = h[np.linalg.norm(h, axis=1) <= H_NORM]
        h[0] = 0.0
        costs = cost(h)
        best = int(np.argmin(costs))
        self.last_cost = float(costs[best])
        return tuple(float(x) for x in h[best])
