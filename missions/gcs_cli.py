"""`quatstack gcs`: the ground-station command line (mission files, mission/command/param
protocols, live monitor, whole flights).

    add_parser(subparsers)   adds the `gcs` subcommand to quatstack's argparse tree; its
                             namespace carries func=run
    run(args) -> int         runs it: 0 done, 1 the vehicle refused / timed out, 2 bad input
                             (a malformed file, connection string, mode name, value), 130 Ctrl-C
    main(argv)               the same on its own: `python -m missions.gcs_cli gcs ...`

Every error is one line on stderr (`quatstack gcs: error: ...`), never a traceback.
The pymavlink client (missions/gcs_client.py) is the default; `--client mavsdk`
(missions/gcs_mavsdk.py) does upload, download, clear, start, arm, disarm, mode and monitor.
Formats and the full reference: docs/gcs.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from missions.cli_parser import OneLineErrorParser, positive_float, system_id
from vocabulary.connections import GRAMMAR as CONNECTION_GRAMMAR

# pymavlink is imported only when a gcs command runs, so that `quatstack run` starts fast;
# this repeats missions.gcs_client's (a test checks that they agree)
DEFAULT_CONNECTION = "udpin:0.0.0.0:14550"
MAV_CMD_USER_1 = 31010  # GESTURE's loops (companion/modes/gesture.py; a test checks they agree)
MAV_CMD_USER_4, MAV_CMD_USER_5 = 31013, 31014  # HOPF_TRACK's centre and land (companion/modes/hopf_track.py)
MAVSDK_COMMANDS = ("upload", "download", "clear", "start", "arm", "disarm", "mode", "monitor")

GCS_EPILOG = f"""\
connection strings (pymavlink mavutil grammar):
  {CONNECTION_GRAMMAR}
  default {DEFAULT_CONNECTION}: listen where PX4 SITL / `quatstack up` vehicles send (as QGC, MAVProxy)

examples:
  quatstack gcs upload mission.plan
  quatstack gcs --sysid 1 download -o vehicle1.waypoints   # vehicle 1 of those on the port
  quatstack gcs download > mission.waypoints               # stdout is the file, messages go to stderr
  quatstack gcs param set MIS_TAKEOFF_ALT 3
  quatstack gcs fly mission.plan      # upload, arm, start, follow, wait until landed and disarmed
  quatstack gcs arm && quatstack gcs takeoff 5 && quatstack gcs mode Hold && quatstack gcs rtl
  quatstack gcs --client mavsdk monitor --duration 3

between commands:
  each command is a ground station while it runs (its HEARTBEAT, 1 Hz), and only then: between
  two commands the vehicle hears none.  After FS_GCS_TIMEOUT (5 s) it says "GCS heartbeat lost"
  and does FS_GCS_ACT: 0 by default (nothing more, as PX4 and ArduPilot ship), 1 hold, 2 land,
  3 return; the next command brings "GCS link regained".  Keep `quatstack gcs monitor` running
  in another terminal for a ground station that stays.  The vehicle's messages (STATUSTEXT) and
  progress go to stderr; results and data to stdout.

