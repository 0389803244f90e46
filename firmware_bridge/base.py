"""The contract of a firmware bridge: the one link between the onboard process and whatever
flies the motors (the SITL simulator, a PX4 or an ArduPilot flight controller).

Everything that crosses this boundary is in the thesis frame (docs/frames.md): inertial x north,
y west, z up; body x forward, y left, z up; q body -> inertial, scalar first.  The NED/FRD
conversion of MAVLink happens inside the bridge, once (firmware_bridge/frames.py).

    bridge = make_bridge("sitl", "tcp:127.0.0.1:4560", px4_order=airframe.px4_order(), sysid=1, origin=(lat, lon, alt))
    await bridge.start()                      # connect, exchange heartbeats
    frame = await bridge.next_frame()         # the next sensor sample (SensorFrame)
    await bridge.send_motors(commands, armed) # sitl: per-rotor 0..1 in AIRFRAME rotor order
    await bridge.send_attitude(q_d, thrust, armed)  # px4 / ardupilot: attitude + 0..1 thrust
    await bridge.close()

Optional, where a back end has them: `bridge.frames_waiting` (frames received, not yet taken),
`await bridge.run_frames(on_frame)` (sitl: on_frame(frame) called from the socket reader for each
frame, answering with `bridge.answer_motors(commands, armed)`, until it returns True), and
`bridge.battery` (the last BatteryReport of the flight controller or the simulator, or None).

In lockstep (sitl) each frame's `t` is the simulator's clock, and the simulator waits for the
actuator message that answers a frame before it integrates the next step: call send_motors
exactly once per frame.  `bridge.lockstep` tells which.
"""

from __future__ import annotations

import asyncio
from collections import deque
from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(slots=True)
class GpsFix:
    lat: float  # deg
    lon: float  # deg
    alt: float  # m AMSL
    v: Vec3  # m/s, inertial (north, west, up)
    eph: float = 1.0  # m
    epv: float = 1.0  # m
    fix_type: int = 3
    satellites: int = 10


@dataclass(slots=True)
class Pose:
    """Motion capture / odometry / ground truth in the thesis frame."""
    p: Vec3
    v: Vec3
    q: Quat
    w: Vec3 | None = None


@dataclass(frozen=True, slots=True)
class BatteryReport:
    """The flight battery as the firmware reports it; None: not reported."""
    voltage: float | None  # V at the terminals
    remaining: float | None  # % of the charge left, 0..100
    current: float | None = None  # A drawn
    consumed: float | None = None  # mAh since the start
    cells: int | None = None  # in series, when each cell's voltage was reported


@dataclass(slots=True)
class ContactReport:
    """What another MAVLink system said about itself: its type and state (HEARTBEAT type and
    system_status, MAV_STATE) or its position (GLOBAL_POSITION_INT or FOLLOW_TARGET: deg, deg, m AMSL;
    velocity m/s in the thesis frame: north, west, up)."""
    sysid: int
    kind: int | None = None
    lat: float | None = None
    lon: float | None = None
    alt: float | None = None
    v: Vec3 | None = None
    status: int | None = None  # HEARTBEAT.system_status (MAV_STATE: 5 critical, 6 emergency)
    follow: bool = False  # from FOLLOW_TARGET: a ground station's follow-me, a target to follow


@dataclass(slots=True)
class SensorFrame:
    t: float  # s, the firmware's (simulator's, in lockstep) clock
    accel: Vec3  # body specific force, m/s^2, about (0, 0, +9.81) at rest
    gyro: Vec3  # body rate, rad/s
    mag: Vec3 | None = None  # body, gauss
    pressure: float | None = None  # hPa
    baro_alt: float | None = None  # m
    temperature: float | None = None  # deg C
    gps: GpsFix | None = None  # when a new fix arrived with this frame
    mocap: Pose | None = None  # when a new mocap/odometry sample arrived with this frame
    truth: Pose | None = None  # ground truth (HIL_STATE_QUATERNION), when the simulator sends it
    extra: dict = field(default_factory=dict)  # "contacts": [ContactReport] heard since the last frame
    behind: int = 0  # newer frames that arrived in the same read (a real-time stack that fell behind)


class BridgeError(RuntimeError):
    """The link to the firmware failed or was configured wrongly; the message says how."""


class FrameQueue:
    """Sensor frames on their way from a bridge's reader to `next_frame()`, and why the link was
    lost: the part every bridge shares. A reader that outpaces the consumer loses its oldest
    frames (counted in stats["dropped_frames"])."""

    def __init__(self, label: str, maxlen: int, stats: dict):
        self.label, self.maxlen, self.stats = label, maxlen, stats
        self.items: deque = deque()  # (time_usec, SensorFrame)
        self.lost: str | None = None
        self._waiter: asyncio.Future | None = None
        # set by a bridge's run_frames(): frames go straight to it from the reader, not the queue
        self.handler = None  # callable(time_usec, frame)
        self.on_lost = None  # callable(), when the link is lost while a handler drives

    def __len__(self) -> int:
        return len(self.items)

    def push(self, time_usec: int, frame: SensorFrame) -> None:
        self.stats["frames"] += 1
        if self.handler is not None:
            self.handler(time_usec, frame)
            return
        self.items.append((time_usec, frame))
        if len(self.items) > self.maxlen:
            self.items.popleft()
            self.stats["dropped_frames"] += 1

    def wake(self) -> None:
        """After a batch of input: let a waiting next_frame() take what arrived."""
        waiter = self._waiter
        if self.items and waiter is not None and not waiter.done():
            waiter.set_result(None)

    def lose(self, why: str) -> None:
        if self.lost is None:
            self.lost = why
        if self.on_lost is not None:
            self.on_lost()
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(None)

    async def pop(self, started: bool, timeout: float | None, silence: str):
        """The oldest frame, waiting up to `timeout` s; BridgeError("LABEL: silence") after that."""
        if not self.items:
            if self.lost is not None:
                raise BridgeError(f"{self.label}: {self.lost}")
            if not started:
                raise BridgeError(f"{self.label}: not started")
            loop = asyncio.get_running_loop()
            waiter = self._waiter = loop.create_future()
            # one timer handle per wait: cheaper than asyncio.timeout at a 250 Hz lockstep exchange
            timer = loop.call_later(timeout, _expire, waiter) if timeout is not None else None
            try:
                expired = await waiter
            finally:
                self._waiter = None
                if timer is not None:
                    timer.cancel()
            if expired and not self.items:
                raise BridgeError(f"{self.label}: {silence}")
            if not self.items:
                raise BridgeError(f"{self.label}: {self.lost}")
        return self.items.popleft()


def _expire(waiter: asyncio.Future) -> None:
    if not waiter.done():
        waiter.set_result(True)


class Bridge:
    """What every back end shares on top of its FrameQueue (`self._queue`): `async with bridge:`
    starts and closes it, and `frames_waiting` counts the frames not yet taken."""

    _queue: FrameQueue

    async def __aenter__(self):
        await self.start()
        return self

    async def __aexit__(self, *exc):
        await self.close()

    @property
    def frames_waiting(self) -> int:
        """Sensor frames already received and not yet taken by next_frame()."""
        return len(self._queue)
