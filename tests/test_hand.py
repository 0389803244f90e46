"""The simulated hand (sitl/hand.py): what the accelerometer and gyro read while held, the throw's
push and release, the profiles that must not look like a throw, arming (in-process and over the
HIL server), and the runner's `mode` key."""

import asyncio
import math
import os

os.environ["MAVLINK20"] = "1"

import numpy as np
import pytest

from firmware_bridge.local import LocalSim
from missions.cli import main
from missions.runner import run_scenario
from missions.scenario import load_scenario
from sitl.body import G
from sitl.hand import PUSH_MAX, PUSH_MIN, make_hand
from sitl.hil_server import HilServer
from sitl.quadrotor import Quadrotor
from sitl.scenario import build_world, load_world
from sitl.vec import from_euler, norm, qmul, rotate_inv, tilt
from sitl.world import resting_height
from tests.test_hil_server import ARMED, Px4Client
from vocabulary.toml_schema import ConfigError

DT = 0.001


def world_of(tmp_path, hand: str, vehicle: str = "", airframe: str = "thesis_quad", extra: str = ""):
    path = tmp_path / "hand.toml"
    path.write_text(f'duration = 5.0\n[[vehicles]]\nairframe = "{airframe}"\nposition = [0.0, 0.0, 1.5]\n'
                    f"{vehicle}\n[vehicles.hand]\n{hand}\n{extra}")
    return build_world(load_world(path))


def run_until(world, t_end, each=None):
    while world.t < t_end - 1e-9:
        world.step()
        if each is not None:
            each(world)


def accel_g(body) -> float:
    return norm(body.specific_force()) / G


def release_time(vehicle):
    times = [t for t, e in vehicle.events if e == "release"]
    return times[0] if times else None


def step_to_release(world, each=None):
    vehicle = world.vehicles[0]
    while release_time(vehicle) is None:
        world.step()
        if each is not None:
            each(world)
    return vehicle


# --- held -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("attitude", [(0.0, 0.0, 0.0), (170.0, 20.0, 0.0), (45.0, -80.0, 120.0), (0.0, 180.0, 0.0)])
def test_held_still_the_accelerometer_reads_g_up_in_body_axes_whatever_the_attitude(tmp_path, attitude):
    world = world_of(tmp_path, 'profile = "hold"', f"attitude_deg = {list(attitude)}")
    vehicle = world.vehicles[0]
    vehicle.commands = [1.0] * 4  # full thrust: the grip holds it anyway
    q = from_euler(*(math.radians(a) for a in attitude))
    run_until(world, 1.0)
    body = vehicle.body
    assert body.specific_force() == pytest.approx(rotate_inv(q, (0.0, 0.0, G)), abs=1e-9)
    imu = vehicle.imu.sample(world.t, body.state, body.specific_force())
    assert norm(imu.accel) == pytest.approx(G, abs=1e-9) and norm(imu.gyro) == 0.0
    assert body.state.p == (0.0, 0.0, 1.5) and not body.in_contact
    assert max(body.motor_speeds) > 0.9 * vehicle.airframe.omega_max  # the rotors spun up, held all the same
    assert release_time(vehicle) is None


# --- the throw ------------------------------------------------------------------------------------
THROW = """profile = "throw"
hold = 0.5
release_velocity = [{vx}, 0.0, {vz}]
release_attitude_deg = [170.0, 20.0, 30.0]
release_rates = [3.0, -5.0, 8.0]
"""


@pytest.mark.parametrize("vx, vz", [(0.0, 3.0), (0.5, 4.0), (2.0, 4.5), (0.0, 6.0), (2.0, 6.0), (1.0, 3.0)])
def test_the_push_lasts_0_1_to_0_3_s_and_peaks_at_2_to_4_g(tmp_path, vx, vz):
    world = world_of(tmp_path, THROW.format(vx=vx, vz=vz))
    trace = []
    vehicle = step_to_release(world, lambda w: trace.append((w.t, accel_g(w.vehicles[0].body))))
    pushing = [(t, g) for t, g in trace if g > 1.0 + 1e-6]
    push = release_time(vehicle) - pushing[0][0] + DT
    assert PUSH_MIN - DT <= push <= PUSH_MAX + DT
    assert 2.0 <= max(g for _, g in trace) <= 4.0
    assert all(abs(g - 1.0) < 1e-9 for t, g in trace if t < 0.5)  # held still before


