"""Pirouettes (companion/pirouette.py): the reference on its own (continuous q, w its exact rate,
thrust within the rotors' reach, sized from the airframe), then flown in SITL on each airframe for
1, 2 and 3 loops: exactly N loops counted from the attitude, the altitude lost within the bound
docs/GESTURES.md states, back in hover at the start, and no sign jump in the reference the
controller flew."""

import math
from dataclasses import replace

import numpy as np
import pytest

from companion.control.base import VehicleState
from companion.params import Param, ParamError, ParamSet
from companion.pirouette import (PIROUETTE_PARAMS, LoopProfile, Pirouette, SpeedChange, pirouette_params,
                                 pitch_authority)
from companion.quat import conj, mul, rotate
from missions.gesture_metrics import altitude_loss, count_loops
from missions.runner import run_scenario
from missions.scenario import load_scenario, scenario_from_dict
from vocabulary.toml_schema import ConfigError
from conftest import model

AIRFRAMES = {"ardrone2": "pirouette_ardrone2", "crazyflie": "pirouette_crazyflie", "px4_x500": "pirouette_x500"}
# m below the starting height, the bound docs/GESTURES.md and docs/BENCHMARKS.md state (bench/pirouette.py)
ALTITUDE_BOUND = {"ardrone2": 0.25, "crazyflie": 0.25, "px4_x500": 0.10}
START = VehicleState((1.0, -2.0, 3.0))
DT = 0.002


def reference_run(airframe, loops, heading=0.0, params=None, t0=1.0):
    """Every sample of a pirouette flown open loop (state None: the predicted exit)."""
    pir = Pirouette(model(airframe), params or {}, loops, t0, START, heading)
    times = np.arange(t0, t0 + 30.0, DT)
    return pir, times, [pir.sample(float(t)) for t in times]


def attitude_of(ref, pir):
    """The attitude the reference asks for: its own q in the loops, level at q_yaw elsewhere."""
    return ref.q if ref.q is not None else ref.q_yaw


@pytest.mark.parametrize("airframe", AIRFRAMES)
@pytest.mark.parametrize("loops", [1, 2, 3])
def test_reference_is_continuous_turns_n_times_and_w_is_its_rate(airframe, loops):
    pir, times, refs = reference_run(airframe, loops, heading=2.5)
    q = np.array([attitude_of(r, pir) for r in refs])
    steps = np.sum(q[1:] * q[:-1], axis=1)
    assert steps.min() > math.cos(0.5 * pir.profile.rate * DT) - 1e-9  # no sign jump, no step bigger than w dt
    assert count_loops(q) == loops
    assert np.allclose(q[-1], pir.final_q_yaw) and np.allclose(pir.final_q_yaw, (-1) ** loops * np.array(pir.q_z))
    # w = 2 vec(q* q') of the reference itself (central differences inside the loops)
    inside = [i for i, r in enumerate(refs[1:-1], 1) if refs[i - 1].q is not None and refs[i + 1].q is not None]
    for i in inside[::25]:
        d = mul(conj(refs[i - 1].q), refs[i + 1].q)
        w = np.array(d[1:]) * 2.0 / (2 * DT)
        assert np.allclose(w, refs[i].w, atol=0.02 * pir.profile.rate + 1e-3)
    assert pir.done(float(times[-1])) and refs[-1].p == START.p and refs[-1].v == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("airframe", AIRFRAMES)
