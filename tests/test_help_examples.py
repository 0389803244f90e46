"""Every example in every `quatstack ... --help` runs, as a user would type it, and succeeds.

The examples are collected from the parsers themselves (the `examples:` block of each epilog),
so a new example without a run here fails `test_every_help_example_is_run`.  They run as real
processes in a scratch directory that holds the files they name (mission.plan, my.toml,
my_fleet.toml, and missions/ for the paths into the repository), with HOME there too (state
directories), and with the well-known ports (4560, 14540, 14550, 14580, 14600, 14650) moved to free ones,
explicit or implied by a default, so that tests running beside each other do not meet.
A command that serves until stopped (sitl, companion, fc-emulator, up, peers) is started, waited for
until it says it is ready, and stopped at the end with Ctrl-C (SIGINT), as a user stops it.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from missions.cli import build_parser
from missions.launcher import Launch
from missions.mission_files import read_mission

ROOT = Path(__file__).resolve().parents[1]
WELL_KNOWN_PORTS = (4560, 14540, 14550, 14580, 14600, 14650)
READY = {"sitl": "ready", "companion": "companion sys", "fc-emulator": "ready", "up": "stops everything",
         "peers": "ready"}
SERVES = set(READY)  # commands that run until stopped


def help_examples() -> dict[str, list[str]]:
    """`quatstack run` -> its examples, one command line each (continuations joined, comments cut)."""
    found: dict[str, list[str]] = {}

    def walk(parser: argparse.ArgumentParser, path: str) -> None:
        lines, block = (parser.epilog or "").splitlines(), False
        for i, line in enumerate(lines):
            if re.fullmatch(r"examples?:", line.strip()):
                block = True
            elif block and not line.strip():
                block = False
            elif block and line.startswith("  quatstack "):
                text = line
                while text.rstrip().endswith("\\"):
                    i += 1
                    text = text.rstrip()[:-1] + " " + lines[i].strip()
                found.setdefault(path, []).append(" ".join(text.split("  #", 1)[0].split()))
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, f"{path} {name}")

    walk(build_parser(), "quatstack")
    return found


def free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Shell:
    """Runs example command lines: `A && B` (each must succeed), `A &` (served in the background),
    `A > FILE`; `quatstack` is this checkout's `python -m missions.cli`."""

    def __init__(self, scratch: Path):
        self.dir = scratch
        self.ports = {4560: free_port(socket.SOCK_STREAM), 14540: free_port(), 14550: free_port(), 14580: free_port(),
                      14600: free_port(), 14650: free_port()}
        self.env = {**os.environ, "HOME": str(scratch), "PYTHONUNBUFFERED": "1"}
        self.servers: list[tuple[str, subprocess.Popen, Path]] = []
        self.words: dict[str, str] = {}  # placeholders in examples (PORT) -> what a server printed
        self.ready = dict(READY)  # what each server prints when it is ready (a test may ask for more)

    def argv(self, command: str) -> list[str]:
        for word, value in self.words.items():
            command = command.replace(word, value)
        command = re.sub(r"(?<=:)(%s)\b" % "|".join(map(str, WELL_KNOWN_PORTS)),
                         lambda m: str(self.ports[int(m.group(1))]), command)
        words = shlex.split(command)
        assert words[0] == "quatstack", command
        sub, p = words[1], self.ports
        implied = {  # the defaults that name a well-known port, given explicitly
            "sitl": [("--base-port", str(p[4560]))],
            "companion": [("--fc", f"tcp:127.0.0.1:{p[4560]}"), ("--gcs", f"udpout:127.0.0.1:{p[14550]}")],
            "fc-emulator": [("--sim", f"tcp:127.0.0.1:{p[4560]}")],
            "up": [("--gcs-port", str(p[14550])), ("--api-port", str(p[14540])), ("--sim-port", str(p[4560])),
                   ("--armband-port", str(p[14650])), ("--peer-port", str(p[14600]))],
            "peers": [("--port", str(p[14600]))],
            "gcs": [("--connect", f"udpin:127.0.0.1:{p[14550]}")],
        }.get(sub, [])
        extra = [item for option, value in implied if option not in words for item in (option, value)]
        return [sys.executable, "-m", "missions.cli", sub, *extra, *words[2:]]

    def run(self, line: str) -> None:
        """Run one example line; every command in it must exit 0 (servers: say they are ready)."""
        for command in line.split(" && "):
            background = command.endswith(" &")
            command, _, output = command.removesuffix(" &").partition(" > ")
            argv = self.argv(command)
            if background or argv[3] in SERVES:
                self.serve(argv)
                continue
            stdout = open(self.dir / output.strip(), "w") if output else subprocess.PIPE
            try:
                proc = subprocess.run(argv, cwd=self.dir, env=self.env, stdout=stdout, stderr=subprocess.PIPE,
                                      text=True, timeout=240)
            finally:
                if output:
                    stdout.close()
            assert proc.returncode == 0, f"{command}: exit {proc.returncode}: {proc.stderr[-2000:]}"
            assert "Traceback" not in proc.stderr, proc.stderr

    def serve(self, argv: list[str]) -> None:
        log = self.dir / f"server{len(self.servers)}.log"
        with log.open("w") as out:
            proc = subprocess.Popen(argv, cwd=self.dir, env=self.env, stdout=out, stderr=subprocess.STDOUT)
        self.servers.append((" ".join(argv[3:]), proc, log))
        end = time.monotonic() + 90
        while self.ready[argv[3]] not in log.read_text(errors="replace"):
            assert proc.poll() is None, f"{' '.join(argv[3:])} exited: {log.read_text()[-2000:]}"
            assert time.monotonic() < end, f"{' '.join(argv[3:])} never said it was ready: {log.read_text()}"
            time.sleep(0.05)
        found = re.search(r"^vehicle 0 \S+ tcp:127\.0\.0\.1:(\d+)$", log.read_text(), re.M)
        if found:  # what `quatstack sitl ... --base-port 0` prints; the next example says PORT
            self.words["PORT"] = found.group(1)

    def stop(self) -> None:
        """Ctrl-C every server, newest first; each must end cleanly (0, or 130 after Ctrl-C)."""
        failures = []
        for command, proc, log in reversed(self.servers):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            try:
                code = proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()
                code = "no end after Ctrl-C"
            text = log.read_text(errors="replace")
            if code not in (0, 130) or "Traceback" in text:
                failures.append(f"{command}: {code}: {text[-1500:]}")
        self.servers.clear()
        assert not failures, "\n".join(failures)