@pytest.mark.parametrize("push", [0.1, 0.2, 0.3])
def test_an_asked_push_duration_is_the_push_s_length(tmp_path, push):
    world = world_of(tmp_path, THROW.format(vx=0.0, vz=3.0) + f"push_duration = {push}")
    trace = []
    vehicle = step_to_release(world, lambda w: trace.append((w.t, accel_g(w.vehicles[0].body))))
    first = min(t for t, g in trace if g > 1.0 + 1e-9)  # the first step of the push past its start
    assert release_time(vehicle) - (first - DT) == pytest.approx(push, abs=DT)


def test_release_state_is_exactly_the_asked_one_and_the_accelerometer_drops_to_zero(tmp_path):
    world = world_of(tmp_path, THROW.format(vx=0.5, vz=4.0))
    vehicle = step_to_release(world)
    s = vehicle.body.state
    q = from_euler(math.radians(170.0), math.radians(20.0), math.radians(30.0))
    assert s.p == pytest.approx((0.0, 0.0, 1.5), abs=1e-12)
    assert s.v == pytest.approx((0.5, 0.0, 4.0), abs=1e-12)
    assert s.q == pytest.approx(q, abs=1e-12)
    assert s.w == pytest.approx((3.0, -5.0, 8.0), abs=1e-12)
    assert release_time(vehicle) == pytest.approx(world.t, abs=1e-12)
    run_until(world, world.t + 0.2, lambda w: None)
    assert accel_g(vehicle.body) < 1e-9  # free, motors stopped, no drag on this airframe
    assert max(vehicle.body.motor_speeds) == 0.0


def test_the_gyro_integrated_over_the_push_turns_the_hold_attitude_into_the_release_attitude(tmp_path):
    world = world_of(tmp_path, THROW.format(vx=0.5, vz=4.0))
    vehicle = world.vehicles[0]
    rates = []
    q = vehicle.body.state.q
    vehicle = step_to_release(world, lambda w: rates.append(
        w.vehicles[0].imu.sample(w.t, w.vehicles[0].body.state, w.vehicles[0].body.specific_force()).gyro))
    assert norm(rates[0]) == 0.0  # still before the push: the rate rises from zero
    for w0, w1 in zip([(0.0, 0.0, 0.0)] + rates[:-1], rates):  # gyro samples each step, integrated
        w = tuple(0.5 * (a + b) for a, b in zip(w0, w1))
        angle = norm(w) * DT
        if angle:
            axis = tuple(c / norm(w) for c in w)
            q = qmul(q, (math.cos(angle / 2), *(c * math.sin(angle / 2) for c in axis)))
    error = 2.0 * math.acos(min(1.0, abs(sum(a * b for a, b in zip(q, vehicle.body.state.q)))))
    assert math.degrees(error) < 0.01
    assert rates[-1] == pytest.approx((3.0, -5.0, 8.0), abs=1e-12)


def test_after_release_the_body_flies_a_free_parabola_with_its_motors_off(tmp_path):
    world = world_of(tmp_path, THROW.format(vx=1.0, vz=4.0))
    vehicle = step_to_release(world)
    t0, p0 = world.t, vehicle.body.state.p
    run_until(world, t0 + 0.6)
    t = world.t - t0
    p = vehicle.body.state.p
    assert p == pytest.approx((p0[0] + 1.0 * t, p0[1], p0[2] + 4.0 * t - 0.5 * G * t * t), abs=1e-9)
    w = vehicle.body.state.w  # torque-free on an axisymmetric body: the spin stays, the tumble precesses
    assert w[2] == pytest.approx(8.0, abs=1e-6) and math.hypot(w[0], w[1]) == pytest.approx(math.hypot(3.0, 5.0), abs=1e-6)


def test_a_throw_whose_push_would_start_underground_is_a_one_line_error(tmp_path):
    with pytest.raises(ConfigError, match=r"vehicles\[0\]\.hand\.release_velocity: .* below the ground"):
        world_of(tmp_path, THROW.format(vx=0.0, vz=20.0).replace("hold = 0.5", "push_duration = 0.3"))


