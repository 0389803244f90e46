"""The ArduCopter-THROW-like baseline (companion/control/throw_baseline.py): its throw detector on
synthetic accelerometer and estimate sequences, its stages in ArduCopter's order, the uprighting
and height-hold outputs, and closed-loop tosses on the built-in physics (AR.Drone 2 airframe)."""

import math

import pytest

from companion.control.base import VehicleState
from companion.control.common import G
from companion.control.throw_baseline import PARAMS, Stage, ThrowBaseline
from companion.control.throw_step import gated_commands
from companion.mixer import Mixer
from companion.params import ParamError, ParamSet
from companion.quat import conj, from_axis_angle, mul, rotation_vector
from conftest import model
from sitl.airframe import load_airframe
from sitl.body import RigidState
from sitl.quadrotor import Quadrotor

DT = 0.004  # the attitude tick (250 Hz, the scenarios' control rate)
LEVEL = (1.0, 0.0, 0.0, 0.0)
AT_REST = (0.0, 0.0, G)  # what the accelerometer reads held level and still
FREE = (0.0, 0.0, 0.0)  # what it reads in free fall


def tilted(deg, axis=(1.0, 0.0, 0.0)):
    return from_axis_angle(axis, math.radians(deg))


def baseline(airframe="ardrone2", **params):
    law = ThrowBaseline(model(airframe), params)
    law.start(0.0)
    return law


def run(law, samples, t0=0.0, z_usr=2.0):
    """Feed (accel, state) samples one tick apart from t0; the steps and the stages seen."""
    steps, stages = [], []
    for i, (accel, state) in enumerate(samples):
        steps.append(law.update(t0 + i * DT, DT, accel, state, z_usr, None))
        stages.append(law.stage)
    return steps, stages


def ballistic(vz0, seconds, z0=1.5, q=LEVEL, v_xy=(0.0, 0.0), reading=FREE, a_up=-G):
    """Flight from release: the estimate along v_z = vz0 + a_up t (free fall: -g), the accelerometer
    reading `reading` (body frame; zero in free fall)."""
    n = round(seconds / DT)
    return [(reading, VehicleState((v_xy[0] * i * DT, v_xy[1] * i * DT, z0 + vz0 * i * DT + 0.5 * a_up * (i * DT) ** 2),
                                   (v_xy[0], v_xy[1], vz0 + a_up * i * DT), q, (0.0, 0.0, 0.0)))
            for i in range(n)]


def still(seconds, p=(0.0, 0.0, 1.5), q=LEVEL, accel=AT_REST):
    return [(accel, VehicleState(p, (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0)))] * round(seconds / DT)


def first(stages, stage):
    return stages.index(stage) if stage in stages else None


# ------------------------------------------------------------------ detection

def test_held_still_is_never_a_throw():
    law = baseline()
    steps, stages = run(law, still(3.0))
    assert set(stages[1:]) == {Stage.DETECTING}
    assert all(s.gate == 0.0 and s.thrust == 0.0 for s in steps)  # THROW_MOT_START = 0: motors stopped


def test_rising_free_fall_is_a_throw_once_it_has_lost_2_5_m_s():
    law = baseline()
    steps, stages = run(law, still(0.5) + ballistic(3.0, 1.0))
    release = round(0.5 / DT)
    detected = first(stages, Stage.WAIT_THROTTLE_UNLIMITED)
    assert detected is not None
    # the first possible-throw tick stamps v_z = 3 m/s; confirmed once v_z < 0.5 m/s: 2.5/g = 0.255 s
    assert (detected - release) * DT == pytest.approx(2.5 / G, abs=1.5 * DT)
    assert steps[detected].values["throw_stamp"] == pytest.approx(release * DT)


def test_falling_without_upward_speed_is_not_an_upward_throw_but_is_a_drop():
    drop = ballistic(0.0, 1.0, z0=10.0)
    _, stages = run(baseline(), drop)
    assert Stage.WAIT_THROTTLE_UNLIMITED not in stages  # THROW_TYPE 0 needs v_z > +0.5 m/s
    _, stages = run(baseline(TB_TYPE=1), drop)
    detected = first(stages, Stage.WAIT_THROTTLE_UNLIMITED)
    assert detected is not None  # THROW_TYPE 1 (drop): v_z < -0.5 m/s stamps, 2.5 m/s more confirms
    assert detected * DT == pytest.approx((0.5 + 2.5) / G, abs=1.5 * DT)


