"""A ground target driven by a ground station's joystick, as processes (§4.2.4(c)): `quatstack up`
of a scenario with a target opens the targets' MAVLink link; a GCS there hears target 200 and its
MANUAL_CONTROL to system 200 moves it at the documented speed (full stick = joystick_speed)."""

from __future__ import annotations

import socket
import time

import pytest

from missions.launcher import Launch
from vocabulary import mavlink_codec as codec

SCENARIO = """name = "driven_target"
[[vehicles]]
position = [0.0, 0.0, 0.0]
[[targets]]
position = [5.0, 0.0]
joystick_speed = 2.0
"""


def reports(sock: socket.socket, wanted: int, timeout: float = 30.0):
    """(HEARTBEAT types, GLOBAL_POSITION_INT records) of system `wanted` in one received datagram."""
    end = time.monotonic() + timeout
    while True:
        assert time.monotonic() < end, "nothing from the target"
        try:
            data = sock.recv(4096)
        except socket.timeout:
            continue
        frames = [f for f in codec.FrameParser(()).feed(data) if f.sysid == wanted]
        positions = [codec.GLOBAL_POSITION_INT.decode(f.payload) for f in frames
                     if f.msgid == codec.GLOBAL_POSITION_INT.id]
        beats = [codec.HEARTBEAT.decode(f.payload).type for f in frames if f.msgid == codec.HEARTBEAT.id]
        if positions or beats:
            return beats, positions


def test_manual_control_to_the_target_drives_it(tmp_path):
    path = tmp_path / "driven.toml"
    path.write_text(SCENARIO)
    launch = Launch(path, gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state", armband=False)
    assert launch.targets_port and not launch.peers
    gcs = codec.Packer(255, 190)  # a ground station's identity
    with launch, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.connect(("127.0.0.1", launch.targets_port))
        sock.settimeout(0.2)
        sock.send(gcs.pack(codec.HEARTBEAT, 6, 8, 0, 0, 4, 3))  # MAV_TYPE_GCS: now the targets speak to us
        kinds = set()
        while 10 not in kinds:  # MAV_TYPE_GROUND_ROVER from system 200
            beats, _ = reports(sock, 200)
            kinds.update(beats)
        _, before = reports(sock, 200)
        while not before:
            _, before = reports(sock, 200)
        assert (before[-1].vx, before[-1].vy) == (0, 0)
        moving = []
        end = time.monotonic() + 60
        while len(moving) < 5:  # full stick forward, half right: 2 m/s north, 1 m/s east
            assert time.monotonic() < end, "the target never moved"
            sock.send(gcs.pack(codec.MANUAL_CONTROL, 200, 1000, 500, 500, 0, 0, *[0] * 10))
            _, positions = reports(sock, 200)
            moving += [p for p in positions if p.vx != 0]
        assert (moving[-1].vx, moving[-1].vy) == (200, 100)  # cm/s NED
        assert moving[-1].lat > before[-1].lat and moving[-1].lon > before[-1].lon  # went north-east
        time.sleep(1.0)  # the stick falls silent: after STICK_HOLD the target stops
        still = []
        end = time.monotonic() + 30
        while not still:
            assert time.monotonic() < end, "the target never stopped"
            _, positions = reports(sock, 200)
            still = [p for p in positions if (p.vx, p.vy) == (0, 0)]
        assert launch.alive()


def test_the_target_obeys_only_its_own_system_id():
    from sitl.scenario import build_world, world_from_dict
    from sitl.hil_server import HilServer
    world = build_world(world_from_dict({"vehicles": [{}], "targets": [{}, {"joystick_speed": 0.5}]}, "two"))
    server = HilServer(world, base_port=0)
    server.manual_control(201, -1000, 0)
    server.manual_control(1, 1000, 1000)  # a vehicle's id: not a target's
    assert world.targets[0].stick is None
    assert world.targets[1].stick == pytest.approx((-0.5, 0.0))
