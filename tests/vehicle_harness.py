"""A vehicle flying for real without the other processes: the onboard process (OnboardProcess:
Onboard + Vehicle + MavlinkServer + the one tick) on the in-process `local` bridge.

    with Harness(tmp_path) as h:                # starts a thread running one asyncio loop
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{h.port}")  # the server's udpin port
        ...                                     # drive it over real UDP; h.truth() is ground truth

The loop is the onboard process's own (companion/process.py), its bridge the local one
(firmware_bridge/local.py): the built-in physics steps in lockstep with the onboard tick, as
fast as the machine allows (or `speed` x real time), yielding to the event loop after every
frame so the MAVLink server (bound to a free loopback port) answers while the vehicle flies.
Sensors come from the simulated world: IMU every tick, motion capture (the estimator's pose) at
`mocap_rate` (None: none, the estimator `auto`), GPS at 10 Hz (for GPS_RAW_INT and the GPS health
bit). `fixed_origin=False` starts the process without an origin (no --origin: auto). `bridge.deliver_mocap = False`
cuts the motion capture (the position-loss failsafe); `truth_log` keeps (t, position) of every tick.
`armband="udpin:127.0.0.1:0"` opens the process's armband socket (h.process.armband.address).
This is a helper module for the tests, not a test.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
from pathlib import Path

import pytest

from companion.mavlink_server import MavlinkServer
from companion.modes.registry import MODES
from companion.process import OnboardProcess
from companion.vehicle import Vehicle
from firmware_bridge.base import BridgeError
from firmware_bridge.local import LocalSim
from missions.gcs_client import (CommandRejected, GcsClient, GcsTimeout, Telemetry, decode_param_bytes,
                                 encode_param_value, mavutil, open_connection, param_value_bytes)
from missions.runner import vehicle_model
from sitl.scenario import build_world
from missions.scenario import scenario_from_dict

from conftest import ORIGIN  # noqa: E402  (the tests' geodetic origin)


class Harness:
    def __init__(self, state_dir: str | Path, links: list[str] | None = None, controller: str = "state_feedback",
                 airframe: str = "thesis_quad", params: dict | None = None, speed: float | None = None,
                 sysid: int = 1, mocap_rate: float | None = 100.0, gps: bool = True, start_position=(0.0, 0.0, 0.0),
                 modes=MODES, fixed_origin: bool = True, armband: str | None = None, peer: str | None = None,
                 key: bytes | None = None):
        self.state_dir = Path(state_dir)
        self.armband = armband  # udpin:HOST:PORT of the process's armband socket (None: none)
        self.peer = peer  # the process's peer link (companion/peer_link.py), None: none
        self.key = key  # the MAVLink 2 signing key of every link (companion/signing.py), None: none
        self.links = links or ["udpin:127.0.0.1:0"]
        self.controller, self.airframe, self.params = controller, airframe, dict(params or {})
        self.speed, self.sysid, self.mocap_rate, self.gps = speed, sysid, mocap_rate, gps
        self.start_position = start_position
        self.fixed_origin = fixed_origin
        self.modes = modes
        self.truth_log: list[tuple[float, tuple]] = []
        self.error: BaseException | None = None
        self._ready = threading.Event()
        self._thread: threading.Thread | None = None
        self.loop: asyncio.AbstractEventLoop | None = None
        self._build()

    # -- life cycle

    def start(self, timeout: float = 10.0) -> "Harness":
        self._thread = threading.Thread(target=self._thread_main, name="vehicle-harness", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            self.stop()
            raise RuntimeError("harness did not start")
        if self.error is not None:
            raise self.error
        return self

    def stop(self, timeout: float = 10.0) -> None:
        """Stop the loop; an exception any MAVLink handler raised meanwhile fails the test here."""
        self.bridge.stop()
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                raise RuntimeError("harness thread did not stop")
            self._thread = None
        errors = self.process.handler_errors
        if errors:
            raise AssertionError(f"MAVLink handlers raised {len(errors)} time(s): {errors[:3]}")

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    @property
    def port(self) -> int:
        """The local port of the first link (the udpin a test's client sends to)."""
        return self.server.addresses[0][1]

    @property
    def vehicle(self) -> Vehicle:
        return self.process.vehicle

    @property
    def server(self) -> MavlinkServer:  # the process's: a restart builds a new one
        return self.process.server

    @property
    def onboard(self):
        return self.process.onboard

    def truth(self):
        return self._sim.body.state

    def call(self, fn, timeout: float = 5.0):
        """Run fn() in the harness's loop thread and return its result (for changes mid-flight)."""
        fut = asyncio.run_coroutine_threadsafe(_call(fn), self.loop)
        return fut.result(timeout)

    # -- the loop

    def _thread_main(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # reported to the test thread
            self.error = exc
            self._ready.set()

    def _build(self) -> None:
        x, y, z = self.start_position
        spec = {"airframe": self.airframe, "controller": self.controller, "position": [x, y, z]}
        if self.mocap_rate is not None:
            spec["mocap"] = {"rate": self.mocap_rate}
        if self.gps:
            spec["gps"] = {"rate": 10.0}
        scenario = scenario_from_dict({"duration": 3600.0, "origin": list(ORIGIN), "vehicles": [spec]}, "harness")
        self.scenario = scenario
        self.world = build_world(scenario)
        self._sim = self.world.vehicles[0]
        self.bridge = LocalSim(self.world, scenario.control_rate, ORIGIN).bridge(0)
        self.bridge.speed = self.speed
        vs = scenario.vehicles[0]
        self.process = OnboardProcess(vehicle_model(vs.airframe), self.bridge, self.links, sysid=self.sysid,
                                      state_dir=self.state_dir, controller=vs.controller,
                                      estimator=vs.estimator if self.mocap_rate is not None else "auto",
                                      origin=ORIGIN if self.fixed_origin else None, modes=self.modes,
                                      armband=self.armband, peer=self.peer, key=self.key)

    async def _main(self) -> None:
        self.loop = asyncio.get_running_loop()
        await self.process.start()
        for name, value in self.params.items():
            self.server.params.set(name, value, persist=False)
        self._ready.set()
        body = self._sim.body
        try:
            await self.process.fly(on_tick=lambda frame, vehicle, onboard: self.truth_log.append(
                (self.world.t, body.state.p)))
        except BridgeError:
            pass  # stopped


async def _call(fn):
    return fn()


# ---------------------------------------------------------------- a minimal ground station


class MiniGcs(GcsClient):
    """The product's ground station (missions/gcs_client.py: its connection, 1 Hz GCS heartbeats,
    STATUSTEXT reassembly, command retries) with the few raw moves the tests need on top: commands
    that return their MAV_RESULT instead of raising, waits that fail the test, message-level
    mission transfers (legacy items, skipped items) and PARAM_VALUEs as received."""

    def __init__(self, port: int, heartbeats: bool = True, connection: str | None = None, timeout: float = 3.0,
                 key: bytes | None = None):
        super().__init__(connection or f"udpout:127.0.0.1:{port}", sysid=1, timeout=timeout,
                         heartbeat_interval=1.0 if heartbeats else math.inf, key=key)
        self.conn = open_connection(self.connect_string, key)
        self.mav = self.conn.mav
        self.state = Telemetry(sysid=1, compid=1)  # the vehicle under test
        self.last: dict = {}
        self.received: list = []
        self.keep = False  # keep every message in `received`
        self._on_message = self._remember

    @property
    def texts(self) -> list[str]:
        return self.state.statustexts

    @property
    def last_heartbeat_sent(self) -> float:
        return self._last_heartbeat_sent

    @property
    def heartbeats(self) -> bool:
        return math.isfinite(self.heartbeat_interval)

    @heartbeats.setter
    def heartbeats(self, on: bool) -> None:  # off: this GCS falls silent (the GCS-loss failsafe)
        self.heartbeat_interval = 1.0 if on else math.inf

    def _remember(self, msg, now: float) -> None:
        self.last[msg.get_type()] = msg
        if self.keep:
            self.received.append(msg)

    def pump(self, timeout: float = 0.05):
        """The next message from the vehicle within `timeout` s (None if none)."""
        return next(self._pump(time.monotonic() + timeout), None)

    def wait(self, types, cond=None, timeout: float = 5.0):
        types = {types} if isinstance(types, str) else set(types)
        msg = self._wait(types, timeout, cond or (lambda m: True))
        if msg is None:
            raise AssertionError(f"no {'/'.join(sorted(types))} within {timeout} s")
        return msg

    def wait_text(self, fragment: str, timeout: float = 2.0) -> str:
        """A STATUSTEXT containing `fragment`, already received or arriving within timeout."""
        end = time.monotonic() + timeout
        while True:
            for text in self.texts:
                if fragment in text:
                    return text
            if time.monotonic() > end:
                raise AssertionError(f"no STATUSTEXT with {fragment!r} within {timeout} s: {self.texts[-5:]}")
            self.pump(0.02)

    def wait_until(self, pred, timeout: float = 5.0, what: str = "condition"):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return
            self.pump(0.02)
        raise AssertionError(f"{what} not met within {timeout} s")

    def connect(self, timeout: float = 5.0):
        return self.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1, timeout)

    def _result(self, send) -> int:
        try:
            return send().result
        except CommandRejected as exc:
            return exc.result
        except GcsTimeout as exc:
            raise AssertionError(str(exc)) from None

    def command(self, command: int, *params) -> int:
        return self._result(lambda: super(MiniGcs, self).command(command, [float(x) for x in params]))

    def command_int(self, command: int, frame: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0) -> int:
        return self._result(lambda: super(MiniGcs, self).command_int(command, frame, (p1, p2, p3, p4), x, y, z))

    def set_mode(self, main: int, sub: int = 0) -> int:
        return self.command(176, 1, main, sub)  # MAV_CMD_DO_SET_MODE, custom mode enabled

    def mode(self) -> str:
        hb = self.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
        return mavutil.mode_string_v10(hb)

    def upload(self, items, timeout: float = 5.0, legacy: bool = False, skip: set | None = None):
        """Upload MISSION_ITEM_INT tuples (seq, frame, command, current, autocontinue, p1..p4, x, y, z);
        returns the MISSION_ACK type.  skip: seqs never sent (to provoke a timeout)."""
        self.mav.mission_count_send(1, 1, len(items), 0)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.pump(0.05)
            if m is None:
                continue
            if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and m.get_srcSystem() == 1:
                if skip and m.seq in skip:
                    continue
                it = items[m.seq]
                if legacy:
                    self.mav.mission_item_send(1, 1, *it)
                else:
                    self.mav.mission_item_int_send(1, 1, *it)
            elif m.get_type() == "MISSION_ACK":
                return m.type
        raise AssertionError("no MISSION_ACK")

    def download(self, timeout: float = 5.0):
        self.mav.mission_request_list_send(1, 1, 0)
        count = self.wait("MISSION_COUNT", timeout=timeout).count
        items = []
        for seq in range(count):
            self.mav.mission_request_int_send(1, 1, seq, 0)
            items.append(self.wait("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s, timeout))
        self.mav.mission_ack_send(1, 1, 0, 0)
        return items

    def param_set(self, name: str, value, int32: bool = False, timeout: float = 3.0):
        """Send PARAM_SET once (INT32 byte-wise, as PX4 expects); the PARAM_VALUE that answers."""
        param_type = 6 if int32 else 9  # MAV_PARAM_TYPE_INT32 / REAL32
        self.mav.param_set_send(1, 1, name.encode(), encode_param_value(value, param_type), param_type)
        return self.wait("PARAM_VALUE", lambda m: m.param_id == name, timeout)

    def param_get(self, name: str, timeout: float = 3.0):
        self.mav.param_request_read_send(1, 1, name.encode(), -1)
        return self.wait("PARAM_VALUE", lambda m: m.param_id == name, timeout)


def param_value(msg):
    """A PARAM_VALUE's number, decoding INT32 byte-wise as PX4 sends it."""
    return decode_param_bytes(param_value_bytes(msg), msg.param_type)


@pytest.fixture
def flying(tmp_path):
    """flying(**harness options) -> (harness, connected ground station past the pre-arm checks);
    every one started is closed at the end.  Import it into a test module to use it."""
    started = []

    def start(**kw):
        h = Harness(tmp_path / "state", **kw).start()
        g = MiniGcs(h.port)
        started.append((h, g))
        g.connect()
        g.wait_until(lambda: not h.vehicle.prearm_failures(), 5.0, "pre-arm checks")
        return h, g

    yield start
    for h, g in started:
        g.close()
        h.stop()