def test_the_push_is_not_the_release():
    """An arm's push (3 g of specific force, the body speeding up to 4 m/s) is no throw: the
    accelerometer magnitude is above 1 g.  The release is, 2.5 m/s of speed loss later."""
    push = [((0.0, 0.0, 3.0 * G), VehicleState((0.0, 0.0, 1.0), (0.0, 0.0, 2.0 * G * i * DT), LEVEL, (0.0, 0.0, 0.0)))
            for i in range(round(0.2 / DT))]
    _, stages = run(baseline(), still(0.5) + push + ballistic(push[-1][1].v[2], 0.6))
    release = round(0.7 / DT)
    assert Stage.WAIT_THROTTLE_UNLIMITED not in stages[:release]
    assert (first(stages, Stage.WAIT_THROTTLE_UNLIMITED) - release) * DT == pytest.approx(2.5 / G, abs=1.5 * DT)


def test_speed_over_5_m_s_counts_without_free_fall():
    """ArduCopter's `free_falling or high_speed`: 0.3 g of upward specific force is not free fall
    (the test is 0.25 g), but at 6 m/s horizontal the rising body is a throw; at 3 m/s it is not."""
    lift = dict(reading=(0.0, 0.0, 0.3 * G), a_up=-0.7 * G)
    _, fast = run(baseline(), ballistic(2.0, 1.0, v_xy=(6.0, 0.0), **lift))
    _, slow = run(baseline(), ballistic(2.0, 1.0, v_xy=(3.0, 0.0), **lift))
    assert Stage.WAIT_THROTTLE_UNLIMITED in fast
    assert Stage.WAIT_THROTTLE_UNLIMITED not in slow


@pytest.mark.parametrize("q", [LEVEL, tilted(180.0), tilted(90.0, (0.0, 1.0, 0.0))],
                         ids=["level", "inverted", "on_edge"])
def test_free_fall_is_the_upward_earth_frame_specific_force_not_its_magnitude(q):
    """0.3 g of upward specific force (earth frame) is not free fall in any attitude; 0.3 g sideways,
    as small in magnitude, is."""
    def body(f_earth):  # the accelerometer's reading of an earth-frame specific force: R(q)^T f
        return mul(mul(conj(q), (0.0, *f_earth)), q)[1:]
    _, up = run(baseline(), ballistic(3.0, 1.0, q=q, reading=body((0.0, 0.0, 0.3 * G)), a_up=-0.7 * G))
    _, side = run(baseline(), ballistic(3.0, 1.0, q=q, reading=body((0.3 * G, 0.0, 0.0))))
    assert Stage.WAIT_THROTTLE_UNLIMITED not in up
    assert Stage.WAIT_THROTTLE_UNLIMITED in side


def test_before_start_the_motors_stay_stopped():
    law = ThrowBaseline(model("ardrone2"))
    steps, stages = run(law, ballistic(3.0, 1.0))
    assert set(stages) == {Stage.DISARMED}
    assert all(s.gate == 0.0 and s.thrust == 0.0 for s in steps)


# ------------------------------------------------------------------ stages

def to_uprighting(law, q):
    """Throw the law (from its start) with attitude q until it uprights; the ticks used."""
    samples = ballistic(3.0, 2.0, z0=20.0, q=q)
    for i, (accel, state) in enumerate(samples):
        law.update(i * DT, DT, accel, state, 20.0, None)
        if law.stage == Stage.UPRIGHTING:
            return i
    raise AssertionError("never uprighting")


