"""The gesture law of §4.1 (companion/gesture.py): each coherent reading, and a test per literal
reading showing what it does wrong (docs/thesis.md S5 items 1, 2, 5, 6, 7)."""

import math

import pytest

from companion.armband import POSE_DOUBLE_TAP, POSE_REST, POSE_UNKNOWN, ArmbandSample
from companion.gesture import (SEQ_DONE, SEQ_FAILED, GestureLaw, GestureParams, GripDetector, Lock, arm_angles,
                               f_g1, rho_literal, shape)
from companion.quat import from_euler_zyx, heading

DEG = math.radians
P = GestureParams()
REST_EMG = (3, -2, 4, 1, -5, 2, 0, -1)
GRIP_EMG = (80, -75, 90, -60, 70, -85, 65, -95)


def sample(t, roll=0.0, pitch=0.0, yaw=0.0, pose=POSE_REST, emg=REST_EMG):
    return ArmbandSample(t, from_euler_zyx(DEG(roll), DEG(pitch), DEG(yaw)), emg=emg, pose=pose)


def unlocked_law(params=P, heading0=0.0):
    law = GestureLaw(params, heading0)
    law.update(sample(0.0))
    out = law.update(sample(0.02, pose=POSE_DOUBLE_TAP))
    assert out.unlocked and not out.locked
    law.update(sample(0.04))
    return law


# -- shaping (4.4)-(4.7), cut-off (4.14)-(4.16)

@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_sensitivity_is_cubic_and_saturates_at_the_limit_for_both_signs(sign):
    small = DEG(20.0) * sign
    assert shape(small, 0.8, P.theta_max, P.theta_lim) == pytest.approx(0.8 * small ** 3)
    for arm in (45.0, 55.0, 59.9):  # past the knee (39.5 deg), inside the cut-off: held at theta_max
        assert shape(DEG(arm) * sign, 0.8, P.theta_max, P.theta_lim) == pytest.approx(sign * P.theta_max)
    # lower sensitivity: the same arm angle asks for less (Fig. 4.2)
    assert abs(shape(small, 0.4, P.theta_max, P.theta_lim)) < abs(shape(small, 0.8, P.theta_max, P.theta_lim))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_drop_arm_cut_off_zeroes_the_reference_for_both_signs(sign):
    for arm in (61.0, 80.0, 90.0):
        assert shape(DEG(arm) * sign, 0.8, P.theta_max, P.theta_lim) == 0.0


def test_literal_one_sided_shaping_lets_negative_angles_escape_the_limits():
    """S5 item 2: as printed, every negative angle is in the first branch: a raised hand (-80 deg)
    asks for a 90 deg nose-up reference, never bounded nor cut off."""
    literal = shape(DEG(-80.0), 0.8, P.theta_max, P.theta_lim, literal=True)
    assert literal < -DEG(80.0)  # beyond -theta_max and past the cut-off: unbounded
    assert shape(DEG(-80.0), 0.8, P.theta_max, P.theta_lim) == 0.0  # the coherent reading cuts it off
    assert shape(DEG(80.0), 0.8, P.theta_max, P.theta_lim, literal=True) == 0.0  # positive side is fine


def test_literal_15_deg_cut_off_never_lets_the_reference_reach_theta_max():
    """S5 item 1: with theta_lim = 15 deg the cubic is cut before its knee (39.5 deg): the largest
    reference is S (15 deg)^3 = 0.8 deg, and past 15 deg the vehicle levels out, where the plots
    show the reference held at 15 deg."""
    lit = GestureParams(lim_literal=True)
    theta_lim, _ = lit.limits()
    peak = max(abs(shape(DEG(a), 0.8, lit.theta_max, theta_lim)) for a in range(0, 90))
    assert math.degrees(peak) < 1.0
    assert shape(DEG(30.0), 0.8, lit.theta_max, theta_lim) == 0.0
    assert shape(DEG(30.0), 0.8, P.theta_max, P.limits()[0]) == pytest.approx(P.theta_max * 0.8 * DEG(30) ** 3
                                                                             / P.theta_max)


def test_sensitivities_that_break_4_7_are_refused_with_the_reason():
    with pytest.raises(ValueError, match=r"GST_S_THETA = 0.2 breaks \(4.7\)"):
        GestureParams(s_theta=0.2)  # below theta_max = 0.2618 rad: the knee is past 1 rad
    with pytest.raises(ValueError, match=r"GST_S_PHI = 1 breaks \(4.7\)"):
        GestureParams(s_phi=1.0)


