"""The target filter (companion/target_estimate.py): it removes the reports' noise, bridges
dropouts, follows an accelerating target with the constant-acceleration model, gives up after
TGT_TOUT, and tracks the target the parameters choose."""

import math
import random

import pytest

from companion.contacts import Contacts
from companion.params import ParamSet
from companion.target_estimate import PARAMS, TargetTracker
from companion.vehicle import Vehicle
from missions.runner import vehicle_model
from sitl.airframe import load_airframe

RATE = 10.0  # Hz: the simulator's GLOBAL_POSITION_INT of a target
NOISE = 0.5  # m: uniform ±


def fly(path, seconds, params=None, noise=NOISE, dropouts=(), seed=1, sysid=200):
    """Reports of path(t) -> (x, y) at RATE with uniform noise, skipped in the dropouts; the
    tracker asked at every report slot. Returns [(t, estimate, truth, report or None)]."""
    rng = random.Random(seed)
    tracker = TargetTracker(ParamSet(PARAMS, params))
    contacts = Contacts()
    contacts.heard(0.0, sysid, kind=10)
    rows = []
    for k in range(int(seconds * RATE) + 1):
        t = k / RATE
        x, y = path(t)
        report = None
        if not any(t0 <= t < t1 for t0, t1 in dropouts):
            report = (x + rng.uniform(-noise, noise), y + rng.uniform(-noise, noise), 0.0)
            contacts.heard(t, sysid, p=report, v=None)
        rows.append((t, tracker.update(t, contacts), (x, y), report))
    return rows


def horizontal_error(p, truth):
    return math.hypot(p[0] - truth[0], p[1] - truth[1])


def rms(values):
    return math.sqrt(sum(v * v for v in values) / len(values))


def circle(t):  # 1 m/s on a 5 m circle: the target turns all the time
    return 5.0 * math.cos(t / 5.0), 5.0 * math.sin(t / 5.0)


def test_the_filter_removes_most_of_the_reports_noise():
    rows = fly(circle, 40.0)[50:]  # after the first 5 s
    reports = rms([horizontal_error(r, truth) for _, _, truth, r in rows])
    estimates = rms([horizontal_error(e.p, truth) for _, e, truth, _ in rows])
    assert reports == pytest.approx(0.41, abs=0.03)  # a uniform ±0.5 m on two axes
    assert estimates < 0.5 * reports
    speed_error = rms([math.hypot(e.v[0] + math.sin(t / 5.0), e.v[1] - math.cos(t / 5.0)) for t, e, _, _ in rows])
    assert speed_error < 0.35  # m/s: the velocity the tracking modes feed forward, from positions only


def test_a_one_second_dropout_is_bridged_with_a_bounded_error():
    rows = fly(circle, 30.0, dropouts=[(20.0, 21.0)])
    gap = [(e, truth) for t, e, truth, _ in rows if 20.0 <= t < 21.0]
    assert all(e is not None for e, _ in gap)
    assert max(e.age for e, _ in gap) == pytest.approx(1.0, abs=0.11)
    assert max(horizontal_error(e.p, truth) for e, truth in gap) < 0.4
    assert gap[-1][0].sigma_p > gap[0][0].sigma_p  # it knows it is less sure
    # holding the last report instead would be 1 m off at the end of the gap
    _, last_report = next((e, r) for t, e, _, r in rows if t == pytest.approx(19.9))
    assert horizontal_error(last_report, gap[-1][1]) > 0.7


def accelerating(t):  # from rest, 1 m/s^2 along x after 2 s (a car pulling away)
    s = max(0.0, t - 2.0)
    return 0.5 * s * s, 1.0


@pytest.mark.parametrize("noise", [0.05, NOISE])
def test_the_constant_acceleration_model_follows_an_accelerating_target(noise):
    errors = {}
    for model in (0, 1):
        rows = fly(accelerating, 10.0, params={"TGT_MODEL": model}, noise=noise)
        late = [(t, e, truth) for t, e, truth, _ in rows if t >= 5.0]
        errors[model] = (rms([horizontal_error(e.p, truth) for _, e, truth in late]),
                         rms([abs(e.v[0] - (t - 2.0)) for t, e, _ in late]))
    (cv_p, cv_v), (ca_p, ca_v) = errors[0], errors[1]
    # constant velocity lags the growing speed (and so the position); constant acceleration does not
    assert ca_v < 0.5 * cv_v
    assert ca_p < 0.8 * cv_p
    assert ca_p < (0.05 if noise < 0.1 else 0.25)


