"""The fast MAVLink codec of the per-tick messages, shared by the simulator and the bridges.

    HIL_SENSOR = message(mavlink.MAVLink_hil_sensor_message)   # or one of the constants below
    frame = Packer(sysid, compid).pack(HIL_SENSOR, time_usec, xacc, ..., id)
    for item in FrameParser(records=[HIL_ACTUATOR_CONTROLS]).feed(data): ...
    fast = FastLink(mav, hot=[mavlink.MAVLink_hil_sensor_message, ...])  # a pymavlink link's fast path

Contract
--------
`Message` is one message's wire layout read off its pymavlink class: id, crc_extra, pymavlink's own
struct, and a `record` named tuple with pymavlink's field names and order (arrays as tuples).
`Message.encode(*fields)` takes the fields in pymavlink's constructor order and returns the whole
payload; `Message.decode(payload)` returns the record (a short payload is zero-extended, a long one
cut to the known fields).

`Packer(sysid, compid, seq=0).pack(message, *fields)` returns the MAVLink 2 frame pymavlink's
`mav.<name>_send` would write: header, payload with its trailing zero bytes cut (one kept),
CRC-16/MCRF4XX over header, payload and crc_extra.  The packer owns the sequence number (0..255,
wrapping; MAVLink counts it per sender and link).

`FrameParser(records=(), crc_extra=None, on_bad=None).feed(data)` takes any chunk of a byte stream
and returns what is complete in it, in stream order, keeping partial frames for the next call: the
decoded record for an unsigned frame of a `records` message, a `Frame` (ids, sequence, payload as
received, the whole raw frame) for any other frame whose CRC checks against `crc_extra`
(pymavlink's table by default).  MAVLink 2 (signed or not; signatures are not verified here) and
MAVLink 1 are framed; bytes that start no valid frame (garbage, a bad CRC, an unknown id) are
skipped up to the next magic byte, as the C library does, counted, and passed to `on_bad`.

`FastLink(mav, hot, bad_data=None)` is that parser in front of a pymavlink `mav`: `feed` returns
records for the `hot` classes and pymavlink's own message objects for every other frame (signed
frames included, so pymavlink checks their signature); `pack(cls, *fields)` packs on `mav`'s
sequence number and identity (pymavlink packs when it signs); `pack_message(msg)` lets pymavlink
pack a message object, counting the sequence as `mav.send` does.

Why: pymavlink builds a full object per frame and walks the stream byte-wise (about 10 us to pack
and 15 us to parse a HIL_SENSOR here), a large part of a 250 Hz lockstep exchange.  Here each
message gets an encoder and a decoder generated from pymavlink's field tables (one struct call,
no per-field loop), the header is one struct call and the CRC is fastcrc's C function (pymavlink's
own dependency), with the stdlib's binascii.crc_hqx on bit-reflected bytes as the fallback.
tests/test_mavlink_codec.py checks every message used here against pymavlink byte for byte, both
ways and on any chunking.  It imports only pymavlink and the standard library.
"""

from __future__ import annotations

import binascii
import struct
from collections import namedtuple
from functools import lru_cache

from pymavlink.dialects.v20 import common as _dialect
from pymavlink.generator import mavcrc

MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
INCOMPAT_SIGNED = 0x01
SIGNATURE_LEN = 13
_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_EXTRA_BYTE = [bytes((i,)) for i in range(256)]

# --- CRC-16/MCRF4XX -------------------------------------------------------------------------------
if mavcrc.mcrf4xx is not None:  # fastcrc, installed with pymavlink
    _mcrf4xx = mavcrc.mcrf4xx

    def crc16_mcrf4xx(data: bytes) -> int:
        return _mcrf4xx(data, 0xFFFF)
else:  # pragma: no cover - pymavlink without fastcrc
    # the bit-reflected CRC-16/CCITT: reflect the input bytes, run binascii's C loop, reflect back
    _REVERSED_BITS = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))

    def crc16_mcrf4xx(data: bytes) -> int:
        c = binascii.crc_hqx(data.translate(_REVERSED_BITS), 0xFFFF)
        return (_REVERSED_BITS[c & 0xFF] << 8) | _REVERSED_BITS[c >> 8]


def crc_extra_table() -> dict[int, int]:
    """crc_extra of every message of the common dialect (pymavlink's table), by message id."""
    return {msgid: cls.crc_extra for msgid, cls in _dialect.mavlink_map.items()}


# --- one message's layout -------------------------------------------------------------------------
class Message:
    """One message's wire layout, read off its pymavlink class (see the module docstring)."""

    def __init__(self, cls):
        self.cls, self.id, self.crc_extra = cls, cls.id, cls.crc_extra
        self.name = cls.msgname
        self.struct = cls.unpacker  # pymavlink's own: little endian, fields sorted by size, extensions last
        self.size = self.struct.size
        self.extra_byte = _EXTRA_BYTE[self.crc_extra]
        self.record = namedtuple(self.name.lower(), cls.fieldnames)
        self.encode, self.decode = _generated_codec(self, cls)

    def __repr__(self) -> str:
        return f"Message({self.name}, id {self.id})"


