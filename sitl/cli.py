"""`quatstack sitl`: the simulator process, serving a scenario's vehicles over the PX4 simulator API.

`add_parser(subparsers)` adds the subcommand to an argparse parser and `run(args)` runs it (the
exit code is returned).  `python -m sitl.cli ...` runs it standalone.  On start it prints one
line per vehicle to stdout, `vehicle I NAME tcp:HOST:PORT`, then `ready`, so a launcher can learn
ephemeral ports (`--base-port 0`).  SIGTERM or Ctrl-C stops it cleanly; the ground-truth logs
are written either way.

The scenario file is read by sitl/scenario.py alone: the simulator imports nothing of the flight
stack (missions/, companion/). It checks the world's keys fully and of the flight stack's keys
(control, metrics; per vehicle controller, params, trajectory, estimator) only the names, so a
misspelt key is still a one-line error, while what a flight key holds is left to the stack that
flies it (`quatstack run` and `quatstack up` check it): PX4 itself never reads those keys.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import math
import os
import signal
import sys
import time

DESCRIPTION = """\
Simulate a scenario's quadrotors and ground targets and serve each vehicle to a flight stack
over the PX4 simulator MAVLink API: vehicle i listens on TCP BASE_PORT + i, exactly where PX4
SITL looks for its simulator. Any PX4-API flight stack connects as a TCP client: PX4 itself
(`simulator_mavlink`), or `quatstack companion --bridge sitl`."""

EPILOG = """\
wire protocol (details: docs/sitl.md):
  stack -> sitl   HEARTBEAT first (nothing is sent before it), then HIL_ACTUATOR_CONTROLS:
                  controls[0..3] 0..1 in PX4 quad-x order, mode bit 128 = armed, flags bit 0 =
                  lockstep; COMMAND_LONG SET_MESSAGE_INTERVAL(115, us) asks for ground truth.
  sitl -> stack   every sensor tick (default 250 Hz of simulated time): HIL_SENSOR (body FRD,
                  specific force, gyro, mag, baro), HIL_GPS when the vehicle has [vehicles.gps],
                  ODOMETRY when it has [vehicles.mocap], HIL_STATE_QUATERNION when asked,
                  and the ground targets' HEARTBEAT / GLOBAL_POSITION_INT / LOCAL_POSITION_NED
                  from system ids 200, 201, ... (target j = 200 + j).

timing:
  default     lockstep: time advances only when every locked stack has answered the last
              HIL_SENSOR, as fast as the machine allows; runs are deterministic for a seed.
  --speed X   lockstep, paced to X times real time.
  --realtime  free-run on the wall clock, holding the last actuator commands.
  The clock starts when every vehicle's stack has sent a HEARTBEAT.

examples:
  quatstack sitl hover                                # vehicle 0 on tcp:127.0.0.1:4560
  quatstack sitl missions/scenarios/thesis_circle.toml --speed 1 --truth-log out/truth
  quatstack sitl my_fleet.toml --base-port 0 --duration 60   # ephemeral ports, printed
  quatstack sitl hover --duration 60 --stats          # + latency p50/p99 per vehicle at exit
  quatstack sitl toss                                 # a hand throws it 1 s after the stack arms
  quatstack sitl my_fleet.toml --base-port 0 --targets-link udpin:127.0.0.1:0   # GCS joysticks drive the targets
