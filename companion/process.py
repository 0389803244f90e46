"""The onboard process: firmware bridge in, MAVLink vehicle out, the one onboard tick between.

    await run_onboard(model, bridge, links=["udpout:127.0.0.1:14550"], sysid=1, state_dir=...)

One pass per sensor frame from the bridge (in lockstep the simulator's HIL_SENSOR, at
its rate; 250 Hz from `quatstack sitl`): the tick (companion/tick.py) runs the mode manager, which turns the
estimate into a reference, the Onboard pipeline into motor commands, and the bridge sends them.
A bridge with `wants_attitude` (px4, ardupilot) gets the controller's attitude and thrust
instead (q_d, thrust as a fraction of all rotors at full thrust; None, 0 when motors are off).
Time is the frame's: the simulator's clock in lockstep, the firmware's otherwise, so the same
code runs both ways. With a bridge that offers run_frames (sitl) each frame is answered from
inside the socket reader, without an asyncio task wake-up per frame (the lockstep fast path).
A real-time simulator does not wait: a loop that stalled (CPU starved, a slow write) reads a
backlog of frames at once. Answering each in turn would fly on states as old as the backlog, and a
loop that costs more than its period would never catch up (a delay that grows until the
vehicle oscillates); so a frame with newer ones in the same read (frame.behind) only feeds the
estimator and the monitors, and the newest is ticked and answered. In lockstep one frame is in
flight at a time, so nothing changes there.
The MAVLink server answers ground stations on its own asyncio task; it runs while the loop waits
for the next frame (and the loop yields to it when frames are queued).  With `armband`, a UDP
socket on the same loop feeds the armband's datagrams to the vehicle (companion/armband_link.py);
with `peer`, another tells the fleet our state at PEER_RATE Hz of flight clock and hands what the
others say to the vehicle as contacts (companion/peer_link.py).

Restart (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, on the ground): the server, the vehicle and the onboard
pipeline are closed and built again from the start-up arguments, exactly as a new process would
build them: parameters and mission restored from the state directory, a new tlog, sequence numbers
from 0, no armed state, no home, a fresh estimator.  The bridge (the flight controller or the
simulator) stays connected, as a flight controller's link survives a companion reboot, and so does
the armband and peer sockets (they feed the new vehicle).

Flight state (with a state directory): while armed it is saved at STATE_RATE (an asyncio task, the
fsync in an executor thread: companion/flight_state_store.py); at start, a state saved in the air
less than STATE_MAX_AGE ago puts home and the origin back and lets the position loop decide from
the sensors whether to re-arm and hold or continue (companion/flight_state.py): a process killed in
the air and started again carries on.
"""

from __future__ import annotations

import asyncio
import importlib
import logging
import time
from pathlib import Path

from companion.armband_link import ArmbandLink, open_armband_link
from companion.flight_state import Resume, flying, snapshot
from companion.flight_state_store import FILE_NAME as FLIGHT_STATE_FILE, FlightStateStore
from companion.peer_link import PeerLink, open_peer_link
from companion.control.base import VehicleModel
from companion.local_frame import ORIGIN_FIXED, place_text
from companion.mavlink_server import MavlinkServer
from companion.onboard import Onboard
from companion.signing import LinkSigning
from companion.modes.registry import MODES
from companion.tick import OnboardTick
from companion.vehicle import Vehicle

log = logging.getLogger("quatstack.process")
STATE_CHECK_EVERY = 0.05  # s of link clock between looks at the flight state (writes: STATE_RATE)


async def run_onboard(model: VehicleModel, bridge, links: list[str], sysid: int = 1,
                      state_dir: str | Path | None = None, controller: str = "state_feedback",
                      estimator: str = "auto", origin=None, use_truth: bool = False,
                      duration: float | None = None, on_tick=None, announce=None,
                      params: dict | None = None, armband: str | None = None, peer: str | None = None,
                      key: bytes | None = None, key_path: str | Path | None = None) -> dict:
    """Fly until the bridge closes, `duration` seconds of firmware time pass, or cancellation.
    origin: (lat deg, lon deg, alt m) fixes the local frame's origin (NAV_ORIGIN_SRC 1); None: auto.
    announce(text): the start-up line and what the sensors decided (estimator, origin), for a console.
    params: {NAME: value} set as a ground station's PARAM_SET would (kept in the state directory).
    armband: udpin:HOST:PORT where armband datagrams arrive (companion/armband_link.py); None: none.
    peer: the fleet's peer link, udpout:HOST:PORT (a `quatstack peers` router) or udpin:HOST:PORT.
    key: the MAVLink 2 signing key of every link (companion/signing.py), read from key_path; None: none.
    Returns a small summary (ticks, last time, mode)."""
    process = OnboardProcess(model, bridge, links, sysid, state_dir, controller, estimator, origin, use_truth,
                             announce=announce, armband=armband, peer=peer, key=key, key_path=key_path)
    for name, value in (params or {}).items():
        process.server.params.set(name, value)
    await process.start()
    return await process.fly(duration, on_tick)


