"""Hand-toss metrics: the physical feasibility bound on hand-computed throws, the per-trial metrics on
synthetic logs (recovered, crashed by each named limit, altitude loss, stage times), the figures."""

from __future__ import annotations

import math
import random
from types import SimpleNamespace

import numpy as np
import pytest

from companion.quat import from_axis_angle
from missions import toss_metrics as tm
from missions.runner import is_thrown
from missions.toss_feasibility import (DETECTION_DELAY, FLOOR, SPIN_UP_FACTOR, Throw, authority, bang_bang_time,
                                       draw_throw, feasible_fraction, toss_feasibility, uniform_attitude)
from missions.toss_plots import (plot_toss, plot_toss_campaign, toss_campaign_figure, toss_euler_figure,
                                 toss_instants, toss_quaternion_figure, toss_timeline_figure)
from sitl.airframe import load_airframe

LEVEL = (1.0, 0.0, 0.0, 0.0)
G = 9.81


# ------------------------------------------------------------------------------ feasibility bound


def test_bang_bang_time_is_two_root_theta_over_alpha():
    # half the way accelerating at alpha, half braking: theta/2 = alpha (t/2)^2 / 2
    assert bang_bang_time(math.pi, 4.0) == pytest.approx(2.0 * math.sqrt(math.pi / 4.0))
    assert bang_bang_time(0.0, 4.0) == 0.0


def test_alpha_and_brake_come_from_the_rotors_and_inertia():
    af = load_airframe("thesis_quad")  # 4 rotors at +-0.25 m, f_max = k_T omega_max^2, J_xx = 0.177
    f_max = 7.872e-6 * 900.0 ** 2
    auth = authority(af)
    assert auth.alpha == pytest.approx(2 * 0.25 * f_max / 0.177)  # two rotors on one side at f_max
    assert auth.brake == pytest.approx((4 * f_max / (1.3 * G) - 1.0) * G)
    assert auth.spin_up == pytest.approx(SPIN_UP_FACTOR * 0.02)


def test_level_still_high_release_is_feasible_with_the_hand_computed_margin():
    af = load_airframe("ardrone2")
    r = toss_feasibility(Throw(1.8, (0.0, 0.0, 3.0), LEVEL, (0.0, 0.0, 0.0)), af)
    t_on = DETECTION_DELAY + SPIN_UP_FACTOR * 0.04
    assert (r.t_stop, r.t_turn) == (0.0, 0.0)
    assert r.t_upright == pytest.approx(t_on)
    # still rising at t_on (3 - g t_on > 0): the lowest point is the height then
    assert r.margin == pytest.approx(1.8 + 3.0 * t_on - 0.5 * G * t_on ** 2 - FLOOR)
    assert r.feasible


def test_upside_down_heavy_inertia_low_release_is_not_feasible():
    af = load_airframe("thesis_quad")
    auth = authority(af)
    r = toss_feasibility(Throw(1.0, (0.0, 0.0, 3.0), from_axis_angle((1.0, 0.0, 0.0), math.pi), (0.0, 0.0, 0.0)), af)
    assert r.tilt_turned == pytest.approx(math.pi)
    assert r.t_turn == pytest.approx(2.0 * math.sqrt(math.pi / auth.alpha))  # 0.84 s for alpha = 18 rad/s^2
    t = r.t_upright
    z, sink = 1.0 + 3.0 * t - 0.5 * G * t * t, G * t - 3.0
    assert r.margin == pytest.approx(z - sink ** 2 / (2.0 * auth.brake) - FLOOR)
    assert not r.feasible and r.margin < -1.0
    # the light airframe turns over in time from the same throw
    assert toss_feasibility(Throw(1.0, (0.0, 0.0, 3.0), from_axis_angle((1.0, 0.0, 0.0), math.pi),
                                  (0.0, 0.0, 0.0)), load_airframe("crazyflie")).feasible


def test_yaw_spin_does_not_count():
    af = load_airframe("ardrone2")
    still = toss_feasibility(Throw(1.2, (0.0, 0.0, 4.0), LEVEL, (0.0, 0.0, 0.0)), af)
    spinning = toss_feasibility(Throw(1.2, (0.0, 0.0, 4.0), LEVEL, (0.0, 0.0, 6 * math.pi)), af)  # 3 rev/s
    assert spinning.tilt_rate == pytest.approx(0.0, abs=1e-12)
    assert spinning.t_upright == pytest.approx(still.t_upright)
    assert spinning.margin == pytest.approx(still.margin)