def test_thrust_stays_within_the_rotors_and_leaves_room_for_the_pitch_torque(airframe):
    pir, _, refs = reference_run(airframe, 3)
    md = pir.model
    lever, _ = pitch_authority(md)
    for r in refs:
        if r.q is None:
            continue
        s = (np.array(r.q) @ np.array(r.q))  # unit
        assert s == pytest.approx(1.0)
        assert 0.0 < r.thrust <= pir.full_thrust * 0.85 + 1e-9
    # at the peak pitch acceleration the rotors of each side can still make J theta'' (>= 0, <= f_max)
    theta, _, accel = max((pir.profile.at(s) for s in np.arange(0, pir.profile.duration, 0.001)),
                          key=lambda x: abs(x[2]))
    need = md.inertia[1] * abs(accel) / lever / len(md.rotors)
    per_rotor = pir.loop_thrust(theta, accel) / len(md.rotors)
    assert per_rotor - need >= 0.0 and per_rotor + need <= md.max_rotor_thrust


def test_loops_are_sized_from_the_airframe():
    ardrone, crazyflie = (Pirouette(model(a), {}, 1, 0.0, START, 0.0) for a in ("ardrone2", "crazyflie"))
    # the 27 g Crazyflie turns about 10x harder for its inertia than the AR.Drone: a shorter loop
    assert pitch_authority(model("crazyflie"))[1] > 5 * pitch_authority(model("ardrone2"))[1]
    assert crazyflie.profile.duration < ardrone.profile.duration
    heavy = replace(model("ardrone2"), inertia=tuple(2 * j for j in model("ardrone2").inertia))
    slow = Pirouette(heavy, {}, 1, 0.0, START, 0.0)
    assert slow.profile.accel == pytest.approx(ardrone.profile.accel / 2, rel=1e-6)
    assert slow.profile.duration > ardrone.profile.duration
    laggy = replace(model("ardrone2"), motor_time_constant=0.1)  # the torque ramps last 5 lags
    assert Pirouette(laggy, {}, 1, 0.0, START, 0.0).profile.ramp == pytest.approx(0.5)
    # the climb banks what the loops spend: more loops, a faster climb
    banks = [Pirouette(model("ardrone2"), {}, n, 0.0, START, 0.0).bank[2] for n in (1, 2, 3)]
    assert 0.0 < banks[0] < banks[1] < banks[2]


def test_loop_profile_and_speed_change_integrate_to_what_they_promise():
    prof = LoopProfile(4 * math.pi, 30.0, math.radians(720.0), 0.2)
    s = np.arange(0.0, prof.duration + 0.01, 1e-4)
    th, w, a = np.array([prof.at(x) for x in s]).T
    assert th[-1] == pytest.approx(4 * math.pi) and w[0] == w[-1] == 0.0
    assert w.max() <= math.radians(720.0) + 1e-9 and np.abs(a).max() <= 30.0 + 1e-6
    assert np.trapezoid(w, s) == pytest.approx(4 * math.pi, rel=1e-3)
    for fall in (False, True):
        ch = SpeedChange(3.0, 4.0, 0.2, fall)
        x, v, acc = np.array([ch.at(u) for u in s[s <= ch.duration]]).T
        assert v[-1] == pytest.approx(3.0, abs=1e-3) and acc.max() == pytest.approx(4.0, rel=1e-3)
        assert np.trapezoid(acc, dx=1e-4) == pytest.approx(v[-1], abs=1e-3)
        assert np.trapezoid(v, dx=1e-4) == pytest.approx(x[-1], abs=1e-3)


def test_phases_come_in_order_and_direction_and_heading_are_obeyed():
    pir, times, refs = reference_run("px4_x500", 1, heading=math.pi / 2, params={"PIR_DIR": -1})
    phases = [pir.phase(float(t)) for t in times]
    order = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert order == ["climb", "loop", "brake", "return", "hover"]
    # a quarter into the loop the nose is up (PIR_DIR -1) and the body y axis is the heading's left
    quarter = next(r for r, t in zip(refs, times) if r.q is not None and pir.phase(float(t)) == "loop"
                   and pir.profile.at(float(t) - pir.loop_start)[0] > math.pi / 2)
    assert rotate(quarter.q, (1.0, 0.0, 0.0))[2] > 0.99
    assert np.allclose(rotate(quarter.q, (0.0, 1.0, 0.0)), (-1.0, 0.0, 0.0), atol=1e-9)


