"""FORMATION: fly in a fleet around a target, planning only from what the vehicle hears (§4.2;
docs/FLEETS.md "FORMATION mode").

PX4 custom mode 15:0 (a main mode PX4 does not use), selectable by a ground station; entered on
arming (selected on the ground, it climbs to FRM_ALT above home first, like GESTURE), or in the
air. The formation flies at FRM_ALT above home.

Each planning step (every FRM_DT s, in the planner loop) it builds what the planner of FRM_PLANNER
(companion/planners/: 0 pso, 1 apf, 2 mpc) needs (companion/planners/base.py):
    own          its own estimate
    neighbours   every quadrotor heard (ctx.contacts, HEARTBEAT type 2) with a position report at most
                 FRM_PEER_TOUT s old; one whose HEARTBEAT system_status is MAV_STATE_EMERGENCY (6) or
                 worse (declared faulty) is faulty: healthy False, delta_j = 0 of (4.35)-(4.37); a
                 peer in a failsafe or without its GCS (CRITICAL) still flies and is still kept clear
    target       a point a ground station set (MAV_CMD_USER_2), else the ground vehicle of system id
                 FRM_TGT_SYSID (0: the lowest ground vehicle, HEARTBEAT type 10, heard), at FRM_ALT
and flies p_di = p_i + h* (4.27) until the next step: a reference at (x + h_x, y + h_y) and the
formation height, held (no velocity or acceleration reference), which the fleet's PD
(companion/control/formation_pd.py, (4.28)) or any controller of the stack flies.

Faulty (4.35)-(4.37): MAV_CMD_USER_3 param1 = 1 from a ground station, or the vehicle itself when it
stays more than FRM_FLT_DZ below the formation height for FRM_FLT_TIME s once there (it cannot hold
its altitude: a motor or battery failing). It lands (LAND) and its HEARTBEAT says
MAV_STATE_EMERGENCY (6) from then on, which the other agents hear and drop it for.

Commands (answered in any mode; docs/mavlink.md):
    MAV_CMD_USER_2 (31011)  p5, p6 (p7 unused): the target point, as DO_REPOSITION gives a position
                            (COMMAND_INT local or global frames, COMMAND_LONG global); p1 = -1: forget
                            it (back to the ground vehicle heard)
    MAV_CMD_USER_3 (31012)  p1 = 1: declared faulty (lands if flying); p1 = 0: the status cleared
"""

from __future__ import annotations

import math
import time

from companion.control.base import Reference
from companion.modes.base import Mode
from companion.params import Param
from companion.planners import PLANNER_NAMES, make_planner, planner_class
from companion.planners.base import AgentView
from companion.quat import heading
from companion.reference import yaw_quaternion
from companion.reports import ACCEPTED, Severity

FORMATION_MAIN = 15  # PX4 custom main mode (PX4 uses 1-11; 12 the tests' examples, 13 THROW, 14 GESTURE)
MAV_CMD_USER_2, MAV_CMD_USER_3 = 31011, 31012
MAV_TYPE_QUADROTOR, MAV_TYPE_GROUND_ROVER = 2, 10
MAV_STATE_EMERGENCY = 6  # a peer at this system_status or worse is faulty (CRITICAL still flies)


MODE_PARAMS = [
    Param("FRM_ALT", 1.5, "m", "formation: height above home the fleet flies at (climbed to first when "
          "entered on the ground)", min=0.3, max=100.0),
    Param("FRM_DT", 0.1, "s", "formation: planning step delta t, a new reference p_i + h* this often",
          min=0.02, max=2.0, thesis="Table 4.3"),
    Param("FRM_PLANNER", 0, "", "formation: the planner, 0 pso (the thesis's), 1 apf, 2 mpc (docs/FLEETS.md)",
          min=0, max=len(PLANNER_NAMES) - 1, integer=True),
    Param("FRM_TGT_SYSID", 0, "", "formation: system id of the ground vehicle that is the target (0: the "
          "lowest ground vehicle heard); a point set by MAV_CMD_USER_2 comes first", min=0, max=255, integer=True),
    Param("FRM_PEER_TOUT", 1.0, "s", "formation: a peer or target whose last position is older than this is "
          "left out of the plan (flight clock)", min=0.05, max=30.0),
    Param("FRM_FLT_DZ", 1.0, "m", "formation: declare itself faulty when this far below the formation height "
          "for FRM_FLT_TIME (0: never)", min=0.0, max=100.0),
    Param("FRM_FLT_TIME", 2.0, "s", "formation: how long below FRM_FLT_DZ before declaring itself faulty",
          min=0.1, max=60.0),
]