def _generated_codec(message: Message, cls):
    """An encoder and a decoder written for this message's fields, as namedtuple writes its class:
    one struct call each way, arrays spliced in place, no per-field loop at run time."""
    names = list(cls.fieldnames)
    args = [f"f{k}" for k in range(len(names))]
    wire, at, spans = [], 0, {}
    for name, length in zip(cls.ordered_fieldnames, cls.array_lengths):
        is_text = cls.fieldtypes[names.index(name)] == "char"  # char[n] is one 's' value
        n = 1 if length == 0 or is_text else length
        k = names.index(name)
        wire.append(f"*f{k}" if n > 1 else f"f{k}")
        spans[name] = f"v[{at}:{at + n}]" if n > 1 else f"v[{at}]"
        at += n
    in_order = [spans[name] for name in names] == [f"v[{k}]" for k in range(len(names))]
    fields = "_new(_record, v)" if in_order else f"_record({', '.join(spans[name] for name in names)})"
    source = (f"def encode({', '.join(args)}):\n"
              f"    return _pack({', '.join(wire)})\n"
              f"def decode(payload):\n"
              f"    if len(payload) != _size:\n"
              f"        payload = payload[:_size] if len(payload) > _size else payload + bytes(_size - len(payload))\n"
              f"    v = _unpack(payload)\n"
              f"    return {fields}\n")
    scope = {"_pack": message.struct.pack, "_unpack": message.struct.unpack, "_size": message.size,
             "_record": message.record, "_new": tuple.__new__}
    exec(source, scope)  # noqa: S102 - the source is built above from pymavlink's field tables only
    encode, decode = scope["encode"], scope["decode"]
    encode.__doc__ = f"{message.name} fields ({', '.join(names)}) -> payload"
    decode.__doc__ = f"{message.name} payload -> record"
    return encode, decode


@lru_cache(maxsize=None)
def message(cls) -> Message:
    """The layout of a pymavlink message class (built once per class)."""
    return Message(cls)


HEARTBEAT = message(_dialect.MAVLink_heartbeat_message)
LOCAL_POSITION_NED = message(_dialect.MAVLink_local_position_ned_message)
GLOBAL_POSITION_INT = message(_dialect.MAVLink_global_position_int_message)
COMMAND_INT = message(_dialect.MAVLink_command_int_message)
COMMAND_LONG = message(_dialect.MAVLink_command_long_message)
COMMAND_ACK = message(_dialect.MAVLink_command_ack_message)
HIL_ACTUATOR_CONTROLS = message(_dialect.MAVLink_hil_actuator_controls_message)
HIL_SENSOR = message(_dialect.MAVLink_hil_sensor_message)
HIL_GPS = message(_dialect.MAVLink_hil_gps_message)
HIL_STATE_QUATERNION = message(_dialect.MAVLink_hil_state_quaternion_message)
ODOMETRY = message(_dialect.MAVLink_odometry_message)
BATTERY_STATUS = message(_dialect.MAVLink_battery_status_message)
MANUAL_CONTROL = message(_dialect.MAVLink_manual_control_message)


# --- frames out -------------------------------------------------------------------------------------
def frame_v2(message: Message, payload: bytes, seq: int, sysid: int, compid: int) -> bytes:
    """The MAVLink 2 frame of a whole payload: trailing zeros cut (one byte kept), CRC appended."""
    payload = payload.rstrip(b"\0") or payload[:1]
    msgid = message.id
    head = _HEADER_V2.pack(MAGIC_V2, len(payload), 0, 0, seq, sysid, compid, msgid & 0xFFFF, msgid >> 16)
    body = head + payload
    return body + crc16_mcrf4xx(body[1:] + message.extra_byte).to_bytes(2, "little")


class Packer:
    """Frames one sender's messages; `seq` counts 0..255 and wraps, as in pymavlink."""

    __slots__ = ("sysid", "compid", "seq")

    def __init__(self, sysid: int = 1, compid: int = 1, seq: int = 0):
        self.sysid, self.compid, self.seq = sysid, compid, seq

    def pack(self, message: Message, *fields) -> bytes:
        """The frame of `message` with `fields` in pymavlink's constructor order."""
        seq = self.seq
        self.seq = (seq + 1) & 0xFF
        return frame_v2(message, message.encode(*fields), seq, self.sysid, self.compid)

    def frame(self, message: Message, payload: bytes) -> bytes:
        """The frame of an encoded payload, on this packer's next sequence number."""
        seq = self.seq
        self.seq = (seq + 1) & 0xFF
        return frame_v2(message, payload, seq, self.sysid, self.compid)


# --- frames in ---------------------------------------------------------------------------------------
class Frame:
    """A checked frame not decoded here: ids, sequence, payload as received, the raw frame."""

    __slots__ = ("msgid", "sysid", "compid", "seq", "payload", "raw", "signed")

    def __init__(self, msgid, sysid, compid, seq, payload, raw, signed=False):
        self.msgid, self.sysid, self.compid, self.seq = msgid, sysid, compid, seq
        self.payload, self.raw, self.signed = payload, raw, signed

    def __repr__(self) -> str:
        return f"Frame(msgid={self.msgid}, sysid={self.sysid}, compid={self.compid}, seq={self.seq})"


