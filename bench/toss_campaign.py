"""The toss campaign of docs/TOSS.md: N default throws per airframe, THROW's thesis method against
its ArduCopter-like baseline on the same throws, tables and figures written into docs/TOSS.md.

Run:  .venv/bin/python bench/toss_campaign.py [--trials 1000] [--seed 0] [--workers K] [--engine dask]
      .venv/bin/python bench/toss_campaign.py --trials 20 --airframes ardrone2 --out out/toss_quick
      .venv/bin/python bench/toss_campaign.py --from-rows out/toss/trials.json      # tables only
      make toss                                                                    # the default run

The trials run on the campaign engine (missions/campaign.py, missions/campaign_engines.py: a local
process pool, or a Dask cluster with --engine dask [--scheduler tcp://HOST:8786]) from the campaign
scenario missions/scenarios/toss_campaign.toml (`--scenario` replaces it): its `[campaign.draws]`
are the default throws.  For each airframe the bench writes OUT/toss_AIRFRAME.toml, that file with
its `airframe = ...` line changed, and runs it twice with --param TH_METHOD=0 (thesis) and 1
(baseline).  The trial seeds depend on --seed only, so every airframe and both methods fly the
same throws, and `quatstack run OUT/toss_AIRFRAME.toml --trial SEED --param TH_METHOD=0` replays a
row (the tables name the worst ones).

Outputs: OUT/trials.json and OUT/trials.csv (one row per trial: the campaign row of
missions/campaign.py, i.e. the drawn values and the toss metrics of missions/toss_metrics.py, plus
`airframe` and `method`), the section between the toss-campaign markers of docs/TOSS.md (--doc),
and docs/toss/*.png (--figures): a campaign summary per airframe and the Fig. 4.37-4.44 views of
the worst failed feasible throws.  A method the vehicle refuses (a build without the baseline) is
reported and left out.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

AIRFRAMES = ("ardrone2", "crazyflie", "px4_x500", "thesis_quad")
METHODS = {0: "thesis", 1: "baseline"}  # TH_METHOD
GOAL_AIRFRAMES = ("ardrone2", "crazyflie", "px4_x500")
GOAL_FEASIBLE_RECOVERY = 99.5  # % of the feasible throws, thesis method
GOAL_MEDIAN_LOSS = 0.5  # m
BEGIN, END = "<!-- toss-campaign:begin -->", "<!-- toss-campaign:end -->"
BASE_SCENARIO = ROOT / "missions" / "scenarios" / "toss_campaign.toml"
_AIRFRAME_LINE = re.compile(r'^airframe = "[^"]*"', re.M)


def airframe_file(base: Path, airframe: str, out: Path) -> Path:
    """OUT/toss_AIRFRAME.toml: the base campaign with its (one) vehicle's airframe replaced."""
    text = base.read_text()
    if len(_AIRFRAME_LINE.findall(text)) != 1:
        raise SystemExit(f"toss_campaign: {base} must have exactly one `airframe = \"...\"` line")
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"toss_{airframe}.toml"
    path.write_text(_AIRFRAME_LINE.sub(f'airframe = "{airframe}"', text))
    return path


def load(path: Path, method: int, duration: float | None):
    from missions.campaign import load_campaign
    campaign = load_campaign(path, params={"TH_METHOD": float(method)})
    if duration is not None:  # a shorter campaign (its rows replay only at the file's duration)
        metrics = campaign.data.get("metrics", {})
        data = {**campaign.data, "duration": duration,
                "metrics": {**metrics, "start": min(metrics.get("start", 0.0), duration)}}
        campaign = dataclasses.replace(campaign, data=data)
    return campaign


def run_campaign_rows(base: Path, airframes, trials: int, seed: int, engine_name: str, workers: int | None,
                      scheduler: str | None, out: Path, duration: float | None = None) -> list[dict]:
    from missions.campaign import TrialError, trial_specs
    from missions.campaign_engines import make_engine
    specs = trial_specs(seed, trials)
    rows = []
    with make_engine(engine_name, workers, scheduler) as engine:
        for airframe in airframes:
            path = airframe_file(base, airframe, out)
            for method, label in METHODS.items():
                started, group = time.perf_counter(), []
                try:
                    for row in engine.map(load(path, method, duration), specs):
                        group.append({**row, "airframe": airframe, "method": label})
                except TrialError as exc:
                    print(f"toss_campaign: {airframe} {label}: not flown: {exc}", file=sys.stderr)
                    continue
                wall = time.perf_counter() - started
                won = sum(r["success"] for r in group)
                print(f"{airframe} {label}: {len(group)} trials in {wall:.0f} s ({len(group) / wall:.2f}/s), "
                      f"success {won}", file=sys.stderr)
                rows += sorted(group, key=lambda r: r["trial"])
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
    if "stage_launched" in row and row["stage_launched"] is None:  # the detector never fired
        return "never detected"
    if row.get("crashed"):
        return "crashed before upright" if row.get("t_upright") is None else "crashed after upright (too low)"
    return "not recovered by the end"


