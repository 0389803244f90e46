"""Load: a fleet flying in real time with three ground stations on it, sampled every minute.

    .venv/bin/python bench/soak.py --minutes 30 --vehicles 10

Starts what `quatstack up --realtime` starts (missions/launcher.py's Launch: `quatstack sitl
--realtime`, the peer router, one `quatstack companion` per vehicle) for a generated scenario of
--vehicles thesis quads 3 m apart, and three ground stations:
- pymavlink (this process): one listener on the ground-station port every vehicle sends to,
  counting each vehicle's messages; a commander that arms every vehicle and takes it off to
  --altitude through its API port (missions/gcs_client.py), then, round robin over vehicles 2..N
  (1..N without MAVSDK), uploads a mission (5 to 20 waypoints, new positions every time), downloads it and compares
  item by item, one transfer every --mission-every s;
- MAVSDK (mavsdk 4.x native, a thread of this process) on a link of its own: telemetry position
  of vehicle 1 counted, and the same upload / download / compare on vehicle 1;
- MAVProxy (its own process) on another link, forwarding everything to a pymavlink counter here
  (--streamrate -1: it asks for no stream rates of its own).
The companions run with QUATSTACK_LOOP_STATS (companion/loop_stats.py): each writes its loop's
jitter |wall interval − frame interval| (p50 / p99 / max), lag behind the frame clock, missed frames
and RSS every --sample s;
QUATSTACK_TRACEMALLOC traces allocations in the companions of --tracemalloc (vehicle 1 by default:
tracing slows every allocation, so it is not put on all).

Every --sample s (60): each process's RSS (/proc/PID/status VmRSS) and CPU (/proc/PID/stat utime +
stime over the interval, % of one core), each companion's last loop line, who is in the air (the
listener's LOCAL_POSITION_NED), the machine's load average. At the end, markdown tables: per
sample, per process (RSS first / last, slope by least squares over the samples after the first, kB
per minute; traced memory slope; CPU mean / max), per vehicle (worst minute's jitter, worst lag, missed,
message rates at each ground station against the configured rates, mission round trips).
Exit status 1 when a check fails (printed under "checks"): a process died, a vehicle was not in
the air at a sample, a mission came back different, a ground station did not hear a vehicle, a
rate outside 0.5x .. 1.5x its configured value, a companion wrote no loop line; the state directory
(every process's log, the companions' loop lines and tlogs) is then kept and named. --json FILE
keeps every sample.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ["MAVLINK20"] = "1"

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from companion.loop_stats import FILE_NAME, LOOP_STATS_ENV, TRACEMALLOC_ENV, rss_kb  # noqa: E402
from companion.mavlink_server import DEFAULT_STREAMS  # noqa: E402
from missions.gcs_client import GcsClient  # noqa: E402
from missions.launcher import Launch, free_udp_port  # noqa: E402
from missions.mission_files import PlanItem  # noqa: E402

CLK_TCK = os.sysconf("SC_CLK_TCK")
ORIGIN = (47.397742, 8.545594, 488.0)
RATED = ("HEARTBEAT", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")  # the rate columns
CONFIGURED = {name: DEFAULT_STREAMS[getattr(mavutil.mavlink, f"MAVLINK_MSG_ID_{name}")] for name in RATED}
RATE_BAND = (0.5, 1.5)  # a rate outside this share of its configured value fails the check
MAVSDK_SYSID = 1


def scenario_text(vehicles: int) -> str:
    """N thesis quads on a grid 3 m apart, motion capture at 100 Hz (like demo_field)."""
    side = int(np.ceil(np.sqrt(vehicles)))
    lines = ['name = "soak"', f'description = "{vehicles} thesis quads for bench/soak.py"', "duration = 36000.0",
             "seed = 14", f"origin = [{ORIGIN[0]}, {ORIGIN[1]}, {ORIGIN[2]}]"]
    for i in range(vehicles):
        lines += ["", "[[vehicles]]", 'airframe = "thesis_quad"', 'controller = "state_feedback"',
                  f"position = [{3.0 * (i // side):.1f}, {3.0 * (i % side):.1f}, 0.0]", "", "[vehicles.mocap]",
                  "rate = 100.0"]
    return "\n".join(lines) + "\n"


def cpu_seconds(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/stat") as handle:
            fields = handle.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def machine_busy() -> tuple[float, float]:
    """(busy, total) jiffies of all CPUs since boot (/proc/stat), for the machine's own load."""
    with open("/proc/stat") as handle:
        values = [int(v) for v in handle.readline().split()[1:]]
    idle = values[3] + values[4]  # idle + iowait
    return sum(values) - idle, sum(values)