# what modes import where they are first used (so that the command line and the simulator start
# without them, tests/test_startup.py); the onboard process loads them at its start
FLIGHT_LIBRARIES = ("filterpy.kalman", "scipy.sparse", "osqp")


def _load_flight_libraries() -> None:
    for name in FLIGHT_LIBRARIES:
        importlib.import_module(name)


class OnboardProcess:
    """The parts of the onboard process (onboard pipeline, vehicle, MAVLink server, the tick) and
    its loop; `run_onboard` is start() then fly(). The tests reach the parts between the two."""

    def __init__(self, model: VehicleModel, bridge, links: list[str], sysid: int = 1,
                 state_dir: str | Path | None = None, controller: str = "state_feedback",
                 estimator: str = "auto", origin=None, use_truth: bool = False, modes=MODES, announce=None,
                 armband: str | None = None, peer: str | None = None, key: bytes | None = None,
                 key_path: str | Path | None = None):
        self.bridge, self.use_truth, self.announce = bridge, use_truth, announce
        self.armband_address = armband  # udpin:HOST:PORT of the armband datagrams, or None
        self.armband: ArmbandLink | None = None
        self.peer_address = peer  # the peer link's connection string, or None
        self.peer: PeerLink | None = None
        self.sysid = sysid
        # one signing state for every server this process builds (a restart keeps its timestamps)
        self.signing = LinkSigning.from_state_dir(key, key_path, state_dir)
        self._build_args = (model, links, sysid, state_dir, controller, estimator, origin, modes)
        self.tick: OnboardTick | None = None
        self.restarts = 0
        self.flight_state = FlightStateStore(Path(state_dir) / FLIGHT_STATE_FILE) if state_dir is not None else None
        self._keeping: asyncio.Task | None = None
        self.past_handler_errors: list[str] = []  # the servers' before the last restart
        self._restarting: asyncio.Task | None = None
        self._build()

    def _build(self) -> None:
        model, links, sysid, state_dir, controller, estimator, origin, modes = self._build_args
        self.onboard = Onboard(model, controller, estimator)
        self.vehicle = Vehicle(model, origin_params(origin) if origin is not None else None, modes=modes)
        self.server = MavlinkServer(self.vehicle, links, onboard=self.onboard, sysid=sysid, state_dir=state_dir,
                                    signing=self.signing)
        self.server.on_reboot = self.request_restart

    def _new_tick(self) -> OnboardTick:
        return OnboardTick(self.onboard, self.vehicle, link_clock=asyncio.get_running_loop().time,
                           use_truth=self.use_truth, bridge=self.bridge, announce=self.announce)

    @property
    def handler_errors(self) -> list[str]:
        """Every exception a MAVLink handler raised since start, restarts included."""
        return self.past_handler_errors + self.server.handler_errors

    async def start(self) -> None:
        # before anything flies: a library first imported in the air (filterpy at the first target
        # report, osqp at an MPC planner's start) would stall the loop for ~1 s, past FS_FC_TIMEOUT
        await asyncio.to_thread(_load_flight_libraries)
        if self.armband_address is not None:  # first: a port in use fails before anything is started
            self.armband = await open_armband_link(self.armband_address, lambda: self.vehicle)
        if self.peer_address is not None:
            self.peer = await open_peer_link(self.peer_address, self, self.sysid)
        await self.server.start()  # the stored parameters are applied here
        self._resume_saved_flight()
        if self.announce is not None:
            self.announce(self.startup_line())
            if self.armband is not None:
                host, port = self.armband.address
                self.announce(f"armband: listening on udp {host}:{port} (quatstack armband --to udp:{host}:{port})")
            signing = self.signing
            self.announce(f"signing: MAVLink 2 signing of every link, key {signing.key_path or 'given'}" if signing.enabled
                          else "signing: off (no --key): every link accepts unsigned commands")
            if self.peer is not None:
                host, port = self.peer.address
                self.announce(f"peers: {self.peer_address} from udp {host}:{port}, PEER_RATE "
                              f"{self.vehicle.params['PEER_RATE']:g} Hz")
        await self.bridge.start()
        self.tick = self._new_tick()
        if self.flight_state is not None:
            self._keeping = asyncio.get_running_loop().create_task(self._keep_flight_state())

    def _resume_saved_flight(self) -> None:
        """A flight state saved in the air, fresh enough: home and origin back now, and the position
        loop decides from the sensors whether to re-arm (companion/flight_state.py)."""
        vehicle, store = self.vehicle, self.flight_state
        if store is None or not vehicle.params["STATE_RESUME"]:
            return
        saved, note = store.load(time.time(), vehicle.params["STATE_MAX_AGE"])
        if note is not None:
            log.warning(note)
            self._tell(note)
        if not flying(saved):
            return
        resume = Resume(saved)
        resume.prepare(vehicle)
        vehicle.manager.resume = resume
        self._tell(f"flight state saved in the air in {saved.get('mode')}: resuming if the sensors say it is "
                   "still flying")

    def _tell(self, text: str) -> None:
        if self.announce is not None:
            self.announce(text)

    async def _keep_flight_state(self) -> None:
        """Write the flight state at STATE_RATE (flight_state_store.py), the fsync off the event loop.
        Not while a saved state waits for its decision: that one is still the truth."""
        loop, store = asyncio.get_running_loop(), self.flight_state
        warned = False
        while True:
            vehicle = self.vehicle  # a restart swaps it
            if vehicle.manager.resume is None:
                content, now = snapshot(vehicle), loop.time()
                if store.due(content, now, vehicle.params["STATE_RATE"]):
                    store.mark(content, now)
                    try:
                        await loop.run_in_executor(None, store.write, content, time.time())
                    except OSError as exc:
                        if not warned:
                            log.warning("flight state not saved: %s", exc)
                            warned = True
            await asyncio.sleep(STATE_CHECK_EVERY)

    def startup_line(self) -> str:
        """What runs, after the stored parameters are applied: controller, estimator, origin."""
        onboard, frame = self.onboard, self.vehicle.frame
        estimator = onboard.estimator_name
        if estimator == "auto":
            estimator = "auto (from the sensors that arrive: motion capture -> mocap, GPS + IMU -> ins)"
        if frame.fixed:
            origin = f"{place_text(frame.origin)} (NAV_ORIGIN_*)"
        elif frame.known:
            origin = f"{place_text(frame.origin)} (from {frame.origin_source})"
        else:
            origin = "auto (the flight controller's, else the first good GPS fix, else NAV_ORIGIN_* with mocap)"
        return f"controller {onboard.controller_name}, estimator {estimator}, origin {origin}"

    def request_restart(self) -> None:
        """Restart the onboard part (module docstring) once the current handler has answered."""
        if self._restarting is None:
            self._restarting = asyncio.get_running_loop().create_task(self._restart())

    async def _restart(self) -> None:
        await asyncio.sleep(0.05)  # the COMMAND_ACK and the STATUSTEXT leave on the old links first
        old = self.server
        await old.close()
        self.past_handler_errors += old.handler_errors
        self._build()
        await self.server.start()
        self.tick = self._new_tick()  # from here the loop flies the new vehicle
        self.restarts += 1
        self._restarting = None

    async def fly(self, duration: float | None = None, on_tick=None) -> dict:
        """The loop: one tick per frame until the bridge closes or `duration` s of firmware time pass;
        on_tick(frame, vehicle, onboard) after each answered frame. Closes the bridge and the server."""
        bridge = self.bridge
        peer = self.peer
        t0 = None

        def finished(frame) -> bool:
            nonlocal t0
            t0 = frame.t if t0 is None else t0
            if peer is not None:
                peer.send_due(frame.t)
            if on_tick is not None:
                on_tick(frame, self.vehicle, self.onboard)
            return duration is not None and frame.t - t0 >= duration

        def lockstep(frame) -> bool:  # run_frames handler: tick, answer, and say whether to stop
            if frame.behind:  # real time, newer frames already read: take its samples, answer the newest
                self.tick.commands(frame, hold=True)
                return False
            commands = self.tick.commands(frame)  # self.*: a restart swaps them
            bridge.answer_motors(commands, self.vehicle.motors_live)
            return finished(frame)

        try:
            if hasattr(bridge, "run_frames"):  # lockstep sitl: each frame answered inside the socket reader
                await bridge.run_frames(lockstep)
            else:
                attitude_bridge = getattr(bridge, "wants_attitude", False)
                while True:
                    frame = await bridge.next_frame()
                    tick = self.tick
                    if attitude_bridge:  # px4 / ardupilot: the flight controller flies its own motors
                        q_d, thrust = tick.attitude(frame)
                        await bridge.send_attitude(q_d, thrust, self.vehicle.armed)
                    else:
                        commands = tick.commands(frame)
                        await bridge.send_motors(commands, self.vehicle.motors_live)
                    if finished(frame):
                        break
                    if getattr(bridge, "frames_waiting", 0):  # frames queued: let the server run
                        await asyncio.sleep(0)
        finally:
            if self._keeping is not None:
                self._keeping.cancel()
            if self._restarting is not None:
                try:
                    await self._restarting
                except Exception:
                    pass
            if self.armband is not None:
                self.armband.close()
            if peer is not None:
                peer.close()
            await bridge.close()
            await self.server.close()
        return {"ticks": self.tick.ticks, "t": self.tick.t, "mode": self.vehicle.nav_mode,
                "restarts": self.restarts}


def origin_params(origin) -> dict:
    """NAV_ORIGIN_* of a fixed geodetic origin (lat deg, lon deg, alt m)."""
    lat, lon, alt = origin
    return {"NAV_ORIGIN_SRC": ORIGIN_FIXED, "NAV_ORIGIN_LAT": round(lat * 1e7), "NAV_ORIGIN_LON": round(lon * 1e7),
            "NAV_ORIGIN_ALT": alt}
