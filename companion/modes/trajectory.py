"""TRAJECTORY: fly a scripted reference, as the thesis's simulations do (the in-process runner).

    vehicle.fly_trajectory(trajectory)     # armed at once, TRAJECTORY from the first tick

`trajectory.sample(t, state) -> Reference` (companion/trajectories.py) is evaluated on every
position-loop tick (the runner sets LOOP_POS_HZ to the control rate, so on every tick). No
ground station can select it, and no failsafe takes it over: a controller study flies exactly
the reference it asked for, on the same onboard path as every other mode.
"""

from __future__ import annotations

from companion.modes.base import Mode
from companion.reports import ACCEPTED
from vocabulary.px4_modes import OFFBOARD


class Trajectory(Mode):
    NAME = "TRAJECTORY"
    PX4 = (OFFBOARD, 0)
    NEEDS_POSITION = False
    FAILSAFE_MAY = frozenset()
    FAULT_CHECKS = False  # the thesis's tumbles and recoveries are what it flies

    trajectory = None

    def enter(self, trajectory=None, **args):
        if trajectory is None:
            return self.ctx.deny("Trajectory denied: no trajectory given")
        self.trajectory = trajectory
        return ACCEPTED

    def run(self, t, state):
        return self.trajectory.sample(t, state)
