"""FORMATION flown by separate processes, as a user flies it (§4.2; docs/FLEETS.md "Peer link"):
`quatstack up`'s Launch of formation3 starts the simulator, the peer router and three companions;
a ground station per vehicle selects FORMATION and arms it; each companion plans only from what
it hears (its peers over the router, the target over its simulator link).  The simulator's ground
truth decides: the triangle around the target within tolerances at the end, no pair ever closer
than the safety distance c, with a perfect radio and with 20 % loss and 100 ms delay."""

from __future__ import annotations

import csv
import itertools
import math
import time

import pytest

from missions.gcs_client import GcsClient
from missions.launcher import Launch
from missions.scenario import resolve_scenario_path

D_TGT, D_AGT, SAFETY = 2.0, 3.464, 0.5  # §4.2.3: d_ip, d_ij of the triangle, c
DURATION = 60.0  # s of flight clock: the ground stations arm the three within the first seconds


def formation3(tmp_path, peers: str = "") -> "Path":
    text = resolve_scenario_path("formation3").read_text().replace("duration = 40.0", f"duration = {DURATION}")
    assert f"duration = {DURATION}" in text
    path = tmp_path / "formation3.toml"
    path.write_text(text + (f"\n[peers]\n{peers}\n" if peers else ""))
    return path


def fly(tmp_path, peers: str = "") -> tuple[dict, Launch]:
    """Fly formation3 as processes to its end; the truth logs {vehicle: [(t, x, y, z)]}."""
    launch = Launch(formation3(tmp_path, peers), gcs_port=None, api_base=None, sim_base=0,
                    state_root=tmp_path / "state", truth_dir=tmp_path / "truth", duration=DURATION, armband=False)
    assert launch.peers
    with launch:
        stations = []
        try:
            for i, port in enumerate(launch.api_ports):
                gcs = GcsClient(f"udpin:127.0.0.1:{port}", sysid=i + 1, timeout=30.0)
                gcs.open()
                stations.append(gcs)
                assert gcs.wait_ready(30.0), f"vehicle {i + 1}: pre-arm checks never passed"
                name, confirmed = gcs.set_mode("FORMATION")
                assert confirmed, name
                assert gcs.arm()
            simulator, deadline = launch.procs[0], time.monotonic() + 300
            while simulator.poll() is None:  # until it ends at DURATION and writes the truth
                assert time.monotonic() < deadline, "the simulator never reached the end"
                for gcs in stations:  # each ground station keeps listening and sending its heartbeat:
                    for _ in gcs._pump(time.monotonic() + 0.05):  # a vehicle that lost its GCS says
                        pass  # MAV_STATE_CRITICAL, which its peers take for faulty
        finally:
            for gcs in stations:
                gcs.close()
        router_log = launch.logs[launch.names.index("the peer router")]
    logs = {}
    for spec in launch.scenario.vehicles:
        with (tmp_path / "truth" / f"{spec.name}.csv").open() as f:
            logs[spec.name] = [(float(r["t"]), float(r["p_x"]), float(r["p_y"]), float(r["p_z"])) for r in csv.DictReader(f)]
    return logs, router_log


def check(logs: dict) -> dict:
    """The figures of the run: per pair the least distance, and at the end (last 2 s) the worst
    errors of the distances to the target and between agents."""
    names = list(logs)
    n = min(len(rows) for rows in logs.values())
    t = [row[0] for row in logs[names[0]][:n]]
    end = [k for k in range(n) if t[k] >= t[-1] - 2.0]
    least = {}
    pair_error = 0.0
    for a, b in itertools.combinations(names, 2):
        d = [math.dist(logs[a][k][1:], logs[b][k][1:]) for k in range(n)]
        least[(a, b)] = min(d)
        pair_error = max(pair_error, max(abs(d[k] - D_AGT) for k in end))
    target_error = max(abs(math.hypot(logs[v][k][1], logs[v][k][2]) - D_TGT) for v in names for k in end)
    return {"least": least, "pair_error": pair_error, "target_error": target_error, "t_end": t[-1]}


def test_three_companions_form_the_triangle_over_the_router(tmp_path):
    logs, _ = fly(tmp_path)
    figures = check(logs)
    assert figures["t_end"] == pytest.approx(DURATION, abs=0.01)
    assert figures["target_error"] < 0.1, figures
    assert figures["pair_error"] < 0.15, figures
    assert min(figures["least"].values()) > SAFETY, figures


def test_twenty_percent_loss_and_100_ms_delay_keep_it_safe(tmp_path):
    logs, router_log = fly(tmp_path, "loss = 0.2\ndelay = 0.1")
    summary = router_log.read_text()
    lost = float(summary.rsplit(" lost (", 1)[1].split(" %", 1)[0])
    assert 15.0 < lost < 25.0, summary  # the router did lose a fifth of the copies
    figures = check(logs)
    assert min(figures["least"].values()) > SAFETY, figures
    assert figures["target_error"] < 0.1 and figures["pair_error"] < 0.15, figures  # and it still converges
