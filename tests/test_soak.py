"""The pieces of bench/soak.py's figures: the companion's loop recorder (companion/loop_stats.py),
its environment switch, the memory slope and the mission compare.  The soak itself (2 vehicles,
the three ground stations, real time) runs reduced in tests/test_doc_commands.py (BENCH), where
its checks (vehicles in the air, missions equal, rates, loop lines) set its exit status."""

import dataclasses
import json
import math
import subprocess
import sys
import tracemalloc
from pathlib import Path
from types import SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import soak  # noqa: E402  (bench/soak.py)

from companion.loop_stats import FILE_NAME, LoopStats, loop_stats_from_env  # noqa: E402


class SteppedClock:
    """A wall clock the test sets."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_loop_stats_measure_jitter_against_the_frame_clock_and_count_missed_frames(tmp_path):
    clock = SteppedClock()
    stats = LoopStats(tmp_path / FILE_NAME, every=1.0, clock=clock)
    vehicle = SimpleNamespace(armed=True, in_air=True)
    period = 0.004
    frame_t = 0.0
    for k in range(300):  # 250 Hz: every 10th interval 300 µs late; frame 100 never arrives
        frame_t += period if k != 100 else 2 * period
        clock.now = frame_t + (300e-6 if k % 10 == 0 else 0.0)
        stats(SimpleNamespace(t=frame_t), vehicle, None)
    lines = [json.loads(x) for x in (tmp_path / FILE_NAME).read_text().splitlines()]
    assert len(lines) == 1  # one window of 1 s so far
    line = lines[0]
    assert line["ticks"] >= 250 and line["missed"] == 1  # the gap is a missed frame, not jitter
    assert line["jitter_p50_us"] == pytest.approx(0.0, abs=1e-3)
    assert line["jitter_max_us"] == pytest.approx(300.0, rel=1e-6)  # late, then back on time: 300 µs each way
    assert line["armed"] and line["in_air"] and line["rss_kb"] > 0 and "traced_kb" not in line
    assert line["lag_max_us"] == pytest.approx(300.0, rel=1e-6)  # never further behind than the late ticks


def test_loop_stats_see_a_backlog_that_jitter_does_not(tmp_path):
    """A loop 100 ms behind that answers its queued frames back to back at the frame rate: the
    intervals look regular, the lag does not (what the soak's traced vehicle flew on)."""
    clock = SteppedClock()
    stats = LoopStats(tmp_path / FILE_NAME, every=10.0, clock=clock)
    for k in range(100):
        clock.now = k * 0.004 + min(k, 25) * 0.004  # falls behind by one frame per tick for 25 ticks, stays there
        stats(SimpleNamespace(t=k * 0.004), None, None)
    summary = stats.summary()
    assert summary["jitter_p50_us"] == pytest.approx(0.0, abs=1e-3) and summary["missed"] == 0
    assert summary["lag_max_us"] == pytest.approx(100e3, rel=1e-6)


def test_traced_companions_report_their_traced_memory(tmp_path):
    was_tracing = tracemalloc.is_tracing()
    stats = loop_stats_from_env(tmp_path, 3, {"QUATSTACK_LOOP_STATS": "60", "QUATSTACK_TRACEMALLOC": "1,3"})
    try:
        assert stats.trace and tracemalloc.is_tracing()
        stats(SimpleNamespace(t=0.0), None, None)
        stats(SimpleNamespace(t=0.004), None, None)
        summary = stats.summary()
        assert summary["traced_kb"] > 0 and summary["traced_peak_kb"] >= summary["traced_kb"]
    finally:
        if not was_tracing:
            tracemalloc.stop()
    untraced = loop_stats_from_env(tmp_path, 2, {"QUATSTACK_LOOP_STATS": "60", "QUATSTACK_TRACEMALLOC": "1,3"})
    assert not untraced.trace
    assert loop_stats_from_env(tmp_path, 1, {}) is None  # off unless asked


@pytest.mark.parametrize("env, message", [
    ({"QUATSTACK_LOOP_STATS": "soon"}, "QUATSTACK_LOOP_STATS='soon': expected seconds between lines"),
    ({"QUATSTACK_LOOP_STATS": "-1"}, "QUATSTACK_LOOP_STATS='-1': must be > 0 s"),
    ({"QUATSTACK_LOOP_STATS": "60", "QUATSTACK_TRACEMALLOC": "one"}, "QUATSTACK_TRACEMALLOC='one': expected system ids"),
])
def test_bad_settings_are_one_line_errors(tmp_path, env, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        loop_stats_from_env(tmp_path, 1, env)


def test_the_companion_refuses_a_bad_setting_in_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "missions.cli", "companion", "--state-dir", str(tmp_path),
                           "--fc", "tcp:127.0.0.1:9"], cwd=ROOT, capture_output=True, text=True, timeout=60,
                          env={"PATH": "/usr/bin:/bin", "QUATSTACK_LOOP_STATS": "soon", "MAVLINK20": "1"})
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "quatstack companion: error: QUATSTACK_LOOP_STATS='soon': expected seconds between lines, e.g. 60"]


def test_the_memory_slope_leaves_out_the_start_up_sample():
    minutes = [0.0, 1.0, 2.0, 3.0, 4.0]
    rss = [50_000, 90_000, 90_120, 90_240, 90_360]  # start-up, then 120 kB per minute
    assert soak.slope_per_minute(minutes, rss) == pytest.approx(120.0)
    assert soak.slope_per_minute(minutes[:2], rss[:2]) is None  # one sample after start-up: no slope
    assert soak.slope_per_minute(minutes, [None, 10, None, 30, 40]) == pytest.approx(10.0)


def test_the_mission_compare_sees_a_lost_or_changed_item():
    import random
    items = soak.mission_items(random.Random(1), (47.39, 8.54))
    assert 5 <= len(items) <= 20
    wire = [soak.PlanItem.from_wire(SimpleNamespace(**i.to_wire())) for i in items]
    assert soak.same_items(items, wire)  # what a download gives back
    assert not soak.same_items(items, wire[:-1])
    changed = [*wire[:2], dataclasses.replace(wire[2], z=wire[2].z + 0.5), *wire[3:]]
    assert not soak.same_items(items, changed)
    assert math.isnan(items[0].param4) and soak.same_items(items[:1], wire[:1])  # NaN travels as NaN
