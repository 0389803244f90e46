"""`quatstack` command line: one entry point, one subcommand per job."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from missions.cli_parser import OneLineErrorParser, param_assignment, positive_float, seed
from vocabulary.toml_schema import ConfigError

RUN_EPILOG = """\
examples:
  quatstack run thesis_circle --plot out/circle.png
  quatstack run missions/scenarios/thesis_circle.toml --param CTL_FF_ACC=0 --json out/m.json
  quatstack run my.toml --csv out/log.csv --duration 12

SCENARIO is a path to a TOML file or the name of a built-in scenario (`quatstack scenarios`).
The summary reports RMS / max position error over the scenario's [metrics] window, the peak
tilt and whether the vehicle crashed. --csv writes one row per control step: ground truth
(p, v, q, w), reference (ref_p, ref_v, ref_a, ref_q = desired attitude), the estimate the
controller used (est_*), thrust, torques, motor commands (u_i) and the flight modes' telemetry
(tm_*: THROW's stage and gates). Frames: x north, y west, z up; q body->inertial, scalar first.
`quatstack run --help-scenario` lists every key.
With --trial SEED, a scenario with a [campaign] table flies the trial of that seed (the `seed`
column of `quatstack campaign`'s rows), with the same --controller / --param as the campaign:
it prints that trial's row, and --json holds it as "trial_row" (docs/campaigns.md).
"""


def _check_writable(option: str, path) -> None:
    """Refuse an output path that cannot be written before a run, not after it."""
    path = Path(path)
    existed = path.exists()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("a"):
            pass
    except OSError as exc:
        raise ConfigError(f"{option} {path}: cannot write: {exc.strerror or exc}") from None
    if not existed:
        path.unlink()


def _written(option: str, path, write):
    """Run write(); a path that cannot be written is the user's one-line error, not a traceback."""
    try:
        return write()
    except OSError as exc:
        raise ConfigError(f"{option} {path}: cannot write: {exc.strerror or exc}") from None


class _Progress:
    """A one-line progress bar on stderr, only when stderr is a terminal."""

    def __init__(self, label: str, enabled: bool):
        self.label, self.enabled = label, enabled and sys.stderr.isatty()

    def __call__(self, t: float, total: float) -> None:
        if not self.enabled:
            return
        frac = min(1.0, t / total) if total > 0 else 1.0
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%  t = {t:6.1f} / {total:.1f} s")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * 79 + "\r")


def cmd_run(args) -> int:
    from missions.runner import run_scenario
    from missions.scenario import load_scenario
    from missions.report import print_summary, write_csv, write_json

    if args.help_scenario:
        from missions.scenario import SCENARIO_SCHEMA, TRAJECTORY_SCHEMAS
        from vocabulary.toml_schema import describe
        print("\n".join(describe(SCENARIO_SCHEMA)))
        for kind, schema in TRAJECTORY_SCHEMAS.items():
            print(f"\n[vehicles.trajectory] kind = {kind!r}")
            print("\n".join(describe({k: v for k, v in schema.items() if k != "kind"}, "  ")))
        return 0
    if args.scenario is None:
        print("quatstack run: error: SCENARIO is required", file=sys.stderr)
        return 2
    overrides = dict(args.param or [])
    campaign = trial = None
    if args.trial is not None:
        if args.duration is not None:
            raise ConfigError("--duration: not with --trial (a trial replays its campaign's scenario as it is)")
        from missions.campaign import load_campaign, trial_scenario
        campaign = load_campaign(args.scenario, args.controller, overrides)
        scenario, trial = trial_scenario(campaign, args.trial)
    else:
        scenario = load_scenario(args.scenario)
    for vehicle in scenario.vehicles:
        if args.controller is not None:
            vehicle.controller = args.controller
        vehicle.params = {**vehicle.params, **overrides}
    _validate_vehicles(scenario)
    if args.duration is not None and args.duration <= scenario.metrics_start:
        raise ConfigError(f"--duration {args.duration:g}: the run would end before its metrics window opens "
                          f"(metrics.start = {scenario.metrics_start:g} s)")
    for option, path in (("--json", args.json), ("--csv", args.csv), ("--plot", args.plot)):
        if path:
            _check_writable(option, path)
    progress = _Progress(scenario.name, not args.quiet)
    result = run_scenario(scenario, duration=args.duration, progress=progress)
    progress.close()
    print_summary(result)
    extra = {}
    if campaign is not None:
        extra["trial_row"] = _print_trial(campaign, args.trial, trial, result)
    if args.json:
        print(f"metrics: {_written('--json', args.json, lambda: write_json(result, args.json, extra))}")
    if args.csv:
        for path in _written("--csv", args.csv, lambda: write_csv(result, args.csv)):
            print(f"time series: {path}")
    if args.plot:
        from missions.plots import plot_flight
        for name, log in result.logs.items():
            path = Path(args.plot)
            if len(result.logs) > 1:
                path = path.with_name(f"{path.stem}_{name}{path.suffix}")
            title = f"{scenario.name} — {name} ({result.metrics[name]['controller']}, {result.metrics[name]['airframe']})"
            written = _written("--plot", path, lambda: plot_flight(log, path, title=title,
                                                                    metrics_start=scenario.metrics_start))
            print(f"plot: {written}")
            if "released_at" in result.metrics[name]:  # a thrown vehicle: Figs. 4.37-4.44 beside it
                from missions.toss_plots import plot_toss
                for figure in _written("--plot", path, lambda: plot_toss(log, result.metrics[name], path, title)):
                    print(f"plot: {figure}")
    crashed = any(m["crashed"] for m in result.metrics.values())
    return 1 if crashed and args.fail_on_crash else 0


def _print_trial(campaign, trial_seed: int, values: dict, result) -> dict:
    """The campaign row of a replayed trial (its index unknown: `trial` is None), printed."""
    from missions.campaign import TrialSpec, drawn_columns, trial_row
    row = trial_row(campaign, TrialSpec(None, trial_seed), values, next(iter(result.metrics.values())))
    drawn = ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}"
                      for k, v in drawn_columns(campaign, values).items())
    print(f"  trial seed {trial_seed}: {'success' if row['success'] else 'FAILURE'} ({campaign.success}); {drawn}")
    return row


