"""The GESTURE mode (companion/modes/gesture.py) flown in lockstep SITL by the runner: an armband
stream from the synthetic generator (missions/armband_script.py) or a shipped recording, a joystick
(MANUAL_CONTROL samples) and MAV_CMD_USER_1 fed mid-flight through the runner's on_tick hook."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.mavlink_server import ManualControl
from companion.modes.base import ModeCommand
from companion.modes.gesture import MAV_CMD_USER_1
from companion.quat import euler_zyx
from companion.reports import RESULT_ACCEPTED, RESULT_DENIED
from missions.gesture_metrics import altitude_loss, count_loops, heading_jumps, headings
from missions.plots import save_figure
from missions.runner import run_scenario
from missions.scenario import load_scenario, scenario_from_dict
from vocabulary.toml_schema import ConfigError

START = 2.0  # flight time of the first armband sample: the climb to GST_ALT is over by then
UNLOCK = "rest for 1; double_tap; rest for 1"


def scenario(script: str, duration: float, params: dict | None = None, airframe: str = "ardrone2"):
    return scenario_from_dict({"name": "gesture_test", "duration": duration, "seed": 1, "vehicles": [{
        "airframe": airframe, "position": [0.0, 0.0, 0.0], "mode": "GESTURE", "params": params or {},
        "armband": {"script": script, "start": START}}]}, "gesture_test.toml")


def fly(script: str, duration: float, params=None, on_tick=None, cut: float | None = None):
    """Run the script; cut: the band goes silent from that script time on (mid-gesture)."""
    sc = scenario(script, duration, params)
    band = sc.vehicles[0].armband
    if cut is not None:
        band["samples"] = [s for s in band["samples"] if s.t < cut]
    result = run_scenario(sc, on_tick=on_tick)
    name = next(iter(result.logs))
    return result, result.logs[name]


def texts(pilot_or_result) -> list[str]:
    vehicle = pilot_or_result.vehicle
    return [e.text for e in vehicle.events if e.kind == "text"]


def window(log, start, end):
    return (log["t"] >= start + START) & (log["t"] <= end + START)


def attitude(log, mask=None) -> np.ndarray:
    q = np.stack([log[k] for k in ("q_w", "q_x", "q_y", "q_z")], axis=1)
    return q if mask is None else q[mask]


def unwrapped_heading(log) -> np.ndarray:
    return headings(attitude(log))


def keep_pilots(store):
    def hook(t, pilots):
        store["pilot"] = pilots[0]
    return hook


def test_session_recording_limits_cut_off_and_two_turns_without_heading_jump():
    """The shipped session: the reference saturates at +-15 deg on both sides of both axes, the dropped
    arm levels it, the altitude is held, and the two full turns fly without a heading jump."""
    result = run_scenario(load_scenario("gesture_session"))
    log = next(iter(result.logs.values()))
    assert not result.metrics[next(iter(result.metrics))]["crashed"]
    thm, thr, phr = log["tm_GST_THM"], log["tm_GST_THR"], log["tm_GST_PHR"]
    assert thr.max() == pytest.approx(15.0) and thr.min() == pytest.approx(-15.0)
    assert np.all(np.abs(thr) <= 15.0 + 1e-9) and np.all(np.abs(phr) <= 15.0 + 1e-9)
    assert phr.max() > 5.0 and phr.min() < -5.0  # 30 deg of roll: S (0.52 rad)^3 = 6.6 deg, both ways
    dropped = thm > 60.0
    assert dropped.sum() > 50 and np.all(thr[dropped] == 0.0)  # (4.14): the dropped arm levels it
    flying = log["t"] > 6.0
    assert np.all(np.abs(log["p_z"][flying] - 1.5) < 0.35)  # the vertical channel holds GST_ALT
    psi = unwrapped_heading(log)
    turns = log["t"] > 28.0
    assert math.degrees(psi[-1] - psi[turns][0]) == pytest.approx(720.0, abs=15.0)
    assert math.degrees(heading_jumps(attitude(log))) < 1.0  # per 4 ms tick: no jump
    assert log["tm_GST_PSR"].max() == pytest.approx(720.0, abs=5.0)


def test_band_silent_past_timeout_locks_level_holds_yaw_and_position():
    store = {}
    cut = 2.3 + 2.0 + 2.0  # mid-tilt: the last sample
    _, log = fly(UNLOCK + "; yaw 60 for 2; tilt forward 30 for 4; rest for 4", 13.0, on_tick=keep_pilots(store),
                 cut=cut)
    t = log["t"]
    cut += START
    before, after = (t > cut - 0.5) & (t < cut), t > cut + 0.5 + 0.05
    assert np.all(log["tm_GST_LOCK"][before] == 0) and log["tm_GST_THR"][before].max() > 1.0
    assert np.all(log["tm_GST_LOCK"][after] == 1) and np.all(log["tm_GST_THR"][after] == 0.0)
    assert "Gesture: locked (band lost)" in texts(store["pilot"])
    psi = np.degrees(unwrapped_heading(log))
    assert np.all(np.abs(psi[after] - 60.0) < 3.0)  # the heading held
    late = t > t[-1] - 1.0
    speed = np.hypot(log["v_x"][late], log["v_y"][late])
    assert np.hypot(log["v_x"], log["v_y"])[before].max() > 0.5  # flying when the band went silent
    assert speed.max() < 0.1  # stopped at a point, not drifting on
    assert np.ptp(log["p_x"][late]) < 0.1


def test_band_taken_off_locks_level_and_holds_yaw():
    store = {}
    _, log = fly(UNLOCK + "; yaw 45 for 2; tilt right 35 for 3; off for 4", 12.0, on_tick=keep_pilots(store))
    off = log["t"] > START + 2.3 + 2.0 + 2.9 + 0.1
    assert np.all(log["tm_GST_LOCK"][off] == 1) and np.all(log["tm_GST_PHR"][off] == 0.0)
    assert "Gesture: locked (band off)" in texts(store["pilot"])
    assert np.all(np.abs(np.degrees(unwrapped_heading(log))[off] - 45.0) < 3.0)


def test_locked_from_the_start_until_a_double_tap():
    _, log = fly("rest for 1; tilt forward 40 for 3; double_tap; tilt forward 40 for 3", 10.0)
    first = window(log, 0.5, 3.5)
    assert np.all(log["tm_GST_LOCK"][first] == 1) and np.all(log["tm_GST_THR"][first] == 0.0)
    assert np.abs(log["v_x"][first]).max() < 0.2  # held while the arm tilts
    second = window(log, 5.0, 6.5)
    assert np.all(log["tm_GST_THR"][second] == pytest.approx(15.0)) and log["v_x"][second][-1] > 0.5


def test_joystick_override_takes_over_within_one_position_loop_tick_and_hands_back():
    seen = {}

    def joystick(t, pilots):
        pilot = seen["pilot"] = pilots[0]
        if 6.0 <= t < 8.0:
            if "fed" in seen and "ref" not in seen:
                seen["ref"] = pilot.onboard.last_reference  # the tick that got the first sample
            seen.setdefault("fed", t)
            pilot.vehicle.feed("manual_control", t, ManualControl(0.5, -0.25, 0.5, 0.0))
        elif 8.0 <= t < 11.0:
            pilot.vehicle.feed("manual_control", t, ManualControl(0.0, 0.0, 0.5, 0.0))  # centred

    _, log = fly(UNLOCK + "; tilt back 40 for 8", 13.0, on_tick=joystick)
    tilt = math.radians(20.0)  # GST_JOY_TILT at full stick
    roll, pitch, _ = euler_zyx(seen["ref"].q)
    assert (roll, pitch) == pytest.approx((-0.25 * tilt, 0.5 * tilt), abs=1e-6)  # 4.21 at once, not the band's
    over = (log["t"] > 6.5) & (log["t"] < 8.0)
    assert np.all(log["tm_GST_OVR"][over] == 1)
    assert np.all(np.abs(log["p_z"][over] - 1.5) < 0.2)  # the throttle centred: altitude held
    assert "Gesture: joystick override" in texts(seen["pilot"])
    back = log["t"] > 10.2  # centred for GST_JOY_HAND = 2 s: the band flies again
    assert np.all(log["tm_GST_OVR"][back] == 0)
    assert "Gesture: back to the band (sticks centred)" in texts(seen["pilot"])


def test_joystick_silent_hands_back_to_the_band():
    seen = {}

    def joystick(t, pilots):
        seen["pilot"] = pilots[0]
        if 5.0 <= t < 6.0:
            pilots[0].vehicle.feed("manual_control", t, ManualControl(0.0, 0.0, 0.5, 0.6))

    _, log = fly(UNLOCK + "; rest for 6", 9.0, on_tick=joystick)
    assert log["tm_GST_OVR"][(log["t"] > 5.1) & (log["t"] < 6.0)].min() == 1
    assert np.all(log["tm_GST_OVR"][log["t"] > 6.6] == 0)
    assert "Gesture: back to the band (joystick lost)" in texts(seen["pilot"])
    psi = np.degrees(unwrapped_heading(log))
    assert psi[log["t"] > 8.0].max() < -20.0  # the yaw stick turned it clockwise (60 deg/s x 0.6)


def test_grip_recaptures_the_neutral_pose():
    store = {}
    _, log = fly(UNLOCK + "; yaw 90 for 2; grip for 1; rest for 2", 9.0, on_tick=keep_pilots(store))
    assert "Gesture: neutral pose captured" in texts(store["pilot"])
    assert log["tm_GST_GRIP"].max() == 1 and log["tm_GST_EMG"].max() > 300.0
    after = window(log, 5.5, 6.5)
    assert np.all(np.abs(log["tm_GST_PSM"][after]) < 3.0)  # the arm's yaw is about the new neutral
    assert np.all(np.abs(log["tm_GST_PSR"][after] - 90.0) < 3.0)  # the vehicle kept its heading


def test_failed_sequence_keeps_hovering():
    store = {}
    _, log = fly(UNLOCK + "; rest for 1; double_tap; up; down; rest for 5", 11.0, on_tick=keep_pilots(store))
    assert "Gesture: sequence not recognised, hovering" in texts(store["pilot"])
    assert log["tm_GST_LOOPS"].max() == 0
    late = log["t"] > START + 4.0
    assert np.ptp(log["p_x"][late]) < 0.3 and np.all(np.abs(log["p_z"][late] - 1.5) < 0.2)


def test_user_1_is_denied_outside_gesture_on_the_ground_and_while_climbing():
    answers = {}

    def command(t, pilots):
        vehicle = pilots[0].vehicle
        if vehicle.mode == "GESTURE":
            key = "climbing" if vehicle.in_air and vehicle.modes["GESTURE"].climbing else "ground"
            if not vehicle.in_air or key == "climbing":
                answers.setdefault(key, vehicle.command(ModeCommand(MAV_CMD_USER_1, (0.0, 2.0) + (math.nan,) * 6)))
        if t > 3.0 and "bad" not in answers:
            answers["bad"] = vehicle.command(ModeCommand(MAV_CMD_USER_1, (0.0, 4.0) + (math.nan,) * 6))
            vehicle.hold()
            answers["hold"] = vehicle.command(ModeCommand(MAV_CMD_USER_1, (0.0, 1.0) + (math.nan,) * 6))

    fly("rest for 2", 3.5, on_tick=command)
    assert answers["ground"].result == RESULT_DENIED and "not flying" in answers["ground"].text
    assert answers["climbing"].result == RESULT_DENIED and "climbing" in answers["climbing"].text
    assert answers["bad"].result == RESULT_DENIED and "1, 2 or 3" in answers["bad"].text
    assert answers["hold"].result == RESULT_DENIED and "not in GESTURE" in answers["hold"].text


def test_sensitivities_that_break_4_7_refuse_the_mode():
    with pytest.raises(ValueError, match=r"Gesture denied: GST_S_THETA = 0.2 breaks \(4.7\)"):
        fly("rest for 1", 1.0, params={"GST_S_THETA": 0.2})


def test_armband_key_is_checked():
    with pytest.raises(ConfigError, match="exactly one of replay"):
        scenario_from_dict({"vehicles": [{"airframe": "ardrone2", "armband": {}}]}, "x.toml")
    with pytest.raises(ConfigError, match=r"armband.replay: nope.jsonl: no such file"):
        scenario_from_dict({"vehicles": [{"airframe": "ardrone2", "armband": {"replay": "nope.jsonl"}}]}, "x.toml")
    with pytest.raises(ConfigError, match=r"armband.script: .*wave"):
        scenario_from_dict({"vehicles": [{"airframe": "ardrone2", "armband": {"script": "wave 3"}}]}, "x.toml")


# the AR.Drone 2's stated bound on the altitude the loops lose (docs/GESTURES.md, Pirouettes)
LOSS_BOUND = 0.25


def test_loops_recording_flies_three_two_one_loops_and_returns_to_hover():
    store = {}
    result = run_scenario(load_scenario("gesture_loops"), on_tick=keep_pilots(store))
    log = next(iter(result.logs.values()))
    assert not next(iter(result.metrics.values()))["crashed"]
    t = log["t"]
    asked = t[1:][np.diff(log["tm_GST_LOOPS"]) != 0]
    done = t[1:][np.diff(log["tm_GST_DONE"]) > 0]
    assert list(log["tm_GST_LOOPS"][np.searchsorted(t, asked) + 1]) == [3, 2, 1]
    assert log["tm_GST_DONE"][-1] == 6
    assert len(done) == 3
    windows = [(11.5, done[0]), (done[0] + 0.1, done[1]), (done[1] + 0.1, done[2])]
    for (a, b), loops in zip(windows, (3, 2, 1)):
        w = (t >= a) & (t <= b)
        assert count_loops(attitude(log, w)) == loops
        assert altitude_loss(log, a, b) <= LOSS_BOUND
        end = np.searchsorted(t, b)
        assert abs(log["p_x"][end]) < 0.3 and abs(log["p_y"][end]) < 0.3  # back where the loops began
        assert abs(log["p_z"][end] - 3.0) < 0.3
    for words in ("Gesture: 3 loops", "Gesture: 2 loops", "Gesture: 1 loop"):
        assert words in texts(store["pilot"])


def test_user_1_from_a_ground_station_flies_the_loops():
    answers = {}

    def command(t, pilots):
        if t > 5.0 and "two" not in answers:
            answers["two"] = pilots[0].vehicle.command(ModeCommand(MAV_CMD_USER_1, (0.0, 2.0) + (math.nan,) * 6))

    _, log = fly("rest for 15", 16.0, params={"GST_ALT": 3.0}, on_tick=command)
    assert answers["two"].result == RESULT_ACCEPTED
    after = log["t"] > 5.0
    assert count_loops(attitude(log, after)) == 2 and log["tm_GST_DONE"][-1] == 2
    assert altitude_loss(log, 5.0, 16.0) <= LOSS_BOUND
    assert abs(log["p_x"][-1]) < 0.3 and abs(log["p_z"][-1] - 3.0) < 0.3


def test_the_thesis_style_figures_draw_from_a_gesture_log(tmp_path):
    from missions import gesture_plots as plots
    _, log = fly(UNLOCK + "; tilt forward 45 for 2; grip for 1; double_tap; up_down_up; rest for 3", 11.0)
    figure = plots.angle_figure(log, "pitch", 15.0, 60.0)
    levels = sorted({round(float(line.get_ydata()[0]), 6) for line in figure.axes[0].lines[3:]})
    assert levels == [-60.0, -15.0, 15.0, 60.0]  # the saturation and the cut-off, both signs
    figures = {"pitch": figure, "yaw": plots.yaw_figure(log), "lock": plots.lock_figure(log),
               "emg": plots.emg_figure(log, 300.0), "loops": plots.loops_figure(log, 20.0)}
    for name, fig in figures.items():
        assert save_figure(fig, tmp_path / f"{name}.png").stat().st_size > 10_000


@pytest.mark.parametrize("rest,flown", [(6.0, 5), (0.5, 3)])
def test_a_sequence_during_the_way_back_waits_for_the_hover_one_during_the_loops_is_refused(rest, flown):
    store = {}
    script = UNLOCK + f"; rest for 1; double_tap; down_up_down; rest for {rest}; double_tap; up_down_up; rest for 14"
    _, log = fly(script, 34.0, params={"GST_ALT": 3.0}, on_tick=keep_pilots(store))
    t, said = log["t"], texts(store["pilot"])
    done = t[1:][np.diff(log["tm_GST_DONE"]) > 0]
    assert log["tm_GST_DONE"][-1] == flown
    if flown == 5:  # recognised on the way back: flown the tick the first loops are over
        asked = t[1:][np.diff(log["tm_GST_LOOPS"]) != 0]
        assert asked[1] - done[0] < 0.01 and "Gesture loops denied: already looping" not in said
    else:
        assert "Gesture loops denied: already looping" in said
