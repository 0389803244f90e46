"""Ground targets and sensor models."""

import math

import pytest

from sitl.body import RigidState
from sitl.sensors import Barometer, Gps, Mocap, geodetic_to_local, local_to_geodetic, pressure_at
from sitl.targets import GroundTarget
from sitl.world import World


def drive(target, seconds, dt=0.01):
    t = 0.0
    for _ in range(int(round(seconds / dt))):
        target.step(t, dt)
        t += dt
    return target


def test_target_follows_waypoints_at_its_speed():
    ugv = GroundTarget(position=(0.0, 0.0), waypoints=[(3.0, 0.0), (3.0, 4.0)], speed=1.0, start=1.0)
    drive(ugv, 1.0)
    assert ugv.p == (0.0, 0.0, 0.0)  # waits for its start time
    drive_more = ugv
    t = 1.0
    for _ in range(500):  # 5 s at 1 m/s: 3 m along x then 2 m along y
        drive_more.step(t, 0.01)
        t += 0.01
    assert ugv.p[0] == pytest.approx(3.0, abs=1e-6) and ugv.p[1] == pytest.approx(2.0, abs=0.011)
    assert math.hypot(ugv.v[0], ugv.v[1]) == pytest.approx(1.0, rel=1e-6)
    assert ugv.heading == pytest.approx(math.pi / 2)
    for _ in range(400):
        ugv.step(t, 0.01)
        t += 0.01
    assert ugv.p[:2] == pytest.approx((3.0, 4.0)) and ugv.v == (0.0, 0.0, 0.0)


def test_looping_target_keeps_going_round():
    square = [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)]
    ugv = drive(GroundTarget(waypoints=square, speed=0.5, loop=True), 10.0)  # 5 m = one lap + 1 m
    assert ugv.p[0] == pytest.approx(1.0, abs=0.01) and ugv.p[1] == pytest.approx(0.0, abs=0.01)


def test_timed_and_velocity_scripts():
    timed = drive(GroundTarget(timed=[(0.0, 0.0, 0.0), (2.0, 2.0, -2.0)]), 1.0)
    assert timed.p[:2] == pytest.approx((1.0, -1.0))
    vel = drive(GroundTarget(velocities=[(0.0, 1.0, 0.0), (1.0, 0.0, -0.5)]), 3.0)
    assert vel.p[:2] == pytest.approx((1.0, -1.0), abs=0.02)


def test_world_moves_targets_with_its_clock():
    world = World()
    ugv = world.add_target(GroundTarget(waypoints=[(10.0, 0.0)], speed=2.0))
    world.run(1.5)
    assert ugv.p[0] == pytest.approx(3.0, abs=1e-6)


def test_uniform_mocap_noise_is_bounded_like_the_thesis():
    mocap = Mocap(seed=5, rate=100.0, position_noise=0.5, noise="uniform")
    state = RigidState(p=(1.0, 2.0, 3.0))
    errors = []
    for i in range(2000):
        sample = mocap.maybe_sample(i * 0.01, state)
        errors.extend(a - b for a, b in zip(sample.p, state.p))
    assert max(errors) <= 0.5 and min(errors) >= -0.5
    assert max(errors) > 0.49 and min(errors) < -0.49
    # Uniform on +/-0.5 has standard deviation 0.5/sqrt(3).
    sd = math.sqrt(sum(e * e for e in errors) / len(errors))
    assert sd == pytest.approx(0.5 / math.sqrt(3.0), rel=0.05)


def test_mocap_rate():
    mocap = Mocap(seed=1, rate=100.0)
    hits = sum(mocap.maybe_sample(i * 0.001, RigidState()) is not None for i in range(1000))
    assert hits == 100


def test_gps_geodetic_round_trip_and_axes():
    origin = (49.4, 2.8, 40.0)
    lat, lon, alt = local_to_geodetic((100.0, 50.0, 10.0), origin)
    assert lat > origin[0] and lon < origin[1] and alt == 50.0  # x north, y west
    assert geodetic_to_local(lat, lon, alt, origin) == pytest.approx((100.0, 50.0, 10.0), abs=1e-6)
    gps = Gps(seed=1, origin=origin)
    sample = gps.maybe_sample(0.0, RigidState(p=(100.0, 50.0, 10.0)))
    assert (sample.lat, sample.lon) == pytest.approx((lat, lon))