exit status: 0 done, 1 the vehicle refused or did not answer, 2 bad input, 130 interrupted
"""

def _mode_help() -> str:
    """The mode names `gcs mode` takes, from the tables it uses (vocabulary/px4_modes.py and the
    companion's modes), so the help cannot drift from them."""
    from companion.modes.registry import MODES
    from vocabulary import px4_modes

    def listed(names: dict) -> str:
        words = [f"{name} {main}" + (f":{sub}" if sub or main == px4_modes.AUTO else "")
                 for name, (main, sub) in sorted(names.items(), key=lambda kv: (kv[1], kv[0]))]
        return "\n".join("  " + "  ".join(words[i:i + 8]) for i in range(0, len(words), 8))

    own = {m.NAME: m.PX4 for m in MODES if m.SELECTABLE and m.NAME not in px4_modes.PX4_NAMES}
    return (f"PX4 mode names (the vehicle presents itself as PX4; custom_mode = main << 16 | sub << 24):\n"
            f"{listed(px4_modes.PX4_NAMES)}\n"
            f"the companion's own mode names (docs/modes.md):\n{listed(own)}\n"
            "QGroundControl's names work too: Hold (LOITER), Position (POSCTL), Altitude (ALTCTL),\n"
            'Return (RTL), "Precision Land"; any case.  MAIN[:SUB] numbers reach any other custom mode.\n')


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add `gcs` to a `quatstack` subparsers object; returns the gcs parser."""
    gcs = subparsers.add_parser(
        "gcs", help="ground station: upload/download missions, arm, modes, params, monitor, fly",
        description="Talk to a vehicle over MAVLink 2 as a ground station: mission files "
                    "(QGroundControl .plan, QGC WPL 110), the mission, command and parameter "
                    "protocols, a live monitor, and whole flights.",
        epilog=GCS_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    gcs.add_argument("--connect", default=DEFAULT_CONNECTION, metavar="CONN",
                     help=f"MAVLink connection string (default {DEFAULT_CONNECTION})")
    gcs.add_argument("--sysid", type=system_id, metavar="N",
                     help="talk to system N (default: the first autopilot that sends a HEARTBEAT)")
    gcs.add_argument("--client", choices=("pymavlink", "mavsdk"), default="pymavlink",
                     help="MAVLink client: pymavlink (default, every subcommand) or MAVSDK's native v4 "
                          f"binding ({', '.join(MAVSDK_COMMANDS)})")
    gcs.add_argument("--key", default=None, metavar="FILE",
                     help="sign with the MAVLink 2 signing key in FILE (the vehicle's `quatstack companion --key` "
                          "file; only signed frames are then read; docs/mavlink.md, \"Signing\")")
    gcs.add_argument("--timeout", type=positive_float, default=5.0, metavar="S",
                     help="seconds to wait for the vehicle and for each reply, retries included (default 5)")
    sub = gcs.add_subparsers(dest="gcs_command", metavar="SUBCOMMAND")

    p = sub.add_parser("upload", help="upload a .plan or QGC WPL file as the vehicle's mission",
                       description="Read a QGroundControl .plan or QGC WPL 110 file and upload its items "
                                   "(MISSION_COUNT, MISSION_REQUEST_INT, MISSION_ITEM_INT, MISSION_ACK). "
                                   "A WPL file's first line is its home and is not uploaded.")
    p.add_argument("file", metavar="FILE", help="mission file (.plan JSON or QGC WPL 110 text)")

    p = sub.add_parser("download", help="download the vehicle's mission (to stdout or a file)",
                       description="Download the vehicle's mission. Without -o it is printed as QGC WPL 110; "
                                   "with -o the format follows the suffix: .plan writes JSON, anything else WPL. "
                                   "The vehicle's HOME_POSITION becomes the file's home.")
    p.add_argument("-o", "--output", metavar="FILE", help="write to FILE (.plan or .waypoints/.txt)")

    sub.add_parser("clear", help="clear the vehicle's mission (MISSION_CLEAR_ALL)",
                   description="Remove the vehicle's stored mission (MISSION_CLEAR_ALL, expects MISSION_ACK).")
    sub.add_parser("start", help="start the uploaded mission (MAV_CMD_MISSION_START)",
                   description="Start the mission from its first item (MAV_CMD_MISSION_START, params 0, 0).")

    for name, verb in (("arm", "arm the motors"), ("disarm", "disarm the motors")):
        p = sub.add_parser(name, help=f"{verb} (MAV_CMD_COMPONENT_ARM_DISARM)",
                           description=f"{verb.capitalize()} with MAV_CMD_COMPONENT_ARM_DISARM and wait for a "
                                       f"HEARTBEAT that shows it.")
        p.add_argument("--force", action="store_true",
                       help="param2 = 21196: skip the vehicle's checks (disarm in flight drops it!)")

    p = sub.add_parser("takeoff", help="take off to ALT metres above home (MAV_CMD_NAV_TAKEOFF)",
                       description="Take off to ALT metres above home: NAV_TAKEOFF with param7 = home AMSL + ALT, "
                                   "as QGroundControl sends it to PX4. The vehicle must be armed.")
    p.add_argument("alt", type=positive_float, metavar="ALT", help="altitude above home, m")
    sub.add_parser("land", help="land where the vehicle is (MAV_CMD_NAV_LAND)",
                   description="Land at the current position (MAV_CMD_NAV_LAND, position params NaN).")
    sub.add_parser("rtl", help="return to launch (MAV_CMD_NAV_RETURN_TO_LAUNCH)",
                   description="Return to the home position and land (MAV_CMD_NAV_RETURN_TO_LAUNCH).")

    p = sub.add_parser("loops", help="fly N full pitch loops in GESTURE mode (MAV_CMD_USER_1)",
                       description="Ask a vehicle flying in GESTURE mode for N (1, 2 or 3) full 360 deg pitch "
                                   "loops, as the armband's loop sequences do (MAV_CMD_USER_1, param1 = N; "
                                   "docs/GESTURES.md). The vehicle climbs, loops and hovers again where it "
                                   "began; it refuses (with its reason) when not in GESTURE, not flying, still "
                                   "climbing or already looping.")
    p.add_argument("count", type=int, choices=(1, 2, 3), metavar="N", help="number of loops: 1, 2 or 3")

    p = sub.add_parser("hopf", help="HOPF_TRACK's stages: centre over the target, or land on it "
                       "(MAV_CMD_USER_4 / MAV_CMD_USER_5)",
                       description="Ask a vehicle circling a ground vehicle in HOPF_TRACK (docs/TRACKING.md) for its "
                                   "next stage, which begins 10 s (HOPF_DELAY) later: `centre` puts it over the "
                                   "target at altitude (MAV_CMD_USER_4); `land` lands it on the target "
                                   "(MAV_CMD_USER_5): straight from the circle (the two-stage ending, param1 = 0), "
                                   "after a centre vertically, or with --three-stage centring first (param1 = 1). "
                                   "The vehicle refuses (with its reason) when not in HOPF_TRACK or out of order.")
    p.add_argument("action", choices=("centre", "land"), metavar="ACTION", help="centre or land")
    p.add_argument("--three-stage", action="store_true",
                   help="land: centre first, then land 10 s after that (param1 = 1)")

    p = sub.add_parser("mode", help="switch flight mode (MAV_CMD_DO_SET_MODE, PX4 custom modes)",
                       description="Switch the flight mode with MAV_CMD_DO_SET_MODE (param1 = custom mode "
                                   "enabled, param2 = main mode, param3 = sub mode) and wait for a HEARTBEAT "
                                   "that shows it.", epilog=_mode_help(),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", metavar="NAME", help="mode name (see below) or MAIN[:SUB]")

    p = sub.add_parser("param", help="list, get or set parameters (PARAM protocol)",
                       description="The PARAM protocol: REAL32 and integer types honoured; integers travel "
                                   "bytewise as PX4 sends them.")
    psub = p.add_subparsers(dest="param_command", metavar="ACTION")
    psub.add_parser("list", help="print every parameter", description="PARAM_REQUEST_LIST; missing ones "
                    "are re-requested by index.")
    g = psub.add_parser("get", help="print one parameter", description="PARAM_REQUEST_READ by name.")
    g.add_argument("name", metavar="NAME")
    s = psub.add_parser("set", help="set one parameter", description="PARAM_SET with the parameter's own type "
                        "(asked from the vehicle first); the vehicle's PARAM_VALUE must echo the new value.")
    s.add_argument("name", metavar="NAME")
    s.add_argument("value", metavar="VALUE")

    p = sub.add_parser("monitor", help="print position, mode, armed state and mission progress",
                       description="Print one status line a second (mode, armed, landed state, GLOBAL_POSITION_INT, "
                                   "LOCAL_POSITION_NED, mission item) and every STATUSTEXT, MISSION_CURRENT change "
                                   "and MISSION_ITEM_REACHED. Ctrl-C stops.")
    p.add_argument("--duration", type=positive_float, metavar="S", help="stop after S seconds (default: never)")

    p = sub.add_parser("fly", help="upload, arm, start, follow and wait until landed and disarmed",
                       description="Fly a mission file: upload it, arm, start the mission, report each item "
                                   "reached, wait until EXTENDED_SYS_STATE says ON_GROUND and the vehicle is "
                                   "disarmed, and print a summary (items reached, time, the largest distance "
                                   "to an item when it was reported reached). Exit 1 if any item was not "
                                   "reached.")
    p.add_argument("file", metavar="FILE", help="mission file (.plan or QGC WPL 110)")
    p.add_argument("--max-time", type=positive_float, default=600.0, metavar="S",
                   help="give up after S seconds (default 600)")
    p.add_argument("--force-arm", action="store_true", help="arm with param2 = 21196 (skip pre-arm checks)")
    gcs.set_defaults(func=run, _gcs_parser=gcs)
    return gcs


def _say(line: str) -> None:
    """What the command produces (a result, the data asked for): stdout."""
    print(line, flush=True)


def _note(line: str) -> None:
    """Progress and the vehicle's STATUSTEXTs: stderr, so that stdout stays data
    (`gcs download > m.waypoints` uploads again)."""
    print(line, file=sys.stderr, flush=True)


def run(args) -> int:
    """Run a parsed `quatstack gcs` command; returns the exit status."""
    if not getattr(args, "gcs_command", None):
        args._gcs_parser.print_help()
        return 2
    if args.gcs_command == "param" and not getattr(args, "param_command", None):
        print("quatstack gcs param: error: ACTION is one of list, get NAME, set NAME VALUE", file=sys.stderr)
        return 2
    from missions.gcs_client import GcsError, GcsUsageError, parse_mode
    from missions.mission_files import MissionFileError, read_mission
    try:
        mission = read_mission(args.file) if args.gcs_command in ("upload", "fly") else None
        if args.gcs_command == "mode":
            parse_mode(args.name)  # a typo is reported before connecting
        key = _key(args)
        if args.client == "mavsdk":
            if key is not None:
                raise GcsUsageError("--client mavsdk cannot sign: MAVSDK 4.x's Python binding has no signing "
                                    "API; use the default pymavlink client with --key")
            if args.gcs_command not in MAVSDK_COMMANDS:
                raise GcsUsageError(f"--client mavsdk does {', '.join(MAVSDK_COMMANDS)}; "
                                    f"use the default pymavlink client for {args.gcs_command}")
            from missions.gcs_mavsdk import run_mavsdk
            return run_mavsdk(args, mission)
        return _run_pymavlink(args, mission, key)
    except (MissionFileError, GcsUsageError) as exc:
        print(f"quatstack gcs: error: {exc}", file=sys.stderr)
        return 2
    except GcsError as exc:
        print(f"quatstack gcs: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


def _key(args) -> bytes | None:
    """The signing key of --key FILE (None without); GcsUsageError for a missing or open file."""
    if args.key is None:
        return None
    from companion.signing import KeyFileError, read_key_file
    from missions.gcs_client import GcsUsageError
    try:
        return read_key_file(args.key)
    except KeyFileError as exc:
        raise GcsUsageError(f"--key: {exc}") from None


def _run_pymavlink(args, mission, key: bytes | None = None) -> int:
    from missions.gcs_client import GcsClient, downloaded_mission, enum_name
    from missions.mission_files import format_wpl, write_mission
    gcs = GcsClient(args.connect, sysid=args.sysid, timeout=args.timeout, log=_note, key=key)
    with gcs:
        command = args.gcs_command
        if command == "upload":
            took = gcs.upload_mission(mission.items)
            _say(f"uploaded {len(mission.items)} items to system {gcs.sysid} in {took:.2f} s "
                 f"({enum_name('MAV_MISSION_RESULT', 0)})")
        elif command == "download":
            downloaded = downloaded_mission(gcs, gcs.download_mission())
            if args.output:
                path = write_mission(downloaded, args.output)
                _say(f"downloaded {len(downloaded.items)} items from system {gcs.sysid} to {path}")
            else:
                sys.stdout.write(format_wpl(downloaded))
        elif command == "clear":
            gcs.clear_mission()
            _say(f"cleared the mission of system {gcs.sysid}")
        elif command == "start":
            gcs.start_mission()
            _say(f"mission started on system {gcs.sysid}")
        elif command in ("arm", "disarm"):
            shown = gcs.arm(force=args.force) if command == "arm" else gcs.disarm(force=args.force)
            done = f"{command}ed"
            _say(done if shown else f"{command} accepted, but no HEARTBEAT shows it {done} yet")
        elif command == "takeoff":
            form = gcs.takeoff(args.alt)
            _say(f"takeoff to {args.alt:g} m accepted ({form})")
        elif command == "land":
            gcs.land()
            _say("land accepted")
        elif command == "rtl":
            gcs.rtl()
            _say("return to launch accepted")
        elif command == "loops":
            gcs.command(MAV_CMD_USER_1, (args.count,), name="USER_1 (GESTURE loops)")
            _say(f"{args.count} loop{'s' if args.count > 1 else ''} accepted")
        elif command == "hopf":
            if args.action == "centre":
                gcs.command(MAV_CMD_USER_4, (), name="USER_4 (HOPF_TRACK centre)")
                _say("centre accepted")
            else:
                gcs.command(MAV_CMD_USER_5, (1.0 if args.three_stage else 0.0,), name="USER_5 (HOPF_TRACK land)")
                _say("three-stage land accepted" if args.three_stage else "land accepted")
        elif command == "mode":
            name, confirmed = gcs.set_mode(args.name)
            _say(f"mode {name}" + (" (HEARTBEAT confirms)" if confirmed else
                                   f" accepted, but the HEARTBEAT still shows {gcs.state.mode}"))
        elif command == "param":
            if args.param_command == "list":
                params = gcs.param_list()
                for p in params:
                    _say(p.text())
                _say(f"{len(params)} parameters")
            elif args.param_command == "get":
                _say(gcs.param_get(args.name).text())
            else:
                _say(gcs.param_set(args.name, args.value).text())
        elif command == "monitor":
            try:
                gcs.monitor(args.duration, _say)
            except KeyboardInterrupt:
                return 0
        elif command == "fly":
            summary = gcs.fly(mission.items, max_time=args.max_time, force_arm=args.force_arm)
            _say(f"flight summary, system {gcs.sysid}, {Path(args.file).name}:")
            for line in summary.lines():
                _say(f"  {line}")
            ok = len(summary.reached) == summary.total_items and summary.landed and summary.disarmed
            return 0 if ok else 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(prog="quatstack")
    add_parser(parser.add_subparsers(dest="command", metavar="COMMAND"))
    return parser


def main(argv=None) -> int:
    """`python -m missions.gcs_cli gcs ...` (what `quatstack gcs ...` runs once wired in)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
