"""The THROW mode's launch detector (companion/launch_detector.py) on synthetic accelerometer
sequences: a push and a release launch, a long drop launches; carrying, setting down, a short
drop and shaking never do."""

from __future__ import annotations

import math

import pytest

from companion.control.toss import G, PARAMS as LAW_PARAMS
from companion.launch_detector import PARAMS, LaunchDetector
from companion.params import ParamSet

DT = 0.004


def detector(**values):
    d = LaunchDetector(ParamSet(LAW_PARAMS + PARAMS, values))
    d.start(0.0)
    return d


def run(d, samples):
    """Feed (t, accel) samples; the time of the launch or None."""
    for t, a in samples:
        if d.update(t, DT, a):
            return t
    return None


def timeline(*pieces):
    """Concatenate (seconds, f(tau) -> specific force, body) pieces into (t, accel) samples."""
    t, out = 0.0, []
    for seconds, f in pieces:
        for k in range(int(round(seconds / DT))):
            t += DT
            out.append((t, f(k * DT)))
    return out


def held(tau):
    return (0.0, 0.0, G)


def free(tau):
    return (0.02, -0.01, 0.03)  # drag and noise: near zero


def push(peak_g, duration):
    def f(tau):  # a raised-cosine bump from g to peak_g g and back
        return (0.0, 0.0, G * (1.0 + (peak_g - 1.0) * 0.5 * (1.0 - math.cos(2.0 * math.pi * tau / duration))))
    return duration, f


def test_a_push_and_a_release_launch_the_motors_after_the_release_time():
    d = detector()
    samples = timeline((1.0, held), push(3.0, 0.2), (1.0, free))
    released = 1.2
    t = run(d, samples)
    assert d.kind == "throw" and d.pushed_at is not None and d.pushed_at < released
    assert t == pytest.approx(released + d.params["TH_REL_TIME"], abs=2 * DT)
    assert d.fall_started == pytest.approx(released, abs=2 * DT)


def test_a_long_drop_launches_and_a_short_one_does_not():
    drop_time = math.sqrt(2.0 * 0.5 / G)  # TH_DROP_H = 0.5 m
    d = detector()
    assert run(d, timeline((1.0, held), (drop_time + 0.05, free), (1.0, held))) == pytest.approx(
        1.0 + drop_time, abs=2 * DT)
    assert d.kind == "drop"
    short = math.sqrt(2.0 * 0.4 / G)  # 40 cm: lands before the drop time, then rests
    impact = (0.02, lambda tau: (0.0, 0.0, 15.0 * G))  # the landing's spike
    assert run(detector(), timeline((1.0, held), (short, free), impact, (1.0, held))) is None


def test_carrying_at_walking_pace_never_launches():
    def walk(tau):  # 1.8 steps/s: a 0.3 g bob, a sway, a little rock
        bob = 0.3 * G * math.sin(2.0 * math.pi * 1.8 * tau)
        sway = 0.1 * G * math.sin(2.0 * math.pi * 0.9 * tau)
        return (0.05 * G * math.sin(2.0 * math.pi * 0.9 * tau), sway, G + bob)
    assert run(detector(), timeline((1.0, held), (20.0, walk), (1.0, held))) is None


def test_setting_down_on_a_table_never_launches():
    lowered = (0.8, lambda tau: (0.0, 0.0, G * (1.0 + 0.15 * math.sin(math.pi * tau / 0.8))))
    let_go = (math.sqrt(2.0 * 0.05 / G), free)  # let go 5 cm above the table
    bump = (0.02, lambda tau: (0.0, 0.0, 6.0 * G))
    assert run(detector(), timeline((1.0, held), lowered, let_go, bump, (2.0, held))) is None


@pytest.mark.parametrize("hz", [2.0, 3.0, 5.0])
@pytest.mark.parametrize("peak_g", [3.0, 4.0])
def test_shaking_in_the_hand_never_launches(hz, peak_g):
    def shake(tau):  # vertical: g + A sin, peaks of peak_g; the dips pass through free fall
        return (0.0, 0.0, G + (peak_g - 1.0) * G * math.sin(2.0 * math.pi * hz * tau))
    d = detector()
    assert run(d, timeline((1.0, held), (5.0, shake), (1.0, held))) is None
    assert d.pushed_at is None  # the pushes were forgotten once the shake stopped...
    late = timeline((1.0, held), (5.0, shake), (1.0, held), (0.06, free), (1.0, held))
    assert run(detector(), late) is None  # ... so a short slip later does not count as a release


def test_a_push_without_a_release_in_time_is_forgotten():
    d = detector()
    samples = timeline((1.0, held), push(3.0, 0.2), (1.0, held), (0.3, free))  # a 0.3 s fall 1 s later
    assert run(d, samples) is None  # shorter than a 0.5 m drop, and the push is too old