def test_bad_requests_are_refused_with_a_reason():
    for loops in (0, 4, 1.5, True):
        with pytest.raises(ValueError, match="loops must be 1, 2 or 3"):
            Pirouette(model("ardrone2"), {}, loops, 0.0, START, 0.0)
    weak = replace(model("ardrone2"), max_rotor_thrust=0.5)
    with pytest.raises(ValueError, match="cannot hover"):
        Pirouette(weak, {}, 1, 0.0, START, 0.0)
    with pytest.raises(ParamError, match="PIR_ACC_FRAC"):
        Pirouette(model("ardrone2"), {"PIR_ACC_FRAC": 3.0}, 1, 0.0, START, 0.0)
    assert all(p.name.startswith("PIR_") and p.doc and len(p.name) <= 16 for p in PIROUETTE_PARAMS)


def test_a_modes_parameters_may_be_passed_whole():
    # a mode lists PIROUETTE_PARAMS among its own: its ParamSet or dict goes in as it is
    mode = ParamSet([Param("GST_ALT", 1.5, "m"), *PIROUETTE_PARAMS], {"PIR_DIR": -1, "GST_ALT": 2.0})
    assert pirouette_params(mode)["PIR_DIR"] == -1
    assert pirouette_params({"GST_ALT": 2.0, "PIR_RATE_MAX": 400.0})["PIR_RATE_MAX"] == 400.0
    assert pirouette_params(None)["PIR_RATE_MAX"] == 720.0
    slow = Pirouette(model("crazyflie"), mode.values | {"PIR_RATE_MAX": 400.0}, 2, 0.0, START, 0.0)
    assert slow.direction == -1.0 and slow.profile.rate == pytest.approx(math.radians(400.0))
    with pytest.raises(ParamError, match="PIR_RATE_MAXX"):
        pirouette_params({"PIR_RATE_MAXX": 400.0})


def fly_pirouette(airframe, loops, controller=None, seed=None, **params):
    scenario = load_scenario(AIRFRAMES[airframe])
    (vehicle,) = scenario.vehicles
    vehicle.trajectory = {**vehicle.trajectory, "loops": loops}
    vehicle.params = {**(vehicle.params or {}), **params}
    if controller is not None:
        vehicle.controller = controller
    if seed is not None:
        scenario.seed = seed
    result = run_scenario(scenario)
    (log,) = result.logs.values()
    (metrics,) = result.metrics.values()
    return scenario, log, metrics


def attitudes(log, prefix=""):
    return np.stack([log[f"{prefix}q_{c}"] for c in "wxyz"], axis=1)


@pytest.mark.parametrize("airframe", AIRFRAMES)
@pytest.mark.parametrize("loops", [1, 2, 3])
def test_each_airframe_flies_exactly_n_loops_within_its_altitude_bound_and_hovers_back(airframe, loops):
    scenario, log, m = fly_pirouette(airframe, loops)
    start, point = scenario.vehicles[0].trajectory["start"], np.array(scenario.vehicles[0].trajectory["point"])
    t = log["t"]
    assert not m["crashed"]
    assert count_loops(attitudes(log)[t >= start]) == loops
    assert altitude_loss(log, start, t[-1]) < ALTITUDE_BOUND[airframe]
    end = np.array([log["p_x"][-1], log["p_y"][-1], log["p_z"][-1]])
    assert np.linalg.norm(end - point) < 0.1
    assert math.degrees(math.acos(min(1.0, 1 - 2 * (log["q_x"][-1] ** 2 + log["q_y"][-1] ** 2)))) < 5.0
    # the attitude reference the controller flew never changed sign (q_d . q_d_prev near 1 every tick)
    q_d = attitudes(log, "ref_")
    assert np.min(np.sum(q_d[1:] * q_d[:-1], axis=1)) > 0.95