def test_stopping_a_tumble_toward_level_leaves_less_to_turn_than_away_from_it():
    af = load_airframe("ardrone2")
    auth = authority(af)
    pitched = from_axis_angle((0.0, 1.0, 0.0), math.pi / 2)  # body z along inertial x
    rate = 5.0  # rad/s about body y: + tilts further, - back toward level
    turned = {}
    for sign in (1.0, -1.0):
        r = toss_feasibility(Throw(1.5, (0.0, 0.0, 4.0), pitched, (0.0, sign * rate, 0.0)), af)
        assert r.tilt_rate == pytest.approx(rate)
        assert r.t_stop == pytest.approx(rate / auth.alpha)
        assert r.tilt_on == pytest.approx(math.pi / 2 + sign * rate * r.t_on)  # torque-free: a steady turn
        turned[sign] = r.tilt_turned
        assert r.tilt_turned == pytest.approx(math.pi / 2 + sign * (rate * r.t_on + rate ** 2 / (2 * auth.alpha)))
    assert turned[-1.0] < turned[1.0]


def test_default_throws_separate_the_heavy_airframe_from_the_light_ones():
    rng = random.Random(3)
    q = uniform_attitude(rng)
    assert sum(c * c for c in q) == pytest.approx(1.0)
    throw = draw_throw(rng)
    assert 1.0 <= throw.height <= 1.8 and 3.0 <= throw.velocity[2] <= 6.0
    assert math.hypot(*throw.velocity[:2]) <= 2.0 and math.sqrt(sum(w * w for w in throw.rates)) <= 4 * math.pi
    assert feasible_fraction(load_airframe("crazyflie"), 300, seed=1) == 1.0
    assert feasible_fraction(load_airframe("ardrone2"), 300, seed=1) > 0.9
    assert feasible_fraction(load_airframe("thesis_quad"), 300, seed=1) < 0.5


# ------------------------------------------------------------------------------ per-trial metrics


def _toss_log(z_knots, tilt_knots, contact_below: float = 0.06, dt: float = 0.01, end: float = 4.0) -> dict:
    """A synthetic log: height and roll tilt piecewise linear through (t, value) knots, body rate the
    tilt's derivative, v_z the height's (backward differences: the slope the sample ends), in
    contact when z < contact_below."""
    t = np.linspace(0.0, end, int(round(end / dt)) + 1)
    z = np.interp(t, *zip(*z_knots))
    roll = np.radians(np.interp(t, *zip(*tilt_knots)))
    zeros = np.zeros_like(t)
    log = {"t": t, "p_x": zeros, "p_y": zeros, "p_z": z, "v_x": zeros, "v_y": zeros,
           "v_z": np.diff(z, prepend=z[0]) / dt, "q_w": np.cos(roll / 2), "q_x": np.sin(roll / 2), "q_y": zeros,
           "q_z": zeros, "w_x": np.diff(roll, prepend=roll[0]) / dt, "w_y": zeros, "w_z": zeros,
           "in_contact": (z < contact_below).astype(float)}
    for c in "wxyz":
        log[f"ref_q_{c}"] = log[f"q_{c}"] if c != "x" else zeros
    log["ref_q_w"] = np.ones_like(t)
    return log


RELEASE = [(1.0, "release")]
# released at 1.5 m, up to 1.95 m, sinks to 1.2 m at t = 2 s, then climbs gently: recovered
RECOVERING_Z = [(0.0, 1.5), (1.0, 1.5), (1.3, 1.95), (1.6, 1.9), (2.0, 1.2), (4.0, 1.4)]
RIGHTING_TILT = [(0.0, 90.0), (1.0, 90.0), (1.4, 0.0), (4.0, 0.0)]


def test_a_recovered_toss():
    log = _toss_log(RECOVERING_Z, RIGHTING_TILT)
    m = tm.toss_metrics(log, RELEASE, load_airframe("ardrone2"))
    assert m["released_at"] == 1.0
    assert m["recovered"] and not m["crashed"]
    assert m["initial_tilt_deg"] == pytest.approx(90.0)
    # tilt under 30 deg from t = 1.27 s, but the tilt rate (225 deg/s) stays until 1.4 s
    assert m["t_upright"] == pytest.approx(0.41, abs=0.011)
    # the sink toward 1.2 m (-1.75 m/s) ends at t = 2 s; from then on steady
    assert m["t_recovered"] == pytest.approx(1.01, abs=0.011)
    assert m["altitude_loss"] == pytest.approx(0.3, abs=1e-6)
    assert m["peak_rate_dps"] == pytest.approx(225.0, rel=0.01)
    assert "feasible" in m and "feasible_margin" in m
    line = tm.summary_line(m)
    assert line.startswith("toss: recovered in 1.01 s, lost 0.30 m")


