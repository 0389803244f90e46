"""Every failsafe, every time: each injected fault over many seeds, in-process lockstep.

    .venv/bin/python bench/faults.py --seeds 20              # the long run (docs/RELIABILITY.md, Faults)
    .venv/bin/python bench/faults.py --seeds 2 --only battery   # cases whose name holds "battery"

Each case (missions/fault_trials.py CASES) takes off to 2 m, holds, and at 6 s gets its fault
(sitl/faults.py); a trial passes when the documented failsafe's STATUSTEXT comes within its
deadline, the vehicle enters the documented mode and ends as docs/mavlink.md (Failsafes) says.
Prints a markdown table: trials, failures, worst (longest) detection time, worst touchdown
speed, the outcomes seen, and the first failure's reason.
"""

from __future__ import annotations

import argparse
import sys
import time

from missions.fault_trials import CASES, campaign


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="\n\n".join(__doc__.split("\n\n")[1:]))
    parser.add_argument("--seeds", type=int, default=20, help="trials per case, seeds 1..N (default 20)")
    parser.add_argument("--only", default="", help="run only the cases whose name contains this text")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds: at least 1")
    cases = [c for c in CASES if args.only.lower() in c.name.lower()]
    if not cases:
        parser.error(f"--only {args.only!r}: no such case (cases: {', '.join(c.name for c in CASES)})")
    started = time.perf_counter()

    def progress(case, results):
        bad = sum(not r.ok for r in results)
        print(f"  {case.name}: {len(results)} trials, {bad} failed", file=sys.stderr, flush=True)

    rows = campaign(cases, range(1, args.seeds + 1), progress)
    print("| fault | detection (STATUSTEXT) | deadline s | action | outcome promised | trials | failures "
          "| worst detection s | worst touchdown m/s | outcomes seen | first failure |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        case = row["case"]
        worst = f"{row['worst_detection']:.3f}" if row["worst_detection"] is not None else "never"
        touch = f"{row['worst_touchdown']:.2f}" if row["worst_touchdown"] is not None else "-"
        print(f"| {case.name} | {case.text} | {case.deadline:.2f} | {case.action} | {' or '.join(case.outcome)} "
              f"| {row['trials']} | {row['failures']} | {worst} | {touch} | {', '.join(row['outcomes'])} "
              f"| {row['first_failure'] or '-'} |")
    total = sum(r["trials"] for r in rows)
    failed = sum(r["failures"] for r in rows)
    print(f"\n{total} trials, {failed} failed, {time.perf_counter() - started:.0f} s wall")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