# --- the profiles a detector must not take for a throw --------------------------------------------
def test_carry_walks_at_the_asked_speed_within_0_7_to_1_3_g_then_stands_still(tmp_path):
    world = world_of(tmp_path, 'profile = "carry"\nhold = 0.2\nspeed = 1.4\nduration = 6.0',
                     "attitude_deg = [0.0, 0.0, 90.0]")
    vehicle = world.vehicles[0]
    trace = []
    run_until(world, 7.0, lambda w: trace.append((w.t, accel_g(w.vehicles[0].body), w.vehicles[0].body.state)))
    gs = [g for _, g, _ in trace]
    assert 0.7 < min(gs) and max(gs) < 1.3
    assert min(gs) < 0.9 and max(gs) > 1.1  # it does bob
    mid = [s for t, _, s in trace if 3.0 < t < 4.0]
    assert np.mean([s.v[1] for s in mid]) == pytest.approx(1.4, abs=0.05)  # walking along its nose (y)
    assert norm(trace[-1][2].v) == 0.0 and trace[-1][1] == pytest.approx(1.0, abs=1e-9)
    assert release_time(vehicle) is None and trace[-1][2].p[1] > 5.0


@pytest.mark.parametrize("axis", [(0.0, 0.0, 1.0), (0.0, 1.0, 0.0)])
def test_shake_peaks_at_peak_g(tmp_path, axis):
    world = world_of(tmp_path, f'profile = "shake"\nfrequency = 5.0\npeak_g = 3.0\nduration = 2.0\naxis = {list(axis)}')
    trace = []
    run_until(world, 3.5, lambda w: trace.append(accel_g(w.vehicles[0].body)))
    assert max(trace) == pytest.approx(3.0, rel=0.03)
    assert trace[-1] == pytest.approx(1.0, abs=1e-9) and release_time(world.vehicles[0]) is None


def test_set_down_lowers_and_levels_it_lets_go_a_few_cm_up_and_it_comes_to_rest(tmp_path):
    world = world_of(tmp_path, 'profile = "set_down"\nhold = 0.2\nclearance = 0.03',
                     "attitude_deg = [20.0, -15.0, 40.0]")
    vehicle = world.vehicles[0]
    trace = []
    run_until(world, 5.0, lambda w: trace.append((accel_g(w.vehicles[0].body), w.vehicles[0].body.state)))
    released = release_time(vehicle)
    held = trace[:int(round(released / DT)) - 1]
    assert 0.75 < min(g for g, _ in held) and max(g for g, _ in held) < 1.25
    let_go = held[-1][1]
    assert let_go.p[2] == pytest.approx(resting_height(vehicle.airframe) + 0.03, abs=1e-6)
    assert norm(let_go.v) < 1e-3 and math.degrees(tilt(let_go.q)) < 0.01  # still and level
    s = vehicle.body.state
    assert vehicle.body.in_contact and norm(s.v) < 0.01 and math.degrees(tilt(s.q)) < 0.5
    assert [e for _, e in vehicle.events] == ["release", "touchdown"]
    assert accel_g(vehicle.body) == pytest.approx(1.0, abs=0.01)


def test_drop_free_falls_from_its_height_and_lands(tmp_path):
    world = world_of(tmp_path, 'profile = "drop"\nhold = 0.3')
    vehicle = world.vehicles[0]
    run_until(world, 0.5)
    assert release_time(vehicle) == pytest.approx(0.3, abs=1e-9)
    assert vehicle.body.state.p[2] == pytest.approx(1.5 - 0.5 * G * 0.2 ** 2, abs=1e-9)
    assert accel_g(vehicle.body) < 1e-9
    run_until(world, 2.0)
    fall = math.sqrt(2.0 * (1.5 - vehicle.airframe.leg_height) / G)
    touchdown = [t for t, e in vehicle.events if e == "touchdown"]
    assert touchdown and touchdown[0] == pytest.approx(0.3 + fall, abs=0.02)


def test_a_vehicle_without_a_hand_keeps_its_plain_body(tmp_path):
    path = tmp_path / "plain.toml"
    path.write_text("[[vehicles]]\nposition = [0.0, 0.0, 1.0]\n")
    assert type(build_world(load_world(path)).vehicles[0].body) is Quadrotor