def test_crash_by_tilt_and_by_sink_speed_and_a_gentle_touchdown():
    tipped = tm.toss_metrics(_toss_log([(0.0, 1.5), (1.0, 1.5), (2.0, 0.05), (4.0, 0.05)], [(0.0, 90.0)]), RELEASE)
    assert tipped["crashed"] and not tipped["recovered"]
    assert tipped["altitude_loss"] == pytest.approx(1.45, abs=1e-6)
    for sink, crashed in ((tm.CRASH_SINK_SPEED + 0.3, True), (tm.CRASH_SINK_SPEED - 0.3, False)):
        z = [(0.0, 1.5), (1.0, 1.5), (1.0 + 1.45 / sink, 0.05), (4.0, 0.05)]
        m = tm.toss_metrics(_toss_log(z, [(0.0, 0.0)], contact_below=0.0501), RELEASE)
        assert m["crashed"] is crashed, sink
    # resting upright on the ground is not a recovery: it must be airborne
    assert not m["recovered"]


def test_the_hand_is_not_the_ground_and_time_starts_at_the_release():
    # held still for 1 s before the release: no crash, no upright or recovery before it
    log = _toss_log(RECOVERING_Z, [(0.0, 0.0), (1.0, 0.0), (4.0, 0.0)])
    m = tm.toss_metrics(log, RELEASE)
    assert m["t_upright"] == pytest.approx(0.0) and m["t_recovered"] > 0.9
    assert tm.toss_metrics(log)["released_at"] == 0.0  # no release event: from the log's start


def test_stage_times_from_the_timeline_or_the_stage_column():
    log = _toss_log(RECOVERING_Z, RIGHTING_TILT)
    log["tm_THR_STAGE"] = np.select([log["t"] < 0.9, log["t"] < 1.02, log["t"] < 1.3, log["t"] < 2.5],
                                    [1.0, 2.0, 3.0, 4.0], 5.0)
    m = tm.toss_metrics(log, RELEASE)
    assert m["stage_launched"] == pytest.approx(-0.1, abs=1e-9)  # detected during the push
    assert m["stage_free_fall"] == pytest.approx(0.02, abs=1e-9)
    assert m["stage_recovered"] == pytest.approx(1.5, abs=1e-9)
    assert m["stage_handed_over"] is None
    timeline = {"launched": 0.95, "motors_on": 0.96, "free_fall": 1.01, "recovered": 2.2}
    m = tm.toss_metrics(log, RELEASE, timeline=timeline)
    assert m["stage_motors_on"] == pytest.approx(-0.04) and m["stage_recovered"] == pytest.approx(1.2)
    assert m["stage_upright"] is None


def test_only_a_throwing_hand_makes_a_toss():
    assert is_thrown(SimpleNamespace(hand={"profile": "throw"}))
    assert is_thrown(SimpleNamespace(hand=SimpleNamespace(profile="throw")))
    assert not is_thrown(SimpleNamespace(hand={"profile": "carry"}))
    assert not is_thrown(SimpleNamespace())


# ------------------------------------------------------------------------------ figures


