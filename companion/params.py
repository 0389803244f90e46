"""Named parameters: every gain, rate and threshold has a name, a unit, a default and a doc.

Names follow MAVLink's PARAM protocol limit (at most 16 characters, upper case), so the same
name is used in scenario files, on the command line and, later, by a ground station.
Booleans are stored as 0/1 like every MAVLink parameter.
"""

from __future__ import annotations

import difflib
import math
import struct
from dataclasses import dataclass
from typing import Iterable


class ParamError(ValueError):
    """A parameter name or value was rejected; the message names the parameter."""


def number_text(value: float) -> str:
    """A value as a person reads it: a float32 (what PARAM_SET carries) by the shortest decimal
    that is the same float32, 0.1 and not 0.10000000149011612; any other number as Python prints it."""
    if isinstance(value, int) or not math.isfinite(value):
        return repr(value)
    try:
        single = struct.unpack("<f", struct.pack("<f", value))[0]
    except OverflowError:
        return repr(value)
    if single != value:
        return repr(value)
    for digits in range(1, 10):
        text = f"{value:.{digits}g}"
        try:
            if struct.unpack("<f", struct.pack("<f", float(text)))[0] == value:
                return text
        except OverflowError:  # near float32's largest, fewer digits round past it (3.4e38 -> 4e+38)
            continue
    return repr(value)


@dataclass(frozen=True)
class Param:
    name: str
    default: float
    unit: str = ""
    doc: str = ""
    min: float | None = None
    max: float | None = None
    integer: bool = False  # 0/1 switches and counts
    thesis: str = ""  # where the default comes from, e.g. "(3.48)"; "" when the thesis gives none

    def __post_init__(self):
        if len(self.name) > 16 or not self.name.isupper():
            raise ValueError(f"parameter name {self.name!r} must be upper case and at most 16 characters")

    def check(self, value) -> float:
        if isinstance(value, bool):
            value = int(value)
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ParamError(f"{self.name}: expected a finite number, got {value!r}")
        if self.integer and value != int(value):
            raise ParamError(f"{self.name}: expected an integer, got {value!r}")
        if self.min is not None and value < self.min:
            raise ParamError(f"{self.name}: {number_text(value)} is below the minimum {self.min} {self.unit}".rstrip())
        if self.max is not None and value > self.max:
            raise ParamError(f"{self.name}: {number_text(value)} is above the maximum {self.max} {self.unit}".rstrip())
        return int(value) if self.integer else float(value)


class ParamSet:
    """Values for a fixed list of Params; unknown names and bad values raise ParamError."""

    def __init__(self, params: Iterable[Param], values: dict | None = None):
        self.specs = {p.name: p for p in params}
        self.values = {name: spec.default for name, spec in self.specs.items()}
        if values:
            self.update(values)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def set(self, name: str, value) -> None:
        spec = self.specs.get(name)
        if spec is None:
            close = difflib.get_close_matches(name, self.specs, n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise ParamError(f"{name}: unknown parameter{hint}")
        self.values[name] = spec.check(value)

    def update(self, values: dict) -> None:
        for name, value in values.items():
            self.set(name, value)

    def vec(self, prefix: str) -> tuple[float, float, float]:
        """Diagonal gain from the three parameters PREFIX_X, PREFIX_Y, PREFIX_Z."""
        v = self.values
        return (v[prefix + "_X"], v[prefix + "_Y"], v[prefix + "_Z"])


def diag_params(prefix: str, default: float, unit: str, doc: str, thesis: str = "", minimum: float = 0.0):
    """The three per-axis parameters of a diagonal gain matrix."""
    return [Param(f"{prefix}_{axis}", default, unit, f"{doc}, {axis.lower()} axis", min=minimum, thesis=thesis)
            for axis in "XYZ"]
