"""Bad input on the simulator's sockets: the HIL link (TCP, the PX4 simulator API a flight stack
connects to) and the ground targets' UDP link, over real sockets into a real HilServer (real time,
one vehicle, one ground target) running in its own thread.

Property: whatever arrives, the event loop records no exception (asyncio closes a TCP connection
whose protocol raised, so the stack would lose its vehicle), the HIL link stays open and answers a
COMMAND_LONG with its COMMAND_ACK, the world keeps stepping (HIL_SENSOR time goes on), and the
targets link still obeys a joystick and still reports the target.
"""

from __future__ import annotations

import asyncio
import os
import socket
import threading
import time

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from fuzz_frames import MESSAGES, Mutator, field_values, for_us, frame, payload_from_fields  # noqa: E402
from missions.scenario import load_scenario  # noqa: E402
from sitl.hil_server import HilServer  # noqa: E402
from sitl.scenario import build_world  # noqa: E402

HANDLED = {"HIL_ACTUATOR_CONTROLS": mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS,
           "HEARTBEAT": mavlink.MAVLINK_MSG_ID_HEARTBEAT, "MANUAL_CONTROL": mavlink.MAVLINK_MSG_ID_MANUAL_CONTROL,
           "COMMAND_LONG": mavlink.MAVLINK_MSG_ID_COMMAND_LONG, "COMMAND_INT": mavlink.MAVLINK_MSG_ID_COMMAND_INT}
LIKELY = {"command": (511, 512), "param1": (115.0,), "target": (200, 201)}  # what the simulator answers
FUZZ = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


class Simulator:
    """A HilServer serving hopf_static (one drone, one UGV) in real time in a thread."""

    def __init__(self):
        scenario = load_scenario("hopf_static")
        self.world = build_world(scenario)
        self.errors: list[str] = []  # every exception the event loop was told of
        self.ready = threading.Event()
        self.thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)
        self.thread.start()
        assert self.ready.wait(10.0)

    async def _main(self):
        loop = asyncio.get_running_loop()
        loop.set_exception_handler(lambda _, ctx: self.errors.append(f"{ctx.get('message')}: {ctx.get('exception')!r}"))
        self.loop = loop
        self.server = HilServer(self.world, base_port=0, realtime=True, targets_link="udpin:127.0.0.1:0")
        self.ports = await self.server.start()
        self.ready.set()
        await self.server.run()

    def stop(self):
        self.loop.call_soon_threadsafe(self.server.stop)
        self.thread.join(10.0)


class Stack:
    """A fake flight stack on the HIL link: sends what it is told to, reads everything."""

    def __init__(self, port: int):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.nonce = 0
        self.send(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3).pack(self.mav))

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def messages(self, until, timeout: float = 5.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.sock.settimeout(max(0.01, end - time.monotonic()))
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                return
            if not data:
                return  # the simulator closed the link
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA" and until(m):
                    return m

    def answers(self) -> bool:
        """A COMMAND_LONG from a fresh component id gets its COMMAND_ACK (to that component).  Sent
        three times, 0.5 s apart: on a byte stream a truncated frame before it may swallow one copy
        (the parser waits for the length its header promised) before it resynchronises."""
        self.nonce = self.nonce % 200 + 1
        compid = self.nonce
        request = mavlink.MAVLink_command_long_message(1, 200, 512, 0, 115, 0, 0, 0, 0, 0, 0).pack(
            mavlink.MAVLink(None, srcSystem=1, srcComponent=compid))
        for _ in range(3):
            self.send(request)
            if self.messages(lambda m: m.get_type() == "COMMAND_ACK" and m.target_component == compid, 0.5):
                return True
        return False

    def sensor_time(self) -> int:
        return self.messages(lambda m: m.get_type() == "HIL_SENSOR").time_usec


@pytest.fixture(scope="module")
def simulator():
    sim = Simulator()
    stack = Stack(sim.ports[0])
    assert stack.answers()
    yield sim, stack
    stack.sock.close()
    sim.stop()


def test_every_message_id_and_mutation_on_the_hil_link(simulator):
    sim, stack = simulator
    mutator = Mutator(seed=4)
    for n, msgid in enumerate(MESSAGES):
        stack.send(frame(msgid, for_us(msgid, mutator.rng.randbytes(60)[:MESSAGES[msgid].unpacker.size])))
        stack.send(mutator.packet())
        if n % 30 == 29:
            assert stack.answers(), f"no answer after message id {msgid}: {sim.errors}"
    t0 = stack.sensor_time()
    assert stack.answers()
    assert stack.sensor_time() > t0  # the world still steps
    assert sim.errors == []


@pytest.mark.parametrize("name", sorted(HANDLED))
def test_every_field_of_what_the_simulator_reads(simulator, name):
    sim, stack = simulator
    msgid = HANDLED[name]

    @FUZZ
    @given(values=field_values(msgid, LIKELY), cut=st.integers(0, 8))
    def one(values, cut):
        payload = payload_from_fields(msgid, values)
        stack.send(frame(msgid, payload[:len(payload) - cut] or payload))
        assert stack.answers(), values
        assert sim.errors == [], values

    one()


def test_the_targets_link_survives_garbage_and_still_obeys_a_joystick(simulator):
    sim, _ = simulator
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect(sim.server.targets_address)
    mutator = Mutator(seed=5, msgids=[mavlink.MAVLINK_MSG_ID_MANUAL_CONTROL, mavlink.MAVLINK_MSG_ID_HEARTBEAT])
    for _ in range(2000):
        sock.send(mutator.packet())
    target = sim.world.targets[0]
    x0 = target.p[0]
    stick = mavlink.MAVLink_manual_control_message(200, 1000, 0, 0, 0, 0).pack(mavlink.MAVLink(None, 255, 190))
    end = time.monotonic() + 3.0
    while time.monotonic() < end and target.p[0] - x0 < 0.05:
        sock.send(stick)
        time.sleep(0.05)
    assert target.p[0] - x0 >= 0.05  # driven north by the stick
    sock.settimeout(2.0)
    parser = mavlink.MAVLink(None)
    heard = set()
    while "GLOBAL_POSITION_INT" not in heard:
        heard |= {m.get_type() for m in parser.parse_buffer(sock.recv(65536)) or []}
    sock.close()
    assert sim.errors == []
