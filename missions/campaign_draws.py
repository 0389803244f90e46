"""The random parts of a campaign: `[campaign.draws]` of a scenario file, checked, sampled and
written into the scenario's TOML data.

    draws = parse_draws(table, source)        # ConfigError (one line, names the key) if wrong
    rng = np.random.default_rng(trial_seed)
    values = sample_draws(draws, rng)         # {key: float | str | list}, in file order
    data = apply_draws(data, draws, values)   # a new TOML dict with the values in place

A key addresses the scenario by dotted path, a list entry by its index as a part (`vehicles.0`
or `vehicles[0]`), and may end in an index or a slice of a list (`position[2]`, `position[0:2]`):

    "vehicles.0.position[2]" = { dist = "uniform", low = 1.0, high = 1.8 }     # m
    "vehicles.0.attitude_deg" = { dist = "so3" }                               # uniform attitude
    "vehicles.0.velocity[0:2]" = { dist = "direction", magnitude = [0.0, 2.0], plane = "xy" }

Kinds: uniform {low, high}; normal {mean, std}; choice {values}; so3 (an attitude uniform on
SO(3) as [roll, pitch, yaw] deg, Z-Y-X); direction {magnitude = [lo, hi], plane = "xy" | "xyz"}
(a direction uniform on the circle or the sphere times a length uniform in [lo, hi]).
Pure: no I/O, no clocks; the generator is the caller's.
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass

import numpy as np

from vocabulary.toml_schema import REQUIRED, ConfigError, Deferred, Field, ListOf, Table, check_known_keys, parse

DIST_SCHEMAS = {
    "uniform": {"low": Field(float, doc="lower bound"), "high": Field(float, doc="upper bound")},
    "normal": {"mean": Field(float, doc="mean"), "std": Field(float, min=0.0, doc="standard deviation")},
    "choice": {"values": Deferred("the values, each equally likely")},
    "so3": {},
    "direction": {"magnitude": Field(("vec", 2), min=0.0, doc="[lo, hi] of the length, uniform"),
                  "plane": Field(str, default="xyz", choices=("xy", "xyz"),
                                 doc="xy: a direction in the horizontal plane (2 values); xyz: in space (3)")},
}
DIST_DOC = ("uniform {low, high} | normal {mean, std} | choice {values} | so3 (uniform attitude: [roll, pitch, yaw] "
            "deg) | direction {magnitude = [lo, hi], plane = \"xy\" | \"xyz\"}")
NOT_DRAWN = ("seed", "campaign")  # the world seed is the trial's seed; the campaign does not draw itself

_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*|\d+)((?:\[[^\]]*\])*)")
_INDEX = re.compile(r"\[(\d+)\]|\[(\d*):(\d*)\]")


@dataclass(frozen=True)
class Draw:
    key: str  # as written in the file
    path: tuple  # str (table key) | int (list index) parts, without the last index or slice
    select: int | tuple[int, int] | None  # the last index, a [start, stop) slice, or the whole value
    dist: str
    params: dict

    @property
    def size(self) -> int | None:
        """How many numbers one draw gives (None: one value of any type)."""
        return {"so3": 3, "direction": 2 if self.params.get("plane") == "xy" else 3}.get(self.dist)


def quoted(key: str) -> str:
    return f'campaign.draws."{key}"'


def parse_path(key: str, source: str) -> tuple[tuple, int | tuple[int, int] | None]:
    """(path parts, last selection) of a draw's key; ConfigError if it is not a path."""
    parts: list = []
    for text in key.split("."):
        found = _PART.fullmatch(text)
        if not found:
            raise ConfigError(f"{source}: {quoted(key)}: {text!r} is not a key or an index "
                              f"(write e.g. vehicles.0.position[2])")
        name, brackets = found.groups()
        parts.append(int(name) if name.isdigit() else name)
        indexes = list(_INDEX.finditer(brackets))
        if "".join(m.group(0) for m in indexes) != brackets:
            raise ConfigError(f"{source}: {quoted(key)}: {brackets!r} is not an index [i] or a slice [i:j]")
        for index in indexes:
            i, start, stop = index.groups()
            parts.append(int(i) if i is not None else (int(start or 0), int(stop) if stop else None))
    if isinstance(parts[0], int):
        raise ConfigError(f"{source}: {quoted(key)}: a path starts with a key, not an index")
    if parts[0] in NOT_DRAWN:
        reason = "every trial's world seed is its trial seed" if parts[0] == "seed" else "it is the campaign itself"
        raise ConfigError(f"{source}: {quoted(key)}: {parts[0]} cannot be drawn ({reason})")
    if any(isinstance(part, tuple) for part in parts[:-1]):
        raise ConfigError(f"{source}: {quoted(key)}: a slice can only end the path")
    select = parts.pop() if isinstance(parts[-1], (int, tuple)) else None
    if isinstance(select, tuple) and (select[1] is None or select[1] <= select[0]):
        raise ConfigError(f"{source}: {quoted(key)}: a slice needs an end past its start, e.g. [0:2]")
    return tuple(parts), select


