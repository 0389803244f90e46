"""In the air or on the ground: the in-air flag, touchdown detection, and the disarm after landing.

    detector.lift(height, armed, on_ground_mode)       # each position-loop tick
    if detector.settled(t, state, height, thrust): ... # a landing mode: touchdown declared
    detector.touched_down(t); detector.disarm_due(t)
    detector.landing_on(v)                             # a mode landing on a moving deck, each tick

A vehicle counts as flying once it is armed in a flying mode above VEH_AIR_ALT over home. A
landing has touched down when, for VEH_LAND_TIME, it is low (below VEH_AIR_ALT, or its thrust
below VEH_LAND_THR of hover: landing above home) and slow (VEH_LAND_VZ, VEH_LAND_VXY relative to
what it lands on, below); it then disarms VEH_DISARM_LAND later. Pure: the flight clock t is given.

On a moving deck (a UGV's top) a landed vehicle moves with the deck, so the horizontal speed is
judged relative to what it lands on: a mode that lands on a moving target tells the detector the
target's velocity (`landing_on(v)`, its estimate, at every tick of the landing); `restart()`, which
every landing calls as it begins, forgets it (the ground again), so a failsafe LAND taking over
never inherits a deck's velocity.
"""

from __future__ import annotations

import math

from companion.params import Param
from companion.reports import LandedState

PARAMS = [
    Param("VEH_AIR_ALT", 0.3, "m", "height above home above which the vehicle counts as flying", min=0.02),
    Param("VEH_LAND_VZ", 0.25, "m/s", "landing detector: largest vertical speed of a landed vehicle", min=0.01),
    Param("VEH_LAND_VXY", 0.5, "m/s", "landing detector: largest horizontal speed of a landed vehicle", min=0.01),
    Param("VEH_LAND_THR", 0.35, "", "landing detector: thrust below this fraction of hover also counts as landed "
          "(landing above home)", min=0.0, max=1.0),
    Param("VEH_LAND_TIME", 0.5, "s", "landing detector: how long the landed conditions must hold", min=0.0),
    Param("VEH_DISARM_LAND", 1.0, "s", "disarm this long after touchdown; < 0 never", min=-1.0),
]


class LandingDetector:
    def __init__(self, params, hover_thrust: float):
        self.params, self.hover_thrust = params, hover_thrust
        self.in_air = False
        self.took_off = False
        self.landed_state = LandedState.ON_GROUND
        self._timer: float | None = None  # since when the landed conditions hold
        self._landed_at: float | None = None
        self.surface_v: tuple | None = None  # m/s, thesis frame: the velocity of what it lands on; None: ground

    def armed(self) -> None:
        self.took_off = False
        self._landed_at = None
        self._timer = None
        self.surface_v = None

    def restart(self) -> None:
        """A landing begins: the landed conditions must hold afresh, on the ground unless told otherwise."""
        self._timer = None
        self.surface_v = None

    def landing_on(self, v) -> None:
        """The landing is onto something moving at v (m/s, thesis frame): a target's deck."""
        self.surface_v = tuple(v)

    def held(self) -> None:
        """Not flying, whatever the height: motors stopped in a hand (THROW waiting)."""
        self.in_air = False
        self._timer = None

    def airborne(self) -> None:
        """Flying, whatever the height: a thrown vehicle whose motors started (THROW)."""
        self.in_air = True
        self.took_off = True

    def lift(self, height: float, armed: bool, on_ground_mode: bool, velocity) -> None:
        """Update the in-air flag (armed in a flying mode above VEH_AIR_ALT; disarmed: falling or not)."""
        air = self.params["VEH_AIR_ALT"]
        if armed and not self.in_air and height > air and not on_ground_mode:
            self.in_air = True
            self.took_off = True
        if not armed:
            self.in_air = height > air and math.hypot(*velocity) > 0.5 if self.in_air else False

    def settled(self, t: float, state, height: float, thrust: float | None) -> bool:
        """A landing mode's tick: True once the landed conditions have held VEH_LAND_TIME."""
        prm = self.params
        surface = self.surface_v or (0.0, 0.0)
        vz, vxy = abs(state.v[2]), math.hypot(state.v[0] - surface[0], state.v[1] - surface[1])
        low = height < prm["VEH_AIR_ALT"] or (thrust is not None and thrust < prm["VEH_LAND_THR"] * self.hover_thrust)
        if not (low and vz < prm["VEH_LAND_VZ"] and vxy < prm["VEH_LAND_VXY"]):
            self._timer = None
            return False
        if self._timer is None:
            self._timer = t
        return t - self._timer >= prm["VEH_LAND_TIME"]

    def touched_down(self, t: float) -> None:
        self.in_air = False
        self._landed_at = t
        self._timer = None
        self.surface_v = None

    def disarm_due(self, t: float) -> bool:
        """Landed and idle for VEH_DISARM_LAND (never when it is negative)."""
        delay = self.params["VEH_DISARM_LAND"]
        return self._landed_at is not None and delay >= 0.0 and t - self._landed_at >= delay