"""


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not (value == 0 or 1024 <= value <= 65535):
        raise argparse.ArgumentTypeError(f"{value} is not a usable port (0 = ephemeral, or 1024..65535)")
    return value


def configure_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("scenario", metavar="SCENARIO", help="scenario TOML file or built-in name")
    parser.add_argument("--base-port", type=_port, default=4560, metavar="PORT",
                        help="vehicle i listens on PORT + i (default 4560, PX4's; 0 = an ephemeral port each)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to listen on (default 127.0.0.1; 0.0.0.0 for stacks on other machines)")
    timing = parser.add_mutually_exclusive_group()
    timing.add_argument("--speed", type=_positive, metavar="X", help="lockstep, paced to X times real time")
    timing.add_argument("--realtime", action="store_true",
                        help="free-run on the wall clock (no lockstep), holding the last commands")
    parser.add_argument("--duration", type=_positive, metavar="S",
                        help="stop after S simulated seconds (default: run until interrupted)")
    parser.add_argument("--sensor-rate", type=_positive, default=250.0, metavar="HZ",
                        help="HIL_SENSOR rate in simulated time; must divide the physics rate (default 250)")
    parser.add_argument("--truth-log", metavar="DIR",
                        help="write ground truth per vehicle to DIR/<vehicle>.csv (t, p, v, q, w, u_i, ...)")
    parser.add_argument("--start-timeout", type=_positive, metavar="S",
                        help="give up if some vehicle's flight stack has not sent a HEARTBEAT after S seconds")
    parser.add_argument("--wait", choices=("all", "any"), default="all",
                        help="start the clock when every vehicle's stack (all, default) or the first (any) "
                             "has sent a HEARTBEAT")
    parser.add_argument("--stats", action="store_true",
                        help="record the sensor-to-actuator latency (wall time from writing a HIL_SENSOR to the "
                             "arrival of the HIL_ACTUATOR_CONTROLS answering it) and print, at exit, steps, "
                             "sim s per wall s and per vehicle the latency p50/p90/p99/max in microseconds")
    parser.add_argument("--stats-json", metavar="FILE",
                        help="record the same statistics and write them to FILE as JSON at exit")
    parser.add_argument("--targets-link", metavar="CONNECTION",
                        help="the ground targets as MAVLink systems for a ground station: their HEARTBEAT and "
                             "GLOBAL_POSITION_INT go here, and MANUAL_CONTROL to a target's system id drives it "
                             "(udpin:HOST:PORT, port 0: any free one, or udpout:HOST:PORT; docs/sitl.md)")
    parser.add_argument("--quiet", action="store_true", help="log warnings only")
    parser.set_defaults(func=run)
    return parser


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "sitl", help="simulate a scenario and serve its vehicles over the PX4 simulator MAVLink API",
        description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    return configure_parser(parser)


def _error(message: str) -> int:
    print(f"quatstack sitl: error: {message}", file=sys.stderr)
    return 2


def run(args) -> int:
    os.environ.setdefault("MAVLINK20", "1")
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, stream=sys.stderr,
                        format="sitl: %(message)s")
    from sitl.hil_server import HilServer
    from sitl.scenario import build_world, load_world
    from vocabulary.event_loop import run
    from vocabulary.toml_schema import ConfigError

    try:
        scenario = load_world(args.scenario)
        world = build_world(scenario)
        server = HilServer(world, base_port=args.base_port, host=args.host, speed=args.speed,
                           realtime=args.realtime, sensor_rate=args.sensor_rate, origin=scenario.origin,
                           wait_for=args.wait, record_truth=bool(args.truth_log),
                           stats=bool(args.stats or args.stats_json), targets_link=args.targets_link)
    except (ConfigError, ValueError, OSError) as exc:
        return _error(str(exc))
    try:
        return run(_serve(server, args))
    except OSError as exc:
        return _error(str(exc))


async def _serve(server, args) -> int:
    loop = asyncio.get_running_loop()
    try:
        loop.add_signal_handler(signal.SIGTERM, server.stop)
    except (NotImplementedError, RuntimeError):  # not on this platform / not the main thread
        pass
    ports = await server.start()
    for i, (vehicle, port) in enumerate(zip(server.world.vehicles, ports)):
        print(f"vehicle {i} {vehicle.name} tcp:{server.host}:{port}")
    if server.targets_address is not None:
        host, port = server.targets_address
        print(f"targets {len(server.world.targets)} udp:{host}:{port}")
    print("ready", flush=True)
    started = time.perf_counter()
    code = 0
    try:
        await server.run(args.duration, start_timeout=args.start_timeout)
    except TimeoutError as exc:
        print(f"quatstack sitl: error: {exc}", file=sys.stderr)
        code = 1
    finally:
        await server.close()
        wall = time.perf_counter() - started
        sim = server.world.t
        if server.started:
            rate = f" ({sim / server.wall_time:.1f}x real time)" if server.wall_time > 0 else ""
            print(f"simulated {sim:.3f} s in {wall:.2f} s{rate}, {server.ticks} sensor ticks", flush=True)
        if args.truth_log:
            for path in server.write_truth_logs(args.truth_log):
                print(f"truth: {path}", flush=True)
        if args.stats or args.stats_json:
            stats = server.stats()
            if args.stats:
                print("\n".join(stats_lines(stats)), flush=True)
            if args.stats_json:
                try:
                    with open(args.stats_json, "w") as handle:
                        json.dump(stats, handle, indent=1)
                    print(f"stats: {args.stats_json}", flush=True)
                except OSError as exc:
                    print(f"quatstack sitl: error: cannot write --stats-json {args.stats_json}: "
                          f"{exc.strerror or exc}", file=sys.stderr)
                    code = 1
    return code


def _latency_text(summary) -> str:
    if summary is None:
        return "no answers"
    return (f"p50 {summary['p50']:.0f} p90 {summary['p90']:.0f} p99 {summary['p99']:.0f} "
            f"max {summary['max']:.0f} us ({summary['count']} answers)")


def stats_lines(stats: dict) -> list[str]:
    """The `--stats` report: one line for the run, one per vehicle (plus armed / disarmed splits)."""
    rate = f" ({stats['sim_per_wall']:.1f}x real time)" if stats["sim_per_wall"] else ""
    wait = (f", {100.0 * stats['wait_time'] / stats['wall_time']:.0f} % of it waiting for the stacks"
            if stats["mode"] == "lockstep" and stats["wall_time"] > 0 else "")
    lines = [f"stats: {stats['mode']}, {stats['steps']} physics steps, {stats['ticks']} sensor ticks at "
             f"{stats['sensor_rate']:g} Hz, simulated {stats['sim_time']:.3f} s in {stats['wall_time']:.3f} s"
             f"{rate}{wait}; built-in physics step {stats['physics_step']}"]
    for v in stats["vehicles"]:
        lines.append(f"stats: vehicle {v['index']} {v['name']}: sensor-to-actuator latency "
                     f"{_latency_text(v['latency_us'])}, {v['unanswered']} unanswered")
        armed, disarmed = v["armed_latency_us"], v["disarmed_latency_us"]
        if armed is not None and disarmed is not None:
            lines.append(f"stats: vehicle {v['index']} {v['name']}:   armed {_latency_text(armed)}")
            lines.append(f"stats: vehicle {v['index']} {v['name']}:   disarmed {_latency_text(disarmed)}")
    return lines


def main(argv=None) -> int:
    parser = configure_parser(argparse.ArgumentParser(
        prog="quatstack sitl", description=DESCRIPTION, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
