"""Three small flight modes that show what the mode contract (companion/modes/base.py) carries for
the thesis's modes to come; docs/modes.md quotes them, tests/test_mode_plugins.py flies them.
They are examples, not product modes: they live in the tests and are registered only there.

    GatedHover      (a) its own attitude law and a motor gate for each attitude-loop tick
    FollowNearest   (b) work in the planner loop (LOOP_PLAN_HZ) from the systems the vehicle hears
    StickVelocity   (c) an input stream with its own timeout parameter
"""

from __future__ import annotations

from companion.control.base import ControlOutput
from companion.modes.base import AttitudeOverride, Mode
from companion.params import Param
from companion.quat import conj, heading, mul, qlog
from companion.reference import yaw_quaternion
from companion.reports import ACCEPTED, Severity


class GatedHover(Mode):
    """Hold where it is with a law of its own: level attitude by a PD on the tilt, hover thrust
    corrected by a PD on the height, and the motors ramped in over GH_RAMP_S (as a toss launch
    starts its motors)."""
    NAME = "GATED_HOVER"
    PX4 = (12, 0)  # a main mode PX4 does not use: a ground station selects it as 12:0
    SELECTABLE = True
    OVERRIDES_ATTITUDE = True
    FAULT_CHECKS = False  # the gate starves the motors on purpose: no thrust-loss failsafe for it
    PARAMS = [Param("GH_RAMP_S", 1.0, "s", "gated hover: time for the motor gate to open", min=0.01),
              Param("GH_KP", 3.0, "N m/rad", "gated hover: tilt gain", min=0.0),
              Param("GH_KD", 0.5, "N m s/rad", "gated hover: body-rate gain", min=0.0)]

    def enter(self, **args):
        self.t0 = self.ctx.t
        self.point = self.ctx.stopping_point()
        return ACCEPTED

    def run(self, t, state):
        return self.ctx.track(t, self.point)  # the position loop still gives a reference (for the logs)

    def attitude(self, t, state, ref, dt, controller):
        prm = self.ctx.params
        level = yaw_quaternion(heading(state.q))
        tilt = qlog(mul(conj(level), state.q))  # half the rotation vector from level to q
        torque = tuple(-2.0 * prm["GH_KP"] * e - prm["GH_KD"] * w for e, w in zip(tilt, state.w))
        climb = -2.0 * (state.p[2] - self.point[2]) - 2.0 * state.v[2]  # m/s^2 asked of the thrust
        thrust = max(0.0, self.ctx.hover_thrust * (1.0 + climb / 9.81))
        gate = min(1.0, max(0.0, (t - self.t0) / prm["GH_RAMP_S"]))
        return AttitudeOverride(ControlOutput(thrust, torque, level), gate)


class FollowNearest(Mode):
    """Hover FN_HEIGHT above the nearest system heard (a ground target): the choice and the
    point are planned in the planner loop, the position loop only flies to the point."""
    NAME = "FOLLOW_NEAREST"
    PX4 = (12, 1)
    SELECTABLE = True
    PARAMS = [Param("FN_HEIGHT", 2.0, "m", "follow nearest: height above the followed system", min=0.5)]

    def enter(self, **args):
        self.point = self.ctx.stopping_point()
        self.plans = 0
        return ACCEPTED

    def plan(self, t):
        ctx = self.ctx
        here = ctx.state.p
        heard = [c.position_at(t) for c in ctx.contacts.fresh(t, 1.0)]
        if heard:
            nearest = min(heard, key=lambda p: (p[0] - here[0]) ** 2 + (p[1] - here[1]) ** 2)
            self.point = (nearest[0], nearest[1], nearest[2] + ctx.params["FN_HEIGHT"])
        self.plans += 1

    def run(self, t, state):
        return self.ctx.track(t, self.point, v_xy=3.0)


class StickVelocity(Mode):
    """Fly the horizontal velocity a stick stream asks for (stream "sticks": (vx, vy) m/s, thesis
    frame); a stream silent for SV_TIMEOUT stops the vehicle where it is and says so."""
    NAME = "STICK_VELOCITY"
    PX4 = (12, 2)
    SELECTABLE = True
    INPUTS = {"sticks": "SV_TIMEOUT"}
    PARAMS = [Param("SV_TIMEOUT", 0.5, "s", "stick velocity: the stream is lost after this long (link clock)",
                    min=0.05)]

    def enter(self, **args):
        self.velocity = (0.0, 0.0)
        self.point = self.ctx.stopping_point()
        return ACCEPTED

    def on_input(self, stream, now, sample):
        self.velocity = sample

    def on_input_lost(self, stream, now):
        self.velocity = (0.0, 0.0)
        self.point = self.ctx.stopping_point()
        self.ctx.text(Severity.WARNING, "Sticks lost: holding")

    def run(self, t, state):
        vx, vy = self.velocity
        if vx or vy:  # a point 1 s ahead of the setpoint, moving with the sticks
            p = self.ctx.follower.p
            self.point = (p[0] + vx, p[1] + vy, self.point[2])
        return self.ctx.track(t, self.point, v_xy=max(abs(vx), abs(vy), 0.1))