def _validate_vehicles(scenario) -> None:
    from companion.control import CONTROLLER_NAMES
    from companion.params import ParamError, ParamSet
    from missions.runner import mode_refusal
    from missions.scenario import flight_param_specs
    for i, vehicle in enumerate(scenario.vehicles):
        if vehicle.controller not in CONTROLLER_NAMES:
            raise ConfigError(f"--controller: {vehicle.controller!r} is not one of {', '.join(CONTROLLER_NAMES)}")
        try:
            ParamSet(flight_param_specs(vehicle.controller), vehicle.params)
        except ParamError as exc:
            raise ConfigError(f"vehicles[{i}] parameter {exc}") from None
        refused = mode_refusal(vehicle.mode) if vehicle.mode is not None else None
        if refused is not None:
            raise ConfigError(f"{scenario.source}: vehicles[{i}].mode: {refused}")


def cmd_scenarios(args) -> int:
    from missions.scenario import SCENARIO_DIR, builtin_scenarios, load_scenario
    for name in builtin_scenarios():
        s = load_scenario(SCENARIO_DIR / f"{name}.toml")
        print(f"{name:24s} {s.duration:6.1f} s  {s.description}")
    return 0


def cmd_airframes(args) -> int:
    from sitl.airframe import builtin_airframes, load_airframe
    print(f"{'name':14s} {'physics':8s} {'mass kg':>8s} {'T/W':>5s} {'hover':>6s}  description")
    for name in builtin_airframes():
        a = load_airframe(name)
        print(f"{name:14s} {a.physics:8s} {a.mass:8.3f} {a.thrust_to_weight:5.2f} {a.hover_command:6.3f}  {a.description}")
    from sitl.quadrotor import physics_step
    print(f"\nbuilt-in physics step: {physics_step()}")
    return 0


