"""The built-in physics back end and the world: free flight, contact, disturbances, sensors.
Every test runs on both steps: the compiled one (where it is built) and the pure-Python one."""

import math

import pytest

import sitl.quadrotor as quadrotor
from sitl.airframe import airframe_from_dict, load_airframe
from sitl.body import G, RigidState
from sitl.disturbances import Gust, Impulse, Shove, Wind
from sitl.quadrotor import Quadrotor
from sitl.vec import from_euler, norm, rotate, tilt
from sitl.world import World, resting_height

THESIS = load_airframe("thesis_quad")


@pytest.fixture(autouse=True, params=["compiled", "pure_python"])
def physics_step(request, monkeypatch):
    if request.param == "compiled" and quadrotor.CompiledStep is None:
        pytest.skip("the compiled step is not built")
    monkeypatch.setattr(quadrotor, "COMPILED", request.param == "compiled")


def custom_airframe(**overrides):
    data = {
        "name": "test_box", "mass": 1.0, "inertia": [0.1, 0.2, 0.3], "k_thrust": 1e-5, "k_torque": 2e-7,
        "omega_max": 1000.0, "motor_time_constant": 0.02,
        "rotors": [{"position": [-0.2, 0.2, 0.0], "spin": "ccw"}, {"position": [-0.2, -0.2, 0.0], "spin": "cw"},
                   {"position": [0.2, -0.2, 0.0], "spin": "ccw"}, {"position": [0.2, 0.2, 0.0], "spin": "cw"}],
    }
    data.update(overrides)
    return airframe_from_dict(data, "<test>")


def run(body, seconds, commands, dt=0.001, **inputs):
    for _ in range(int(round(seconds / dt))):
        body.step(dt, commands, **inputs)


def test_thrown_body_follows_the_parabola():
    p0, v0 = (1.0, -2.0, 100.0), (3.0, 1.0, 5.0)
    body = Quadrotor(THESIS, RigidState(p=p0, v=v0, w=(0.3, -0.2, 0.1)))
    run(body, 1.0, [0.0] * 4)
    expected = (p0[0] + v0[0], p0[1] + v0[1], p0[2] + v0[2] - 0.5 * G)
    assert norm(tuple(a - b for a, b in zip(body.state.p, expected))) < 1e-3


def test_torque_free_tumbling_conserves_angular_momentum_and_unit_norm():
    af = custom_airframe()
    body = Quadrotor(af, RigidState(p=(0.0, 0.0, 1000.0), w=(1.0, 2.5, -1.5)))

    def momentum():
        s = body.state
        return rotate(s.q, tuple(j * w for j, w in zip(af.inertia, s.w)))

    l0 = momentum()
    worst_norm = 0.0
    for _ in range(10):
        run(body, 1.0, [0.0] * 4)
        worst_norm = max(worst_norm, abs(math.sqrt(sum(c * c for c in body.state.q)) - 1.0))
    drift = norm(tuple(a - b for a, b in zip(momentum(), l0))) / norm(l0)
    assert drift < 1e-6
    assert worst_norm < 1e-9


def test_hover_command_holds_altitude_for_10_s():
    body = Quadrotor(THESIS, RigidState(p=(0.0, 0.0, 5.0)))
    body.spin_up(THESIS.hover_command)
    worst = 0.0
    for _ in range(100):
        run(body, 0.1, [THESIS.hover_command] * 4)
        worst = max(worst, abs(body.state.p[2] - 5.0))
    assert worst < 0.01


def test_accelerometer_reads_specific_force():
    falling = Quadrotor(THESIS, RigidState(p=(0.0, 0.0, 50.0), q=from_euler(0.4, -0.3, 1.0)))
    run(falling, 0.5, [0.0] * 4)
    assert norm(falling.specific_force()) < 0.05 * G
    resting = Quadrotor(THESIS, RigidState(p=(0.0, 0.0, resting_height(THESIS))))
    run(resting, 1.0, [0.0] * 4)
    fx, fy, fz = resting.specific_force()
    assert abs(fz - G) < 0.01 and abs(fx) < 1e-6 and abs(fy) < 1e-6


def test_resting_vehicle_does_not_sink_slide_or_jitter():
    body = Quadrotor(THESIS, RigidState(p=(0.5, -0.5, resting_height(THESIS))))
    run(body, 1.0, [0.0] * 4)
    z0 = body.state.p[2]
    worst_speed = 0.0
    for _ in range(90):
        run(body, 0.1, [0.0] * 4)
        worst_speed = max(worst_speed, norm(body.state.v), norm(body.state.w))
    s = body.state
    assert abs(s.p[2] - z0) < 1e-5
    assert abs(s.p[0] - 0.5) < 1e-6 and abs(s.p[1] + 0.5) < 1e-6
    assert worst_speed < 1e-5
    assert body.in_contact


