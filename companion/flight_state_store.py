"""The flight state file, STATE_DIR/flight_state.json: written atomically at a bounded rate, read at start.

    store = FlightStateStore(state_dir / "flight_state.json")
    saved, note = store.load(time.time(), max_age=30.0)  # a fresh saved state, or None and why not
    if store.due(content, link_now, rate_hz):            # content: companion/flight_state.py snapshot()
        store.mark(content, link_now); store.write(content, time.time())   # (off the event loop: fsync)

Written as the parameters are (temp file, fsync, rename; owner-only 0600): a kill -9 leaves the
old file or the new one, never half of one.  At most `rate` times a second; while armed, that
often (the time it was saved tells a restart it is fresh), disarmed only when it changes.  The
file carries the wall time it was saved at (`saved_at`, UNIX s): a state older than `max_age` is
history, not a flight to resume.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from companion.param_store import atomic_write_json

FILE_NAME = "flight_state.json"


class FlightStateStore:
    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._last_content: dict | None = None
        self._last_write = -math.inf  # link clock of the last write

    def due(self, content: dict, now: float, rate: float) -> bool:
        """Whether `content` should be written at link time `now` (module docstring)."""
        if now - self._last_write < 1.0 / rate:
            return False
        return content != self._last_content or bool(content.get("armed"))

    def mark(self, content: dict, now: float) -> None:
        """`content` is being written at link time `now`."""
        self._last_content, self._last_write = content, now

    def write(self, content: dict, wall: float) -> None:
        atomic_write_json(self.path, {**content, "saved_at": wall})

    def load(self, wall: float, max_age: float) -> tuple[dict | None, str | None]:
        """(the saved state, None) when there is one saved within `max_age` s of wall time `wall`;
        (None, why not) otherwise (why not is None when there is simply no file)."""
        try:
            data = json.loads(self.path.read_text())
        except FileNotFoundError:
            return None, None
        except (OSError, ValueError) as exc:
            return None, f"{self.path}: unreadable flight state ignored ({exc})"
        if not isinstance(data, dict) or not isinstance(data.get("saved_at"), (int, float)):
            return None, f"{self.path}: not a flight state, ignored"
        age = wall - data["saved_at"]
        if not 0.0 <= age <= max_age:
            return None, f"flight state saved {age:.0f} s ago (STATE_MAX_AGE {max_age:g} s): not resumed"
        return data, None