class FrameParser:
    """Splits a byte stream into records and frames; see the module docstring."""

    def __init__(self, records=(), crc_extra: dict[int, int] | None = None, on_bad=None):
        self._records = {m.id: m for m in records}
        self._crc = dict(crc_extra if crc_extra is not None else crc_extra_table())
        self._crc.update({m.id: m.crc_extra for m in records})
        self._rest = b""
        self.on_bad = on_bad  # callable(bytes) for skipped bytes
        self.crc_errors = 0  # frames dropped for a bad CRC or an unknown message id
        self.bytes_skipped = 0  # bytes skipped in all (garbage and dropped frames' first bytes)
        self.framed = 0  # Frames (not records) in the last feed's answer

    def feed(self, data: bytes) -> list:
        buf = self._rest + data if self._rest else data
        out = []
        framed = 0
        crc_table, records, crc, header = self._crc, self._records, crc16_mcrf4xx, _HEADER_V2.unpack_from
        pos, end = 0, len(buf)
        while pos < end:
            magic = buf[pos]
            if magic == MAGIC_V2:
                if end - pos < 12:
                    break
                _, n, incompat, _, seq, sysid, compid, low, high = header(buf, pos)
                size = 12 + n + (SIGNATURE_LEN if incompat & INCOMPAT_SIGNED else 0)
                if end - pos < size:
                    break
                msgid = low | high << 16
                payload_at = pos + 10
                crc_at = payload_at + n
            elif magic == MAGIC_V1:
                if end - pos < 8:
                    break
                n, incompat = buf[pos + 1], 0
                crc_at = pos + 6 + n
                size = 8 + n
                if end - pos < size:
                    break
                msgid = buf[pos + 5]
                payload_at, seq, sysid, compid = pos + 6, buf[pos + 2], buf[pos + 3], buf[pos + 4]
            else:
                nxt = _next_magic(buf, pos + 1)
                self._skip(buf, pos, nxt)
                pos = nxt
                continue
            extra = crc_table.get(msgid)
            if (extra is not None and not incompat & ~INCOMPAT_SIGNED
                    and crc(buf[pos + 1:crc_at] + _EXTRA_BYTE[extra]) == buf[crc_at] | buf[crc_at + 1] << 8):
                record = records.get(msgid)
                if record is not None and not incompat:
                    out.append(record.decode(buf[payload_at:crc_at]))
                else:
                    out.append(Frame(msgid, sysid, compid, seq, buf[payload_at:crc_at], buf[pos:pos + size],
                                     bool(incompat)))
                    framed += 1
                pos += size
                continue
            self.crc_errors += 1
            self._skip(buf, pos, pos + 1)  # resynchronise on the next magic byte
            pos += 1
        self._rest = buf[pos:] if pos < end else b""
        self.framed = framed
        return out

    @property
    def pending(self) -> bytes:
        """Bytes of an incomplete frame kept for the next feed."""
        return self._rest

    def _skip(self, buf: bytes, start: int, stop: int) -> None:
        self.bytes_skipped += stop - start
        if self.on_bad is not None:
            self.on_bad(buf[start:stop])


def _next_magic(buf: bytes, start: int) -> int:
    found = [j for j in (buf.find(MAGIC_V2, start), buf.find(MAGIC_V1, start)) if j >= 0]
    return min(found) if found else len(buf)


# --- a pymavlink link's fast path ------------------------------------------------------------------
class FastLink:
    """Fast decode/encode of `hot` message classes on one pymavlink `mav` (see the module docstring)."""

    def __init__(self, mav, hot, bad_data=None):
        self.mav = mav
        self.messages = {cls.id: message(cls) for cls in hot}
        self.parser = FrameParser(self.messages.values(), on_bad=bad_data)

    @property
    def buffer(self) -> bytes:
        return self.parser.pending

    def feed(self, data: bytes) -> list:
        """Complete messages in `data` (plus what was left over), in stream order."""
        parser = self.parser
        out = parser.feed(data)
        if not parser.framed:
            return out
        parse = self.mav.parse_buffer
        return [m for item in out for m in ((parse(item.raw) or ()) if type(item) is Frame else (item,))]

    def pack(self, cls, *fields) -> bytes:
        """The MAVLink 2 frame of message `cls` with `fields` (pymavlink constructor order)."""
        mav = self.mav
        layout = self.messages.get(cls.id)
        if layout is None or mav.signing.sign_outgoing:
            return self.pack_message(cls(*fields))
        seq = mav.seq
        mav.seq = (seq + 1) & 0xFF
        return frame_v2(layout, layout.encode(*fields), seq, mav.srcSystem, mav.srcComponent)

    def pack_message(self, msg) -> bytes:
        """A pymavlink message packed by pymavlink, counting the sequence as `mav.send` would."""
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data
