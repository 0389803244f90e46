"""Per-trial metrics of a hand toss, from a run's log (missions/runner.py COLUMNS, ground truth) and
the vehicle's events (`(t, "release")` from the simulated hand).

Times are seconds from the release (`released_at`: the "release" event; without one, the log's
first sample, as for a scenario that starts in the air with its motors stopped).

- crashed: after the release the vehicle touched the ground (`in_contact`) tilted more than
  CRASH_TILT_DEG, or met it sinking faster than CRASH_SINK_SPEED (the vertical speed of the
  last airborne sample before the touchdown), or its state went non-finite.
- upright (t_upright): the first sample after the release with tilt < UPRIGHT_TILT_DEG and tilt
  rate |(w_x, w_y)| < UPRIGHT_RATE_DPS (yaw spin does not tilt the body: compare with the
  bound's feasible_t_upright).
- recovered (t_recovered): the first sample from which, for RECOVERED_HOLD s (or to the end of
  the log, if shorter but at least half of it), the vehicle stays airborne, upright (as above),
  with every body rate small (|w| < UPRIGHT_RATE_DPS, yaw included) and |v_z| <
  RECOVERED_SINK_SPEED; never after a crash.
- altitude_loss: release height minus the lowest height from the release to the end of the
  recovery hold (to the end of the log when not recovered), >= 0.
- peak_rate_dps over the same span; initial_tilt_deg / initial_rate_dps / release_height /
  release_v_z (m/s, up) at the release.
- stage_<name>: the THROW mode's timeline (contract C: launched, free_fall, motors_on,
  recovering, upright, recovered, handed_over) relative to the release, or, without a timeline,
  the first sample at which the logged tm_THR_STAGE reaches that stage's code.
- feasible / feasible_margin / feasible_t_upright: missions/toss_feasibility.py's bound for the
  release state (truth at the first sample at or after the release).
"""

from __future__ import annotations

import math

import numpy as np

from missions.metrics import tilt_angles
from missions.toss_feasibility import Throw, toss_feasibility

CRASH_TILT_DEG = 60.0  # deg at ground contact
CRASH_SINK_SPEED = 2.0  # m/s, downward, just before ground contact
UPRIGHT_TILT_DEG = 30.0  # deg
UPRIGHT_RATE_DPS = 60.0  # deg/s, tilt rate for upright, |w| for recovered
RECOVERED_SINK_SPEED = 0.5  # m/s, |v_z|
RECOVERED_HOLD = 0.5  # s

# tm_THR_STAGE codes of contract C for the timeline's stage names
STAGE_CODES = {"launched": 2, "free_fall": 3, "recovering": 4, "recovered": 5, "handed_over": 6}
TIMELINE_STAGES = ("launched", "free_fall", "motors_on", "recovering", "upright", "recovered", "handed_over")


def release_time(log: dict, events=()) -> float:
    for t, name in events:
        if name == "release":
            return float(t)
    return float(log["t"][0])


def _first(mask: np.ndarray) -> int | None:
    hits = np.flatnonzero(mask)
    return int(hits[0]) if hits.size else None


def _held_from(good: np.ndarray, t: np.ndarray, hold: float) -> int | None:
    """First index from which `good` stays true for `hold` s (or to the end, if that is at least hold / 2)."""
    bad = np.flatnonzero(~good)
    for i in np.flatnonzero(good):
        k = int(np.searchsorted(bad, i))
        if k < bad.size:
            if t[bad[k]] - t[i] >= hold:
                return int(i)
        elif t[-1] - t[i] >= 0.5 * hold:
            return int(i)
    return None


def crash_mask(log: dict, start: int) -> np.ndarray:
    """Samples (from index start on) at which the ground contact counts as a crash."""
    tilt = np.degrees(tilt_angles(log))
    contact = log["in_contact"] > 0.5
    bad = contact & (tilt > CRASH_TILT_DEG)
    onsets = np.flatnonzero(contact[1:] & ~contact[:-1]) + 1
    for i in onsets:
        if -log["v_z"][i - 1] > CRASH_SINK_SPEED:
            bad[i] = True
    bad[:start] = False
    return bad


def stage_times(log: dict, released_at: float, timeline: dict | None = None) -> dict:
    """stage_<name> (s from release, None if never reached) from the timeline or the tm_THR_STAGE column."""
    out = {}
    if timeline:
        for name in TIMELINE_STAGES:
            at = timeline.get(name)
            out[f"stage_{name}"] = None if at is None else float(at) - released_at
        return out
    stage = log.get("tm_THR_STAGE")
    if stage is None:
        return out
    for name, code in STAGE_CODES.items():
        i = _first(np.asarray(stage) >= code)
        out[f"stage_{name}"] = None if i is None else float(log["t"][i]) - released_at
    return out


