"""Bad datagrams on the companion's armband socket, over real UDP into the onboard process (the
vehicle harness with `--armband`): random bytes, JSON that is not a record, records with wrong,
missing, extra, huge, NaN or infinite fields, deep nesting.

Property: every datagram is accounted for (received = fed + rejected + stale + waiting: none lost
to an exception in the protocol), a refused one has a one-line reason, and a good sample sent
afterwards is still fed to the vehicle.
"""

from __future__ import annotations

import json
import socket
import time

import pytest
from hypothesis import HealthCheck, example, given, settings, strategies as st

from companion.armband import RECORD_FIELDS, ArmbandSample, encode_datagram
from vehicle_harness import Harness

FUZZ = settings(max_examples=80, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
GOOD = ArmbandSample(t=0.0, q=(1.0, 0.0, 0.0, 0.0), gyro=None, accel=None, emg=(0,) * 8, pose=0)
json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(), st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=9), st.dictionaries(st.text(max_size=5), inner, max_size=4)),
    max_leaves=20)
records = st.dictionaries(st.one_of(st.sampled_from(RECORD_FIELDS), st.text(max_size=6)), json_values, max_size=7)
datagrams = st.one_of(
    st.binary(max_size=300),
    records.map(lambda r: json.dumps(r).encode()),  # NaN and Infinity included, as Python writes them
    json_values.map(lambda v: json.dumps(v).encode()),
    st.integers(1, 30_000).map(lambda n: b"[" * n + b"]" * n),  # nesting deeper than the parser goes
    st.integers(1, 5000).map(lambda n: b'{"t": 1%s}' % (b"0" * n)),  # a number of thousands of digits
)


def accounted(link) -> int:
    return link.fed + link.rejected + link.stale + link.waiting


@pytest.fixture(scope="module")
def armband(tmp_path_factory):
    h = Harness(tmp_path_factory.mktemp("armband") / "state", armband="udpin:127.0.0.1:0").start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect(h.process.armband.address)
    yield h, sock
    sock.close()
    h.stop()


def settle(link, count: int) -> None:
    end = time.monotonic() + 5.0
    while link.received < count and time.monotonic() < end:
        time.sleep(0.002)


@FUZZ
@given(data=datagrams)
@example(data=b"[" * 30_000 + b"]" * 30_000)  # found: RecursionError out of json.loads
@example(data=b'{"t": 1%s}' % (b"0" * 400))  # found: OverflowError, an int no float holds
@example(data=b'{"t": 0, "q": [1%s, 0, 0, 0]}' % (b"0" * 400))
def test_every_bad_datagram_is_refused_with_a_reason_and_good_ones_still_feed(armband, data):
    h, sock = armband
    link = h.process.armband
    received, rejected = link.received, link.rejected
    sock.send(data)
    settle(link, received + 1)
    assert link.received == received + 1
    assert accounted(link) == link.received, f"a datagram was lost: {data[:80]!r}"
    if link.rejected > rejected:
        assert link.last_error and "\n" not in link.last_error
    fed = link.fed
    t = time.monotonic() + 100.0  # always newer than anything fed before
    sock.send(encode_datagram(ArmbandSample(t, GOOD.q, None, None, GOOD.emg, GOOD.pose)))
    settle(link, received + 2)
    assert link.fed == fed + 1


def test_deep_nesting_is_refused_whatever_the_recursion_limit():
    """Refused by its depth before json.loads, not by the RecursionError it raises only at the
    default limit: raised (hypothesis raises it while a test runs), json.loads parses all 30,000
    levels."""
    import sys
    from companion.armband import decode_datagram
    deep = b"[" * 30_000 + b"]" * 30_000
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(100_000)
    try:
        with pytest.raises(ValueError, match="nested deeper than"):
            decode_datagram(deep)
    finally:
        sys.setrecursionlimit(old)
