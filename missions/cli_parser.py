"""The argument parser every `quatstack` command line uses: a usage error is one line on stderr
(exit 2), naming the command and where its usage is, instead of argparse's usage block."""

from __future__ import annotations

import argparse
import math
import sys


class OneLineErrorParser(argparse.ArgumentParser):
    """argparse.ArgumentParser whose errors are one line; subparsers inherit the class."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (usage: {self.prog} --help)\n")

    def exit(self, status: int = 0, message: str | None = None):
        if message:
            sys.stderr.write(message if status == 0 else " ".join(message.split()) + "\n")
        sys.exit(status)


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (seconds, rates, altitudes)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0")
    return value


def param_assignment(text: str) -> tuple[str, float]:
    """argparse type: NAME=VALUE of a parameter; (NAME upper-cased, VALUE)."""
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return name.strip().upper(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name}: value {value!r} is not a number") from None


def count(text: str) -> int:
    """argparse type: a whole number >= 1 (trials, workers)."""
    if not (text.isascii() and text.isdigit()) or int(text) < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number >= 1")
    return int(text)


def seed(text: str) -> int:
    """argparse type: a random seed, a whole number 0 .. 2**63 - 1 (what a TOML integer holds)."""
    if not (text.isascii() and text.isdigit()) or int(text) >= 2 ** 63:
        raise argparse.ArgumentTypeError(f"{text!r} is not a seed (a whole number 0 .. 2**63 - 1)")
    return int(text)


def system_id(text: str) -> int:
    """argparse type: a MAVLink system id, 1..255."""
    if not text.isdigit() or not 1 <= int(text) <= 255:
        raise argparse.ArgumentTypeError(f"{text!r} is not a system id 1..255")
    return int(text)


def check_origin(origin, option: str = "--origin") -> tuple[float, float, float]:
    """A geodetic origin (lat, lon deg, alt m) from the command line, or argparse.ArgumentTypeError."""
    lat, lon, alt = origin
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0 and math.isfinite(lon) and -180.0 <= lon <= 180.0
            and math.isfinite(alt) and -1000.0 <= alt <= 10000.0):  # NAV_ORIGIN_ALT's range
        raise argparse.ArgumentTypeError(f"{option} {lat:g} {lon:g} {alt:g}: expected latitude -90..90, "
                                         f"longitude -180..180 and altitude -1000..10000 m")
    return (lat, lon, alt)