def test_drop_from_1m_comes_to_rest_with_small_penetration():
    body = Quadrotor(THESIS, RigidState(p=(0.0, 0.0, 1.0 + resting_height(THESIS))))
    deepest = 0.0
    for _ in range(3000):
        body.step(0.001, [0.0] * 4)
        deepest = min(deepest, body._lowest_point_z(body._x))
    assert deepest > -0.01
    assert norm(body.state.v) < 1e-3 and body.in_contact


def test_vehicle_can_land_upside_down_without_teleporting_upright():
    body = Quadrotor(THESIS, RigidState(p=(0.0, 0.0, 0.5), q=from_euler(math.pi, 0.0, 0.0)))
    run(body, 3.0, [0.0] * 4)
    assert tilt(body.state.q) > math.radians(170)
    assert body.in_contact and norm(body.state.v) < 1e-3
    # Resting on the top contact points: centre of mass top_height + penetration above ground.
    assert abs(body.state.p[2] - THESIS.top_height) < 0.005


def test_tilted_touchdown_settles_on_the_legs():
    body = Quadrotor(THESIS, RigidState(p=(0.0, 0.0, 0.6), q=from_euler(0.35, 0.0, 0.0), w=(0.0, 1.0, 0.0)))
    run(body, 4.0, [0.0] * 4)
    assert tilt(body.state.q) < math.radians(1.0)
    assert norm(body.state.v) < 1e-3


def test_world_reports_liftoff_and_touchdown():
    world = World()
    v = world.add_vehicle(THESIS)
    v.commands = [0.7] * 4
    world.run(1.0)
    v.commands = [0.0] * 4
    world.run(3.0)
    kinds = [e for _, e in v.events]
    assert kinds == ["liftoff", "touchdown"], v.events
    lift_t = v.events[0][0]
    assert 0.0 < lift_t < 0.5


def test_wind_drags_a_hovering_vehicle_downwind():
    af = custom_airframe(drag_linear=[0.4, 0.4, 0.6])
    body = Quadrotor(af, RigidState(p=(0.0, 0.0, 20.0)))
    body.spin_up(af.hover_command)
    wind = Wind(mean=(2.0, -1.0, 0.0))
    t, dt = 0.0, 0.001
    for _ in range(15000):
        body.step(dt, [af.hover_command] * 4, wind=wind.step(t, dt))
        t += dt
    vx, vy, vz = body.state.v
    assert abs(vx - 2.0) < 0.05 and abs(vy + 1.0) < 0.05 and abs(vz) < 0.05


def test_gust_shape_peaks_mid_gust():
    wind = Wind(mean=(1.0, 0.0, 0.0), gusts=[Gust(2.0, 1.0, (0.0, 3.0, 0.0))])
    assert wind.step(1.0, 0.001) == (1.0, 0.0, 0.0)
    assert wind.step(2.5, 0.001)[1] == pytest.approx(3.0)
    assert wind.step(3.5, 0.001)[1] == 0.0


def test_force_and_torque_impulses_change_momentum_as_expected():
    world = World()
    v = world.add_vehicle(THESIS, RigidState(p=(0.0, 0.0, 10.0)))
    v.body.spin_up(THESIS.hover_command)
    v.commands = [THESIS.hover_command] * 4
    world.impulses = [Impulse(0, start=0.5, duration=0.1, force=(10.0, 0.0, 0.0), torque=(0.0, 0.0, 0.354))]
    world.run(1.0)
    s = v.body.state
    assert s.v[0] == pytest.approx(10.0 * 0.1 / THESIS.mass, rel=0.01)
    assert s.w[2] == pytest.approx(0.354 * 0.1 / THESIS.inertia[2], rel=0.01)


def test_shove_moves_the_vehicle_by_the_displacement():
    world = World()
    v = world.add_vehicle(THESIS)  # resting on the ground
    world.shoves = [Shove(0, start=0.2, displacement=(1.0, -0.5, 0.0), duration=0.5)]
    world.run(0.45)
    mid = v.body.state.p
    assert 0.2 < mid[0] < 0.8  # part way through a 0.5 s pull
    world.run(1.0)
    p = v.body.state.p
    assert p[0] == pytest.approx(1.0, abs=1e-3) and p[1] == pytest.approx(-0.5, abs=1e-3)


def test_world_is_deterministic_for_a_seed():
    def fly(seed):
        world = World(seed=seed, wind=Wind(turbulence=1.0, seed=seed))
        af = custom_airframe(drag_linear=[0.3, 0.3, 0.3])
        v = world.add_vehicle(af, RigidState(p=(0.0, 0.0, 5.0)), mocap={"position_noise": 0.1})
        v.body.spin_up(af.hover_command)
        v.commands = [af.hover_command] * 4
        world.run(2.0)
        return v.body.state.p, v.mocap.maybe_sample(world.t + 1.0, v.body.state).p

    assert fly(3) == fly(3)
    assert fly(3) != fly(4)


