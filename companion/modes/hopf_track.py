"""HOPF_TRACK: circle a ground vehicle on the Hopf generator of §5.1, then centre and land on it
(docs/thesis.md S8; docs/TRACKING.md "HOPF_TRACK").

PX4 custom mode 16:0 (a main mode PX4 does not use), selectable by a ground station; entered on
arming (selected on the ground: it takes off in its approach) or in the air. The target is the
ground vehicle the TargetTracker follows (ctx.target, companion/target_estimate.py: TGT_*), a
Kalman estimate of what the vehicle hears, updated in the planner loop and predicted to each tick.

Stages (HOPF_STAGE, a STATUSTEXT "Hopf: ..." each):
    0 approach  fly to HOPF_Z0 above the landing point (the experiment's hover 0.5 m above the UGV)
                until within HOPF_JOIN of that point and slower than HOPF_JOIN_V relative to the
                target; the generator then starts from the vehicle's measured offset (docs/thesis.md
                S8 item 5)
    1 circle    lifting and circling (t < T_F1): the limit cycle of radius sqrt(HOPF_MU) at HOPF_H
    2 centre    centred above the target at altitude (T_F1 <= t < T_F2)
    3 land      descending onto the landing point (t >= T_F2); near it the reference sinks below it
                (as LAND's does) so that the landing detector sees the touchdown, then it disarms
    4 landed
The landing point is the target's estimated position raised by HOPF_DECK_Z (a UGV's deck).
Position loop: the generator companion/hopf.py integrated up to each tick (RK4, HOPF_DT sub-steps)
gives p_d, p_d', p_d'' to any controller; `hopf_track` is the thesis's (5.9)-(5.10). Heading
psi_d = 0 (not given by the thesis, [P] of S8). A target lost (TGT_TOUT) holds the vehicle where it
is; heard again, the mode starts over from the approach.

Commands (docs/mavlink.md):
    MAV_CMD_USER_4 (31013)  centre: T_F1 frozen HOPF_DELAY (10 s) ahead (three-stage ending)
    MAV_CMD_USER_5 (31014)  land: while circling, param1 = 0 the two-stage ending (T_F2 = T_F1,
                            HOPF_DELAY ahead), param1 = 1 the three-stage one (centre HOPF_DELAY
                            ahead, land HOPF_DELAY later); after a centre: T_F2 frozen HOPF_DELAY ahead
"""

from __future__ import annotations

import math

from companion import hopf
from companion.control.base import Reference
from companion.hopf import STAGE_CENTRE, STAGE_CIRCLE, STAGE_LAND, HopfGenerator
from companion.modes.base import Mode
from companion.params import Param
from companion.quat import heading
from companion.reports import ACCEPTED, Severity

HOPF_MAIN = 16  # PX4 custom main mode (PX4 uses 1-11; 12 the tests' examples, 13-15 THROW, GESTURE, FORMATION)
MAV_CMD_USER_4, MAV_CMD_USER_5 = 31013, 31014
STAGE_APPROACH, STAGE_LANDED = 0, 4
STAGE_TEXT = {STAGE_APPROACH: "approaching the target", STAGE_CIRCLE: "lifting and circling",
              STAGE_CENTRE: "centring at altitude", STAGE_LAND: "landing on the target", STAGE_LANDED: "landed"}

MODE_PARAMS = [
    Param("HOPF_Z0", 0.5, "m", "Hopf: height above the landing point the approach hovers at before the "
          "generator starts (the experiment's 50 cm)", min=0.1, max=50.0, thesis="§5.1.5"),
    Param("HOPF_JOIN", 0.15, "m", "Hopf: the generator starts once the vehicle is this close to the point "
          "HOPF_Z0 above the landing point", min=0.02, max=1.0),
    Param("HOPF_JOIN_V", 0.2, "m/s", "Hopf: ... and moves slower than this relative to the target (stabilised "
          "above it, as the experiment's start)", min=0.02, max=2.0),
    Param("HOPF_DECK_Z", 0.0, "m", "Hopf: the landing point above the target's reported position (a UGV's deck "
          "top; 0: where it reports)", min=0.0, max=5.0),
    Param("HOPF_TD_DZ", 0.3, "m", "Hopf: landing, the reference stays this high above the landing point until "
          "the vehicle is within HOPF_TD_R of the target, then sinks at NAV_LAND_SPEED (an addition)", min=0.05,
          max=2.0),
    Param("HOPF_TD_R", 0.05, "m", "Hopf: landing, horizontal distance to the target below which the final sink "
          "begins", min=0.01, max=1.0),
]


