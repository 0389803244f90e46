"""The armband over UDP, as a user runs it: `quatstack armband` (a real process) sends datagrams to
the onboard process's armband socket, and each good one reaches Vehicle.feed("armband", ...)."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.armband import STREAM, decode_datagram, encode_datagram
from companion.quat import euler_zyx
from missions.armband_script import synthetic_samples
from vehicle_harness import Harness, MiniGcs

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MAVLINK20": "1"}


def quatstack(*args, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "missions.cli", *args], cwd=ROOT, env=ENV, capture_output=True,
                          text=True, timeout=timeout)


def latest(h: Harness):
    """(link time, sample) last fed to the vehicle's armband stream, or None."""
    return h.call(lambda: h.vehicle.manager.inputs.latest(STREAM))


def wait_for(pred, timeout: float = 10.0, what: str = "condition"):
    end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < end, f"{what}: not within {timeout} s"
        time.sleep(0.02)


@pytest.fixture
def onboard(tmp_path):
    h = Harness(tmp_path / "state", armband="udpin:127.0.0.1:0").start()
    yield h
    h.stop()


def test_quatstack_armband_reaches_vehicle_feed(onboard):
    script = "rest for 0.4; double_tap; grip for 0.4"
    port = onboard.process.armband.address[1]
    out = quatstack("armband", "--synthetic", script, "--to", f"udp:127.0.0.1:{port}", "--speed", "4")
    assert out.returncode == 0, out.stderr
    sent = synthetic_samples(script)
    assert f"sent {len(sent)} datagrams" in out.stdout
    link = onboard.process.armband
    wait_for(lambda: link.fed == len(sent), what="every datagram fed")
    now, sample = latest(onboard)
    assert sample == decode_datagram(encode_datagram(sent[-1]))  # the last sample, as the wire carries it
    assert sum(abs(e) for e in sample.emg) >= 480  # the grip
    assert (link.rejected, link.stale, link.waiting) == (0, 0, 0)
    assert now == pytest.approx(onboard.call(lambda: onboard.loop.time()), abs=5.0)  # the link clock


def test_raw_imu_datagrams_arrive_with_q_estimated(onboard, tmp_path):
    from companion.armband import save_samples
    from missions.armband_script import raw_imu
    truth = [s for s in synthetic_samples("rest for 0.5; tilt right 30 for 3") if s.t < 2.0]  # to the hold
    recording = save_samples(tmp_path / "raw.csv", raw_imu(truth))
    port = onboard.process.armband.address[1]
    out = quatstack("armband", "--replay", str(recording), "--to", f"udp:127.0.0.1:{port}", "--speed", "4")
    assert out.returncode == 0, out.stderr
    wait_for(lambda: onboard.process.armband.fed == len(truth), what="every datagram fed")
    _, sample = latest(onboard)
    assert sample.gyro is not None and sample.q is not None  # q estimated by ArmbandAttitude
    assert euler_zyx(sample.q)[0] == pytest.approx(euler_zyx(truth[-1].q)[0], abs=0.02)  # rolled 30 deg right
    assert euler_zyx(sample.q)[0] == pytest.approx(0.5236, abs=0.04)


def test_bad_datagrams_are_counted_and_told_once_and_the_link_goes_on(onboard):
    gcs = MiniGcs(onboard.port)
    try:
        gcs.connect()
        address = onboard.process.armband.address
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.sendto(b"not json", address)
            sock.sendto(json.dumps({"t": 1.0, "q": [1, 0, 0]}).encode(), address)
            text = gcs.wait_text("Armband: bad datagram ignored", timeout=5.0)
            assert "not a JSON record" in text
            wait_for(lambda: onboard.process.armband.rejected == 2, what="both counted")
            good = synthetic_samples("rest for 0.1")[-1]
            sock.sendto(encode_datagram(good), address)
            wait_for(lambda: latest(onboard) is not None, what="the good one fed")
        assert latest(onboard)[1].t == good.t
        gcs.pump(0.3)
        assert sum("Armband: bad datagram" in t for t in gcs.texts) == 1  # once, not per datagram
    finally:
        gcs.close()


