"""The §4.2.3 study of docs/FLEETS.md: PSO, APF and MPC from the same 20 random starts.

Run:  .venv/bin/python bench/fleets.py --trials 20 --seed 0    (or: make fleets)
      [--workers 2] [--out out/fleets] [--doc docs/FLEETS.md] [--figures docs/fleets] [--duration S]

Each method is the campaign `formation_study` (missions/scenarios/formation_study.toml) with
FRM_PLANNER = 0, 1, 2: the trials are the campaign's own (missions/campaign.py trial_scenario and
trial_row, the seeds of --seed), so each method's rows, written to out/fleets/METHOD/trials.json,
are the rows `quatstack campaign formation_study --param FRM_PLANNER=K --seed S` writes. One pass
also keeps each trial's distances over time for the figures. Writes the table between the study
markers of docs/FLEETS.md (a --doc that does not exist is written with the table alone) and
docs/fleets/study_distances.png, docs/fleets/study_paths.png. --duration shortens every flight
(a quick check that the study runs; the documented figures are of the scenario's 45 s).
"""

from __future__ import annotations

import argparse
import multiprocessing
import re
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from companion.planners import PLANNER_NAMES  # noqa: E402
from missions import fleet_plots  # noqa: E402
from missions.plots import save_figure  # noqa: E402
from missions.campaign import load_campaign, trial_row, trial_scenario, trial_specs, write_trials  # noqa: E402
from missions.fleet_metrics import fleet_series, formation_goal  # noqa: E402
from missions.runner import run_scenario  # noqa: E402

SCENARIO = "formation_study"
SERIES_DT = 0.1  # s between the kept samples of a trial's distances (the planning period)
BEGIN, END = "<!-- fleets:study begin (bench/fleets.py writes this table) -->", "<!-- fleets:study end -->"


def fly(job) -> tuple:
    """One trial: (method, index, the campaign's row, its series from the planning start)."""
    method, campaign, spec, duration = job
    scenario, values = trial_scenario(campaign, spec.seed)
    result = run_scenario(scenario, duration)
    metrics = next(iter(result.metrics.values()))
    row = trial_row(campaign, spec, values, metrics)
    logs = list(result.logs.values())
    t = logs[0]["t"]
    start = metrics["fleet"]["start_s"]
    every = max(1, int(round(SERIES_DT / (t[1] - t[0]))))
    keep = np.nonzero(t >= start - 1e-9)[0][::every]
    positions = np.stack([np.stack([log["p_x"], log["p_y"]], axis=-1) for log in logs], axis=1)[keep]
    target = np.array(scenario.targets[0]["position"][:2], dtype=float)
    series = fleet_series(t[keep], positions, target)
    plan_us = [float(np.mean(log["tm_FRM_PLANUS"][log["tm_FRM_PLANUS"] > 0.0])) for log in logs]
    return method, spec.index, row, {"t": series.t - start, "mean_between": series.mean_between,
                                     "mean_to_target": series.mean_to_target, "positions": series.positions,
                                     "target": target, "plan_us": statistics.mean(plan_us)}


def _mean_max(values: list[float], digits: int = 2) -> str:
    return f"{statistics.mean(values):.{digits}f} / {max(values):.{digits}f}" if values else "-"


def table(rows: dict[str, list[dict]], series: dict[str, list[dict]], trials: int) -> str:
    lines = ["| method | converged | time to converge (s), mean / max | closest pair (m), min / mean | "
             "closer than c | overshoot, to target (m), mean / max | overshoot, between (m), mean / max | "
             "sign changes per trial, to target / between | path per agent (m) | RMS acceleration (m/s²) | "
             "plan time (µs) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for method, method_rows in rows.items():
        def col(name):
            return [r[f"fleet.{name}"] for r in method_rows if r.get(f"fleet.{name}") is not None]
        converged = [r for r in method_rows if r.get("fleet.converged")]
        times = [r["fleet.converge_time_s"] for r in converged]
        separation = col("min_separation_m")
        lines.append(
            f"| {method.upper()} | {len(converged)}/{trials} | {_mean_max(times, 1)} | "
            f"{min(separation):.2f} / {statistics.mean(separation):.2f} | "
            f"{sum(1 for r in method_rows if r.get('fleet.safety_violated'))} | "
            f"{_mean_max(col('overshoot_target_m'))} | {_mean_max(col('overshoot_agents_m'))} | "
            f"{statistics.mean(col('sign_changes_target')):.1f} / {statistics.mean(col('sign_changes_agents')):.1f} | "
            f"{statistics.mean(col('path_m')):.2f} | {statistics.mean(col('rms_accel')):.3f} | "
            f"{statistics.mean(s['plan_us'] for s in series[method]):.0f} |")
    return "\n".join(lines)


def write_table(doc: Path, text: str) -> None:
    if not doc.exists():
        doc.parent.mkdir(parents=True, exist_ok=True)
        doc.write_text(f"{BEGIN}\n{END}\n")
    content = doc.read_text()
    pattern = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.S)
    if not pattern.search(content):
        raise SystemExit(f"{doc}: no study markers ({BEGIN} ... {END})")
    doc.write_text(pattern.sub(lambda _: f"{BEGIN}\n{text}\n{END}", content))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20, help="random starts per method (default 20)")
    ap.add_argument("--seed", type=int, default=0, help="campaign seed: the same starts for every method")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "fleets", help="rows per method (trials.json)")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "FLEETS.md", help="the table goes here")
    ap.add_argument("--figures", type=Path, default=ROOT / "docs" / "fleets", help="the figures go here")
    ap.add_argument("--duration", type=float, default=None, help="s of each flight (default: the scenario's)")
    args = ap.parse_args(argv)
    campaigns = {name: load_campaign(SCENARIO, params={"FRM_PLANNER": index}) for index, name in enumerate(PLANNER_NAMES)}
    specs = trial_specs(args.seed, args.trials)
    jobs = [(name, campaign, spec, args.duration) for name, campaign in campaigns.items() for spec in specs]
    started = time.perf_counter()
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        done = []
        for result in pool.imap_unordered(fly, jobs):
            done.append(result)
            print(f"\r{len(done)}/{len(jobs)} trials", end="", flush=True)
    print(f" in {time.perf_counter() - started:.0f} s")
    done.sort(key=lambda r: (PLANNER_NAMES.index(r[0]), r[1]))
    rows = {name: [r[2] for r in done if r[0] == name] for name in campaigns}
    series = {name: [r[3] for r in done if r[0] == name] for name in campaigns}
    for name, method_rows in rows.items():
        write_trials(method_rows, args.out / name, {"scenario": SCENARIO, "planner": name, "seed": args.seed,
                                                   "trials": args.trials})
    text = table(rows, series, args.trials)
    print(text)
    write_table(args.doc, text)
    first = campaigns[PLANNER_NAMES[0]]
    scenario, _ = trial_scenario(first, specs[0].seed)
    goal = formation_goal(scenario.vehicles[0].params or {}, len(scenario.vehicles), 0.0)
    for name, figure in (("study_distances.png", fleet_plots.averages_figure(series, goal)),
                         ("study_paths.png", fleet_plots.top_view_figure(series, goal))):
        print(f"wrote {save_figure(figure, args.figures / name)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