def test_stages_follow_arducopter_order_and_the_spool_ramps_over_0_5_s():
    law = baseline()
    q60 = tilted(60.0)
    samples = ballistic(3.0, 1.4, z0=20.0, q=q60)  # thrown, tilted 60 deg, through the spool-up
    steps, stages = run(law, samples, z_usr=20.0)
    detected, uprighting = first(stages, Stage.WAIT_THROTTLE_UNLIMITED), first(stages, Stage.UPRIGHTING)
    assert (uprighting - detected) * DT == pytest.approx(0.5, abs=1.5 * DT)  # MOT_SPOOL_TIME
    gates = [s.gate for s in steps]
    assert all(g == 0.0 for g in gates[:detected])
    assert gates[detected:uprighting] == sorted(gates[detected:uprighting]) and gates[uprighting] == 1.0
    assert all(s.torque == (0.0, 0.0, 0.0) for s in steps[detected:uprighting])  # no authority spooling
    assert stages[-1] == Stage.UPRIGHTING  # still tilted 60 deg
    t = len(samples) * DT

    def held(z, q, n):
        return [(AT_REST, VehicleState((0.0, 0.0, z), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0)))] * n

    more, later = run(law, held(19.0, tilted(40.0), 2) + held(19.0, tilted(20.0), 2) + held(19.8, LEVEL, 2),
                      t0=t, z_usr=20.0)
    assert later == [Stage.UPRIGHTING] * 2 + [Stage.HGT_STABILISE] * 2 + [Stage.POS_HOLD] * 2
    assert [s.upright for s in more] == [False, False, True, True, True, True]  # tilt < 30 deg
    # PosHold from within 0.5 m below the target; it holds the position it starts from, so it is
    # at once within 0.5 m of it (ArduCopter too hands over to THROW_NEXTMODE about at once)
    assert [s.recovered for s in more] == [False] * 4 + [True] * 2
    path = [Stage.DISARMED] + stages + later  # start() leaves it disarmed; detecting from the first tick
    assert [s for i, s in enumerate(path) if i == 0 or s != path[i - 1]] == list(Stage)
    assert list(law.timeline) == [s.name.lower() for s in Stage]


@pytest.mark.parametrize("q", [tilted(60.0), tilted(-60.0, (0.0, 1.0, 0.0)), tilted(150.0, (1.0, 1.0, 0.0)),
                               tilted(179.0)], ids=["roll60", "pitch-60", "diag150", "inverted"])
def test_uprighting_turns_toward_level_at_half_throttle(q):
    law = baseline()
    m = model("ardrone2")
    to_uprighting(law, q)
    step = law.update(10.0, DT, FREE, VehicleState((0.0, 0.0, 10.0), (0.0, 0.0, -3.0), q, (0.0, 0.0, 0.0)), 10.0)
    assert step.thrust == pytest.approx(0.5 * 4 * m.max_rotor_thrust)  # 50 % throttle, no angle boost
    assert step.gate == 1.0 and not step.upright
    assert 1.0 - 2.0 * (step.q_d[1] ** 2 + step.q_d[2] ** 2) == pytest.approx(1.0)  # level reference
    error = rotation_vector(mul(conj(step.q_d), q))  # body rotation away from the reference
    torque = step.torque
    assert sum(e * t for e, t in zip(error, torque)) < 0.0  # turns back


def test_uprighted_means_tilt_below_30_deg_and_optionally_slow():
    for params, tilt, rate, upright in (({}, 35.0, 0.0, False), ({}, 25.0, 0.0, True),
                                        ({}, 25.0, 6.0, True),  # ArduCopter has no rate test
                                        ({"TB_UPRT_RATE": 90.0}, 25.0, 6.0, False),
                                        ({"TB_UPRT_RATE": 90.0}, 25.0, 1.0, True)):
        law = baseline(**params)
        to_uprighting(law, tilted(120.0))
        state = VehicleState((0.0, 0.0, 10.0), (0.0, 0.0, 0.0), tilted(tilt), (rate, 0.0, 0.0))
        law.update(10.0, DT, FREE, state, 10.0)
        assert (law.stage == Stage.HGT_STABILISE) is upright, (params, tilt, rate)


# ------------------------------------------------------------------ height hold

def held_law(**params):
    law = baseline(**params)
    to_uprighting(law, LEVEL)
    law.update(10.0, DT, AT_REST, VehicleState((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), LEVEL, (0.0, 0.0, 0.0)), 9.0)
    assert law.stage == Stage.HGT_STABILISE
    return law


