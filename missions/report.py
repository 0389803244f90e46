"""Run outputs for people and programs: the printed summary, metrics JSON, time-series CSV."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from missions.toss_metrics import summary_line
from missions.track_metrics import hopf_line, target_line


def print_summary(result) -> None:
    s = result.scenario
    speed = result.sim_time / result.wall_time if result.wall_time > 0 else math.inf
    print(f"{s.name}: {result.sim_time:.1f} s simulated in {result.wall_time:.2f} s ({speed:.0f}x real time)")
    for name, m in result.metrics.items():
        lo, hi = m["window"]
        status = "CRASHED" if m["crashed"] else ("DIVERGED" if m["diverged"] else "ok")
        if "stopped_at" in m:
            status += f" (run stopped at t = {m['stopped_at']:.2f} s: the state went non-finite)"
        print(f"  {name} [{m['controller']} on {m['airframe']}]: {status}")
        print(f"    position error over {lo:g}-{hi:g} s: RMS {m['rms_position_error']:.3f} m, "
              f"max {m['max_position_error']:.3f} m, settled {_settled(m['settling_time_s'])}")
        print(f"    attitude error RMS {m['rms_attitude_error_deg']:.1f} deg; max tilt {m['max_tilt_deg']:.1f} deg; "
              f"effort RMS {_figure(m['rms_thrust_n'], '.1f')} N, {_figure(m['rms_torque_nm'], '.2f')} N m; "
              f"saturated {m['time_saturated_s']:.2f} s; onboard tick {m['onboard_us_per_step']:.0f} us/step")
        if "released_at" in m:  # a thrown vehicle (missions/toss_metrics.py)
            print(f"    {summary_line(m)}")
        if "est_rms_position_error" in m:
            print(f"    estimate ({m.get('estimator', '?')}) vs truth: "
                  f"position RMS {m['est_rms_position_error']:.3f} m (max {m['est_max_position_error']:.3f} m), "
                  f"velocity RMS {m['est_rms_velocity_error']:.3f} m/s, attitude RMS "
                  f"{m['est_rms_attitude_error_deg']:.2f} deg (max {m['est_max_attitude_error_deg']:.2f} deg)")
        if m.get("target", {}).get("estimated"):  # its target filter (missions/track_metrics.py)
            print(f"    {target_line(m['target'])}")
        if "hopf" in m:  # HOPF_TRACK's goals (missions/track_metrics.py, docs/TRACKING.md)
            print(f"    {hopf_line(m['hopf'])}")
    fleet = next(iter(result.metrics.values()), {}).get("fleet")
    if fleet:  # a FORMATION fleet (missions/fleet_metrics.py): the same for every vehicle
        print(f"  fleet: {fleet_line(fleet)}")
    orbit = next(iter(result.metrics.values()), {}).get("orbit")
    if orbit:  # ORBIT_PAIR drones (missions/track_metrics.py)
        print(f"  orbit: {orbit_line(orbit)}")
        for d in orbit.get("disturbances", ()):
            back = "NOT back" if d["recovery_s"] is None else f"back after {d['recovery_s']:.1f} s"
            print(f"    disturbance {d['start']:g}-{d['end']:g} s: {back}, closest pair {d['min_separation_m']:.2f} m")


def fleet_line(f: dict) -> str:
    if not f["planned"]:
        return "not every agent planned (no target heard, or still climbing)"
    converged = f"converged after {f['converge_time_s']:.1f} s" if f["converged"] else "NOT converged"
    return (f"{converged} from the planning start at {f['start_s']:.1f} s; closest pair {f['min_separation_m']:.2f} m"
            f"{' (SAFETY VIOLATED)' if f['safety_violated'] else ''}; end errors {f['final_target_error_m']:.3f} m "
            f"to target, {f['final_agents_error_m']:.3f} m between; overshoot {f['overshoot_target_m']:.2f} / "
            f"{f['overshoot_agents_m']:.2f} m, sign changes {f['sign_changes_target']} / {f['sign_changes_agents']}")


def orbit_line(o: dict) -> str:
    if not o["planned"]:
        return "not every drone planned (no target heard, or still climbing)"
    if "steady_ok" not in o:
        return "no steady-state window (the run ends before [metrics] start or the first disturbance)"
    return (f"steady state {'meets' if o['steady_ok'] else 'MISSES'} the goals: d_iT error {o['steady_target_err_m']:.3f} m, "
            f"d_ij error {o['steady_agents_err_m']:.3f} m, phase error {o['steady_phase_err_deg']:.1f} deg "
            f"(of {o['phase']:g}), front vs target {o['steady_bearing_max_deg']:.1f} deg max, turning "
            f"{o['steady_rate_rad_s']:.3f} rad/s; closest pair {o['min_separation_m']:.2f} m"
            f"{' (SAFETY VIOLATED)' if o['safety_violated'] else ''}")


def _figure(value: float, spec: str) -> str:
    """A metric, or "-" when its window held no samples (NaN)."""
    return "-" if not math.isfinite(value) else format(value, spec)


def _settled(value) -> str:
    return "never" if value is None else f"after {value:.2f} s"


def _clean(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def write_json(result, path, extra: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {
        "scenario": result.scenario.name,
        "source": result.scenario.source,
        "seed": result.scenario.seed,
        "sim_time_s": result.sim_time,
        "wall_time_s": result.wall_time,
        "vehicles": result.metrics,
        "events": {k: [[t, e] for t, e in v] for k, v in result.events.items()},
        **(extra or {}),
    }
    path.write_text(json.dumps(_clean(doc), indent=2) + "\n")
    return path


def write_csv(result, path) -> list[Path]:
    """One CSV per vehicle; with several vehicles the name gets a _VEHICLE suffix."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for name, log in result.logs.items():
        out = path if len(result.logs) == 1 else path.with_name(f"{path.stem}_{name}{path.suffix}")
        columns = list(log)
        with out.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(columns)
            for row in zip(*(log[c] for c in columns)):
                writer.writerow([f"{v:.6g}" for v in row])
        written.append(out)
    return written
