"""The armband stream's synthetic generator, its record / file codec and the shipped recordings."""

from __future__ import annotations

import math

import pytest

from companion.armband import (
    CSV_HEADER, POSE_DOUBLE_TAP, POSE_REST, POSE_UNKNOWN, ArmbandSample, decode_datagram,
    encode_datagram, load_samples, sample_from_record, sample_to_record, save_samples,
)
from companion.quat import euler_zyx, rotate
from missions.armband_script import RECORDINGS, raw_imu, scripts, synthetic_samples


def angles(s: ArmbandSample) -> tuple:
    """(roll, pitch, yaw) deg."""
    return tuple(math.degrees(a) for a in euler_zyx(s.q))


def sigma(s: ArmbandSample) -> int:
    return sum(abs(e) for e in s.emg)


def during(samples, start, end):
    return [s for s in samples if start <= s.t < end]


# ------------------------------------------------------------------ the generator
def test_time_starts_at_zero_and_steps_at_one_over_rate():
    samples = synthetic_samples("rest for 1; rest for 0.5", rate=40.0)
    assert len(samples) == 60
    assert [s.t for s in samples[:3]] == [0.0, 0.025, 0.05]
    assert samples[-1].t == pytest.approx(59 / 40)


def test_same_seed_same_samples_and_another_seed_other_tremor():
    a, b = synthetic_samples(scripts["session"]), synthetic_samples(scripts["session"])
    assert a == b
    c = synthetic_samples(scripts["session"], seed=1)
    assert len(c) == len(a) and c[10].q != a[10].q


def test_rest_is_the_neutral_pose_with_tremor_and_low_emg():
    samples = synthetic_samples("rest for 5")
    tilt = [max(abs(a) for a in angles(s)) for s in samples]
    assert max(tilt) < 3.0 and max(tilt) > 0.2  # a tremor, not a still arm
    assert all(s.pose == POSE_REST for s in samples)
    assert all(max(abs(e) for e in s.emg) <= 8 for s in samples)
    assert all(s.gyro is None and s.accel is None for s in samples)


def test_noise_off_holds_the_arm_still():
    samples = synthetic_samples("noise off; rest for 1")
    assert all(max(abs(a) for a in angles(s)) < 1e-6 for s in samples)


@pytest.mark.parametrize("direction, axis, sign", [("right", 0, 1), ("left", 0, -1), ("forward", 1, 1), ("back", 1, -1)])
def test_tilt_directions_signs_and_easing(direction, axis, sign):
    samples = synthetic_samples(f"noise off; tilt {direction} 30 for 2")
    assert len(samples) == 100
    held = during(samples, 0.3, 1.7)
    assert all(sign * angles(s)[axis] == pytest.approx(30.0, abs=1e-4) for s in held)
    assert abs(angles(samples[0])[axis]) < 1.0 and abs(angles(samples[-1])[axis]) < 2.0
    ramp = [sign * angles(s)[axis] for s in during(samples, 0.0, 0.3)]
    assert ramp == sorted(ramp)  # eased in monotonically
    other = 1 - axis
    assert all(abs(angles(s)[other]) < 1e-6 for s in samples)


def test_forward_tilt_points_the_hand_down():
    (s,) = synthetic_samples("noise off; tilt forward 30 for 2")[50:51]
    hand = rotate(s.q, (1.0, 0.0, 0.0))
    assert hand[2] == pytest.approx(-math.sin(math.radians(30)), abs=1e-6)


def test_right_tilt_lowers_the_right_side():
    (s,) = synthetic_samples("noise off; tilt right 30 for 2")[50:51]
    assert rotate(s.q, (0.0, 1.0, 0.0))[2] > 0.4  # the thumb side (y) goes up, the right side down


def test_yaw_turns_at_a_constant_rate_and_keeps_the_new_heading():
    samples = synthetic_samples("noise off; yaw 720 for 8; rest for 1")
    unwrapped = [0.0]
    for s in samples:
        psi = math.radians(angles(s)[2])
        unwrapped.append(unwrapped[-1] + math.remainder(psi - unwrapped[-1], 2 * math.pi))
    steps = [b - a for a, b in zip(unwrapped[1:401], unwrapped[2:401])]
    assert all(d == pytest.approx(math.radians(720) / 400, abs=1e-6) for d in steps)
    assert math.degrees(unwrapped[400]) == pytest.approx(720.0, abs=1e-4)
    assert all(abs(math.remainder(math.radians(angles(s)[2]), 2 * math.pi)) < 1e-6 for s in samples[400:])
    neg = synthetic_samples("noise off; yaw -90 for 1")
    assert angles(neg[-1])[2] == pytest.approx(-90.0, abs=1e-4)