class HopfTrack(Mode):
    NAME = "HOPF_TRACK"
    DENIED = "Hopf"
    PX4 = (HOPF_MAIN, 0)
    SELECTABLE = True
    ENTER_ON_ARMING = True
    COMMANDS = (MAV_CMD_USER_4, MAV_CMD_USER_5)
    TELEMETRY = ("HOPF_STAGE", "HOPF_R", "HOPF_TF1", "HOPF_TF2", "TGT_SIGMA")
    PARAMS = [*hopf.PARAMS, *MODE_PARAMS]

    def __init__(self, ctx):
        super().__init__(ctx)
        self.generator = HopfGenerator(ctx.params)
        self.estimate = None
        self.estimate_t = 0.0
        self.stage = STAGE_APPROACH
        self.entered = False
        self.timeline: dict[int, float] = {}  # stage -> flight time it began
        self.values: dict[str, float] = {}

    # -- switching

    def enter(self, **args):
        ctx = self.ctx
        state = ctx.state
        p = tuple(state.p) if state is not None else (0.0, 0.0, 0.0)
        ctx.follower.reset(p, state.v if state is not None else (0.0, 0.0, 0.0), ctx.t)
        ctx.yaw.reset(heading(state.q) if state is not None else 0.0, ctx.t)
        self.generator = HopfGenerator(ctx.params)
        self.hold_point = p
        self.sink_from = None
        self.lost = False
        self.timeline = {}
        self.entered = True
        self.values = {"HOPF_STAGE": STAGE_APPROACH, "HOPF_R": math.nan, "HOPF_TF1": math.nan,
                       "HOPF_TF2": math.nan, "TGT_SIGMA": math.nan}
        self._to_stage(STAGE_APPROACH, ctx.t)
        self._update_estimate(ctx.t)
        return ACCEPTED

    def taking_off(self, state) -> bool:
        return self.stage == STAGE_APPROACH and not self.ctx.in_air

    def is_landing(self) -> bool:
        return self.stage == STAGE_LAND and self.sink_from is not None  # the detector judges only the sink

    def on_touchdown(self, t: float) -> None:
        self._to_stage(STAGE_LANDED, t)

    def _to_stage(self, stage: int, t: float) -> None:
        self.stage = stage
        self.timeline.setdefault(stage, t)
        self.values["HOPF_STAGE"] = stage
        self.ctx.text(Severity.INFO, f"Hopf: {STAGE_TEXT[stage]}")

    # -- commands

    def command(self, cmd):
        ctx = self.ctx
        if ctx.mode != self.NAME:
            return ctx.deny(f"Hopf denied: not in {self.NAME}")
        gen, t = self.generator, ctx.t
        if cmd.command == MAV_CMD_USER_4:
            if self.stage != STAGE_CIRCLE or not gen.centre(t):
                return ctx.deny("Hopf centre denied: only while circling, once")
            ctx.text(Severity.INFO, f"Hopf: centring at T_F1 = {gen.t_f1:.1f} s")
            return ACCEPTED
        three = cmd.p[1]
        if not (math.isnan(three) or three in (0.0, 1.0)):
            return ctx.deny("Hopf land denied: param1 must be 0 (two-stage) or 1 (three-stage)")
        if self.stage not in (STAGE_CIRCLE, STAGE_CENTRE) or not gen.land(t, three_stage=three == 1.0):
            return ctx.deny("Hopf land denied: only while circling or centring, once")
        ctx.text(Severity.INFO, f"Hopf: landing at T_F2 = {gen.t_f2:.1f} s")
        return ACCEPTED

    # -- the planner loop

    def plan(self, t):
        if self.ctx.mode == self.NAME:
            self._update_estimate(t)

    def _update_estimate(self, t: float) -> None:
        ctx = self.ctx
        self.estimate = ctx.target.update(t, ctx.contacts)
        self.estimate_t = t
        self.values["TGT_SIGMA"] = self.estimate.sigma_p if self.estimate is not None else math.nan

    def landing_point(self, t: float):
        """(p_g, v_g) at flight time t: the estimate carried forward, raised by HOPF_DECK_Z; None: no target."""
        est = self.estimate
        if est is None:
            return None
        dt = t - self.estimate_t
        deck = self.ctx.params["HOPF_DECK_Z"]
        p = (est.p[0] + est.v[0] * dt, est.p[1] + est.v[1] * dt, est.p[2] + est.v[2] * dt + deck)
        return p, est.v

    # -- the position loop

    def run(self, t, state):
        ctx = self.ctx
        if self.stage == STAGE_LANDED:
            return ctx.idle(t, state)
        target = self.landing_point(t)
        if target is None:
            return self._lost(t, state)
        if self.lost:  # heard again: start over from the approach
            self.lost = False
            self.generator = HopfGenerator(ctx.params)
            self._to_stage(STAGE_APPROACH, t)
        p_g, v_g = target
        self.values["HOPF_R"] = math.hypot(state.p[0] - p_g[0], state.p[1] - p_g[1])
        if self.stage == STAGE_APPROACH:
            return self._approach(t, state, p_g, v_g)
        gen = self.generator
        dt = t - gen.t
        if dt > 0.0:
            p_at_step = tuple(p + v * (gen.t - t) for p, v in zip(p_g, v_g))
            gen.step(dt, p_at_step, v_g)
        self.values["HOPF_TF1"], self.values["HOPF_TF2"] = gen.t_f1, gen.t_f2
        stage = gen.stage(t)
        if stage != self.stage:
            self._to_stage(stage, t)
        p_d, v_d, a_d = gen.p, gen.v, gen.a
        if stage == STAGE_LAND:
            p_d, v_d, a_d = self._touchdown(t, state, p_g, p_d, v_d, a_d)
        ctx.follower.reset(state.p, state.v, t)  # a mode after this one starts from here
        q_yaw = ctx.yaw.step(t, 0.0, math.radians(ctx.params["NAV_YAW_RATE"]), math.radians(ctx.params["NAV_YAW_ACC"]))
        return Reference(p_d, v_d, a_d, q_yaw)

    def _approach(self, t, state, p_g, v_g):
        ctx = self.ctx
        prm = ctx.params
        point = (p_g[0], p_g[1], p_g[2] + prm["HOPF_Z0"])
        ref = ctx.track(t, point, yaw=0.0)
        # no acceleration feed-forward: the follower's acceleration is bang-bang about a target point that
        # jitters with the estimate (report noise), and fed forward it shakes the attitude into saturation
        ref.a = (0.0, 0.0, 0.0)
        gap = math.dist(state.p, point)
        slip = math.dist(state.v, v_g)
        if gap <= prm["HOPF_JOIN"] and slip <= prm["HOPF_JOIN_V"]:
            self.generator.start(t, tuple(state.p), tuple(state.v), p_g, v_g)
            self._to_stage(STAGE_CIRCLE, t)
        return ref

    def _touchdown(self, t, state, p_g, p_d, v_d, a_d):
        """The last centimetres of the landing (an addition: the thesis's generator reaches the landing
        point only asymptotically, and its z overshoot, 16 % with (5.11), would put the vehicle down
        before it is centred in the two-stage ending). The reference stays HOPF_TD_DZ above the landing
        point until the vehicle is within HOPF_TD_R of the target horizontally; then the vertical
        reference sinks below it at NAV_LAND_SPEED, as LAND's does, so that the landing detector sees
        the touchdown. The horizontal reference stays the generator's, on the moving target."""
        prm = self.ctx.params
        floor = p_g[2] + prm["HOPF_TD_DZ"]
        if self.sink_from is None:
            if self.values["HOPF_R"] > prm["HOPF_TD_R"] or state.p[2] > floor + prm["NAV_ACC_RAD_Z"]:
                if p_d[2] >= floor:
                    return p_d, v_d, a_d
                return (p_d[0], p_d[1], floor), (v_d[0], v_d[1], 0.0), (a_d[0], a_d[1], 0.0)
            self.sink_from = (t, min(p_d[2], floor))
            self.ctx.detector.restart()
        self.ctx.detector.landing_on(self.estimate.v)  # judged relative to the moving deck
        speed = prm["NAV_LAND_SPEED"]
        t0, z0 = self.sink_from
        z = max(z0 - speed * (t - t0), p_g[2] - 1.0)
        return (p_d[0], p_d[1], z), (v_d[0], v_d[1], -speed if z > p_g[2] - 1.0 else 0.0), (a_d[0], a_d[1], 0.0)

    def _lost(self, t, state):
        ctx = self.ctx
        if not self.lost:
            self.lost = True
            self.hold_point = ctx.stopping_point()
            ctx.text(Severity.WARNING, "Hopf: no target heard, holding" if self.generator.t == 0.0 and
                     self.stage == STAGE_APPROACH else "Hopf: target lost, holding")
        return ctx.track(t, self.hold_point)

    # -- reports

    def telemetry(self) -> dict[str, float]:
        return dict(self.values) if self.entered else {}