def test_barometer_pressure_falls_with_height():
    baro = Barometer(seed=1, origin_alt=0.0)
    low = baro.maybe_sample(0.0, RigidState(p=(0.0, 0.0, 0.0)))
    high = baro.maybe_sample(1.0, RigidState(p=(0.0, 0.0, 100.0)))
    assert low.pressure == pytest.approx(1013.25)
    assert low.pressure - high.pressure == pytest.approx(12.0, rel=0.05)  # ~12 hPa per 100 m
    assert pressure_at(0.0) > pressure_at(1000.0)


def noisy_world(noise=0.5, dropouts=((1.0, 2.0),), seed=3):
    from sitl.scenario import build_world, world_from_dict
    return build_world(world_from_dict({"seed": seed, "vehicles": [{}], "targets": [{
        "waypoints": [[20.0, 0.0]], "speed": 1.0, "report_noise": noise,
        "report_dropouts": [list(d) for d in dropouts]}]}, "noisy"))


def heard_reports(world, seconds=3.0):
    """(t, truth, ContactReports) at every control tick of the in-process bridge's broadcast."""
    from firmware_bridge.local import LocalSim
    sim = LocalSim(world, 250.0)
    out = []
    while world.t < seconds:
        out.append((world.t, world.targets[0].p, sim.target_reports(world.t)))
        sim.step()
    return out


def test_target_reports_carry_seeded_uniform_noise_and_dropouts_while_the_world_keeps_the_truth():
    from vocabulary.geodesy import geodetic_to_local
    rows = heard_reports(noisy_world())
    errors, beats_in_gap = [], 0
    for t, truth, reports in rows:
        for r in reports:
            if r.lat is None:
                beats_in_gap += 1.0 <= t < 2.0
                continue
            assert not 1.0 <= t < 2.0, "a position report in the dropout"
            p = geodetic_to_local(r.lat, r.lon, r.alt, (0.0, 0.0, 0.0))
            errors += [p[0] - truth[0], p[1] - truth[1]]
            assert t == 0.0 or r.v == pytest.approx((1.0, 0.0, 0.0), abs=1e-9)  # the true velocity
    assert len(errors) == 2 * 20  # 10 Hz over the 2 s outside the dropout
    assert max(map(abs, errors)) <= 0.5 + 1e-6 and math.sqrt(sum(e * e for e in errors) / len(errors)) > 0.2
    assert beats_in_gap == 1  # its HEARTBEAT (1 Hz) goes on
    clean = noisy_world(noise=0.0, dropouts=())
    clean.run(3.0)
    world = noisy_world()
    world.run(3.0)
    assert world.targets[0].p == clean.targets[0].p  # the noise is in the reports only
    again = [[(r.lat, r.lon) for r in reports] for _, _, reports in heard_reports(noisy_world())]
    assert again == [[(r.lat, r.lon) for r in reports] for _, _, reports in rows]  # seeded
    other = [[(r.lat, r.lon) for r in reports] for _, _, reports in heard_reports(noisy_world(seed=4))]
    assert other != again


def test_the_hil_servers_target_messages_skip_positions_in_a_dropout():
    from sitl.hil_server import HilServer
    from vocabulary import mavlink_codec as codec
    server = HilServer(noisy_world(), base_port=0)
    sent = {t: [m.id for _, messages in server._target_messages(t) for m, _ in messages] for t in (0.0, 1.1, 1.5, 2.5)}
    pos, local, beat = codec.GLOBAL_POSITION_INT.id, codec.LOCAL_POSITION_NED.id, codec.HEARTBEAT.id
    assert sent == {0.0: [beat, pos, local], 1.1: [beat], 1.5: [], 2.5: [beat, pos, local]}