def parse_draws(table: dict | None, source: str) -> tuple[Draw, ...]:
    """The draws of `[campaign.draws]`, checked; ConfigError (one line) names the key."""
    draws = []
    for key, spec in (table or {}).items():
        where = quoted(key)
        if not isinstance(spec, dict):
            raise ConfigError(f"{source}: {where}: expected a table {{ dist = ..., ... }}: {DIST_DOC}")
        dist = spec.get("dist")
        if dist not in DIST_SCHEMAS:
            given = "is required" if dist is None else f"{dist!r} is not one of {', '.join(map(repr, DIST_SCHEMAS))}"
            raise ConfigError(f"{source}: {where}.dist: {given}")
        params = parse({k: v for k, v in spec.items() if k != "dist"}, DIST_SCHEMAS[dist], source, where + ".")
        _check_params(dist, params, source, where)
        path, select = parse_path(key, source)
        draw = Draw(key, path, select, dist, params)
        if draw.size is not None and select is not None:
            width = 1 if isinstance(select, int) else select[1] - select[0]
            if width != draw.size:
                raise ConfigError(f"{source}: {where}: {dist} draws {draw.size} values but "
                                  f"{_select_text(select)} takes {width}")
        draws.append(draw)
    return tuple(draws)


def _check_params(dist: str, params: dict, source: str, where: str) -> None:
    if dist == "uniform" and params["high"] < params["low"]:
        raise ConfigError(f"{source}: {where}.high: {params['high']} is below low = {params['low']}")
    if dist == "choice":
        values = params["values"]
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{source}: {where}.values: expected a list of at least one value, got {values!r}")
        if any(isinstance(v, (dict, list)) for v in values):
            raise ConfigError(f"{source}: {where}.values: each value is a number, a string or a boolean")
    if dist == "direction" and params["magnitude"][1] < params["magnitude"][0]:
        raise ConfigError(f"{source}: {where}.magnitude: [lo, hi] with hi below lo")


def _select_text(select) -> str:
    return f"[{select}]" if isinstance(select, int) else f"[{select[0]}:{select[1]}]"


def uniform_attitude_deg(rng: np.random.Generator) -> list[float]:
    """[roll, pitch, yaw] deg (Z-Y-X) of an attitude uniform on SO(3): the Haar measure in these
    angles has density |cos pitch|, so roll and yaw are uniform and sin(pitch) is uniform."""
    roll = rng.uniform(-180.0, 180.0)
    pitch = math.degrees(math.asin(rng.uniform(-1.0, 1.0)))
    yaw = rng.uniform(-180.0, 180.0)
    return [float(roll), float(pitch), float(yaw)]


def random_direction(rng: np.random.Generator, magnitude, plane: str) -> list[float]:
    """A direction uniform on the circle (xy) or the sphere (xyz), times a length U(lo, hi)."""
    if plane == "xy":
        angle = rng.uniform(0.0, 2.0 * math.pi)
        unit = [math.cos(angle), math.sin(angle)]
    else:
        v = rng.standard_normal(3)
        while float(np.dot(v, v)) < 1e-18:  # the (measure-zero) origin has no direction
            v = rng.standard_normal(3)
        unit = list(v / math.sqrt(float(np.dot(v, v))))
    length = rng.uniform(*magnitude)
    return [float(length * u) for u in unit]