@pytest.mark.filterwarnings("error::UserWarning")
def test_toss_figures_are_written_with_their_panels(tmp_path):
    log = _toss_log(RECOVERING_Z, RIGHTING_TILT)
    t = log["t"]
    log["tm_THR_GMU"] = np.tanh(20 * np.clip(t - 0.9, 0, None))
    log["tm_THR_GA"] = np.where((t > 1.0) & (t < 1.5), 0.0, 1.0)
    log["tm_THR_GR"] = np.tanh(2 * np.clip(t - 1.5, 0, None))
    m = tm.toss_metrics(log, RELEASE, timeline={"motors_on": 0.92, "free_fall": 1.02, "recovered": 2.1})
    assert [label for _, label in toss_instants(m)] == ["motors on", "free fall detected", "recovery achieved"]
    assert len(toss_timeline_figure(log, m).axes) == 4
    assert len(toss_quaternion_figure(log, m).axes) == 4
    assert len(toss_euler_figure(log, m).axes) == 3
    paths = plot_toss(log, m, tmp_path / "toss.png", title="synthetic toss")
    assert [p.name for p in paths] == ["toss_timeline.png", "toss_quaternion.png", "toss_euler.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000


@pytest.mark.filterwarnings("error::UserWarning")
def test_campaign_summary(tmp_path):
    rng = random.Random(0)
    rows = [{"method": method, "initial_tilt_deg": rng.uniform(0, 180), "initial_rate_dps": rng.uniform(0, 720),
             "success": rng.random() < p, "altitude_loss": rng.uniform(0, 1), "feasible": rng.random() < 0.9}
            for method, p in (("thesis", 0.9), ("baseline", 0.6)) for _ in range(60)]
    assert len(toss_campaign_figure(rows).axes) == 4
    out = plot_toss_campaign(rows, tmp_path / "c" / "campaign.png", title="campaign")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    with pytest.raises(ValueError):
        toss_campaign_figure([])


# ------------------------------------------------------------------------------ in the runner and the CLI


def test_a_thrown_vehicle_gets_toss_metrics_and_the_mode_telemetry_in_its_log():
    from missions.runner import run_scenario
    from missions.scenario import load_scenario
    scenario = load_scenario("toss")  # ardrone2 released at [170, 20, 0] deg, rates (2, -3, 6) rad/s
    result = run_scenario(scenario, duration=2.5)
    name = scenario.vehicles[0].name
    m, log = result.metrics[name], result.logs[name]
    (release,) = [t for t, e in result.events[name] if e == "release"]
    assert m["released_at"] == release > 1.0  # the hand throws 1 s after arming
    assert m["initial_tilt_deg"] == pytest.approx(math.degrees(math.acos(math.cos(math.radians(170))
                                                                         * math.cos(math.radians(20)))), abs=1.0)
    assert m["initial_rate_dps"] == pytest.approx(math.degrees(7.0), abs=2.0)
    assert m["release_height"] == pytest.approx(1.8, abs=0.02)
    assert isinstance(m["feasible"], bool) and math.isfinite(m["feasible_margin"])
    assert m["stage_launched"] is not None and m["stage_launched"] < m["stage_free_fall"]
    for column in ("tm_THR_STAGE", "tm_THR_GMU", "tm_THR_GA", "tm_THR_GR"):
        assert column in log and log[column].size == log["t"].size
    held = log["t"] < release - 0.5
    assert np.all(log["tm_THR_STAGE"][held] == 1.0)  # waiting in the hand
    assert np.nanmax(log["tm_THR_GMU"]) > 0.5


def test_quatstack_run_plot_of_a_toss_writes_the_toss_figures(tmp_path, capsys):
    from missions.cli import main
    assert main(["run", "toss", "--duration", "5.5", "--quiet", "--plot", str(tmp_path / "toss.png")]) == 0
    out = capsys.readouterr().out
    assert "\n    toss: " in out and " lost " in out  # the summary's toss line
    for stem in ("toss", "toss_timeline", "toss_quaternion", "toss_euler"):
        path = tmp_path / f"{stem}.png"
        assert f"plot: {path}" in out and path.stat().st_size > 10_000


def test_the_toss_campaign_draws_the_documented_default_throws(tmp_path):
    from missions.campaign import load_campaign, trial_scenario, trial_specs
    from missions.toss_plots import plot_campaign_summary
    campaign = load_campaign("toss_campaign")
    assert campaign.summary["plot"] == "toss" and str(campaign.success) == "recovered"
    for spec in trial_specs(0, 20):
        scenario, _ = trial_scenario(campaign, spec.seed)
        (v,) = scenario.vehicles
        hand = v.hand
        assert v.mode == "THROW" and hand["profile"] == "throw"
        assert 1.0 <= v.position[2] <= 1.8
        assert 3.0 <= hand["release_velocity"][2] <= 6.0 and math.hypot(*hand["release_velocity"][:2]) <= 2.0
        assert math.sqrt(sum(w * w for w in hand["release_rates"])) <= 4 * math.pi + 1e-9  # 720 deg/s
    rows = [{"initial_tilt_deg": 10.0 * i, "initial_rate_dps": 30.0 * i, "success": i % 3 > 0, "altitude_loss": 0.1 * i,
             "feasible": True} for i in range(18)]
    out = plot_campaign_summary(SimpleNamespace(name="toss_campaign"), rows, tmp_path / "summary.png")
    assert out.stat().st_size > 10_000
