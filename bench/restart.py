"""Crash and restart in the air, many times: the onboard process dies mid-flight and starts again on
its state directory (missions/restart_trial.py), and the promises of docs/RELIABILITY.md hold.

    .venv/bin/python bench/restart.py --trials 20 --processes 5

--trials N: N in-process trials for each mode (MISSION, HOLD, RTL; seeds 0..N-1: altitude, square
size and the moment of death drawn from the seed), `--outage` s with the motors off between the
death and the new process's first frame.  --processes M: M kill -9 trials with real processes in
lockstep (`quatstack up`'s simulator and companion, the demo plan, killed after item 1, 2, 3, 1, ...).
Prints one markdown row per kind and mode: trials, failures (any promise broken), and the worst
height lost, sink, home drift; then the failed trials, if any.
"""

from __future__ import annotations

import argparse
import math
import shutil
import tempfile
import time
from pathlib import Path

from missions.restart_trial import Trial, in_process_trial, process_trial

MODES = ("MISSION", "HOLD", "RTL")


def row(name: str, trials: list, seconds: float) -> str:
    failed = [t for t in trials if not t.ok]
    def worst_of(values) -> float:  # a trial that never got that far has no figure (NaN)
        known = [v for v in values if not math.isnan(v)]
        return max(known) if known else math.nan

    worst = (worst_of(t.height_loss for t in trials), worst_of(t.sink for t in trials),
             worst_of(t.home_drift for t in trials))
    return (f"| {name} | {len(trials)} | {len(failed)} | {worst[0]:.2f} | {worst[1]:.2f} | {worst[2]:.3f} | "
            f"{sum(t.touched_ground for t in trials)} | {seconds / len(trials):.1f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=20, help="in-process trials per mode (default 20)")
    parser.add_argument("--modes", default=",".join(MODES), help=f"in-process modes (default {','.join(MODES)})")
    parser.add_argument("--outage", type=float, default=0.05, help="s with the motors off in-process (default 0.05)")
    parser.add_argument("--processes", type=int, default=5, help="kill -9 trials with real processes (default 5)")
    args = parser.parse_args()
    print("| kind | trials | failures | worst height lost m | worst sink m/s | worst home drift m | ground hits "
          "| s per trial |")
    print("|---|---|---|---|---|---|---|---|")
    failures = []
    for mode in [m for m in args.modes.split(",") if m] if args.trials else []:
        started = time.perf_counter()
        trials = [in_process_trial(seed, mode, args.outage) for seed in range(args.trials)]
        print(row(f"in-process {mode}, {args.outage:g} s outage", trials, time.perf_counter() - started), flush=True)
        failures += [(mode, seed, t) for seed, t in enumerate(trials) if not t.ok]
    if args.processes:
        started = time.perf_counter()
        trials = []
        for n in range(args.processes):
            workdir = Path(tempfile.mkdtemp(prefix="restart-trial-"))
            try:
                trial = process_trial(workdir, kill_after_item=1 + n % 3)
            except Exception as exc:  # a flight that could not finish is a failed trial, kept for a look
                trial = Trial("processes", f"MISSION item {1 + n % 3}", finished=False,
                              resumed_text=f"{type(exc).__name__}: {exc} (logs in {workdir})")
            trials.append(trial)
            if trial.ok:
                shutil.rmtree(workdir, ignore_errors=True)
        print(row("processes, kill -9 in MISSION (lockstep)", trials, time.perf_counter() - started), flush=True)
        failures += [("processes", n, t) for n, t in enumerate(trials) if not t.ok]
    for kind, n, t in failures:
        print(f"failed: {kind} {n} ({t.case}): lost {t.height_loss:.2f} m, sink {t.sink:.2f} m/s, home "
              f"{t.home_drift:.3f} m, ground {t.touched_ground}, finished {t.finished}, said {t.resumed_text!r}")


if __name__ == "__main__":
    main()
