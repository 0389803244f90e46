"""Injected faults: what breaks in a simulated vehicle, when, and for how long.

    faults = Faults([Fault("motor_off", at=5.0, args={"motor": 1})])   # the scenario's [[faults]]
    faults.set_param("SIM_GPS_DISABLE", 1, t)     # at run time, a ground station's PARAM_SET (hil_server)
    imu, mocap, gps = faults.sense(i, t, imu, mocap, gps)   # what vehicle i's sensors give, faults applied
    commands = faults.motors(i, t, commands)      # what its motors do with the stack's commands
    faults.drain(i, t, battery); faults.link_cut(i, t, "firmware"); faults.link_cut(i, t, "gcs")

Kinds (KINDS; docs/scenarios.md, `quatstack run --help-scenario`):
- gcs_link: the ground station falls silent (the in-process runner plays a GCS heartbeat at 1 Hz and
  stops it; a simulator cannot cut a link it is not on, so at run time cut the GCS yourself);
- firmware_link: the link between the flight stack and the simulator (the firmware) is cut: no
  sensor frames reach the stack, its motor commands are not applied, the motors hold the last ones;
- mocap_dropout, gps_dropout: the sensor's samples are drawn (the noise streams stay the same) but
  not delivered;
- imu_stuck: the IMU repeats the sample of the fault's onset; imu_noise: white noise added
  (args gyro_noise rad/s, accel_noise m/s^2, sigma); imu_bias: constant offsets (args gyro_bias
  rad/s, accel_bias m/s^2: body vectors, thesis frame);
- motor_off: rotor `motor` (1-based, airframe order) gives `multiplier` (default 0) of its command;
  motor_stuck: it holds its command of the onset (or `value`, 0..1) whatever the stack asks;
- battery_sag: the pack's charge falls to `charge` % (a failing cell; the voltage follows the
  charge), and cannot rise back.

A fault is active from `at` for `duration` s (None: to the end); `vehicle` is the vehicle index
(None: every vehicle). The SIM_* parameters (SIM_PARAMS) are the same faults switched at run time,
as ArduPilot's SITL parameters are: each one set non-zero is a fault from that instant until it is
set back to 0; SIM_VEHICLE picks the vehicle (0: all). Body vectors of the SIM_* parameters are
FRD (the MAVLink boundary); the scenario's are the thesis frame's (x forward, y left, z up).
Pure: the time is given. sitl/ stays independent of companion/ (its own parameter table here).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

KINDS = {
    "gcs_link": ("the ground station's heartbeat stops (in-process runs)", {}),
    "firmware_link": ("no sensor frames to the flight stack, its commands not applied (motors hold)", {}),
    "mocap_dropout": ("motion-capture samples not delivered", {}),
    "gps_dropout": ("GPS fixes not delivered", {}),
    "imu_stuck": ("the IMU repeats its sample of the onset", {}),
    "imu_noise": ("white noise on the IMU", {"gyro_noise": 0.5, "accel_noise": 0.0}),
    "imu_bias": ("constant IMU offsets, body (thesis frame)", {"gyro_bias": (0.0, 0.0, 0.0),
                                                               "accel_bias": (0.0, 0.0, 0.0)}),
    "motor_off": ("rotor `motor` gives `multiplier` of its command", {"motor": 1, "multiplier": 0.0}),
    "motor_stuck": ("rotor `motor` holds `value` (< 0: its command at the onset)", {"motor": 1, "value": -1.0}),
    "battery_sag": ("the pack's charge falls to `charge` %", {"charge": 6.0}),
}


@dataclass(frozen=True)
class Fault:
    kind: str
    at: float = 0.0  # s, world time
    duration: float | None = None  # s; None: to the end
    vehicle: int | None = None  # index; None: every vehicle
    args: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"fault kind {self.kind!r}: one of {', '.join(KINDS)}")
        defaults = KINDS[self.kind][1]
        unknown = sorted(set(self.args) - set(defaults))
        if unknown:
            raise ValueError(f"fault {self.kind}: unknown argument {unknown[0]!r}"
                             + (f" (it takes {', '.join(defaults)})" if defaults else " (it takes none)"))
        object.__setattr__(self, "args", {**defaults, **self.args})

    def active(self, t: float) -> bool:
        return t + 1e-9 >= self.at and (self.duration is None or t < self.at + self.duration - 1e-9)

    def applies(self, i: int, t: float) -> bool:
        return (self.vehicle is None or self.vehicle == i) and self.active(t)

    @property
    def end(self) -> float:
        return math.inf if self.duration is None else self.at + self.duration


@dataclass(frozen=True)
class SimParam:
    name: str
    default: float
    unit: str
    doc: str
    min: float
    max: float
    integer: bool = False


_SWITCH = dict(min=0.0, max=1.0, integer=True)
SIM_PARAMS = [
    SimParam("SIM_VEHICLE", 0, "", "the vehicle the other SIM_* faults hit: n = the n-th vehicle (system id n "
             "under `quatstack up`), 0 all", 0.0, 255.0, True),
    SimParam("SIM_FC_CUT", 0, "", "1: the flight stack's link cut (no sensor frames, commands not applied)", **_SWITCH),
    SimParam("SIM_MOCAP_FAIL", 0, "", "1: motion capture delivers nothing", **_SWITCH),
    SimParam("SIM_GPS_DISABLE", 0, "", "1: GPS delivers nothing (ArduPilot's name)", **_SWITCH),
    SimParam("SIM_IMU_STUCK", 0, "", "1: the IMU repeats its last sample", **_SWITCH),
    SimParam("SIM_GYR_RND", 0.0, "rad/s", "gyro white noise sigma added", 0.0, 10.0),
    SimParam("SIM_ACC_RND", 0.0, "m/s^2", "accelerometer white noise sigma added", 0.0, 50.0),
    *(SimParam(f"SIM_GYR_BIAS_{a}", 0.0, "rad/s", f"gyro bias, body FRD {a.lower()}", -10.0, 10.0) for a in "XYZ"),
    *(SimParam(f"SIM_ACC_BIAS_{a}", 0.0, "m/s^2", f"accelerometer bias, body FRD {a.lower()}", -50.0, 50.0)
      for a in "XYZ"),
    SimParam("SIM_ENGINE_FAIL", 0, "", "rotor n (1-based, airframe order) fails: gives SIM_ENGINE_MUL of its "
             "command; 0 none", 0.0, 16.0, True),
    SimParam("SIM_ENGINE_MUL", 0.0, "", "what the failed rotor gives of its command", 0.0, 1.0),
    SimParam("SIM_MOT_STUCK", 0, "", "rotor n (1-based) holds its command of the instant this is set; 0 none",
             0.0, 16.0, True),
    SimParam("SIM_BATT_SAG", 0.0, "%", "the pack's charge falls to this (a failing cell); 0 none", 0.0, 100.0),
]
SIM_PARAM_SPECS = {p.name: p for p in SIM_PARAMS}
_FRD = (1.0, -1.0, -1.0)  # FRD <-> the thesis body frame (x forward, y left, z up)


class SimParamError(ValueError):
    """A SIM_* parameter name or value was refused; the message says why."""


def check_sim_param(name: str, value) -> float:
    spec = SIM_PARAM_SPECS.get(name)
    if spec is None:
        raise SimParamError(f"{name}: not a simulator parameter")
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SimParamError(f"{name}: expected a finite number, got {value!r}")
    if not spec.min <= value <= spec.max:
        raise SimParamError(f"{name}: {value:g} outside {spec.min:g}..{spec.max:g}")
    if spec.integer and value != int(value):
        raise SimParamError(f"{name}: expected an integer, got {value:g}")
    return int(value) if spec.integer else float(value)


def _vec(values, names) -> tuple:
    return tuple(s * values[n] for s, n in zip(_FRD, names))


class Faults:
    """The faults of one world: the scenario's schedule and the SIM_* parameters' faults."""

    def __init__(self, schedule=(), seed: int = 0):
        self.schedule = list(schedule)
        self.params = {p.name: p.default for p in SIM_PARAMS}
        self._live: list[Fault] = []  # the SIM_* parameters' faults
        self._all = list(self.schedule)
        self._held: dict = {}  # (id(fault), vehicle) -> what a stuck sensor or motor holds
        self._rng = random.Random(hash(("faults", seed)) & 0xFFFFFFFF)

    def __bool__(self) -> bool:
        return bool(self._all)

    # -- the SIM_* parameters

    def set_param(self, name: str, value, t: float) -> float:
        """Set a SIM_* parameter at world time t (SimParamError if refused); the faults it switches
        start now."""
        value = check_sim_param(name, value)
        self.params[name] = value
        self._live = self._param_faults(t)
        self._all = self.schedule + self._live
        kept = {id(f) for f in self._all}
        self._held = {key: held for key, held in self._held.items() if key[0] in kept}
        return value

    def _param_faults(self, t: float) -> list[Fault]:
        p, old = self.params, {(f.kind, tuple(sorted(f.args.items()))): f for f in self._live}
        n = int(p["SIM_VEHICLE"])
        wanted = []
        for name, kind in (("SIM_FC_CUT", "firmware_link"), ("SIM_MOCAP_FAIL", "mocap_dropout"),
                           ("SIM_GPS_DISABLE", "gps_dropout"), ("SIM_IMU_STUCK", "imu_stuck")):
            if p[name]:
                wanted.append((kind, {}))
        if p["SIM_GYR_RND"] or p["SIM_ACC_RND"]:
            wanted.append(("imu_noise", {"gyro_noise": p["SIM_GYR_RND"], "accel_noise": p["SIM_ACC_RND"]}))
        gyro = _vec(p, ("SIM_GYR_BIAS_X", "SIM_GYR_BIAS_Y", "SIM_GYR_BIAS_Z"))
        accel = _vec(p, ("SIM_ACC_BIAS_X", "SIM_ACC_BIAS_Y", "SIM_ACC_BIAS_Z"))
        if any(gyro) or any(accel):
            wanted.append(("imu_bias", {"gyro_bias": gyro, "accel_bias": accel}))
        if p["SIM_ENGINE_FAIL"]:
            wanted.append(("motor_off", {"motor": int(p["SIM_ENGINE_FAIL"]), "multiplier": p["SIM_ENGINE_MUL"]}))
        if p["SIM_MOT_STUCK"]:
            wanted.append(("motor_stuck", {"motor": int(p["SIM_MOT_STUCK"]), "value": -1.0}))
        if p["SIM_BATT_SAG"]:
            wanted.append(("battery_sag", {"charge": p["SIM_BATT_SAG"]}))
        live = []
        for kind, args in wanted:
            fault = Fault(kind, at=t, vehicle=n - 1 if n else None, args=args)
            same = old.get((kind, tuple(sorted(fault.args.items()))))
            live.append(same if same is not None and same.vehicle == fault.vehicle else fault)  # unchanged: kept
        return live

    # -- what the faults do

    def active(self, i: int, kind: str, t: float) -> Fault | None:
        for fault in self._all:
            if fault.kind == kind and fault.applies(i, t):
                return fault
        return None

    def link_cut(self, i: int, t: float, link: str) -> bool:
        """The `link` ("gcs" or "firmware") of vehicle i is cut at t."""
        if link not in ("gcs", "firmware"):
            raise ValueError(f"link {link!r}: gcs or firmware")
        return self.active(i, f"{link}_link", t) is not None

    def sense(self, i: int, t: float, imu, mocap, gps):
        """Vehicle i's samples of this tick as its faulty sensors give them (mocap / gps None: not
        delivered). `imu` is a sitl.sensors.ImuSample (replaced, never changed in place)."""
        if not self._all:
            return imu, mocap, gps
        if mocap is not None and self.active(i, "mocap_dropout", t):
            mocap = None
        if gps is not None and self.active(i, "gps_dropout", t):
            gps = None
        stuck = self.active(i, "imu_stuck", t)
        if stuck is not None:
            imu = self._held.setdefault((id(stuck), i), imu)
            return type(imu)(t, imu.accel, imu.gyro, imu.mag), mocap, gps
        accel, gyro = imu.accel, imu.gyro
        bias = self.active(i, "imu_bias", t)
        if bias is not None:
            accel = tuple(a + b for a, b in zip(accel, bias.args["accel_bias"]))
            gyro = tuple(g + b for g, b in zip(gyro, bias.args["gyro_bias"]))
        noise = self.active(i, "imu_noise", t)
        if noise is not None:
            g, a, gauss = noise.args["gyro_noise"], noise.args["accel_noise"], self._rng.gauss
            gyro = tuple(x + gauss(0.0, g) for x in gyro) if g else gyro
            accel = tuple(x + gauss(0.0, a) for x in accel) if a else accel
        if bias is not None or noise is not None:
            imu = type(imu)(imu.t, accel, gyro, imu.mag)
        return imu, mocap, gps

    def motors(self, i: int, t: float, commands):
        """What vehicle i's rotors are driven with, given the stack's `commands` (airframe order)."""
        if not self._all:
            return commands
        off = self.active(i, "motor_off", t)
        stuck = self.active(i, "motor_stuck", t)
        if off is None and stuck is None:
            return commands
        commands = list(commands)
        if off is not None and 1 <= off.args["motor"] <= len(commands):
            k = off.args["motor"] - 1
            commands[k] *= off.args["multiplier"]
        if stuck is not None and 1 <= stuck.args["motor"] <= len(commands):
            k = stuck.args["motor"] - 1
            value = stuck.args["value"]
            commands[k] = self._held.setdefault((id(stuck), i), commands[k] if value < 0.0 else min(1.0, value))
        return commands

    def drain(self, i: int, t: float, battery) -> None:
        """A battery sag on vehicle i: its pack (sitl.battery.Battery) holds at most the fault's charge."""
        if not self._all or battery is None:
            return
        sag = self.active(i, "battery_sag", t)
        if sag is not None:
            battery.coulombs = min(battery.coulombs, battery.full * sag.args["charge"] / 100.0)