def test_drop_hangs_the_arm_down_at_80_deg_and_raises_it_back():
    samples = synthetic_samples("noise off; drop for 2; rest for 0.5")
    assert angles(samples[50])[1] == pytest.approx(80.0, abs=1e-4)
    assert abs(angles(samples[-1])[1]) < 1e-6


def test_double_tap_reports_pose_5_for_0_3_s():
    samples = synthetic_samples("rest for 1; double_tap; rest for 1")
    taps = [s.t for s in samples if s.pose == POSE_DOUBLE_TAP]
    assert len(taps) == 15 and taps[0] == pytest.approx(1.0) and taps[-1] == pytest.approx(1.28)
    longer = synthetic_samples("double_tap for 1")
    assert len(longer) == 50 and sum(s.pose == POSE_DOUBLE_TAP for s in longer) == 15


@pytest.mark.parametrize("name, signs", [("up_down_up", (-1, 1, -1)), ("down_up_down", (1, -1, 1)),
                                         ("up", (-1,)), ("down", (1,))])
def test_up_down_sequences_pitch_in_order(name, signs):
    samples = synthetic_samples(f"noise off; {name}")
    assert len(samples) == round(50 * (0.5 * len(signs) + 0.2 * (len(signs) - 1)))
    for i, sign in enumerate(signs):
        middle = samples[round(50 * (0.7 * i + 0.25))]
        assert angles(middle)[1] == pytest.approx(sign * 35.0, abs=1e-4)
        if i:  # back at neutral between excursions
            assert abs(angles(samples[round(50 * (0.7 * i - 0.1))])[1]) < 1e-6


def test_grip_raises_every_emg_channel():
    samples = synthetic_samples("rest for 1; grip for 1; rest for 1")
    grip = during(samples, 1.0, 2.0)
    assert len(grip) == 50
    assert all(all(60 <= abs(e) <= 100 for e in s.emg) and s.pose == POSE_REST for s in grip)
    assert all(sigma(s) >= 480 for s in grip) and all(sigma(s) <= 64 for s in during(samples, 0.0, 1.0))
    assert len({s.emg[0] for s in grip}) > 5  # a live signal, not a constant


def test_off_is_pose_6_quiet_emg_and_a_still_band():
    samples = synthetic_samples("rest for 1; off for 2; rest for 1")
    off = during(samples, 1.0, 3.0)
    assert all(s.pose == POSE_UNKNOWN and max(abs(e) for e in s.emg) <= 1 for s in off)
    assert len({s.q for s in off}) == 1  # lying still
    assert samples[-1].pose == POSE_REST


def test_silence_leaves_a_gap_and_at_jumps_to_an_absolute_time():
    samples = synthetic_samples("rest for 1; silence 2; rest for 1")
    assert len(samples) == 100
    assert samples[49].t == pytest.approx(0.98) and samples[50].t == pytest.approx(3.0)
    at = synthetic_samples("rest for 1; at 5; grip for 1")
    assert len(at) == 300 and at[250].t == pytest.approx(5.0) and sigma(at[250]) >= 480
    assert sigma(at[249]) <= 64


def test_comments_semicolons_and_lines_mix():
    text = "# a comment\nrest for 1 ; grip   # squeeze\n\n  tilt left 10 for 1"
    assert len(synthetic_samples(text)) == 150


@pytest.mark.parametrize("text, message", [
    ("rest\njump 3", "line 2: unknown step 'jump'"),
    ("tilt sideways 10", "line 1: tilt 'sideways': the direction is left, right, forward or back"),
    ("tilt left", "line 1: 'tilt left': expected tilt left|right|forward|back DEG"),
    ("tilt left 100", "the angle is 0..90 deg"),
    ("yaw x", "line 1: yaw: 'x' is not a number"),
    ("rest for -1", "the duration must be > 0 s"),
    ("up_down_up for 2", "up_down_up takes no 'for SECONDS'"),
    ("noise maybe", "noise 'maybe': expected on or off"),
    ("rest for 3; at 1", "at 1: the script is already at 3 s"),
    ("at -1", "at -1: the time must be >= 0 s"),
    ("silence", "expected silence SECONDS"),
    ("rest for nan", "'nan' is not a finite number"),
])
def test_bad_scripts_name_the_line_and_the_reason(text, message):
    with pytest.raises(ValueError, match=message.replace("|", r"\|").replace("(", r"\(")):
        synthetic_samples(text)


