"""The vehicle's local frame: where its origin is on the Earth, where home is, how MAVLink
positions and altitudes land in it.

    frame = LocalFrame(params)          # NAV_ORIGIN_SRC, NAV_ORIGIN_LAT / _LON (degE7), _ALT (m AMSL)
    frame.known                         # False while the origin waits for its source (see below)
    frame.set_origin((lat, lon, alt), "the first GPS fix")
    frame.home = (x, y, z)              # set at arming (local, m)
    x, y, z = frame.global_to_local(lat, lon, alt, FRAME_GLOBAL_RELATIVE_ALT)   # None where NaN
    lat, lon, alt = frame.local_to_global(p)
    z = frame.altitude_to_local(frame_id, alt)

Where the origin comes from (NAV_ORIGIN_SRC):
    1 (what `--origin` sets)  NAV_ORIGIN_* as they are.
    0 (auto, the default)     as PX4's EKF2 and ArduPilot's EKF place theirs: the flight controller's
                              or simulator's own (a bridge's `frame_origin`), else the first good
                              3-D GPS fix of a vehicle that flies on GPS, else -- with motion
                              capture, whose frame is the room's -- NAV_ORIGIN_* as configured.
                              Until one of these is known, `known` is False: GPS and baro are not
                              fused (their local coordinates would be about the wrong place).
Setting NAV_ORIGIN_LAT / _LON / _ALT (PARAM_SET, or restored from the state directory) places it
there; SET_GPS_GLOBAL_ORIGIN (and DO_SET_HOME before any origin is known) sets it too (`set_origin`).
The decision itself is companion/position_source.py's and the tick's; this file only holds it.

The local frame is the thesis's: x north, y west, z up, metres from the origin
(docs/frames.md). MAVLink frame ids (MAV_FRAME) are numbered as MAVLink numbers them (checked
against pymavlink in tests/test_vehicle_modes.py). Pure: no I/O, no clock.
"""

from __future__ import annotations

import math

from vocabulary.geodesy import geodetic_to_local, local_to_geodetic
from companion.params import Param

FRAME_GLOBAL = 0
FRAME_LOCAL_NED = 1
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
GLOBAL_FRAMES = {FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT}
RELATIVE_FRAMES = {FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT}

ORIGIN_AUTO, ORIGIN_FIXED = 0, 1
ORIGIN_PARAM_NAMES = ("NAV_ORIGIN_LAT", "NAV_ORIGIN_LON", "NAV_ORIGIN_ALT")
ORIGIN_ALT_RANGE = (-1000.0, 10000.0)  # m AMSL: any origin, set by parameter or by message
CONFIGURED = "NAV_ORIGIN_*"

PARAMS = [
    Param("NAV_ORIGIN_SRC", ORIGIN_AUTO, "", "where the local frame's origin comes from: 0 auto (the flight "
          "controller's or simulator's, else the first good 3-D GPS fix, else NAV_ORIGIN_* with motion "
          "capture), 1 NAV_ORIGIN_* always (what --origin sets)", min=0, max=1, integer=True),
    Param("NAV_ORIGIN_LAT", 494179000, "degE7", "latitude of the local frame's origin", min=-900000000,
          max=900000000, integer=True),
    Param("NAV_ORIGIN_LON", 28261000, "degE7", "longitude of the local frame's origin", min=-1800000000,
          max=1800000000, integer=True),
    Param("NAV_ORIGIN_ALT", 40.0, "m", "altitude (AMSL) of the local frame's origin", min=ORIGIN_ALT_RANGE[0],
          max=ORIGIN_ALT_RANGE[1]),
    Param("NAV_ORIGIN_EPH", 3.0, "m", "auto origin: largest horizontal accuracy (eph) of the GPS fix that "
          "places it, when the receiver reports one (PX4: EKF2_REQ_EPH)", min=0.1, max=100.0),
]


def place_text(origin) -> str:
    """(lat deg, lon deg, alt m) as the operator reads it: "49.4179000, 2.8261000, 40.0 m"."""
    return f"{origin[0]:.7f}, {origin[1]:.7f}, {origin[2]:.1f} m"


