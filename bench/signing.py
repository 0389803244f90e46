"""Who may command a signed vehicle: an attacker's frames against a flying in-process vehicle with a
key (tests/vehicle_harness.py, real loopback UDP, real pymavlink on both ends), and what signing costs.

    .venv/bin/python bench/signing.py --frames 100000

Part 1, the attack.  `--frames` frames of every message kind that commands (COMMAND_LONG arm,
COMMAND_INT, PARAM_SET, MISSION_COUNT, MISSION_CLEAR_ALL, SET_MODE, SET_POSITION_TARGET_LOCAL_NED,
SET_ATTITUDE_TARGET, MANUAL_CONTROL), from an attacker system, in four forms in turn: unsigned,
signed with another key, a replay of a frame the real station signed, and signed with another key
and a far-future timestamp on the real station's stream.  Meanwhile the real station (with the
key) sets a parameter every `--every` attack frames (re-sent every 0.5 s, up to 6 times: UDP drops
what a starved receiver has no room for) and must get every one.  Counted: frames the
vehicle took from the attacker (its tlog holds every frame it handled: 0 expected), refusals by
reason, the real station's writes answered, the STATUSTEXT warnings (rate-limited), the vehicle's
state afterwards (never armed, parameters as the real station left them).

Part 2, the cost: microseconds per frame for pymavlink to pack and to parse a signed and an
unsigned ATTITUDE (best of 5).  Prints markdown tables.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as m  # noqa: E402

from companion.signing import LinkSigning, key_of_passphrase  # noqa: E402
from vehicle_harness import Harness, MiniGcs  # noqa: E402

KEY, OTHER = key_of_passphrase("bench key"), key_of_passphrase("attacker's guess")
ATTACKER = 66
FORMS = ("unsigned", "other key", "replay", "forged future")
WRITE_TRIES = 6  # PARAM_SETs of the real station per value, 0.5 s apart


def attack_messages():
    """One message of every commanding kind (target system 1, component 1)."""
    return [m.MAVLink_command_long_message(1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0),
            m.MAVLink_command_int_message(1, 1, 0, m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0, 5.0),
            m.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 9.0, m.MAV_PARAM_TYPE_REAL32),
            m.MAVLink_mission_count_message(1, 1, 3, 0),
            m.MAVLink_mission_clear_all_message(1, 1, 0),
            m.MAVLink_set_mode_message(1, 1, 4 << 16 | 6 << 24),
            m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b110111111000, 5, 5, -5, 0, 0, 0,
                                                            0, 0, 0, 0, 0),
            m.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [1, 0, 0, 0], 0, 0, 0, 1.0),
            m.MAVLink_manual_control_message(1, 500, 0, 1000, 0, 0)]


def packer(sysid: int, compid: int, key: bytes | None, link_id: int = 0, timestamp: int | None = None):
    mav = m.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id = key, True, link_id
        mav.signing.timestamp = timestamp if timestamp is not None else int((time.time() - 1420070400) * 1e5)
    return mav


def pack(mav, msg) -> bytes:
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return buf


def frames_in_tlog(path: Path, sysid: int) -> int:
    log = mavutil.mavlink_connection(str(path), notimestamps=False)
    count = 0
    while True:
        msg = log.recv_match()
        if msg is None:
            return count
        if msg.get_srcSystem() == sysid:
            count += 1


def attack(frames: int, every: int, rate: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        h = Harness(Path(tmp) / "state", key=KEY, speed=1.0).start()  # real time: no CPU spent racing ahead
        real = MiniGcs(h.port, timeout=3.0, key=KEY)
        try:
            real.connect()
            messages = attack_messages()
            unsigned, other = packer(ATTACKER, 190, None), packer(ATTACKER, 190, OTHER)
            station = real.mav
            captured = [pack(station, msg) for msg in messages]  # the real station's, never sent before
            for buf in captured:  # ...sent once, so that what follows is a replay
                real.conn.write(buf)
            real.pump(0.2)
            h.call(lambda: h.vehicle.disarm(True))
            forger = packer(255, station.srcComponent, OTHER, station.signing.link_id, 2 ** 48 - 10 ** 7)
            sent = {form: 0 for form in FORMS}
            writes = answered = most_tries = 0
            started = time.perf_counter()
            for i in range(frames):
                form = FORMS[i % len(FORMS)]
                msg = messages[(i // len(FORMS)) % len(messages)]
                if form == "unsigned":
                    buf = pack(unsigned, msg)
                elif form == "other key":
                    buf = pack(other, msg)
                elif form == "replay":
                    buf = captured[(i // len(FORMS)) % len(captured)]
                else:
                    buf = pack(forger, msg)
                real.conn.write(buf)
                sent[form] += 1
                if i % every == every - 1:
                    writes += 1
                    value = float(writes % 50) / 10.0 + 1.0
                    for tries in range(1, WRITE_TRIES + 1):  # re-sent as a ground station does: UDP may drop it
                        station.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", value, m.MAV_PARAM_TYPE_REAL32)
                        if real._wait(("PARAM_VALUE",), 0.5, lambda x, v=value: x.param_id == "MIS_TAKEOFF_ALT"
                                      and abs(x.param_value - v) < 1e-5) is not None:
                            answered += 1
                            most_tries = max(most_tries, tries)
                            break
                lag = started + (i + 1) / rate - time.perf_counter()
                if lag > 0:  # paced: a UDP socket drops what a busy receiver has no room for
                    real.pump(lag)
            took = time.perf_counter() - started
            real.pump(0.5)
            state = h.call(lambda: (h.vehicle.armed, h.vehicle.params["MIS_TAKEOFF_ALT"], len(h.vehicle.mission),
                                    dict(h.server.signing.refused)))
            h.call(lambda: h.server.tlog.flush())
            tlog = h.server.tlog_path
            warnings = sum(t.startswith("Signing:") for t in real.texts)
        finally:
            real.close()
            h.stop()
        taken = frames_in_tlog(tlog, ATTACKER)
    armed, alt, mission, refused = state
    return {"sent": sent, "took": took, "writes": writes, "answered": answered, "most_tries": most_tries,
            "armed": armed, "alt": alt,
            "expected_alt": float(writes % 50) / 10.0 + 1.0 if writes else None, "mission": mission,
            "refused": refused, "warnings": warnings, "taken": taken}


def best_of(fn, number: int, repeat: int = 5) -> float:
    best = float("inf")
    for _ in range(repeat):
        started = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - started) / number)
    return best * 1e6


def cost(number: int) -> list[tuple[str, float, float]]:
    msg = m.MAVLink_attitude_message(1000, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03)
    rows = []
    for name, key in (("unsigned", None), ("signed", KEY)):
        mav = packer(1, 1, key)
        frame = msg.pack(mav)
        signing = LinkSigning(key)
        parser = signing.parser(255, 190)

        def parse_one(parser=parser, mav=mav):
            parser.parse_buffer(msg.pack(mav))  # a fresh timestamp each time, as on a link

        pack_us = best_of(lambda mav=mav: msg.pack(mav), number)
        rows.append((name, pack_us, best_of(parse_one, number) - pack_us))
        assert bool(frame[2] & m.MAVLINK_IFLAG_SIGNED) == (key is not None)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=100000, help="attack frames (default 100000)")
    parser.add_argument("--every", type=int, default=500, help="a real station's PARAM_SET every N attack frames")
    parser.add_argument("--rate", type=float, default=1000.0, help="attack frames per second (default 1000)")
    parser.add_argument("--number", type=int, default=2000, help="calls per timing of part 2 (default 2000)")
    args = parser.parse_args(argv)
    if args.frames < len(FORMS) or args.every < 1 or args.number < 1:
        parser.error("--frames must be at least 4, --every and --number at least 1")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    r = attack(args.frames, args.every, args.rate)
    print(f"attack: {sum(r['sent'].values())} frames in {r['took']:.1f} s ({sum(r['sent'].values()) / r['took']:.0f}/s), "
          f"load average {load:.1f} on {os.cpu_count()} CPUs")
    print("| attacker's form | sent | refused as | count |")
    print("|---|---|---|---|")
    reasons = {"unsigned": "unsigned", "other key": "wrongly signed (a minute on: timestamp over a minute old)",
               "replay": "replayed (old timestamp)", "forged future": "wrongly signed"}
    for form in FORMS:
        print(f"| {form} | {r['sent'][form]} | {reasons[form]} | |")
    for why, count in sorted(r["refused"].items()):
        print(f"| | | {why} | {count} |")
    lost = sum(r["sent"].values()) - sum(r["refused"].values())
    print(f"| | | not received (UDP drops) | {lost} |")
    ok = (r["taken"] == 0 and not r["armed"] and r["answered"] == r["writes"] and r["mission"] == 0
          and (r["expected_alt"] is None or abs(r["alt"] - r["expected_alt"]) < 1e-5))
    print()
    print("| taken from the attacker | real station's writes answered | most tries | armed | "
          "MIS_TAKEOFF_ALT as set | Signing STATUSTEXTs | verdict |")
    print("|---|---|---|---|---|---|---|")
    print(f"| {r['taken']} | {r['answered']} / {r['writes']} | {r['most_tries']} | {r['armed']} | {r['alt']:g} | "
          f"{r['warnings']} | {'pass' if ok else 'FAIL'} |")
    print()
    print("| ATTITUDE frame | pack µs | parse µs |")
    print("|---|---|---|")
    for name, pack_us, parse_us in cost(args.number):
        print(f"| {name} | {pack_us:.1f} | {parse_us:.1f} |")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