def test_bad_rate_is_refused():
    with pytest.raises(ValueError, match="rate 0"):
        synthetic_samples("rest", rate=0)


def test_named_scripts_do_what_their_names_say():
    session = synthetic_samples(scripts["session"])
    pitch = [angles(s)[1] for s in session]
    roll = [angles(s)[0] for s in session]
    assert max(roll) > 25 and min(roll) < -25 and max(pitch) > 75 and min(pitch) < -35
    assert sum(s.pose == POSE_DOUBLE_TAP for s in session) == 15
    loops = synthetic_samples(scripts["loops"])
    taps = [b.t for a, b in zip(loops, loops[1:]) if b.pose == POSE_DOUBLE_TAP != a.pose]
    assert len(taps) == 4  # unlock, then three sequences
    after = [[angles(s)[1] for s in during(loops, t + 0.3, t + 3.0)] for t in taps[1:]]
    assert min(after[0]) < -30 < 30 < max(after[0])  # down_up_down, then up_down_up
    assert min(after[1]) < -30 < 30 < max(after[1])
    assert max(abs(p) for p in after[2]) < 5  # no gesture


# ------------------------------------------------------------------ raw IMU
def test_raw_imu_gyro_integrates_back_to_the_attitude():
    from companion.quat import from_rotation_vector, mul, normalize
    samples = synthetic_samples("tilt right 30 for 1; yaw 90 for 1; tilt forward 40 for 1")
    raw = raw_imu(samples)
    assert all(s.q is None for s in raw)
    q = samples[0].q
    for a, b in zip(raw, raw[1:]):  # trapezoid, as an IMU's rates are integrated
        dt = b.t - a.t
        q = normalize(mul(q, from_rotation_vector(tuple(0.5 * (u + v) * dt for u, v in zip(a.gyro, b.gyro)))))
    assert max(abs(x - y) for x, y in zip(q, samples[-1].q)) < 2e-3
    level = raw_imu(synthetic_samples("noise off; rest for 0.1"))[0]
    assert level.accel == pytest.approx((0.0, 0.0, 9.81)) and level.gyro == (0.0, 0.0, 0.0)


# ------------------------------------------------------------------ records and files
def test_record_round_trip_and_datagram():
    s = ArmbandSample(t=1.25, q=(1.0, 0.0, 0.0, 0.0), gyro=(0.1, -0.2, 0.3), accel=(0.0, 0.0, 9.81),
                      emg=(1, -2, 3, -4, 5, -6, 7, -128), pose=5)
    record = sample_to_record(s)
    assert record == {"t": 1.25, "q": [1.0, 0.0, 0.0, 0.0], "gyro": [0.1, -0.2, 0.3],
                      "accel": [0.0, 0.0, 9.81], "emg": [1, -2, 3, -4, 5, -6, 7, -128], "pose": 5}
    assert sample_from_record(record) == s
    assert decode_datagram(encode_datagram(s)) == s
    assert b"\n" not in encode_datagram(s)
    imu_only = ArmbandSample(t=0.5, gyro=(0.0, 0.0, 0.0), accel=(0.0, 0.0, 9.8))
    assert "q" not in sample_to_record(imu_only) and sample_from_record(sample_to_record(imu_only)) == imu_only


def test_a_record_needs_only_t_and_q_and_q_is_normalised():
    s = sample_from_record({"t": 0, "q": [0.99, 0, 0, 0]})
    assert s.q == (1.0, 0.0, 0.0, 0.0) and s.emg == (0,) * 8 and s.pose == POSE_REST
    nearly = (0.707107, 0.707107, 0.0, 0.0)  # a unit q written with 6 decimals: kept as written
    assert sample_from_record({"t": 0, "q": list(nearly)}).q == nearly


@pytest.mark.parametrize("record, message", [
    ({"q": [1, 0, 0, 0]}, "missing t"),
    ({"t": "now", "q": [1, 0, 0, 0]}, "t must be a finite number"),
    ({"t": 0, "q": [1, 0, 0]}, "q must be 4 finite numbers"),
    ({"t": 0, "q": [1, 0, 0, float("nan")]}, "q must be 4 finite numbers"),
    ({"t": 0, "q": [0, 0, 0, 0]}, "q must be a unit quaternion"),
    ({"t": 0, "q": [1, 0, 0, 0], "emg": [0] * 7}, "emg must be 8 integers in -128..127"),
    ({"t": 0, "q": [1, 0, 0, 0], "emg": [200] + [0] * 7}, "emg must be 8 integers"),
    ({"t": 0, "q": [1, 0, 0, 0], "emg": [0.5] + [0] * 7}, "emg must be 8 integers"),
    ({"t": 0, "q": [1, 0, 0, 0], "pose": 7}, "pose must be an integer 0..6"),
    ({"t": 0, "gyro": [0, 0, 0]}, "neither q nor gyro \\+ accel"),
    ({"t": 0, "q": [1, 0, 0, 0], "pos": 1}, "unknown field 'pos'"),
    ([1, 2], "a record is a JSON object"),
])
def test_bad_records_give_a_one_line_reason(record, message):
    with pytest.raises(ValueError, match=message) as info:
        sample_from_record(record)
    assert "\n" not in str(info.value)


