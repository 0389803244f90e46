"""The ground-station side of MAVLink, on pymavlink: what `quatstack gcs` does to a vehicle.

Blocking by choice: the client is a one-shot command-line tool talking to one vehicle, so
each protocol is a plain loop around `recv_match` with bounded waits; `_pump` is the one
place that reads the socket and, whatever the caller waits for, keeps sending this ground
station's HEARTBEAT once a second (the vehicle's GCS-loss failsafe watches for it) and
keeps `state` (a Telemetry) up to date.  Everything a caller can get wrong or a vehicle can
refuse is a GcsError with a one-line message; nothing here prints (progress goes to `log`).

    with GcsClient("udpin:0.0.0.0:14550", sysid=None, timeout=5.0, log=print) as gcs:
        gcs.upload_mission(items)            # MISSION_COUNT -> REQUEST(_INT) -> ITEM_INT -> ACK
        gcs.download_mission() -> items      # REQUEST_LIST -> COUNT -> REQUEST_INT -> ITEM_INT; ACK
        gcs.clear_mission()                  # MISSION_CLEAR_ALL -> ACK
        gcs.start_mission()                  # MAV_CMD_MISSION_START (300), params 0, 0 as QGC sends
        gcs.arm(force=False) / disarm(force) # MAV_CMD_COMPONENT_ARM_DISARM (400), force: p2 = 21196
        gcs.takeoff(alt_m)                   # MAV_CMD_NAV_TAKEOFF (22), see `takeoff`
        gcs.land() / gcs.rtl()               # MAV_CMD_NAV_LAND (21) / NAV_RETURN_TO_LAUNCH (20)
        gcs.set_mode("POSCTL")               # MAV_CMD_DO_SET_MODE (176), PX4 custom modes
        gcs.param_list() / param_get(n) / param_set(n, v)   # PARAM_* with PX4's bytewise ints
        gcs.monitor(duration, on_line)       # one status line a second and every event
        gcs.fly(mission) -> FlightSummary    # upload, arm, start, follow, wait landed + disarmed

Connection strings follow pymavlink's mavutil grammar (vocabulary/connections.py, every kind it
has): udpin:HOST:PORT (default udpin:0.0.0.0:14550, where PX4 SITL, QGroundControl and MAVProxy
meet), udpout:, udp:, udpbcast:, tcp:HOST:PORT, tcpin:HOST:PORT, and a serial device
/dev/ttyX[:BAUD] (or /dev/ttyX,BAUD; 115200 baud by default).  The vehicle is the first HEARTBEAT of an autopilot (autopilot field not
MAV_AUTOPILOT_INVALID, type not GCS), or the one with --sysid.

Timeouts: `timeout` bounds each protocol step (waiting for the vehicle, for each reply);
inside it a request is re-sent every `retry_interval` (default timeout / 4, at most 1 s),
with COMMAND_LONG's confirmation counting up, as the MAVLink command protocol asks.

PX4 custom modes (the companion presents itself as MAV_AUTOPILOT_PX4; PX4
src/modules/commander/px4_custom_mode.h): custom_mode = main << 16 | sub << 24; DO_SET_MODE
is sent as param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = main, param3 = sub, exactly
as pymavlink/MAVProxy and QGroundControl send it.  Names are PX4's own (the ones MAVProxy
shows, vocabulary/px4_modes.py), with QGroundControl's names as aliases and the companion's own
modes' names (MODE_NAMES, from their traits), and `MAIN[:SUB]` numbers for any other mode.

Parameters: PARAM_VALUE carries a float; integer types travel bytewise (the int's bytes in
the float's place, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), which is what PX4 does and
what QGroundControl and MAVSDK expect from a PX4 autopilot; an ArduPilot vehicle gets C casts
(MAVSDK's rule).  Received values are decoded from the raw message bytes, since a float32
NaN pattern does not survive Python's float conversion.
"""

from __future__ import annotations

import math
import os
import struct
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported: MAVLink 2 framing and extensions
from pymavlink import mavutil  # noqa: E402

from missions.mission_files import (  # noqa: E402
    GLOBAL_FRAMES, LOCAL_FRAMES, POSITION_COMMANDS, RELATIVE_ALT_FRAMES, TERRAIN_FRAMES,
    MAV_CMD_NAV_LAND, MAV_CMD_NAV_RETURN_TO_LAUNCH, Mission, PlanItem, home_item,
)
from companion.modes.registry import MODES  # noqa: E402
from vocabulary import px4_modes  # noqa: E402
from vocabulary.connections import Connection, ConnectionStringError, parse_connection  # noqa: E402
from vocabulary.geodesy import geodetic_to_local  # noqa: E402

mavlink = mavutil.mavlink

DEFAULT_CONNECTION = "udpin:0.0.0.0:14550"
GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190, as QGroundControl
FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: arm/disarm regardless of checks

# ------------------------------------------------------------------------------------------
# errors


READY_TIMEOUT = 30.0  # s: how long `fly` waits for the pre-arm checks before arming anyway
STATUS_SILENCE = 2.5  # s without SYS_STATUS: the vehicle does not report its pre-arm state


class GcsError(Exception):
    """Something the user should read: a one-line message, never a traceback."""


class GcsUsageError(GcsError):
    """The user's input is wrong (a connection string, a mode name, a value): exit status 2."""


class GcsTimeout(GcsError):
    """The vehicle did not answer within the timeout."""


class MissionRejected(GcsError):
    """The vehicle ended a mission transaction with a MAV_MISSION_RESULT other than ACCEPTED."""

    def __init__(self, message: str, result: int):
        super().__init__(message)
        self.result = result
        self.result_name = enum_name("MAV_MISSION_RESULT", result)


class CommandRejected(GcsError):
    """A COMMAND_ACK carried a MAV_RESULT other than ACCEPTED."""

    def __init__(self, message: str, command: int, result: int, vehicle_says: str | None = None):
        super().__init__(message)
        self.command = command
        self.result = result
        self.result_name = enum_name("MAV_RESULT", result)
        self.vehicle_says = vehicle_says  # the STATUSTEXT the message quotes, if any


def enum_name(enum: str, value: int) -> str:
    """MAVLink enum value -> its name (`MAV_RESULT_DENIED`), or `ENUM(value)` if unknown."""
    entry = mavlink.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum}({value})"


def command_name(command: int) -> str:
    """MAV_CMD number -> short name (`NAV_WAYPOINT`)."""
    return enum_name("MAV_CMD", command).removeprefix("MAV_CMD_")


# ------------------------------------------------------------------------------------------
# connection strings (pure)