def tables(rows: list[dict], trials: int, seed: int) -> str:
    out = [f"Measured with `bench/toss_campaign.py --trials {trials} --seed {seed}` on {time.strftime('%Y-%m-%d')}: "
           f"{len(rows)} trials.  Replay a row: `quatstack run out/toss/toss_AIRFRAME.toml --trial SEED "
           f"--param TH_METHOD=0 --plot trial.png`.", ""]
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
            "| never detected |", "|---|---|---|---|---|---|"]
    causes = ("crashed before upright", "crashed after upright (too low)", "not recovered by the end", "never detected")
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
                       f"{r['release_v_z']:.2f} | {r['release_height']:.2f} | {r['feasible_margin']:.2f} | "
                       f"{failure_cause(r)} | [timeline](toss/{stem}_timeline.png), "
                       f"[quaternion](toss/{stem}_quaternion.png), [Euler](toss/{stem}_euler.png) |")
    out += ["", "Summaries: " + ", ".join(f"[{af}](toss/campaign_{af}.png)"
                                           for af in sorted({r['airframe'] for r in rows}))]
    return "\n".join(out)


def worst_failures(rows: list[dict], per_airframe: int = 2) -> list[dict]:
    out = []
    for af in sorted({r["airframe"] for r in rows}):
        failed = [r for r in rows if r["airframe"] == af and r["method"] == "thesis" and r.get("feasible")
                  and not r["success"]]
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


def write_figures(rows: list[dict], out: Path, fig_dir: Path, duration: float | None = None) -> None:
    from missions.campaign import trial_scenario
    from missions.runner import run_scenario
    from missions.toss_plots import plot_toss, plot_toss_campaign
    for af in sorted({r["airframe"] for r in rows}):
        plot_toss_campaign([r for r in rows if r["airframe"] == af], fig_dir / f"campaign_{af}.png",
                           title=f"toss campaign: {af}")
    for r in worst_failures(rows):  # replayed: a trial is fixed by its seed
        scenario, _ = trial_scenario(load(out / f"toss_{r['airframe']}.toml", 0, duration), r["seed"])
        result = run_scenario(scenario)
        name = next(iter(result.logs))
        plot_toss(result.logs[name], result.metrics[name], fig_dir / f"worst_{r['airframe']}_{r['seed']}.png",
                  title=f"{r['airframe']}, trial seed {r['seed']}: {failure_cause(r)}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=1000, help="throws per airframe and method (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="campaign seed: the trial seeds (default 0)")
    parser.add_argument("--engine", default="local", choices=("local", "dask"), help="campaign engine (default local)")
    parser.add_argument("--workers", type=int, help="processes (default: all cores)")
    parser.add_argument("--scheduler", help="Dask scheduler address (--engine dask; default: a LocalCluster)")
    parser.add_argument("--airframes", nargs="+", default=list(AIRFRAMES), choices=AIRFRAMES)
    parser.add_argument("--scenario", type=Path, default=BASE_SCENARIO,
                        help="campaign scenario (default missions/scenarios/toss_campaign.toml)")
    parser.add_argument("--duration", type=float, help="simulated s per trial (default: the scenario's)")
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "toss", help="trials.json / .csv and the "
                        "per-airframe campaign files here (default out/toss)")
    parser.add_argument("--doc", type=Path, default=ROOT / "docs" / "TOSS.md", help="document to fill in")
    parser.add_argument("--figures", type=Path, default=ROOT / "docs" / "toss", help="figure directory")
    parser.add_argument("--from-rows", type=Path, help="skip the runs: tables and figures from this trials.json")
    args = parser.parse_args(argv)
    from missions.campaign import write_trials
    from vocabulary.toml_schema import ConfigError
    try:
        if args.from_rows:
            doc = json.loads(args.from_rows.read_text())
            rows, trials, seed = doc["rows"], doc["campaign"]["trials"], doc["campaign"]["seed"]
        else:
            rows = run_campaign_rows(args.scenario, args.airframes, args.trials, args.seed, args.engine,
                                     args.workers, args.scheduler, args.out, args.duration)
            trials, seed = args.trials, args.seed
            meta = {"scenario": str(args.scenario), "seed": seed, "trials": trials, "airframes": args.airframes,
                    "methods": METHODS, "duration": args.duration}
            csv_path, json_path = write_trials(rows, args.out, meta)
            print(f"rows: {json_path}, {csv_path}")
        if not rows:
            raise SystemExit("toss_campaign: no trial was flown")
        write_doc(args.doc, tables(rows, trials, seed))
        args.figures.mkdir(parents=True, exist_ok=True)
        write_figures(rows, args.out, args.figures, args.duration)
    except ConfigError as exc:
        raise SystemExit(f"toss_campaign: {exc}") from None
    print(f"tables: {args.doc}; figures: {args.figures}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
