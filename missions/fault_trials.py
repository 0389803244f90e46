"""Fault trials: one injected fault in a hovering vehicle, in-process lockstep, judged against what
docs/mavlink.md (Failsafes) promises.

    for case in CASES: result = run_trial(case, seed)   # TrialResult: detected at, action, outcome, ok
    rows = campaign(CASES, seeds)                        # per case: trials, failures, worst detection

Each case flies the same vehicle (thesis quad: TAKEOFF to 2 m from the ground, then it holds there;
a 1 m/s breeze from a seeded direction and sensor noise so that seeds differ), injects its fault (sitl/faults.py) at FAULT_AT, and checks:
- detection: the failsafe's STATUSTEXT (its `text`) within `deadline` s of the onset;
- action: the mode the vehicle is in right after (`action`: LAND, DESCEND, DISARMED, ...);
- outcome: `landed` (disarmed on the ground, upright, touchdown slower than LANDED_SPEED),
  `crashed` (disarmed on the ground, upright, after a harder touchdown) or `motors_off` (disarmed by
  the attitude-failure detector); the trial ends SETTLE s after the vehicle rests disarmed.
The bench (bench/faults.py) runs >= 20 seeds per case; tests/test_faults.py runs 2-3.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from missions.runner import run_scenario
from missions.scenario import scenario_from_dict

FAULT_AT = 6.0  # s: the fault's onset (the vehicle has taken off and holds)
HEIGHT = 2.0  # m
PHYSICS_DT = 0.002  # s: half the default rate, the trials' cost (the motors' time constant is 20 ms)
LANDED_SPEED = 1.5  # m/s: a touchdown slower than this is a landing, not a fall
UPRIGHT_DEG = 30.0  # tilt on the ground below which the vehicle stands
WIND = 1.0  # m/s, steady, from a direction each seed draws


@dataclass(frozen=True)
class FaultCase:
    name: str
    fault: dict  # a [[faults]] entry without `at`
    text: str  # the failsafe's STATUSTEXT starts with this
    deadline: float  # s after the onset (the documented timeout plus one sample or tick)
    action: str  # the mode entered at detection
    outcome: tuple  # the outcomes promised: "landed", "crashed", "motors_off"
    sensors: str = "mocap"  # "mocap" (kalman) or "gps" (ins: GPS + baro + magnetometer)
    params: dict = field(default_factory=dict)
    duration: float = 30.0  # s of flight


_GPS = {"FS_POS_TIMEOUT": 0.5}
CASES = [
    FaultCase("gcs_link cut", {"kind": "gcs_link"}, "GCS heartbeat lost: landing", 5.0 + 1.0 + 0.05, "LAND",
              ("landed",), params={"FS_GCS_ACT": 2, "FS_GCS_TIMEOUT": 5.0}),
    FaultCase("mocap dropout 1 s", {"kind": "mocap_dropout", "duration": 1.0}, "Position source lost", 0.5 + 0.05,
              "DESCEND", ("landed",)),
    FaultCase("mocap dropout 10 s", {"kind": "mocap_dropout", "duration": 10.0}, "Position source lost",
              0.5 + 0.05, "DESCEND", ("landed",)),
    FaultCase("mocap dropout permanent", {"kind": "mocap_dropout"}, "Position source lost", 0.5 + 0.05,
              "DESCEND", ("landed",)),
    FaultCase("GPS dropout 1 s", {"kind": "gps_dropout", "duration": 1.0}, "Position source lost", 0.5 + 0.15,
              "DESCEND", ("landed",), sensors="gps", params=_GPS),
    FaultCase("GPS dropout 10 s", {"kind": "gps_dropout", "duration": 10.0}, "Position source lost", 0.5 + 0.15,
              "DESCEND", ("landed",), sensors="gps", params=_GPS),
    FaultCase("GPS dropout permanent", {"kind": "gps_dropout"}, "Position source lost", 0.5 + 0.15, "DESCEND",
              ("landed",), sensors="gps", params=_GPS),
    # stuck: FD_IMU_STALE_T once the attitude has turned FD_IMU_STALE_A (a still hover repeats its samples)
    FaultCase("IMU stuck", {"kind": "imu_stuck"}, "IMU stuck", 2.0, "LAND", ("motors_off",)),
    FaultCase("IMU noisy (gyro 0.25 rad/s)", {"kind": "imu_noise", "gyro_noise": 0.25}, "IMU noisy", 2 * 0.5 + 0.05,
              "LAND", ("landed", "crashed")),  # measured: this much gyro noise saturates the mixer, in HOLD as in LAND
    FaultCase("IMU biased (gyro 0.6 rad/s)", {"kind": "imu_bias", "gyro_bias": [0.6, 0.0, 0.0]},
              "IMU inconsistent", 2 * 0.5 + 0.05, "LAND", ("landed",)),
    FaultCase("motor 1 off", {"kind": "motor_off", "motor": 1}, "Thrust loss", 1.0, "LAND", ("crashed",)),
    FaultCase("motor 1 stuck at full", {"kind": "motor_stuck", "motor": 1, "value": 1.0}, "Attitude failure", 1.0,
              "DISARMED", ("motors_off",)),
    FaultCase("battery sag to 6 %", {"kind": "battery_sag", "charge": 6.0}, "Critical battery", 0.1 + 0.05, "LAND",
              ("landed",), params={"COM_LOW_BAT_ACT": 2}),
    FaultCase("firmware link cut 1.5 s", {"kind": "firmware_link", "duration": 1.5}, "Firmware link lost: landing",
              1.0 + 0.05, "LAND", ("landed",)),
]


def trial_scenario(case: FaultCase, seed: int) -> dict:
    """The scenario of one trial (TOML data)."""
    vehicle = {"airframe": "thesis_quad", "mode": "TAKEOFF", "params": {"MIS_TAKEOFF_ALT": HEIGHT, **case.params},
               "battery": {"capacity": 5000.0}}
    if case.sensors == "gps":
        vehicle.update(estimator="ins", gps={"horizontal_noise": 0.3, "vertical_noise": 0.5, "velocity_noise": 0.1},
                       baro={"noise": 0.1})
        vehicle["params"].setdefault("EST_GPS_V_NOISE", 0.1)
    else:
        vehicle.update(estimator="kalman", mocap={"rate": 100.0, "position_noise": 0.002})
    heading = random.Random(seed).uniform(0.0, 2.0 * math.pi)  # a steady breeze from a seeded direction
    return {"name": f"fault {case.name}", "duration": case.duration, "seed": seed,
            "wind": {"mean": [WIND * math.cos(heading), WIND * math.sin(heading), 0.0]}, "physics": {"dt": PHYSICS_DT},
            "vehicles": [vehicle], "faults": [{**case.fault, "at": FAULT_AT}]}


@dataclass
class TrialResult:
    case: str
    seed: int
    detected: float | None  # s after the onset
    text: str
    action: str | None  # the mode right after detection
    outcome: str  # "landed", "motors_off", "flying", "fell", "tipped"
    touchdown_speed: float  # m/s at the first ground contact after the onset (nan: none)
    ok: bool
    why: str = ""


def _tilt_deg(q) -> float:
    """Angle between body z and the vertical (q body -> inertial, scalar first)."""
    w, x, y, z = q
    return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))


class _Settled(Exception):
    """The vehicle has rested disarmed on the ground for SETTLE s after the fault: the trial is over."""


SETTLE = 0.3  # s


def run_trial(case: FaultCase, seed: int) -> TrialResult:
    scenario = scenario_from_dict(trial_scenario(case, seed), f"fault trial {case.name!r}")
    seen = {"texts": [], "mode_after": None, "touchdown": None, "contact": False, "disarmed": False,
            "q": (1.0, 0.0, 0.0, 0.0), "resting_since": None}

    def watch(t, pilots):
        vehicle, world = pilots[0].vehicle, pilots[0].bridge.sim.world
        for event in vehicle.drain_events():  # what a ground station would be told, with its time
            if event.kind == "text":
                seen["texts"].append((t, event.text))
        if seen["mode_after"] is None and any(text.startswith(case.text) for _, text in seen["texts"]):
            seen["mode_after"] = vehicle.manager.active.NAME
        body = world.vehicles[0].body
        contact = world.in_contact(world.vehicles[0])
        if t > FAULT_AT and contact and not seen["contact"] and seen["touchdown"] is None:
            seen["touchdown"] = abs(body.state.v[2])
        seen["contact"], seen["disarmed"], seen["q"] = contact, not vehicle.armed, body.state.q
        if t > FAULT_AT and contact and not vehicle.armed:
            seen["resting_since"] = seen["resting_since"] if seen["resting_since"] is not None else t
            if t - seen["resting_since"] >= SETTLE:
                raise _Settled
        else:
            seen["resting_since"] = None

    try:
        run_scenario(scenario, on_tick=watch)
    except _Settled:
        pass
    detected = next(((t - FAULT_AT, text) for t, text in seen["texts"]
                     if t >= FAULT_AT - 1e-9 and text.startswith(case.text)), (None, ""))
    return _judge(case, seed, detected, seen)


def _judge(case, seed, detected, seen) -> TrialResult:
    when, text = detected
    touchdown = seen["touchdown"] if seen["touchdown"] is not None else math.nan
    disarm_texts = " ".join(x for _, x in seen["texts"] if x.startswith("Disarmed"))
    if not seen["contact"]:
        outcome = "falling" if seen["disarmed"] else "flying"
    elif not seen["disarmed"]:
        outcome = "armed on the ground"
    elif "attitude failure" in disarm_texts:
        outcome = "motors_off"
    elif _tilt_deg(seen["q"]) > UPRIGHT_DEG:
        outcome = "tipped"
    elif not touchdown <= LANDED_SPEED:
        outcome = "crashed"
    else:
        outcome = "landed"
    why = []
    if when is None:
        why.append(f"no {case.text!r}")
    elif when > case.deadline:
        why.append(f"detected after {when:.2f} s > {case.deadline:.2f} s")
    if seen["mode_after"] != case.action:
        why.append(f"action {seen['mode_after']} not {case.action}")
    if outcome not in case.outcome:
        why.append(f"outcome {outcome} not {' or '.join(case.outcome)}")
    return TrialResult(case.name, seed, when, text, seen["mode_after"], outcome, touchdown, not why, "; ".join(why))


def campaign(cases, seeds, progress=None) -> list[dict]:
    """Every case over every seed: per case trials, failures, worst (longest) detection, worst
    touchdown speed, the outcomes seen, and the first failure's reason."""
    rows = []
    for case in cases:
        results = [run_trial(case, seed) for seed in seeds]
        if progress is not None:
            progress(case, results)
        detections = [r.detected for r in results if r.detected is not None]
        speeds = [r.touchdown_speed for r in results if not math.isnan(r.touchdown_speed)]
        failures = [r for r in results if not r.ok]
        rows.append({"case": case, "trials": len(results), "failures": len(failures),
                     "worst_detection": max(detections) if detections else None,
                     "worst_touchdown": max(speeds) if speeds else None,
                     "outcomes": sorted({r.outcome for r in results}),
                     "first_failure": f"seed {failures[0].seed}: {failures[0].why}" if failures else ""})
    return rows