def test_late_datagrams_are_dropped_and_a_restarted_sender_is_a_new_stream(onboard):
    address = onboard.process.armband.address
    link = onboard.process.armband
    samples = synthetic_samples("rest for 3")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for s in (samples[100], samples[99]):  # reordered: the older one is late
            sock.sendto(encode_datagram(s), address)
        wait_for(lambda: link.stale == 1, what="the late one dropped")
        assert latest(onboard)[1].t == samples[100].t
        sock.sendto(encode_datagram(samples[0]), address)  # 2 s back: the sender started again
        wait_for(lambda: link.fed == 2, what="the new stream fed")
    assert latest(onboard)[1].t == samples[0].t


def test_after_a_companion_restart_the_new_vehicle_is_fed(onboard):
    gcs = MiniGcs(onboard.port)
    try:
        gcs.connect()
        old = onboard.vehicle
        assert gcs.command(246, 1) == 0  # MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN on the ground: accepted
        wait_for(lambda: onboard.process.restarts == 1, what="the restart")
    finally:
        gcs.close()
    assert onboard.vehicle is not old
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.sendto(encode_datagram(synthetic_samples("rest for 0.1")[0]), onboard.process.armband.address)
    wait_for(lambda: latest(onboard) is not None, what="fed to the new vehicle")
    assert old.manager.inputs.latest(STREAM) is None


# ------------------------------------------------------------------ real processes
def test_companion_refuses_a_bad_or_busy_armband_address_in_one_line():
    out = quatstack("companion", "--armband", "tcp:127.0.0.1:5000", "--fc", "tcp:127.0.0.1:1")
    assert out.returncode == 2 and out.stderr.count("\n") == 1
    assert "--armband 'tcp:127.0.0.1:5000': a tcp link cannot be used here; use udpin:HOST:PORT" in out.stderr
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        out = quatstack("companion", "--armband", f"udpin:127.0.0.1:{port}", "--fc", "tcp:127.0.0.1:1",
                        "--gcs", "udpout:127.0.0.1:9")
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert f"--armband udpin:127.0.0.1:{port}: cannot listen: Address already in use" in out.stderr


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_quatstack_up_prints_the_armband_port_and_its_companion_hears_it(tmp_path):
    """`quatstack up` and `quatstack armband` as a user runs them, in two terminals."""
    gcs_port, api_port, armband_port = free_udp_port(), free_udp_port(), free_udp_port()
    log = tmp_path / "up.log"
    with log.open("w") as out:
        up = subprocess.Popen([sys.executable, "-m", "missions.cli", "up", "demo_field", "--gcs-port", str(gcs_port),
                               "--api-port", str(api_port), "--sim-port", "0", "--armband-port", str(armband_port),
                               "--state-dir", str(tmp_path / "state")], cwd=ROOT, env=ENV, stdout=out,
                              stderr=subprocess.STDOUT)
    try:
        wait_for(lambda: "stops everything" in log.read_text() or up.poll() is not None, 60.0, "up ready")
        text = log.read_text()
        assert up.poll() is None, text
        printed = re.search(r"armband in: udp 127\.0\.0\.1:(\d+)", text)
        assert printed and int(printed.group(1)) == armband_port
        companion_log = tmp_path / "state" / "companion-sys1.log"
        wait_for(lambda: "armband: listening" in companion_log.read_text(), 30.0, "the companion listens")
        assert f"armband: listening on udp 127.0.0.1:{armband_port}" in companion_log.read_text()
        gcs = MiniGcs(0, connection=f"udpin:127.0.0.1:{gcs_port}", timeout=20.0)
        try:
            gcs.connect(20.0)
            sent = quatstack("armband", "--synthetic", "rest for 0.5", "--to", f"udp:127.0.0.1:{armband_port}",
                             "--speed", "5")
            assert sent.returncode == 0, sent.stderr
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:  # then a bad one: the GCS is told
                sock.sendto(b'{"t": 1}', ("127.0.0.1", armband_port))
            told = gcs.wait_text("Armband: bad datagram", timeout=10.0)
            assert "neither q nor gyro + accel" in told
            assert sum("Armband" in t for t in gcs.texts) == 1  # the good stream before it warned nothing
        finally:
            gcs.close()
    finally:
        up.terminate()
        up.wait(30)
    assert up.returncode == 0, log.read_text()[-2000:]


def test_up_without_armband_opens_no_socket(tmp_path):
    from missions.launcher import Launch
    with Launch("demo_field", gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state",
                armband=False) as launch:
        assert launch.armband_ports == []
        log = tmp_path / "state" / "companion-sys1.log"
        wait_for(lambda: "controller" in log.read_text(), 30.0, "the companion started")
        assert "armband" not in log.read_text()


