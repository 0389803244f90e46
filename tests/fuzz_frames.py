"""Hostile MAVLink for the fuzz tests and bench/fuzz.py: CRC-valid frames of any message id with any
payload, frames built field by field from extreme values, and the mutations a bad radio or a bad
client produces (truncated, oversize, wrong length byte, bad CRC, bursts, garbage).

    frame(msgid, payload)                  # a MAVLink 2 frame whose CRC is right for `payload`
    frame_v1(msgid, payload)               # the same in MAVLink 1 (msgid < 256)
    layout(msgid)                          # [(field, struct code, count, offset)] in wire order
    payload_from_fields(msgid, values)     # {field: value} -> payload bytes (missing fields random)
    field_values(msgid)                    # a hypothesis strategy of {field: value}, extremes first
    Mutator(seed).packet()                 # one mutated datagram (bench/fuzz.py's source)

Message definitions are pymavlink's (the common dialect the processes speak), so every id pymavlink
knows is covered and nothing is written out by hand.  This is a helper module for the tests and the
bench, not a test.
"""

from __future__ import annotations

import math
import os
import random
import struct

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

MESSAGES = dict(sorted(mavlink.mavlink_map.items()))  # msgid -> pymavlink message class
MAX_PAYLOAD = 255
FUZZ_SYSID, FUZZ_COMPID = 250, 190  # the fuzzer's own ids (not a GCS's 255, not the vehicle's 1)

_INT_RANGES = {"b": (-2**7, 2**7 - 1), "B": (0, 2**8 - 1), "h": (-2**15, 2**15 - 1), "H": (0, 2**16 - 1),
               "i": (-2**31, 2**31 - 1), "I": (0, 2**32 - 1), "q": (-2**63, 2**63 - 1), "Q": (0, 2**64 - 1)}
SPECIAL_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 3.4e38, -3.4e38, 1e-45, 1.0, -1.0)


def _crc(body: bytes, crc_extra: int) -> bytes:
    crc = mavutil.x25crc(body)
    crc.accumulate(bytes([crc_extra]))
    return struct.pack("<H", crc.crc)


def crc_extra(msgid: int) -> int:
    cls = MESSAGES.get(msgid)
    return cls.crc_extra if cls is not None else 0


def frame(msgid: int, payload: bytes, seq: int = 0, sysid: int = FUZZ_SYSID, compid: int = FUZZ_COMPID) -> bytes:
    """A MAVLink 2 frame of `payload` (any length up to 255) whose CRC is right for msgid's CRC extra."""
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq & 0xFF, sysid, compid,
                         msgid & 0xFFFF, msgid >> 16)
    return header + payload + _crc(header[1:] + payload, crc_extra(msgid))


def frame_v1(msgid: int, payload: bytes, seq: int = 0, sysid: int = FUZZ_SYSID, compid: int = FUZZ_COMPID) -> bytes:
    header = struct.pack("<BBBBBB", 0xFE, len(payload), seq & 0xFF, sysid, compid, msgid & 0xFF)
    return header + payload + _crc(header[1:] + payload, crc_extra(msgid))


def layout(msgid: int) -> list[tuple[str, str, int, int]]:
    """(field, struct code, element count, byte offset) of each field, in wire order."""
    cls = MESSAGES[msgid]
    codes = []
    fmt = cls.unpacker.format[1:]
    i = 0
    while i < len(fmt):  # "<fff8sH": counts before codes
        j = i
        while fmt[j].isdigit():
            j += 1
        codes.append((int(fmt[i:j]) if j > i else 1, fmt[j]))
        i = j + 1
    out, offset = [], 0
    for name, (count, code) in zip(cls.ordered_fieldnames, codes):
        size = count if code == "s" else struct.calcsize("<" + code) * count
        out.append((name, code, count, offset))
        offset += size
    return out


def payload_size(msgid: int) -> int:
    return MESSAGES[msgid].unpacker.size


def _pack_field(code: str, count: int, value) -> bytes:
    if code == "s":
        data = value if isinstance(value, bytes) else str(value).encode("latin-1", "replace")
        return data[:count].ljust(count, b"\0")
    values = list(value) if isinstance(value, (list, tuple)) else [value] * count
    values = (values + [0] * count)[:count]
    if code in "fd":
        return struct.pack(f"<{count}{code}", *(float(v) for v in values))
    lo, hi = _INT_RANGES[code]
    return struct.pack(f"<{count}{code}", *(min(hi, max(lo, int(v))) for v in values))


def payload_from_fields(msgid: int, values: dict, rng: random.Random | None = None) -> bytes:
    """The payload of `values` (a field missing from it is random bytes); full length, not truncated."""
    rng = rng or random.Random(0)
    out = bytearray(rng.getrandbits(8) for _ in range(payload_size(msgid)))
    for name, code, count, offset in layout(msgid):
        if name in values:
            data = _pack_field(code, count, values[name])
            out[offset:offset + len(data)] = data
    return bytes(out)