@pytest.mark.parametrize("airframe", AIRFRAMES)
def test_with_the_position_loop_at_50_hz_as_a_mode_flies_them(airframe):
    # the reference is sampled every 20 ms and extrapolated in between (q by w, thrust held)
    _, log, m = fly_pirouette(airframe, 3, LOOP_POS_HZ=50.0)
    assert not m["crashed"] and count_loops(attitudes(log)[log["t"] >= 3.0]) == 3
    assert altitude_loss(log, 3.0, log["t"][-1]) < ALTITUDE_BOUND[airframe]
    assert math.dist((log["p_x"][-1], log["p_y"][-1], log["p_z"][-1]), (0.0, 0.0, 3.0)) < 0.1


@pytest.mark.parametrize("controller, slack", [("passivity", 0.0), ("energy", 0.0), ("bounded", 0.0),
                                               ("geometric", 0.0), ("sliding_mode", 0.5)])
def test_other_quaternion_and_geometric_controllers_fly_three_loops(controller, slack):
    for airframe in AIRFRAMES:
        _, log, m = fly_pirouette(airframe, 3, controller)
        assert not m["crashed"] and count_loops(attitudes(log)[log["t"] >= 3.0]) == 3
        assert altitude_loss(log, 3.0, log["t"][-1]) < ALTITUDE_BOUND[airframe] + slack
        assert abs(log["p_z"][-1] - 3.0) < 0.1


def test_the_euler_baseline_cannot_fly_them():
    # through 90 deg of pitch (3.51) is singular: the Euler law loses the loop (docs/GESTURES.md)
    _, log, m = fly_pirouette("px4_x500", 1, "euler_smc_backstepping")
    assert m["crashed"] or count_loops(attitudes(log)[log["t"] >= 3.0]) != 1 or abs(log["p_z"][-1] - 3.0) > 0.5


@pytest.mark.parametrize("case", ["wind", "heading"])
def test_a_steady_wind_or_another_heading_does_not_break_them(case):
    # wind: 3 m/s from the side and behind (the brake and the return fly on position, the loops on
    # attitude); heading: loops facing 120 deg, the vehicle starting at 0 deg
    for airframe in ("ardrone2", "px4_x500"):
        scenario = load_scenario(AIRFRAMES[airframe])
        (vehicle,) = scenario.vehicles
        if case == "wind":
            scenario.wind = {**scenario.wind, "mean": (3.0, 1.0, 0.0)}
        else:
            vehicle.trajectory = {**vehicle.trajectory, "yaw_deg": 120.0}
        scenario.duration = 20.0
        result = run_scenario(scenario)
        (log,) = result.logs.values()
        (m,) = result.metrics.values()
        assert not m["crashed"] and count_loops(attitudes(log)[log["t"] >= 3.0]) == 3
        assert altitude_loss(log, 3.0, log["t"][-1]) < ALTITUDE_BOUND[airframe]
        assert math.dist((log["p_x"][-1], log["p_y"][-1], log["p_z"][-1]), (0.0, 0.0, 3.0)) < 0.3


@pytest.mark.parametrize("change, key", [
    ({"loops": 4}, "trajectory.loops"),
    ({"params": {"PIR_RATE_MAXX": 400.0}}, "trajectory.params.PIR_RATE_MAXX"),
    ({"params": {"PIR_ACC_FRAC": 2.0}}, "trajectory.params.PIR_ACC_FRAC"),
])
def test_a_scenarios_bad_pirouette_is_a_one_line_error_naming_the_key(change, key):
    vehicle = {"airframe": "crazyflie", "position": [0.0, 0.0, 3.0],
               "trajectory": {"kind": "pirouette", "point": [0.0, 0.0, 3.0], **change}}
    with pytest.raises(ConfigError) as info:
        scenario_from_dict({"vehicles": [vehicle]}, "s.toml")
    assert key in str(info.value) and "\n" not in str(info.value)