def planner_params() -> list:
    """The parameters of every planner this build has (each name once: planners share FRM_* names)."""
    specs: dict[str, Param] = {}
    for name in PLANNER_NAMES:
        try:
            cls = planner_class(name)
        except ImportError:  # a planner not in this build
            continue
        for p in cls.PARAMS:
            specs.setdefault(p.name, p)
    return list(specs.values())


class Formation(Mode):
    NAME = "FORMATION"
    PX4 = (FORMATION_MAIN, 0)
    SELECTABLE = True
    ENTER_ON_ARMING = True
    COMMANDS = (MAV_CMD_USER_2, MAV_CMD_USER_3)
    TELEMETRY = ("FRM_NEIGH", "FRM_DTGT", "FRM_DMIN", "FRM_COST", "FRM_HNORM", "FRM_FAULT", "FRM_PLANUS")
    PARAMS = [*MODE_PARAMS, *planner_params()]

    def __init__(self, ctx):
        super().__init__(ctx)
        self.planner = None
        self.planner_index = None
        self.gcs_target = None  # (x, y) a ground station set
        self.point = None  # the reference point p_i + h* (formation height)
        self.entered = False
        self.values: dict[str, float] = {}

    # -- switching

    def check(self, **args):
        why = self._planner_missing()
        return self.ctx.deny(f"Formation denied: {why}") if why else None

    def _planner_missing(self) -> str | None:
        name = PLANNER_NAMES[int(self.ctx.params["FRM_PLANNER"])]
        try:
            planner_class(name)
        except ImportError:
            return f"planner {name} (FRM_PLANNER) is not in this build"
        return None

    def enter(self, **args):
        ctx = self.ctx
        state = ctx.state
        p = state.p if state is not None else (0.0, 0.0, 0.0)
        ground = ctx.home[2] if ctx.home is not None else p[2]
        self.z_form = ground + ctx.params["FRM_ALT"]
        self.climbing = not ctx.in_air
        self.psi = heading(state.q) if state is not None else 0.0
        ctx.follower.reset(p, state.v if state is not None else (0.0, 0.0, 0.0), ctx.t)
        ctx.yaw.reset(self.psi, ctx.t)
        self.point = (p[0], p[1], self.z_form)
        self.next_plan = -math.inf
        self.low_since = None
        self.at_height = False
        self.entered = True
        if self.planner is not None:
            self.planner.reset()
        self.values = {"FRM_NEIGH": 0, "FRM_DTGT": math.nan, "FRM_DMIN": math.nan, "FRM_COST": math.nan,
                       "FRM_HNORM": 0.0, "FRM_FAULT": int(ctx.faulty is not None), "FRM_PLANUS": 0.0}
        ctx.text(Severity.INFO, "Formation: climbing" if self.climbing else "Formation: flying")
        return ACCEPTED

    def taking_off(self, state) -> bool:
        return self.climbing

    # -- commands

    def command(self, cmd):
        ctx = self.ctx
        if cmd.command == MAV_CMD_USER_3:
            flag = cmd.p[1]
            if flag not in (0.0, 1.0):
                return ctx.deny("Formation fault denied: param1 must be 1 (faulty) or 0 (cleared)")
            if flag == 0.0:
                ctx.declare_faulty(None)
                self.values["FRM_FAULT"] = 0
                return ACCEPTED
            self._faulty("declared by a ground station")
            return ACCEPTED
        if cmd.p[1] == -1.0:
            self.gcs_target = None
            ctx.text(Severity.INFO, "Formation: target is the ground vehicle heard")
            return ACCEPTED
        if cmd.position is None:
            return ctx.deny(f"Formation target denied: {cmd.position_error or 'no position'}")
        x, y, _ = cmd.position
        if x is None or y is None:
            return ctx.deny("Formation target denied: p5 and p6 must give the point")
        self.gcs_target = (x, y)
        ctx.text(Severity.INFO, f"Formation: target set ({x:.1f}, {y:.1f})")
        return ACCEPTED

    def _faulty(self, why: str) -> None:
        ctx = self.ctx
        ctx.declare_faulty(why)
        self.values["FRM_FAULT"] = 1
        if ctx.in_air and ctx.mode != "LAND":
            ctx.switch("LAND")

    # -- the planner loop

    def _planner(self):
        """The planner FRM_PLANNER names (built again when it changes; one missing from this build
        leaves the previous one flying, with a warning)."""
        index = int(self.ctx.params["FRM_PLANNER"])
        if index != self.planner_index:
            why = self._planner_missing()
            if why is None or self.planner is None:
                self.planner = make_planner(PLANNER_NAMES[index], self.ctx.params)
            else:
                self.ctx.text(Severity.WARNING, f"Formation: {why}, keeping {self.planner.NAME}")
            self.planner_index = index
        return self.planner

    def target(self, t: float):
        """The target's horizontal position: the ground station's point, else the ground vehicle heard."""
        if self.gcs_target is not None:
            return self.gcs_target
        contacts = self.ctx.contacts
        wanted = int(self.ctx.params["FRM_TGT_SYSID"])
        if wanted:
            c = contacts.get(wanted)
            candidates = [c] if c is not None else []
        else:
            candidates = sorted((c for c in contacts.known.values() if c.kind == MAV_TYPE_GROUND_ROVER),
                                key=lambda c: c.sysid)
        age = self.ctx.params["FRM_PEER_TOUT"]
        for c in candidates:
            if c.t is not None and t - c.t <= age:
                p = c.position_at(t)
                return (p[0], p[1])
        return None

    def neighbours(self, t: float) -> list[AgentView]:
        age = self.ctx.params["FRM_PEER_TOUT"]
        out = []
        for c in self.ctx.contacts.fresh(t, age):
            if c.kind != MAV_TYPE_QUADROTOR or c.sysid == self.ctx.sysid:
                continue
            healthy = c.status is None or c.status < MAV_STATE_EMERGENCY
            out.append(AgentView(c.sysid, c.position_at(t), c.v or (0.0, 0.0, 0.0), healthy))
        return out

    def plan(self, t):
        ctx = self.ctx
        if ctx.mode != self.NAME or self.climbing or ctx.state is None or t < self.next_plan - 1e-3:
            return
        self.next_plan = t + ctx.params["FRM_DT"]
        state = ctx.state
        own = AgentView(ctx.sysid, tuple(state.p), tuple(state.v), ctx.faulty is None)
        peers = self.neighbours(t)
        target = self.target(t)
        values = self.values
        values["FRM_NEIGH"] = sum(1 for n in peers if n.healthy)
        values["FRM_DMIN"] = min((_dist(own.p, n.p) for n in peers), default=math.nan)
        if target is None:  # nothing to fly around: hold where it is
            values["FRM_DTGT"] = math.nan
            values["FRM_HNORM"] = 0.0
            return
        p_t = (target[0], target[1], self.z_form)
        values["FRM_DTGT"] = math.hypot(state.p[0] - p_t[0], state.p[1] - p_t[1])
        planner = self._planner()
        started = time.perf_counter()  # the plan's own cost, for telemetry only (not a control input)
        h = planner.plan(t, own, peers, p_t)
        values["FRM_PLANUS"] = 1e6 * (time.perf_counter() - started)
        values["FRM_COST"] = float(getattr(planner, "last_cost", math.nan))
        values["FRM_HNORM"] = math.sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2])
        self.point = (state.p[0] + h[0], state.p[1] + h[1], self.z_form)  # (4.27); the mode holds the height

    # -- the position loop

    def run(self, t, state):
        ctx = self.ctx
        if self.climbing:
            if abs(state.p[2] - self.z_form) <= ctx.params["NAV_ACC_RAD_Z"]:
                self.climbing = False
                ctx.text(Severity.INFO, "Formation: at altitude, planning")
                self.point = (state.p[0], state.p[1], self.z_form)
            else:
                return ctx.track(t, self.point)
        if self._self_check(t, state):
            return None  # switched to LAND: it answers this tick
        ctx.follower.reset(state.p, state.v, t)  # so that a mode after this one starts from here
        ctx.yaw.reset(self.psi, t)
        return Reference(self.point, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), yaw_quaternion(self.psi))

    def _self_check(self, t, state) -> bool:
        """The documented self-declared fault: more than FRM_FLT_DZ below the formation height for
        FRM_FLT_TIME s, once it had reached it."""
        prm = self.ctx.params
        dz = prm["FRM_FLT_DZ"]
        below = self.z_form - state.p[2]
        if below <= prm["NAV_ACC_RAD_Z"]:
            self.at_height = True
        if not dz or not self.at_height or below <= dz:
            self.low_since = None
            return False
        if self.low_since is None:
            self.low_since = t
        if t - self.low_since < prm["FRM_FLT_TIME"]:
            return False
        self._faulty(f"{below:.1f} m below the formation height for {prm['FRM_FLT_TIME']:g} s")
        return True

    # -- reports

    def telemetry(self) -> dict[str, float]:
        return dict(self.values) if self.entered else {}


def _dist(a, b) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)