def for_us(msgid: int, payload: bytes, sysid: int = 1, compid: int = 1) -> bytes:
    """`payload` with its target_system / target_component (or MANUAL_CONTROL's `target`) set to the
    vehicle's, so that the handler behind the filter is reached."""
    out = bytearray(payload)
    for name, _, _, offset in layout(msgid):
        if offset < len(out) and name in ("target_system", "target"):
            out[offset] = sysid
        elif offset < len(out) and name == "target_component":
            out[offset] = compid
    return bytes(out)


# ---------------------------------------------------------------- hypothesis


def field_values(msgid: int, likely: dict | None = None):
    """A hypothesis strategy of {field: value} for message `msgid`: each field drawn from its type's
    extremes (0, the limits, NaN, +-inf) or anywhere in its range; targets mostly the vehicle's;
    a field named in `likely` (e.g. command: the ids a handler answers, param_id: the names it
    holds) half the time from those values, so that the deep paths are reached."""
    from hypothesis import strategies as st
    likely = likely or {}

    def one(code: str):
        if code in "fd":
            return st.one_of(st.sampled_from(SPECIAL_FLOATS), st.floats(width=32 if code == "f" else 64))
        lo, hi = _INT_RANGES[code]
        return st.one_of(st.sampled_from((lo, hi, 0, 1, hi // 2)), st.integers(lo, hi))

    fields = {}
    for name, code, count, _ in layout(msgid):
        if name in ("target_system", "target", "target_component"):
            fields[name] = st.one_of(st.sampled_from((0, 1)), st.integers(0, 255))
        elif code == "s":
            fields[name] = st.binary(min_size=0, max_size=count)
        elif count > 1:
            fields[name] = st.lists(one(code), min_size=count, max_size=count)
        else:
            fields[name] = one(code)
        if name in likely:
            fields[name] = st.one_of(st.sampled_from(sorted(likely[name])), fields[name])
    return st.fixed_dictionaries(fields)


# ---------------------------------------------------------------- mutation (the bench)


class Mutator:
    """Mutated datagrams from a seeded random: each `packet()` is one of the kinds in KINDS."""

    KINDS = ("random payload", "extreme fields", "truncated", "oversize", "wrong length byte", "bad crc",
             "mavlink1", "burst", "garbage")

    def __init__(self, seed: int = 0, msgids=None, for_sysid: int = 1):
        self.rng = random.Random(seed)
        self.msgids = sorted(msgids if msgids is not None else MESSAGES)
        self.for_sysid = for_sysid
        self.seq = 0
        self.counts = dict.fromkeys(self.KINDS, 0)

    def _payload(self, msgid: int) -> bytes:
        rng = self.rng
        values = {}
        for name, code, count, _ in layout(msgid):
            if rng.random() < 0.5:
                if code in "fd":
                    values[name] = [rng.choice(SPECIAL_FLOATS) for _ in range(count)]
                elif code == "s":
                    values[name] = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, count)))
                else:
                    lo, hi = _INT_RANGES[code]
                    values[name] = [rng.choice((lo, hi, 0, 1)) for _ in range(count)]
        return for_us(msgid, payload_from_fields(msgid, values, rng), self.for_sysid)

    def _frame(self, msgid: int, payload: bytes) -> bytes:
        self.seq += 1
        return frame(msgid, payload, self.seq)

    def packet(self) -> bytes:
        rng = self.rng
        kind = rng.choice(self.KINDS)
        self.counts[kind] += 1
        msgid = rng.choice(self.msgids)
        size = payload_size(msgid)
        if kind == "random payload":
            return self._frame(msgid, for_us(msgid, rng.randbytes(size), self.for_sysid))
        if kind == "extreme fields":
            return self._frame(msgid, self._payload(msgid))
        if kind == "truncated":
            whole = self._frame(msgid, self._payload(msgid))
            return whole[:rng.randint(1, len(whole) - 1)]
        if kind == "oversize":
            return self._frame(msgid, self._payload(msgid) + rng.randbytes(rng.randint(1, MAX_PAYLOAD - size))
                               if size < MAX_PAYLOAD else self._payload(msgid))
        if kind == "wrong length byte":
            whole = bytearray(self._frame(msgid, self._payload(msgid)))
            whole[1] = rng.randint(0, 255)
            return bytes(whole)
        if kind == "bad crc":
            whole = bytearray(self._frame(msgid, self._payload(msgid)))
            whole[-1] ^= 1 + rng.getrandbits(7)
            return bytes(whole)
        if kind == "mavlink1":
            small = rng.choice([m for m in self.msgids if m < 256] or [0])
            return frame_v1(small, self._payload(small)[:rng.randint(0, payload_size(small))], self.seq)
        if kind == "burst":
            return b"".join(self._frame(m, self._payload(m)) for m in rng.choices(self.msgids, k=rng.randint(2, 8)))
        return rng.randbytes(rng.randint(1, 600))