def test_height_hold_output_is_sane():
    m = model("ardrone2")
    weight, top = m.mass * G, 4 * m.max_rotor_thrust
    law = held_law()

    def thrust(z, vz, q=LEVEL, target=9.0):
        step = law.update(11.0, DT, AT_REST, VehicleState((0.0, 0.0, z), (0.0, 0.0, vz), q, (0.0, 0.0, 0.0)), target)
        assert 0.0 <= step.thrust <= top and step.gate == 1.0
        return step

    at_rest = thrust(5.0, 0.0, target=5.0)
    assert at_rest.thrust == pytest.approx(weight) and max(map(abs, at_rest.torque)) < 1e-9
    assert weight < thrust(4.5, 0.0, target=5.0).thrust < top  # below: climbs
    assert 0.0 < thrust(6.0, 0.0, target=5.0).thrust < weight  # above: sinks
    assert thrust(4.0, -5.0, target=5.0).thrust == top  # falling fast: all it has
    assert thrust(5.0, 0.0, tilted(20.0), target=5.0).thrust > weight  # angle boost...
    assert thrust(5.0, -5.0, tilted(170.0), target=5.0).thrust == 0.0  # ...and cut upside down


def test_arducopter_height_target_is_3_m_above_the_height_when_upright():
    law = held_law(TB_ALT_REF=1)
    # uprighted at 5 m: the target is 8 m, whatever z_usr (0 here) says
    step = law.update(11.0, DT, AT_REST, VehicleState((0.0, 0.0, 7.0), (0.0, 0.0, 0.0), LEVEL, (0.0, 0.0, 0.0)), 0.0)
    assert law.stage == Stage.HGT_STABILISE and step.thrust > model("ardrone2").mass * G  # 1 m short: climbs
    law.update(11.0, DT, AT_REST, VehicleState((0.0, 0.0, 7.6), (0.0, 0.0, 0.0), LEVEL, (0.0, 0.0, 0.0)), 0.0)
    assert law.stage == Stage.POS_HOLD  # within 0.5 m below


def test_motors_idling_while_waiting_spool_up_sooner():
    law = baseline(TB_MOT_START=1)
    steps, stages = run(law, still(0.2) + ballistic(3.0, 1.0))
    assert steps[5].gate == pytest.approx(0.10 / 0.15) and steps[5].thrust > 0.0  # MOT_SPIN_ARM of MOT_SPIN_MIN
    detected, uprighting = first(stages, Stage.WAIT_THROTTLE_UNLIMITED), first(stages, Stage.UPRIGHTING)
    assert (uprighting - detected) * DT == pytest.approx(0.5 * (1.0 - 0.10 / 0.15), abs=1.5 * DT)


def test_parameters_are_checked():
    with pytest.raises(ParamError, match="TB_TYPE"):
        ThrowBaseline(model("ardrone2"), {"TB_TYPE": 2})
    with pytest.raises(ParamError, match="TB_TYPO"):
        ThrowBaseline(model("ardrone2"), {"TB_TYPO": 1})
    with pytest.raises(ParamError, match="SM_RAMP"):  # the toss law's A_r, checked as the sliding mode's
        ThrowBaseline(model("ardrone2"), {"TH_RAMP": -1.0})
    ThrowBaseline(model("ardrone2"), {"NAV_RTL_ALT": 5.0})  # a mode's whole parameter view is fine
    ThrowBaseline(model("ardrone2"), ParamSet(PARAMS, {"TB_TYPE": 1}))  # a ParamSet too
    with pytest.raises(ParamError, match="TB_UPRT_THR"):
        baseline().set("TB_UPRT_THR", 1.5)


def roll_torque_at_90_deg(law):
    to_uprighting(law, tilted(90.0))
    side = VehicleState((0.0, 0.0, 10.0), (0.0, 0.0, 0.0), tilted(90.0), (0.0, 0.0, 0.0))
    return law.update(10.0, DT, FREE, side, 10.0)


