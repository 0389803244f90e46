"""The flight modes of the product: one line per mode (its file is companion/modes/<name>.py).

A new mode is a new file holding a `Mode` subclass (companion/modes/base.py) and one line here;
the mode manager, the MAVLink server's mode tables and `quatstack gcs mode` all read this tuple.
"""

from companion.modes.descend import Descend
from companion.modes.formation import Formation
from companion.modes.gesture import Gesture
from companion.modes.guided import Guided
from companion.modes.hold import Hold
from companion.modes.hopf_track import HopfTrack
from companion.modes.idle import Disarmed, GroundIdle
from companion.modes.land import Land
from companion.modes.mission import MissionMode
from companion.modes.orbit import Orbit
from companion.modes.orbit_pair import OrbitPair
from companion.modes.rtl import ReturnToLaunch
from companion.modes.takeoff import Takeoff
from companion.modes.throw import Throw
from companion.modes.trajectory import Trajectory

MODES = (
    Disarmed,
    GroundIdle,
    Takeoff,
    Hold,
    MissionMode,
    Guided,
    Orbit,
    Land,
    ReturnToLaunch,
    Descend,
    Trajectory,
    Throw,
    Gesture,
    Formation,
    HopfTrack,
    OrbitPair,
)