# --- arming: after_arming ---------------------------------------------------------------------------
def test_after_arming_waits_for_the_in_process_bridge_to_arm(tmp_path):
    world = world_of(tmp_path, 'profile = "drop"\nafter_arming = 0.25')
    sim = LocalSim(world, 250.0)
    bridge, vehicle = sim.bridge(0), world.vehicles[0]
    for _ in range(250):  # 1 s disarmed: held
        bridge.answer([0.0] * 4, False)
    assert release_time(vehicle) is None and vehicle.body.state.p[2] == 1.5
    for _ in range(70):  # armed at t = 1.0 s: let go 0.25 s later
        bridge.answer([0.0] * 4, True)
    assert vehicle.armed_at == pytest.approx(1.0)
    assert release_time(vehicle) == pytest.approx(1.25, abs=1e-9)


def test_a_disarm_before_the_action_puts_it_off(tmp_path):
    world = world_of(tmp_path, 'profile = "drop"\nafter_arming = 0.5')
    sim = LocalSim(world, 250.0)
    bridge = sim.bridge(0)
    for armed, ticks in ((True, 50), (False, 50), (True, 150)):  # armed 0.2 s, disarmed 0.2 s, armed again
        for _ in range(ticks):
            bridge.answer([0.0] * 4, armed)
    assert release_time(world.vehicles[0]) == pytest.approx(0.9, abs=1e-9)


