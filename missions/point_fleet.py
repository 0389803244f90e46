"""A small point-mass fleet behind the planner interface (pure: no I/O, no clock; time is counted).

    trace = fly_point_fleet(planners, starts, target, PointFleetSettings())

Each agent is a point mass flown by the corrected local law (4.28) per unit mass, in the plane of
the formation height: a = K_p h* − K_d v (docs/thesis.md S6 item 1), integrated by semi-implicit
Euler in `substeps` steps of each planning period. Every period each agent plans from the others'
true positions and velocities (a perfect peer link) and holds its h* until the next one. It is
the quick harness of the planner tests and of the §4.2.3 study when the full vehicles are not
wanted; the same planners fly the FORMATION mode.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.planners.base import AgentView, Planner


@dataclass(frozen=True, slots=True)
class PointFleetSettings:
    plan_dt: float = 0.1  # s, the planning period δt (Table 4.3)
    substeps: int = 10  # integration steps per planning period
    kp: float = 6.0  # 1/s², K_pt / m of (4.28)
    kd: float = 3.0  # 1/s, K_dt / m of (4.28)
    duration: float = 40.0  # s


@dataclass(frozen=True, slots=True)
class FleetTrace:
    t: np.ndarray  # (T,) s, at each planning tick
    p: np.ndarray  # (T, n, 3) positions at each tick
    h: np.ndarray  # (T, n, 3) the h* each agent planned at that tick
    target: np.ndarray  # (3,)


def fly_point_fleet(planners: list[Planner], starts, target, settings: PointFleetSettings = PointFleetSettings(),
                    sysids: list[int] | None = None) -> FleetTrace:
    p = np.array(starts, dtype=float)
    n = len(planners)
    if p.shape != (n, 3):
        raise ValueError(f"point fleet: {n} planners need starts of shape ({n}, 3), got {p.shape}")
    ids = sysids or list(range(1, n + 1))
    v = np.zeros_like(p)
    goal = tuple(float(c) for c in target)
    ticks = int(round(settings.duration / settings.plan_dt)) + 1
    times, positions, steps = np.arange(ticks) * settings.plan_dt, np.empty((ticks, n, 3)), np.empty((ticks, n, 3))
    dt = settings.plan_dt / settings.substeps
    for tick, t in enumerate(times):
        views = [AgentView(ids[i], tuple(p[i]), tuple(v[i])) for i in range(n)]
        h = np.array([planners[i].plan(float(t), views[i], views[:i] + views[i + 1:], goal) for i in range(n)])
        positions[tick], steps[tick] = p, h
        for _ in range(settings.substeps):
            v += dt * (settings.kp * h - settings.kd * v)
            p += dt * v
            h = h - dt * v  # the reference p_i + h* stays put while the agent moves towards it
    return FleetTrace(times, positions, steps, np.array(goal))
