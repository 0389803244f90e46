"""`quatstack companion`: start the onboard process for one vehicle.

The airframe file is read here (the companion package itself does not read simulator files):
its mass, inertia, rotor layout, thrust and torque coefficients become the onboard VehicleModel,
and its rotor geometry gives the motor order on the HIL / actuator link.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from missions.cli_parser import check_origin, param_assignment, positive_float, system_id

DESCRIPTION = """\
Run the onboard process of one vehicle: it reads sensors from the flight controller (or the
simulator) through a firmware bridge, estimates its state, flies the mode a ground station
asks for (arm, take-off, hold, missions, guided, land, RTL) with any controller of the stack,
and presents itself to ground stations as a PX4 quadrotor over MAVLink 2."""

EPILOG = """\
examples:
  quatstack sitl demo_field &                              # the simulator on tcp:127.0.0.1:4560
  quatstack companion --airframe thesis_quad --bridge sitl --fc tcp:127.0.0.1:4560 \\
      --gcs udpout:127.0.0.1:14550 --gcs udpout:127.0.0.1:14540 --armband udpin:127.0.0.1:14650
  quatstack gcs arm && quatstack gcs takeoff 2 && quatstack gcs land   # once it prints "ready to arm"

The companion prints "ready to arm" when the pre-arm checks first pass (the flight controller's
link, the IMU and a position estimate), and again whenever they pass after failing.
Connection strings use pymavlink's grammar: udpin:HOST:PORT, udpout:HOST:PORT, udpbcast:HOST:PORT,
tcp:HOST:PORT, tcpin:HOST:PORT, /dev/ttyAMA0:921600 (default baud 115200); --bridge sitl takes
tcp:, udpin: or udpout:; --armband takes udpin: (`quatstack armband --to udp:127.0.0.1:14650`
sends to it); --peer takes udpout: (a `quatstack peers` router, e.g. --peer udpout:127.0.0.1:14600)
or udpin: (docs/FLEETS.md "Peer link"). Parameters, the stored mission and the flight state persist
in --state-dir (0700, files 0600), and every flight writes a .tlog there: started again after a crash
in the air, the companion re-arms and holds or continues the mission (docs/mavlink.md "Restart in the
air"). The MAVLink interface: docs/mavlink.md.
"""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("companion", help="run the onboard process of one vehicle",
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--airframe", default="thesis_quad", metavar="NAME|FILE",
                   help="built-in airframe name or an airframe TOML (default thesis_quad)")
    p.add_argument("--bridge", default="sitl", choices=("sitl", "px4", "ardupilot"),
                   help="what flies the motors (default sitl: a PX4-API simulator)")
    p.add_argument("--fc", default="tcp:127.0.0.1:4560", metavar="CONNECTION",
                   help="link to the flight controller / simulator (default tcp:127.0.0.1:4560)")
    p.add_argument("--gcs", action="append", metavar="CONNECTION",
                   help="a ground-station link (repeatable; default udpout:127.0.0.1:14550 and "
                        "udpout:127.0.0.1:14540 + sysid - 1)")
    p.add_argument("--sysid", type=system_id, default=1, help="MAVLink system id 1..255 (default 1)")
    p.add_argument("--state-dir", default=None, metavar="DIR",
                   help="parameters, mission and .tlog files (default ~/.local/state/quatstack/sysN)")
    p.add_argument("--controller", default="state_feedback", help="initial controller (parameter CTL_TYPE)")
    from companion.estimator import ESTIMATORS
    p.add_argument("--estimator", default="auto", choices=(*ESTIMATORS, "auto"),
                   help="initial estimator (parameter EST_TYPE): mocap (raw motion capture), kalman "
                        "(mocap + accelerometer), ins (gyro/accelerometer/magnetometer attitude, "
                        "GPS/baro/mocap position; docs/estimation.md), auto (default: chosen from the "
                        "sensors that arrive, motion capture -> mocap, GPS + IMU -> ins)")
    p.add_argument("--origin", type=float, nargs=3, metavar=("LAT", "LON", "ALT"), default=None,
                   help="fix the geodetic origin of the local frame (default: the flight controller's, else "
                        "the first good GPS fix, else NAV_ORIGIN_* with motion capture; docs/estimation.md)")
    p.add_argument("--truth", action="store_true",
                   help="fly on the simulator's ground truth (HIL_STATE_QUATERNION) instead of motion capture")
    p.add_argument("--param", action="append", type=param_assignment, metavar="NAME=VALUE", default=[],
                   help="set a parameter at start, as a ground station's PARAM_SET would (repeatable; "
                        "kept in --state-dir); `quatstack params` lists them")
    p.add_argument("--armband", default=None, metavar="udpin:HOST:PORT",
                   help="listen for armband samples here, one JSON record per UDP datagram (docs/GESTURES.md; "
                        "`quatstack armband` sends them); default: no armband")
    p.add_argument("--peer", default=None, metavar="CONNECTION",
                   help="the fleet's peer link: our HEARTBEAT + GLOBAL_POSITION_INT go out at PEER_RATE Hz and "
                        "the other drones' come in as contacts; udpout:HOST:PORT (`quatstack peers`) or "
                        "udpin:HOST:PORT (docs/FLEETS.md); default: none")
    p.add_argument("--key", default=None, metavar="FILE",
                   help="MAVLink 2 signing of every link with the key in FILE (its first line a passphrase, as "
                        "MAVProxy's `signing key`; created owner-only with a random one when missing); unsigned "
                        "commands are then ignored (docs/mavlink.md, \"Signing\"); default: no key")
    p.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="stop after S seconds of firmware time")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from companion.armband_link import ArmbandLinkError, armband_address
    from companion.signing import KeyFileError, key_from_option
    from companion.peer_link import PeerLinkError, peer_address
    from companion.control import CONTROLLER_NAMES
    from firmware_bridge import BridgeError, make_bridge
    from missions.runner import vehicle_model
    from sitl.airframe import load_airframe
    from vocabulary.toml_schema import ConfigError

    try:
        if args.origin is not None:
            check_origin(args.origin)
        if args.armband is not None:
            armband_address(args.armband)
        if args.peer is not None:
            peer_address(args.peer)
        key, created = key_from_option(args.key, create=True) if args.key is not None else (None, False)
    except (argparse.ArgumentTypeError, ArmbandLinkError, PeerLinkError) as exc:
        print(f"quatstack companion: error: {exc}", file=sys.stderr)
        return 2
    except KeyFileError as exc:
        print(f"quatstack companion: error: --key: {exc}", file=sys.stderr)
        return 2
    if created:
        print(f"companion sys{args.sysid}: created the signing key file {args.key} (0600); give the same file "
              f"to `quatstack gcs --key`", flush=True)
    if args.controller not in CONTROLLER_NAMES:
        print(f"quatstack companion: error: --controller: {args.controller!r} is not one of "
              f"{', '.join(CONTROLLER_NAMES)}", file=sys.stderr)
        return 2
    try:
        airframe = load_airframe(args.airframe)
        order = airframe.px4_order()
    except ConfigError as exc:
        print(f"quatstack companion: error: {exc}", file=sys.stderr)
        return 2
    unknown = [name for name, _ in args.param if name not in _all_param_names()]
    if unknown:
        print(f"quatstack companion: error: --param {unknown[0]}: no such parameter (`quatstack params` "
              f"lists them)", file=sys.stderr)
        return 2
    state_dir = Path(args.state_dir or Path.home() / ".local" / "state" / "quatstack" / f"sys{args.sysid}")
    from companion.param_store import private_dir
    private_dir(state_dir)  # 0700: parameters, mission, flight state and tlogs are the operator's only
    links = args.gcs or ["udpout:127.0.0.1:14550", f"udpout:127.0.0.1:{14540 + args.sysid - 1}"]
    try:
        origin = tuple(args.origin) if args.origin is not None else None
        bridge = make_bridge(args.bridge, args.fc, px4_order=order, sysid=args.sysid, origin=origin,
                             request_ground_truth=args.truth)
    except BridgeError as exc:
        print(f"quatstack companion: error: {exc}", file=sys.stderr)
        return 2
    from companion.loop_stats import loop_stats_from_env
    from companion.mavlink_server import LinkError
    from companion.process import run_onboard
    try:
        loop_stats = loop_stats_from_env(state_dir, args.sysid)  # off unless bench/soak.py asks
    except ValueError as exc:
        print(f"quatstack companion: error: {exc}", file=sys.stderr)
        return 2
    from vocabulary.event_loop import run
    print(f"companion sys{args.sysid}: {airframe.name} on the {args.bridge} bridge ({args.fc}); ground stations "
          f"{', '.join(links)}", flush=True)  # then run_onboard's line: controller, estimator, origin
    try:
        summary = run(_until_terminated(run_onboard(
            vehicle_model(airframe), bridge, links, sysid=args.sysid, state_dir=state_dir,
            controller=args.controller, estimator=args.estimator, origin=origin, use_truth=args.truth,
            duration=args.duration, params=dict(args.param), armband=args.armband,
            peer=args.peer, key=key, key_path=args.key, on_tick=loop_stats,
            announce=lambda text: print(f"companion sys{args.sysid}: {text}", flush=True))))
    except (BridgeError, LinkError, ArmbandLinkError, PeerLinkError) as exc:
        print(f"quatstack companion: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    if summary is None:
        print(f"companion sys{args.sysid}: stopped (SIGTERM); state in {state_dir}")
        return 0
    print(f"companion sys{args.sysid}: {summary['ticks']} ticks, stopped at t = {summary['t']:.2f} s "
          f"in {summary['mode']}; state in {state_dir}")
    return 0


def _all_param_names() -> set[str]:
    from companion.onboard import vehicle_params as onboard_params
    from companion.vehicle import vehicle_params
    return {p.name for p in (*onboard_params(), *vehicle_params())}


async def _until_terminated(flight):
    """Run `flight`; SIGTERM (a service manager, `quatstack up` stopping) ends it as cleanly as its
    own end: links and bridge closed, state saved.  Returns its result, None when terminated."""
    import asyncio
    import signal
    task = asyncio.ensure_future(flight)
    terminated = []

    def terminate():
        terminated.append(True)
        task.cancel()

    try:
        asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, terminate)
    except (NotImplementedError, RuntimeError):  # not on this platform / not the main thread
        pass
    try:
        return await task
    except asyncio.CancelledError:
        if terminated:
            return None
        raise


if __name__ == "__main__":
    os.environ.setdefault("MAVLINK20", "1")
    parser = argparse.ArgumentParser(prog="quatstack")
    sub = parser.add_subparsers()
    add_parser(sub)
    a = parser.parse_args(sys.argv[1:])
    sys.exit(a.func(a))
