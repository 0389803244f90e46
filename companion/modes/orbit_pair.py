"""ORBIT_PAIR: circle a ground target with the other drones, coordinated, front locked on the
target (§5.2; docs/TRACKING.md "ORBIT_PAIR").

PX4 custom mode 17:0, selectable by a ground station; entered on arming (selected on the ground,
it climbs to ORB_ALT above home first, as FORMATION does), or in the air.

Each planning step (every ORB_DT s, the planner loop) it plans only from what the vehicle hears:
    own      its own estimate
    peers    every quadrotor heard (HEARTBEAT type 2) with a position at most ORB_PEER_TOUT s old
    target   the tracked ground target's estimate (ctx.target, companion/target_estimate.py: TGT_SYSID,
             the Kalman filter's position and velocity predicted to the plan's time)
and takes the step h_i* of companion/planners/orbit_planner.py ((5.16)-(5.20)); the reference is
p_di = [p_i + h_i*, z_d] (5.21), z_d = ORB_ALT above home, held until the next step, with no
velocity reference ((5.24) has none: docs/thesis.md S9 item 5; ORB_VFF 1 adds h*/ORB_DT as an
addition). The yaw reference turns the front (body x, the camera) to the target, (5.22)-(5.23)
by `reference.yaw_look_at` (canonical; ORB_YAW_LIT 1 the printed (5.23), which turns it away:
docs/thesis.md S9 item 4), recomputed every position-loop tick from where the vehicle is.

The thesis flies this with its bounded law (5.24)-(5.26): the `bounded` controller (companion/control/
bounded.py) is exactly that law for this reference (e_p = [−h*, p_z − z_d], e_v = ṗ, q_e = q_z* ⊗ q_t*
⊗ q); any controller of the stack flies it as well.

Telemetry: ORB_DTGT distance to the target (m), ORB_DPEER to the nearest peer (m), ORB_PHASE the
angle about the target to the nearest neighbour on the circle (deg; 180 for a pair opposite each
other), ORB_BEAR the angle between the front and the bearing to the target (deg), ORB_TURN the rate
it turns about the target (rad/s, > 0 clockwise seen from above, as ORB_OMEGA > 0 asks), ORB_WSTEP
the step ω_i of (5.18) this plan took (m; ORB_OMEGA while in formation, less when it is off),
ORB_NEIGH the peers heard, ORB_COST Λ_i at h*.
"""

from __future__ import annotations

import math

from companion.control.base import Reference
from companion.modes.base import Mode
from companion.params import Param
from companion.planners.orbit_cost import bearing
from companion.planners.orbit_planner import PARAMS as PLANNER_PARAMS, OrbitPlanner
from companion.quat import heading
from companion.reference import yaw_look_at, yaw_quaternion
from companion.reports import ACCEPTED, Severity

ORBIT_PAIR_MAIN = 17  # PX4 custom main mode (13 THROW, 14 GESTURE, 15 FORMATION, 16 HOPF_TRACK)
MAV_TYPE_QUADROTOR = 2

