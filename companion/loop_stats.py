"""The companion's own loop timing and memory, written to its state directory for long runs.

Off unless the environment asks (bench/soak.py sets both for the processes it starts):

    QUATSTACK_LOOP_STATS=60        every 60 s of wall clock, one JSON line in STATE_DIR/loop_stats.jsonl
    QUATSTACK_TRACEMALLOC=1,3|all  these system ids also trace Python allocations (tracemalloc)

Each line covers the ticks since the previous one: `ticks`, jitter = |wall interval − frame
interval| between consecutive answered frames (the frames' own clock is the simulator's or the
firmware's, so a missed frame is not counted as jitter) as `jitter_p50_us` / `jitter_p99_us` /
`jitter_max_us`, `jitter_max_at` (epoch s of the worst tick), `missed` (frames not answered, from gaps in
the frame clock: never seen, or passed over while catching up, companion/process.py), `lag_max_us`
(how far the loop fell behind the frame clock within the line: max − min of wall − frame time; a
backlog worked through frame by frame has small jitter and a large lag), `armed` and `in_air`
at the line, `rss_kb` (VmRSS) and, when traced, `traced_kb` / `traced_peak_kb`
(tracemalloc.get_traced_memory()). Tracing is per system id because it slows every allocation
(Python's tracemalloc hooks each one): traced companions pay it, the others run as they fly.
"""

from __future__ import annotations

import json
import os
import time
import tracemalloc
from array import array
from pathlib import Path

import numpy as np

LOOP_STATS_ENV = "QUATSTACK_LOOP_STATS"
TRACEMALLOC_ENV = "QUATSTACK_TRACEMALLOC"
FILE_NAME = "loop_stats.jsonl"


class LoopStats:
    """on_tick(frame, vehicle, onboard) records each answered frame; a line every `every` s."""

    def __init__(self, path: Path, every: float, trace: bool = False, clock=time.perf_counter):
        self.path, self.every, self.trace, self.clock = Path(path), float(every), trace, clock
        self.wall = array("d")
        self.frame_t = array("d")
        self.window_start: float | None = None
        if trace and not tracemalloc.is_tracing():
            tracemalloc.start()

    def __call__(self, frame, vehicle, onboard) -> None:
        now = self.clock()
        self.wall.append(now)
        self.frame_t.append(frame.t)
        if self.window_start is None:
            self.window_start = now
        elif now - self.window_start >= self.every:
            self.write(vehicle)
            self.window_start = now

    def summary(self) -> dict:
        """The figures of the ticks recorded since the last line (module docstring)."""
        wall, sim = np.frombuffer(self.wall), np.frombuffer(self.frame_t)
        out = {"wall": time.time(), "ticks": int(wall.size)}
        if wall.size >= 2:
            dsim = np.diff(sim)
            jitter = np.abs(np.diff(wall) - dsim)
            period = float(np.median(dsim))
            worst = int(np.argmax(jitter))
            out.update(jitter_p50_us=float(np.percentile(jitter, 50) * 1e6),
                       jitter_max_at=time.time() - (self.clock() - wall[worst + 1]),  # epoch s of the worst tick
                       jitter_p99_us=float(np.percentile(jitter, 99) * 1e6),
                       jitter_max_us=float(jitter.max() * 1e6), period_us=period * 1e6,
                       missed=int(np.clip(np.rint(dsim / period) - 1, 0, None).sum()) if period > 0 else 0,
                       lag_max_us=float(np.ptp(wall - sim) * 1e6))
        out["rss_kb"] = rss_kb(os.getpid())
        if self.trace:
            current, peak = tracemalloc.get_traced_memory()
            out.update(traced_kb=current / 1024, traced_peak_kb=peak / 1024)
        return out

    def write(self, vehicle) -> None:
        line = self.summary()
        line.update(armed=bool(vehicle.armed), in_air=bool(vehicle.in_air))
        with self.path.open("a") as handle:
            handle.write(json.dumps(line) + "\n")
        last_wall, last_t = self.wall[-1], self.frame_t[-1]  # the next window's intervals start here
        self.wall, self.frame_t = array("d", [last_wall]), array("d", [last_t])


def rss_kb(pid: int) -> int | None:
    """VmRSS of process `pid` in kB (/proc/PID/status), None when it is gone or not Linux."""
    try:
        with open(f"/proc/{pid}/status") as handle:
            for line in handle:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def loop_stats_from_env(state_dir: Path, sysid: int, environ=os.environ) -> LoopStats | None:
    """The recorder the environment asks for (module docstring), or None; ValueError on a bad value."""
    every = environ.get(LOOP_STATS_ENV)
    if not every:
        return None
    try:
        seconds = float(every)
    except ValueError:
        raise ValueError(f"{LOOP_STATS_ENV}={every!r}: expected seconds between lines, e.g. 60") from None
    if not seconds > 0:
        raise ValueError(f"{LOOP_STATS_ENV}={every!r}: must be > 0 s")
    traced = environ.get(TRACEMALLOC_ENV, "").strip()
    try:
        trace = traced == "all" or sysid in {int(s) for s in traced.split(",") if s.strip()}
    except ValueError:
        raise ValueError(f"{TRACEMALLOC_ENV}={traced!r}: expected system ids like 1,3 or all") from None
    return LoopStats(Path(state_dir) / FILE_NAME, seconds, trace)
