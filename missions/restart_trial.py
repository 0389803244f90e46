"""A companion killed in the air and started again: one trial, with real processes or in-process.

    trial = process_trial(workdir, kill_after_item=2)   # quatstack sitl + companion, kill -9, same state dir
    trial = in_process_trial(seed=3, mode="RTL")        # the onboard parts rebuilt on a world that flies on

Both measure the same things: the height lost after the restart (from the kill to the lowest point
within RECOVERY_WINDOW s of flight), the fastest sink there, the home drift, ground contact between
lift-off and the last touchdown, and whether the flight ended as it would have (the mission's last
item reached, landed and disarmed; a hold held).  `ok` says whether the trial kept every promise of
docs/RELIABILITY.md "Crash and restart in the air".  tests/test_restart_in_air.py and
bench/restart.py run them.

The process trial flies the demo plan (take-off, a 5 m square 3 m up, land) with the ground-station
client on `quatstack up`'s processes (missions/launcher.py), kills the companion with SIGKILL once
`kill_after_item` is reached and the tlog has been flushed after it (so what it must hold is known),
and starts it again with the same command line: in lockstep the
simulator's clock waits while no flight stack is connected, so the motors are off only between the
new process's first frames and its decision.  The in-process trial stops answering for `outage` s
of flight (the motors off, the vehicle falling: what a real-time restart costs), then builds new
onboard parts from the saved flight state (through JSON, as the file carries it).
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from missions.demo import PLAN, read_truth
from missions.gcs_client import GcsClient
from missions.launcher import Launch
from missions.mission_files import read_mission

ROOT = Path(__file__).resolve().parents[1]
RECOVERY_WINDOW = 2.0  # s of flight after the kill in which the height lost and the sink are measured
HEIGHT_LOSS_MAX = 0.5  # m: the promise (the fall before issue 14: 3 m, to the ground at 7.6 m/s)
SINK_MAX = 1.0  # m/s
HOME_DRIFT_MAX = 0.05  # m


@dataclass
class Trial:
    kind: str
    case: str  # what was flying when it died: "MISSION item 2", "RTL", ...
    height_loss: float = math.nan  # m
    sink: float = math.nan  # m/s, fastest descent in the recovery window
    home_drift: float = math.nan  # m
    touched_ground: bool = False  # between lift-off and the last touchdown
    finished: bool = False  # the flight ended as it would have without the restart
    resumed_text: str = ""  # the restarted process's STATUSTEXT
    texts: list[str] = field(default_factory=list)
    extra: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return (self.height_loss <= HEIGHT_LOSS_MAX and self.sink <= SINK_MAX and self.home_drift <= HOME_DRIFT_MAX
                and not self.touched_ground and self.finished and self.resumed_text.startswith("Restarted in the air"))


def recovery(t, z, t_kill: float) -> tuple[float, float]:
    """(height lost, fastest sink) in RECOVERY_WINDOW s of flight from t_kill."""
    t, z = np.asarray(t), np.asarray(z)
    window = (t >= t_kill) & (t <= t_kill + RECOVERY_WINDOW)
    vz = np.gradient(z, t)
    return float(z[window][0] - z[window].min()), float(max(0.0, -vz[window].min()))


def touched_between_flights(contact) -> bool:
    """Ground contact between the first lift-off and the last touchdown."""
    airborne = np.flatnonzero(np.asarray(contact) == 0.0)
    return bool(len(airborne)) and bool(np.asarray(contact)[airborne[0]:airborne[-1] + 1].any())


# ---------------------------------------------------------------- real processes


def process_trial(workdir: Path, kill_after_item: int = 2, plan: Path = PLAN) -> Trial:
    """The demo plan on `quatstack up`'s processes, the companion killed (SIGKILL) once item
    `kill_after_item` is reached and started again on its state directory (module docstring)."""
    state = Path(workdir) / "state"
    mission = read_mission(plan)
    trial = Trial("processes", f"MISSION item {kill_after_item}")
    info = trial.extra
    info["reached_after"] = []
    launch = Launch("demo_field", gcs_port=None, api_base=None, sim_base=0, state_root=state,
                    truth_dir=Path(workdir) / "truth", armband=False)
    restarted = None
    with launch:
        companion = launch.procs[-1]
        # fly() gives the vehicle up after `timeout` s without a HEARTBEAT: the new process must start
        # (Python, numpy, pymavlink) within it, which on a loaded machine takes tens of seconds
        with GcsClient(connect=f"udpin:127.0.0.1:{launch.gcs_port}", timeout=90.0) as gcs:
            gcs.param_set("NAV_CRUISE", 1.5)  # a parameter set before the crash: it must survive

            def on_line(line: str) -> None:
                nonlocal restarted
                trial.texts.append(line)
                if restarted is None and line.startswith(f"reached item {kill_after_item} "):
                    info["tlog_flushed"] = _next_flush(state / "sys1")  # the reach is on disk: the kill may not lose it
                    info["home_before"], info["t_kill"] = gcs.state.home, gcs.state.vehicle_time
                    os.kill(companion.pid, signal.SIGKILL)
                    companion.wait()
                    log = (state / "companion-sys1-restarted.log").open("w")
                    restarted = subprocess.Popen(companion.args, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                                                 env={**os.environ, "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"})
                elif restarted is not None and line.startswith("reached item "):
                    info["reached_after"].append(int(line.split()[2]))
                if "Restarted" in line and not trial.resumed_text:
                    trial.resumed_text = line.split(": ", 2)[-1]

            gcs.log = on_line
            summary = gcs.fly(mission.items, max_time=120)
            info["home_after"] = gcs.request_home()
            info["cruise_after"] = gcs.param_get("NAV_CRUISE").value
            info["downloaded"] = gcs.download_mission()
        if restarted is not None:
            restarted.send_signal(signal.SIGTERM)
            restarted.wait(10)
    info["mission"], info["state_dir"] = mission, state / "sys1"
    info["tlogs"] = sorted((state / "sys1").glob("*.tlog"))
    truth = read_truth(Path(workdir) / "truth" / "vehicle1.csv")
    if "t_kill" in info:
        trial.height_loss, trial.sink = recovery(truth["t"], truth["p_z"], info["t_kill"])
    before, after = info.get("home_before"), info.get("home_after")
    if before is not None and after is not None:
        north = (after[0] - before[0]) * 111_320.0
        east = (after[1] - before[1]) * 111_320.0 * math.cos(math.radians(before[0]))
        trial.home_drift = math.sqrt(north ** 2 + east ** 2 + (after[2] - before[2]) ** 2)
    trial.touched_ground = touched_between_flights(truth["in_contact"])
    last = len(mission.items) - 1
    trial.finished = summary.landed and summary.disarmed and last in info["reached_after"]
    return trial


def _next_flush(state_dir: Path, bound: float = 30.0) -> int:
    """Wait for the running tlog's next flush (it flushes every second of wall clock); its size then."""
    tlog = max(state_dir.glob("*.tlog"), key=lambda p: p.stat().st_mtime)
    size, end = tlog.stat().st_size, time.monotonic() + bound
    while tlog.stat().st_size == size and time.monotonic() < end:
        time.sleep(0.02)
    return tlog.stat().st_size


