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

ORBIT_PAIR (§5.2), from the ground truth of a flight:

    series = orbit_series(t, positions, headings, target)     # distances, phase, fronts over time
    metrics = orbit_metrics(series, goal, disturbances)       # steady state, recovery, separation

positions (T, n, 2 or 3) of the n drones, headings (T, n) their fronts (rad, the yaw of body x),
target (T, 2 or 3) the target's true track. Each drone's circle neighbour is the next drone
clockwise about the target (seen from above); with e = distance − desired:
- steady_*: over [goal.settle, the first disturbance or the end]: the largest |e| to the target
  (d_iT) and between neighbours (d_ij), the largest phase error |gap − 360°/n|, the largest angle
  between a front and its bearing to the target, the mean turning rate (rad/s, > 0 clockwise);
  steady_ok when all four are inside the goal's tolerances.
- converge_time_s: from goal.start, when every error entered its tolerance for good (until the
  first disturbance or the end; None if never).
- min_separation_m: the closest pair from goal.start on; safety_violated below goal.safety.
- disturbances: for each (start, end) of a shove, recovery_s from its end until every error is in
  its tolerance for good (until the next shove or the end; None if never), and over that window
  min_separation_m and the largest errors to the target and in phase (how far it was thrown off).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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


@dataclass(frozen=True, slots=True)
class OrbitGoal:
    d_target: float = 1.5  # m, d_iT^d
    d_agents: float = 3.0  # m, d_ij^d of circle neighbours
    drones: int = 2
    safety: float = 0.5  # m, c
    start: float = 0.0  # s, when every drone plans
    settle: float = 0.0  # s, the steady state from here
    tol_target: float = 0.1  # m
    tol_agents: float = 0.1  # m
    tol_phase: float = 10.0  # deg
    tol_bearing: float = 5.0  # deg

    @property
    def phase(self) -> float:
        return 360.0 / self.drones


@dataclass(frozen=True, slots=True)
class OrbitSeries:
    t: np.ndarray  # (T,)
    to_target: np.ndarray  # (T, n) d_iT
    to_next: np.ndarray  # (T, n) distance to the next drone clockwise
    gap: np.ndarray  # (T, n) deg about the target to the next drone clockwise
    bearing_error: np.ndarray  # (T, n) deg, front vs the direction to the target
    rate: np.ndarray  # (T, n) rad/s about the target, > 0 clockwise
    closest: np.ndarray  # (T,) the closest pair


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def orbit_series(t, positions, headings, target) -> OrbitSeries:
    t = np.asarray(t, dtype=float)
    p = np.asarray(positions, dtype=float)[..., :2]
    goal = np.asarray(target, dtype=float)[..., :2]
    goal = np.broadcast_to(goal, (len(t), 2)) if goal.ndim == 1 else goal
    if p.ndim != 3 or p.shape[1] < 2:
        raise ValueError(f"orbit metrics: positions must be (T, n >= 2, 2 or 3), got {p.shape}")
    rel = p - goal[:, None, :]
    to_target = np.hypot(rel[..., 0], rel[..., 1])
    angle = np.arctan2(rel[..., 1], rel[..., 0])  # (T, n) bearing of each drone about the target
    n = p.shape[1]
    behind = (angle[:, :, None] - angle[:, None, :]) % (2.0 * np.pi)  # [k, j]: clockwise from k to j
    behind[:, np.arange(n), np.arange(n)] = np.inf
    nxt = behind.argmin(axis=2)
    gap = np.degrees(np.take_along_axis(behind, nxt[..., None], axis=2)[..., 0])
    other = np.take_along_axis(p, nxt[..., None].repeat(2, axis=2), axis=1)
    to_next = np.hypot(*(other - p).transpose(2, 0, 1))
    look = np.arctan2(-rel[..., 1], -rel[..., 0])
    bearing_error = np.degrees(np.abs(_wrap(np.asarray(headings, dtype=float) - look)))
    unwrapped = np.unwrap(angle, axis=0)
    rate = -np.gradient(unwrapped, t, axis=0) if len(t) > 1 else np.zeros_like(angle)
    pairs = [np.hypot(*(p[:, i] - p[:, j]).T) for i in range(n) for j in range(i)]
    return OrbitSeries(t, to_target, to_next, gap, bearing_error, rate, np.min(pairs, axis=0))