def test_arm_angles_are_relative_to_the_neutral_pose():
    q_m0 = from_euler_zyx(0.0, 0.0, DEG(90.0))  # the pilot faces west
    q = from_euler_zyx(DEG(5.0), DEG(30.0), DEG(120.0))
    angles = arm_angles(q_m0, q)
    assert [math.degrees(a) for a in angles] == pytest.approx([5.0, 30.0, 30.0])


# -- the lock (4.17)-(4.20)

def test_locked_band_gives_a_level_reference_and_holds_yaw():
    law = GestureLaw(P, heading=DEG(30.0))
    out = law.update(sample(0.0, roll=20.0, pitch=30.0, yaw=0.0))
    out = law.update(sample(0.02, roll=20.0, pitch=30.0, yaw=50.0))
    assert out.locked and out.theta_r == 0.0 and out.phi_r == 0.0
    assert out.psi_r == pytest.approx(DEG(30.0))  # the vehicle's heading, not the arm's


def test_double_tap_unlocks_and_the_arm_then_steers():
    law = unlocked_law()
    out = law.update(sample(0.06, roll=-30.0, pitch=25.0, yaw=40.0))
    assert out.theta_r == pytest.approx(0.8 * out.theta_m ** 3) and out.theta_r > 0.0
    assert out.phi_r < 0.0 and out.psi_r == pytest.approx(DEG(40.0), abs=DEG(0.5))


def test_band_off_locks_level_and_holds_the_last_reference_yaw():
    law = unlocked_law()
    law.update(sample(0.06, pitch=25.0, yaw=40.0))
    out = law.update(sample(0.08, pitch=-5.0, yaw=-90.0, pose=POSE_UNKNOWN))  # lying on a table
    assert out.locked and out.theta_r == 0.0 and out.phi_r == 0.0
    assert out.psi_r == pytest.approx(DEG(40.0), abs=DEG(0.5))
    out = law.update(sample(0.10, pitch=10.0, yaw=-80.0))  # worn again: still locked until a double tap
    assert out.locked and out.theta_r == 0.0


def test_data_loss_locks():
    law = unlocked_law()
    law.update(sample(0.06, pitch=25.0, yaw=40.0))
    out = law.lose()
    assert out.locked and out.theta_r == 0.0 and out.psi_r == pytest.approx(DEG(40.0), abs=DEG(0.5))
    assert law.update(sample(0.5, pitch=25.0)).locked


def test_literal_lock_is_inverted():
    """S5 item 6: as printed, l = 0 (reference zeroed) whenever the band is worn, and l = 1 (the
    band steers) only when it is off (pose 6): the vehicle follows a band lying on the table."""
    lock = Lock(literal=True)
    assert lock.update(POSE_REST) == 1 - 1  # worn: l = 0, never steers
    assert lock.update(POSE_DOUBLE_TAP) == 0  # the unlocking pose does not unlock
    assert lock.update(POSE_UNKNOWN) == 1  # taken off: active
    coherent = Lock()
    assert [coherent.update(p) for p in (POSE_REST, POSE_DOUBLE_TAP, POSE_REST, POSE_UNKNOWN, POSE_REST)] == \
        [0, 1, 1, 0, 0]


def test_literal_yaw_hold_keeps_following_the_arm():
    """S5 item 7: (4.20) as printed holds psi_M(t - 1), the arm's previous yaw: locked, the
    vehicle keeps turning with the arm one sample late instead of holding its heading."""
    for literal, expected in ((False, 40.0), (True, 100.0)):
        law = unlocked_law(GestureParams(yaw_literal=literal))
        law.update(sample(0.06, yaw=40.0))
        law.update(sample(0.08, yaw=40.0, pose=POSE_UNKNOWN))
        law.update(sample(0.10, yaw=100.0, pose=POSE_UNKNOWN))
        out = law.update(sample(0.12, yaw=160.0, pose=POSE_UNKNOWN))
        assert out.locked
        assert math.degrees(out.psi_r) == pytest.approx(expected, abs=0.5)


def test_yaw_is_continuous_through_full_turns():
    law = unlocked_law()
    previous = law.q_r
    for k in range(1, 721):  # two full turns, 1 deg a sample
        out = law.update(sample(0.04 + 0.02 * k, yaw=float(k)))
        assert sum(a * b for a, b in zip(out.q_r, previous)) > 0.999  # no sign jump
        previous = out.q_r
    assert math.degrees(out.psi_r) == pytest.approx(720.0, abs=0.5)
    assert heading(out.q_r) == pytest.approx(0.0, abs=1e-6)