def slope_per_minute(minutes: list[float], values: list[float]) -> float | None:
    """Least-squares slope (unit per minute) of the samples after the first (the start-up one)."""
    pairs = [(t, v) for t, v in list(zip(minutes, values))[1:] if v is not None]
    if len(pairs) < 2:
        return None
    t, v = np.array(pairs, dtype=float).T
    return float(np.polyfit(t, v, 1)[0])


def mission_items(rng: random.Random, home: tuple[float, float]) -> list[PlanItem]:
    """5..20 waypoints (GLOBAL_RELATIVE_ALT), new positions and parameters each time."""
    lat, lon = home
    return [PlanItem(seq, 3, 16, int(seq == 0), 1, round(rng.uniform(0, 2), 2), round(rng.uniform(0.2, 1.0), 2), 0.0,
                     float("nan"), lat + rng.uniform(-2e-4, 2e-4), lon + rng.uniform(-2e-4, 2e-4),
                     round(rng.uniform(1.0, 5.0), 2)) for seq in range(rng.randint(5, 20))]


def same_items(sent: list[PlanItem], got: list[PlanItem]) -> bool:
    """Item by item as the wire carries them (x / y degE7, floats as float32); `current` is the
    vehicle's to set, so it is left out."""
    if len(sent) != len(got):
        return False
    for a, b in zip(sent, got):
        wa, wb = a.to_wire(), b.to_wire()
        for key, va in wa.items():
            if key == "current":
                continue
            vb = wb.get(key)
            if isinstance(va, float) and isinstance(vb, float):
                if not (np.float32(va) == np.float32(vb) or (np.isnan(va) and np.isnan(vb))):
                    return False
            elif va != vb:
                return False
    return True


class Counting(threading.Thread):
    """Counts every message per (system id, type) on a udpin port; sends a GCS HEARTBEAT at 1 Hz."""

    def __init__(self, port: int, heartbeat: bool):
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254 if heartbeat else 253)
        self.heartbeat = heartbeat
        self.counts: Counter = Counter()
        self.altitude: dict[int, float] = {}  # sysid -> height above the origin, m (LOCAL_POSITION_NED)
        self.texts: dict[int, list[str]] = {}  # sysid -> its last STATUSTEXTs, for a vehicle that came down
        self.stopping = threading.Event()

    def run(self):
        last = 0.0
        while not self.stopping.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.2)
            now = time.monotonic()
            if self.heartbeat and now - last >= 1.0:
                last = now
                self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                                             0, 0, 0)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            sysid = msg.get_srcSystem()
            self.counts[sysid, msg.get_type()] += 1
            if msg.get_type() == "LOCAL_POSITION_NED":
                self.altitude[sysid] = -msg.z
            elif msg.get_type() == "STATUSTEXT":
                self.texts.setdefault(sysid, []).append(f"{time.strftime('%H:%M:%S')} {msg.text}")
                del self.texts[sysid][:-5]

    def stop(self):
        self.stopping.set()
        self.join(2.0)
        self.conn.close()


