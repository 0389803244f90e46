"""The toss campaign of docs/TOSS.md: N default throws per airframe, THROW's thesis method against
its ArduCopter-like baseline on the same throws, tables and figures written into docs/TOSS.md.

Run:  .venv/bin/python bench/toss_campaign.py [--trials 1000] [--seed 0] [--workers K]
      .venv/bin/python bench/toss_campaign.py --trials 20 --airframes ardrone2 --out out/toss_quick
      .venv/bin/python bench/toss_campaign.py --from-rows out/toss/rows.json      # tables only
      make toss                                                                  # the default run

Trial i draws its throw from random.Random(seed + i) (missions/toss_feasibility.draw_throw: the
default distribution) and uses seed + i as the world seed, so every airframe and both methods
(THROW parameter TH_METHOD: 0 thesis, 1 baseline) fly the same throws.  The vehicle is held at
its release attitude at `position` = (0, 0, release height) in a simulated hand (profile
"throw", the base's hold or HOLD s, the hand's default push) and armed in THROW at t = 0.  The base
scenario is missions/scenarios/toss.toml (`--scenario BASE.toml` replaces it); vehicle 0's airframe,
position, attitude, hand release and TH_METHOD are set per trial, the rest (controller, estimator,
sensors, other parameters) is the base's.

Outputs: OUT/rows.json and OUT/rows.csv (one row per trial: the toss metrics of
missions/toss_metrics.py, the drawn throw, airframe, method, trial, seed, success), the section
between the toss-campaign markers of docs/TOSS.md (--doc), and docs/toss/*.png (--figures): a
campaign summary per airframe and the Fig. 4.37-4.44 views of the worst failed feasible throws.

TODO(campaign): run the trials through missions/campaign.py's run_campaign (process pool or Dask)
once it lands; the loop below is a plain process pool over run_scenario.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import math
import os
import random
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from companion.quat import euler_zyx  # noqa: E402
from missions.toss_feasibility import draw_throw  # noqa: E402

AIRFRAMES = ("ardrone2", "crazyflie", "px4_x500", "thesis_quad")
METHODS = {0: "thesis", 1: "baseline"}  # TH_METHOD
HOLD = 0.5  # s in the hand before the push
DURATION = 6.0  # s per trial
GOAL_AIRFRAMES = ("ardrone2", "crazyflie", "px4_x500")
GOAL_FEASIBLE_RECOVERY = 99.5  # % of the feasible throws, thesis method
GOAL_MEDIAN_LOSS = 0.5  # m
BEGIN, END = "<!-- toss-campaign:begin -->", "<!-- toss-campaign:end -->"

BASE_SCENARIO = ROOT / "missions" / "scenarios" / "toss.toml"  # the shipped toss: THROW, hand, ins on IMU/GPS/baro


def throw_of(seed: int):
    return draw_throw(random.Random(seed))


def trial_scenario(base: dict, airframe: str, method: int, seed: int, duration: float | None = None) -> dict:
    """The scenario dict of one trial: base with vehicle 0 thrown as draw seed's throw."""
    throw = throw_of(seed)
    data = copy.deepcopy(base)
    data["seed"] = seed
    data["duration"] = duration or data.get("duration", DURATION)
    if "metrics" in data:  # a shortened trial still opens its metrics window
        data["metrics"] = {**data["metrics"], "start": min(data["metrics"].get("start", 0.0), data["duration"])}
    v = data["vehicles"][0]
    attitude = [math.degrees(a) for a in euler_zyx(throw.attitude)]
    v.update(airframe=airframe, position=[0.0, 0.0, throw.height], attitude_deg=attitude, mode="THROW")
    for still in ("velocity", "rates", "motors_spinning", "trajectory"):  # the hand gives the motion
        v.pop(still, None)
    v["params"] = {**v.get("params", {}), "TH_METHOD": float(method)}
    v["hand"] = {"hold": HOLD, **v.get("hand", {}), "profile": "throw", "release_velocity": list(throw.velocity),
                 "release_attitude_deg": attitude, "release_rates": list(throw.rates)}
    return data