# -- the custom pose (4.8)-(4.11)

def test_grip_triggers_after_d_of_c_samples_and_recaptures_neutral():
    grip = GripDetector(300.0, 20, 0.7)
    assert grip.update(REST_EMG) == -1 and grip.sigma == 18
    fired = [grip.update(GRIP_EMG) for _ in range(20)]
    assert fired.index(1) == 14  # the 15th grip sample: 15 > 0.7 * 20
    law = unlocked_law()
    for k in range(10):
        law.update(sample(0.06 + 0.02 * k, pitch=20.0, yaw=60.0))  # the pilot drifted
    out = None
    for k in range(20):
        out = law.update(sample(0.3 + 0.02 * k, pitch=20.0, yaw=60.0, emg=GRIP_EMG))
        if out.regripped:
            break
    assert out.regripped and out.theta_m == pytest.approx(0.0, abs=1e-9)
    out = law.update(sample(1.0, pitch=20.0, yaw=60.0))
    assert out.theta_r == pytest.approx(0.0, abs=1e-9)  # the new neutral: level
    assert math.degrees(out.psi_r) == pytest.approx(60.0, abs=0.5)  # the heading did not jump


# -- loop sequences (4.12), (4.13), Table 4.1

def fly_sequence(law, t0, pitches, dt=0.02):
    """Feed the pitch samples (deg) after a double tap at t0; the loops asked and the final state."""
    law.update(sample(t0, pose=POSE_DOUBLE_TAP))
    asked = 0
    t = t0
    for pitch in pitches:
        t += dt
        asked = asked or law.update(sample(t, pitch=pitch)).loops
    return asked, law.sequence.state


def excursions(*signs, hold=25, gap=10, amplitude=35.0):
    """Pitch samples: an excursion per sign (+1 = hand raised = negative pitch) with neutral gaps."""
    out = [0.0] * gap
    for s in signs:
        out += [-s * amplitude] * hold + [0.0] * gap
    return out + [0.0] * 10


def test_f_g1_up_is_the_hand_raised():
    assert f_g1(DEG(-30.0), DEG(20.0)) == 1 and f_g1(DEG(30.0), DEG(20.0)) == -1 and f_g1(0.1, DEG(20.0)) == 0


@pytest.mark.parametrize("signs,loops", [((), 1), ((1, -1, 1), 2), ((-1, 1, -1), 3)])
def test_table_4_1_sequences(signs, loops):
    law = unlocked_law()
    pitches = excursions(*signs) + [0.0] * 100  # long enough for L_t1 to pass when nothing is done
    assert fly_sequence(law, 0.1, pitches) == (loops, SEQ_DONE)


@pytest.mark.parametrize("signs", [(1, -1), (1, 1, 1), (1, -1, 1, -1), (-1, 1)])
def test_failed_or_ambiguous_sequence_asks_for_nothing(signs):
    law = unlocked_law()
    assert fly_sequence(law, 0.1, excursions(*signs) + [0.0] * 200) == (0, SEQ_FAILED)


def test_sequence_too_slow_fails():
    law = unlocked_law()
    slow = excursions(1, -1, 1, hold=70, gap=20)  # 3 x 1.4 s: past L_t1 + L_t2 = 3.5 s
    assert fly_sequence(law, 0.1, slow + [0.0] * 50) == (0, SEQ_FAILED)


def test_literal_rho_never_reaches_two_or_three_loops():
    """S5 item 5: (4.13) read as coherently as it can be gives rho = +-1 for the two gestures, not
    Table 4.1's +-2, and "otherwise" is one loop: the literal classifier always flies one loop."""
    assert rho_literal([1, -1, 1]) == 1 and rho_literal([-1, 1, -1]) == -1 and rho_literal([]) == 0
    for signs in ((1, -1, 1), (-1, 1, -1), (1, -1)):
        law = unlocked_law(GestureParams(seq_literal=True))
        assert fly_sequence(law, 0.1, excursions(*signs) + [0.0] * 200) == (1, SEQ_DONE)


def test_double_tap_while_locked_unlocks_without_asking_for_loops():
    law = GestureLaw(P)
    law.update(sample(0.0))
    asked, _ = fly_sequence(law, 0.02, [0.0] * 200)
    assert asked == 0 and not law.out.locked