class Missions:
    """Round trips per client: done, mismatched, failed (with the first error)."""

    def __init__(self):
        self.done: Counter = Counter()
        self.mismatched: Counter = Counter()
        self.failed: Counter = Counter()
        self.errors: list[str] = []
        self.per_vehicle: Counter = Counter()
        self.times: list[tuple[str, int, float, float]] = []  # client, sysid, epoch s start, end
        self.lock = threading.Lock()

    def record(self, client: str, sysid: int, ok: bool | None, error: str = "", started: float = 0.0) -> None:
        with self.lock:
            self.times.append((client, sysid, started, time.time()))
            if ok is None:
                self.failed[client] += 1
                self.errors.append(f"{client} sys{sysid}: {error}")
            else:
                self.done[client] += 1
                self.per_vehicle[sysid] += 1
                if not ok:
                    self.mismatched[client] += 1
                    self.errors.append(f"{client} sys{sysid}: the downloaded mission differs")


def take_off(api_ports: list[int], altitude: float) -> None:
    for sysid, port in enumerate(api_ports, 1):
        with GcsClient(f"udpin:127.0.0.1:{port}", sysid=sysid, timeout=20.0) as gcs:
            gcs.wait_ready(30.0)
            if not gcs.arm():
                raise RuntimeError(f"vehicle {sysid} did not arm")
            gcs.takeoff(altitude)


def pymavlink_missions(api_ports: list[int], every: float, missions: Missions, stopping: threading.Event,
                       leave_out: set[int]) -> None:
    sysids = [s for s in range(1, len(api_ports) + 1) if s not in leave_out] or [1]
    rng = random.Random(14)
    k = 0
    while not stopping.wait(every):
        sysid = sysids[k % len(sysids)]
        k += 1
        items = mission_items(rng, ORIGIN[:2])
        started = time.time()
        try:
            with GcsClient(f"udpin:127.0.0.1:{api_ports[sysid - 1]}", sysid=sysid, timeout=10.0) as gcs:
                gcs.upload_mission(items)
                missions.record("pymavlink", sysid, same_items(items, gcs.download_mission()), started=started)
        except Exception as exc:  # a GcsError or a timeout: counted as a failed round trip, and the soak goes on
            missions.record("pymavlink", sysid, None, str(exc), started)


def mavsdk_client(port: int, every: float, missions: Missions, stopping: threading.Event, heard: Counter) -> None:
    from mavsdk.logging import LogLevel, log_subscribe

    def quiet(level, message, file, line) -> bool:  # MAVSDK's console lines: counted, not printed
        if level >= LogLevel.WARN:
            heard["warnings"] += 1
        return True
    log_subscribe(quiet)

    async def session():
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        from missions.gcs_mavsdk import MavsdkGcs
        async with MavsdkGcs(f"udpin:127.0.0.1:{port}", sysid=MAVSDK_SYSID, timeout=20.0) as gcs:
            async def count_positions():
                async for _ in TelemetryAsync(gcs.system).subscribe_position():
                    heard["position"] += 1
            counter = asyncio.create_task(count_positions())
            rng = random.Random(41)
            try:
                while not stopping.is_set():
                    wake = time.monotonic() + every
                    while not stopping.is_set() and time.monotonic() < wake:
                        await asyncio.sleep(0.2)
                    if stopping.is_set():
                        break
                    items = mission_items(rng, ORIGIN[:2])
                    started = time.time()
                    try:
                        await gcs.upload(items)
                        missions.record("MAVSDK", MAVSDK_SYSID, same_items(items, await gcs.download()),
                                        started=started)
                    except Exception as exc:  # counted, and the soak goes on
                        missions.record("MAVSDK", MAVSDK_SYSID, None, str(exc), started)
            finally:
                counter.cancel()
                await asyncio.gather(counter, return_exceptions=True)
    try:
        asyncio.run(session())
    except Exception as exc:
        missions.record("MAVSDK", MAVSDK_SYSID, None, f"session: {exc}")


def mavproxy_script() -> str | None:
    return shutil.which("mavproxy.py", path=str(Path(sys.executable).parent)) or shutil.which("mavproxy.py")


