"""The §4.3 switching law (companion/control/toss.py), piece by piece: Remark 4.1, the recovery
reference and its guards, the gate orientations, and what each literal reading does wrong."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from companion.control.base import VehicleState  # noqa: E402
from companion.control.toss import (G, PARAMS, ThesisToss, authority_scale, blend, recovery_reference, stabilised_gate,  # noqa: E402
                                    user_reference)
from companion.quat import conj, from_axis_angle, from_euler_zyx, mul, normalize, rotate  # noqa: E402
from conftest import model  # noqa: E402

DT = 0.004
HELD = (0.0, 0.0, G)  # specific force held level and still
FREE = (0.0, 0.0, 0.0)


def angle_between(a, b) -> float:
    """Rotation angle between two attitudes, either sign."""
    d = mul(conj(a), b)
    return 2.0 * math.atan2(math.sqrt(d[1] ** 2 + d[2] ** 2 + d[3] ** 2), abs(d[0]))


def some_attitudes(n=40):
    import random
    rng = random.Random(4)
    return [normalize(tuple(rng.gauss(0.0, 1.0) for _ in range(4))) for _ in range(n)]


def test_remark_4_1_the_blend_gives_q_r_at_gamma_0_and_q_j_at_1():
    for q_r, q_j in zip(some_attitudes(), reversed(some_attitudes())):
        assert blend(q_r, q_j, 0.0) == pytest.approx(q_r, abs=1e-12)  # (4.45)
        assert blend(q_r, q_j, 1.0) == pytest.approx(q_j, abs=1e-12)  # (4.46)
        mid = blend(q_r, q_j, 0.5)
        assert angle_between(mid, q_r) > 1e-3 or angle_between(q_r, q_j) < 1e-3  # in between, not a jump


def test_the_recovery_reference_is_the_shortest_turn_to_upright():
    for q in some_attitudes():
        q_r, q_b = recovery_reference(q)
        assert rotate(q_r, (0.0, 0.0, 1.0)) == pytest.approx((0.0, 0.0, 1.0), abs=1e-9)  # body z up
        tilt = math.acos(max(-1.0, min(1.0, rotate(q, (0.0, 0.0, 1.0))[2])))
        assert angle_between(q_r, q) == pytest.approx(tilt, abs=1e-9)  # no more turning than the tilt
        assert q_b[0] >= 0.0 and q_b[3] == 0.0  # a body-frame tilt, no yaw


def test_the_recovery_reference_guards_upright_and_upside_down():
    level = from_euler_zyx(0.0, 0.0, 0.7)
    q_r, q_b = recovery_reference(level)
    assert q_b == (1.0, 0.0, 0.0, 0.0) and q_r == pytest.approx(level)
    flipped = from_euler_zyx(math.pi, 0.0, 0.7)  # upside down: n_z^B x n_z = 0, no axis in (4.39)
    q_r, q_b = recovery_reference(flipped)
    assert q_b == (0.0, 1.0, 0.0, 0.0)  # a half turn about the body x axis
    assert rotate(q_r, (0.0, 0.0, 1.0)) == pytest.approx((0.0, 0.0, 1.0), abs=1e-12)
    assert all(math.isfinite(c) for c in q_r)


def test_the_double_cover_rule_keeps_the_user_reference_within_half_a_turn():
    q = from_euler_zyx(0.2, -0.1, 3.0)
    q_usr = from_euler_zyx(0.0, 0.0, -2.9)  # 0.38 rad of heading away, either way round
    for rep in (q_usr, tuple(-c for c in q_usr)):
        q_j = user_reference(rep, q)
        d = mul(conj(q_j), q)
        assert d[0] >= 0.0  # |2 ln(q_j* q)| <= pi: the short way
        assert angle_between(q_j, q_usr) < 1e-12  # the same attitude as the user's
    # sign(0) = +1: exactly half a turn away keeps q_usr as given
    half = mul(q_usr, from_axis_angle((0.0, 0.0, 1.0), math.pi))
    assert user_reference(q_usr, half) == q_usr


def test_the_literal_double_cover_rule_tilts_the_user_reference():
    """(4.41) with the vector inside sign(): sign() of the quaternion pi - 2 ln q_je turns q_usr away."""
    q = from_euler_zyx(0.5, 0.0, 0.0)  # 0.5 rad of roll
    level = (1.0, 0.0, 0.0, 0.0)
    assert user_reference(level, q) == level  # [P]: the user's level attitude
    q_j = user_reference(level, q, literal=True)
    assert angle_between(q_j, level) == pytest.approx(2.0 * math.atan(0.5 / math.pi), abs=1e-9)  # 18 deg off


def test_the_gates_open_when_stabilised_and_the_printed_ones_the_other_way():
    a = math.pi / 4
    assert stabilised_gate(0.05, a, 10.0) > 0.99 and stabilised_gate(2.5, a, 10.0) < 1e-6  # [P] (4.53)
    assert stabilised_gate(0.05, a, 10.0, literal=True) < 0.01  # as printed: closed when recovered
    assert stabilised_gate(2.5, a, 10.0, literal=True) > 0.999  # ... and open while tumbling


class Toss:
    """A ThesisToss on the AR.Drone 2 fed a sequence of (accel, state) ticks."""

    def __init__(self, **params):
        self.law = ThesisToss(model("ardrone2"), params)
        self.law.start(0.0)
        self.t = 0.0

    def feed(self, seconds, accel, q=(1.0, 0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0), z=1.5, vz=0.0, z_usr=1.5):
        step = None
        for _ in range(int(round(seconds / DT))):
            self.t += DT
            step = self.law.update(self.t, DT, accel, VehicleState((0.0, 0.0, z), (0.0, 0.0, vz), q, w), z_usr)
        return step


PUSH = (0.0, 0.0, 3.0 * G)
TUMBLE = (8.0, 8.0, 0.0)  # rad/s, 16 rad/s = 650 deg/s
TILTED = from_euler_zyx(2.5, 0.3, 0.0)


def throw(toss: Toss):
    """Held 1 s, pushed 0.15 s at 3 g, then tumbling in free fall for 0.3 s."""
    held = toss.feed(1.0, HELD)
    pushed = toss.feed(0.15, PUSH)
    falling = toss.feed(0.3, FREE, q=TILTED, w=TUMBLE)
    return held, pushed, falling


def test_gamma_mu_stays_off_in_the_hand_and_turns_on_with_the_push():
    toss = Toss()
    held, pushed, falling = throw(toss)
    assert held.gate < 1e-6 and held.values["launched"] == 0.0  # (4.57): ~0 before t_l
    assert pushed.gate > 0.95  # -> 1 once pushed harder than 2 g
    assert falling.values["ga"] < 0.01  # free fall: the attitude term is off (4.48)


def test_gamma_r_waits_through_the_tumble_and_hands_over_once_upright_and_slow():
    toss = Toss()
    *_, falling = throw(toss)
    assert falling.values["gr"] < 1e-3 and not falling.recovered  # (4.53): ~0 while tumbling
    upright = toss.feed(0.5, HELD, q=from_euler_zyx(0.05, 0.0, 1.0), w=(0.1, 0.0, 0.0))
    assert upright.values["gr"] > 0.95 and upright.recovered and upright.upright  # -> 1 after t_h


def test_literal_gates_hand_over_while_tumbling():
    toss = Toss(TH_GATE_LIT=1)
    *_, falling = throw(toss)
    assert falling.values["gr"] > 0.9  # gamma_R -> 1 in the tumble: the user reference flies it upside down
    q_j = user_reference((1.0, 0.0, 0.0, 0.0), TILTED)
    assert angle_between(falling.q_d, q_j) < 0.2  # q_d is (nearly) the user's, not the recovery's
    upright = toss.feed(2.0, HELD, q=from_euler_zyx(0.05, 0.0, 1.0), w=(0.1, 0.0, 0.0))
    assert upright.values["gth"] < 0.01 and upright.values["gw"] < 0.01  # and shut once really recovered


def test_the_ungated_integral_makes_gamma_r_about_1_before_the_launch():
    held = Toss(TH_GR_LIT=1).feed(1.0, HELD)
    assert held.values["gr"] > 0.99 and held.recovered  # "recovered" while still in the hand
    assert Toss().feed(1.0, HELD).values["gr"] == 0.0  # [P]: nothing before the launch


def test_literal_t_z0_spends_the_descent_ramp_in_the_hand():
    """Held at 1.5 m, aimed at z_usr = 1.0: (4.59) as printed starts the ramp at t_0, in the hand."""
    literal, coherent = Toss(TH_TZ0_LIT=1), Toss()
    for toss in (literal, coherent):
        toss.feed(2.0, HELD, z_usr=1.0)
        toss.feed(0.15, PUSH, z_usr=1.0)
    t_release = literal.t
    lit = literal.feed(0.1, FREE, z=2.5, vz=2.0, z_usr=1.0)
    coh = coherent.feed(0.1, FREE, z=2.5, vz=2.0, z_usr=1.0)
    assert literal.law.t_z0 == pytest.approx(DT)  # t_0: the first tick, held
    assert lit.values["z_d"] == 1.0  # ramp already spent: it dives for z_usr from the top of the throw
    assert coherent.law.t_z0 == pytest.approx(t_release + DT)  # [P]: the free fall after the push
    assert coherent.law.z0 == 2.5 and coh.values["z_d"] == pytest.approx(2.5 - 0.5 * (0.1 - DT), abs=1e-9)


def test_the_thrust_floor_while_upside_down_lets_the_attitude_term_engage():
    law = ThesisToss(model("ardrone2"), {})
    m = law.model.mass
    assert law.f_min / m > law.p["TH_ALPHA_A"] + 0.3  # |a| = F_min/m in the air: gamma_a ~ 1
    law.start(0.0)
    flipped = VehicleState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), from_euler_zyx(math.pi - 0.1, 0.0, 0.0))
    step = law.update(0.004, DT, (0.0, 0.0, law.f_min / m), flipped, 2.0)
    assert step.thrust == law.f_min  # (4.63): cos <= 0
    assert step.values["ga"] > 0.95 and abs(step.torque[0]) > 0.1  # turning over, not just damping


def test_the_attitude_term_engages_while_the_rotors_spin_up_and_the_printed_gate_waits():
    """A quarter g of rotor thrust felt, upside down: TH_ALPHA_AT (2 m/s^2) already turns the body over,
    the printed gate (alpha_a = g/2, TH_ALPHA_AT < 0) only damps the rate; the stages' gamma_a is alpha_a's."""
    flipped = VehicleState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), from_euler_zyx(math.pi - 0.3, 0.0, 0.0))
    spinning_up = (0.0, 0.0, 0.25 * G)
    steps = {}
    for alpha_at in (2.0, -1.0):
        law = ThesisToss(model("ardrone2"), {"TH_ALPHA_AT": alpha_at, "TH_LAG": 0.0})
        law.start(0.0)
        steps[alpha_at] = law.update(0.004, DT, spinning_up, flipped, 2.0)
    addition, printed = steps[2.0], steps[-1.0]
    assert addition.values["gat"] > 0.9 and abs(addition.torque[0]) > 0.3  # turning over at (nearly) A_r
    assert printed.values["gat"] < 0.01 and abs(printed.torque[0]) < 0.01  # at rest, only damping: ~0
    assert addition.values["ga"] == printed.values["ga"] < 0.01  # the stages still see a free fall


def test_gains_scale_with_the_airframe():
    small, ar = ThesisToss(model("crazyflie"), {}), ThesisToss(model("ardrone2"), {})
    j_ratio = small.model.inertia[0] / ar.model.inertia[0]
    assert small.kd1[0] == pytest.approx(ar.kd1[0] * j_ratio)
    assert small.ramp[0] == pytest.approx(ar.ramp[0] * j_ratio * authority_scale(small.model, True))
    assert small.kpz == pytest.approx(ar.kpz * small.model.mass / ar.model.mass)
    assert small.kp == ar.kp  # inside Gamma: not scaled
    assert ar.kd1 == (0.065,) * 3 and ar.kpz == pytest.approx(0.6 * 6.2)  # Table 4.4 on the AR.Drone 2 itself
    # the addition TH_LAG by the motor time constant: the x500's rotors answer in 0.019 s, the AR.Drone's in 0.04
    x500 = ThesisToss(model("px4_x500"), {})
    assert ar.lag == 0.2 and x500.lag == pytest.approx(0.2 * 0.01875 / 0.04)
    assert ThesisToss(model("px4_x500"), {"TH_SCALE": 0}).lag == 0.2


def test_a_stronger_airframe_turns_faster_as_far_as_its_motors_answer():
    """A_r's addition to the rule: times the tilt acceleration over the AR.Drone's, capped by (0.04 s/tau_m)^2."""
    ar, x500, cf = (ThesisToss(model(a), {}) for a in ("ardrone2", "px4_x500", "crazyflie"))
    j = x500.model.inertia[0] / ar.model.inertia[0]
    assert ar.ramp[0] == 0.5  # the AR.Drone 2 itself: TH_RAMP
    assert x500.ramp[0] == pytest.approx(0.5 * j * 124.5 / 60.3, rel=1e-3)  # ~2x the AR.Drone's tilt acceleration
    j = cf.model.inertia[0] / ar.model.inertia[0]
    assert cf.ramp[0] == pytest.approx(0.5 * j * (0.04 / 0.03) ** 2)  # 10x the AR.Drone's, but slower motors: capped
    assert ThesisToss(model("thesis_quad"), {}).ramp[0] == pytest.approx(
        0.5 * model("thesis_quad").inertia[0] / ar.model.inertia[0])  # weaker: never less than the J rule
    assert ThesisToss(model("px4_x500"), {"TH_SCALE": 0}).ramp[0] == 0.5


def test_every_parameter_has_a_unit_or_is_a_switch_and_table_4_4_is_cited():
    table = {p.name for p in PARAMS if p.thesis.startswith("Table 4.4")}
    assert {"TH_ALPHA_A", "TH_BETA_A", "TH_ALPHA_TH", "TH_BETA_TH", "TH_ALPHA_W", "TH_BETA_W", "TH_ALPHA_MU",
            "TH_BETA_MU", "TH_ZETA_MU", "TH_BETA_R", "TH_KPZ", "TH_KDZ", "TH_KP_X", "TH_KD1_X", "TH_KD2_X"} <= table
    for p in PARAMS:
        assert p.unit or p.integer or p.name == "TH_GR_DONE", p.name