def scratch_dir(path: Path, links=(), copies=None) -> Path:
    """A working directory for examples: checkout entries linked in by name, files copied in
    ({name: source}), and the two-vehicle `my_fleet.toml` the examples name."""
    path.mkdir()
    for name in links:
        (path / name).symlink_to(ROOT / name)
    for name, source in (copies or {}).items():
        shutil.copy(ROOT / source, path / name)
    (path / "my_fleet.toml").write_text('name = "my_fleet"\n[[vehicles]]\nposition = [0.0, 0.0, 0.0]\n'
                                        '[[vehicles]]\nposition = [3.0, 0.0, 0.0]\n')
    return path


@pytest.fixture
def shell(tmp_path):
    sh = Shell(scratch_dir(tmp_path / "examples", links=("missions",),
                           copies={"mission.plan": "missions/plans/demo_square.plan",
                                   "my.toml": "missions/scenarios/step.toml"}))
    yield sh
    sh.stop()


EXAMPLES = help_examples()


def test_every_help_example_is_run():
    assert set(EXAMPLES) == {"quatstack run", "quatstack up", "quatstack sitl", "quatstack companion",
                             "quatstack gcs", "quatstack fc-emulator", "quatstack campaign", "quatstack armband",
                             "quatstack peers"}
    for examples in EXAMPLES.values():  # and each parses, so a renamed option is caught here too
        for line in examples:
            for command in line.split(" && "):
                argv = shlex.split(command.removesuffix(" &").partition(" > ")[0])
                build_parser().parse_args(argv[1:])