def check_connection(text: str) -> Connection:
    """Validate a connection string (vocabulary/connections.py: every kind pymavlink opens).

    Raises GcsUsageError naming what is wrong, e.g. "--connect 'udpin:14550': udpin: needs HOST:PORT ...".
    """
    try:
        return parse_connection(text)
    except ConnectionStringError as exc:
        raise GcsUsageError(f"--connect {exc}") from None


def open_connection(text: str, key: bytes | None = None):
    """Open a pymavlink connection as this ground station (system 255, component 190); with a
    signing key (32 bytes, companion/signing.py's key files) everything sent is signed and only
    frames signed with the key are read (pymavlink's signing: a vehicle that cannot sign is not heard)."""
    device, kwargs = check_connection(text).mavutil_args()
    try:
        conn = mavutil.mavlink_connection(device, source_system=GCS_SYSTEM_ID,
                                          source_component=GCS_COMPONENT_ID, retries=1, **kwargs)
        if key is not None:
            conn.setup_signing(key, sign_outgoing=True)
        return conn
    except OSError as exc:
        raise GcsError(f"--connect {text!r}: {exc.strerror or exc}") from None
    except Exception as exc:  # pyserial's SerialException, pymavlink's ValueErrors
        raise GcsError(f"--connect {text!r}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None


# ------------------------------------------------------------------------------------------
# PX4 custom modes (pure): PX4's names and numbers (vocabulary/px4_modes.py) and the companion's
# own modes' names (companion/modes/registry.py), the table the companion's MAVLink server uses

MODE_NAMES: dict[str, tuple[int, int]] = {mode.NAME: mode.PX4 for mode in MODES if mode.SELECTABLE}
_NAMES_BY_NUMBERS = {pair: name for name, pair in MODE_NAMES.items()}


def parse_mode(text: str) -> tuple[int, int]:
    """A mode name (PX4's, QGC's, the companion's; any case) or 'MAIN[:SUB]' -> (main mode, sub mode)."""
    pair = px4_modes.lookup(text, MODE_NAMES)
    if pair is not None:
        return pair
    main, sep, sub = text.strip().partition(":")
    if main.isdigit() and (not sep or sub.isdigit()) and 0 < int(main) < 256 and int(sub or 0) < 256:
        return int(main), int(sub or 0)
    names = ", ".join(sorted(px4_modes.PX4_NAMES))
    raise GcsUsageError(f"mode {text!r}: unknown; use one of {names} (or QGC's Hold, Position, Return, ...), "
                        f"or MAIN[:SUB] numbers")


def mode_name(autopilot: int | None, base_mode: int, custom_mode: int) -> str:
    """The name of the mode a HEARTBEAT announces (PX4 encoding; raw numbers otherwise)."""
    if autopilot == mavlink.MAV_AUTOPILOT_PX4 and base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return px4_modes.name_of(*px4_modes.decode(custom_mode), _NAMES_BY_NUMBERS)
    return f"custom_mode={custom_mode}"


# ------------------------------------------------------------------------------------------
# parameter values (pure)

_PARAM_FORMATS = {  # MAV_PARAM_TYPE -> struct format of the value inside the 4 bytes
    mavlink.MAV_PARAM_TYPE_UINT8: "<B", mavlink.MAV_PARAM_TYPE_INT8: "<b",
    mavlink.MAV_PARAM_TYPE_UINT16: "<H", mavlink.MAV_PARAM_TYPE_INT16: "<h",
    mavlink.MAV_PARAM_TYPE_UINT32: "<I", mavlink.MAV_PARAM_TYPE_INT32: "<i",
}
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def param_type_name(param_type: int) -> str:
    return enum_name("MAV_PARAM_TYPE", param_type).removeprefix("MAV_PARAM_TYPE_")


def encode_param_value(value: float | int, param_type: int, bytewise: bool = True) -> float:
    """The float of PARAM_SET / PARAM_VALUE for `value` of `param_type`."""
    if param_type == REAL32:
        return float(value)
    fmt = _PARAM_FORMATS.get(param_type)
    if fmt is None:
        raise GcsUsageError(f"parameter type {param_type_name(param_type)} does not fit PARAM_SET's float")
    if not float(value).is_integer():
        raise GcsUsageError(f"value {value!r} is not an integer, but the parameter is {param_type_name(param_type)}")
    if not bytewise:
        return float(int(value))
    try:
        raw = struct.pack(fmt, int(value)).ljust(4, b"\0")
    except struct.error:
        raise GcsUsageError(f"value {int(value)} is out of range for {param_type_name(param_type)}") from None
    encoded = struct.unpack("<f", raw)[0]
    if struct.pack("<f", encoded) != raw:  # a signalling-NaN bit pattern: Python floats quieten it
        raise GcsUsageError(f"value {int(value)} cannot be sent bytewise through pymavlink (its bit pattern is a "
                       f"signalling NaN)")
    return encoded


def decode_param_bytes(raw4: bytes, param_type: int, bytewise: bool = True) -> float | int:
    """The value of a PARAM_VALUE from the 4 raw bytes of its param_value field."""
    as_float = struct.unpack("<f", raw4)[0]
    if param_type == REAL32 or param_type not in _PARAM_FORMATS:
        return as_float
    if not bytewise:
        return int(as_float) if math.isfinite(as_float) else 0
    fmt = _PARAM_FORMATS[param_type]
    return struct.unpack(fmt, raw4[: struct.calcsize(fmt)])[0]


def param_value_bytes(msg) -> bytes:
    """The 4 bytes of PARAM_VALUE.param_value as they came off the wire."""
    buf = msg.get_msgbuf()
    header = 10 if buf[:1] == b"\xfd" else 6  # MAVLink 2 / MAVLink 1
    return bytes(buf[header:header + 4]).ljust(4, b"\0")


@dataclass
class ParamValue:
    name: str
    value: float | int
    type: int
    index: int
    count: int

    @property
    def type_name(self) -> str:
        return param_type_name(self.type)

    def text(self) -> str:
        value = f"{self.value:g}" if isinstance(self.value, float) else str(self.value)
        return f"{self.name:16s} = {value:<14s} ({self.type_name})"


def parse_param_text(text: str, param_type: int) -> float | int:
    """A value typed by a user, checked against the parameter's type."""
    try:
        number = float(text)
    except ValueError:
        raise GcsUsageError(f"value {text!r} is not a number") from None
    if param_type == REAL32:
        return number
    if not number.is_integer():
        raise GcsUsageError(f"value {text!r} is not an integer, but the parameter is {param_type_name(param_type)}")
    return int(number)


# ------------------------------------------------------------------------------------------
# what the vehicle tells us (pure)


@dataclass
class Telemetry:
    """The latest of each telemetry message from one vehicle, as the ground station sees it (not
    the controllers' companion.control.base.VehicleState); `update` takes any message."""

    sysid: int
    compid: int = 1
    autopilot: int | None = None
    vehicle_type: int | None = None
    base_mode: int = 0
    custom_mode: int = 0
    last_heartbeat: float | None = None
    lat: float | None = None          # deg
    lon: float | None = None          # deg
    alt_amsl: float | None = None     # m
    relative_alt: float | None = None  # m above home
    local_ned: tuple[float, float, float] | None = None
    home: tuple[float, float, float] | None = None  # lat, lon deg, alt m AMSL
    landed_state: int | None = None
    mission_current: int | None = None
    mission_total: int | None = None
    reached: list[int] = field(default_factory=list)
    statustexts: list[str] = field(default_factory=list)
    prearm_ok: bool | None = None  # SYS_STATUS pre-arm check bit; None: not reported (yet)
    time_boot_ms: int | None = None  # the vehicle's clock, from the latest message that carries it
    _chunks: dict = field(default_factory=dict, repr=False)  # STATUSTEXT id -> (severity, parts)

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> str:
        return mode_name(self.autopilot, self.base_mode, self.custom_mode)

    @property
    def vehicle_time(self) -> float | None:
        """s on the vehicle's clock (time_boot_ms; simulated time in a lockstep simulation)."""
        return self.time_boot_ms / 1000.0 if self.time_boot_ms is not None else None

    @property
    def landed_name(self) -> str:
        if self.landed_state is None:
            return "?"
        return enum_name("MAV_LANDED_STATE", self.landed_state).removeprefix("MAV_LANDED_STATE_")

    def home_amsl(self) -> float | None:
        """Home altitude AMSL: HOME_POSITION, else GLOBAL_POSITION_INT alt - relative_alt."""
        if self.home is not None:
            return self.home[2]
        if self.alt_amsl is not None and self.relative_alt is not None:
            return self.alt_amsl - self.relative_alt
        return None

    def update(self, msg, now: float) -> str | None:
        """Take one message; returns a line worth printing for events (STATUSTEXT, reached)."""
        kind = msg.get_type()
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            self.time_boot_ms = boot_ms
        if kind == "HEARTBEAT":
            self.autopilot, self.vehicle_type = msg.autopilot, msg.type
            self.base_mode, self.custom_mode = msg.base_mode, msg.custom_mode
            self.last_heartbeat = now
        elif kind == "GLOBAL_POSITION_INT":
            self.lat, self.lon = msg.lat / 1e7, msg.lon / 1e7
            self.alt_amsl, self.relative_alt = msg.alt / 1000.0, msg.relative_alt / 1000.0
        elif kind == "LOCAL_POSITION_NED":
            self.local_ned = (msg.x, msg.y, msg.z)
        elif kind == "HOME_POSITION":
            self.home = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif kind == "SYS_STATUS":
            bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
            if msg.onboard_control_sensors_present & bit:
                self.prearm_ok = bool(msg.onboard_control_sensors_health & bit)
        elif kind == "MISSION_CURRENT":
            self.mission_current = msg.seq
            total = getattr(msg, "total", 0)
            self.mission_total = total if total not in (0, 0xFFFF) else self.mission_total
        elif kind == "MISSION_ITEM_REACHED":
            if msg.seq not in self.reached:
                self.reached.append(msg.seq)
            return f"reached mission item {msg.seq}"
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
            text = text.split("\0", 1)[0]
            text_id = getattr(msg, "id", 0) or 0
            if text_id:  # MAVLink 2 chunks: same id, chunk_seq 0, 1, ...; a chunk under 50 chars ends it
                severity, parts = self._chunks.get(text_id, (msg.severity, []))
                parts.append(text)
                if len(text) >= 50 and len(parts) < 256:
                    self._chunks[text_id] = (severity, parts)
                    return None
                self._chunks.pop(text_id, None)
                text = "".join(parts)
            self.statustexts.append(text)
            return f"vehicle: {enum_name('MAV_SEVERITY', msg.severity).removeprefix('MAV_SEVERITY_')}: {text}"
        return None

    def status_line(self) -> str:
        parts = [f"sys {self.sysid}", f"{self.mode:10s}", "ARMED   " if self.armed else "disarmed",
                 f"{self.landed_name:9s}"]
        if self.lat is not None:
            parts.append(f"lat {self.lat:.7f} lon {self.lon:.7f} alt {self.relative_alt:6.2f} m rel "
                         f"({self.alt_amsl:.2f} AMSL)")
        if self.local_ned is not None:
            x, y, z = self.local_ned
            parts.append(f"NED {x:7.2f} {y:7.2f} {z:7.2f}")
        if self.mission_current is not None:
            total = f"/{self.mission_total}" if self.mission_total else ""
            parts.append(f"mission item {self.mission_current}{total}")
        if self.reached:
            parts.append(f"reached {len(self.reached)}")
        return " | ".join(parts)


def distance_to_item(item: PlanItem, state: Telemetry) -> float | None:
    """Metres from the vehicle's latest position to the place `item` names, or None.

    Global frames: flat-earth horizontal distance (vocabulary/geodesy.py) from GLOBAL_POSITION_INT
    plus the altitude difference (relative or AMSL by frame; none for terrain frames); a
    NaN or 0/0 latitude/longitude means "here" and only the altitude counts.  LOCAL_NED:
    straight distance from LOCAL_POSITION_NED.  Items without a position: None.
    """
    if item.command not in POSITION_COMMANDS:
        return None
    if item.frame in GLOBAL_FRAMES:
        if state.lat is None:
            return None
        horizontal = 0.0
        if math.isfinite(item.x) and math.isfinite(item.y) and (item.x, item.y) != (0.0, 0.0):
            north, west, _ = geodetic_to_local(state.lat, state.lon, 0.0, (item.x, item.y, 0.0))
            horizontal = math.hypot(north, west)
        vertical = 0.0
        if math.isfinite(item.z) and item.frame not in TERRAIN_FRAMES:
            current = state.relative_alt if item.frame in RELATIVE_ALT_FRAMES else state.alt_amsl
            vertical = current - item.z
        return math.hypot(horizontal, vertical)
    if item.frame in LOCAL_FRAMES and state.local_ned is not None:
        x, y, z = state.local_ned
        if item.frame != 1:  # only LOCAL_NED is comparable with LOCAL_POSITION_NED
            return None
        return math.dist((x, y, z), (item.x, item.y, item.z))
    return None


@dataclass
class ReachRecord:
    seq: int
    command: int
    t: float             # s since the flight started (upload done), vehicle clock where it sends one
    distance: float | None


@dataclass
class FlightSummary:
    total_items: int
    reached: list[ReachRecord]
    armed_time: float | None      # s from first armed to disarmed, vehicle clock where it sends one
    duration: float               # s from start to end of `fly`, wall clock
    landed: bool
    disarmed: bool
    vehicle_duration: float | None = None  # the same on the vehicle's clock (time_boot_ms), if it sends it

    @property
    def max_distance(self) -> ReachRecord | None:
        measured = [r for r in self.reached if r.distance is not None]
        return max(measured, key=lambda r: r.distance) if measured else None

    def lines(self) -> list[str]:
        seqs = " ".join(str(r.seq) for r in self.reached) or "none"
        out = [f"items reached : {len(self.reached)} of {self.total_items}  (seq {seqs})"]
        armed = f"{self.armed_time:.1f} s armed" if self.armed_time is not None else "never armed"
        if self.vehicle_duration is not None:
            out.append(f"time          : {self.vehicle_duration:.1f} s flight time (vehicle's time_boot_ms), "
                       f"{armed}; {self.duration:.1f} s wall clock")
        else:
            out.append(f"time          : {self.duration:.1f} s wall clock (the vehicle sends no time_boot_ms), "
                       f"{armed}")
        worst = self.max_distance
        if worst is not None:
            out.append(f"max distance to the item at reach: {worst.distance:.2f} m "
                       f"(item {worst.seq}, {command_name(worst.command)})")
        else:
            out.append("max distance to the item at reach: - (no position telemetry at reach)")
        for r in self.reached:
            d = f"{r.distance:7.2f} m" if r.distance is not None else "      -  "
            out.append(f"  item {r.seq:3d} {command_name(r.command):22s} t = {r.t:7.1f} s  {d}")
        out.append(f"end           : {'landed' if self.landed else 'NOT landed'}, "
                   f"{'disarmed' if self.disarmed else 'still ARMED'}")
        return out


class FlightTracker:
    """Follows a flight from the messages of one vehicle; decides when `fly` is done."""

    def __init__(self, items: list[PlanItem], t0: float, vehicle_t0: float | None = None):
        self.items = items
        self.t0 = t0
        self.vehicle_t0 = vehicle_t0  # the vehicle's clock at t0 (None: it sends none yet)
        self.reached: dict[int, ReachRecord] = {}
        self.armed_at: float | None = None
        self.disarmed_at: float | None = None
        self.was_armed = False
        self.was_airborne = False

    def update(self, msg, state: Telemetry, now: float) -> str | None:
        kind = msg.get_type()
        if kind == "MISSION_ITEM_REACHED" and 0 <= msg.seq < len(self.items) and msg.seq not in self.reached:
            item = self.items[msg.seq]
            record = ReachRecord(msg.seq, item.command, self._since_start(state, now), distance_to_item(item, state))
            self.reached[msg.seq] = record
            d = f", {record.distance:.2f} m from it" if record.distance is not None else ""
            return f"reached item {msg.seq} of {len(self.items)} ({command_name(item.command)}) at " \
                   f"t = {record.t:.1f} s{d}"
        if kind == "HEARTBEAT":
            if state.armed and not self.was_armed:
                self.was_armed, self.armed_at, self.disarmed_at = True, self._since_start(state, now), None
                return "armed"
            if not state.armed and self.was_armed and self.disarmed_at is None:
                self.disarmed_at = self._since_start(state, now)
                return "disarmed"
        if kind == "EXTENDED_SYS_STATE" and msg.landed_state in (
                mavlink.MAV_LANDED_STATE_IN_AIR, mavlink.MAV_LANDED_STATE_TAKEOFF, mavlink.MAV_LANDED_STATE_LANDING):
            self.was_airborne = True
        return None

    def _since_start(self, state: Telemetry, now: float) -> float:
        """s since the flight started: on the vehicle's clock when it sends one, else the wall's."""
        if self.vehicle_t0 is None and state.vehicle_time is not None:  # the first time_boot_ms: count from it
            self.vehicle_t0 = state.vehicle_time
        return state.vehicle_time - self.vehicle_t0 if self.vehicle_t0 is not None else now - self.t0

    def done(self, state: Telemetry) -> bool:
        """Landed and disarmed after having flown (or, with no EXTENDED_SYS_STATE, disarmed)."""
        if not self.was_armed or state.armed:
            return False
        if state.landed_state is None:
            return bool(self.reached)
        return state.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND and (self.was_airborne or bool(self.reached))

    def summary(self, state: Telemetry, now: float) -> FlightSummary:
        end = self._since_start(state, now)
        armed_time = None
        if self.armed_at is not None:
            armed_time = (self.disarmed_at if self.disarmed_at is not None else end) - self.armed_at
        return FlightSummary(
            total_items=len(self.items), reached=[self.reached[k] for k in sorted(self.reached)],
            armed_time=armed_time, duration=now - self.t0,
            landed=state.landed_state in (None, mavlink.MAV_LANDED_STATE_ON_GROUND), disarmed=not state.armed,
            vehicle_duration=end if self.vehicle_t0 is not None else None)


# ------------------------------------------------------------------------------------------
# the client (I/O)


class GcsClient:
    """A ground station talking to one vehicle; see the module docstring."""

    def __init__(self, connect: str = DEFAULT_CONNECTION, sysid: int | None = None, timeout: float = 5.0,
                 retry_interval: float | None = None, log: Callable[[str], None] | None = None,
                 heartbeat_interval: float = 1.0, key: bytes | None = None):
        if timeout <= 0:
            raise GcsUsageError(f"--timeout {timeout:g}: must be > 0")
        check_connection(connect)
        self.connect_string = connect
        self.key = key  # MAVLink 2 signing key (None: unsigned)
        self.wanted_sysid = sysid
        self.timeout = float(timeout)
        self.retry_interval = retry_interval if retry_interval is not None else max(0.05, min(1.0, timeout / 4))
        self.log = log or (lambda line: None)
        self.heartbeat_interval = heartbeat_interval
        self.conn = None
        self.state: Telemetry | None = None
        self._last_heartbeat_sent = 0.0
        self._on_message: Callable | None = None  # extra observer (fly's tracker)
        self._on_text: Callable | None = None  # the vehicle's STATUSTEXTs, when not to `log` (monitor)
        self._last_current: int | None = None
        self._fly_mode: str | None = None

    # -- lifetime ---------------------------------------------------------------------------
    def __enter__(self) -> "GcsClient":
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> Telemetry:
        """Open the connection and wait for the vehicle's HEARTBEAT."""
        self.conn = open_connection(self.connect_string, self.key)
        return self.wait_vehicle()

    def close(self) -> None:
        if self.conn is not None:
            try:
                self.conn.close()
            finally:
                self.conn = None

    @property
    def sysid(self) -> int:
        return self.state.sysid

    @property
    def compid(self) -> int:
        return self.state.compid

    def wait_vehicle(self) -> Telemetry:
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            self._send_heartbeat_if_due()
            msg = self.conn.recv_match(blocking=True, timeout=min(0.1, max(0.0, deadline - time.monotonic())))
            if msg is None or msg.get_type() != "HEARTBEAT":
                continue
            if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID or msg.type == mavlink.MAV_TYPE_GCS:
                continue
            if self.wanted_sysid is not None and msg.get_srcSystem() != self.wanted_sysid:
                continue
            self.state = Telemetry(sysid=msg.get_srcSystem(), compid=msg.get_srcComponent())
            self.state.update(msg, time.monotonic())
            return self.state
        who = f"system {self.wanted_sysid}" if self.wanted_sysid is not None else "any vehicle"
        signed = " signed with the --key" if self.key is not None else ""
        raise GcsTimeout(f"no HEARTBEAT{signed} from {who} on {self.connect_string} within {self.timeout:g} s")

    # -- the pump ---------------------------------------------------------------------------
    def _send_heartbeat_if_due(self) -> None:
        now = time.monotonic()
        if now - self._last_heartbeat_sent >= self.heartbeat_interval:
            self._last_heartbeat_sent = now
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                         mavlink.MAV_STATE_ACTIVE)

    def _pump(self, until: float):
        """Yield each message from the vehicle until the monotonic time `until`."""
        while True:
            remaining = until - time.monotonic()
            if remaining <= 0:
                return
            self._send_heartbeat_if_due()
            msg = self.conn.recv_match(blocking=True, timeout=min(0.1, remaining))
            if msg is None or msg.get_type() == "BAD_DATA" or msg.get_srcSystem() != self.state.sysid:
                continue
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() != self.state.compid:
                continue  # a camera's or gimbal's HEARTBEAT says nothing about the autopilot's mode
            now = time.monotonic()
            line = self.state.update(msg, now)
            if line and msg.get_type() == "STATUSTEXT":
                (self._on_text or self.log)(line)
            if self._on_message is not None:
                self._on_message(msg, now)
            yield msg

    def _wait(self, types: Iterable[str], seconds: float, predicate: Callable = lambda m: True):
        """The first message of `types` satisfying `predicate` within `seconds`, or None."""
        types = set(types)
        for msg in self._pump(time.monotonic() + seconds):
            if msg.get_type() in types and predicate(msg):
                return msg
        return None

    def _for_us(self, msg) -> bool:
        target = getattr(msg, "target_system", 0)
        return target in (0, GCS_SYSTEM_ID)

    # -- mission protocol -------------------------------------------------------------------
    def upload_mission(self, items: list[PlanItem], mission_type: int = 0) -> float:
        """Upload `items` (seq 0..N-1); returns seconds taken.  Raises MissionRejected/GcsTimeout."""
        for i, item in enumerate(items):
            if item.seq != i:
                raise GcsError(f"upload: item {i} has seq {item.seq}; items must be numbered 0..N-1")
        wire = []
        for item in items:
            try:
                wire.append({**item.to_wire(), "mission_type": mission_type})
            except ValueError as exc:
                raise GcsUsageError(f"upload: item {item.seq}: {exc}") from None
        t0 = time.monotonic()
        seen_texts = len(self.state.statustexts)
        mav, n = self.conn.mav, len(items)
        mav.mission_count_send(self.sysid, self.compid, n, mission_type)
        counts_sent, last_sent, requested = 1, None, set()
        last_progress = time.monotonic()
        while True:
            if time.monotonic() - last_progress > self.timeout:
                if not requested:
                    raise GcsTimeout(f"upload: no MISSION_REQUEST from system {self.sysid} after "
                                     f"{counts_sent} MISSION_COUNT in {self.timeout:g} s")
                if len(requested) < n:
                    raise GcsTimeout(f"upload: the vehicle stopped requesting after item {max(requested)} "
                                     f"of {n} ({self.timeout:g} s without a request)")
                raise GcsTimeout(f"upload: no MISSION_ACK after the last item ({self.timeout:g} s)")
            msg = self._wait(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), self.retry_interval,
                             lambda m: self._for_us(m) and getattr(m, "mission_type", 0) == mission_type)
            if msg is None:  # silence: repeat what the vehicle may have missed
                if not requested:
                    mav.mission_count_send(self.sysid, self.compid, n, mission_type)
                    counts_sent += 1
                elif last_sent is not None:
                    mav.mission_item_int_send(self.sysid, self.compid, **wire[last_sent])
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                    context = ""
                    if last_sent is not None:
                        context = f" (after item {last_sent}: {command_name(items[last_sent].command)})"
                    raise MissionRejected(f"upload rejected by system {self.sysid}: "
                                          f"{enum_name('MAV_MISSION_RESULT', msg.type)}{context}"
                                          f"{self._why(seen_texts)}", msg.type)
                if len(requested) < n:
                    raise GcsError(f"upload: vehicle accepted after only {len(requested)} of {n} items")
                return time.monotonic() - t0
            seq = msg.seq
            if not 0 <= seq < n:
                raise GcsError(f"upload: vehicle requested item {seq}, but the mission has {n} items")
            mav.mission_item_int_send(self.sysid, self.compid, **wire[seq])
            requested.add(seq)
            last_sent = seq
            last_progress = time.monotonic()

    def download_mission(self, mission_type: int = 0) -> list[PlanItem]:
        """Download the vehicle's mission (wire seq 0..N-1)."""
        mav = self.conn.mav
        mtype = lambda m: self._for_us(m) and getattr(m, "mission_type", 0) == mission_type  # noqa: E731
        count_msg = self._request(lambda: mav.mission_request_list_send(self.sysid, self.compid, mission_type),
                                  ("MISSION_COUNT", "MISSION_ACK"), mtype, "download: no MISSION_COUNT")
        if count_msg.get_type() == "MISSION_ACK":
            raise MissionRejected(f"download refused by system {self.sysid}: "
                                  f"{enum_name('MAV_MISSION_RESULT', count_msg.type)}", count_msg.type)
        items = []
        for seq in range(count_msg.count):
            msg = self._request(lambda: mav.mission_request_int_send(self.sysid, self.compid, seq, mission_type),
                                ("MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"),
                                lambda m: mtype(m) and (m.get_type() == "MISSION_ACK" or m.seq == seq),
                                f"download: no item {seq} of {count_msg.count}")
            if msg.get_type() == "MISSION_ACK":
                raise MissionRejected(f"download aborted by system {self.sysid} at item {seq}: "
                                      f"{enum_name('MAV_MISSION_RESULT', msg.type)}", msg.type)
            items.append(PlanItem.from_wire(msg))
        mav.mission_ack_send(self.sysid, self.compid, mavlink.MAV_MISSION_ACCEPTED, mission_type)
        return items

    def clear_mission(self, mission_type: int = 0) -> None:
        mav = self.conn.mav
        msg = self._request(lambda: mav.mission_clear_all_send(self.sysid, self.compid, mission_type),
                            ("MISSION_ACK",),
                            lambda m: self._for_us(m) and getattr(m, "mission_type", 0) == mission_type,
                            "clear: no MISSION_ACK")
        if msg.type != mavlink.MAV_MISSION_ACCEPTED:
            raise MissionRejected(f"clear rejected by system {self.sysid}: "
                                  f"{enum_name('MAV_MISSION_RESULT', msg.type)}", msg.type)

    def _request(self, send: Callable[[], None], types, predicate, what: str):
        """Send, and re-send every retry_interval, until a matching reply or the timeout."""
        deadline = time.monotonic() + self.timeout
        tries = 0
        while time.monotonic() < deadline:
            send()
            tries += 1
            msg = self._wait(types, min(self.retry_interval, max(0.0, deadline - time.monotonic())), predicate)
            if msg is not None:
                return msg
        raise GcsTimeout(f"{what} from system {self.sysid} after {tries} tries in {self.timeout:g} s")

    # -- command protocol -------------------------------------------------------------------
    def command(self, command: int, params: Iterable[float] = (), name: str | None = None):
        """COMMAND_LONG with retries; returns the COMMAND_ACK.  Raises CommandRejected/GcsTimeout."""
        p = (list(params) + [0.0] * 7)[:7]
        name = name or command_name(command)
        return self._command(lambda confirmation: self.conn.mav.command_long_send(
            self.sysid, self.compid, command, confirmation, *p), command, name)

    def command_int(self, command: int, frame: int, params: Iterable[float], x: int, y: int, z: float,
                    name: str | None = None):
        p = list(params) + [0.0] * 4
        name = name or command_name(command)
        return self._command(lambda confirmation: self.conn.mav.command_int_send(
            self.sysid, self.compid, frame, command, 0, 0, *p[:4], x, y, z), command, name)

    def _command(self, send: Callable[[int], None], command: int, name: str):
        """_exchange, with the vehicle's STATUSTEXTs held meanwhile: a refusal quotes the one that
        explains it (so it is said once, in the error), the others are logged as they would be."""
        held: list[str] = []
        passed_on, self._on_text = self._on_text, held.append
        quoted = None
        try:
            return self._exchange(send, command, name)
        except CommandRejected as exc:
            quoted = exc.vehicle_says
            raise
        finally:
            self._on_text = passed_on
            for line in held:
                if quoted is None or not line.endswith(f": {quoted}"):
                    (passed_on or self.log)(line)

    def _exchange(self, send: Callable[[int], None], command: int, name: str):
        deadline = time.monotonic() + self.timeout
        seen_texts = len(self.state.statustexts)
        confirmation = 0
        while time.monotonic() < deadline:
            send(min(confirmation, 255))
            confirmation += 1
            wait_until = min(deadline, time.monotonic() + self.retry_interval)
            while time.monotonic() < wait_until:
                ack = self._wait(("COMMAND_ACK",), wait_until - time.monotonic(),
                                 lambda m: m.command == command and self._for_us(m))
                if ack is None:
                    break
                if ack.result == mavlink.MAV_RESULT_IN_PROGRESS:
                    # the vehicle works on it: wait for the final ACK without re-sending
                    wait_until = deadline = time.monotonic() + self.timeout
                    continue
                if ack.result != mavlink.MAV_RESULT_ACCEPTED:
                    says = self._vehicle_says(seen_texts)
                    raise CommandRejected(f"{name}: {enum_name('MAV_RESULT', ack.result)}"
                                          f"{f' (vehicle says: {says})' if says else ''}", command, ack.result, says)
                return ack
        raise GcsTimeout(f"{name}: no COMMAND_ACK from system {self.sysid} after {confirmation} tries "
                         f"in {self.timeout:g} s")

    def _vehicle_says(self, seen_before: int) -> str | None:
        """The vehicle's STATUSTEXT explaining a refusal: one sent just after the ACK (within
        0.3 s) if any, else one sent while the command was pending."""
        during = self.state.statustexts[seen_before:]
        n = len(self.state.statustexts)
        self._wait(("STATUSTEXT",), 0.3, lambda m: len(self.state.statustexts) > n)
        after = self.state.statustexts[n:]
        texts = after or during
        return texts[-1] if texts else None

    def _why(self, seen_before: int) -> str:
        says = self._vehicle_says(seen_before)
        return f" (vehicle says: {says})" if says else ""

    def _wait_heartbeat(self, predicate: Callable[[Telemetry], bool], seconds: float) -> bool:
        if predicate(self.state):
            return True
        return self._wait(("HEARTBEAT",), seconds, lambda m: predicate(self.state)) is not None

    def arm(self, force: bool = False) -> bool:
        """Arm; returns True once a HEARTBEAT shows it (False if none did within the timeout)."""
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1, FORCE_MAGIC if force else 0),
                     name="arm (forced)" if force else "arm")
        return self._wait_heartbeat(lambda s: s.armed, self.timeout)

    def disarm(self, force: bool = False) -> bool:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0, FORCE_MAGIC if force else 0),
                     name="disarm (forced)" if force else "disarm")
        return self._wait_heartbeat(lambda s: not s.armed, self.timeout)

    def takeoff(self, altitude: float) -> str:
        """Take off to `altitude` metres above home.

        As QGroundControl does for PX4: COMMAND_LONG NAV_TAKEOFF with param7 = home AMSL +
        altitude (PX4 reads param7 as AMSL), home from HOME_POSITION or GLOBAL_POSITION_INT.
        Without either, COMMAND_INT in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT with z = altitude
        and x / y = INT32_MAX ("here").  Returns which form was sent.
        """
        if not math.isfinite(altitude) or altitude <= 0:
            raise GcsUsageError(f"takeoff: altitude {altitude:g} m must be > 0")
        if self.state.home_amsl() is None:  # give telemetry a moment to arrive
            self._wait(("GLOBAL_POSITION_INT", "HOME_POSITION"), min(self.timeout, 1.5),
                       lambda m: self.state.home_amsl() is not None)
        home = self.state.home_amsl()
        nan = math.nan
        if home is not None:
            self.command(mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, nan, nan, nan, home + altitude), name="takeoff")
            return f"COMMAND_LONG param7 = {home + altitude:.2f} m AMSL (home {home:.2f} m + {altitude:g} m)"
        self.command_int(mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                         (0, 0, 0, nan), 2**31 - 1, 2**31 - 1, altitude, name="takeoff")
        return f"COMMAND_INT GLOBAL_RELATIVE_ALT z = {altitude:g} m (no home position known)"

    def land(self) -> None:
        nan = math.nan
        self.command(mavlink.MAV_CMD_NAV_LAND, (0, 0, 0, nan, nan, nan, nan), name="land")

    def rtl(self) -> None:
        self.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, (), name="rtl")

    def start_mission(self, first: int = 0, last: int = 0) -> None:
        self.command(mavlink.MAV_CMD_MISSION_START, (first, last), name="mission start")

    def set_mode(self, name: str) -> tuple[str, bool]:
        """Switch mode; returns (mode name, whether a HEARTBEAT confirmed it within the timeout)."""
        main, sub = parse_mode(name)
        self.command(mavlink.MAV_CMD_DO_SET_MODE, (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub),
                     name=f"mode {name}")
        confirmed = self._wait_heartbeat(lambda s: px4_modes.decode(s.custom_mode) == (main, sub)
                                         and bool(s.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                                         self.timeout)
        return px4_modes.name_of(main, sub, _NAMES_BY_NUMBERS), confirmed

    # -- parameter protocol -----------------------------------------------------------------
    @property
    def _bytewise(self) -> bool:
        return self.state.autopilot != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA

    def _param_from(self, msg) -> ParamValue:
        raw = param_value_bytes(msg)
        name = msg.param_id if isinstance(msg.param_id, str) else bytes(msg.param_id).decode("ascii", "replace")
        return ParamValue(name.rstrip("\0"), decode_param_bytes(raw, msg.param_type, self._bytewise),
                          msg.param_type, msg.param_index, msg.param_count)

    def param_list(self) -> list[ParamValue]:
        """All parameters (re-requesting missing ones by index), sorted by index."""
        mav = self.conn.mav
        got: dict[int, ParamValue] = {}
        count = None
        mav.param_request_list_send(self.sysid, self.compid)
        last_progress = time.monotonic()
        requests = 1
        while count is None or len(got) < count:
            if time.monotonic() - last_progress > self.timeout:
                if count is None:
                    raise GcsTimeout(f"param list: no PARAM_VALUE from system {self.sysid} after {requests} "
                                     f"requests in {self.timeout:g} s")
                missing = sorted(set(range(count)) - set(got))
                raise GcsTimeout(f"param list: {len(missing)} of {count} parameters never came "
                                 f"(first missing index {missing[0]})")
            msg = self._wait(("PARAM_VALUE",), self.retry_interval)
            if msg is None:
                if count is None:
                    mav.param_request_list_send(self.sysid, self.compid)
                else:  # re-request the gaps by index, as QGroundControl does
                    for index in sorted(set(range(count)) - set(got))[:10]:
                        mav.param_request_read_send(self.sysid, self.compid, b"", index)
                requests += 1
                continue
            value = self._param_from(msg)
            count = value.count if count is None else count
            if 0 <= value.index < count and value.index not in got:
                got[value.index] = value
                last_progress = time.monotonic()
        return [got[i] for i in sorted(got)]

    def _param_answer(self, send, name: str, what: str):
        """Send (with retries) until the PARAM_VALUE of `name` comes, or a PARAM_ERROR for it: an unknown
        name is an error at once (MAVLink's PARAM_ERROR DOES_NOT_EXIST); another error is reported with
        the vehicle's own words once its PARAM_VALUE (the value kept) has come too."""
        seen_texts = len(self.state.statustexts)
        errors = []

        def ours(m) -> bool:
            if m.get_type() == "PARAM_ERROR":
                if _param_id(m.param_id) == name and self._for_us(m):
                    if m.error == mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST:
                        return True
                    errors.append(m.error)
                return False
            return self._param_from(m).name == name

        msg = self._request(send, ("PARAM_VALUE", "PARAM_ERROR"), ours, f"{what} {name}: no PARAM_VALUE")
        if msg.get_type() == "PARAM_ERROR":
            raise GcsError(f"unknown parameter {name}")
        if errors:
            raise GcsError(f"{what} {name}: {enum_name('MAV_PARAM_ERROR', errors[0]).removeprefix('MAV_PARAM_ERROR_')}"
                           f"{self._why(seen_texts)} (the vehicle kept {self._param_from(msg).value:g})")
        return msg

    def param_get(self, name: str) -> ParamValue:
        _check_param_name(name)
        mav = self.conn.mav
        msg = self._param_answer(lambda: mav.param_request_read_send(self.sysid, self.compid, name.encode(), -1),
                                 name, "param get")
        return self._param_from(msg)

    def param_set(self, name: str, value: float | int | str, param_type: int | None = None) -> ParamValue:
        """Set `name`; the type is asked from the vehicle unless given.  Returns the vehicle's value."""
        if param_type is None:
            param_type = self.param_get(name).type
        if isinstance(value, str):
            value = parse_param_text(value, param_type)
        encoded = encode_param_value(value, param_type, self._bytewise)
        mav = self.conn.mav
        msg = self._param_answer(lambda: mav.param_set_send(self.sysid, self.compid, name.encode(), encoded,
                                                            param_type), name, "param set")
        result = self._param_from(msg)
        wanted = struct.unpack("<f", struct.pack("<f", value))[0] if param_type == REAL32 else value
        if result.value != wanted and not (isinstance(wanted, float) and math.isnan(wanted) and math.isnan(result.value)):
            raise GcsError(f"param set {name}: the vehicle kept {result.value:g} (asked for {value:g})")
        return result

    # -- telemetry --------------------------------------------------------------------------
    def request_home(self) -> tuple[float, float, float] | None:
        """The vehicle's home (lat deg, lon deg, alt m AMSL), asked for now: MAV_CMD_REQUEST_MESSAGE
        (512) for HOME_POSITION (242), as QGroundControl asks, then its HOME_POSITION awaited; the
        deprecated MAV_CMD_GET_HOME_POSITION (410) if REQUEST_MESSAGE is unsupported.  None when the
        vehicle has no home (it answers FAILED or DENIED) or sends none within the timeout."""
        heard = []
        watch = self._on_message

        def observe(msg, now):
            if msg.get_type() == "HOME_POSITION":
                heard.append(msg)
            if watch is not None:
                watch(msg, now)

        self._on_message = observe
        try:
            for command, params, name in (
                    (mavlink.MAV_CMD_REQUEST_MESSAGE, (mavlink.MAVLINK_MSG_ID_HOME_POSITION,), "request HOME_POSITION"),
                    (mavlink.MAV_CMD_GET_HOME_POSITION, (), "get home position")):
                try:
                    self.command(command, params, name=name)
                except CommandRejected as exc:
                    if exc.result == mavlink.MAV_RESULT_UNSUPPORTED:
                        continue
                    return None  # the vehicle says it has no home (yet)
                except GcsTimeout:
                    pass  # no answer to commands: a streamed HOME_POSITION may still come
                break
            if not heard:  # sent after the ACK, or only streamed
                self._wait(("HOME_POSITION",), self.timeout)
        finally:
            self._on_message = watch
        return self.state.home if heard else None

    def monitor(self, duration: float | None, on_line: Callable[[str], None], period: float = 1.0) -> None:
        """Report a status line every `period` s and every event, for `duration` s (None: forever)."""
        end = time.monotonic() + duration if duration is not None else math.inf
        next_line = time.monotonic()
        lost_after = max(5.0, self.timeout)
        self._on_text = on_line  # a monitor's output is the vehicle's events, texts included
        try:
            self._monitor_until(end, next_line, lost_after, on_line, period)
        finally:
            self._on_text = None

    def _monitor_until(self, end: float, next_line: float, lost_after: float, on_line, period: float) -> None:
        while time.monotonic() < end:
            until = min(end, next_line)
            for msg in self._pump(until):
                kind = msg.get_type()
                if kind == "MISSION_ITEM_REACHED":
                    on_line(f"reached mission item {msg.seq}")
                elif kind == "MISSION_CURRENT" and msg.seq != self._last_current:
                    self._last_current = msg.seq
                    on_line(f"current mission item {msg.seq}")
            if time.monotonic() >= next_line:
                silent = time.monotonic() - (self.state.last_heartbeat or 0)
                line = self.state.status_line()
                on_line(line if silent < lost_after else f"{line} | NO HEARTBEAT for {silent:.0f} s")
                next_line += period

    def wait_ready(self, seconds: float) -> bool:
        """Wait up to `seconds` for the vehicle's pre-arm checks to pass (SYS_STATUS health bit
        MAV_SYS_STATUS_PREARM_CHECK, as QGroundControl's "Ready To Fly"): an estimator aligning or
        a first GPS fix takes a moment after start-up.  True when ready, or when the vehicle does
        not report the bit (then arming tells); False on timeout (arming will say why)."""
        if self.state.prearm_ok:
            return True
        start = time.monotonic()
        heard_status = False
        announced = False
        for msg in self._pump(start + seconds):
            if msg.get_type() != "SYS_STATUS":
                if not heard_status and time.monotonic() - start > STATUS_SILENCE:
                    return True  # a vehicle that sends no SYS_STATUS: let arming answer
                continue
            heard_status = True
            if self.state.prearm_ok is None or self.state.prearm_ok:
                return True
            if not announced:
                self.log("waiting for the vehicle's pre-arm checks")
                announced = True
        return not heard_status

    def fly(self, items: list[PlanItem], max_time: float = 600.0, force_arm: bool = False) -> FlightSummary:
        """Upload, arm, start, follow until landed and disarmed; returns the summary.

        Raises GcsError when any step is refused, the vehicle goes silent (no HEARTBEAT for
        max(5 s, timeout)) or `max_time` passes; the summary so far is in the message.
        """
        took = self.upload_mission(items)
        self.log(f"uploaded {len(items)} items in {took:.2f} s")
        t0 = time.monotonic()
        tracker = FlightTracker(items, t0, self.state.vehicle_time)
        self._on_message = lambda msg, now: self._track(tracker, msg, now)
        try:
            if not force_arm:
                self.wait_ready(min(READY_TIMEOUT, max_time))
            self.arm(force=force_arm)
            self.start_mission()
            self.log("mission started")
            if not any(i.command in (MAV_CMD_NAV_LAND, MAV_CMD_NAV_RETURN_TO_LAUNCH) for i in items):
                self.log("note: the mission has no LAND or RETURN_TO_LAUNCH item; waiting for a landing anyway")
            lost_after = max(5.0, self.timeout)
            end = t0 + max_time
            while not tracker.done(self.state):
                now = time.monotonic()
                if now > end:
                    raise GcsTimeout(f"fly: not landed and disarmed after {max_time:g} s; "
                                     f"{len(tracker.reached)} of {len(items)} items reached")
                if now - (self.state.last_heartbeat or t0) > lost_after:
                    raise GcsTimeout(f"fly: lost system {self.sysid} (no HEARTBEAT for {lost_after:g} s); "
                                     f"{len(tracker.reached)} of {len(items)} items reached")
                for _ in self._pump(min(end, now + 0.2)):
                    if tracker.done(self.state):
                        break
            return tracker.summary(self.state, time.monotonic())
        finally:
            self._on_message = None

    def _track(self, tracker: FlightTracker, msg, now: float) -> None:
        line = tracker.update(msg, self.state, now)
        if line:
            self.log(line)
        if msg.get_type() == "HEARTBEAT" and self.state.mode != self._fly_mode:
            self._fly_mode = self.state.mode
            self.log(f"mode {self.state.mode}")


def _param_id(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


def _check_param_name(name: str) -> None:
    if not name or len(name) > 16 or not name.isascii():
        raise GcsUsageError(f"parameter name {name!r}: must be 1..16 ASCII characters")


def downloaded_mission(client: GcsClient, items: list[PlanItem]) -> Mission:
    """A Mission for writing what was downloaded, with the vehicle's home (asked for) if it has one."""
    home = client.request_home()
    if home is None:
        client.log(f"note: system {client.sysid} has no home position; the file's home is left unset")
        return Mission(items=items)
    return Mission(items=items, home=home_item(*home))