MODE_PARAMS = [
    Param("ORB_ALT", 1.0, "m", "orbit: height z_d above home the drones circle at (5.21) (climbed to first when "
          "entered on the ground; not given in §5.2)", min=0.3, max=100.0),
    Param("ORB_PEER_TOUT", 1.0, "s", "orbit: a peer whose last position is older than this is left out of the "
          "plan (flight clock; the target's filter has TGT_TOUT)", min=0.05, max=30.0),
    Param("ORB_YAW_LIT", 0, "", "orbit: 1: the yaw of (5.23) as printed, which turns the front away from the "
          "target (docs/thesis.md S9 item 4); 0: front to the target", min=0, max=1, integer=True),
    Param("ORB_VFF", 0, "", "orbit: 1: addition, the velocity reference h*/ORB_DT; 0: none, as (5.24) "
          "(docs/thesis.md S9 item 5)", min=0, max=1, integer=True),
]


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class OrbitPair(Mode):
    NAME = "ORBIT_PAIR"
    PX4 = (ORBIT_PAIR_MAIN, 0)
    SELECTABLE = True
    ENTER_ON_ARMING = True
    TELEMETRY = ("ORB_DTGT", "ORB_DPEER", "ORB_PHASE", "ORB_BEAR", "ORB_TURN", "ORB_WSTEP", "ORB_NEIGH",
                 "ORB_COST")
    PARAMS = [*MODE_PARAMS, *PLANNER_PARAMS]

    def __init__(self, ctx):
        super().__init__(ctx)
        self.planner = OrbitPlanner(ctx.params)
        self.entered = False
        self.values: dict[str, float] = {}

    def enter(self, **args):
        ctx = self.ctx
        state = ctx.state
        p = state.p if state is not None else (0.0, 0.0, 0.0)
        ground = ctx.home[2] if ctx.home is not None else p[2]
        self.z_d = ground + ctx.params["ORB_ALT"]
        self.climbing = not ctx.in_air
        self.psi = heading(state.q) if state is not None else 0.0
        self.q_yaw = yaw_quaternion(self.psi)
        ctx.follower.reset(p, state.v if state is not None else (0.0, 0.0, 0.0), ctx.t)
        ctx.yaw.reset(self.psi, ctx.t)
        self.point = (p[0], p[1], self.z_d)
        self.velocity = (0.0, 0.0, 0.0)
        self.target_point = None  # (x, y, vx, vy, t) of the last plan
        self.next_plan = -math.inf
        self.entered = True
        self.planner.reset()
        ctx.target.reset()
        self.values = {name: math.nan for name in self.TELEMETRY}
        self.values["ORB_NEIGH"] = 0
        ctx.text(Severity.INFO, "Orbit pair: climbing" if self.climbing else "Orbit pair: planning")
        return ACCEPTED

    def taking_off(self, state) -> bool:
        return self.climbing

    # -- what it hears

    def target(self, t: float):
        """(x, y, vx, vy) of the tracked target's estimate at t, or None (none heard, or lost)."""
        estimate = self.ctx.target.update(t, self.ctx.contacts)
        if estimate is None:
            return None
        return (estimate.p[0], estimate.p[1], estimate.v[0], estimate.v[1])

    def peers(self, t: float) -> list:
        age = self.ctx.params["ORB_PEER_TOUT"]
        return [c.position_at(t) for c in self.ctx.contacts.fresh(t, age)
                if c.kind == MAV_TYPE_QUADROTOR and c.sysid != self.ctx.sysid]

    # -- the planner loop

    def plan(self, t):
        ctx = self.ctx
        if ctx.mode != self.NAME or self.climbing or ctx.state is None or t < self.next_plan - 1e-3:
            return
        dt = ctx.params["ORB_DT"]
        self.next_plan = t + dt
        state = ctx.state
        target, peers = self.target(t), self.peers(t)
        values = self.values
        values["ORB_NEIGH"] = len(peers)
        values["ORB_DPEER"] = min((math.dist(state.p[:2], q[:2]) for q in peers), default=math.nan)
        if target is None:  # nothing to circle: hold where it is
            self.target_point, self.velocity = None, (0.0, 0.0, 0.0)
            values["ORB_DTGT"] = math.nan
            return
        self.target_point = (*target, t)
        step = self.planner.plan(ctx.sysid, state.p, peers, target)
        h = step.h
        self.point = (state.p[0] + h[0], state.p[1] + h[1], self.z_d)  # (5.21)
        self.velocity = (h[0] / dt, h[1] / dt, 0.0) if ctx.params["ORB_VFF"] else (0.0, 0.0, 0.0)
        values["ORB_COST"] = step.cost
        values["ORB_WSTEP"] = step.terms.omega
        values["ORB_DTGT"] = step.terms.distance_target
        here = bearing(target, state.p)
        gaps = [abs(_wrap(bearing(target, q) - here)) for q in peers]
        values["ORB_PHASE"] = math.degrees(min(gaps)) if gaps else math.nan
        rx, ry = state.p[0] - target[0], state.p[1] - target[1]
        wx, wy = state.v[0] - target[2], state.v[1] - target[3]
        r2 = rx * rx + ry * ry
        values["ORB_TURN"] = -(rx * wy - ry * wx) / r2 if r2 > 1e-6 else math.nan  # clockwise > 0

    # -- the position loop

    def _target_now(self, t: float):
        """The planned target carried forward to t (the position loop runs faster than the plan)."""
        x, y, vx, vy, t0 = self.target_point
        return (x + vx * (t - t0), y + vy * (t - t0), 0.0)

    def run(self, t, state):
        ctx = self.ctx
        if self.climbing:
            if abs(state.p[2] - self.z_d) <= ctx.params["NAV_ACC_RAD_Z"]:
                self.climbing = False
                ctx.text(Severity.INFO, "Orbit pair: at altitude, planning")
                self.point = (state.p[0], state.p[1], self.z_d)
            else:
                return ctx.track(t, self.point)
        if self.target_point is not None:  # (5.22)-(5.23): the front to the target
            target = self._target_now(t)
            self.q_yaw = yaw_look_at(state.p, target, self.q_yaw, literal=bool(ctx.params["ORB_YAW_LIT"]))
            front = heading(state.q)
            self.values["ORB_BEAR"] = abs(math.degrees(_wrap(front - bearing(state.p, target))))
        self.psi = heading(self.q_yaw)
        ctx.follower.reset(state.p, state.v, t)  # so that a mode after this one starts from here
        ctx.yaw.reset(self.psi, t)
        return Reference(self.point, self.velocity, (0.0, 0.0, 0.0), self.q_yaw)

    # -- reports

    def telemetry(self) -> dict[str, float]:
        return dict(self.values) if self.entered else {}