class LocalFrame:
    def __init__(self, params):
        self.params = params  # a ParamSet holding NAV_ORIGIN_*
        self.home: tuple | None = None  # local, m
        self.home_manual = False  # set by DO_SET_HOME: arming keeps it (PX4's manual home)
        self._origin: tuple | None = None  # set at run time (auto or SET_GPS_GLOBAL_ORIGIN); None: the params
        self.source: str | None = None  # what placed the origin in use (None: not decided yet)
        self.version = 0  # counts origin changes: the tick moves a GPS-fed estimate when it changes

    @property
    def fixed(self) -> bool:
        return self.params["NAV_ORIGIN_SRC"] == ORIGIN_FIXED

    @property
    def known(self) -> bool:
        """The origin is decided: fixed by the parameters, or placed at run time."""
        return self._origin is not None or self.source is not None or self.fixed

    @property
    def origin(self) -> tuple[float, float, float]:
        if self._origin is not None:
            return self._origin
        prm = self.params
        return (prm["NAV_ORIGIN_LAT"] * 1e-7, prm["NAV_ORIGIN_LON"] * 1e-7, prm["NAV_ORIGIN_ALT"])

    @property
    def origin_source(self) -> str:
        """What placed the origin, for the operator ("the first GPS fix", "NAV_ORIGIN_*", ...)."""
        if self._origin is None and self.fixed:
            return CONFIGURED
        return self.source or "nothing yet"

    def use_configured(self) -> None:
        """Motion capture: the configured origin is the room's (auto mode keeps NAV_ORIGIN_*)."""
        if not self.known:
            self.source = CONFIGURED
            self.version += 1

    def set_origin(self, origin, source: str) -> None:
        """Place the origin at `origin` (lat deg, lon deg, alt m AMSL); ValueError if it is no place."""
        lat, lon, alt = (float(c) for c in origin)
        if not (all(math.isfinite(c) for c in (lat, lon, alt)) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ValueError(f"origin {lat}, {lon}, {alt} is not a place")
        low, high = ORIGIN_ALT_RANGE  # NAV_ORIGIN_ALT's: beyond it no MAVLink altitude (int32 mm) fits
        if not low <= alt <= high:
            raise ValueError(f"origin altitude {alt:g} m is outside {low:g}..{high:g} m AMSL")
        self._origin, self.source = (lat, lon, alt), source
        self.version += 1

    def param_changed(self, name: str) -> None:
        """A NAV_ORIGIN_* parameter was set (PARAM_SET, or restored from the state directory): setting
        NAV_ORIGIN_LAT / _LON / _ALT places the origin there; NAV_ORIGIN_SRC = 0 decides it afresh."""
        if name in ORIGIN_PARAM_NAMES:
            self._origin, self.source = None, CONFIGURED
        elif name == "NAV_ORIGIN_SRC":
            self._origin, self.source = None, None
        else:
            return
        self.version += 1

    def altitude_to_local(self, frame: int, alt: float) -> float:
        """A MAVLink altitude in `frame` as local z (up, from the origin)."""
        if frame in RELATIVE_FRAMES:
            return (self.home[2] if self.home else 0.0) + alt
        if frame == FRAME_LOCAL_NED:
            return -alt
        return alt - self.origin[2]

    def global_to_local(self, lat: float, lon: float, alt: float, frame: int = FRAME_GLOBAL):
        """(lat deg, lon deg, alt in frame) -> local point; NaN inputs -> None components."""
        x = y = None
        if math.isfinite(lat) and math.isfinite(lon):
            x, y, _ = geodetic_to_local(lat, lon, 0.0, self.origin)
        z = self.altitude_to_local(frame, alt) if math.isfinite(alt) else None
        return x, y, z

    def command_position(self, p5: float, p6: float, p7: float, frame: int, is_int: bool = True):
        """A command's p5..p7 as a local point (None components: unset); COMMAND_INT in
        MAV_FRAME_LOCAL_NED or a global frame, COMMAND_LONG global (AMSL, as PX4 reads it).
        ValueError for another frame."""
        if is_int and frame == FRAME_LOCAL_NED:
            return (p5 if math.isfinite(p5) else None, -p6 if math.isfinite(p6) else None,
                    -p7 if math.isfinite(p7) else None)
        frame = frame if is_int else FRAME_GLOBAL
        if is_int and frame not in GLOBAL_FRAMES:
            raise ValueError(f"frame {frame} is not supported")
        return self.global_to_local(p5, p6, p7, frame)

    def local_point(self, lat: float, lon: float, alt: float) -> tuple[float, float, float] | None:
        """A geodetic point (deg, deg, m AMSL) in the local frame; None when any part is NaN."""
        x, y, z = self.global_to_local(lat, lon, alt)
        return None if x is None or z is None else (x, y, z)

    def local_to_global(self, p) -> tuple[float, float, float]:
        return local_to_geodetic(p, self.origin)

    def height(self, p) -> float:
        """Height of a local point above home (above the origin before home is set)."""
        return p[2] - (self.home[2] if self.home else 0.0)
