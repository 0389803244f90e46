"""The PSO of companion/pso.py against pyswarms on the same cost, particles and iterations, one run.

    .venv/bin/python bench/pso.py [--problems 50] [--repeat 5] [--particles 80] [--iterations 12]

The problems are plan steps of the formation cost (companion/planners/fleet_cost.py): agent 1 of
three placed at random in a 10 m square around the target, its cost Λ_i over the box (4.34)
of ±0.7 m in x, y. Both optimisers get the same cost function (the whole swarm in one call), the
same swarm size and coefficients (w, c1, c2, no velocity limit), walls that clip,
and the same number of swarm evaluations (pyswarms counts the first one as an iteration). Each
side's time per step is the best of --repeat passes over the problems, on the wall clock and in
process CPU time (the machine is shared: CPU time is what a quiet board would see). Then the
whole plan step of PsoPlanner (building the cost from the views, the dead-band test, the swarm
inside the box and the ‖h‖ <= 0.4 m ball): its mean, median and 95th percentile.

pyswarms is a benchmark-only dependency: `.venv/bin/pip install -e '.[bench]'`. Without it the
bench measures this PSO alone and says so.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.planners.base import AgentView  # noqa: E402
from companion.planners.fleet_cost import CostSettings, agent_cost  # noqa: E402
from companion.planners.pso_planner import PsoPlanner  # noqa: E402
from companion.pso import PsoSettings, minimize_box  # noqa: E402

TARGET = (0.0, 0.0, 0.0)


def problems(count: int, seed: int = 0) -> list[tuple[AgentView, list[AgentView]]]:
    """Agent 1 and its two neighbours at random, each one outside the dead-band."""
    rng, settings, found = np.random.default_rng(seed), CostSettings(), []
    while len(found) < count:
        own, *others = [AgentView(i + 1, (*rng.uniform(-5.0, 5.0, 2), 1.0)) for i in range(3)]
        if agent_cost(settings, own, others, TARGET).at_zero() >= settings.cost_min:
            found.append((own, others))
    return found


def best_times(runs: dict, cases: list, repeat: int) -> dict:
    """name -> (wall s, CPU s, best costs): per case the best of `repeat` steps, summed over the
    cases. The optimisers take turns step by step, so a burst of load on the shared machine hits
    both alike."""
    wall, cpu, costs = ({name: [] for name in runs} for _ in range(3))
    for case in cases:
        best = {name: [math.inf, math.inf] for name in runs}
        for _ in range(repeat):
            for name, run in runs.items():
                w0, c0 = time.perf_counter(), time.process_time()
                run(case)
                w1, c1 = time.perf_counter(), time.process_time()
                best[name] = [min(best[name][0], w1 - w0), min(best[name][1], c1 - c0)]
        for name in runs:
            wall[name].append(best[name][0])
            cpu[name].append(best[name][1])
            costs[name].append(runs[name](case))  # one more step: what it finds
    return {name: (sum(wall[name]), sum(cpu[name]), costs[name]) for name in runs}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=50, help="plan steps per pass (default 50)")
    parser.add_argument("--repeat", type=int, default=5, help="passes; the best is kept (default 5)")
    parser.add_argument("--particles", type=int, default=80, help="swarm size (default 80, the thesis's)")
    parser.add_argument("--iterations", type=int, default=PsoSettings().iterations,
                        help=f"iterations after the first evaluation (default {PsoSettings().iterations})")
    args = parser.parse_args(argv)
    if min(args.problems, args.repeat, args.particles) < 1 or args.iterations < 0:
        parser.error("--problems, --repeat and --particles must be at least 1, --iterations at least 0")

    settings = CostSettings()
    swarm = PsoSettings(particles=args.particles, iterations=args.iterations)
    lo, hi = settings.box()
    cases = [agent_cost(settings, own, others, TARGET) for own, others in problems(args.problems)]
    n = len(cases)
    print(f"{n} plan steps, {swarm.particles} particles, {swarm.iterations} iterations "
          f"(+1 first evaluation), w {swarm.inertia}, c1 {swarm.c1}, c2 {swarm.c2}; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")

    rng = np.random.default_rng(1)
    runs = {"companion/pso.py": lambda c: minimize_box(c, lo, hi, swarm, rng)[1]}
    try:
        from pyswarms.single.global_best import GlobalBestPSO
    except ImportError:
        print("pyswarms is not installed (.venv/bin/pip install -e '.[bench]'): this PSO alone")
    else:
        logging.disable(logging.INFO)  # pyswarms reports every run at INFO
        np.random.seed(1)  # pyswarms draws from numpy's global generator
        theirs = GlobalBestPSO(swarm.particles, lo.size, {"w": swarm.inertia, "c1": swarm.c1, "c2": swarm.c2},
                               bounds=(lo, hi), bh_strategy="nearest")

        def pyswarms_step(cost):
            theirs.reset()  # a fresh swarm in the box for each plan step
            return theirs.optimize(cost, iters=swarm.iterations + 1, verbose=False)[0]
        runs["pyswarms GlobalBestPSO"] = pyswarms_step
    rows = list(best_times(runs, cases, args.repeat).items())

    print(f"{'optimiser':24} {'µs per step wall':>17} {'µs per step CPU':>16} {'mean best cost':>15}")
    for name, (wall, cpu, costs) in rows:
        print(f"{name:24} {wall / n * 1e6:17.0f} {cpu / n * 1e6:16.0f} {np.mean(costs):15.4f}")
    if len(rows) == 2:
        (_, (w0, c0, _)), (_, (w1, c1, _)) = rows
        print(f"speed-up: {w1 / w0:.1f}x wall, {c1 / c0:.1f}x CPU")

    planner = PsoPlanner({"PSO_PARTICLES": swarm.particles, "PSO_ITERS": swarm.iterations})
    steps = []
    for own, others in problems(args.problems):
        best = math.inf
        for _ in range(args.repeat):
            c0 = time.process_time()
            planner.plan(0.0, own, others, TARGET)
            best = min(best, time.process_time() - c0)
        steps.append(best * 1e6)
    print(f"PsoPlanner.plan, CPU µs per plan step (best of {args.repeat} each): mean {np.mean(steps):.0f}, "
          f"median {np.median(steps):.0f}, p95 {np.percentile(steps, 95):.0f} ({len(steps)} steps)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
