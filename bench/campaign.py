"""Campaign throughput: trials per second on one worker (in-process), a local process pool of two
workers, and the Dask engine (a LocalCluster of two worker processes), the same trials in one
run, as ratios against one worker.

    .venv/bin/python bench/campaign.py [--scenario tumble_campaign] [--trials 60] [--repeat 3]

Each engine is started and warmed up (one trial per worker: imports, first allocations) before
it is timed, so the figures are the steady rate a long campaign sees; the start-up is printed
apart. Runs alternate between the engines, and each figure is the best of --repeat runs, since
the machine is shared. The rows of every engine must be identical (checked). The last line
splits one trial, in-process, into its setup (draws, scenario built and checked) and its flight.
"""

from __future__ import annotations

import argparse
import time

from missions.campaign import load_campaign, run_trial, trial_scenario, trial_specs
from missions.campaign_engines import DaskEngine, LocalEngine
from missions.runner import run_scenario


def timed_rows(engine, campaign, specs) -> tuple[float, list[dict]]:
    started = time.perf_counter()
    rows = sorted(engine.map(campaign, specs), key=lambda r: r["trial"])
    return time.perf_counter() - started, rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="tumble_campaign", help="a scenario with [campaign] (default tumble_campaign)")
    parser.add_argument("--trials", type=int, default=60, help="trials per timed run (default 60)")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per engine, the best is kept (default 3)")
    parser.add_argument("--workers", type=int, default=2, help="workers of the pool and of the cluster (default 2)")
    args = parser.parse_args()
    campaign = load_campaign(args.scenario)
    specs = trial_specs(0, args.trials)
    warm = trial_specs(1, args.workers)  # other trials: the warm-up is not among the timed ones
    engines = {"1 worker": LocalEngine(1), f"local, {args.workers} workers": LocalEngine(args.workers),
               f"dask, {args.workers} workers": DaskEngine(workers=args.workers)}
    runs: dict[str, list[float]] = {name: [] for name in engines}
    rows_of: dict[str, list[dict]] = {}
    start_up: dict[str, float] = {}
    for name, engine in engines.items():
        started = time.perf_counter()
        engine.__enter__()
        list(engine.map(campaign, warm))
        start_up[name] = time.perf_counter() - started
    try:
        for _ in range(args.repeat):
            for name, engine in engines.items():
                wall, rows = timed_rows(engine, campaign, specs)
                runs[name].append(args.trials / wall)
                rows_of[name] = rows
    finally:
        for engine in engines.values():
            engine.__exit__(None, None, None)
    first = next(iter(rows_of.values()))
    identical = all(rows == first for rows in rows_of.values())
    base = max(runs["1 worker"])
    print(f"{'engine':22s} {'trials/s (runs)':32s} {'best':>7s} {'vs 1 worker':>12s} {'start-up s':>11s}")
    for name, rates in runs.items():
        listed = ", ".join(f"{r:.2f}" for r in rates)
        print(f"{name:22s} {listed:32s} {max(rates):7.2f} {max(rates) / base:11.2f}x {start_up[name]:11.2f}")
    print(f"{args.trials} trials of {campaign.name} per run; rows identical on every engine: {'yes' if identical else 'NO'}")
    spec = specs[0]
    started = time.perf_counter()
    scenario, _ = trial_scenario(campaign, spec.seed)
    setup = time.perf_counter() - started
    started = time.perf_counter()
    run_scenario(scenario)
    flight = time.perf_counter() - started
    started = time.perf_counter()
    run_trial(campaign, spec)
    whole = time.perf_counter() - started
    print(f"one trial in-process: setup {1e3 * setup:.2f} ms, flight {1e3 * flight:.0f} ms, run_trial {1e3 * whole:.0f} ms")
    if not identical:
        raise SystemExit("rows differ between engines")


if __name__ == "__main__":
    main()
