"""Mission items as the vehicle stores them, and the checks an upload must pass.

    item = MissionItem(seq, frame, command, current, autocontinue, p1, p2, p3, p4, x, y, z)
    item = item_from_float(...)            # a legacy MISSION_ITEM (float degrees / metres)
    check_mission(items, params, frame, reference)   # MissionError(code, text) for the first bad item
    x, y, z = item_position(item, frame)   # local target; None components mean "where the vehicle is"

DO_SET_MODE items (param1 = 1, custom mode; param2 main, param3 sub, PX4's numbers) switch to the
mode of those numbers when flown (companion/mission.py), e.g. 13:0 THROW at the start of a mission.
Items are stored exactly as MISSION_ITEM_INT carries them (global x/y in degE7, local x/y in
m * 1e4) and converted to the local frame only when executed. Commands, frames and result codes
are numbered as MAVLink numbers them (checked against pymavlink in tests/test_vehicle_modes.py).
Pure: no I/O.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from vocabulary.geodesy import geodetic_to_local
from companion.local_frame import (FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT,  # noqa: F401
                                   FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_LOCAL_NED, FRAME_MISSION,
                                   GLOBAL_FRAMES, RELATIVE_FRAMES, LocalFrame)
from companion.params import Param, ParamSet

NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
CONDITION_DELAY = 112
DO_SET_MODE = 176
DO_JUMP = 177
DO_CHANGE_SPEED = 178
SUPPORTED_MISSION_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND,
                              NAV_TAKEOFF, CONDITION_DELAY, DO_SET_MODE, DO_JUMP, DO_CHANGE_SPEED}
CUSTOM_MODE_ENABLED = 1  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: DO_SET_MODE's param1 must carry it
POSITION_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF}
# Commands whose lat/lon may be 0 (or NaN) for "here".
UNSET_INT32 = 2**31 - 1  # a NaN x / y in MISSION_ITEM_INT
HERE_ALLOWED = {NAV_TAKEOFF, NAV_LAND, NAV_LOITER_UNLIM, NAV_LOITER_TIME}
MISSION_FRAMES = GLOBAL_FRAMES | {FRAME_LOCAL_NED}

# MAV_MISSION_RESULT
MISSION_ACCEPTED = 0
MISSION_ERROR = 1
MISSION_UNSUPPORTED_FRAME = 2
MISSION_UNSUPPORTED = 3
MISSION_NO_SPACE = 4
MISSION_INVALID = 5
MISSION_INVALID_PARAM1 = 6
MISSION_INVALID_PARAM2 = 7
MISSION_INVALID_PARAM5_X = 10
MISSION_INVALID_PARAM6_Y = 11
MISSION_INVALID_PARAM7 = 12
MISSION_INVALID_SEQUENCE = 13
MISSION_DENIED = 14
MISSION_OPERATION_CANCELLED = 15

PARAMS = [
    Param("MIS_MAX_ITEMS", 500, "", "largest mission accepted (MAV_MISSION_NO_SPACE beyond)", min=1, max=65535,
          integer=True),
    Param("MIS_DIST_MAX", 10000.0, "m", "largest north or east distance of a mission item from home (before "
          "arming: from where the vehicle is; PX4: MIS_DIST_1WP)", min=1.0),
    Param("MIS_ALT_MAX", 10000.0, "m", "largest altitude magnitude of a mission item", min=1.0),
    Param("MIS_XFER_TIMEOUT", 1.0, "s", "mission transfer: wait this long for each item before asking again",
          min=0.05),
    Param("MIS_XFER_RETRIES", 5, "", "mission transfer: requests per item before the upload is cancelled",
          min=1, max=100, integer=True),
]


class MissionError(ValueError):
    """A mission item was rejected; `code` is the MAV_MISSION_RESULT to answer with."""

    def __init__(self, code: int, text: str):
        super().__init__(text)
        self.code = code


@dataclass
class MissionItem:
    """One item as MISSION_ITEM_INT carries it (global x/y degE7, local x/y m*1e4, z as the frame says)."""
    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = 0

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "MissionItem":
        names = {f.name for f in fields(cls)}
        vals = {k: (math.nan if v is None else v) for k, v in d.items() if k in names}
        return cls(**vals)


def item_from_float(seq, frame, command, current, autocontinue, p1, p2, p3, p4, x, y, z, mission_type=0):
    """A legacy MISSION_ITEM (float x/y: degrees or metres) as a MissionItem; MissionError if x/y are
    not numbers where a position is needed."""
    if command in POSITION_COMMANDS and frame in MISSION_FRAMES:
        here = command in HERE_ALLOWED
        if not math.isfinite(x):
            if not (here and math.isnan(x)):
                raise MissionError(MISSION_INVALID_PARAM5_X, f"item {seq}: x/latitude is not a number")
            x = 0.0
        if not math.isfinite(y):
            if not (here and math.isnan(y)):
                raise MissionError(MISSION_INVALID_PARAM6_Y, f"item {seq}: y/longitude is not a number")
            y = 0.0
        scale = 1e7 if frame in GLOBAL_FRAMES else 1e4
        if abs(x) * scale > 2**31 - 1:
            raise MissionError(MISSION_INVALID_PARAM5_X, f"item {seq}: x/latitude {x} out of range")
        if abs(y) * scale > 2**31 - 1:
            raise MissionError(MISSION_INVALID_PARAM6_Y, f"item {seq}: y/longitude {y} out of range")
        xi, yi = int(round(x * scale)), int(round(y * scale))
    else:  # no position: x/y are plain parameters 5 and 6
        xi = int(round(x)) if math.isfinite(x) and abs(x) < 2**31 else 0
        yi = int(round(y)) if math.isfinite(y) and abs(y) < 2**31 else 0
    return MissionItem(seq, frame, command, current, autocontinue, p1, p2, p3, p4, xi, yi, z, mission_type)


def check_mission(items: list[MissionItem], params: ParamSet, frame: LocalFrame | None = None,
                  reference=None) -> None:
    """Raise MissionError (with the MAV_MISSION_RESULT code) for the first bad item of a mission.
    Distances (MIS_DIST_MAX) are measured from `reference` (local m: home, or where the vehicle
    is; Vehicle.mission_reference) in `frame`; with no reference they are not checked (PX4 skips
    MIS_DIST_1WP without a home), and the mission is checked again when it starts."""
    if len(items) > params["MIS_MAX_ITEMS"]:
        raise MissionError(MISSION_NO_SPACE, f"mission of {len(items)} items exceeds MIS_MAX_ITEMS "
                                             f"({params['MIS_MAX_ITEMS']})")
    for i, item in enumerate(items):
        if item.seq != i:
            raise MissionError(MISSION_INVALID_SEQUENCE, f"item {i} carries seq {item.seq}")
        check_item(item, len(items), params, frame, reference)


def check_item(item: MissionItem, count: int, params: ParamSet, frame: LocalFrame | None = None,
               reference=None) -> None:
    """Raise MissionError for an unsupported command, frame, coordinate or parameter."""
    seq, cmd = item.seq, item.command
    if cmd not in SUPPORTED_MISSION_COMMANDS:
        raise MissionError(MISSION_UNSUPPORTED, f"item {seq}: command {cmd} is not supported")
    if cmd in POSITION_COMMANDS:
        if item.frame not in MISSION_FRAMES:
            raise MissionError(MISSION_UNSUPPORTED_FRAME, f"item {seq}: frame {item.frame} is not supported")
        here = cmd in HERE_ALLOWED and item.x == 0 and item.y == 0
        dist_max = params["MIS_DIST_MAX"]
        if item.frame in GLOBAL_FRAMES:
            for value, what, code in ((item.x, "latitude", MISSION_INVALID_PARAM5_X),
                                      (item.y, "longitude", MISSION_INVALID_PARAM6_Y)):
                if value == UNSET_INT32:  # MISSION_ITEM_INT's NaN
                    raise MissionError(code, f"item {seq}: {what} is not set (NaN)")
            lat, lon = item.x * 1e-7, item.y * 1e-7
            if not -90.0 <= lat <= 90.0:
                raise MissionError(MISSION_INVALID_PARAM5_X, f"item {seq}: latitude {lat:.7f} out of range")
            if not -180.0 <= lon <= 180.0:
                raise MissionError(MISSION_INVALID_PARAM6_Y, f"item {seq}: longitude {lon:.7f} out of range")
            if not here and reference is not None and frame is not None:
                north, west, _ = geodetic_to_local(lat, lon, 0.0, frame.origin)
                _check_distance(seq, north - reference[0], west - reference[1], dist_max)
        else:
            ref = reference if reference is not None else (0.0, 0.0)  # local items: from the origin at least
            _check_distance(seq, item.x * 1e-4 - ref[0], -item.y * 1e-4 - ref[1], dist_max)
        z_needed = cmd != NAV_LAND
        if (z_needed and not math.isfinite(item.z)) or (math.isfinite(item.z) and abs(item.z) > params["MIS_ALT_MAX"]):
            raise MissionError(MISSION_INVALID_PARAM7, f"item {seq}: altitude {item.z} out of range")
        if cmd == NAV_TAKEOFF and item.frame in RELATIVE_FRAMES and item.z <= 0.0:
            raise MissionError(MISSION_INVALID_PARAM7, f"item {seq}: take-off altitude {item.z} m is not above home")
    if cmd in (NAV_WAYPOINT, NAV_LOITER_TIME) and finite_or(item.param1, 0.0) < 0.0:
        raise MissionError(MISSION_INVALID_PARAM1, f"item {seq}: negative hold time {item.param1}")
    if cmd == NAV_WAYPOINT and finite_or(item.param2, 0.0) < 0.0:
        raise MissionError(MISSION_INVALID_PARAM2, f"item {seq}: negative acceptance radius {item.param2}")
    if cmd == CONDITION_DELAY and not (math.isfinite(item.param1) and item.param1 >= 0.0):
        raise MissionError(MISSION_INVALID_PARAM1, f"item {seq}: bad delay {item.param1}")
    if cmd == DO_JUMP:
        target = item.param1
        if not (math.isfinite(target) and target == int(target) and 0 <= target < count and target != seq):
            raise MissionError(MISSION_INVALID_PARAM1, f"item {seq}: jump target {target} is not another item")
        if not (math.isfinite(item.param2) and item.param2 == int(item.param2) and item.param2 >= -1):
            raise MissionError(MISSION_INVALID_PARAM2, f"item {seq}: bad repeat count {item.param2}")
    if cmd == DO_SET_MODE:
        for value, code, what in ((item.param1, MISSION_INVALID_PARAM1, "base mode"),
                                  (item.param2, MISSION_INVALID_PARAM2, "custom main mode")):
            if not (math.isfinite(value) and value == int(value) and 0 <= value <= 255):
                raise MissionError(code, f"item {seq}: bad {what} {value}")
        if not int(item.param1) & CUSTOM_MODE_ENABLED:
            raise MissionError(MISSION_INVALID_PARAM1, f"item {seq}: DO_SET_MODE needs a custom mode (param1 = 1)")
    if cmd == DO_CHANGE_SPEED:
        speed = item.param2
        if math.isfinite(speed) and speed > params["NAV_SPEED_MAX"]:
            raise MissionError(MISSION_INVALID_PARAM2, f"item {seq}: speed {speed} m/s above NAV_SPEED_MAX")


def _check_distance(seq: int, north: float, west: float, dist_max: float) -> None:
    if abs(north) > dist_max:
        raise MissionError(MISSION_INVALID_PARAM5_X, f"item {seq}: {abs(north):.0f} m north or south of home "
                           f"(MIS_DIST_MAX {dist_max:.0f} m)")
    if abs(west) > dist_max:
        raise MissionError(MISSION_INVALID_PARAM6_Y, f"item {seq}: {abs(west):.0f} m east or west of home "
                           f"(MIS_DIST_MAX {dist_max:.0f} m)")


def finite_or(value: float, default: float) -> float:
    return value if math.isfinite(value) else default


def item_position(item: MissionItem, frame: LocalFrame):
    """Local target of a position item; None components mean 'where the vehicle is'."""
    x = y = None
    if not (item.command in HERE_ALLOWED and item.x == 0 and item.y == 0):
        if item.frame in GLOBAL_FRAMES:
            x, y, _ = geodetic_to_local(item.x * 1e-7, item.y * 1e-7, 0.0, frame.origin)
        elif item.frame == FRAME_LOCAL_NED:
            x, y = item.x * 1e-4, -item.y * 1e-4
    z = frame.altitude_to_local(item.frame, item.z) if math.isfinite(item.z) else None
    return x, y, z