# --- sleeping bodies (sitl/quadrotor.py: resting, motors off -> no integration) -----------------
def drop_and_settle(sleep=True, seconds=3.0):
    body = Quadrotor(THESIS, RigidState(p=(0.3, -0.2, 1.0 + resting_height(THESIS)), q=from_euler(0.2, -0.1, 0.5),
                                        w=(0.5, -0.3, 0.2)), sleep=sleep)
    run(body, seconds, [0.0] * 4)
    return body


def test_a_landed_vehicle_falls_asleep_and_its_state_is_frozen_bit_for_bit():
    body = drop_and_settle()
    assert body.sleeping and body.in_contact
    x, speeds, force = list(body._x), list(body.motor_speeds), body.specific_force()
    skipped = body.sleep_steps
    run(body, 5.0, [0.0] * 4)
    run(body, 1.0, [float("nan"), -0.2, 0.0, 0.0])  # NaN and negative commands are motors off too
    assert body.sleeping and body.sleep_steps == skipped + 6000
    assert body._x == x and body.motor_speeds == speeds and body.in_contact
    # the accelerometer still reads a resting body: what the never-sleeping body reads, about (0, 0, g)
    assert body.specific_force() == force
    awake = drop_and_settle(sleep=False, seconds=9.0)
    assert not awake.sleeping
    assert force == pytest.approx(awake.specific_force(), abs=1e-4)
    assert norm(tuple(a - b for a, b in zip(body.state.p, awake.state.p))) < 1e-5


def test_a_body_at_rest_from_the_start_sleeps_after_the_settle_time():
    from sitl.quadrotor import SLEEP_SETTLE_TIME
    body = Quadrotor(THESIS, RigidState(p=(0.0, 0.0, resting_height(THESIS))))
    run(body, SLEEP_SETTLE_TIME - 0.01, [0.0] * 4)
    assert not body.sleeping
    run(body, 0.02, [0.0] * 4)
    assert body.sleeping
    assert body.specific_force() == pytest.approx((0.0, 0.0, G), abs=1e-9)


def test_a_woken_body_takes_off_exactly_as_an_awake_body_from_the_same_state():
    sleeper = drop_and_settle()
    assert sleeper.sleeping
    twin = Quadrotor(THESIS, sleeper.state, sleep=False)  # the same state, never asleep
    twin.motor_speeds = list(sleeper.motor_speeds)
    never = drop_and_settle(sleep=False)  # the same drop, integrated all along
    climb = [0.75, 0.72, 0.75, 0.72]  # a little yaw torque too
    worst = 0.0
    for _ in range(1500):
        for body in (sleeper, twin, never):
            body.step(0.001, climb)
        assert sleeper._x == twin._x and sleeper.motor_speeds == twin.motor_speeds
        worst = max(worst, max(abs(a - b) for a, b in zip(sleeper._x, never._x)))
    assert not sleeper.sleeping and not sleeper.in_contact and sleeper.state.p[2] > 1.0
    assert sleeper.specific_force() == twin.specific_force()
    assert worst < 1e-5  # against the body that never slept: the micrometres frozen at sleep


def test_set_state_and_spin_up_wake_a_sleeping_body():
    body = drop_and_settle()
    s = body.state
    body.set_state(RigidState(p=(s.p[0] + 1.0, s.p[1], s.p[2]), v=s.v, q=s.q, w=s.w))
    assert not body.sleeping
    body.step(0.001, [0.0] * 4)
    assert body.state.p[0] == pytest.approx(s.p[0] + 1.0, abs=1e-6)
    run(body, 1.0, [0.0] * 4)
    assert body.sleeping
    body.spin_up(THESIS.hover_command)
    assert not body.sleeping
    body.step(0.001, [0.0] * 4)
    assert body.motor_speeds[0] > 100.0 and body.state.v[2] > 0.0  # spinning rotors lift it at once


def test_wind_force_and_torque_wake_a_sleeping_body():
    af = custom_airframe(drag_linear=[0.4, 0.4, 0.6])

    def asleep():
        body = Quadrotor(af, RigidState(p=(0.0, 0.0, resting_height(af))))
        run(body, 1.0, [0.0] * 4)
        assert body.sleeping
        return body

    for inputs in ({"wind": (8.0, 0.0, 0.0)}, {"force": (0.0, 3.0, 0.0)}, {"torque": (0.0, 0.0, 0.5)}):
        body = asleep()
        x, skipped = list(body._x), body.sleep_steps
        run(body, 0.2, [0.0] * 4, **inputs)
        assert not body.sleeping and body._x != x, inputs
        assert body.sleep_steps == skipped  # woken at the first step, integrated at every one
    # a calm world again: it settles and sleeps once more
    body = asleep()
    run(body, 0.2, [0.0] * 4, force=(0.0, 3.0, 0.0))
    run(body, 2.0, [0.0] * 4)
    assert body.sleeping


