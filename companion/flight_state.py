"""What a restarted onboard process needs to carry on a flight, and how it carries on. Pure: no I/O,
no clock (companion/flight_state_store.py writes and reads the file; the process times both).

    saved = snapshot(vehicle)               # JSON-ready: armed, in air, mode, home, origin, mission progress
    resume = Resume(saved)                  # read back at start, fresh enough (STATE_MAX_AGE)
    resume.prepare(vehicle)                 # before the first frame: home and origin as they were
    vehicle.manager.resume = resume         # the position loop calls resume.decide(...) until it decides

A watchdog reset of ArduPilot keeps the armed state, the mode and home in RAM that survives the
reset; a companion process has only its state directory, so the same facts are saved there at
STATE_RATE and read back when it starts again.  They are acted on only when the saved state says
it was armed in the air and the sensors agree: a pose and an attitude from the estimator, and a
height above the saved home beyond VEH_AIR_ALT.  Then the vehicle is armed again in the air:
MISSION continues its current item (the stored mission must be the one that was flying), RTL and
LAND carry on (a hold would undo a failsafe's return or a landing), any other mode holds where the
vehicle can stop.  A STATUSTEXT says what happened either way.
"""

from __future__ import annotations

import hashlib
import math

from companion.params import Param
from companion.reports import Severity

FORMAT = 1  # the file's layout: a saved state of another format is not acted on
CARRY_ON_MODES = ("RTL", "LAND")  # flown on after a restart; MISSION continues, every other mode holds

PARAMS = [
    Param("STATE_RATE", 5.0, "Hz", "flight state file (armed, mode, home, mission progress): written at most "
          "this often, and this often while armed; disarmed, only when it changes", min=0.1, max=50.0),
    Param("STATE_MAX_AGE", 30.0, "s", "a saved flight state older than this (wall clock) is not resumed "
          "after a restart", min=0.0, max=3600.0),
    Param("STATE_RESUME", 1, "", "1: a restart in the air (saved state armed and flying, sensors in the air) "
          "re-arms and holds or continues; 0: never (the restarted process starts disarmed)",
          min=0, max=1, integer=True),
]


def mission_key(items) -> str:
    """A digest of the mission's items: a saved progress is resumed only on the same mission."""
    text = repr([(i.command, i.frame, i.param1, i.param2, i.param3, i.param4, i.x, i.y, i.z) for i in items])
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def snapshot(vehicle) -> dict:
    """The flight state as a JSON-ready dict (without the time it was taken: the store adds that)."""
    manager, mission, frame = vehicle.manager, vehicle.ctx.mission, vehicle.frame
    return {
        "format": FORMAT,
        "armed": manager.armed,
        "in_air": bool(vehicle.in_air),
        "mode": manager.mode,
        "home": list(frame.home) if frame.home is not None else None,
        "home_manual": frame.home_manual,
        "origin": list(frame.origin) if frame.known else None,
        "origin_source": frame.origin_source if frame.known else None,
        "mission": {"key": mission_key(mission.items), **mission.progress()},
    }


def flying(saved: dict | None) -> bool:
    """The saved state was armed in the air (the only one a restart acts on), and is well formed:
    a hand-edited or damaged file is ignored here, never met by the flight loop."""
    if not (isinstance(saved, dict) and saved.get("format") == FORMAT and saved.get("armed") is True
            and saved.get("in_air") is True and isinstance(saved.get("mode"), str)):
        return False
    mission = saved.get("mission")
    return (_point(saved.get("home"), optional=True) and _point(saved.get("origin"), optional=True)
            and isinstance(mission, dict) and isinstance(mission.get("index"), int)
            and isinstance(mission.get("jumps", {}), dict)
            and all(isinstance(v, int) and str(k).isdigit() for k, v in mission.get("jumps", {}).items())
            and (mission.get("speed") is None or isinstance(mission.get("speed"), (int, float))))


def _point(value, optional: bool = False) -> bool:
    if value is None:
        return optional
    return (isinstance(value, list) and len(value) == 3
            and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in value))


class Resume:
    """A saved flying state, waiting for the sensors to say whether the vehicle is still in the air."""

    def __init__(self, saved: dict):
        self.saved = saved
        self.outcome: str | None = None  # the STATUSTEXT it ended with, once decided

    def prepare(self, vehicle) -> None:
        """Before the first frame: home and the local frame's origin as they were (the first pose in
        the air is no home, and an origin taken from a mid-air GPS fix would move every target)."""
        saved, frame = self.saved, vehicle.frame
        origin = saved.get("origin")
        if origin is not None and not frame.fixed:
            frame.set_origin(origin, f"{saved.get('origin_source') or 'the saved flight state'}, before the restart")
        if saved.get("home") is not None:
            frame.home = tuple(float(c) for c in saved["home"])
            frame.home_manual = bool(saved.get("home_manual"))

    def decide(self, manager, t: float, state) -> bool:
        """One position-loop tick (disarmed, after a restart): True once decided (then it is done)."""
        ctx = manager.ctx
        if not (manager.pose_ok and ctx.health.attitude_ok):
            return False  # no estimate yet: the sensors have not spoken
        height = ctx.height(state)
        if height <= manager.params["VEH_AIR_ALT"]:
            self._tell(ctx, Severity.INFO, f"Restarted: the saved flight state says flying, but the vehicle is "
                       f"{height:.1f} m above home: not resumed, disarmed")
            return True
        mode = self._mode(manager)
        manager.resume_armed(mode)
        where = ""
        if mode == "MISSION":
            where = f" at item {ctx.mission.current}"
        self._tell(ctx, Severity.CRITICAL, f"Restarted in the air: armed, {mode}{where}, home kept "
                   f"({height:.1f} m above it)")
        return True

    def _mode(self, manager) -> str:
        """The mode to fly on, after restoring the mission's progress when it is the same mission."""
        saved = self.saved
        mode = saved.get("mode")
        if mode in CARRY_ON_MODES and mode in manager.modes:
            return mode
        progress, mission = saved.get("mission") or {}, manager.ctx.mission
        if mode == "MISSION" and progress.get("key") == mission_key(mission.items) \
                and 0 <= int(progress.get("index", -1)) < len(mission):
            mission.restore_progress(progress)
            return "MISSION"
        return "HOLD"

    def _tell(self, ctx, severity: int, text: str) -> None:
        self.outcome = text
        ctx.text(severity, text)
