"""missions/gesture_metrics.py on attitudes whose answer is known: loops about the pitch axis at any
heading and either way, turns that are not loops (yaw spins, roll loops, half loops), the height
lost, and the heading steps of a smooth yaw turn against a jumping one."""

import math

import numpy as np
import pytest

from companion.quat import from_axis_angle, mul
from companion.reference import yaw_quaternion
from missions.gesture_metrics import altitude_loss, count_loops, heading_jumps, pitch_angles


def pitched(angles, heading=0.0, roll=0.0):
    """q = q_z(heading) (x) q_y(theta) (x) q_x(roll) for each theta (rad)."""
    q_z, q_x = yaw_quaternion(heading), from_axis_angle((1.0, 0.0, 0.0), roll)
    return np.array([mul(mul(q_z, from_axis_angle((0.0, 1.0, 0.0), a)), q_x) for a in angles])


@pytest.mark.parametrize("loops", [0, 1, 2, 3])
@pytest.mark.parametrize("heading", [0.0, 1.2, -2.9])
@pytest.mark.parametrize("sign", [1, -1])
def test_full_turns_about_the_pitch_axis_are_counted_at_any_heading_either_way(loops, heading, sign):
    theta = np.linspace(0.0, sign * 2 * math.pi * loops, 400 * max(loops, 1))
    q = pitched(theta, heading)
    assert count_loops(q) == loops
    assert count_loops(-q) == loops  # the sign of q (double cover) does not matter
    flipped = q * np.where(np.arange(len(q)) % 7 == 0, -1.0, 1.0)[:, None]  # sign jumps in the data
    assert count_loops(flipped) == loops
    if loops:  # nose down (positive pitch about body y) reads as a falling angle
        assert np.sign(pitch_angles(q)[-1]) == -sign


def test_not_loops():
    s = np.linspace(0.0, 1.0, 500)
    assert count_loops(pitched(math.radians(200) * np.sin(math.pi * s))) == 0  # up to 200 deg and back
    assert count_loops(pitched(np.linspace(0.0, math.radians(330), 300))) == 0  # 30 deg short of a loop
    assert count_loops(pitched(np.linspace(0.0, math.radians(345), 300))) == 1  # a loop finished late counts
    yaw_spin = np.array([yaw_quaternion(a) for a in np.linspace(0.0, 6 * math.pi, 600)])
    assert count_loops(yaw_spin) == 0
    roll_loop = np.array([from_axis_angle((1.0, 0.0, 0.0), a) for a in np.linspace(0.0, 2 * math.pi, 600)])
    assert count_loops(roll_loop) == 0
    assert count_loops(np.tile([1.0, 0.0, 0.0, 0.0], (10, 1))) == 0
    assert count_loops(np.full((5, 4), np.nan)) == 0  # motors-off ticks log NaN
    # rolled 30 deg while looping: still the pitch axis' loop
    assert count_loops(pitched(np.linspace(0.0, 4 * math.pi, 800), 0.4, math.radians(30))) == 2
    with pytest.raises(ValueError, match="N x 4"):
        count_loops(np.zeros((3, 3)))


def test_altitude_loss_is_the_height_below_the_start_inside_the_window():
    t = np.linspace(0.0, 10.0, 1001)
    z = 3.0 + 2.0 * np.sin(t) - 0.1 * t  # climbs first, then dips below 3 m
    log = {"t": t, "p_z": z}
    window = (t >= 2.0) & (t <= 8.0)
    assert altitude_loss(log, 2.0, 8.0) == pytest.approx(z[window][0] - z[window].min())
    assert altitude_loss(log, 0.0, 1.0) == 0.0  # only climbing: nothing lost
    with pytest.raises(ValueError, match="no samples"):
        altitude_loss(log, 20.0, 30.0)


def test_heading_jumps_small_for_a_smooth_turn_and_near_pi_for_a_jump():
    smooth = np.array([yaw_quaternion(a) for a in np.linspace(0.0, 4 * math.pi, 2000)])
    assert heading_jumps(smooth) < 0.01
    assert heading_jumps(-smooth) < 0.01
    jumped = smooth.copy()
    jumped[1000:] = [yaw_quaternion(a + math.pi) for a in np.linspace(2 * math.pi, 4 * math.pi, 1000)]
    assert heading_jumps(jumped) > 3.0
    assert heading_jumps(smooth[:1]) == 0.0