def throw_columns(seed: int) -> dict:
    throw = throw_of(seed)
    roll, pitch, yaw = (math.degrees(a) for a in euler_zyx(throw.attitude))
    return {"throw_height": throw.height, "throw_v_x": throw.velocity[0], "throw_v_y": throw.velocity[1],
            "throw_v_z": throw.velocity[2], "throw_roll_deg": roll, "throw_pitch_deg": pitch,
            "throw_yaw_deg": yaw, "throw_rate_dps": math.degrees(math.sqrt(sum(w * w for w in throw.rates)))}


def run_trial(job: tuple) -> dict:
    """One trial -> one row (runs in a worker process)."""
    base, airframe, method, trial, seed, duration = job
    from missions.runner import run_scenario
    from missions.scenario import scenario_from_dict
    scenario = scenario_from_dict(trial_scenario(base, airframe, method, seed, duration), f"toss trial {trial}")
    try:
        result = run_scenario(scenario)
    except ValueError as exc:  # the vehicle refused the mode (e.g. a method this build lacks): a failed trial
        from missions.toss_feasibility import toss_feasibility
        from sitl.airframe import load_airframe
        bound = toss_feasibility(throw_of(seed), load_airframe(airframe))  # from the drawn throw
        row = {"error": str(exc), "recovered": False, "crashed": False, "feasible": bound.feasible,
               "feasible_margin": bound.margin}
    else:
        metrics = next(iter(result.metrics.values()))
        row = {k: v for k, v in metrics.items() if not isinstance(v, (list, dict))}
    row.update(throw_columns(seed), airframe=airframe, method=METHODS[method], trial=trial, seed=seed)
    row["success"] = bool(row.get("recovered")) and not row.get("crashed")
    return row


def check_base(base: dict) -> None:
    """Fail early, in one line, when the scenario keys of the hand and THROW are not there yet."""
    from missions.scenario import scenario_from_dict
    from vocabulary.toml_schema import ConfigError
    try:
        scenario_from_dict(trial_scenario(base, AIRFRAMES[0], 0, 0), "toss campaign base")
    except ConfigError as exc:
        raise SystemExit(f"toss_campaign: the base scenario does not load ({exc}); the campaign needs the "
                         f"simulated hand ([vehicles.hand]) and the THROW mode (TH_METHOD)") from None


