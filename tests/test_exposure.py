"""Network exposure by default: what `quatstack up hopf_static` starts (missions/launcher.py: the
simulator with a ground-targets link, a companion with its two ground-station links, its armband
socket and its firmware link) opens sockets on loopback only, read from the kernel's tables
(/proc/net/{tcp,udp,tcp6,udp6} matched to each child's socket inodes in /proc/PID/fd).  With `--key` (Launch key_file) every companion signs: a ground station
with the key reads and writes a parameter over the real socket, one without the key cannot write."""

from __future__ import annotations

import ipaddress
import os
import re
import time
from pathlib import Path

import pytest

from companion.signing import create_key_file
from missions.gcs_client import GcsClient, GcsTimeout
from missions.launcher import Launch

pytestmark = pytest.mark.skipif(not Path("/proc/net/udp").exists(), reason="needs Linux /proc/net")
TCP_LISTEN = "0A"


def socket_inodes(pid: int) -> set[str]:
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        found = re.fullmatch(r"socket:\[(\d+)\]", target)
        if found:
            inodes.add(found.group(1))
    return inodes


def _address(text: str) -> tuple[str, int]:
    host, port = text.split(":")
    raw = bytes.fromhex(host)
    if len(raw) == 4:
        ip = ipaddress.IPv4Address(raw[::-1])
    else:  # four little-endian 32-bit words
        ip = ipaddress.IPv6Address(b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4)))
    return str(ip), int(port, 16)


def sockets_of(pid: int) -> list[dict]:
    """The Internet sockets process `pid` holds: kind, local and remote (host, port), TCP state."""
    inodes = socket_inodes(pid)
    found = []
    for kind in ("tcp", "udp", "tcp6", "udp6"):
        path = Path(f"/proc/net/{kind}")
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] in inodes:
                found.append({"kind": kind, "local": _address(fields[1]), "remote": _address(fields[2]),
                              "listening": kind.startswith("udp") or fields[3] == TCP_LISTEN})
    return found


def is_loopback(host: str) -> bool:
    return ipaddress.ip_address(host).is_loopback


@pytest.fixture(scope="module")
def launched(tmp_path_factory):
    root = tmp_path_factory.mktemp("exposure")
    key_file = root / "fleet.key"
    create_key_file(key_file)
    launch = Launch("hopf_static", gcs_port=None, api_base=None, sim_base=0, state_root=root / "state",
                    armband_base=None, targets_port=None, key_file=key_file)
    launch.start()
    try:
        end = time.monotonic() + 60.0  # the companions are up once their firmware link (TCP) is connected
        while not all(any(s["kind"] == "tcp" and not s["listening"] for s in sockets_of(p.pid))
                      for p, name in zip(launch.procs, launch.names) if "companion" in name):
            assert launch.alive(), launch.exited()
            assert time.monotonic() < end, "the companions did not connect to the simulator"
            time.sleep(0.1)
        yield launch, key_file
    finally:
        launch.stop()


def test_nothing_listens_beyond_loopback(launched):
    launch, _ = launched
    seen = {}
    for proc, name in zip(launch.procs, launch.names):
        sockets = sockets_of(proc.pid)
        seen[name] = sockets
        assert sockets, f"{name}: no sockets found"
        for s in sockets:
            assert is_loopback(s["local"][0]), f"{name} has a {s['kind']} socket on {s['local']}"
    companion = seen["the companion of vehicle 1"]
    # two ground-station links and the armband input (UDP), the firmware link (TCP)
    assert sum(s["kind"] == "udp" for s in companion) >= 3
    simulator = seen["the simulator"]
    assert any(s["kind"] == "tcp" and s["listening"] and s["remote"][1] == 0 for s in simulator)  # 4560 + i
    assert any(s["kind"] == "udp" for s in simulator)  # the ground targets' link


def test_up_with_a_key_signs_every_companion(launched):
    launch, key_file = launched
    log = (launch.state_root / "companion-sys1.log").read_text()
    assert f"signing: MAVLink 2 signing of every link, key {key_file}" in log
    from companion.signing import read_key_file
    with GcsClient(f"udpin:127.0.0.1:{launch.gcs_port}", sysid=1, timeout=10.0, key=read_key_file(key_file)) as gcs:
        assert gcs.param_set("MIS_TAKEOFF_ALT", 3.5).value == 3.5
    with GcsClient(f"udpin:127.0.0.1:{launch.gcs_port}", sysid=1, timeout=1.5) as unsigned:  # hears, cannot write
        assert unsigned.param_get("MIS_TAKEOFF_ALT").value != 4.5
        with pytest.raises(GcsTimeout):
            unsigned.param_set("MIS_TAKEOFF_ALT", 4.5)
