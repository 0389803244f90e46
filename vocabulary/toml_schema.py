"""TOML schemas: typed loading with one-line errors, the one loader of the TOML files quatstack
reads (airframes, scenarios).

A schema is a dict of key -> Field | Table | ListOf | Deferred.  `parse` returns plain dicts with
defaults filled in, and raises ConfigError naming the file and the dotted key for an
unknown key, a wrong type or an out-of-range value, so that a typo never becomes a traceback.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REQUIRED = object()


class ConfigError(ValueError):
    """A user's file is wrong; the message is one line and names the key."""


@dataclass(frozen=True)
class Field:
    kind: type | tuple  # float, int, str, bool, dict (free table), ("vec", n), ("upto", n), ("rows", n)
    default: Any = REQUIRED
    unit: str = ""
    doc: str = ""
    min: float | None = None
    max: float | None = None
    choices: tuple | None = None


@dataclass(frozen=True)
class Table:
    schema: dict
    doc: str = ""
    optional: bool = False  # absent optional tables parse to None


@dataclass(frozen=True)
class ListOf:
    item: Table
    doc: str = ""
    min_items: int = 0


@dataclass(frozen=True)
class Deferred:
    """A key this reader accepts but whose contents another reader checks: parsed as given, or
    None when absent (so a misspelt key name is still refused, its value left alone)."""
    doc: str = ""


def _typename(value: Any) -> str:
    return {bool: "bool", int: "int", float: "float", str: "string", list: "list", dict: "table"}.get(
        type(value), type(value).__name__
    )


def _fail(source: str, key: str, message: str) -> ConfigError:
    return ConfigError(f"{source}: {key}: {message}")


def _check_number(value: float, spec: Field, source: str, key: str) -> None:
    if not math.isfinite(value):
        raise _fail(source, key, f"must be finite, got {value}")
    if spec.min is not None and value < spec.min:
        raise _fail(source, key, f"{value} is below the minimum {spec.min}{' ' + spec.unit if spec.unit else ''}")
    if spec.max is not None and value > spec.max:
        raise _fail(source, key, f"{value} is above the maximum {spec.max}{' ' + spec.unit if spec.unit else ''}")


def _convert(value: Any, spec: Field, source: str, key: str) -> Any:
    kind = spec.kind
    if isinstance(kind, tuple) and kind[0] in ("vec", "upto"):  # exactly n numbers, or at most n
        n = kind[1]
        if kind[0] == "upto" and isinstance(value, list) and len(value) > n:
            raise _fail(source, key, f"expected at most {n} numbers, got {len(value)}")
        if not isinstance(value, list) or (kind[0] == "vec" and len(value) != n):
            raise _fail(source, key, f"expected a list of {n} numbers, got {value!r}")
        out = []
        for i, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                raise _fail(source, f"{key}[{i}]", f"expected a number, got {_typename(item)}")
            _check_number(float(item), spec, source, f"{key}[{i}]")
            out.append(float(item))
        return tuple(out)
    if isinstance(kind, tuple) and kind[0] == "rows":
        n = kind[1]
        if not isinstance(value, list):
            raise _fail(source, key, f"expected a list of [{', '.join(['number'] * n)}] rows, got {_typename(value)}")
        row_spec = Field(("vec", n), min=spec.min, max=spec.max)
        return tuple(_convert(row, row_spec, source, f"{key}[{i}]") for i, row in enumerate(value))
    if kind is dict:
        if not isinstance(value, dict):
            raise _fail(source, key, f"expected a table, got {_typename(value)}")
        return dict(value)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _fail(source, key, f"expected a number, got {_typename(value)} {value!r}")
        value = float(value)
        _check_number(value, spec, source, key)
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(source, key, f"expected an integer, got {_typename(value)} {value!r}")
        _check_number(value, spec, source, key)
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise _fail(source, key, f"expected true or false, got {_typename(value)} {value!r}")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise _fail(source, key, f"expected a string, got {_typename(value)} {value!r}")
        if spec.choices is not None and value not in spec.choices:
            raise _fail(source, key, f"{value!r} is not one of {', '.join(map(repr, spec.choices))}")
        return value
    raise TypeError(f"schema kind {kind!r} unsupported")  # a programming error, not a user's


