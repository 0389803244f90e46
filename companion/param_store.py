"""A vehicle's parameters in one table for the MAVLink PARAM protocol, persisted as JSON.

    table = ParamTable([(onboard.params, onboard.set_param), (vehicle.params, vehicle.set_param)],
                       store=ParamStore(state_dir / "params.json"))
    warnings = table.restore()          # apply what was saved (unknown names / bad values skipped)
    table.set("MIS_TAKEOFF_ALT", 4.0)   # routed to its owner, checked, then saved
    name = table.names[i]; spec = table.spec(name); value = table.get(name)

Each source is a ParamSet and the function that sets one of its parameters (so an owner can
react: Onboard rebuilds its controller when CTL_TYPE changes).  Names must not repeat across
sources.  Only values that differ from their defaults are saved, so a changed default reaches
vehicles that never touched it.  The file is replaced atomically (write, fsync, rename): a crash
leaves the old file or the new one, never half of one.

MAVLink encoding (PX4's, which MAVSDK and QGroundControl expect from a PX4 autopilot):
REAL32 parameters travel as the float; INT32 parameters travel byte-wise — the int's four bytes
reinterpreted as the float field (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE).
"""

from __future__ import annotations

import json
import math
import os
import struct
from pathlib import Path
from typing import Callable, Iterable

from companion.params import Param, ParamError, ParamSet

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
_INT_TYPES = {1, 2, 3, 4, 5, 6}  # UINT8 .. INT32


class ParamStore:
    """A JSON file {name: value} holding the non-default parameters."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def load(self) -> tuple[dict, list[str]]:
        """(values, warnings); a missing file is empty, a corrupt one is reported and ignored."""
        if not self.path.exists():
            return {}, []
        try:
            data = json.loads(self.path.read_text())
        except (OSError, ValueError) as exc:
            return {}, [f"{self.path}: unreadable parameter file ignored ({exc})"]
        if not isinstance(data, dict):
            return {}, [f"{self.path}: expected a JSON object of name: value, ignored"]
        return data, []

    def save(self, values: dict) -> None:
        atomic_write_json(self.path, dict(sorted(values.items())))


def atomic_write_json(path: Path, data) -> None:
    """Replace `path` with `data` as JSON, atomically (a crash leaves the old file or the new one),
    readable by its owner only (0600: a state directory is nobody else's business)."""
    private_dir(path.parent)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", opener=owner_only) as f:
        json.dump(data, f, indent=1)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def private_dir(path: str | Path) -> Path:
    """The directory, created 0700 (parents too) or made 0700 if it is ours and others may read it."""
    path = Path(path)
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    info = path.stat()
    if info.st_uid == os.getuid() and info.st_mode & 0o077:
        path.chmod(0o700)
    return path


def owner_only(path, flags: int) -> int:
    """An `open(..., opener=owner_only)` that creates the file 0600 and makes an old one 0600 too."""
    fd = os.open(path, flags, 0o600)
    os.fchmod(fd, 0o600)
    return fd


class ParamTable:
    def __init__(self, sources: Iterable[tuple[ParamSet, Callable[[str, object], None]]],
                 store: ParamStore | None = None):
        self._owner: dict[str, tuple[ParamSet, Callable]] = {}
        for pset, setter in sources:
            for name in pset.specs:
                if name in self._owner:
                    raise ValueError(f"parameter {name} is defined twice")
                self._owner[name] = (pset, setter)
        self.names = sorted(self._owner)
        self._index = {name: i for i, name in enumerate(self.names)}
        self.store = store

    def __len__(self) -> int:
        return len(self.names)

    def __contains__(self, name: str) -> bool:
        return name in self._owner

    def index(self, name: str) -> int:
        return self._index[name]

    def spec(self, name: str) -> Param:
        return self._owner[name][0].specs[name]

    def get(self, name: str):
        return self._owner[name][0].values[name]

    def set(self, name: str, value, persist: bool = True):
        """Set and (by default) save; returns the stored value.  ParamError for an unknown name or bad value."""
        if name not in self._owner:
            raise ParamError(f"{name}: unknown parameter")
        pset, setter = self._owner[name]
        setter(name, value)
        if persist and self.store is not None:
            self.store.save(self.non_defaults())
        return pset.values[name]

    def non_defaults(self) -> dict:
        out = {}
        for name in self.names:
            value, spec = self.get(name), self.spec(name)
            if value != spec.default:
                out[name] = value
        return out

    def save(self) -> None:
        """Write the non-default values now (PREFLIGHT_STORAGE "write"; every set saves anyway)."""
        if self.store is not None:
            self.store.save(self.non_defaults())

    def reset(self, keep=lambda name: False, persist: bool = True) -> list[str]:
        """Every parameter back to its documented default, except those `keep(name)` names; returns
        the names that changed (PREFLIGHT_STORAGE "reset", QGroundControl's reset to defaults)."""
        changed = []
        for name in self.names:
            if not keep(name) and self.get(name) != self.spec(name).default:
                self.set(name, self.spec(name).default, persist=False)
                changed.append(name)
        if persist:
            self.save()
        return changed

    def restore(self) -> list[str]:
        """Apply the saved values; returns one warning per value that could not be applied."""
        if self.store is None:
            return []
        values, warnings = self.store.load()
        for name, value in values.items():
            try:
                self.set(name, value, persist=False)
            except (ParamError, ValueError, TypeError) as exc:
                warnings.append(f"saved parameter not applied: {exc}")
        return warnings

    # ---------------------------------------------------------------- MAVLink encoding

    def mav_type(self, name: str) -> int:
        return MAV_PARAM_TYPE_INT32 if self.spec(name).integer else MAV_PARAM_TYPE_REAL32

    def encode(self, name: str) -> tuple[float, int]:
        """(param_value float field, MAV_PARAM_TYPE) of a parameter."""
        value = self.get(name)
        if self.spec(name).integer:
            return int_to_float_bytes(int(value)), MAV_PARAM_TYPE_INT32
        return float(value), MAV_PARAM_TYPE_REAL32

    def decode(self, name: str, raw: float, mav_type: int, raw_bytes: bytes | None = None):
        """A PARAM_SET value for `name`.  Integer parameters arrive byte-wise (PX4, MAVSDK, QGC);
        a client that casts instead (ArduPilot style: the float 3.0 for 3) is recognised when the
        byte-wise reading is out of the parameter's range but the cast reading fits.  raw_bytes:
        the field's four bytes as received, when known (exact for every int32)."""
        spec = self.spec(name)
        if raw_bytes is not None:
            raw = struct.unpack("<f", raw_bytes)[0]
        if not spec.integer:
            return raw
        if mav_type in _INT_TYPES:
            bytewise = struct.unpack("<i", raw_bytes)[0] if raw_bytes is not None else float_bytes_to_int(raw)
            if _fits(spec, bytewise) or not (math.isfinite(raw) and raw == int(raw) and _fits(spec, int(raw))):
                return bytewise
            return int(raw)
        return raw  # REAL32 for an integer parameter: the number itself (check() refuses fractions)


def _fits(spec: Param, value) -> bool:
    return (spec.min is None or value >= spec.min) and (spec.max is None or value <= spec.max)


def int_to_float_bytes(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", value))[0]


def float_bytes_to_int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]