def start_mavproxy(master_port: int, out_port: int, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, mavproxy_script(), f"--master=udpin:127.0.0.1:{master_port}",
                             f"--out=udpout:127.0.0.1:{out_port}", "--no-state", "--nowait", "--streamrate=-1",
                             "--default-modules=link,param,wp,cmdlong"],
                            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=cwd,
                            env={**os.environ, "MAVLINK20": "1"})


def last_loop_line(path: Path) -> dict | None:
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return None
    return json.loads(lines[-1]) if lines else None


def soak(args) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="soak-"))
    scenario = tmp / "soak.toml"
    scenario.write_text(scenario_text(args.vehicles))
    os.environ[LOOP_STATS_ENV] = f"{args.sample:g}"
    os.environ[TRACEMALLOC_ENV] = args.tracemalloc
    mavproxy_port, mavproxy_out, mavsdk_port = free_udp_port(), free_udp_port(), free_udp_port()
    clients = set(args.clients.split(","))
    if "mavproxy" in clients and mavproxy_script() is None:
        print("soak: mavproxy.py is not installed (pip install -e '.[dev]'): no MAVProxy client", flush=True)
        clients.discard("mavproxy")
    extra = ([f"udpout:127.0.0.1:{mavproxy_port}"] if "mavproxy" in clients else []) + \
            ([f"udpout:127.0.0.1:{mavsdk_port}"] if "mavsdk" in clients else [])
    launch = Launch(scenario, realtime=True, gcs_port=None, api_base=None, sim_base=0, state_root=tmp / "state",
                    extra_links=extra, armband=False)
    listener = Counting(launch.gcs_port, heartbeat=True)
    forwarded = Counting(mavproxy_out, heartbeat=False) if "mavproxy" in clients else None
    missions, stopping, mavsdk_heard = Missions(), threading.Event(), Counter()
    threads: list[threading.Thread] = []
    mavproxy = None
    samples: list[dict] = []
    result = {"vehicles": args.vehicles, "sample_s": args.sample, "cpus": os.cpu_count(), "samples": samples}
    try:
        begun = time.monotonic()
        launch.start(timeout=60.0)
        print(f"soak: {len(launch.procs)} processes up in {time.monotonic() - begun:.1f} s", flush=True)
        listener.start()
        if forwarded is not None:
            forwarded.start()
            mavproxy = start_mavproxy(mavproxy_port, mavproxy_out, tmp)
        take_off(launch.api_ports, args.altitude)
        print(f"soak: {args.vehicles} vehicles armed and taking off, {time.monotonic() - begun:.1f} s", flush=True)
        time.sleep(args.climb)  # the last one reaches its altitude before the first sample
        names = {p.pid: name for p, name in zip(launch.procs, launch.names)}
        if mavproxy is not None:
            names[mavproxy.pid] = "MAVProxy"
        names[os.getpid()] = "this process (pymavlink + MAVSDK clients)"
        threads.append(threading.Thread(target=pymavlink_missions, daemon=True,
                                        args=(launch.api_ports, args.mission_every, missions, stopping,
                                              {MAVSDK_SYSID} if "mavsdk" in clients else set())))
        if "mavsdk" in clients:
            threads.append(threading.Thread(target=mavsdk_client, daemon=True,
                                            args=(mavsdk_port, args.mission_every, missions, stopping, mavsdk_heard)))
        for thread in threads:
            thread.start()
        loop_files = {s: tmp / "state" / f"sys{s}" / FILE_NAME for s in range(1, args.vehicles + 1)}
        t0 = time.monotonic()
        cpu0 = {pid: cpu_seconds(pid) for pid in names}
        busy0 = machine_busy()
        result["load_start"] = os.getloadavg()
        counts0 = (Counter(listener.counts), Counter(forwarded.counts) if forwarded else Counter(),
                   Counter(mavsdk_heard))
        end = t0 + args.minutes * 60.0
        next_sample = t0
        previous = t0
        while True:
            next_sample = min(next_sample + args.sample, end)
            time.sleep(max(0.0, next_sample - time.monotonic()))
            now = time.monotonic()
            cpu1 = {pid: cpu_seconds(pid) for pid in names}
            busy1 = machine_busy()
            sample = {"minute": (now - t0) / 60.0, "load": os.getloadavg()[0],
                      "machine_busy": (busy1[0] - busy0[0]) / max(1, busy1[1] - busy0[1]),
                      "alive": launch.alive() and (mavproxy is None or mavproxy.poll() is None),
                      "rss_kb": {names[pid]: rss_kb(pid) for pid in names},
                      "cpu": {names[pid]: (None if cpu1[pid] is None or cpu0[pid] is None
                                           else (cpu1[pid] - cpu0[pid]) / (now - previous)) for pid in names},
                      "altitude": {s: listener.altitude.get(s) for s in range(1, args.vehicles + 1)},
                      "texts": {s: list(listener.texts.get(s, [])) for s in range(1, args.vehicles + 1)},
                      "loop": {s: last_loop_line(path) for s, path in loop_files.items()},
                      "missions": dict(missions.done)}
            samples.append(sample)
            cpu0, busy0, previous = cpu1, busy1, now
            print(f"sample {len(samples)}: minute {sample['minute']:.2f}, load {sample['load']:.2f}", flush=True)
            if now >= end - 1e-6:
                break
        seconds = time.monotonic() - t0
        result["load_end"] = os.getloadavg()
        counts1 = (Counter(listener.counts), Counter(forwarded.counts) if forwarded else Counter(),
                   Counter(mavsdk_heard))
        result["rates"] = {
            "pymavlink": {s: {m: (counts1[0][s, m] - counts0[0][s, m]) / seconds for m in RATED}
                          for s in range(1, args.vehicles + 1)},
            "MAVProxy": ({s: {m: (counts1[1][s, m] - counts0[1][s, m]) / seconds for m in RATED}
                          for s in range(1, args.vehicles + 1)} if forwarded else None),
            "MAVSDK": ({"position": (counts1[2]["position"] - counts0[2]["position"]) / seconds}
                       if "mavsdk" in clients else None),
        }
        result["loop_lines"] = {s: [json.loads(x) for x in path.read_text().splitlines()] if path.exists() else []
                                for s, path in loop_files.items()}
    finally:
        stopping.set()
        for thread in threads:
            thread.join(15.0)
        listener.stop()
        if forwarded is not None:
            forwarded.stop()
        if mavproxy is not None:  # a client with nothing to save; it sits out SIGTERM for seconds
            mavproxy.kill()
            mavproxy.wait(5)
        launch.stop()
    result["missions"] = {"done": dict(missions.done), "mismatched": dict(missions.mismatched),
                          "failed": dict(missions.failed), "errors": missions.errors[:10],
                          "per_vehicle": dict(missions.per_vehicle), "times": missions.times}
    result["clients"] = sorted(clients)
    result["state_dir"] = str(tmp)
    result["mavsdk_warnings"] = mavsdk_heard["warnings"]
    return result