def check_known_keys(data: dict, schema: dict, source: str, prefix: str = "") -> None:
    """ConfigError naming the first key of `data` that `schema` does not have (and the nearest
    known one, when a typo is likely)."""
    unknown = [k for k in data if k not in schema]
    if unknown:
        near = difflib.get_close_matches(str(unknown[0]), list(schema), n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        known = ", ".join(sorted(schema))
        raise _fail(source, f"{prefix}{unknown[0]}", f"unknown key ({hint}known keys here: {known})")


def parse(data: dict, schema: dict, source: str, prefix: str = "") -> dict:
    """Validate `data` against `schema`; returns a new dict with defaults filled in."""
    if not isinstance(data, dict):
        raise _fail(source, prefix or "<top>", f"expected a table, got {_typename(data)}")
    check_known_keys(data, schema, source, prefix)
    out: dict = {}
    for key, spec in schema.items():
        dotted = f"{prefix}{key}"
        present = key in data
        if isinstance(spec, Field):
            if present:
                out[key] = _convert(data[key], spec, source, dotted)
            elif spec.default is REQUIRED:
                raise _fail(source, dotted, "is required")
            else:
                out[key] = spec.default
        elif isinstance(spec, Table):
            if present:
                out[key] = parse(data[key], spec.schema, source, dotted + ".")
            elif spec.optional:
                out[key] = None
            else:
                out[key] = parse({}, spec.schema, source, dotted + ".")
        elif isinstance(spec, Deferred):
            out[key] = data.get(key)
        elif isinstance(spec, ListOf):
            items = data.get(key, [])
            if not isinstance(items, list):
                raise _fail(source, dotted, f"expected a list of tables ([[{dotted}]]), got {_typename(items)}")
            if len(items) < spec.min_items:
                raise _fail(source, dotted, f"needs at least {spec.min_items} entr{'y' if spec.min_items == 1 else 'ies'}")
            out[key] = [parse(item, spec.item.schema, source, f"{dotted}[{i}].") for i, item in enumerate(items)]
        else:
            raise TypeError(f"bad schema entry {key!r}")
    return out


def read_toml(path: str | Path) -> dict:
    """Read a TOML file, turning a missing file or a syntax error into ConfigError."""
    path = Path(path)
    try:
        with path.open("rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, expected a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def _limits(spec: Field) -> str:
    """The values a field accepts, in words ('' when any of its kind)."""
    if spec.choices is not None:
        return "one of " + ", ".join(map(repr, spec.choices))
    if spec.min is not None and spec.max is not None:
        return f"{spec.min:g} to {spec.max:g}"
    if spec.min is not None:
        return f">= {spec.min:g}"
    if spec.max is not None:
        return f"<= {spec.max:g}"
    return ""


def describe(schema: dict, indent: str = "") -> list[str]:
    """Human-readable reference of a schema (used by docs and --help epilogs): per key its unit,
    meaning, default and accepted range."""
    lines = []
    for key, spec in schema.items():
        if isinstance(spec, Field):
            default = "required" if spec.default is REQUIRED else f"default {spec.default!r}"
            unit = f" [{spec.unit}]" if spec.unit else ""
            limits = _limits(spec)
            lines.append(f"{indent}{key}{unit}: {spec.doc} ({default}{'; ' + limits if limits else ''})")
        elif isinstance(spec, Table):
            lines.append(f"{indent}[{key}] {spec.doc}")
            lines.extend(describe(spec.schema, indent + "  "))
        elif isinstance(spec, Deferred):
            lines.append(f"{indent}{key}: {spec.doc}")
        elif isinstance(spec, ListOf):
            lines.append(f"{indent}[[{key}]] {spec.doc}")
            lines.extend(describe(spec.item.schema, indent + "  "))
    return lines