def test_the_attitude_law_is_the_toss_laws_sliding_mode_with_its_gains():
    """At rest 90 deg off level, (3.112) gives -A_r Gamma(K_p theta): A_r the toss law's TH_RAMP
    (0.5 N m unless given), K_p its TH_KP_X (3.5, Table 4.4)."""
    def expected(a_r, k_p):
        return -a_r * 2.0 / math.pi * math.atan(k_p * math.pi / 2.0)
    assert roll_torque_at_90_deg(baseline()).torque[0] == pytest.approx(expected(0.5, 3.5), rel=1e-9)
    tuned = baseline(TH_RAMP=0.8, TH_KP_X=2.0, SM_RAMP=0.1)  # SM_*: the vehicle's hover controller, not this
    assert roll_torque_at_90_deg(tuned).torque[0] == pytest.approx(expected(0.8, 2.0), rel=1e-9)
    law = baseline()
    law.set("TB_UPRT_THR", 0.8)
    law.set("TH_RAMP", 0.3)
    step = roll_torque_at_90_deg(law)
    assert step.thrust == pytest.approx(0.8 * 4 * model("ardrone2").max_rotor_thrust)
    assert step.torque[0] == pytest.approx(expected(0.3, 3.5), rel=1e-9)
    assert all(p.name.startswith("TB_") and p.doc for p in PARAMS)


# ------------------------------------------------------------------ closed loop

def toss(tilt_deg, z0=8.0, vz0=3.0, seconds=10.0, airframe="ardrone2", **params):
    """Release at z0 rising at vz0, motors stopped, on the built-in physics; the law (with `params`)
    flies it on the true state (the estimate's stand-in) and the true specific force.  Returns the
    law, the body and the lowest height reached (docs/control/throw_baseline.md's table)."""
    af = load_airframe(airframe)
    m = model(airframe)
    body = Quadrotor(af, RigidState((0.0, 0.0, z0), (0.0, 0.0, vz0), tilted(tilt_deg), (0.0, 0.0, 0.0)))
    law, mixer = ThrowBaseline(m, params), Mixer(m)
    law.start(0.0)
    lowest, sub = z0, 4
    for i in range(round(seconds / DT)):
        s = body.state
        step = law.update(i * DT, DT, body.specific_force(), VehicleState(s.p, s.v, s.q, s.w), z0)
        commands = gated_commands(mixer, step)
        for _ in range(sub):
            body.step(DT / sub, commands)
        lowest = min(lowest, body.state.p[2])
    return law, body, lowest


@pytest.mark.parametrize("tilt_deg", [0.0, 60.0])
def test_a_thrown_ardrone_recovers_and_holds_its_height(tilt_deg):
    law, body, lowest = toss(tilt_deg)
    s = body.state
    assert law.stage == Stage.POS_HOLD and law._recovered
    assert law.timeline["wait_throttle_unlimited"] == pytest.approx(2.5 / G, abs=2 * DT)  # detected
    assert law.timeline["uprighting"] - law.timeline["wait_throttle_unlimited"] == pytest.approx(0.5, abs=2 * DT)
    assert lowest > 1.0  # never near the ground (the 0.76 s to motors-on costs ~3 m upright, ~6 m at 60 deg)
    assert s.p[2] == pytest.approx(8.0, abs=0.05)
    assert math.hypot(*s.v) < 0.05 and math.hypot(*s.w) < 0.05
    assert 1.0 - 2.0 * (s.q[1] ** 2 + s.q[2] ** 2) > math.cos(math.radians(2.0))


def test_thrown_upside_down_it_recovers_given_the_height():
    """Upside down, the baseline turns over at 50 % throttle (pointing at the ground at first) and
    only then brakes: from 30 m the AR.Drone 2 recovers some 17 m lower (docs/control/throw_baseline.md)."""
    law, body, lowest = toss(180.0, z0=30.0, seconds=15.0)
    assert law.stage == Stage.POS_HOLD and law._recovered
    assert 30.0 - lowest > 12.0  # thrown upright: 2.6 m
    assert body.state.p[2] == pytest.approx(30.0, abs=0.05)
