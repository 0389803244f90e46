"""ORBIT_PAIR flown by separate processes, as a user flies it (§5.2; docs/TRACKING.md "ORBIT_PAIR"):
`quatstack up`'s Launch of orbit_static starts the simulator (with the UGV as MAVLink system 200),
the peer router and two companions; a ground station per vehicle selects ORBIT_PAIR by
DO_SET_MODE (custom mode 17:0) and arms it; each companion plans only from what it hears (its peer
over the router, the UGV over its simulator link). The simulator's ground truth decides: the pair
opposite each other on the 1.5 m circle, fronts on the UGV, never closer than c."""

from __future__ import annotations

import numpy as np

from missions.scenario import resolve_scenario_path
from sitl_harness import fly_fleet
from missions.track_metrics import OrbitGoal, orbit_metrics, orbit_series

DURATION = 30.0  # s of flight clock: the ground stations arm both within the first seconds


def fly(tmp_path) -> dict:
    """Fly orbit_static as processes to its end; the truth logs {vehicle: {column: array}}."""
    text = resolve_scenario_path("orbit_static").read_text().replace("duration = 40.0", f"duration = {DURATION}")
    assert f"duration = {DURATION}" in text
    path = tmp_path / "orbit_static.toml"
    path.write_text(text)
    logs, _ = fly_fleet(path, tmp_path, "ORBIT_PAIR", DURATION)  # DO_SET_MODE, custom main mode 17
    return logs


def test_two_companions_circle_the_ugv_opposite_each_other_over_the_router(tmp_path):
    logs = list(fly(tmp_path).values())
    n = min(len(log["t"]) for log in logs)
    t = logs[0]["t"][:n]
    assert t[-1] > DURATION - 0.1
    positions = np.stack([np.stack([log["p_x"][:n], log["p_y"][:n]], axis=-1) for log in logs], axis=1)
    headings = np.stack([np.arctan2(2 * (log["q_w"] * log["q_z"] + log["q_x"] * log["q_y"]),
                                    1 - 2 * (log["q_y"] ** 2 + log["q_z"] ** 2))[:n] for log in logs], axis=1)
    goal = OrbitGoal(1.5, 3.0, 2, 0.5, start=0.0, settle=DURATION - 10.0)  # steady: the last 10 s
    m = orbit_metrics(orbit_series(t, positions, headings, (0.0, 0.0)), goal)
    assert m["steady_ok"], m
    assert m["steady_rate_rad_s"] > 0.03, m  # circling clockwise
    assert not m["safety_violated"], m
