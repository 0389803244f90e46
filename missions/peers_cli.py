"""`quatstack peers`: run the fleet's peer router (missions/peer_router.py) until stopped.

On start it prints `peers: udp HOST:PORT (loss ..., delay ..., jitter ..., clock ...)` and then
`ready`, so a launcher using `--port 0` learns the port; at exit (SIGTERM, Ctrl-C) one summary line.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import signal
import sys

from missions.cli_parser import seed

DESCRIPTION = """\
Forward the peer link of a fleet: every datagram a companion (`quatstack companion --peer
udpout:HOST:PORT`) sends here goes to every other companion that has sent here, with the
packet loss, delay and jitter of a radio, drawn from a seeded generator. `quatstack up` starts
one for a scenario with more than one vehicle."""

EPILOG = """\
examples:
  quatstack peers                                        # a perfect radio on UDP 127.0.0.1:14600
  quatstack peers --loss 0.2 --delay 0.1 --jitter 0.02 --seed 7

--loss is the fraction of copies lost (each receiver's copy drawn on its own); a copy that
arrives is held --delay + U(-J, +J) seconds (J = --jitter; never below 0). --clock flight (default) counts those seconds
on the fleet's flight clock (the time_boot_ms of the GLOBAL_POSITION_INT it carries), right for
lockstep SITL at any speed; --clock wall on the wall clock (real-time runs). docs/FLEETS.md.
"""


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text}: must be a fraction 0..1")
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text}: must be a finite number of seconds >= 0")
    return value


def _port(text: str) -> int:
    if not (text.isascii() and text.isdigit()) or not (int(text) == 0 or 1024 <= int(text) <= 65535):
        raise argparse.ArgumentTypeError(f"{text!r} is not a usable port (0 = any free one, or 1024..65535)")
    return int(text)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("peers", help="the fleet's peer router (SITL radio: loss, delay, jitter)",
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--port", type=_port, default=14600, help="UDP port to listen on (default 14600; 0 = any free one)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--loss", type=_fraction, default=0.0, metavar="F", help="fraction of copies lost (default 0)")
    p.add_argument("--delay", type=_seconds, default=0.0, metavar="S", help="delay of each copy, s (default 0)")
    p.add_argument("--jitter", type=_seconds, default=0.0, metavar="S",
                   help="each copy's delay spread uniformly over delay +- S, never below 0 (default 0)")
    p.add_argument("--seed", type=seed, default=0, metavar="N", help="seed of the loss and jitter draws (default 0)")
    p.add_argument("--clock", choices=("flight", "wall"), default="flight",
                   help="which clock --delay and --jitter are on (default flight)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from vocabulary.event_loop import run as run_loop

    try:
        return run_loop(_serve(args))
    except OSError as exc:
        print(f"quatstack peers: error: cannot listen on udp {args.host}:{args.port}: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


async def _serve(args) -> int:
    from missions.peer_router import open_router

    router, (host, port) = await open_router(args.host, args.port, loss=args.loss, delay=args.delay,
                                             jitter=args.jitter, seed=args.seed, clock=args.clock)
    print(f"peers: udp {host}:{port} (loss {args.loss:g}, delay {args.delay:g} s, jitter {args.jitter:g} s, "
          f"seed {args.seed}, {args.clock} clock)", flush=True)
    print("ready", flush=True)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        try:
            loop.add_signal_handler(sig, stop.set)
        except (NotImplementedError, RuntimeError):
            pass
    try:
        await stop.wait()
    finally:
        router.transport.close()
        print(router.summary(), flush=True)
    return 0
