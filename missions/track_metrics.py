"""Metrics of the tracking chapter (docs/TRACKING.md) from a flight log (missions/runner.py).

    estimate_error(log)   the target filter's estimate against the simulator's truth
    target_line(m)        it in one line (`quatstack run`'s summary)
    hopf_metrics(log, params, command_results)   HOPF_TRACK (§5.1): the circle about the target's truth,
                          the stages against their commands, the landing on the target
    hopf_line(h)          it in one line (`quatstack run`'s summary)

The in-process runner logs, for a vehicle whose target filter tracked a simulated ground target,
per control tick: the truth (`tgt_true_x`, `_y`, `_vx`, `_vy`), the filter's estimate at that
tick (`tgt_est_x`, `_y`, `_vx`, `_vy`; companion/target_estimate.py `predict`), its `tgt_age`
(s since the last report it took in) and `tgt_sigma` (m), and the raw alternative: the last report
carried forward with its own velocity (`tgt_raw_x`, `_y`, Contact.position_at). NaN where there
is no estimate. Errors are horizontal (the target drives on the ground).
"""

from __future__ import annotations

import math

import numpy as np

from companion.hopf import STAGE_CENTRE, STAGE_CIRCLE, STAGE_LAND
from companion.modes.hopf_track import MAV_CMD_USER_4, MAV_CMD_USER_5, STAGE_LANDED

SETTLE = 1.0  # s after the first estimate before the errors count (the filter's start-up)
GAP = 0.3  # s: an estimate older than this (three report periods at 10 Hz) is coasting through a dropout


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values ** 2))) if values.size else float("nan")


def _max(values: np.ndarray) -> float:
    return float(np.max(values)) if values.size else float("nan")


def estimate_error(log: dict, settle: float = SETTLE, gap: float = GAP) -> dict:
    """rms, max (m): horizontal estimate error from `settle` s after the first estimate on;
    dropout_max (m): the largest while coasting (age > gap s; NaN if it never did), coasting (s);
    v_rms (m/s): velocity error; raw_rms (m): the last report carried forward instead;
    sigma_rms (m): the filter's own spread (RMS of sigma_p). {"estimated": False} without estimates."""
    if "tgt_est_x" not in log:
        return {"estimated": False}
    t = log["t"]
    have = np.isfinite(log["tgt_est_x"]) & np.isfinite(log["tgt_true_x"])
    if not have.any():
        return {"estimated": False}
    window = have & (t >= t[have][0] + settle - 1e-9)
    error = np.hypot(log["tgt_est_x"] - log["tgt_true_x"], log["tgt_est_y"] - log["tgt_true_y"])[window]
    v_error = np.hypot(log["tgt_est_vx"] - log["tgt_true_vx"], log["tgt_est_vy"] - log["tgt_true_vy"])[window]
    raw = np.hypot(log["tgt_raw_x"] - log["tgt_true_x"], log["tgt_raw_y"] - log["tgt_true_y"])[window]
    coasting = log["tgt_age"][window] > gap
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    return {"estimated": True, "rms": _rms(error), "max": _max(error), "dropout_max": _max(error[coasting]),
            "coasting": float(np.count_nonzero(coasting) * dt), "v_rms": _rms(v_error),
            "raw_rms": _rms(raw[np.isfinite(raw)]), "sigma_rms": _rms(log["tgt_sigma"][window])}


def target_line(m: dict) -> str:
    """estimate_error's figures as `quatstack run` prints them."""
    coasting = (f", coasting {m['coasting']:.1f} s (max {m['dropout_max']:.3f} m)" if m["coasting"] > 0.0
                else "")
    return (f"target filter vs truth: RMS {m['rms']:.3f} m (last report carried forward: {m['raw_rms']:.3f} m), "
            f"max {m['max']:.3f} m{coasting}, velocity RMS {m['v_rms']:.3f} m/s")


# -- HOPF_TRACK (docs/TRACKING.md "HOPF_TRACK")

HOPF_SETTLE = 10.0  # s after the circling stage begins before the circle is measured (joining takes ~5 s)


def _offset(log: dict) -> np.ndarray:
    """The vehicle's horizontal offset from the target's true position, (n, 2)."""
    return np.stack([log["p_x"] - log["tgt_true_x"], log["p_y"] - log["tgt_true_y"]], axis=1)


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
    height = log["p_z"] - params["HOPF_DECK_Z"]  # above the landing point (the target drives on z = 0)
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
    rel_v = np.stack([log["v_x"] - log["tgt_true_vx"], log["v_y"] - log["tgt_true_vy"]], axis=1)
    i = int(np.argmax(after))
    out = {"landed": STAGE_LANDED in times, "contact_t": float(t[i]), "contact_error": float(np.hypot(*offset[i])),
           "contact_rel_speed": float(np.hypot(*rel_v[i])),
           "target_speed": float(math.hypot(log["tgt_true_vx"][i], log["tgt_true_vy"][i]))}
    if STAGE_LANDED in times:
        j = int(np.argmax(t >= times[STAGE_LANDED]))
        out["touchdown_t"] = float(t[j])
        out["touchdown_error"] = float(np.hypot(*offset[j]))
    return out


def hopf_line(h: dict) -> str:
    """hopf_metrics's figures as `quatstack run` prints them."""
    c, landing = h.get("circle"), h.get("landing", {})
    circle = (f"circle {c['radius_mean']:.3f} m ({c['radius_min']:.2f}-{c['radius_max']:.2f}) at {c['rate']:.3f} rad/s, "
              f"{c['height_mean']:.2f} m high" if c else "no circle measured")
    stages = " -> ".join(str(s) for s in h.get("stages", {}))
    delays = ", ".join(f"{k} {v:.2f} s" for k, v in h.get("stage_delays", {}).items())
    where = (f"landed {landing['touchdown_error']:.3f} m from the target" if landing.get("landed")
             else "not landed")
    return f"Hopf: {circle}; stages {stages}" + (f" ({delays} after the commands)" if delays else "") + f"; {where}"