def run_campaign_rows(base: dict, airframes, trials: int, seed: int, workers: int,
                      duration: float | None = None) -> list[dict]:
    jobs = [(base, af, method, i, seed + i, duration) for af in airframes for method in METHODS
            for i in range(trials)]
    rows, started = [], time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for k, row in enumerate(pool.map(run_trial, jobs, chunksize=4), 1):
            rows.append(row)
            if k % max(1, len(jobs) // 50) == 0 or k == len(jobs):
                rate = k / (time.perf_counter() - started)
                ok = 100.0 * sum(r["success"] for r in rows) / k
                print(f"\r{k}/{len(jobs)} trials, {rate:.1f}/s, success {ok:.1f} %", end="", file=sys.stderr)
    print(file=sys.stderr)
    for error in sorted({r["error"] for r in rows if r.get("error")}):
        print(f"toss_campaign: trials not flown: {error}", file=sys.stderr)
    return rows


# ------------------------------------------------------------------------------ tables


def _pct(num: int, den: int) -> str:
    return "-" if den == 0 else f"{100.0 * num / den:.1f}"


def _median(values) -> str:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return f"{statistics.median(values):.2f}" if values else "-"


def failure_cause(row: dict) -> str:
    if row["success"]:
        return "recovered"
    if row.get("error"):
        return "refused to run"
    if "stage_launched" in row and row["stage_launched"] is None:  # the detector never fired
        return "never detected"
    if row.get("crashed"):
        return "crashed before upright" if row.get("t_upright") is None else "crashed after upright (too low)"
    return "not recovered by the end"


def tables(rows: list[dict], trials: int, seed: int) -> str:
    out = [f"Measured with `bench/toss_campaign.py --trials {trials} --seed {seed}` on {time.strftime('%Y-%m-%d')}: "
           f"{len(rows)} trials.", ""]
    out += ["| airframe | method | trials | recovered % | feasible % | recovered of feasible % | crashed % | "
            "median altitude loss m | median t_upright s | median t_recovered s |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    by = {}
    for r in rows:
        by.setdefault((r["airframe"], r["method"]), []).append(r)
    for (af, method), rs in sorted(by.items()):
        feas = [r for r in rs if r.get("feasible")]
        ok = [r for r in rs if r["success"]]
        out.append(f"| {af} | {method} | {len(rs)} | {_pct(len(ok), len(rs))} | {_pct(len(feas), len(rs))} | "
                   f"{_pct(sum(r['success'] for r in feas), len(feas))} | "
                   f"{_pct(sum(bool(r.get('crashed')) for r in rs), len(rs))} | "
                   f"{_median(r.get('altitude_loss') for r in ok)} | {_median(r.get('t_upright') for r in ok)} | "
                   f"{_median(r.get('t_recovered') for r in ok)} |")
    out += ["", "Method against baseline on the same throws (trial seeds):", "",
            "| airframe | both recover | thesis only | baseline only | neither | goal |", "|---|---|---|---|---|---|"]
    for af in sorted({r["airframe"] for r in rows}):
        thesis = {r["seed"]: r for r in by.get((af, "thesis"), [])}
        base = {r["seed"]: r for r in by.get((af, "baseline"), [])}
        common = sorted(set(thesis) & set(base))
        count = lambda a, b: sum(thesis[s]["success"] is a and base[s]["success"] is b for s in common)  # noqa: E731
        feas = [r for r in thesis.values() if r.get("feasible")]
        rec = 100.0 * sum(r["success"] for r in feas) / len(feas) if feas else math.nan
        losses = [r["altitude_loss"] for r in thesis.values() if r["success"] and r.get("altitude_loss") is not None]
        loss = statistics.median(losses) if losses else math.nan
        goal = "-"
        if af in GOAL_AIRFRAMES:
            met = rec >= GOAL_FEASIBLE_RECOVERY and loss <= GOAL_MEDIAN_LOSS and count(False, True) == 0
            goal = "met" if met else f"missed ({rec:.1f} % of feasible, median loss {loss:.2f} m, " \
                                     f"{count(False, True)} baseline-only)"
        out.append(f"| {af} | {count(True, True)} | {count(True, False)} | {count(False, True)} | "
                   f"{count(False, False)} | {goal} |")
    out += ["", "Why throws fail (feasible throws only; infeasible ones are beyond any controller):", "",
            "| airframe | method | crashed before upright | crashed after upright (too low) | not recovered by the end "
            "| never detected | refused to run |", "|---|---|---|---|---|---|---|"]
    causes = ("crashed before upright", "crashed after upright (too low)", "not recovered by the end", "never detected",
              "refused to run")
    for (af, method), rs in sorted(by.items()):
        tally = [sum(failure_cause(r) == c for r in rs if r.get("feasible")) for c in causes]
        out.append(f"| {af} | {method} | " + " | ".join(map(str, tally)) + " |")
    worst = worst_failures(rows)
    if worst:
        out += ["", "Worst failures of the thesis method (feasible throws with the largest bound margin):", "",
                "| airframe | trial seed | tilt deg | rate deg/s | v_z m/s | height m | margin m | cause | figures |",
                "|---|---|---|---|---|---|---|---|---|"]
        for r in worst:
            stem = f"worst_{r['airframe']}_{r['seed']}"
            out.append(f"| {r['airframe']} | {r['seed']} | {r['initial_tilt_deg']:.0f} | {r['initial_rate_dps']:.0f} | "
                       f"{r['throw_v_z']:.2f} | {r['throw_height']:.2f} | {r['feasible_margin']:.2f} | "
                       f"{failure_cause(r)} | [timeline](toss/{stem}_timeline.png), "
                       f"[quaternion](toss/{stem}_quaternion.png), [Euler](toss/{stem}_euler.png) |")
    out += ["", "Summaries: " + ", ".join(f"[{af}](toss/campaign_{af}.png)"
                                           for af in sorted({r['airframe'] for r in rows}))]
    return "\n".join(out)


def worst_failures(rows: list[dict], per_airframe: int = 2) -> list[dict]:
    out = []
    for af in sorted({r["airframe"] for r in rows}):
        failed = [r for r in rows if r["airframe"] == af and r["method"] == "thesis" and r.get("feasible")
                  and not r["success"] and not r.get("error")]
        out += sorted(failed, key=lambda r: -r["feasible_margin"])[:per_airframe]
    return out


def write_doc(doc: Path, text: str) -> None:
    """Replace the section between the markers (a new file is just that section)."""
    body = doc.read_text() if doc.exists() else f"{BEGIN}\n{END}\n"
    if BEGIN not in body or END not in body:
        raise SystemExit(f"toss_campaign: {doc} has no {BEGIN} ... {END} section")
    head, rest = body.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    doc.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}")


def write_figures(rows: list[dict], base: dict, fig_dir: Path, duration: float | None = None) -> None:
    from missions.runner import run_scenario
    from missions.scenario import scenario_from_dict
    from missions.toss_plots import plot_toss, plot_toss_campaign
    for af in sorted({r["airframe"] for r in rows}):
        plot_toss_campaign([r for r in rows if r["airframe"] == af], fig_dir / f"campaign_{af}.png",
                           title=f"toss campaign: {af}")
    for r in worst_failures(rows):  # replayed: trials are deterministic for their seed
        scenario = scenario_from_dict(trial_scenario(base, r["airframe"], 0, r["seed"], duration), "worst throw")
        result = run_scenario(scenario)
        name = next(iter(result.logs))
        plot_toss(result.logs[name], result.metrics[name], fig_dir / f"worst_{r['airframe']}_{r['seed']}.png",
                  title=f"{r['airframe']}, trial seed {r['seed']}: {failure_cause(r)}")


def write_rows(rows: list[dict], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    clean = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()} for r in rows]
    (out / "rows.json").write_text(json.dumps(clean, indent=1) + "\n")
    keys = sorted({k for r in rows for k in r})
    with (out / "rows.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        writer.writerows(clean)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=1000, help="throws per airframe and method (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="trial i uses seed + i (default 0)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: all cores)")
    parser.add_argument("--airframes", nargs="+", default=list(AIRFRAMES), choices=AIRFRAMES)
    parser.add_argument("--scenario", type=Path, help="base scenario TOML (default missions/scenarios/toss.toml)")
    parser.add_argument("--duration", type=float, help=f"simulated s per trial (default: the base's, {DURATION:g})")
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "toss", help="rows.json / rows.csv here")
    parser.add_argument("--doc", type=Path, default=ROOT / "docs" / "TOSS.md", help="document to fill in")
    parser.add_argument("--figures", type=Path, default=ROOT / "docs" / "toss", help="figure directory")
    parser.add_argument("--from-rows", type=Path, help="skip the runs: tables and figures from this rows.json")
    args = parser.parse_args(argv)
    from vocabulary.toml_schema import read_toml
    base = read_toml(args.scenario or BASE_SCENARIO)
    if args.from_rows:
        rows = json.loads(args.from_rows.read_text())
        trials = max(r["trial"] for r in rows) + 1
    else:
        check_base(base)
        rows = run_campaign_rows(base, args.airframes, args.trials, args.seed, args.workers, args.duration)
        write_rows(rows, args.out)
        trials = args.trials
        print(f"rows: {args.out / 'rows.json'}")
    write_doc(args.doc, tables(rows, trials, args.seed))
    args.figures.mkdir(parents=True, exist_ok=True)
    write_figures(rows, base, args.figures, args.duration)
    print(f"tables: {args.doc}; figures: {args.figures}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