def fmt(value, spec: str = ".0f", none: str = "-") -> str:
    return none if value is None else format(value, spec)


def tables(r: dict) -> tuple[list[str], list[str]]:
    """(markdown lines, failed checks)."""
    samples, n = r["samples"], r["vehicles"]
    out, failed = [], []
    out += ["| minute | load (1 min) | machine CPU busy % | in the air | jitter p99 µs, median / worst vehicle | missed frames | "
            "companions RSS MB | CPU % of one core, soak processes | mission round trips |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for s in samples:
        loops = [line for line in s["loop"].values() if line]
        p99 = [line["jitter_p99_us"] for line in loops if "jitter_p99_us" in line]
        up = sum(1 for a in s["altitude"].values() if a is not None and a > 1.0)
        rss = sum(v for k, v in s["rss_kb"].items() if k.startswith("the companion") and v)
        cpu = sum(v for v in s["cpu"].values() if v)
        out.append(f"| {s['minute']:.1f} | {s['load']:.2f} | {100 * s['machine_busy']:.0f} | {up}/{n} | "
                   f"{fmt(statistics.median(p99) if p99 else None)} / {fmt(max(p99) if p99 else None)} | "
                   f"{sum(line.get('missed', 0) for line in loops)} | {rss / 1024:.0f} | {100 * cpu:.0f} | "
                   f"{sum(s['missions'].values())} |")
        if up < n:
            down = [v for v, a in s["altitude"].items() if a is None or a <= 1.0]
            said = "; ".join(f"vehicle {v} last said: {' | '.join(s['texts'][v][-3:]) or 'nothing'}" for v in down)
            failed.append(f"minute {s['minute']:.1f}: {n - up} vehicle(s) not in the air ({said})")
        if not s["alive"]:
            failed.append(f"minute {s['minute']:.1f}: a process has exited")
    minutes = [s["minute"] for s in samples]
    out += ["", "| process | RSS first → last MB | RSS slope kB/min | traced slope kB/min | CPU % mean / max |",
            "|---|---:|---:|---:|---:|"]
    traced = {f"the companion of vehicle {v}": [(line or {}).get("traced_kb") for line in
                                                  (s["loop"][v] for s in samples)] for v in range(1, n + 1)}
    for name in samples[0]["rss_kb"]:
        rss = [s["rss_kb"][name] for s in samples]
        cpu = [s["cpu"][name] for s in samples if s["cpu"][name] is not None]
        trace = traced.get(name, [])
        trace_slope = slope_per_minute(minutes, trace) if any(t is not None for t in trace) else None
        out.append(f"| {name} | {fmt(rss[0] and rss[0] / 1024, '.1f')} → {fmt(rss[-1] and rss[-1] / 1024, '.1f')} | "
                   f"{fmt(slope_per_minute(minutes, rss), '+.1f')} | {fmt(trace_slope, '+.1f')} | "
                   f"{fmt(100 * statistics.mean(cpu) if cpu else None, '.1f')} / "
                   f"{fmt(100 * max(cpu) if cpu else None, '.1f')} |")
    rates = r["rates"]
    heads = " / ".join(f"{m} {CONFIGURED[m]:g}" for m in RATED)
    out += ["", f"| vehicle | jitter p50 / p99 / max µs (worst minute) | lag max ms | missed | pymavlink Hz ({heads}) | "
            f"MAVProxy Hz | MAVSDK position Hz | missions |", "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for v in range(1, n + 1):
        lines = [line for line in r["loop_lines"][v] if "jitter_p99_us" in line]
        if not lines:
            failed.append(f"vehicle {v}: the companion wrote no loop line")
        worst = max(lines, key=lambda line: line["jitter_p99_us"]) if lines else {}
        row = []
        for client in ("pymavlink", "MAVProxy"):
            table = rates[client]
            if table is None:
                row.append("-")
                continue
            got = table[v]
            row.append(" / ".join(f"{got[m]:.1f}" for m in RATED))
            for m in RATED:
                share = got[m] / CONFIGURED[m]
                if not RATE_BAND[0] <= share <= RATE_BAND[1]:
                    failed.append(f"vehicle {v}: {m} at {client} {got[m]:.2f} Hz, configured {CONFIGURED[m]:g}")
        mavsdk = rates["MAVSDK"]
        pos = f"{mavsdk['position']:.1f}" if mavsdk is not None and v == MAVSDK_SYSID else "-"
        if mavsdk is not None and v == MAVSDK_SYSID and mavsdk["position"] <= 0:
            failed.append("MAVSDK heard no position of vehicle 1")
        per_vehicle = r["missions"]["per_vehicle"]
        lags = [line["lag_max_us"] for line in lines if "lag_max_us" in line]
        out.append(f"| {v} | {fmt(worst.get('jitter_p50_us'))} / {fmt(worst.get('jitter_p99_us'))} / "
                   f"{fmt(worst.get('jitter_max_us'))} | {fmt(max(lags) / 1e3 if lags else None)} | "
                   f"{sum(line.get('missed', 0) for line in lines)} | "
                   f"{row[0]} | {row[1]} | {pos} | {per_vehicle.get(v, 0)} |")
    m = r["missions"]
    out += ["", "| client | mission round trips | different on download | failed |", "|---|---:|---:|---:|"]
    for client in ("pymavlink", "MAVSDK"):
        if client == "MAVSDK" and "mavsdk" not in r["clients"]:
            continue
        done, bad, fail = m["done"].get(client, 0), m["mismatched"].get(client, 0), m["failed"].get(client, 0)
        out.append(f"| {client} | {done} | {bad} | {fail} |")
        if done == 0:
            failed.append(f"{client}: no mission round trip")
        if bad or fail:
            failed.append(f"{client}: {bad} different, {fail} failed ({'; '.join(m['errors'][:3])})")
    return out, failed


def positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=positive, default=30.0, help="length of the sampled run (default 30)")
    parser.add_argument("--vehicles", type=int, default=10, help="vehicles flying (default 10)")
    parser.add_argument("--sample", type=positive, default=60.0, help="s between samples (default 60)")
    parser.add_argument("--mission-every", type=positive, default=10.0,
                        help="s between mission round trips of each mission client (default 10)")
    parser.add_argument("--clients", default="mavsdk,mavproxy,pymavlink",
                        help="ground stations besides the pymavlink ones (default mavsdk,mavproxy,pymavlink)")
    parser.add_argument("--tracemalloc", default="1", help="system ids whose companions trace allocations "
                                                           "(default 1; all: every one; '': none)")
    parser.add_argument("--altitude", type=positive, default=2.0, help="take-off altitude, m (default 2)")
    parser.add_argument("--climb", type=float, default=5.0, help="s after the last take-off before sampling (default 5)")
    parser.add_argument("--json", metavar="FILE", help="write every sample to FILE")
    args = parser.parse_args()
    if args.vehicles < 1:
        parser.error("--vehicles must be at least 1")
    unknown = set(args.clients.split(",")) - {"mavsdk", "mavproxy", "pymavlink"}
    if unknown:
        parser.error(f"--clients: unknown {', '.join(sorted(unknown))} (mavsdk, mavproxy, pymavlink)")
    traced = args.tracemalloc.strip()
    if traced not in ("", "all") and not all(part.strip().isdigit() for part in traced.split(",")):
        parser.error(f"--tracemalloc {traced!r}: expected system ids like 1,3, all, or ''")
    print(f"soak: {args.vehicles} vehicles in real time, {args.minutes:g} min, a sample every {args.sample:g} s, "
          f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}", flush=True)
    result = soak(args)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1, default=str))
    lines, failed = tables(result)
    print("\n".join(lines))
    start, end = result.get("load_start"), result.get("load_end")
    if start and end:
        print(f"\nmachine: {result['cpus']} CPUs, load average (1 / 5 / 15 min) "
              f"{' / '.join(f'{x:.2f}' for x in start)} at the first sample, {' / '.join(f'{x:.2f}' for x in end)} "
              f"at the last; MAVSDK logged {result['mavsdk_warnings']} warnings")
    print("\nchecks: " + ("all passed" if not failed else f"{len(failed)} failed"))
    for line in failed:
        print(f"  FAILED {line}")
    if failed:  # the logs and loop lines of every process, to find out why
        print(f"kept for a look: {result['state_dir']} (sitl.log, companion-sysN.log, sysN/loop_stats.jsonl, tlogs)")
    else:
        shutil.rmtree(result["state_dir"], ignore_errors=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