def cmd_params(args) -> int:
    from companion.control import CONTROLLER_NAMES, controller_class
    from companion.estimator import ESTIMATOR_PARAMS
    if args.controller is not None and args.controller not in CONTROLLER_NAMES:
        raise ConfigError(f"--controller: {args.controller!r} is not one of {', '.join(CONTROLLER_NAMES)}")
    groups = []
    for name in CONTROLLER_NAMES:
        if args.controller is not None and name != args.controller:
            continue
        try:
            groups.append((f"controller {name}", controller_class(name).PARAMS))
        except ImportError:  # listed in the registry but not written yet
            continue
    groups.append(("estimator (kalman)", ESTIMATOR_PARAMS))
    for title, params in groups:
        print(f"[{title}]")
        for p in params:
            unit = f" {p.unit}" if p.unit else ""
            src = f"  thesis {p.thesis}" if p.thesis else ""
            print(f"  {p.name:16s} = {p.default:<8g}{unit:12s} {p.doc}{src}")
    return 0


def cmd_up(args) -> int:
    import signal
    import time
    from missions.launcher import Launch, LaunchError
    from companion.signing import KeyFileError, key_from_option
    try:
        created = key_from_option(args.key, create=True)[1] if args.key is not None else False
    except KeyFileError as exc:
        print(f"quatstack up: error: --key: {exc}", file=sys.stderr)
        return 2
    if created:
        print(f"up: created the signing key file {args.key} (0600); give it to `quatstack gcs --key`")
    try:
        launch = Launch(args.scenario, speed=args.speed, realtime=args.realtime, gcs_port=args.gcs_port,
                        api_base=args.api_port, sim_base=args.sim_port, state_root=args.state_dir,
                        truth_dir=args.truth_log, cpus=args.cpus, armband_base=args.armband_port,
                        armband=not args.no_armband, peers=False if args.no_peers else None,
                        peer_port=args.peer_port, targets_port=args.targets_port, key_file=args.key)
    except LaunchError as exc:  # a bad --cpus list
        print(f"quatstack up: error: --cpus: {exc}", file=sys.stderr)
        return 2
    try:
        launch.start()
    except LaunchError as exc:
        launch.stop()
        print(f"quatstack up: error: {exc}", file=sys.stderr)
        return 1
    print(f"up: {launch.scenario.name}: {len(launch.scenario.vehicles)} vehicle(s)")
    print(f"  ground stations: udp 127.0.0.1:{launch.gcs_port}  (QGroundControl; MAVProxy "
          f"--master=udpin:0.0.0.0:{launch.gcs_port})")
    for i, port in enumerate(launch.api_ports):
        print(f"  vehicle {i + 1}: simulator {launch.sim_addresses[i]}, offboard/API udp 127.0.0.1:{port} "
              f"(MAVSDK udpin://0.0.0.0:{port})")
        if launch.armband_ports:
            armband = launch.armband_ports[i]
            print(f"    armband in: udp 127.0.0.1:{armband}  (quatstack armband --synthetic session "
                  f"--to udp:127.0.0.1:{armband})")
    if launch.peers:
        table = launch.peer_settings
        radio = ", ".join(f"{key} {table[key]:g}" for key in ("loss", "delay", "jitter") if table.get(key)) or "no loss"
        print(f"  peer link: udp 127.0.0.1:{launch.peer_port}  (quatstack peers, {radio}; each companion "
              f"--peer udpout:127.0.0.1:{launch.peer_port})")
    targets = "; ground targets: systems 200.., MANUAL_CONTROL to one drives it" if launch.scenario.targets else ""
    print(f"  simulator: udp 127.0.0.1:{launch.targets_port}  (SIM_* faults: system 250{targets}; "
          f"MAVProxy --master=udpout:127.0.0.1:{launch.targets_port})")
    if args.key is not None:
        print(f"  signing: every companion's links with the key in {args.key} (quatstack gcs --key {args.key})")
    print(f"  logs: {launch.state_root} (sitl.log, companion-sysN.log{', peers.log' if launch.peers else ''})")
    print("Ctrl-C (or SIGTERM) stops everything.", flush=True)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    exited = []
    try:
        while not stop and not exited:
            time.sleep(0.2)
            exited = launch.exited()
    except KeyboardInterrupt:
        pass
    finally:
        launch.stop()
    if exited:
        for i, line in enumerate(exited, 1):
            tail = "; everything else was stopped" if i == len(exited) else ""
            print(f"quatstack up: error: {line}{tail}", file=sys.stderr)
        return 1
    return 0


