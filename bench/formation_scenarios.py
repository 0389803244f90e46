"""The FORMATION scenarios flown in-process, one row each of docs/FLEETS.md's measured table.

    .venv/bin/python bench/formation_scenarios.py [formation3 formation_faulty ...] [--set NAME=VALUE ...]
                                                  [--duration S]   (shorter runs: a smoke test)

Per scenario (every vehicle in FORMATION; the agents still healthy at the end are scored):
    formed       at the end (the last 2 s) every healthy agent is within 0.1 m of d_ip from the
                 target and its nearest healthy neighbour within 0.15 m of the polygon's side
                 2 d_ip sin(pi / n) (FRM_D_TGT of vehicle 0; 2 m by default)
    settled      how long after the last change of the task (the start, the last target point a
                 ground station sent, a fault) the fleet was formed for good
    min sep      the smallest distance between two agents over the whole flight (ground truth, 3-D)
    plan time    FRM_PLANUS over every planning step of every agent (median, 95th percentile):
                 wall clock, on a shared machine
    speed        simulated time over wall time of the whole run
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from missions.runner import run_scenario
from missions.scenario import load_scenario

DEFAULT = ["formation3", "formation_faulty", "formation_targets", "formation_shoves", "formation_moving",
           "formation10", "formation20"]
TOL_TGT, TOL_AGT, END_WINDOW = 0.1, 0.15, 2.0
MAV_CMD_USER_2, MAV_CMD_USER_3 = 31011, 31012


def target_track(result, t: np.ndarray) -> np.ndarray:
    """(samples, 2) the target each agent flew around: the ground target, or the GCS points in force."""
    sc = result.scenario
    track = np.zeros((len(t), 2))
    if sc.targets:  # the ground vehicle's own log is not kept: the agents' FRM_DTGT stands in (below)
        return None
    for c in sc.vehicles[0].commands:
        if c["command"] == MAV_CMD_USER_2:
            x, y_east = c["params"][4], c["params"][5]
            track[t >= c["at"]] = (x, -y_east)
    return track


def row(name: str, overrides: dict, duration: float | None = None) -> str:
    sc = load_scenario(name)
    if duration is not None:
        sc.duration = duration
    for v in sc.vehicles:
        v.params = {**v.params, **overrides}
    result = run_scenario(sc)
    logs = list(result.logs.values())
    t = logs[0]["t"]
    p = np.stack([np.stack([g["p_x"], g["p_y"], g["p_z"]], axis=1) for g in logs])
    n = len(logs)
    gaps = np.linalg.norm(p[:, None] - p[None], axis=3) + np.eye(n)[:, :, None] * 1e9
    healthy = [i for i, g in enumerate(logs) if g["tm_FRM_FAULT"][-1] == 0]
    d_tgt_wanted = sc.vehicles[0].params.get("FRM_D_TGT", 2.0)
    side = 2.0 * d_tgt_wanted * math.sin(math.pi / len(healthy)) if len(healthy) > 1 else 0.0
    track = target_track(result, t)
    if track is None:
        d_tgt = np.stack([logs[i]["tm_FRM_DTGT"] for i in healthy])
    else:
        d_tgt = np.stack([np.hypot(p[i, :, 0] - track[:, 0], p[i, :, 1] - track[:, 1]) for i in healthy])
    sub = gaps[np.ix_(healthy, healthy)]
    nearest = sub.min(axis=1)
    ok = np.all(np.abs(d_tgt - d_tgt_wanted) < TOL_TGT, axis=0) & np.all(np.abs(nearest - side) < TOL_AGT, axis=0)
    formed = bool(np.all(ok[t >= t[-1] - END_WINDOW]))
    changes = [0.0] + [c["at"] for v in sc.vehicles for c in v.commands]
    last_change = max(changes)
    settled = "—"
    if formed:
        bad = np.nonzero(~ok)[0]
        since = t[bad[-1] + 1] if len(bad) else 0.0
        settled = f"{since - last_change:.1f} s"
    plan = np.concatenate([g["tm_FRM_PLANUS"][np.r_[True, np.diff(g["tm_FRM_PLANUS"]) != 0]] for g in logs])
    plan = plan[plan > 0]
    plan_text = f"{np.median(plan):.0f} / {np.percentile(plan, 95):.0f} µs" if len(plan) else "—"
    return (f"| `{name}` | {n} ({len(healthy)} healthy) | {'yes' if formed else 'no'} | {settled} | "
            f"{gaps.min():.2f} m | {np.max(np.abs(d_tgt[:, -1] - d_tgt_wanted)):.3f} m | "
            f"{np.max(np.abs(nearest[:, -1] - side)):.3f} m | {plan_text} | "
            f"{result.sim_time / result.wall_time:.1f}× |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=DEFAULT)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a parameter for every agent")
    ap.add_argument("--duration", type=float, default=None, help="fly this long instead (s)")
    args = ap.parse_args()
    overrides = {}
    for item in args.set:
        key, _, value = item.partition("=")
        overrides[key] = float(value)
    print("| scenario | agents | formed | settled | min separation | worst d_ip error | worst nearest d_ij error "
          "| plan time median / p95 | speed |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.scenarios:
        print(row(name, overrides, args.duration), flush=True)


if __name__ == "__main__":
    main()
