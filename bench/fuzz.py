"""Mutation flood into every socket the processes read, with the control loop timed before and during.

    .venv/bin/python bench/fuzz.py [--packets 1000000] [--seconds-before 5]

`quatstack sitl --realtime --wait any --targets-link udpin:127.0.0.1:PORT` runs as a subprocess
(two vehicles, one ground target); vehicle 1's companion runs in this process through
`companion.process.run_onboard` with the real `sitl` bridge, a GCS link (udpin) and an armband
socket, armed and hovering at 2 m.  A flooder subprocess then sends --packets mutated datagrams
(tests/fuzz_frames.py `Mutator`: CRC-valid frames of every message id with random or extreme fields,
truncated, oversize, wrong length byte, bad CRC, MAVLink 1, bursts, garbage; drawn from a pool of
--pool distinct packets, each sent copy with one random byte flipped half the time) as fast as it
can into, in turn:
- gcs: the companion's GCS link (UDP);
- armband: the companion's armband socket (UDP; garbage and JSON-looking bytes);
- targets: the simulator's ground-targets link (UDP);
- hil: the simulator's HIL link, as vehicle 2's flight stack (TCP; the same bytes as a stream).
Per target: packets sent and rate, what the receiver counted (companion: frames handled plus input
ignored with a reason, armband: datagrams seen; the kernel drops what a receiver cannot read in time), crashes (the simulator
exited, a companion handler raised, the event loop logged an exception: 0 expected) and hangs (no
answer within 5 s after the flood: a PARAM_REQUEST_READ on the GCS link, a COMMAND_ACK on the HIL
link, a target report on the targets link), and the companion's loop rate (ticks / s) and jitter
|tick interval - 4 ms| p50 / p99 while the flooder sends, against the same before it.  The machine has 2 cores shared with other
work and the flooder takes one of them: read the jitter figures with that in mind.
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing
import os
import random
import signal
import socket
import sys
import tempfile
import time
from array import array
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "tests"))
os.environ["MAVLINK20"] = "1"

import numpy as np  # noqa: E402

from fuzz_frames import Mutator  # noqa: E402  (tests/fuzz_frames.py)
from latency import free_udp_port, start_sitl, stop  # noqa: E402  (bench/latency.py)

SCENARIO = """name = "fuzz_field"
description = "bench/fuzz.py: vehicle 1 flies, vehicle 2's HIL link is the flood's, one ground target"
duration = 36000.0
seed = 1
[[targets]]
name = "ugv"
position = [5.0, 0.0]
[[vehicles]]
airframe = "thesis_quad"
position = [0.0, 0.0, 0.0]
[vehicles.mocap]
rate = 100.0
[[vehicles]]
airframe = "thesis_quad"
position = [3.0, 0.0, 0.0]
"""
TARGETS = ("gcs", "armband", "targets", "hil")
RATE = 250.0  # Hz, the simulator's sensor rate and the companion's tick


def pool_of(n: int, seed: int) -> list[bytes]:
    mutator = Mutator(seed)
    pool = [mutator.packet() for _ in range(n)]
    armband = random.Random(seed)  # JSON-looking bytes for the armband socket
    pool += [b'{"t": %r, "emg": [%s], "pose": %d}' % (armband.random(), b",".join(b"%d" % armband.randint(-999, 999)
             for _ in range(armband.randint(0, 9))), armband.randint(-5, 99)) for _ in range(n // 10)]
    return pool


def flood(kind: str, address, packets: int, pool_size: int, seed: int, done) -> None:
    """Subprocess: send `packets` datagrams (or, for hil, the same bytes on one TCP stream)."""
    pool = pool_of(pool_size, seed)
    rng = random.Random(seed)
    if kind == "hil":
        sock = socket.create_connection(address)
        from pymavlink.dialects.v20 import common as mavlink
        sock.sendall(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3).pack(mavlink.MAVLink(None, 2, 1)))
        sock.setblocking(True)
        send = sock.sendall
    else:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.connect(address)
        send = sock.send
    done.put("sending")  # the pool is built: the measured window starts here
    t0 = time.perf_counter()
    sent = 0
    for i in range(packets):
        data = pool[rng.randrange(len(pool))]
        if i & 1:
            flipped = bytearray(data)
            flipped[rng.randrange(len(flipped))] ^= 1 << rng.randrange(8)
            data = bytes(flipped)
        try:
            send(data)
            sent += 1
        except (ConnectionRefusedError, BlockingIOError):
            pass
        except (BrokenPipeError, ConnectionResetError):
            break  # the simulator closed the stream: reported as a hang by the answer check
    done.put((sent, time.perf_counter() - t0))
    if kind == "hil":
        time.sleep(1.0)  # the answer check reads this connection's replies; keep it open meanwhile
    sock.close()


class Bench:
    def __init__(self, args, tmp: Path):
        self.args, self.tmp = args, tmp
        self.wall = array("d")
        self.loop_errors: list[str] = []

    async def run(self) -> list[dict]:
        from companion.process import OnboardProcess
        from firmware_bridge import make_bridge
        from missions.runner import vehicle_model
        from sitl.airframe import load_airframe

        loop = asyncio.get_running_loop()
        loop.set_exception_handler(lambda _, ctx: self.loop_errors.append(str(ctx.get("message"))))
        scenario_path = self.tmp / "fuzz_field.toml"
        scenario_path.write_text(SCENARIO)
        self.targets_port = free_udp_port()
        self.sitl, addresses = start_sitl(str(scenario_path), ["--realtime", "--wait", "any",
                                                               "--targets-link", f"udpin:127.0.0.1:{self.targets_port}"])
        self.hil_address = addresses[1].removeprefix("tcp:").rsplit(":", 1)
        self.hil_address = (self.hil_address[0], int(self.hil_address[1]))
        airframe = load_airframe("thesis_quad")
        bridge = make_bridge("sitl", addresses[0], px4_order=airframe.px4_order(), sysid=1,
                             origin=(47.397742, 8.545594, 488.0))
        self.gcs_port = free_udp_port()
        process = OnboardProcess(vehicle_model(airframe), bridge, [f"udpin:127.0.0.1:{self.gcs_port}"],
                                 state_dir=self.tmp / "state", origin=(47.397742, 8.545594, 488.0),
                                 armband="udpin:127.0.0.1:0")
        self.process = process
        await process.start()
        armed = {"done": False, "tries": 0}

        def on_tick(frame, vehicle, onboard):
            self.wall.append(time.perf_counter())
            if not armed["done"] and armed["tries"] % 25 == 0:
                armed["done"] = vehicle.arm().ok and vehicle.takeoff(2.0).ok
            armed["tries"] += 1

        flight = asyncio.ensure_future(process.fly(on_tick=on_tick))
        try:
            await asyncio.sleep(3.0)  # take off
            t0 = time.perf_counter()
            span = await self.timed(self.args.seconds_before)
            rows = [self.window("before the flood", span,
                                {"loop_hz": (span[1] - span[0]) / (time.perf_counter() - t0)})]
            for kind in self.args.targets:
                rows.append(await self.flood(kind))
        finally:
            bridge.stop() if hasattr(bridge, "stop") else None
            flight.cancel()
            try:
                await flight
            except (asyncio.CancelledError, Exception):
                pass
            stop(self.sitl, signal.SIGKILL)
        return rows

    async def timed(self, seconds: float) -> tuple[int, int]:
        k0 = len(self.wall)
        await asyncio.sleep(seconds)
        return k0, len(self.wall)

    def window(self, label: str, span: tuple[int, int], extra: dict | None = None) -> dict:
        ticks = np.array(self.wall[span[0]:span[1]])
        jitter = np.abs(np.diff(ticks) - 1.0 / RATE) * 1e6 if ticks.size > 2 else np.array([np.nan])
        return {"target": label, "ticks": int(ticks.size), "jit_p50": float(np.percentile(jitter, 50)),
                "jit_p99": float(np.percentile(jitter, 99)), **(extra or {})}

    async def flood(self, kind: str) -> dict:
        server, armband = self.process.server, self.process.armband
        address = {"gcs": ("127.0.0.1", self.gcs_port), "armband": armband.address,
                   "targets": ("127.0.0.1", self.targets_port), "hil": self.hil_address}[kind]
        counted0 = {"gcs": server.received_count + server.rejections.total, "armband": armband.received}.get(kind, 0)
        done = multiprocessing.Queue()
        sender = multiprocessing.Process(target=flood, args=(kind, address, self.args.packets, self.args.pool,
                                                            TARGETS.index(kind) + 1, done), daemon=True)
        sender.start()
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(None, done.get)  # "sending"
        k0, t0 = len(self.wall), time.perf_counter()
        while sender.is_alive() and done.empty():
            await asyncio.sleep(0.05)
        sent, seconds = await loop.run_in_executor(None, done.get)
        k1, t1 = len(self.wall), time.perf_counter()
        answered = await self.answers(kind)
        sender.join(5.0)
        server = self.process.server
        counted = {"gcs": server.received_count + server.rejections.total, "armband": armband.received}.get(kind)
        crashes = (self.sitl.poll() is not None) + len(self.process.handler_errors) + len(self.loop_errors)
        return self.window(kind, (k0, k1), {"loop_hz": (k1 - k0) / (t1 - t0), "sent": sent, "rate": sent / seconds if seconds else 0.0,
                                            "counted": None if counted is None else counted - counted0,
                                            "crashes": crashes, "hangs": 0 if answered else 1})

    async def answers(self, kind: str) -> bool:
        """After the flood: the flooded process still answers within 5 s."""
        loop = asyncio.get_running_loop()
        if self.sitl.poll() is not None:
            return False
        if kind in ("gcs", "armband"):
            return await loop.run_in_executor(None, _param_answered, self.gcs_port)
        if kind == "targets":
            return await loop.run_in_executor(None, _target_heard, self.targets_port)
        return await loop.run_in_executor(None, _hil_answers, self.hil_address)


def _param_answered(port: int) -> bool:
    from pymavlink.dialects.v20 import common as mavlink
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.connect(("127.0.0.1", port))
        request = mavlink.MAVLink_param_request_read_message(1, 1, b"", 7).pack(mavlink.MAVLink(None, 251, 190))
        return _heard(sock, lambda m: m.get_type() == "PARAM_VALUE" and m.param_index == 7, lambda: sock.send(request))


def _target_heard(port: int) -> bool:
    from pymavlink.dialects.v20 import common as mavlink
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.connect(("127.0.0.1", port))
        hello = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mavlink.MAVLink(None, 252, 190))
        return _heard(sock, lambda m: m.get_type() == "GLOBAL_POSITION_INT", lambda: sock.send(hello))


def _hil_answers(address) -> bool:
    """A fresh stack connection is refused while the flooder's is open (one per vehicle), so the
    check opens one after the flooder closed its own: the simulator must accept and answer it."""
    from pymavlink.dialects.v20 import common as mavlink
    time.sleep(1.2)
    try:
        sock = socket.create_connection(address, timeout=5.0)
    except OSError:
        return False
    with sock:
        mav = mavlink.MAVLink(None, 2, 1)
        request = (mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3).pack(mav)
                   + mavlink.MAVLink_command_long_message(1, 200, 512, 0, 115, 0, 0, 0, 0, 0, 0).pack(mav))
        return _heard(sock, lambda m: m.get_type() == "COMMAND_ACK", lambda: sock.send(request))


def _heard(sock, match, send, timeout: float = 5.0) -> bool:
    from pymavlink.dialects.v20 import common as mavlink
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    end, next_send = time.monotonic() + timeout, 0.0
    while time.monotonic() < end:
        if time.monotonic() >= next_send:
            send()
            next_send = time.monotonic() + 0.5
        sock.settimeout(0.1)
        try:
            data = sock.recv(65536)
        except (socket.timeout, ConnectionRefusedError):
            continue
        if any(match(m) for m in parser.parse_buffer(data) or []):
            return True
    return False


def table(rows: list[dict]) -> str:
    head = ("| flooded | packets sent | rate /s | counted by the receiver | crashes | hangs | loop ticks | loop Hz "
            "| jitter p50 µs | jitter p99 µs |")
    out = [head, "|" + "---|" * 10]
    for r in rows:
        cells = [r["target"], f"{r['sent']:,}" if "sent" in r else "-", f"{r['rate']:,.0f}" if "rate" in r else "-",
                 "-" if r.get("counted") is None else f"{r['counted']:,}", str(r.get("crashes", "-")),
                 str(r.get("hangs", "-")), str(r["ticks"]), f"{r['loop_hz']:.0f}", f"{r['jit_p50']:.0f}",
                 f"{r['jit_p99']:.0f}"]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--packets", type=int, default=1_000_000, help="datagrams per flooded socket (default 10^6)")
    parser.add_argument("--pool", type=int, default=20_000, help="distinct mutated packets drawn from (default 20000)")
    parser.add_argument("--seconds-before", type=float, default=5.0, help="loop timed before the floods, s (default 5)")
    parser.add_argument("--targets", default=",".join(TARGETS),
                        help=f"comma-separated sockets to flood, in order (default {','.join(TARGETS)})")
    args = parser.parse_args()
    args.targets = [t for t in args.targets.split(",") if t]
    unknown = sorted(set(args.targets) - set(TARGETS))
    if unknown:
        parser.error(f"--targets: unknown {', '.join(unknown)} (choose from {', '.join(TARGETS)})")
    print(f"mutation flood, {args.packets:,} packets per socket from a pool of {args.pool:,}; companion at "
          f"{RATE:g} Hz real time, hovering; {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        rows = asyncio.run(Bench(args, Path(tmp)).run())
    print(table(rows))


if __name__ == "__main__":
    main()