def _inside(series: OrbitSeries, goal: OrbitGoal, bearing: bool = False) -> np.ndarray:
    """(T,) every error inside its tolerance (and the fronts too when `bearing`)."""
    ok = np.all(np.abs(series.to_target - goal.d_target) <= goal.tol_target, axis=1)
    ok &= np.all(np.abs(series.to_next - goal.d_agents) <= goal.tol_agents, axis=1)
    ok &= np.all(np.abs(series.gap - goal.phase) <= goal.tol_phase, axis=1)
    if bearing:
        ok &= np.all(series.bearing_error <= goal.tol_bearing, axis=1)
    return ok


def _settled_from(t: np.ndarray, ok: np.ndarray, lo: float, hi: float) -> float | None:
    """The time in [lo, hi] after which `ok` holds to hi, or None."""
    window = (t >= lo) & (t <= hi)
    if not np.any(window) or not ok[window][-1]:
        return None
    times, flags = t[window], ok[window]
    bad = np.flatnonzero(~flags)
    return float(times[0] if len(bad) == 0 else times[bad[-1] + 1])


def orbit_metrics(series: OrbitSeries, goal: OrbitGoal, disturbances=()) -> dict:
    t = series.t
    shoves = sorted((float(a), float(b)) for a, b in disturbances if a < t[-1])  # those the flight reached
    first = shoves[0][0] if shoves else float(t[-1])
    ok = _inside(series, goal)
    steady = (t >= goal.settle) & (t <= first)
    out: dict = {"drones": goal.drones, "d_target": goal.d_target, "d_agents": goal.d_agents, "phase": goal.phase,
                 "safety": goal.safety}
    if np.any(steady):
        out["steady_target_err_m"] = float(np.max(np.abs(series.to_target[steady] - goal.d_target)))
        out["steady_agents_err_m"] = float(np.max(np.abs(series.to_next[steady] - goal.d_agents)))
        out["steady_phase_err_deg"] = float(np.max(np.abs(series.gap[steady] - goal.phase)))
        out["steady_bearing_max_deg"] = float(np.max(series.bearing_error[steady]))
        out["steady_bearing_rms_deg"] = float(np.sqrt(np.mean(series.bearing_error[steady] ** 2)))
        out["steady_rate_rad_s"] = float(np.mean(series.rate[steady]))
        out["steady_ok"] = bool(out["steady_target_err_m"] <= goal.tol_target
                                and out["steady_agents_err_m"] <= goal.tol_agents
                                and out["steady_phase_err_deg"] <= goal.tol_phase
                                and out["steady_bearing_max_deg"] <= goal.tol_bearing)
    settled = _settled_from(t, ok, goal.start, first)
    out["converge_time_s"] = None if settled is None else settled - goal.start
    after = t >= goal.start
    out["min_separation_m"] = float(np.min(series.closest[after])) if np.any(after) else math.nan
    out["safety_violated"] = bool(out["min_separation_m"] < goal.safety)
    rows = []
    for k, (a, b) in enumerate(shoves):
        until = shoves[k + 1][0] if k + 1 < len(shoves) else float(t[-1])
        back = _settled_from(t, ok, b, until)
        window = (t >= a) & (t <= until)
        rows.append({"start": a, "end": b, "recovery_s": None if back is None else back - b,
                     "min_separation_m": float(np.min(series.closest[window])),
                     "max_target_err_m": float(np.max(np.abs(series.to_target[window] - goal.d_target))),
                     "max_phase_err_deg": float(np.max(np.abs(series.gap[window] - goal.phase)))})
    out["disturbances"] = rows
    return out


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