def test_emg_range_is_the_bands_signed_8_bit_not_the_printed_one():
    """docs/thesis.md S5 item 8: the thesis prints [-127, 128]; a signed 8-bit channel is -128..127."""
    low = {"t": 0, "q": [1, 0, 0, 0], "emg": [-128] * 8}
    assert sample_from_record(low).emg == (-128,) * 8  # the printed range would refuse it
    with pytest.raises(ValueError, match="emg must be 8 integers in -128..127"):
        sample_from_record({"t": 0, "q": [1, 0, 0, 0], "emg": [128] + [0] * 7})  # ... and take this


def test_bad_datagrams_give_a_one_line_reason():
    for data, message in ((b"\xff\xfe", "not a JSON record"), (b"{", "not a JSON record"), (b"7", "JSON object")):
        with pytest.raises(ValueError, match=message):
            decode_datagram(data)


@pytest.mark.parametrize("suffix", [".jsonl", ".json", ".csv"])
def test_files_round_trip(tmp_path, suffix):
    samples = synthetic_samples("rest for 0.2; grip for 0.2; off for 0.2")
    samples += raw_imu(synthetic_samples("at 0.6; tilt left 20 for 0.2"))[30:]
    path = save_samples(tmp_path / f"rec{suffix}", samples)
    loaded = load_samples(path)
    assert len(loaded) == len(samples)
    for a, b in zip(loaded, samples):
        assert (a.t, a.emg, a.pose) == (b.t, b.emg, b.pose)
        for name in ("q", "gyro", "accel"):
            x, y = getattr(a, name), getattr(b, name)
            assert (x is None) == (y is None)
            if x is not None:
                assert max(abs(u - v) for u, v in zip(x, y)) < 2e-6


def test_csv_header_and_empty_cells(tmp_path):
    path = save_samples(tmp_path / "r.csv", [ArmbandSample(t=0.0, q=(1.0, 0.0, 0.0, 0.0))])
    header, row = path.read_text().splitlines()
    assert header == ",".join(CSV_HEADER) == "t,qw,qx,qy,qz,gx,gy,gz,ax,ay,az," + ",".join(
        f"emg{i}" for i in range(8)) + ",pose"
    assert row == "0.0,1.0,0.0,0.0,0.0,,,,,,,0,0,0,0,0,0,0,0,0"


@pytest.mark.parametrize("name, text, message", [
    ("a.jsonl", '{"t": 0, "q": [1,0,0,0]}\n{"t": 0.1, "q": [1,0,0]}\n', r"a.jsonl:2: q must be 4 finite numbers"),
    ("a.jsonl", '{"t": 0, "q": [1,0,0,0]}\n\nnot json\n', r"a.jsonl:3: not a JSON record"),
    ("a.jsonl", '{"t": 1, "q": [1,0,0,0]}\n{"t": 0.5, "q": [1,0,0,0]}\n', r"a.jsonl:2: t 0.5 is not after"),
    ("a.jsonl", "\n", r"a.jsonl: no samples"),
    ("a.csv", "t,qw\n0,1\n", r"a.csv:1: missing column 'qx'"),
    ("a.csv", ",".join(CSV_HEADER) + "\n0,1,0,0,,,,,,,,0,0,0,0,0,0,0,0,0\n", r"a.csv:2: q: columns qw, qx, qy, qz"),
    ("a.csv", ",".join(CSV_HEADER) + "\n0,1,0,0,0,,,,,,,x,0,0,0,0,0,0,0,0\n", r"a.csv:2: emg0: 'x' is not an integer"),
    ("a.txt", "", r"a.txt: unknown armband file type '.txt'"),
])
def test_bad_files_name_file_and_line(tmp_path, name, text, message):
    (tmp_path / name).write_text(text)
    with pytest.raises(ValueError, match=message):
        load_samples(tmp_path / name)


