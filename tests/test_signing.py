"""MAVLink 2 signing (companion/signing.py) over real loopback UDP with real pymavlink on both ends:
a flying in-process vehicle (tests/vehicle_harness.py) with a key, and ground stations without the
key, with a wrong one and with the right one; replays, a forged far-future timestamp, a restart,
SETUP_SIGNING, the peer link, the key files and the `--key` options."""

from __future__ import annotations

import json
import os
import socket
import stat
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as m  # noqa: E402

from companion.signing import (KeyFileError, LinkSigning, create_key_file, key_from_option,  # noqa: E402
                               key_of_passphrase, read_key_file)
from missions import gcs_cli  # noqa: E402
from vehicle_harness import ORIGIN, Harness, MiniGcs  # noqa: E402
from mavsdk_session import run_session  # noqa: E402

KEY = key_of_passphrase("correct horse battery staple")
OTHER_KEY = key_of_passphrase("wrong")
ARM = m.MAV_CMD_COMPONENT_ARM_DISARM


def arm_frame(gcs: MiniGcs, arm: int = 1) -> bytes:
    """A COMMAND_LONG arm/disarm packed (and signed, with a key) by the ground station's own pymavlink."""
    frame = m.MAVLink_command_long_message(1, 1, ARM, 0, arm, 0, 0, 0, 0, 0, 0).pack(gcs.mav)
    gcs.mav.seq = (gcs.mav.seq + 1) % 256
    return frame


