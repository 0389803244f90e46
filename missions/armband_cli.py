"""`quatstack armband`: send an armband stream over UDP in real time, or write a recording.

The stream is a recording (--replay FILE: .jsonl, .json or .csv, docs/GESTURES.md) or the
synthetic generator (--synthetic: a named script, a script file, or the script text;
missions/armband_script.py).  Each sample leaves as one datagram (companion/armband.py's JSON
record) when its time comes: sample t spacing divided by --speed, scheduled on the monotonic
clock so that a long stream does not drift.
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
from dataclasses import replace
from pathlib import Path

from missions.cli_parser import positive_float, seed

DESCRIPTION = """\
Send an armband stream (forearm attitude, 8 EMG channels, the band's pose code) to a companion
over UDP, one JSON record per datagram, in real time, as the thesis's armband program sent it
to the vehicle over Wi-Fi; or write it to a file. The companion listens with
`quatstack companion --armband udpin:HOST:PORT` (`quatstack up` gives vehicle i port 14650 + i - 1)."""

EPILOG = """\
examples:
  quatstack armband --synthetic "rest; double_tap; tilt right 30 for 2" --to udp:127.0.0.1:14650
  quatstack armband --replay missions/armband/loops.jsonl --to udp:127.0.0.1:14650 --speed 10
  quatstack armband --synthetic session --record out/session.csv
  quatstack armband --synthetic "grip; rest" --raw-imu --rate 100 --seed 3 --to udp:127.0.0.1:14650

--synthetic takes a named script (session, loops: the two shipped as missions/armband/*.jsonl),
a script file, or the script itself: steps separated by ';' or new lines, each
`NAME [ARGS] [for SECONDS]`: rest, tilt left|right|forward|back DEG, yaw DEG, drop, double_tap,
up_down_up, down_up_down, up, down, grip, off, silence SECONDS, noise on|off, at SECONDS
(docs/GESTURES.md "Data format"). --to takes udp:HOST:PORT (or udpout:HOST:PORT). --loop sends
the stream again and again (times keep increasing) until Ctrl-C. A progress bar shows on a terminal.
"""


class ArmbandCliError(ValueError):
    """A one-line user error of `quatstack armband`."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("armband", help="send an armband stream (recorded or synthetic) over UDP",
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--replay", metavar="FILE", help="a recording: .jsonl / .json (one JSON record a line) "
                                                         "or .csv")
    source.add_argument("--synthetic", metavar="SCRIPT|NAME", help="a synthetic stream: a named script "
                        "(session, loops), a script file, or the script text")
    sink = p.add_mutually_exclusive_group(required=True)
    sink.add_argument("--to", metavar="udp:HOST:PORT", help="send each sample as a UDP datagram to this address")
    sink.add_argument("--record", metavar="FILE", help="write the stream to FILE (.jsonl, .json or .csv) "
                                                       "instead of sending it")
    p.add_argument("--speed", type=positive_float, default=1.0, metavar="X",
                   help="send X times faster than the samples' times (default 1: real time)")
    p.add_argument("--loop", action="store_true", help="send the stream again and again until Ctrl-C")
    p.add_argument("--rate", type=positive_float, default=50.0, metavar="HZ",
                   help="--synthetic: samples per second (default 50, the thesis band's)")
    p.add_argument("--seed", type=seed, default=0, metavar="N", help="--synthetic: the tremor and EMG noise seed "
                                                                     "(default 0)")
    p.add_argument("--raw-imu", action="store_true",
                   help="send gyro + accelerometer instead of q (a band without its own attitude filter; "
                        "the companion's ArmbandAttitude estimates q)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def destination(text: str) -> tuple[str, int]:
    """(host, port) of --to udp:HOST:PORT (udpout: too); ArmbandCliError otherwise."""
    from vocabulary.connections import ConnectionStringError, parse_connection
    if text.startswith("udpin:"):
        raise ArmbandCliError(f"--to {text!r}: udpin listens; the armband sends: use udp:HOST:PORT")
    try:
        conn = parse_connection(text, supported=("udpin", "udpout"), instead="udp:HOST:PORT")
    except ConnectionStringError as exc:
        raise ArmbandCliError(f"--to {exc}") from None
    if conn.port == 0:
        raise ArmbandCliError(f"--to {text!r}: port 0 is nobody's: give the companion's --armband port")
    try:
        address = socket.getaddrinfo(conn.host, conn.port, socket.AF_INET, socket.SOCK_DGRAM)[0][4]
    except socket.gaierror as exc:
        raise ArmbandCliError(f"--to {text!r}: cannot resolve {conn.host!r}: {exc.strerror}") from None
    return address[0], address[1]


def stream(args) -> tuple[list, str]:
    """The samples asked for, and what they are (for messages)."""
    from companion.armband import load_samples
    from missions.armband_script import raw_imu, scripts, synthetic_samples
    if args.replay is not None:
        for option, given in (("--rate", args.rate != 50.0), ("--seed", args.seed != 0)):
            if given:
                raise ArmbandCliError(f"{option}: only with --synthetic (a recording has its own times)")
        try:
            samples, what = load_samples(args.replay), args.replay
        except ValueError as exc:
            raise ArmbandCliError(f"--replay {exc}") from None
    else:
        text, what = args.synthetic, "the script"
        if text in scripts:
            text, what = scripts[text], f"the {text!r} script"
        elif "\n" not in text and ";" not in text and Path(text).is_file():
            try:
                text, what = Path(text).read_text(), args.synthetic
            except (OSError, UnicodeDecodeError) as exc:
                raise ArmbandCliError(f"--synthetic {args.synthetic}: cannot read: {exc}") from None
        try:
            samples = synthetic_samples(text, rate=args.rate, seed=args.seed)
        except ValueError as exc:
            raise ArmbandCliError(f"--synthetic: {exc}") from None
        if not samples:
            raise ArmbandCliError("--synthetic: the script makes no samples")
    if args.raw_imu:
        if any(s.q is None for s in samples):
            raise ArmbandCliError("--raw-imu: the stream already has samples without q")
        samples = raw_imu(samples)
    return samples, what


def send(samples: list, address: tuple[str, int], speed: float = 1.0, loop: bool = False,
         progress=None) -> int:
    """Send each sample when its time comes (t spacing / speed); returns the datagrams sent.
    With loop, the stream starts again after its last sample, its times shifted to keep increasing.
    progress(sample time from the first, pass) after each datagram."""
    from companion.armband import encode_datagram
    t0 = samples[0].t
    step = samples[1].t - samples[0].t if len(samples) > 1 else 0.02
    period = samples[-1].t - t0 + step  # one pass, and the usual spacing before the next
    sent, offset, passes = 0, 0.0, 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        start = time.monotonic()
        while True:
            for s in samples:
                due = start + (s.t - t0 + offset) / speed
                wait = due - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                try:
                    sock.sendto(encode_datagram(replace(s, t=s.t + offset) if offset else s), address)
                except OSError as exc:
                    raise ArmbandCliError(f"--to {address[0]}:{address[1]}: cannot send: "
                                          f"{exc.strerror or exc}") from None
                sent += 1
                if progress is not None:
                    progress(s.t - t0, passes)
            passes += 1
            if not loop:
                return sent
            offset += period


def run(args) -> int:
    try:
        return _run(args)
    except ArmbandCliError as exc:
        print(f"quatstack armband: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def _run(args) -> int:
    if args.record is not None and args.loop:
        raise ArmbandCliError("--loop: only with --to (a recording is written once)")
    address = destination(args.to) if args.to is not None else None
    samples, what = stream(args)
    duration = samples[-1].t - samples[0].t
    if args.record is not None:
        from companion.armband import save_samples
        try:
            path = save_samples(args.record, samples)
        except (OSError, ValueError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
            raise ArmbandCliError(f"--record {args.record}: cannot write: {reason}") from None
        print(f"armband: wrote {path} ({len(samples)} samples, {duration:.2f} s of {what})")
        return 0
    print(f"armband: {len(samples)} samples ({duration:.2f} s of {what}) to udp {address[0]}:{address[1]}, "
          f"{args.speed:g}x real time{', looping' if args.loop else ''}", flush=True)
    from tqdm import tqdm
    started = time.monotonic()
    with tqdm(total=round(duration, 2), unit="s", desc="armband", file=sys.stderr,
              disable=args.quiet or not sys.stderr.isatty(), bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s "
              "[{elapsed}<{remaining}]") as bar:
        def progress(t: float, passes: int) -> None:
            if passes and bar.n > t:  # a new pass of --loop
                bar.reset(total=round(duration, 2))
                bar.set_description(f"armband (pass {passes + 1})")
            bar.update(t - bar.n)

        sent = send(samples, address, args.speed, args.loop, progress)
    print(f"armband: sent {sent} datagrams in {time.monotonic() - started:.1f} s")
    return 0
