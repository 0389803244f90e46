"""FORMATION flown by separate processes, as a user flies it (§4.2; docs/FLEETS.md "Peer link"):
`quatstack up`'s Launch of formation3 starts the simulator, the peer router and three companions;
a ground station per vehicle selects FORMATION and arms it; each companion plans only from what
it hears (its peers over the router, the target over its simulator link).  The simulator's ground
truth decides: the triangle around the target within tolerances at the end, no pair ever closer
than the safety distance c, over a radio that loses 20 % and delays 100 ms (the perfect radio is
flown in-process by tests/test_formation.py, the same planners on the same peer messages)."""

from __future__ import annotations

import itertools
import math

import pytest

from missions.scenario import resolve_scenario_path
from sitl_harness import fly_fleet

D_TGT, D_AGT, SAFETY = 2.0, 3.464, 0.5  # §4.2.3: d_ip, d_ij of the triangle, c
DURATION = 60.0  # s of flight clock: the ground stations arm the three within the first seconds


def formation3(tmp_path, peers: str = "") -> "Path":
    text = resolve_scenario_path("formation3").read_text().replace("duration = 40.0", f"duration = {DURATION}")
    assert f"duration = {DURATION}" in text
    path = tmp_path / "formation3.toml"
    path.write_text(text + (f"\n[peers]\n{peers}\n" if peers else ""))
    return path


def fly(tmp_path, peers: str = "") -> tuple[dict, "Path"]:
    """Fly formation3 as processes to its end; the truth logs {vehicle: [(t, x, y, z)]}, the router's log."""
    logs, child_logs = fly_fleet(formation3(tmp_path, peers), tmp_path, "FORMATION", DURATION)
    rows = {name: list(zip(log["t"], log["p_x"], log["p_y"], log["p_z"])) for name, log in logs.items()}
    return rows, child_logs["the peer router"]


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


def test_three_companions_form_the_triangle_over_a_router_that_loses_20_percent_100_ms_late(tmp_path):
    logs, router_log = fly(tmp_path, "loss = 0.2\ndelay = 0.1")
    summary = router_log.read_text()
    lost = float(summary.rsplit(" lost (", 1)[1].split(" %", 1)[0])
    assert 15.0 < lost < 25.0, summary  # the router did lose a fifth of the copies
    figures = check(logs)
    assert figures["t_end"] == pytest.approx(DURATION, abs=0.01)
    assert min(figures["least"].values()) > SAFETY, figures
    assert figures["target_error"] < 0.1 and figures["pair_error"] < 0.15, figures  # and it still converges
