"""Metrics of the tracking modes of chapter 5 (docs/TRACKING.md), from a runner log.

    hopf_metrics(log, params, command_results) -> dict    HOPF_TRACK (§5.1): the circle, the stages, the landing

`log` is a vehicle's log of missions/runner.py: ground truth p_*, v_*, in_contact, the mode's telemetry
tm_HOPF_*, and the first ground target's truth tgt_p_*, tgt_v_* (TARGET_COLUMNS). Everything is
measured on the truth (the vehicle's and the target's), not on what the vehicle estimated.
"""

from __future__ import annotations

import math

import numpy as np

from companion.hopf import STAGE_CENTRE, STAGE_CIRCLE, STAGE_LAND
from companion.modes.hopf_track import MAV_CMD_USER_4, MAV_CMD_USER_5, STAGE_LANDED

TARGET_COLUMNS = ("tgt_p_x", "tgt_p_y", "tgt_p_z", "tgt_v_x", "tgt_v_y", "tgt_v_z")
HOPF_SETTLE = 10.0  # s after the circling stage begins before the circle is measured (joining takes ~5 s)


def _offset(log: dict) -> np.ndarray:
    """The vehicle's horizontal offset from the target's true position, (n, 2)."""
    return np.stack([log["p_x"] - log["tgt_p_x"], log["p_y"] - log["tgt_p_y"]], axis=1)


def stage_times(t: np.ndarray, stage: np.ndarray) -> dict[int, float]:
    """Flight time each HOPF_STAGE value was first reported."""
    out: dict[int, float] = {}
    for value in np.unique(stage[np.isfinite(stage)]).astype(int):
        out[int(value)] = float(t[np.argmax(stage == value)])
    return out


def circle_metrics(t: np.ndarray, offset: np.ndarray, height: np.ndarray) -> dict:
    """Radius (mean, min, max), rate (rad/s about +z: negative is clockwise seen from above) and height of
    a circle flown about the target, from offsets over whole turns."""
    if len(t) < 3:
        return {}
    r = np.hypot(offset[:, 0], offset[:, 1])
    turn = np.unwrap(np.arctan2(offset[:, 1], offset[:, 0]))
    turns = abs(turn[-1] - turn[0]) / (2 * math.pi)
    rate = float(np.polyfit(t, turn, 1)[0])
    return {"radius_mean": float(r.mean()), "radius_min": float(r.min()), "radius_max": float(r.max()),
            "radius_rms_error": float(np.sqrt(np.mean((r - r.mean()) ** 2))), "rate": rate, "turns": float(turns),
            "height_mean": float(height.mean()), "duration": float(t[-1] - t[0])}


def hopf_metrics(log: dict, params, command_results=()) -> dict:
    """HOPF_TRACK's goals (docs/TRACKING.md): the circle about the moving target (radius against sqrt(mu),
    rate, direction, height), the stage times against their commands, the landing on the target."""
    t, stage = log["t"], log["tm_HOPF_STAGE"]
    offset = _offset(log)
    height = log["p_z"] - log["tgt_p_z"]
    times = stage_times(t, stage)
    out = {"stages": {int(k): v for k, v in times.items()}, "stage_order_ok": _in_order(stage),
           "radius_goal": math.sqrt(params["HOPF_MU"])}
    if STAGE_CIRCLE in times:
        start = times[STAGE_CIRCLE] + HOPF_SETTLE
        window = (t >= start) & (stage == STAGE_CIRCLE)
        # whole turns only: the circle is measured over an integer number of revolutions
        if window.any():
            idx = np.flatnonzero(window)
            circle = circle_metrics(t[idx], offset[idx], height[idx])
            if circle.get("turns", 0.0) >= 1.0:
                whole = int(circle["turns"])
                period = 2 * math.pi * whole / max(abs(circle["rate"]), 1e-6)
                idx = idx[t[idx] <= t[idx][0] + period]
                circle = circle_metrics(t[idx], offset[idx], height[idx])
            out["circle"] = circle
            out["circle"]["radius_error"] = abs(circle["radius_mean"] - out["radius_goal"]) if circle else math.nan
            out["circle"]["estimate_radius_mean"] = float(np.nanmean(log["tm_HOPF_R"][idx]))
    accepted = [(tc, cmd) for tc, cmd, result in command_results if result is not None and result.ok]
    delays = {}
    for tc, cmd in accepted:
        if cmd == MAV_CMD_USER_4 and STAGE_CENTRE in times:
            delays["centre"] = times[STAGE_CENTRE] - tc
        if cmd == MAV_CMD_USER_5 and STAGE_LAND in times:
            delays["land"] = times[STAGE_LAND] - tc
    out["stage_delays"] = delays
    out["landing"] = _landing(log, times)
    return out


def _in_order(stage: np.ndarray) -> bool:
    """The stages never go back (approach, circle, [centre,] land, landed)."""
    s = stage[np.isfinite(stage)]
    return bool(np.all(np.diff(s) >= 0))


def _landing(log: dict, times: dict) -> dict:
    """Where the vehicle came down: at its first ground contact in the landing stage, and when the
    touchdown was declared; horizontal distance to the target and speed relative to it."""
    if STAGE_LAND not in times:
        return {}
    t = log["t"]
    after = (t >= times[STAGE_LAND]) & (log["in_contact"] > 0.5)
    if not after.any():
        return {"landed": False}
    offset = _offset(log)
    rel_v = np.stack([log["v_x"] - log["tgt_v_x"], log["v_y"] - log["tgt_v_y"]], axis=1)
    i = int(np.argmax(after))
    out = {"landed": STAGE_LANDED in times, "contact_t": float(t[i]), "contact_error": float(np.hypot(*offset[i])),
           "contact_rel_speed": float(np.hypot(*rel_v[i])),
           "target_speed": float(math.hypot(log["tgt_v_x"][i], log["tgt_v_y"][i]))}
    if STAGE_LANDED in times:
        j = int(np.argmax(t >= times[STAGE_LANDED]))
        out["touchdown_t"] = float(t[j])
        out["touchdown_error"] = float(np.hypot(*offset[j]))
    return out


__all__ = ["TARGET_COLUMNS", "circle_metrics", "hopf_metrics", "stage_times"]
