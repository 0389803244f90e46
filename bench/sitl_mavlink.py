"""Lockstep SITL + companion over MAVLink: simulated seconds per wall second, 1 and 10 vehicles.

    .venv/bin/python bench/sitl_mavlink.py [--sim-seconds 60] [--pin none|same|split] [--vehicles 1,10] [--fly 10]
                                           [--repeat N] [--no-peers]

`quatstack sitl` (1 kHz physics, 250 Hz HIL_SENSOR) and one `quatstack companion` per vehicle
run as separate processes on loopback, exactly as `quatstack up` starts them. The simulator runs
`--sim-seconds` of simulated time in lockstep and exits; the figure is that time over the wall
time from launch to exit, so it includes the companions' start-up (about 1-2 s): use a long run.
By default the vehicles rest disarmed on the ground (their bodies sleep: no physics); --fly W
arms them all, takes off to 2 m and measures W wall seconds of flight (start-up excluded), with
the CPU time (user + system, Linux) the simulator and each companion spend per sensor tick: what
the processes cost, less sensitive than the rate to other work on a shared machine.
--pin (missions/launcher.py Launch(cpus=..., sim_cpus=...), as `quatstack up --cpus`): none = the
scheduler's choice (default, as `quatstack up`), same = every process on CPU 0 (`--cpus 0`),
split = the simulator on CPU 0 and the companions on CPU 1.  --repeat N runs each fleet size N
times and prints every figure and their median (the machine may be shared: prefer ratios of
figures measured in one session, alternating the trees compared).
A fleet (more than one vehicle) runs as `quatstack up` runs it, with its peer router (`quatstack
peers`) and every companion on it (--peer, PEER_RATE 10 Hz): the router's CPU per tick is printed
too; --no-peers leaves them out (the fleets of the figures before the peer link).
--profile DIR (with --fly) records both processes with py-spy (a dev dependency) over the
measured window: DIR/simulator.txt and DIR/companion-sys1.txt, collapsed stacks (`--format raw`)
for a flame graph or a grep; py-spy's sampling costs each process some speed meanwhile.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from missions.launcher import Launch  # noqa: E402
from sitl.quadrotor import physics_step  # noqa: E402
from vocabulary.event_loop import loop_name  # noqa: E402

VEHICLE = """
[[vehicles]]
airframe = "thesis_quad"
position = [{x}, 0.0, 0.0]
[vehicles.mocap]
rate = 100.0
"""


SENSOR_RATE = 250.0  # Hz: HIL_SENSOR ticks per simulated second (`quatstack sitl`'s default)
PLACEMENTS = {"none": (None, None), "same": ([0], [0]), "split": ([1], [0])}  # (companions, simulator)


def _fleet(tmp: Path, n: int, pin: str, duration: float | None = None, peers: bool = True) -> Launch:
    """n thesis quads 3 m apart, each with 100 Hz mocap, placed on the CPUs of `pin`."""
    cpus, sim_cpus = PLACEMENTS[pin]
    scenario = tmp / f"fleet{n}.toml"
    scenario.write_text(f'name = "fleet{n}"\nduration = 3600.0\n'
                        + "".join(VEHICLE.format(x=3.0 * i) for i in range(n)))
    return Launch(scenario, gcs_port=None, api_base=None, sim_base=0, state_root=tmp / "state",
                 duration=duration, cpus=cpus, sim_cpus=sim_cpus, peers=None if peers else False, armband=False)


def measure(n: int, sim_seconds: float, pin: str = "none", peers: bool = True) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        launch = _fleet(Path(tmp), n, pin, duration=sim_seconds, peers=peers)
        started = time.perf_counter()
        with launch:
            simulator = launch.procs[0]
            simulator.wait(timeout=600)
            wall = time.perf_counter() - started
        return sim_seconds / wall


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (Linux /proc; NaN elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _py_spy(pid: int, seconds: float, out: Path) -> subprocess.Popen:
    """py-spy sampling one process for `seconds` at 1 kHz, without pausing it (--nonblocking)."""
    exe = shutil.which("py-spy", path=str(Path(sys.executable).parent)) or shutil.which("py-spy")
    if exe is None:
        raise SystemExit("sitl_mavlink.py: --profile needs py-spy: .venv/bin/pip install py-spy")
    return subprocess.Popen([exe, "record", "--pid", str(pid), "--duration", str(max(1, round(seconds))),
                             "--rate", "1000", "--nonblocking", "--format", "raw", "--output", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def measure_flying(n: int, wall_seconds: float, pin: str = "none", profile: Path | None = None,
                   peers: bool = True) -> tuple[float, float, float, float]:
    """Every vehicle armed and hovering at 2 m (a pymavlink ground station per vehicle on its API
    link, this process); the simulated time the first one reports (ATTITUDE time_boot_ms) over
    `wall_seconds` of wall time, after the take-offs: start-up excluded.  Returns that figure and
    the CPU time (user + system) per sensor tick of the simulator and of one companion (their
    mean) and of the peer router (NaN without one) over the same window, in microseconds."""
    from missions.gcs_client import GcsClient

    with tempfile.TemporaryDirectory() as tmp:
        launch = _fleet(Path(tmp), n, pin, peers=peers)
        with launch:
            names = list(launch.names)
            clients = []
            try:
                for i, port in enumerate(launch.api_ports):
                    gcs = GcsClient(connect=f"udpin:127.0.0.1:{port}", sysid=i + 1, timeout=30.0)
                    gcs.open()
                    clients.append(gcs)
                    gcs.param_set("FS_GCS_ACT", 0)  # this bench talks to one vehicle at a time
                    gcs.wait_ready(30.0)
                    gcs.arm()
                    gcs.takeoff(2.0)
                first = clients[0]
                first._wait(("ATTITUDE",), 10.0)
                sim0, wall0 = first._wait(("ATTITUDE",), 10.0).time_boot_ms, time.perf_counter()
                cpu0 = [_cpu_seconds(p.pid) for p in launch.procs]
                spies = []
                if profile is not None:
                    profile.mkdir(parents=True, exist_ok=True)
                    names = ["simulator.txt", "companion-sys1.txt"]
                    spies = [_py_spy(p.pid, wall_seconds, profile / name) for p, name in zip(launch.procs, names)]
                last = sim0
                for msg in first._pump(wall0 + wall_seconds):
                    if msg.get_type() == "ATTITUDE":
                        last, wall1 = msg.time_boot_ms, time.perf_counter()
                cpu1 = [_cpu_seconds(p.pid) for p in launch.procs]
                for spy in spies:
                    spy.wait(timeout=60)
                armed = all(c.state.armed for c in clients[:1])
            finally:
                for c in clients:
                    c.close()
        if not armed:
            raise RuntimeError("the first vehicle is not armed: the figure would not be a flight")
        ticks = (last - sim0) * 1e-3 * SENSOR_RATE
        cpu = {name: (b - a) / ticks * 1e6 for name, a, b in zip(names, cpu0, cpu1)}
        companions = [c for name, c in cpu.items() if name.startswith("the companion")]
        return ((last - sim0) * 1e-3 / (wall1 - wall0), cpu["the simulator"], sum(companions) / len(companions),
                cpu.get("the peer router", math.nan))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sim-seconds", type=float, default=60.0)
    parser.add_argument("--pin", choices=sorted(PLACEMENTS), default="none",
                        help="CPU placement: none (default), same (all on CPU 0), split (sitl 0, companions 1)")
    parser.add_argument("--vehicles", default="1,10", help="comma-separated fleet sizes (default 1,10)")
    parser.add_argument("--fly", type=float, default=None, metavar="WALL_S",
                        help="arm every vehicle, take off to 2 m, then measure over WALL_S wall seconds "
                             "(start-up excluded) instead of resting for --sim-seconds")
    parser.add_argument("--repeat", type=int, default=1, help="runs per fleet size; the median is printed too")
    parser.add_argument("--no-peers", action="store_true", help="fleets without the peer router and --peer")
    parser.add_argument("--profile", type=Path, default=None, metavar="DIR",
                        help="with --fly: py-spy both processes over the window into DIR (collapsed stacks)")
    args = parser.parse_args()
    print(f"built-in physics step: {physics_step()}, event loop: {loop_name()} "
          "(the simulator and the companions inherit this environment)")
    print(f"{'vehicles':>8s} {'pin':>5s} {'state':>7s} {'sim s / wall s':>15s}"
          + ("  CPU us/tick: simulator, each companion, peer router" if args.fly else ""))
    state = "flying" if args.fly else "resting"
    for n in (int(v) for v in args.vehicles.split(",") if v):
        figures = []
        for _ in range(max(1, args.repeat)):
            if args.fly:
                figure, sim_cpu, companion_cpu, router_cpu = measure_flying(n, args.fly, args.pin, args.profile,
                                                                            peers=not args.no_peers)
                cpu = f"  {sim_cpu:11.0f} {companion_cpu:14.0f} {router_cpu:11.1f}"
            else:
                figure, cpu = measure(n, args.sim_seconds, args.pin, peers=not args.no_peers), ""
            figures.append(figure)
            print(f"{n:8d} {args.pin:>5s} {state:>7s} {figure:15.1f}{cpu}", flush=True)
        if len(figures) > 1:
            print(f"{n:8d} {args.pin:>5s} {state:>7s} {statistics.median(figures):15.1f}  median of {len(figures)}",
                  flush=True)


if __name__ == "__main__":
    main()
