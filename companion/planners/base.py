"""The contract every fleet planner meets (§4.2; pure: no I/O, no clock: time arrives as t).

    planner = SomePlanner(params)                       # params: the vehicle's ParamSet or a dict
    h = planner.plan(t, own, neighbours, target)         # -> Vec3, the displacement h_i* (m)

Each planning tick (every FRM_DT s, the planner loop) the FORMATION mode hands the planner what
the drone knows, in the local thesis frame (x north, y west, z up; m, m/s):
    own          AgentView of this drone (its own estimate)
    neighbours   AgentView of every other drone heard recently (healthy or not: `healthy`
                 False is δ_j = 0 of (4.35)-(4.37), and its terms leave the cost)
    target       the target's position p_T (a ground vehicle heard, or a point a GCS set)
and flies the reference p_di = p_i + h (4.27), (4.33) until the next tick. A planner keeps its own
state between calls (an MPC's warm start, a PSO's generator seeded from the parameters), and
`reset()` forgets it (the mode was entered again).

Each planner lists its parameters in PARAMS (companion/params.py Param), so the MAVLink PARAM
protocol and scenario files reach them by name.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class AgentView:
    sysid: int
    p: Vec3
    v: Vec3 = (0.0, 0.0, 0.0)
    healthy: bool = True


class Planner:
    NAME: ClassVar[str] = ""
    PARAMS: ClassVar[list] = []

    def __init__(self, params):
        self.params = params

    def plan(self, t: float, own: AgentView, neighbours: list[AgentView], target: Vec3) -> Vec3:
        raise NotImplementedError

    def reset(self) -> None:
        pass