def release_throw(log: dict, index: int) -> Throw:
    """The truth at one sample as a Throw (height = centre of mass above the ground plane z = 0)."""
    return Throw(float(log["p_z"][index]),
                 tuple(float(log[f"v_{a}"][index]) for a in "xyz"),
                 tuple(float(log[f"q_{c}"][index]) for c in "wxyz"),
                 tuple(float(log[f"w_{a}"][index]) for a in "xyz"))


def toss_metrics(log: dict, events=(), airframe=None, timeline: dict | None = None) -> dict:
    """The metrics of the module docstring; the feasibility keys need the airframe (sitl.airframe)."""
    t = np.asarray(log["t"], dtype=float)
    released_at = release_time(log, events)
    start = _first(t >= released_at - 1e-9)
    if start is None:  # released after the end of the log: nothing to measure
        return {"released_at": released_at, "recovered": False, "crashed": False}
    tilt = np.degrees(tilt_angles(log))
    tilt_rate = np.degrees(np.hypot(log["w_x"], log["w_y"]))
    rate = np.degrees(np.sqrt(log["w_x"] ** 2 + log["w_y"] ** 2 + log["w_z"] ** 2))
    finite = np.isfinite(log["p_z"]) & np.isfinite(tilt) & np.isfinite(rate)
    after = np.arange(t.size) >= start
    crashes = crash_mask(log, start) | (after & ~finite)
    crash_at = _first(crashes)
    upright = after & finite & (tilt < UPRIGHT_TILT_DEG) & (tilt_rate < UPRIGHT_RATE_DPS)
    if crash_at is not None:
        upright[crash_at:] = False
    steady = (upright & (rate < UPRIGHT_RATE_DPS) & (log["in_contact"] < 0.5)
              & (np.abs(log["v_z"]) < RECOVERED_SINK_SPEED))
    i_up = _first(upright)
    i_rec = _held_from(steady, t, RECOVERED_HOLD)
    if i_rec is not None:
        end = int(np.searchsorted(t, t[i_rec] + RECOVERED_HOLD, side="right"))
    else:
        end = crash_at + 1 if crash_at is not None else t.size
    span = slice(start, max(end, start + 1))
    z0 = float(log["p_z"][start])
    z = log["p_z"][span]
    metrics = {
        "released_at": released_at,
        "recovered": i_rec is not None,
        "crashed": crash_at is not None,
        "crashed_at": None if crash_at is None else float(t[crash_at]) - released_at,
        "t_upright": None if i_up is None else float(t[i_up]) - released_at,
        "t_recovered": None if i_rec is None else float(t[i_rec]) - released_at,
        "altitude_loss": max(0.0, z0 - float(np.nanmin(z))) if np.isfinite(z).any() else math.nan,
        "peak_rate_dps": float(np.nanmax(rate[span])) if np.isfinite(rate[span]).any() else math.nan,
        "initial_tilt_deg": float(tilt[start]),
        "initial_rate_dps": float(rate[start]),
        "release_height": z0,
        "release_v_z": float(log["v_z"][start]),
    }
    metrics.update(stage_times(log, released_at, timeline))
    if airframe is not None:
        bound = toss_feasibility(release_throw(log, start), airframe)
        metrics.update({"feasible": bound.feasible, "feasible_margin": bound.margin,
                        "feasible_t_upright": bound.t_upright})
    return metrics


def summary_line(m: dict) -> str:
    """One line for `quatstack run`: "toss: recovered in 0.84 s, lost 0.31 m, ..."."""
    if m.get("crashed"):
        head = f"toss: CRASHED {_s(m.get('crashed_at'))} after release"
    elif m.get("recovered"):
        head = f"toss: recovered in {m['t_recovered']:.2f} s"
    else:
        head = "toss: not recovered"
    parts = [head, f"lost {m.get('altitude_loss', math.nan):.2f} m",
             f"upright {_s(m.get('t_upright'))}",
             f"peak rate {m.get('peak_rate_dps', math.nan):.0f} deg/s",
             f"from tilt {m.get('initial_tilt_deg', math.nan):.0f} deg at {m.get('initial_rate_dps', math.nan):.0f} deg/s"]
    if "feasible" in m:
        word = "feasible" if m["feasible"] else "INFEASIBLE"
        parts.append(f"bound: {word} (margin {m['feasible_margin']:+.2f} m)")
    return ", ".join(parts)


def _s(value) -> str:
    return "never" if value is None else f"at {value:.2f} s"
