"""The simulator's SIM_* fault parameters (sitl/faults.py SIM_PARAMS) over MAVLink's PARAM protocol.

    server = SimParamServer(world)               # the HIL server's targets link holds one
    replies = server.handle(frame)               # a checked Frame in; the frames to send back out

The simulator answers as its own system, SIM_PARAM_SYSID (250) component SIM_PARAM_COMPID (1), so a
ground station on the targets link (`quatstack sitl --targets-link`, `quatstack up` opens one)
lists and sets them like any vehicle's: PARAM_REQUEST_LIST / PARAM_REQUEST_READ -> PARAM_VALUE,
PARAM_SET -> PARAM_VALUE with the value now held (the fault starts at the world's time of that
instant), or a STATUSTEXT "SIM_X not set: why" and the unchanged PARAM_VALUE for a refused value.
Every value travels as MAV_PARAM_TYPE_REAL32 (switches and indices as whole floats). Requests for
another system (not 0, not SIM_PARAM_SYSID) are left alone.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from sitl.faults import SIM_PARAMS, SimParamError
from vocabulary import mavlink_codec as codec
from vocabulary.mavlink_codec import Packer

SIM_PARAM_SYSID, SIM_PARAM_COMPID = 250, 1
MAV_PARAM_TYPE_REAL32 = 9
MAV_SEVERITY_WARNING = 4

PARAM_VALUE = codec.message(mavlink.MAVLink_param_value_message)
PARAM_SET = codec.message(mavlink.MAVLink_param_set_message)
PARAM_REQUEST_READ = codec.message(mavlink.MAVLink_param_request_read_message)
PARAM_REQUEST_LIST = codec.message(mavlink.MAVLink_param_request_list_message)
STATUSTEXT = codec.message(mavlink.MAVLink_statustext_message)
CRC_EXTRA = {m.id: m.crc_extra for m in (PARAM_SET, PARAM_REQUEST_READ, PARAM_REQUEST_LIST)}
_NAMES = [p.name for p in SIM_PARAMS]


def _name(raw: bytes) -> str:
    return raw.split(b"\0", 1)[0].decode("ascii", "replace")


class SimParamServer:
    def __init__(self, world):
        self.world = world
        self.packer = Packer(SIM_PARAM_SYSID, SIM_PARAM_COMPID)

    def _value(self, index: int) -> bytes:
        name = _NAMES[index]
        return self.packer.pack(PARAM_VALUE, name.encode(), float(self.world.faults.params[name]),
                                MAV_PARAM_TYPE_REAL32, len(_NAMES), index)

    def _ours(self, target_system: int) -> bool:
        return target_system in (0, SIM_PARAM_SYSID)

    def handle(self, frame) -> list[bytes]:
        msgid = frame.msgid
        if msgid == PARAM_REQUEST_LIST.id:
            m = PARAM_REQUEST_LIST.decode(frame.payload)
            return [self._value(k) for k in range(len(_NAMES))] if self._ours(m.target_system) else []
        if msgid == PARAM_REQUEST_READ.id:
            m = PARAM_REQUEST_READ.decode(frame.payload)
            if not self._ours(m.target_system):
                return []
            name = _name(m.param_id)
            index = _NAMES.index(name) if name in _NAMES else m.param_index
            return [self._value(index)] if 0 <= index < len(_NAMES) and (name in _NAMES or not name) else []
        if msgid == PARAM_SET.id:
            m = PARAM_SET.decode(frame.payload)
            name = _name(m.param_id)
            if not self._ours(m.target_system) or name not in _NAMES:
                return []
            try:
                self.world.faults.set_param(name, m.param_value, self.world.t)
            except SimParamError as exc:
                text = f"{name} not set: {exc}".replace(f"{name}: ", "")[:50]
                return [self.packer.pack(STATUSTEXT, MAV_SEVERITY_WARNING, text.encode(), 0, 0),
                        self._value(_NAMES.index(name))]
            return [self._value(_NAMES.index(name))]
        return []