def wait_armed(h, gcs, armed: bool, seconds: float = 2.0) -> bool:
    """Whether the vehicle reaches `armed` within `seconds` (pumping the GCS meanwhile)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if h.vehicle.armed == armed:
            return True
        gcs.pump(0.02)
    return h.vehicle.armed == armed


@pytest.fixture(scope="module")
def signed(tmp_path_factory):
    """One vehicle with KEY on a udpin link, for the whole module (its state dir kept for the restart test)."""
    state = tmp_path_factory.mktemp("signed") / "state"
    h = Harness(state, key=KEY).start()
    yield h
    h.stop()


def test_unsigned_ground_station_hears_telemetry_but_cannot_command(signed):
    h = signed
    g = MiniGcs(h.port, timeout=1.0)  # no key
    try:
        g.connect()
        att = g.wait("ATTITUDE")
        assert att.get_signed() is False and att._msgbuf[2] & m.MAVLINK_IFLAG_SIGNED  # signed on the wire
        # reads are allowed unsigned: parameters and the mission list answer
        assert g.param_get("MIS_TAKEOFF_ALT").param_value == pytest.approx(h.vehicle.params["MIS_TAKEOFF_ALT"])
        g.mav.mission_request_list_send(1, 1, 0)
        assert g.wait("MISSION_COUNT").count == len(h.vehicle.mission)
        # commands, parameter writes and mission writes are not
        with pytest.raises(AssertionError, match="no COMMAND_ACK"):
            g.command(ARM, 1)
        assert not h.vehicle.armed
        g.wait_text("Signing: unsigned COMMAND_LONG from system 255 ignored (1 so far)")
        tries = h.server.signing.refused["unsigned"]
        assert tries >= 3  # the client's retries, all refused, told once (at most every 5 s)
        assert sum("unsigned COMMAND_LONG" in t for t in g.texts) == 1
        before = h.vehicle.params["MIS_TAKEOFF_ALT"]
        g.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", before + 1.0, m.MAV_PARAM_TYPE_REAL32)
        g.mav.mission_count_send(1, 1, 2, 0)
        g.wait_text("Signing: unsigned PARAM_SET")
        g.wait_text("Signing: unsigned MISSION_COUNT")
        assert g._wait(("MISSION_REQUEST_INT", "MISSION_REQUEST"), 0.5) is None
        assert h.vehicle.params["MIS_TAKEOFF_ALT"] == before
        assert h.server.signing.refused["unsigned"] == tries + 2
        # its HEARTBEATs are read (discovery) but do not hold the GCS link for the GCS-loss failsafe
        assert h.call(lambda: h.vehicle.manager.failsafes.gcs_last) is None
    finally:
        g.close()


def test_wrong_key_is_refused_and_the_right_key_commands(signed):
    h = signed
    wrong, right = MiniGcs(h.port, timeout=1.0, key=OTHER_KEY), MiniGcs(h.port, timeout=3.0, key=KEY)
    try:
        with pytest.raises(AssertionError, match="no HEARTBEAT"):  # a GCS with a key believes only signed frames
            wrong.connect(timeout=1.0)
        wrong.conn.write(arm_frame(wrong))
        right.connect()
        assert h.server.signing.refused.get("wrongly signed", 0) >= 1 or right.wait_text("wrongly signed", 6.0)
        assert not h.vehicle.armed
        assert right.command(ARM, 1) == m.MAV_RESULT_ACCEPTED and h.vehicle.armed
        assert h.call(lambda: h.vehicle.manager.failsafes.gcs_last) is not None  # a signed HEARTBEAT holds it
        assert right.command(ARM, 0) == m.MAV_RESULT_ACCEPTED and not h.vehicle.armed
        assert right.param_set("MIS_TAKEOFF_ALT", 3.5).param_value == pytest.approx(3.5)
    finally:
        wrong.close()
        right.close()


def test_a_replayed_frame_is_refused_and_a_forged_timestamp_locks_nobody_out(signed):
    h = signed
    g = MiniGcs(h.port, timeout=3.0, key=KEY)
    try:
        g.connect()
        captured = arm_frame(g)
        g.conn.write(captured)
        assert g.wait("COMMAND_ACK", lambda ack: ack.command == ARM).result == m.MAV_RESULT_ACCEPTED
        assert h.vehicle.armed, "the signed frame itself was not taken"
        assert g.command(ARM, 0) == m.MAV_RESULT_ACCEPTED and not h.vehicle.armed
        g.conn.write(captured)  # the same bytes again: a replay
        assert not wait_armed(h, g, True, 0.5)
        g.wait_text("Signing: replayed (old timestamp) COMMAND_LONG from system 255", 6.0)
        # a forger who knows the stream (link id, system, component) but not the key, far in the future:
        forger = m.MAVLink(None, srcSystem=255, srcComponent=g.mav.srcComponent)
        forger.signing.secret_key, forger.signing.sign_outgoing = OTHER_KEY, True
        forger.signing.link_id, forger.signing.timestamp = g.mav.signing.link_id, 2 ** 48 - 10
        g.conn.write(m.MAVLink_command_long_message(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(forger))
        assert not wait_armed(h, g, True, 0.5)
        assert g.command(ARM, 1) == m.MAV_RESULT_ACCEPTED  # the real station still commands
        assert g.command(ARM, 0) == m.MAV_RESULT_ACCEPTED
    finally:
        g.close()
    # what a restart reads back: the streams' timestamps, owner-only; a fresh start refuses the capture
    h.call(h.server.signing.save)
    stored = h.state_dir / "signing.json"
    assert stat.S_IMODE(stored.stat().st_mode) == 0o600
    assert KEY.hex() not in stored.read_text()
    restarted = LinkSigning.from_state_dir(KEY, None, h.state_dir)
    parser = restarted.parser(1, 1)
    (bad,) = parser.parse_buffer(captured)
    assert bad.get_type() == "BAD_DATA" and restarted.refusal(bad, parser)[2] == "replayed (old timestamp)"


def test_the_key_is_in_no_parameter_no_log_and_no_tlog(signed):
    h = signed
    names = h.server.params.names
    assert not [n for n in names if "KEY" in n]
    h.call(lambda: h.server.tlog.flush())
    tlog = h.server.tlog_path.read_bytes()
    assert KEY not in tlog and KEY.hex().encode() not in tlog


def test_setup_signing_from_this_computer_sets_the_key(tmp_path):
    h = Harness(tmp_path / "state").start()
    g = MiniGcs(h.port, timeout=1.0)
    try:
        g.connect()
        assert g.command(ARM, 1) == m.MAV_RESULT_ACCEPTED  # no key yet: unsigned commands work
        assert g.command(ARM, 0) == m.MAV_RESULT_ACCEPTED
        g.mav.setup_signing_send(1, 1, list(KEY), 0)
        g.wait_text("Signing: new key set, stored in signing.key")
        stored = tmp_path / "state" / "signing.key"
        assert stat.S_IMODE(stored.stat().st_mode) == 0o600 and read_key_file(stored) == KEY
        with pytest.raises(AssertionError, match="no COMMAND_ACK"):
            g.command(ARM, 1)
        g.mav.setup_signing_send(1, 1, list(OTHER_KEY), 0)  # unsigned: cannot change the key now
        g.wait_text("Signing: unsigned SETUP_SIGNING from system 255 ignored", 6.0)
        g.close()
        g = MiniGcs(h.port, timeout=3.0, key=KEY)
        g.connect()
        assert g.command(ARM, 1) == m.MAV_RESULT_ACCEPTED
        assert g.command(ARM, 0) == m.MAV_RESULT_ACCEPTED
        g.mav.setup_signing_send(1, 1, [0] * 32, 0)  # turning it off over the air is refused
        g.wait_text("cannot be turned off over MAVLink")
        assert h.server.signing.enabled
        h.call(lambda: h.server.tlog.flush())
        assert KEY not in h.server.tlog_path.read_bytes()  # SETUP_SIGNING is not logged
    finally:
        g.close()
        h.stop()


def test_setup_signing_is_refused_from_elsewhere_or_when_switched_off():
    s = LinkSigning(None)
    msg = m.MAVLink_setup_signing_message(1, 1, list(KEY), 0)
    assert s.setup(msg, from_setup_link=False, setup_allowed=True) == (
        False, "Signing: SETUP_SIGNING refused: only from a serial link or this computer (SIGN_SETUP 1)")
    assert not s.setup(msg, from_setup_link=True, setup_allowed=False)[0]
    assert not s.enabled
    assert s.setup(msg, from_setup_link=True, setup_allowed=True)[0] and s.enabled


def test_the_peer_link_signs_and_hears_only_signed_peers(tmp_path):
    h = Harness(tmp_path / "state", key=KEY, peer="udpin:127.0.0.1:0").start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    try:
        address = h.process.peer.address

        def peer_frames(sysid: int, key):
            mav = m.MAVLink(None, srcSystem=sysid, srcComponent=1)
            if key is not None:
                mav.signing.secret_key, mav.signing.sign_outgoing = key, True
                mav.signing.timestamp = h.server.signing.state.timestamp
            return (m.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(mav)
                    + m.MAVLink_global_position_int_message(0, 473977000, 85455000, 500000, 2000, 0, 0, 0, 0).pack(mav))

        for _ in range(5):
            sock.sendto(peer_frames(7, None) + peer_frames(8, KEY) + peer_frames(9, OTHER_KEY), address)
            time.sleep(0.05)
        end = time.monotonic() + 5.0
        while h.call(lambda: h.vehicle.contacts.get(8)) is None and time.monotonic() < end:
            time.sleep(0.02)
        assert h.call(lambda: h.vehicle.contacts.get(8)) is not None
        assert h.call(lambda: (h.vehicle.contacts.get(7), h.vehicle.contacts.get(9))) == (None, None)
        data, _ = sock.recvfrom(4096)  # what the vehicle tells us (we spoke to its udpin): signed with the key
        parser = LinkSigning(KEY).parser(255, 1)
        heard = [msg for msg in parser.parse_buffer(data) or () if msg.get_type() != "BAD_DATA"]
        assert heard and all(msg.get_signed() and msg.get_srcSystem() == 1 for msg in heard)
    finally:
        sock.close()
        h.stop()


def test_key_files(tmp_path):
    path = tmp_path / "vehicle.key"
    key = create_key_file(path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and len(key) == 32
    assert key == key_of_passphrase(path.read_text().split()[0])  # what MAVProxy's `signing key PASS` derives
    with pytest.raises(KeyFileError, match="exists already"):
        create_key_file(path)
    path.chmod(0o644)
    with pytest.raises(KeyFileError, match=r"may be read by others \(mode 0644\): chmod 600"):
        read_key_file(path)
    raw = tmp_path / "raw.key"
    raw.write_text(f"hex:{KEY.hex()}\n")
    raw.chmod(0o600)
    assert read_key_file(raw) == KEY
    raw.write_text("hex:abc\n")
    with pytest.raises(KeyFileError, match="64 hex digits"):
        read_key_file(raw)
    raw.write_text("\n")
    with pytest.raises(KeyFileError, match="is empty"):
        read_key_file(raw)
    with pytest.raises(KeyFileError, match="does not exist"):
        read_key_file(tmp_path / "missing.key")
    fresh = tmp_path / "fresh.key"  # what `--key FILE` of `companion` and `up` do with a missing file
    assert key_from_option(fresh, create=True) == (read_key_file(fresh), True)
    assert key_from_option(fresh, create=True) == (read_key_file(fresh), False)
    with pytest.raises(KeyFileError, match="does not exist"):
        key_from_option(tmp_path / "absent.key", create=False)
    with pytest.raises(KeyFileError, match="no directory"):
        key_from_option(tmp_path / "no" / "such.key", create=True)


def test_gcs_key_option_errors_are_one_line(tmp_path, capsys):
    assert gcs_cli.main(["gcs", "--key", str(tmp_path / "missing.key"), "arm"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "quatstack gcs: error: --key: key file" in err and "does not exist" in err
    path = tmp_path / "v.key"
    create_key_file(path)
    assert gcs_cli.main(["gcs", "--key", str(path), "--client", "mavsdk", "arm"]) == 2
    assert "--client mavsdk cannot sign" in capsys.readouterr().err


def test_signing_state_survives_a_corrupt_file(tmp_path):
    (tmp_path / "signing.json").write_text("{not json")
    s = LinkSigning(KEY, None, tmp_path)
    assert s.enabled and s.state.timestamp > 0
    s.save()
    assert json.loads((tmp_path / "signing.json").read_text())["timestamp"] >= s.state.timestamp - 1


def test_mavproxy_sets_up_signing_and_signs(tmp_path):
    """MAVProxy's signing module against the vehicle: `signing setup PASS` (SETUP_SIGNING from this
    computer) sets the vehicle's key; with signing off locally its `arm throttle` is ignored, with
    `signing key PASS` (the same passphrase a key file holds) it is accepted."""
    from test_mavproxy import MAVPROXY, MavproxyProcess, free_udp_port
    if MAVPROXY is None:
        pytest.skip("mavproxy.py not installed")
    port = free_udp_port()
    h = Harness(tmp_path / "state", links=[f"udpout:127.0.0.1:{port}"]).start()
    mp = MavproxyProcess(port, tmp_path, modules="arm,cmdlong,misc,signing")
    try:
        mp.expect("Detected vehicle 1:1", 15.0)
        mp.send("signing setup quatstack-test-pass", "Setup signing key")
        mp.expect("Signing: new key set")
        assert h.server.signing.enabled
        assert h.server.signing.state.secret_key == key_of_passphrase("quatstack-test-pass")
        mp.send("signing disable", "Disabled signing")
        mp.send("arm throttle", "unsigned COMMAND_LONG from system 255 ignored")
        assert not h.vehicle.armed
        mp.send("signing key quatstack-test-pass", "Setup signing key")
        mp.send("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED")
        assert h.vehicle.armed
        mp.send("disarm", "COMPONENT_ARM_DISARM: ACCEPTED")
    finally:
        mp.close()
        h.stop()


def test_mavsdk_hears_a_signed_vehicle_but_cannot_command_it(tmp_path):
    """MAVSDK 4.x's Python binding has no signing API (docs/mavlink.md, "Signing"): against a vehicle
    with a key it still finds the autopilot and reads its telemetry, and its commands are ignored."""
    mavsdk = pytest.importorskip("mavsdk.asyncio")
    import asyncio
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.plugins.action import ActionError
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from test_mavproxy import free_udp_port
    port = free_udp_port()
    h = Harness(tmp_path / "state", key=KEY, links=[f"udpout:127.0.0.1:{port}"]).start()

    async def session():
        cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
        async with mavsdk.Mavsdk(cfg) as mav:
            await mav.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await mav.first_autopilot(timeout_s=10.0)
            assert system is not None, "MAVSDK found no autopilot"
            telemetry = TelemetryAsync(system)
            async for position in telemetry.subscribe_position():
                break
            with pytest.raises(ActionError, match="TIMEOUT"):  # no COMMAND_ACK: the command was ignored
                await ActionAsync(system).arm()
            return position

    try:
        position = run_session(session, 30.0)
        assert abs(position.latitude_deg - ORIGIN[0]) < 1e-3
        assert not h.vehicle.armed and h.server.signing.refused["unsigned"] >= 1
    finally:
        h.stop()


def test_a_signed_fleet_hears_itself_through_the_router(tmp_path):
    """Two onboard processes with the same key and --peer to the fleet's router (missions/peer_router.py,
    what `quatstack peers` serves, on its own loop here) hear each other: the router passes signed
    frames as they are (an unsigned outsider is refused: test_the_peer_link_signs_and_hears_only_signed_peers)."""
    import asyncio
    import threading
    from missions.peer_router import open_router
    loop = asyncio.new_event_loop()
    threading.Thread(target=loop.run_forever, daemon=True).start()
    router, (host, port) = asyncio.run_coroutine_threadsafe(open_router("127.0.0.1", 0, seed=1), loop).result(5.0)
    peer = f"udpout:{host}:{port}"
    one = Harness(tmp_path / "one", sysid=1, speed=1.0, peer=peer, key=KEY).start()
    two = Harness(tmp_path / "two", sysid=2, start_position=(3.0, -2.0, 0.0), speed=1.0, peer=peer, key=KEY).start()
    try:
        end = time.monotonic() + 20.0
        while not (one.call(lambda: one.vehicle.contacts.get(2)) and two.call(lambda: two.vehicle.contacts.get(1))):
            assert time.monotonic() < end, "the signed drones did not hear each other"
            time.sleep(0.05)
        assert router.forwarded > 0 and one.process.peer.bad == 0 and two.process.peer.bad == 0
        assert one.server.signing.state.goodsig_count > 0
    finally:
        for h in (one, two):
            h.stop()
        loop.call_soon_threadsafe(router.transport.close)
        loop.call_soon_threadsafe(loop.stop)