# ---------------------------------------------------------------- in-process


class _Onboard:
    """The onboard parts of one process on the local bridge: what a restart builds again."""

    def __init__(self, model, saved: dict | None = None):
        from companion.flight_state import Resume, flying
        from companion.onboard import Onboard
        from companion.tick import OnboardTick
        from companion.vehicle import Vehicle
        self.onboard = Onboard(model, "state_feedback", "mocap")
        self.vehicle = Vehicle(model)
        if flying(saved):
            resume = Resume(saved)
            resume.prepare(self.vehicle)
            self.vehicle.manager.resume = resume
        self.tick = OnboardTick(self.onboard, self.vehicle)
        self.texts: list[str] = []


def in_process_trial(seed: int, mode: str = "MISSION", outage: float = 0.05) -> Trial:
    """Take off, fly `mode` (MISSION: a square; HOLD: at a point; RTL: from 4-8 m out), die at a
    random moment of it, `outage` s with the motors off, restart from the saved state."""
    from companion import mission_items as MI
    from companion.flight_state import snapshot
    from firmware_bridge.local import LocalSim
    from missions.runner import vehicle_model
    from missions.scenario import scenario_from_dict
    from sitl.scenario import build_world

    rng = random.Random(seed)
    scenario = scenario_from_dict({"origin": [49.4179, 2.8261, 40.0], "seed": seed, "vehicles": [
        {"controller": "state_feedback", "position": [0.0, 0.0, 0.0], "mocap": {"rate": 100.0}}]}, "restart")
    world = build_world(scenario)
    body = world.vehicles[0]
    bridge = LocalSim(world, scenario.control_rate, tuple(scenario.origin)).bridge(0)
    model = vehicle_model(scenario.vehicles[0].airframe)
    rate = scenario.control_rate
    parts = _Onboard(model)
    log: list[tuple[float, float, bool]] = []  # (t, z, in contact)

    def fly(seconds: float, until=None, answer: bool = True) -> bool:
        for _ in range(int(seconds * rate)):
            frame = bridge.sense()
            vehicle = parts.vehicle
            vehicle.check_links(frame.t)
            commands = parts.tick.commands(frame)
            bridge.answer(commands if answer else [0.0] * len(commands), vehicle.armed and answer)
            parts.texts += [e.text for e in vehicle.drain_events() if e.kind == "text"]
            log.append((world.t, body.body.state.p[2], world.in_contact(body)))
            if until is not None and until():
                return True
        return until is None

    altitude = rng.uniform(2.0, 4.0)
    fly(0.3)
    vehicle = parts.vehicle
    assert vehicle.arm().ok and vehicle.takeoff(altitude).ok
    fly(15, lambda: parts.vehicle.mode == "HOLD")
    side = rng.uniform(3.0, 6.0)
    if mode == "MISSION":
        corners = [(side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]
        items = [MI.MissionItem(i, MI.FRAME_LOCAL_NED, MI.NAV_WAYPOINT, 0, 1, 0.0, 0.3, 0.0, math.nan,
                                round(x * 1e4), round(-y * 1e4), -altitude) for i, (x, y) in enumerate(corners)]
        items.append(MI.MissionItem(4, MI.FRAME_LOCAL_NED, MI.NAV_LAND, 0, 1, 0.0, 0.0, 0.0, math.nan, 0, 0, 0.0))
        vehicle.set_mission(items)
        assert vehicle.start_mission().ok
        fly(rng.uniform(1.0, 4.0 * side / vehicle.params["NAV_CRUISE"]), lambda: parts.vehicle.mode != "MISSION")
    elif mode == "RTL":
        assert vehicle.goto((side, 0.0, altitude)).ok
        fly(side / vehicle.params["NAV_CRUISE"] + 2.0)
        assert vehicle.rtl().ok
        fly(rng.uniform(0.2, 2.0))
    else:
        fly(rng.uniform(0.5, 3.0))
    case = f"{vehicle.mode}" + (f" item {vehicle.mission_index}" if vehicle.mode == "MISSION" else "")
    home, saved = vehicle.home, json.loads(json.dumps(snapshot(vehicle)))
    t_kill = world.t
    fly(outage, answer=False)  # dead: nobody answers, the motors are off
    parts = _Onboard(model, saved)
    if mode == "MISSION":
        parts.vehicle.set_mission(items)  # the stored mission, as mission.json gives it back
    trial = Trial("in-process", case)
    if mode == "HOLD":
        fly(RECOVERY_WINDOW + 1.0)
        trial.finished = parts.vehicle.armed and parts.vehicle.mode == "HOLD"
    else:
        landed = fly(60, lambda: parts.vehicle.manager.resume is None and not parts.vehicle.armed)
        trial.finished = landed and body.body.state.p[2] < 0.2
    t, z, contact = (np.array(c) for c in zip(*log))
    trial.height_loss, trial.sink = recovery(t, z, t_kill)
    trial.home_drift = math.dist(parts.vehicle.home, home) if parts.vehicle.home is not None else math.inf
    trial.touched_ground = touched_between_flights(contact.astype(float))
    trial.resumed_text = next((x for x in parts.texts if x.startswith("Restarted")), "")
    trial.texts = parts.texts
    return trial