def cmd_demo(args) -> int:
    from missions.demo import run_demo
    return run_demo(args.out, args.plan)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(
        prog="quatstack",
        description="Quaternion flight stack for quadrotors: simulator, controllers, missions.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser("run", help="fly a scenario headless in-process and report how it went",
                         description="Fly a scenario file headless (in-process lockstep, no sockets), "
                                     "print a summary, and optionally write metrics, time series and a plot.",
                         epilog=RUN_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("scenario", nargs="?", metavar="SCENARIO", help="scenario TOML file or built-in name")
    run.add_argument("--json", metavar="OUT", help="write metrics as JSON")
    run.add_argument("--csv", metavar="OUT", help="write the time series as CSV (one file per vehicle)")
    run.add_argument("--plot", metavar="OUT.png", help="write a PNG plot (3-D path, axes, quaternions, inputs); "
                     "a thrown vehicle also gets OUT_timeline/_quaternion/_euler.png (docs/TOSS.md)")
    run.add_argument("--duration", type=positive_float, metavar="S",
                     help="override the scenario's duration, seconds (> 0, past the metrics window's start)")
    run.add_argument("--controller", metavar="NAME", help="override every vehicle's controller")
    run.add_argument("--param", action="append", type=param_assignment, metavar="NAME=VALUE",
                     help="override a parameter on every vehicle (repeatable); `quatstack params` lists them")
    run.add_argument("--trial", type=seed, metavar="SEED",
                     help="fly the trial of this seed of the scenario's [campaign] (`quatstack campaign` rows)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--fail-on-crash", action="store_true", help="exit 1 if any vehicle crashed")
    run.add_argument("--help-scenario", action="store_true", help="print every scenario key and exit")
    run.set_defaults(func=cmd_run)

    sc = sub.add_parser("scenarios", help="list the built-in scenarios",
                        description="List the scenarios shipped in missions/scenarios/.")
    sc.set_defaults(func=cmd_scenarios)

    af = sub.add_parser("airframes", help="list the built-in airframes",
                        description="List the airframes shipped in sitl/airframes/ with mass, "
                                    "thrust-to-weight and hover command.")
    af.set_defaults(func=cmd_airframes)

    pa = sub.add_parser("params", help="list controller parameters with units and defaults",
                        description="List every controller parameter: name, default, unit, meaning, "
                                    "and the thesis equation the default comes from.")
    pa.add_argument("--controller", metavar="NAME", help="only this controller")
    pa.set_defaults(func=cmd_params)

    up = sub.add_parser("up", help="start the simulator and one companion per vehicle, for your ground station",
                        description="Start `quatstack sitl` for a scenario and one `quatstack companion` per "
                                    "vehicle, with PX4 SITL's port conventions, and stay up until Ctrl-C.",
                        epilog="examples:\n  quatstack up demo_field              # then connect QGroundControl\n"
                               "  quatstack up demo_field --speed 1    # paced to real time (for people)\n"
                               "  quatstack up demo_field --cpus 0     # every process pinned to CPU 0\n"
                               "  quatstack up demo_field --no-armband  # no armband socket (default: 14650 + i)\n",
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    up.add_argument("scenario", metavar="SCENARIO", help="scenario TOML file or built-in name")
    timing = up.add_mutually_exclusive_group()
    timing.add_argument("--speed", type=positive_float, metavar="X", help="lockstep paced to X times real time")
    timing.add_argument("--realtime", action="store_true", help="free-run on the wall clock")
    up.add_argument("--gcs-port", type=int, default=14550, help="UDP port every vehicle sends to (default 14550)")
    up.add_argument("--api-port", type=int, default=14540, help="vehicle i sends to this + i (default 14540)")
    up.add_argument("--sim-port", type=int, default=4560, help="the simulator serves vehicle i on this + i")
    up.add_argument("--armband-port", type=int, default=14650,
                    help="companion i listens for armband datagrams on UDP 127.0.0.1 at this + i (default 14650; "
                         "`quatstack armband --to udp:127.0.0.1:14650` sends them)")
    up.add_argument("--no-armband", action="store_true", help="no armband socket on any companion")
    up.add_argument("--peer-port", type=int, default=14600,
                    help="a fleet's peer router listens on UDP 127.0.0.1 here (default 14600; started for more "
                         "than one vehicle or a [peers] table; docs/FLEETS.md)")
    up.add_argument("--targets-port", type=int, default=14590,
                    help="the simulator's link for ground stations, on UDP 127.0.0.1 here (default 14590): its SIM_* "
                         "fault parameters as system 250, and a scenario's ground targets, a joystick's "
                         "MANUAL_CONTROL to one driving it")
    up.add_argument("--no-peers", action="store_true", help="no peer router, no --peer, even for a fleet")
    up.add_argument("--state-dir", default=None, help="parameters, missions, tlogs and logs per vehicle")
    up.add_argument("--key", default=None, metavar="FILE",
                    help="every companion signs its links with the MAVLink 2 signing key in FILE (created "
                         "owner-only when missing; `quatstack gcs --key FILE` signs too); default: no key")
    up.add_argument("--truth-log", default=None, metavar="DIR", help="write ground truth CSVs here on exit")
    up.add_argument("--cpus", default="none", metavar="LIST",
                    help="pin the simulator and every companion to these CPUs, e.g. 0 or 0,1 or 0-3 (Linux). "
                         "Default none: the scheduler places them, which measured as fast as or faster than any "
                         "pinning for lockstep flight (docs/sitl.md)")
    up.set_defaults(func=cmd_up)

    demo = sub.add_parser("demo", help="the main job: fly a mission over MAVLink and show it",
                          description="Start the simulator and the companion as separate processes on free "
                                      "loopback ports, fly a QGroundControl .plan with the ground-station "
                                      "client in lockstep, check every waypoint on ground truth, print a "
                                      "summary and write a plot and the .tlog.")
    demo.add_argument("--out", default="out/demo", help="output directory (default out/demo)")
    demo.add_argument("--plan", default=str(Path(__file__).parent / "plans" / "demo_square.plan"),
                      help="mission file (.plan or QGC WPL 110)")
    demo.set_defaults(func=cmd_demo)

    from missions import armband_cli, campaign_cli, companion_cli, fc_emulator, gcs_cli, peers_cli
    from sitl import cli as sitl_cli
    sitl_cli.add_parser(sub)
    companion_cli.add_parser(sub)
    armband_cli.add_parser(sub)
    peers_cli.add_parser(sub)
    gcs_cli.add_parser(sub)
    fc_emulator.add_parser(sub)
    campaign_cli.add_parser(sub)
    return parser


def main(argv=None) -> int:
    from missions.parent_watch import follow_parent
    follow_parent()  # started by a launcher: die with it
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"quatstack: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `quatstack params | head`: the reader has what it wanted
        # stdout's buffer cannot be flushed any more; point it at /dev/null so exit is quiet
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, what a shell reports for a tool the pipe stopped


if __name__ == "__main__":
    sys.exit(main())
