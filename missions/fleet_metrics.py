"""Fleet metrics of a formation flight (§4.2.3; docs/FLEETS.md "Metrics"). Pure: arrays in, numbers out.

    series = fleet_series(t, positions, target)            # distances over time (Fig. 4.20)
    metrics = fleet_metrics(series, goal, velocities)      # converged, time, separation, oscillation, effort

positions (T, n, 2 or 3) of the n agents, target (T, 2 or 3) or one point; distances are horizontal
(the fleet flies at one height around a ground target). Measured from `goal.start` (the time every
agent plans; before it they climb where they stood), with e = distance − desired:
- converged, converge_time_s: every |e_target| <= tol_target and every |e_agents| <= tol_agents
  from some time to the end; the time from start (None when not converged).
- min_separation_m (the closest pair, start to end), safety_violated (closer than `safety`).
- oscillation: overshoot_*_m, how far an error went past zero to the side opposite its sign at
  start (largest over agents / pairs), and sign_changes_*, how often the errors changed sign,
  summed over agents / pairs; a change counts when e crosses from beyond +band to beyond −band or
  back, so that hovering on the desired distance in noise is not an oscillation.
- effort: path_m (horizontal path length, mean per agent) and rms_accel (horizontal
  acceleration RMS over agents and time, m/s², from the velocities).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class FormationGoal:
    d_target: float  # m, d_ip
    d_agents: float  # m, d_ij
    safety: float = 0.5  # m, c
    start: float = 0.0  # s, metrics from here
    tol_target: float = 0.1  # m
    tol_agents: float = 0.15  # m
    band: float = 0.05  # m, the hysteresis of a sign change


@dataclass(frozen=True, slots=True)
class FleetSeries:
    t: np.ndarray  # (T,)
    positions: np.ndarray  # (T, n, 2) horizontal
    to_target: np.ndarray  # (T, n) distance of each agent to the target
    between: np.ndarray  # (T, pairs) distance of each pair, in itertools.combinations order

    @property
    def mean_to_target(self) -> np.ndarray:
        return self.to_target.mean(axis=1)

    @property
    def mean_between(self) -> np.ndarray:
        return self.between.mean(axis=1)


def fleet_series(t, positions, target) -> FleetSeries:
    p = np.asarray(positions, dtype=float)[..., :2]
    goal = np.asarray(target, dtype=float)
    goal = np.broadcast_to(goal[..., :2], (len(p), 2)) if goal.ndim == 1 else goal[:, :2]
    if p.ndim != 3 or p.shape[1] < 2:
        raise ValueError(f"fleet metrics: positions must be (T, n >= 2, 2 or 3), got {p.shape}")
    to_target = np.linalg.norm(p - goal[:, None, :], axis=-1)
    between = np.stack([np.linalg.norm(p[:, a] - p[:, b], axis=-1)
                        for a, b in itertools.combinations(range(p.shape[1]), 2)], axis=1)
    return FleetSeries(np.asarray(t, dtype=float), p, to_target, between)


def convergence_time(t: np.ndarray, inside: np.ndarray) -> float | None:
    """First time from which `inside` (T,) holds to the end, relative to t[0]; None if not at the end."""
    if inside.size == 0 or not inside[-1]:
        return None
    outside = np.nonzero(~inside)[0]
    return 0.0 if outside.size == 0 else float(t[outside[-1] + 1] - t[0])


def sign_changes(error: np.ndarray, band: float) -> int:
    """Crossings of an error (T,) from beyond +band to beyond −band or back."""
    side = np.where(error > band, 1, np.where(error < -band, -1, 0))
    side = side[side != 0]
    return int(np.count_nonzero(side[1:] != side[:-1]))


def overshoot(error: np.ndarray) -> float:
    """How far past zero an error went, on the side opposite its first sign (0 if it never did)."""
    signs = np.sign(error[np.nonzero(error)[0][:1]])
    if not signs.size:
        return 0.0
    return float(max(0.0, np.max(-signs[0] * error)))


def fleet_metrics(series: FleetSeries, goal: FormationGoal, velocities=None) -> dict:
    keep = series.t >= goal.start - 1e-9
    if not keep.any():
        raise ValueError(f"fleet metrics: no sample after the start {goal.start} s")
    t = series.t[keep]
    e_target = series.to_target[keep] - goal.d_target
    e_agents = series.between[keep] - goal.d_agents
    inside = (np.abs(e_target) <= goal.tol_target).all(axis=1) & (np.abs(e_agents) <= goal.tol_agents).all(axis=1)
    converge = convergence_time(t, inside)
    p = series.positions[keep]
    v = np.gradient(p, t, axis=0) if velocities is None else np.asarray(velocities, dtype=float)[keep][..., :2]
    a = np.gradient(v, t, axis=0) if len(t) > 1 else np.zeros_like(v)
    separation = float(series.between[keep].min())
    return {
        "start_s": float(t[0]),
        "converged": converge is not None,
        "converge_time_s": converge,
        "final_target_error_m": float(np.abs(e_target[-1]).max()),
        "final_agents_error_m": float(np.abs(e_agents[-1]).max()),
        "min_separation_m": separation,
        "safety_violated": separation < goal.safety,
        "overshoot_target_m": max(overshoot(e) for e in e_target.T),
        "overshoot_agents_m": max(overshoot(e) for e in e_agents.T),
        "sign_changes_target": sum(sign_changes(e, goal.band) for e in e_target.T),
        "sign_changes_agents": sum(sign_changes(e, goal.band) for e in e_agents.T),
        "path_m": float(np.linalg.norm(np.diff(p, axis=0), axis=-1).sum(axis=0).mean()) if len(t) > 1 else 0.0,
        "rms_accel": float(np.sqrt(np.mean(np.sum(a ** 2, axis=-1)))),
    }


def planning_start(t: np.ndarray, distance_reports: list[np.ndarray]) -> float | None:
    """The first time every agent has planned: its FRM_DTGT telemetry (the distance to the target it
    planned around) is a positive number; None if some agent never planned."""
    planned = np.ones(len(t), dtype=bool)
    for report in distance_reports:
        planned &= np.isfinite(report) & (report > 0.0)
    first = np.nonzero(planned)[0]
    return float(t[first[0]]) if first.size else None


def formation_goal(params: dict, agents: int, start: float) -> FormationGoal:
    """The goal the agents' planners fly to: d_ip, d_ij (FRM_D_AGT 0: the regular polygon of
    `agents`) and c from their FRM_* parameters (companion/planners/fleet_cost.py)."""
    from companion.planners.fleet_cost import CostSettings, desired_distances
    settings = CostSettings.from_params(params)
    d_target, d_agents = desired_distances(settings, agents)
    return FormationGoal(d_target, d_agents, settings.safety, start)
