"""`quatstack campaign`: Monte-Carlo trials of a scenario's `[campaign]` on a process pool or a
Dask cluster, with a progress bar, one row per trial (CSV, JSON) and a summary figure."""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from missions.cli_parser import count, param_assignment, seed
from vocabulary.toml_schema import ConfigError

DESCRIPTION = ("Run independent trials of a scenario whose random parts its [campaign] table draws "
               "(docs/campaigns.md): each trial is the scenario with its own draws and world seed, flown "
               "headless; writes DIR/trials.csv, DIR/trials.json (one row per trial, with the seed that "
               "replays it) and DIR/summary.png.")
EPILOG = """\
examples:
  quatstack campaign tumble_campaign --trials 10 --out out/tumble
  quatstack campaign tumble_campaign --trials 10 --seed 7 --workers 2 --out out/tumble7
  quatstack campaign tumble_campaign --trials 6 --engine dask --workers 2 --out out/tumble_dask
  quatstack campaign tumble_campaign --trials 6 --controller bounded --quiet --out out/bounded

A trial is fixed by its seed (the `seed` column): `quatstack run SCENARIO --trial SEED` flies it
again, the same row, and `--plot` draws it. The same --seed gives the same trials on every engine
and any --workers. On a cluster: `dask scheduler` on one machine, `dask worker tcp://HOST:8786`
on each, then --engine dask --scheduler tcp://HOST:8786 (workers need quatstack installed).
"""


def add_parser(subparsers) -> argparse.ArgumentParser:
    from missions.campaign_engines import ENGINES
    p = subparsers.add_parser("campaign", help="Monte-Carlo trials of a scenario's [campaign], local or on Dask",
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", metavar="SCENARIO", help="scenario TOML file with a [campaign] table, or a built-in name")
    p.add_argument("--trials", type=count, metavar="N", help="how many trials (default: the file's campaign.trials)")
    p.add_argument("--seed", type=seed, default=0, metavar="S", help="campaign seed (default 0)")
    p.add_argument("--workers", type=count, metavar="K",
                   help="worker processes (default: every core; 1 runs the trials in this process). With "
                        "--scheduler the cluster's workers run them")
    p.add_argument("--engine", default="local", choices=ENGINES,
                   help="local: a process pool here (default); dask: a Dask distributed cluster")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="the Dask scheduler, e.g. tcp://host:8786 (default: a LocalCluster started here)")
    p.add_argument("--out", metavar="DIR", help="output directory (default out/campaign/NAME)")
    p.add_argument("--controller", metavar="NAME", help="override every vehicle's controller in every trial")
    p.add_argument("--param", action="append", type=param_assignment, metavar="NAME=VALUE",
                   help="override a parameter on every vehicle in every trial (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_campaign)
    return p


def replay_command(args, trial_seed: int, plot: Path) -> str:
    """The `quatstack run` line that flies one trial again, with this campaign's overrides."""
    words = ["quatstack", "run", args.scenario, "--trial", str(trial_seed)]
    if args.controller:
        words += ["--controller", args.controller]
    for name, value in args.param or []:
        words += ["--param", f"{name}={value:g}"]
    return shlex.join(words + ["--plot", str(plot)])


def cmd_campaign(args) -> int:
    from missions.campaign import TrialError, check_row, load_campaign, trial_specs, write_trials
    from missions.campaign_engines import make_engine
    from missions.cli import _check_writable, _written

    campaign = load_campaign(args.scenario, args.controller, dict(args.param or []))
    engine = make_engine(args.engine, args.workers, args.scheduler)  # refuses a bad choice before any output
    n = args.trials or campaign.trials
    out = Path(args.out or Path("out") / "campaign" / campaign.name)
    for name in ("trials.csv", "trials.json", "summary.png"):
        _check_writable("--out", out / name)
    specs = trial_specs(args.seed, n)
    rows: list[dict] = []
    from tqdm import tqdm
    with engine:
        started = time.perf_counter()
        with tqdm(total=n, unit="trial", desc=campaign.name, file=sys.stderr, disable=args.quiet,
                  dynamic_ncols=True) as bar:
            try:
                for row in engine.map(campaign, specs):
                    if not rows:
                        check_row(campaign, row)  # a misspelt metric stops the campaign at its first trial
                    rows.append(row)
                    won = sum(r["success"] for r in rows)
                    bar.set_postfix_str(f"success {won}/{len(rows)} ({won / len(rows):.0%})", refresh=False)
                    bar.update(1)
            except TrialError as exc:
                bar.close()
                print(f"quatstack campaign: error: {exc}; fly it with: "
                      f"{replay_command(args, exc.seed, out / 'trial.png')}", file=sys.stderr)
                return 1
        wall = time.perf_counter() - started
    rows.sort(key=lambda r: r["trial"])
    won = sum(r["success"] for r in rows)
    meta = {"scenario": campaign.name, "source": campaign.source, "seed": args.seed, "trials": n,
            "engine": engine.description, "controller": args.controller, "params": dict(args.param or []),
            "success_rule": str(campaign.success), "successes": won, "success_rate": won / n,
            "wall_time_s": wall, "trials_per_s": n / wall,
            "draws": {d.key: {"dist": d.dist, **d.params} for d in campaign.draws}}
    csv_path, json_path = _written("--out", out, lambda: write_trials(rows, out, meta))
    from missions.campaign_plots import plot_summary
    figure = _written("--out", out, lambda: plot_summary(campaign, rows, out / "summary.png"))
    print(f"{campaign.name}: {n} trials in {wall:.1f} s ({n / wall:.2f} trials/s; {engine.description}), seed {args.seed}")
    print(f"  success ({campaign.success}): {won} of {n} ({won / n:.1%})")
    print(f"  rows: {csv_path}, {json_path}")
    print(f"  summary: {figure}")
    failed = [r for r in rows if not r["success"]]
    example = failed[0] if failed else rows[0]
    print(f"  replay trial {example['trial']} ({'the first failure' if failed else 'the first'}): "
          f"{replay_command(args, example['seed'], out / 'trial.png')}")
    return 0