def test_quatstack_run_arms_at_t0_so_the_hand_throws_after_arming(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text('duration = 2.0\n[[vehicles]]\nposition = [0.0, 0.0, 1.5]\n'
                    '[vehicles.trajectory]\nkind = "hover"\npoint = [0.0, 0.0, 1.5]\n'
                    '[vehicles.hand]\nafter_arming = 0.4\nrelease_velocity = [0.0, 0.0, 3.0]\n')
    result = run_scenario(load_scenario(path))
    t_release = result.events["vehicle1"][0]
    assert t_release[1] == "release"
    push = make_hand(load_scenario(path).vehicles[0].hand, (0, 0, 1.5), (0, 0, 0), 0.1).profile.release
    assert t_release[0] == pytest.approx(0.4 + push, abs=DT)


def serve_arming_at(world, arm_at: float, duration: float):
    """Serve `world` over the HIL server to a pymavlink PX4 stand-in that answers with the motors at
    zero and sets the armed flag from `arm_at` s on; (server, client) after `duration` s."""
    box = []

    def controls(msg):
        box[0].mode = ARMED if msg.time_usec >= round(arm_at * 1e6) else 1
        return [0.0] * 4

    async def run():
        server = HilServer(world, base_port=0)
        await server.start()
        box.append(Px4Client(server.ports[0], controls))
        box[0].start()
        try:
            await asyncio.wait_for(server.run(duration, start_timeout=10.0), 20.0)
        finally:
            box[0].stop.set()
            await server.close()
            box[0].join(5.0)
        assert box[0].error is None
        return server

    return asyncio.run(run()), box[0]


def test_after_arming_waits_for_the_armed_flag_over_the_hil_server(tmp_path):
    world = world_of(tmp_path, 'profile = "drop"\nafter_arming = 0.2')
    server, _ = serve_arming_at(world, 0.3, 1.0)
    assert release_time(world.vehicles[0]) == pytest.approx(0.5, abs=1e-9)
    log = server.truth_logs()["vehicle1"]
    held = log["t"] <= 0.5
    assert np.all(log["p_z"][held] == 1.5) and log["p_z"][-1] < 1.5 - 0.5 * G * 0.45 ** 2


# --- the built-in toss scenario, over MAVLink -----------------------------------------------------------
def test_toss_loads_and_quatstack_sitl_throws_it_after_the_stack_arms():
    spec = load_scenario("toss")
    v = spec.vehicles[0]
    assert (v.airframe.name, v.mode, v.estimator, v.hand["profile"]) == ("ardrone2", "THROW", "ins", "throw")
    assert v.baro is not None and v.imu["accel_noise"] > 0 and not v.motors_spinning
    world = build_world(load_world("toss"))
    _, client = serve_arming_at(world, 0.2, 1.6)
    push = make_hand(v.hand, v.position, v.attitude_deg, 0.05).profile.release
    assert release_time(world.vehicles[0]) == pytest.approx(0.2 + 1.0 + push, abs=DT)
    peak = max(math.sqrt(m.xacc ** 2 + m.yacc ** 2 + m.zacc ** 2) for m in client.of("HIL_SENSOR")) / G
    assert 2.0 < peak < 4.2  # the push, as the stack's accelerometer saw it (with noise and bias)


# --- the runner's `mode` key ----------------------------------------------------------------------------
TAKEOFF = """duration = 8.0
[[vehicles]]
mode = "{mode}"
[vehicles.params]
MIS_TAKEOFF_ALT = 1.5
"""


def test_mode_key_arms_at_t0_and_flies_the_mode_with_its_parameters(tmp_path):
    path = tmp_path / "takeoff.toml"
    path.write_text(TAKEOFF.format(mode="TAKEOFF"))
    result = run_scenario(load_scenario(path))
    log = result.logs["vehicle1"]
    rest = log["p_z"][0]
    assert log["p_z"][-1] == pytest.approx(rest + 1.5, abs=0.05)  # MIS_TAKEOFF_ALT above home
    assert not result.metrics["vehicle1"]["crashed"] and result.metrics["vehicle1"]["liftoffs"] == 1


def test_mode_key_a_ground_only_selection_arms_and_stays_on_the_ground(tmp_path):
    path = tmp_path / "hold.toml"
    path.write_text(TAKEOFF.format(mode="HOLD").replace("8.0", "1.0"))
    result = run_scenario(load_scenario(path))
    log = result.logs["vehicle1"]
    assert np.ptp(log["p_z"]) < 1e-3 and not result.metrics["vehicle1"]["crashed"]
    # t = 0: the tick that arms it (no reference yet); then ground idle: HOLD only selected (as PX4)
    assert np.isnan(log["ref_p_z"][0]) and np.all(log["ref_p_z"][1:] < 0.2)


def test_an_unknown_mode_is_a_one_line_error(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(TAKEOFF.format(mode="TAKEOF"))
    assert main(["run", str(path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and "vehicles[0].mode: 'TAKEOF' is not a mode" in err and "TAKEOFF" in err
    with pytest.raises(ValueError, match="TAKEOF"):
        run_scenario(load_scenario(path))


# --- the schema --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("vehicle, hand, key", [
    ("motors_spinning = true", 'profile = "hold"', "vehicles[0].motors_spinning"),
    ("velocity = [1.0, 0.0, 0.0]", 'profile = "hold"', "vehicles[0].velocity"),
    ("rates = [0.0, 1.0, 0.0]", 'profile = "drop"', "vehicles[0].rates"),
    ("", 'profile = "fling"', "vehicles[0].hand.profile"),
    ("", 'profile = "carry"\nduration = 2.0', "vehicles[0].hand.duration"),
    ("", 'profile = "shake"\naxis = [0.0, 0.0, 0.0]', "vehicles[0].hand.axis"),
    ("", 'push_duration = 0.01', "vehicles[0].hand.push_duration"),
    ("", 'push_duration = 0.9', "vehicles[0].hand.push_duration"),
    ("", 'pofile = "throw"', "vehicles[0].hand.pofile"),
])
def test_bad_hand_tables_are_one_line_errors_naming_the_key(tmp_path, vehicle, hand, key):
    with pytest.raises(ConfigError) as info:
        world_of(tmp_path, hand, vehicle)
    assert key in str(info.value) and "\n" not in str(info.value)


def test_a_hand_needs_a_height_and_mode_excludes_a_trajectory(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[[vehicles]]\nposition = [0.0, 0.0, 0.0]\n[vehicles.hand]\nprofile = "hold"\n')
    with pytest.raises(ConfigError, match=r"vehicles\[0\]\.position: a vehicle in a hand"):
        load_world(path)
    path.write_text('[[vehicles]]\nmode = "HOLD"\n[vehicles.trajectory]\nkind = "hover"\n')
    with pytest.raises(ConfigError, match=r"vehicles\[0\]\.trajectory: not flown when `mode` is set"):
        load_scenario(path)


def test_help_scenario_lists_every_hand_key_with_its_unit_default_and_range(capsys):
    assert main(["run", "--help-scenario"]) == 0
    text = capsys.readouterr().out
    for line in ("[hand]", "after_arming [s]:", "release_velocity [m/s]:", "release_rates [rad/s]:",
                 "push_peak_g [g]:", "mode:", "(default 0.0; 0 to 0.5)", "(default 3.0; 1.5 to 10)",
                 "(default 'throw'; one of 'hold', 'throw', 'drop', 'carry', 'shake', 'set_down')"):
        assert line in text
