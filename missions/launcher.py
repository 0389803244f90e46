"""Start the processes a user flies: the sitl process and one companion process per vehicle.

    with Launch(scenario_path, speed=None) as launch:   # processes up, ports known
        launch.gcs_port, launch.api_ports, launch.truth_dir ...

Ports follow PX4 SITL: every vehicle sends to one ground-station port (default UDP 14550, told
apart by system id, as QGroundControl expects) and vehicle i to an offboard/API port 14540 + i;
the simulator serves vehicle i on TCP 4560 + i. A base of 0 / None picks free ports instead
(tests, demo). Companion i listens for armband datagrams on UDP 127.0.0.1:armband_base + i, free
ports by default (`quatstack up` asks for 14650; `armband=False`: no armband socket), so that
launches side by side never meet on a fixed armband port.
Fleets (more than one vehicle): a `quatstack peers` router on UDP 127.0.0.1:peer_port (free by
default; `quatstack up` asks for 14600) with the scenario's `[peers]` loss, delay and jitter
(seeded by the scenario's seed), and every companion gets `--peer udpout:` to it and the table's
rate as PEER_RATE (`peers=False`: no router; True: one even for a single vehicle).
The simulator's link for ground stations (`quatstack sitl --targets-link`), opened for every
scenario on UDP 127.0.0.1:targets_port (free by default; `quatstack up` asks for 14590): the
simulator's SIM_* fault parameters (system 250) and a scenario's `[[targets]]` as MAVLink systems,
where a joystick's MANUAL_CONTROL to a target's system id drives it.
With `key_file`, every companion signs its links with that key (`--key`; companion/signing.py).
Children are started with this Python; stopping (or a crash of any child) stops them all, and
they die with the launcher however it ends, kill -9 included (missions/parent_watch.py: start a
launch from a thread that outlives it, the main one).  A port a child would listen on that a
stale process holds already is a LaunchError naming that process (pid and command line).

Logs: each child writes to its own file in the state directory (sitl.log, companion-sysN.log),
kept after the stop; `exited()` names the children that are gone, with status and log.
Stopping sends SIGTERM, which both handle as a clean stop: not SIGINT, which a child started from
a script's background job (`quatstack up x &`) inherits as ignored.  A child still there after
`timeout` is killed.

CPU placement: `cpus=[0]` (or "0", "0,1", "0-3") pins the simulator and every companion to those
CPUs (Linux sched_setaffinity); None (the default) or "none" pins nothing.  Nothing is pinned by
default: in lockstep flight unpinned measured as fast as every process on one CPU, or faster;
the simulator and the companion on CPUs of their own is faster only on an otherwise idle machine
and collapses when other work shares a CPU; a fleet needs every core (docs/sitl.md,
docs/BENCHMARKS.md).  `sim_cpus` pins the simulator elsewhere than the
companions (benchmarks); it defaults to `cpus`.  A bad list or a CPU this process may not use
raises LaunchError with a one-line message.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from companion.param_store import owner_only, private_dir
from missions.parent_watch import GRACE_ENV, PARENT_ENV
from missions.port_holder import port_holder
from missions.scenario import load_scenario, resolve_scenario_path

# s the simulator waits after the launcher dies (kill -9) before its own SIGTERM: its companions,
# told at the same moment, stop on theirs first instead of on "the simulator closed the connection"
SIM_PARENT_GRACE = 1.0


class LaunchError(RuntimeError):
    pass


def parse_cpus(cpus) -> frozenset[int] | None:
    """A CPU list, "0", "0,1", "0-3,6" or an iterable of ints, checked against the CPUs this
    process may run on; None (or "") means no pinning.  LaunchError (one line) when it is bad."""
    if cpus is None or (isinstance(cpus, str) and cpus.strip().lower() in ("", "none")):
        return None
    if not hasattr(os, "sched_setaffinity"):
        raise LaunchError("CPU pinning needs Linux (os.sched_setaffinity)")
    wanted: set[int] = set()
    if isinstance(cpus, str):
        for part in cpus.split(","):
            part = part.strip()
            lo, dash, hi = part.partition("-")
            try:
                first, last = int(lo), int(hi) if dash else int(lo)
            except ValueError:
                raise LaunchError(f"bad CPU list {cpus!r}: expected numbers like 0 or 0,1 or 0-3") from None
            if first < 0 or last < first:
                raise LaunchError(f"bad CPU list {cpus!r}: {part!r} is not a CPU number or range")
            wanted.update(range(first, last + 1))
    else:
        try:
            wanted = {int(c) for c in cpus}
        except (TypeError, ValueError):
            raise LaunchError(f"bad CPU list {cpus!r}: expected CPU numbers") from None
        if not wanted or min(wanted) < 0:
            raise LaunchError(f"bad CPU list {sorted(wanted)}: expected CPU numbers 0 and up")
    usable = os.sched_getaffinity(0)
    missing = sorted(wanted - usable)
    if missing:
        raise LaunchError(f"CPU {', '.join(map(str, missing))} {'is' if len(missing) == 1 else 'are'} not "
                          f"available (this process may use {_cpu_text(usable)})")
    return frozenset(wanted)


def _cpu_text(cpus) -> str:
    """{0, 1, 2, 5} -> '0-2,5'."""
    out, run = [], []
    for c in sorted(cpus):
        if run and c == run[-1] + 1:
            run.append(c)
            continue
        if run:
            out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
        run = [c]
    if run:
        out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
    return ",".join(out)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Launch:
    """The simulator and the companions of one scenario, as child processes (module docstring)."""

    def __init__(self, scenario: str | Path, speed: float | None = None, realtime: bool = False,
                 gcs_port: int | None = 14550, api_base: int | None = 14540, sim_base: int = 4560,
                 state_root: str | Path | None = None, truth_dir: str | Path | None = None,
                 extra_links: list[str] = (), quiet: bool = True, duration: float | None = None,
                 cpus=None, sim_cpus=None, armband_base: int | None = None, armband: bool = True,
                 peers: bool | None = None, peer_port: int | None = None, targets_port: int | None = None,
                 key_file: str | Path | None = None):
        self.path = resolve_scenario_path(scenario)
        self.scenario = load_scenario(self.path)  # fail early, with the loader's one-line errors
        self.speed, self.realtime = speed, realtime
        self.cpus = parse_cpus(cpus)  # fail early, before anything is started
        self.sim_cpus = parse_cpus(sim_cpus) if sim_cpus is not None else self.cpus
        self.gcs_port = gcs_port if gcs_port else free_udp_port()
        n = len(self.scenario.vehicles)
        self.api_ports = [(api_base + i) if api_base else free_udp_port() for i in range(n)]
        self.armband_ports = ([(armband_base + i) if armband_base else free_udp_port() for i in range(n)]
                              if armband else [])  # UDP, companion i listens for armband datagrams
        self.sim_base = sim_base
        self.peer_settings = dict(self.scenario.peers or {})  # [peers]: rate, loss, delay, jitter
        self.peers = n > 1 if peers is None else bool(peers)
        self.peer_port = (peer_port if peer_port else free_udp_port()) if self.peers else None
        self.targets_port = targets_port if targets_port else free_udp_port()
        self.state_root = Path(state_root) if state_root else Path.home() / ".local" / "state" / "quatstack"
        self.truth_dir = Path(truth_dir) if truth_dir else None
        self.extra_links = list(extra_links)
        # every companion signs its links with this key file (--key); absolute, as the children run elsewhere
        self.key_file = Path(key_file).resolve() if key_file is not None else None
        self.quiet = quiet
        self.duration = duration  # simulated seconds after which the simulator stops (None: never)
        self.procs: list[subprocess.Popen] = []
        self.names: list[str] = []  # who each child is, for messages ("the simulator", ...)
        self.logs: list[Path] = []
        self._log_files: list = []
        self.sim_addresses: list[str] = []

    def _spawn(self, name: str, args: list[str], log: Path, cpus=None, grace: float = 0.0) -> subprocess.Popen:
        env = {**os.environ, "MAVLINK20": "1", "PYTHONUNBUFFERED": "1",  # a log is up to date when read
               PARENT_ENV: str(os.getpid()),  # the child dies with this process (missions/parent_watch.py)
               GRACE_ENV: str(grace)}  # that many s later
        out = open(log, "w", opener=owner_only)
        # A child inherits the CPU mask of the thread that starts it: pin this thread for the
        # spawn and put it back (no preexec_fn, which is unsafe with threads; no taskset needed).
        saved = None
        if cpus is not None:
            saved = os.sched_getaffinity(0)
            os.sched_setaffinity(0, cpus)
        try:
            proc = subprocess.Popen([sys.executable, "-m", "missions.cli", *args], stdout=out,
                                    stderr=subprocess.STDOUT, env=env,
                                    cwd=Path(__file__).resolve().parents[1], start_new_session=True)
        finally:
            if saved is not None:
                os.sched_setaffinity(0, saved)
        self.procs.append(proc)
        self.names.append(name)
        self.logs.append(log)
        self._log_files.append(out)
        return proc

    def ports_held(self) -> list[str]:
        """One line per port a child would listen on that another process holds already, naming it."""
        wanted = [(self.sim_base + i, "tcp", f"the simulator's vehicle {i + 1}")
                  for i in range(len(self.scenario.vehicles)) if self.sim_base]
        wanted += [(port, "udp", f"the armband of vehicle {i + 1}") for i, port in enumerate(self.armband_ports)]
        if self.peer_port:
            wanted.append((self.peer_port, "udp", "the peer router"))
        if self.targets_port:
            wanted.append((self.targets_port, "udp", "the simulator's link for ground stations"))
        held = []
        for port, kind, what in wanted:
            holder = port_holder(port, kind)
            if holder is not None:
                pid = holder.split()[1]
                held.append(f"port {port} ({kind.upper()}, {what}) is held by {holder}: stop it (kill {pid}) "
                            f"or choose another port")
        return held

    def start(self, timeout: float = 30.0) -> "Launch":
        held = self.ports_held()
        if held:  # a stale process of an earlier launch, most likely: say who, rather than "address in use"
            raise LaunchError(held[0])
        private_dir(self.state_root)
        sim_args = ["sitl", str(self.path), "--base-port", str(self.sim_base)]
        if self.speed:
            sim_args += ["--speed", str(self.speed)]
        if self.realtime:
            sim_args += ["--realtime"]
        if self.truth_dir:
            sim_args += ["--truth-log", str(self.truth_dir)]
        if self.duration:
            sim_args += ["--duration", str(self.duration)]
        if self.targets_port:
            sim_args += ["--targets-link", f"udpin:127.0.0.1:{self.targets_port}"]
        sim_log = self.state_root / "sitl.log"
        deadline = time.monotonic() + timeout
        sim = self._spawn("the simulator", sim_args, sim_log, cpus=self.sim_cpus,
                          grace=SIM_PARENT_GRACE)  # its companions stop first, as in stop()
        for line in _lines_until_ready(sim, "the simulator", sim_log, deadline, timeout):
            if line.startswith("vehicle "):
                self.sim_addresses.append(line.split()[-1])
        if self.peers:
            settings = self.peer_settings
            peer_args = ["peers", "--port", str(self.peer_port), "--seed", str(getattr(self.scenario, "seed", 0))]
            for key in ("loss", "delay", "jitter"):
                if settings.get(key):
                    peer_args += [f"--{key}", repr(float(settings[key]))]
            if self.realtime:
                peer_args += ["--clock", "wall"]
            router = self._spawn("the peer router", peer_args, self.state_root / "peers.log", cpus=self.sim_cpus)
            for _ in _lines_until_ready(router, "the peer router", self.state_root / "peers.log", deadline, timeout):
                pass
        for i, spec in enumerate(self.scenario.vehicles):
            sysid = i + 1
            links = [f"udpout:127.0.0.1:{self.gcs_port}", f"udpout:127.0.0.1:{self.api_ports[i]}",
                     *self.extra_links]
            args = ["companion", "--airframe", spec.airframe.path or spec.airframe.name, "--bridge", "sitl",
                    "--fc", self.sim_addresses[i], "--sysid", str(sysid), "--controller", spec.controller,
                    "--estimator", spec.estimator, "--origin", *map(str, self.scenario.origin),
                    "--state-dir", str(self.state_root / f"sys{sysid}")]
            params = dict(spec.params or {})
            if self.peers:
                args += ["--peer", f"udpout:127.0.0.1:{self.peer_port}"]
                if self.peer_settings.get("rate") is not None:
                    params.setdefault("PEER_RATE", float(self.peer_settings["rate"]))
            for name, value in params.items():
                args += ["--param", f"{name}={value!r}"]  # the scenario's [vehicles.params]
            if self.armband_ports:
                args += ["--armband", f"udpin:127.0.0.1:{self.armband_ports[i]}"]
            if self.key_file is not None:
                args += ["--key", str(self.key_file)]
            if spec.mocap is None and spec.estimator != "ins":
                args.append("--truth")  # no motion capture: fly on ground truth (ins flies on its sensors)
            for link in links:
                args += ["--gcs", link]
            self._spawn(f"the companion of vehicle {sysid}", args, self.state_root / f"companion-sys{sysid}.log",
                        cpus=self.cpus)
        return self

    def alive(self) -> bool:
        return all(p.poll() is None for p in self.procs)

    def exited(self) -> list[str]:
        """One line for each child that has exited: who, how, and where its log is."""
        return [f"{name} (pid {p.pid}) exited with {_status(p.returncode)}; log {log}: {_last_line(log)}"
                for p, name, log in zip(self.procs, self.names, self.logs) if p.poll() is not None]

    def stop(self, timeout: float = 10.0) -> None:
        # the companions and the router first, and only once they have ended the simulator (it
        # writes its logs): a simulator gone first ends a companion on "the simulator closed the
        # connection" before it reads its own SIGTERM
        end = time.monotonic() + timeout
        self._terminate(self.procs[1:], end - timeout / 2)
        self._terminate(self.procs[:1], end)
        for handle in self._log_files:
            handle.close()
        self.procs.clear()
        self.names.clear()
        self.logs.clear()
        self._log_files.clear()

    @staticmethod
    def _terminate(procs: list[subprocess.Popen], deadline: float) -> None:
        """SIGTERM to each process group, then wait until `deadline`; SIGKILL for what is left."""
        for p in procs:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        for p in procs:
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def _lines_until_ready(proc: subprocess.Popen, name: str, log: Path, deadline: float, timeout: float):
    """The lines a child writes to its log (read as it grows) until it writes `ready`; LaunchError
    when it exits first or the deadline passes."""
    with log.open(errors="replace") as reader:
        pending = ""
        while True:
            pending += reader.readline()
            if not pending.endswith("\n"):
                if proc.poll() is not None:
                    raise LaunchError(f"{name} exited with {_status(proc.returncode)} before it was "
                                      f"ready (log {log}: {_last_line(log)})")
                if time.monotonic() > deadline:
                    raise LaunchError(f"{name} did not report ready within {timeout:g} s (log {log})")
                time.sleep(0.02)
                continue
            line, pending = pending.strip(), ""
            if line == "ready":
                return
            yield line


def _status(returncode: int) -> str:
    if returncode < 0:
        return f"signal {signal.Signals(-returncode).name}"
    return f"status {returncode}"


def _last_line(log: Path) -> str:
    """The log's last non-empty line, shortened, or "empty"."""
    try:
        lines = [line.strip() for line in log.read_text(errors="replace").splitlines() if line.strip()]
    except OSError:
        return "unreadable"
    return repr(lines[-1][-200:]) if lines else "empty"