def test_the_target_is_lost_after_tgt_tout_and_a_new_report_starts_a_new_track():
    tracker = TargetTracker(ParamSet(PARAMS, {"TGT_TOUT": 1.5}))
    contacts = Contacts()
    contacts.heard(0.0, 201, kind=10)
    for k in range(30):
        contacts.heard(k * 0.1, 201, p=(k * 0.1, 0.0, 0.0))
        tracker.update(k * 0.1, contacts)
    coasting = tracker.update(2.9 + 1.4, contacts)
    assert coasting is not None and coasting.p[0] == pytest.approx(4.3, abs=0.05)
    assert tracker.update(2.9 + 1.6, contacts) is None and tracker.last is None
    contacts.heard(10.0, 201, p=(-3.0, 2.0, 0.0))
    fresh = tracker.update(10.0, contacts)
    assert fresh.age == 0.0 and fresh.p == pytest.approx((-3.0, 2.0, 0.0))
    assert fresh.v == (0.0, 0.0, 0.0)  # not the old track's velocity carried over the gap


def test_the_tracked_target_is_the_follow_me_sender_else_the_lowest_ground_vehicle_else_tgt_sysid():
    params = ParamSet(PARAMS)
    tracker = TargetTracker(params)
    contacts = Contacts()
    assert tracker.update(0.0, contacts) is None
    contacts.heard(0.0, 2, kind=2, p=(9.0, 9.0, 5.0))  # a quadrotor: not a target
    assert tracker.update(0.0, contacts) is None
    contacts.heard(0.0, 202, kind=10, p=(2.0, 0.0, 0.0))
    contacts.heard(0.0, 201, kind=10, p=(1.0, 0.0, 0.0))
    assert tracker.update(0.0, contacts).sysid == 201
    contacts.heard(0.1, 255, p=(7.0, 0.0, 0.0), follow=True)  # a ground station's follow-me
    estimate = tracker.update(0.1, contacts)
    assert estimate.sysid == 255 and estimate.p[0] == pytest.approx(7.0)
    params.set("TGT_SYSID", 202)
    assert tracker.update(0.1, contacts).sysid == 202
    params.set("TGT_SYSID", 7)
    assert tracker.update(0.1, contacts) is None


def test_the_tgt_parameters_are_the_vehicles_and_its_context_tracker_reads_them_live():
    assert {p.name for p in PARAMS} <= {p.name for p in Vehicle.PARAMS}
    vehicle = Vehicle(vehicle_model(load_airframe("thesis_quad")))
    vehicle.params.set("TGT_SYSID", 203)
    vehicle.contacts.heard(0.0, 203, kind=1, p=(1.0, 2.0, 0.0))
    assert vehicle.ctx.target.update(0.0, vehicle.contacts).sysid == 203


def test_a_filter_asked_less_often_than_reports_arrive_takes_in_every_report():
    rng = random.Random(4)
    trackers = [TargetTracker(ParamSet(PARAMS)) for _ in range(2)]
    contacts = Contacts()
    for k in range(100):
        t = k / RATE
        contacts.heard(t, 200, kind=10, p=(t + rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 0.0))
        trackers[0].update(t, contacts)  # every report
        if k % 5 == 4:
            trackers[1].update(t, contacts)  # at 2 Hz
    every, sometimes = (tracker.update(10.0, contacts) for tracker in trackers)
    assert every.p == pytest.approx(sometimes.p, abs=1e-12) and every.v == pytest.approx(sometimes.v, abs=1e-12)


def test_after_the_flight_clock_went_back_only_the_new_reports_count():
    tracker = TargetTracker(ParamSet(PARAMS))
    contacts = Contacts()
    for k in range(10):  # 5.0 .. 5.9 s, then the clock restarts at 0
        contacts.heard(5.0 + k / RATE, 200, kind=10, p=(10.0 + k / RATE, 0.0, 0.0))
        tracker.update(5.0 + k / RATE, contacts)
    for k in range(3):
        contacts.heard(k / RATE, 200, p=(-2.0, 1.0, 0.0))
        estimate = tracker.update(k / RATE, contacts)
        assert estimate.p == pytest.approx((-2.0, 1.0, 0.0), abs=1e-6) and estimate.age == 0.0