# ------------------------------------------------------------------ the sender alone
def test_progress_bar_on_a_terminal_only():
    import fcntl
    import pty
    import struct
    import termios
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))
        argv = [sys.executable, "-m", "missions.cli", "armband", "--synthetic", "rest for 1", "--to",
                f"udp:127.0.0.1:{sink.getsockname()[1]}", "--speed", "4"]
        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a 100-column terminal
        proc = subprocess.Popen(argv, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=slave)
        os.close(slave)
        shown = b""
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the terminal closed: the process is gone
                break
            if not chunk:
                break
            shown += chunk
        os.close(master)
        assert proc.wait(30) == 0
        piped = quatstack(*argv[3:])
    assert b"armband" in shown and b"100%" in shown and b"| 1.0/1.0 s" in shown  # the bar, at its end
    assert piped.returncode == 0 and piped.stderr == ""  # not a terminal: no bar


def test_loop_sends_again_with_increasing_times_until_ctrl_c():
    import signal
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))
        proc = subprocess.Popen([sys.executable, "-m", "missions.cli", "armband", "--synthetic", "rest for 0.2",
                                 "--to", f"udp:127.0.0.1:{sink.getsockname()[1]}", "--loop", "--speed", "2"],
                                cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        sink.settimeout(30)
        times = [decode_datagram(sink.recv(65536)).t for _ in range(25)]  # two and a half passes of 10
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "Traceback" not in err
    assert times == pytest.approx([0.02 * i for i in range(25)])  # the second pass goes on from 0.2 s


def test_a_recording_converts_between_formats(tmp_path):
    from companion.armband import load_samples
    from missions.armband_script import RECORDINGS
    out = quatstack("armband", "--replay", str(RECORDINGS / "loops.jsonl"), "--record", str(tmp_path / "loops.csv"))
    assert out.returncode == 0, out.stderr
    assert "wrote" in out.stdout and "1800 samples" in out.stdout
    assert load_samples(tmp_path / "loops.csv") == load_samples(RECORDINGS / "loops.jsonl")


def test_arm_parameters_are_set_over_mavlink_and_act_on_the_raw_imu_filter(onboard):
    """ARM_ACC_KP 0 leaves the forearm's roll to the gyro alone: a gyro bias then tilts the estimate."""
    from companion.armband import ArmbandSample
    from missions.armband_script import raw_imu
    bias = 0.05  # rad/s on the forearm's x (roll)
    truth = synthetic_samples("noise off; rest for 3")
    raw = [ArmbandSample(s.t, None, (s.gyro[0] + bias, *s.gyro[1:]), s.accel, s.emg, s.pose) for s in raw_imu(truth)]
    link, address = onboard.process.armband, onboard.process.armband.address

    def final_roll_deg(offset: float) -> float:
        before = link.fed
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            for s in raw:
                sock.sendto(encode_datagram(ArmbandSample(s.t + offset, None, s.gyro, s.accel, s.emg, s.pose)),
                            address)
        wait_for(lambda: link.fed - before == len(raw), what="every datagram fed")
        return abs(euler_zyx(latest(onboard)[1].q)[0]) * 57.29578

    corrected = final_roll_deg(0.0)
    gcs = MiniGcs(onboard.port)
    try:
        gcs.connect()
        assert gcs.param_set("ARM_ACC_KP", 0.0).param_value == 0.0
    finally:
        gcs.close()
    uncorrected = final_roll_deg(100.0)  # 100 s later: the gap is not integrated, the filter goes on
    assert corrected < 3.0 and uncorrected > 7.0  # 3 s x 0.05 rad/s = 8.6 deg of drift


def test_launches_side_by_side_get_armband_ports_of_their_own(tmp_path):
    """Launch's default is free armband ports (only `quatstack up` asks for 14650): two at once both run."""
    from missions.launcher import Launch
    with Launch("demo_field", gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "a") as a, \
            Launch("demo_field", gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "b") as b:
        assert a.armband_ports != b.armband_ports
        for launch in (a, b):
            log = launch.state_root / "companion-sys1.log"
            wait_for(lambda: "armband: listening" in log.read_text() or not launch.alive(), 30.0, "listening")
            assert launch.alive(), launch.exited()
            assert f"127.0.0.1:{launch.armband_ports[0]}" in log.read_text()
