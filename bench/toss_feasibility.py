"""Share of the default throws that the physical bound of missions/toss_feasibility.py calls feasible.

Run:  .venv/bin/python bench/toss_feasibility.py [--n 10000] [--seed 0] [--delay 0.1 ...]

Prints, per built-in airframe of the toss campaign, the bound's numbers (alpha = tau_max / J_xx,
braking (T/W - 1) g, spin-up dead time) and the feasible fraction of N throws drawn from the
default distribution (docs/TOSS.md) for each detection delay given (s, release to motors on).
The same seed draws the same throws for every airframe and delay.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from missions.toss_feasibility import DETECTION_DELAY, authority, feasible_fraction  # noqa: E402
from sitl.airframe import load_airframe  # noqa: E402

AIRFRAMES = ("ardrone2", "crazyflie", "px4_x500", "thesis_quad")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10000, help="throws per airframe (default 10000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the throws (default 0)")
    parser.add_argument("--delay", type=float, nargs="+", default=[0.0, 0.05, DETECTION_DELAY, 0.2],
                        metavar="S", help=f"detection delays, s (default 0 0.05 {DETECTION_DELAY:g} 0.2)")
    args = parser.parse_args(argv)
    head = "".join(f"  delay {d:4.2f} s" for d in args.delay)
    print(f"feasible fraction of {args.n} default throws, seed {args.seed}")
    print(f"{'airframe':12s} {'alpha rad/s2':>12s} {'brake m/s2':>10s} {'spin-up s':>9s}{head}")
    for name in AIRFRAMES:
        af = load_airframe(name)
        auth = authority(af)
        shares = "".join(f"  {100 * feasible_fraction(af, args.n, args.seed, d):11.1f} %" for d in args.delay)
        print(f"{name:12s} {auth.alpha:12.1f} {auth.brake:10.2f} {auth.spin_up:9.3f}{shares}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
