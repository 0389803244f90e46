"""Altitude lost by the pirouettes of companion/pirouette.py, per airframe and number of loops.

Run:  .venv/bin/python bench/pirouette.py [--seeds 5] [--controller state_feedback] [--param NAME=VALUE ...]
                                          [--airframes ardrone2 crazyflie px4_x500] [--loops 1 2 3]

Flies the built-in scenarios pirouette_ardrone2, pirouette_crazyflie and pirouette_x500 (motion
capture at 100 Hz, light turbulence) for 1, 2 and 3 loops and each seed, and prints per airframe
and loops: loops counted from the attitude (missions/gesture_metrics.py count_loops; "3" when
every seed flew 3), the altitude lost below the starting height (worst and mean over the seeds),
the height the climb before the loops reaches above the start, how far the vehicle drifts from
the start, its distance from the start at the end, and the time from the start of the pirouette
until it stays within 0.1 m of the start.  --figures DIR also draws, for the most loops asked,
the first seed's attitude as Euler angles beside the quaternion (the thesis's Figs. 4.15-4.16).  --param sets vehicle parameters
(PX4C_Z_VEL_UP=8 ...); PIR_* names go to the pirouette.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from companion.control import CONTROLLER_NAMES  # noqa: E402
from companion.pirouette import PIROUETTE_PARAMS  # noqa: E402
from missions.gesture_metrics import altitude_loss, count_loops  # noqa: E402
from missions.plots import plot_euler_view  # noqa: E402
from missions.runner import run_scenario  # noqa: E402
from missions.scenario import load_scenario  # noqa: E402

SCENARIOS = {"ardrone2": "pirouette_ardrone2", "crazyflie": "pirouette_crazyflie", "px4_x500": "pirouette_x500"}
_PIR = {p.name for p in PIROUETTE_PARAMS}


def fly(airframe: str, loops: int, seed: int, controller: str | None, params: dict) -> dict:
    """One pirouette flight and its figures (and its log, under "log")."""
    scenario = load_scenario(SCENARIOS[airframe])
    scenario.seed = seed
    (vehicle,) = scenario.vehicles
    pir = {k: v for k, v in params.items() if k in _PIR}
    vehicle.params = {**(vehicle.params or {}), **{k: v for k, v in params.items() if k not in _PIR}}
    vehicle.trajectory = {**vehicle.trajectory, "loops": loops, "params": {**(vehicle.trajectory["params"] or {}), **pir}}
    if controller:
        vehicle.controller = controller
    start = vehicle.trajectory["start"]
    result = run_scenario(scenario)
    (log,) = result.logs.values()
    (metrics,) = result.metrics.values()
    t = log["t"]
    after = t >= start
    q = np.stack([log[f"q_{c}"] for c in "wxyz"], axis=1)[after]
    point = np.array(vehicle.trajectory["point"])
    pos = np.stack([log["p_x"], log["p_y"], log["p_z"]], axis=1)
    horizontal = np.hypot(pos[after, 0] - point[0], pos[after, 1] - point[1])
    away = np.nonzero(np.linalg.norm(pos - point, axis=1) > 0.1)[0]  # last tick farther than 0.1 m
    return {"loops": count_loops(q), "loss": altitude_loss(log, start, t[-1]),
            "climb": float(pos[after, 2].max() - point[2]), "drift": float(horizontal.max()),
            "end": float(np.linalg.norm(pos[-1] - point)), "crashed": bool(metrics["crashed"]), "log": log,
            "back": float(t[away[-1] + 1] - start) if away.size and away[-1] < len(t) - 1 else float("nan")}


def parse_params(items) -> dict:
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--param {item!r}: expected NAME=VALUE")
        try:
            out[name.strip().upper()] = float(value)
        except ValueError:
            raise SystemExit(f"--param {item!r}: {value!r} is not a number") from None
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds per airframe and loops (default 5)")
    parser.add_argument("--controller", default=None, choices=CONTROLLER_NAMES,
                        help="controller (default: the scenarios', state_feedback)")
    parser.add_argument("--param", action="append", metavar="NAME=VALUE", help="vehicle or PIR_* parameter")
    parser.add_argument("--airframes", nargs="+", choices=tuple(SCENARIOS), default=tuple(SCENARIOS),
                        help="airframes (default all three)")
    parser.add_argument("--loops", nargs="+", type=int, choices=(1, 2, 3), default=(1, 2, 3),
                        help="numbers of loops (default 1 2 3)")
    parser.add_argument("--figures", metavar="DIR", default=None,
                        help="also write DIR/pirouette_<airframe>_<N>.png for the most loops asked: the "
                             "attitude of the first seed's flight as Euler angles (3.51) beside the quaternion "
                             "(Figs. 4.15-4.16)")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be at least 1")
    params = parse_params(args.param)
    seeds = range(1, args.seeds + 1)
    print(f"pirouettes, {args.seeds} seeds, controller {args.controller or 'state_feedback'}"
          + (f", {params}" if params else ""))
    print(f"{'airframe':10s} {'loops':>5s} {'counted':>7s} {'lost max m':>10s} {'lost mean m':>11s} "
          f"{'climb m':>7s} {'drift m':>7s} {'end m':>6s} {'back s':>6s} {'crashed':>7s}")
    for airframe in args.airframes:
        for loops in args.loops:
            try:
                runs = [fly(airframe, loops, seed, args.controller, params) for seed in seeds]
            except ValueError as exc:  # a parameter name or value refused: one line, no traceback
                print(f"pirouette.py: error: {exc}", file=sys.stderr)
                return 2
            counted = sorted({r["loops"] for r in runs})
            loss = [r["loss"] for r in runs]
            print(f"{airframe:10s} {loops:5d} {','.join(map(str, counted)):>7s} {max(loss):10.2f} {np.mean(loss):11.2f} "
                  f"{max(r['climb'] for r in runs):7.2f} {max(r['drift'] for r in runs):7.2f} "
                  f"{max(r['end'] for r in runs):6.2f} {max(r['back'] for r in runs):6.1f} "
                  f"{sum(r['crashed'] for r in runs):7d}")
            if args.figures and loops == max(args.loops):
                path = Path(args.figures) / f"pirouette_{airframe}_{loops}.png"
                path.parent.mkdir(parents=True, exist_ok=True)
                plot_euler_view(runs[0]["log"], path, title=f"{loops} pitch loop{'s' * (loops > 1)} — {airframe}, "
                                f"{args.controller or 'state_feedback'}: Euler angles (3.51) vs quaternion")
    return 0


if __name__ == "__main__":
    sys.exit(main())