def test_the_documented_record_reads():
    import json
    import re
    from missions.armband_script import RECORDINGS
    doc = (RECORDINGS.parents[1] / "docs" / "GESTURES.md").read_text()
    (text,) = re.findall(r"```json\n(.*?)```", doc, re.S)
    s = sample_from_record(json.loads(text))
    assert s.t == 12.34 and s.pose == POSE_REST and s.gyro is None
    assert angles(s)[1] == pytest.approx(10.0, abs=1e-3)  # the hand 10 deg down
    assert "t,qw,qx,qy,qz,gx,gy,gz,ax,ay,az,emg0,emg1,emg2,emg3,emg4,emg5,emg6,emg7,pose" in doc
    assert ",".join(CSV_HEADER) in doc


def test_missing_file_is_a_one_line_error(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        load_samples(tmp_path / "none.jsonl")


# ------------------------------------------------------------------ the shipped recordings
@pytest.mark.parametrize("name", sorted(scripts))
def test_shipped_recordings_are_what_the_generator_makes(tmp_path, name):
    """Regenerate with `python -m missions.armband_script` after changing the generator."""
    fresh = save_samples(tmp_path / f"{name}.jsonl", synthetic_samples(scripts[name]))
    shipped = RECORDINGS / f"{name}.jsonl"
    assert shipped.read_bytes() == fresh.read_bytes(), f"{shipped} is stale: python -m missions.armband_script"


def test_the_regeneration_command_writes_both_recordings(tmp_path):
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-m", "missions.armband_script", str(tmp_path)],
                         capture_output=True, text=True, timeout=60, cwd=RECORDINGS.parents[1])
    assert out.returncode == 0, out.stderr
    for name in scripts:
        assert (tmp_path / f"{name}.jsonl").read_bytes() == (RECORDINGS / f"{name}.jsonl").read_bytes()


# ------------------------------------------------------------------ raw IMU -> q (ArmbandAttitude)
def test_armband_attitude_follows_roll_and_pitch_of_a_raw_imu_band():
    from companion.armband import ArmbandAttitude
    truth = synthetic_samples("rest for 1; tilt right 40 for 2; tilt forward 60 for 2; yaw 90 for 2; "
                              "tilt back 30 for 2")
    attitude = ArmbandAttitude()
    filled = [attitude.fill(s) for s in raw_imu(truth)]
    assert filled[0] is not None  # a still band aligns on its first sample
    worst = max(max(abs(a - b) for a, b in zip(angles(f)[:2], angles(t)[:2])) for f, t in zip(filled, truth))
    assert worst < 1.0
    yaw_error = max(abs(math.remainder(math.radians(angles(f)[2] - angles(t)[2]), 2 * math.pi)) for f, t in
                    zip(filled, truth))
    assert math.degrees(yaw_error) < 1.0  # a bias-free gyro: the heading follows it


def test_armband_attitude_heading_drifts_with_a_gyro_bias_but_tilt_holds():
    from companion.armband import ArmbandAttitude
    bias = (0.0, 0.0, 0.02)  # rad/s on the forearm's z
    truth = synthetic_samples("noise off; rest for 20; tilt left 30 for 5")
    raw = [ArmbandSample(s.t, None, tuple(g + b for g, b in zip(s.gyro, bias)), s.accel, s.emg, s.pose)
           for s in raw_imu(truth)]
    attitude = ArmbandAttitude()
    filled = [attitude.fill(s) for s in raw]
    assert angles(filled[999])[2] > 10.0  # 20 s at 0.02 rad/s: the heading is not observable
    assert abs(angles(filled[999])[0]) < 0.5 and abs(angles(filled[999])[1]) < 0.5
    assert angles(filled[1100])[0] == pytest.approx(-30.0, abs=1.0)


def test_armband_attitude_waits_for_a_still_band_and_passes_q_through():
    from companion.armband import ArmbandAttitude
    attitude = ArmbandAttitude()
    moving = ArmbandSample(t=0.0, gyro=(0.0, 2.0, 0.0), accel=(0.0, 0.0, 9.81))
    assert attitude.fill(moving) is None
    with_q = ArmbandSample(t=0.1, q=(1.0, 0.0, 0.0, 0.0))
    assert attitude.fill(with_q) is with_q
    still = ArmbandSample(t=0.2, gyro=(0.0, 0.0, 0.0), accel=(0.0, 9.81, 0.0))  # thumb side up: rolled right
    assert angles(attitude.fill(still))[0] == pytest.approx(90.0, abs=1e-6)