@pytest.mark.parametrize("line", EXAMPLES["quatstack run"])
def test_run_examples(shell, line):
    shell.run(line)
    outputs = [w for w in shlex.split(line) if w.startswith("out/")]
    assert outputs and all((shell.dir / w).stat().st_size > 0 for w in outputs)


@pytest.mark.parametrize("line", EXAMPLES["quatstack campaign"])
def test_campaign_examples(shell, line):
    shell.run(line)
    words = shlex.split(line)
    out = shell.dir / words[words.index("--out") + 1]
    rows = (out / "trials.csv").read_text().splitlines()
    assert len(rows) == 1 + int(words[words.index("--trials") + 1])  # a header and a row per trial
    assert (out / "summary.png").stat().st_size > 0


@pytest.mark.parametrize("line", EXAMPLES["quatstack up"] + EXAMPLES["quatstack sitl"])
def test_serving_examples_start_and_stop_cleanly(shell, line):
    shell.run(line)
    assert len(shell.servers) == 1


@pytest.mark.parametrize("line", EXAMPLES["quatstack peers"])
def test_peers_examples_forward_between_members(shell, line):
    from vocabulary import mavlink_codec as codec
    shell.run(line)
    a, b = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    packer = codec.Packer(2, 1)
    with a, b:
        for s in (a, b):
            s.connect(("127.0.0.1", shell.ports[14600]))
            s.settimeout(0.2)
        got = None
        for k in range(200):  # until both are members and a copy survives the example's loss and delay
            a.send(b"join")
            b.send(packer.pack(codec.GLOBAL_POSITION_INT, 50 * k, 0, 0, 0, 0, 0, 0, 0, 0))  # 0.05 s of flight each
            try:
                got = a.recv(64)
                break
            except socket.timeout:
                continue
    assert got is not None and got[0] == codec.MAGIC_V2 and got[5] == 2  # b's report, from system 2


@pytest.mark.parametrize("line", EXAMPLES["quatstack armband"])
def test_armband_examples_send_or_record(shell, line):
    from companion.armband import decode_datagram, load_samples
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as listener:  # where the examples send
        listener.bind(("127.0.0.1", shell.ports[14650]))
        listener.setblocking(False)
        shell.run(line)
        received = []
        while True:
            try:
                received.append(decode_datagram(listener.recv(65536)))
            except BlockingIOError:
                break
    words = shlex.split(line)
    if "--record" in words:
        assert not received and len(load_samples(shell.dir / words[words.index("--record") + 1])) > 100
    else:
        assert len(received) > 50 and [s.t for s in received] == sorted(s.t for s in received)
        assert all((s.q is None) == ("--raw-imu" in words) for s in received)


def test_companion_examples_fly_as_one_session(shell):
    shell.ready["companion"] = "ready to arm"  # as the help says to wait for, before `gcs arm`
    for line in EXAMPLES["quatstack companion"]:  # simulator &, companion, then a ground station
        shell.run(line)
    assert len(shell.servers) == 2


def test_fc_emulator_examples_connect_as_one_session(shell):
    from missions.gcs_client import GcsClient
    for line in EXAMPLES["quatstack fc-emulator"]:  # simulator, emulated flight controller, companion
        shell.run(line)
    assert len(shell.servers) == 3
    with GcsClient(f"udpin:127.0.0.1:{shell.ports[14550]}", timeout=20.0) as gcs:  # the vehicle is there
        assert gcs.sysid == 1


def test_gcs_examples_in_order_against_a_vehicle(shell, tmp_path):
    launch = Launch("demo_field", gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state")
    with launch:
        shell.ports[14550] = launch.gcs_port  # where this vehicle sends, as `quatstack up` does to 14550
        for line in EXAMPLES["quatstack gcs"]:
            shell.run(line)
    for name in ("vehicle1.waypoints", "mission.waypoints"):  # the home is the vehicle's, AMSL
        downloaded = read_mission(shell.dir / name)
        assert len(downloaded.items) == len(read_mission(shell.dir / "mission.plan").items)
        assert downloaded.home_position[:2] == pytest.approx(launch.scenario.origin[:2], abs=1e-5)
