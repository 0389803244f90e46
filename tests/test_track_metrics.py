"""The in-process runner logs the target filter's estimate against the simulator's truth, and
missions/track_metrics.py estimate_error measures it (docs/TRACKING.md, "The target")."""

import math

import numpy as np
import pytest

from missions.report import print_summary
from missions.runner import run_scenario
from missions.scenario import scenario_from_dict
from missions.track_metrics import estimate_error

PLAN_PERIOD = 0.1  # s: the planner loop (LOOP_PLAN_HZ 10), where a tracking mode updates the filter


def noisy_ugv_flight(track: bool):
    scenario = scenario_from_dict({
        "name": "tracked", "duration": 12.0, "seed": 2,
        "vehicles": [{"position": [0.0, 0.0, 2.0], "trajectory": {"kind": "hover", "point": [0.0, 0.0, 2.0]}}],
        "targets": [{"position": [2.0, 0.0], "waypoints": [[2.0, 8.0], [-4.0, 8.0]], "speed": 1.0,
                     "report_noise": 0.5, "report_dropouts": [[6.0, 7.0]]}]}, "tracked")
    asked = []

    def planner(t, pilots):  # what a tracking mode's plan(t) does
        if track and (not asked or t - asked[-1] >= PLAN_PERIOD - 1e-9):
            asked.append(t)
            vehicle = pilots[0].vehicle
            vehicle.ctx.target.update(t, vehicle.contacts)

    result = run_scenario(scenario, on_tick=planner)
    (name,) = result.logs
    return result.logs[name], result.metrics[name], result


def test_the_runner_logs_the_estimate_and_the_truth_and_estimate_error_measures_them(capsys):
    log, metrics, result = noisy_ugv_flight(track=True)
    m = metrics["target"]
    assert m == estimate_error(log) and m["estimated"]
    # the filter against the last (±0.5 m) report carried forward: 0.24 m against 0.40 m (it is asked at
    # every control tick, up to two report periods after the report it last took in)
    assert m["rms"] < 0.65 * m["raw_rms"]
    assert m["raw_rms"] == pytest.approx(0.41, abs=0.08)
    assert m["coasting"] == pytest.approx(0.9, abs=0.15)  # the 1 s dropout, less GAP, plus the planner's period
    assert m["rms"] <= m["dropout_max"] <= m["max"] < 0.6  # the corner at 8 s comes after the dropout
    assert m["v_rms"] < 0.5
    # the truth columns are the target's own path, not what it reported
    t = log["t"]
    at = np.searchsorted(t, 4.0)
    assert log["tgt_true_x"][at] == pytest.approx(2.0) and log["tgt_true_y"][at] == pytest.approx(4.0, abs=0.01)
    coasting = log["tgt_age"] > 0.3
    assert t[coasting].min() == pytest.approx(6.3, abs=0.11) and t[coasting].max() < 7.25
    print_summary(result)  # `quatstack run` says it
    line = f"target filter vs truth: RMS {m['rms']:.3f} m (last report carried forward: {m['raw_rms']:.3f} m)"
    assert line in capsys.readouterr().out


def test_a_vehicle_whose_filter_never_ran_logs_no_target_columns(capsys):
    log, metrics, result = noisy_ugv_flight(track=False)
    assert "tgt_est_x" not in log and "target" not in metrics
    print_summary(result)
    assert "target filter" not in capsys.readouterr().out
    assert estimate_error(log) == {"estimated": False}
    assert estimate_error({"t": np.arange(3.0), **{k: np.full(3, math.nan) for k in (
        "tgt_est_x", "tgt_true_x")}}) == {"estimated": False}