def test_world_shove_and_impulse_wake_sleeping_vehicles_and_sleep_can_be_disabled():
    world = World()
    a = world.add_vehicle(THESIS, name="a")
    b = world.add_vehicle(THESIS, RigidState(p=(3.0, 0.0, resting_height(THESIS))), name="b")
    world.run(1.0)
    assert a.body.sleeping and b.body.sleeping
    world.shoves = [Shove(0, start=1.2, displacement=(0.5, 0.0, 0.0), duration=0.2)]
    world.impulses = [Impulse(1, start=1.2, duration=0.05, force=(0.0, 0.0, 30.0))]
    world.run(0.45)
    assert not a.body.sleeping and not b.body.sleeping
    assert a.body.state.p[0] == pytest.approx(0.5, abs=1e-3)
    assert b.body.state.v[2] != 0.0
    world.run(3.0)
    assert a.body.sleeping and b.body.sleeping  # back at rest
    calm = World(sleep=False)
    v = calm.add_vehicle(THESIS)
    calm.run(2.0)
    assert not v.body.sleeping and v.body.sleep_steps == 0


def test_sleeping_is_reproducible_in_a_world():
    def fly(sleep):
        world = World(seed=5, sleep=sleep)
        v = world.add_vehicle(THESIS, RigidState(p=(0.0, 0.0, 0.8), q=from_euler(0.3, 0.0, 0.0)))
        world.run(2.0)
        asleep_at = v.body.sleep_steps
        v.commands = [0.7] * 4
        world.run(1.0)
        return v.body.state, asleep_at, [e for _, e in v.events]

    first, second = fly(True), fly(True)
    assert first == second and first[1] > 0
    awake = fly(False)
    assert awake[1] == 0 and awake[2] == first[2] == ["touchdown", "liftoff"]
    assert norm(tuple(x - y for x, y in zip(first[0].p, awake[0].p))) < 1e-4


@pytest.mark.parametrize("deck", [False, True])
def test_vehicle_by_vehicle_steps_are_the_world_steps_bit_for_bit(deck):
    """begin_steps / step_vehicle in any vehicle order / end_steps (how the HIL server integrates
    each vehicle as its flight stack answers) equals calling step() as often, to the last bit:
    turbulent wind, impulses, shoves, ground contact, a ground target (deck: and a vehicle riding
    a second target's moving deck)."""
    import random

    from sitl.targets import GroundTarget

    def make():
        world = World(seed=3, wind=Wind((1.0, -0.5, 0.0), [Gust(0.05, 0.1, (2.0, 0.0, 0.0))], turbulence=0.8,
                                        seed=3))
        af = load_airframe("ardrone2")  # drag: the wind matters
        for i, z in enumerate((0.0, 1.0, 2.0)):
            world.add_vehicle(af, RigidState(p=(3.0 * i, 0.0, z if z else resting_height(af))))
        world.impulses = [Impulse(1, 0.03, 0.05, (0.5, 0.0, 0.0), (0.0, 0.01, 0.0))]
        world.shoves = [Shove(2, 0.1, (0.2, 0.0, 0.0), 0.05)]
        world.add_target(GroundTarget(waypoints=[(5.0, 0.0)], speed=1.0))
        if deck:
            world.add_vehicle(af, RigidState(p=(6.0, 3.0, 0.25 + resting_height(af))))
            world.add_target(GroundTarget(position=(6.0, 3.0), velocities=[(0.1, 0.5, 0.0)], deck_height=0.25,
                                          deck_radius=0.5))
        return world

    def snapshot(world):
        return [(v.body.state, tuple(v.body.motor_speeds), v.body.in_contact, tuple(v.events)) for v in world.vehicles] + [
            (world.t, world.steps, [target.p for target in world.targets])]

    rng = random.Random(1)
    stepped, planned = make(), make()
    for tick in range(100):
        commands = [[rng.uniform(0.0, 0.9) for _ in range(4)] for _ in range(3)] + [[0.0] * 4] * deck
        for world in (stepped, planned):
            for vehicle, u in zip(world.vehicles, commands):
                vehicle.commands = list(u)
        for _ in range(4):
            stepped.step()
        plan = planned.begin_steps(4)
        n = len(planned.vehicles)
        for i in rng.sample(range(n), n):
            planned.step_vehicle(i, plan)
        planned.end_steps(plan)
        assert snapshot(planned) == snapshot(stepped), tick
    if deck:
        assert stepped.vehicles[3].on_deck == 1 and stepped.vehicles[3].body.state.v[0] > 0.4  # riding