def sample(draw: Draw, rng: np.random.Generator):
    p = draw.params
    if draw.dist == "uniform":
        return float(rng.uniform(p["low"], p["high"]))
    if draw.dist == "normal":
        return float(rng.normal(p["mean"], p["std"]))
    if draw.dist == "choice":
        return p["values"][int(rng.integers(len(p["values"])))]
    if draw.dist == "so3":
        return uniform_attitude_deg(rng)
    if draw.dist == "direction":
        return random_direction(rng, p["magnitude"], p["plane"])
    raise ValueError(f"unknown distribution {draw.dist!r}")  # parse_draws refuses it first


def sample_draws(draws, rng: np.random.Generator) -> dict:
    """One value per draw, in the file's order (so a seed gives the same values every time)."""
    return {draw.key: sample(draw, rng) for draw in draws}


def apply_draws(data: dict, draws, values: dict, schema: dict, source: str) -> dict:
    """A copy of the scenario's TOML data with each drawn value in place. A list that the file
    leaves at its default is filled from `schema` before one of its entries is set."""
    out = copy.deepcopy(data)
    for draw in draws:
        _put(out, draw, values[draw.key], schema, source)
    return out


def _put(data: dict, draw: Draw, value, schema, source: str) -> None:
    where = quoted(draw.key)
    node, spec = data, schema
    parts = list(draw.path)
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        keys = spec if isinstance(spec, dict) else (spec.schema if isinstance(spec, Table) else None)
        if isinstance(part, str) and keys is not None:  # a misspelt key is named as such, with the nearest
            check_known_keys({part: None}, keys, source, f"{where}: {_shown(parts[:depth]) + '.' if depth else ''}")
        spec = _child_spec(spec, part)
        if isinstance(part, int):
            if not isinstance(node, list):
                raise ConfigError(f"{source}: {where}: {_shown(parts[:depth])} is not a list ([[...]] tables)")
            if part >= len(node):
                raise ConfigError(f"{source}: {where}: {_shown(parts[:depth])} has {len(node)} entr"
                                  f"{'y' if len(node) == 1 else 'ies'}, no [{part}]")
        elif not isinstance(node, dict):
            raise ConfigError(f"{source}: {where}: {_shown(parts[:depth])} is not a table")
        if last:
            break
        if isinstance(part, str) and part not in node:
            node[part] = [] if isinstance(spec, ListOf) else {}
        node = node[part]
    key = parts[-1]
    if draw.select is None:
        node[key] = value
        return
    current = node[key] if (isinstance(node, list) or key in node) else _default(spec)
    if not isinstance(current, (list, tuple)):
        raise ConfigError(f"{source}: {where}: {_shown(parts)} has no list to index here: "
                          f"give it a value in the file")
    current = list(current)
    if isinstance(draw.select, int):
        if draw.select >= len(current):
            raise ConfigError(f"{source}: {where}: {_shown(parts)} has {len(current)} values, no [{draw.select}]")
        current[draw.select] = value
    else:
        start, stop = draw.select
        values = value if isinstance(value, list) else [value] * (stop - start)
        if stop > len(current):
            raise ConfigError(f"{source}: {where}: {_shown(parts)} has {len(current)} values, no "
                              f"{_select_text(draw.select)}")
        current[start:stop] = values
    node[key] = current


def _child_spec(spec, part):
    """The schema entry of `part` below `spec` (None where the schema has none to offer)."""
    if isinstance(spec, dict):
        return spec.get(part)
    if isinstance(spec, Table):
        return spec.schema.get(part)
    if isinstance(spec, ListOf) and isinstance(part, int):
        return spec.item.schema
    return None


def _default(spec):
    if isinstance(spec, Field) and spec.default is not REQUIRED:
        return spec.default
    return None


def _shown(parts) -> str:
    text = ""
    for part in parts:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text or "the scenario"
