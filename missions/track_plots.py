"""Figures of the tracking modes in the thesis's style (chapter 5), from runner logs (missions/runner.py)
and their metrics (missions/track_metrics.py). Headless (Figure + FigureCanvasAgg, as fleet_plots.py).

HOPF_TRACK (§5.1):
    hopf_top_view(log, title) -> Figure     the drone's and the UGV's horizontal paths (truth), the
                                            landing point, the unit circle about the UGV at a few times
    hopf_axes(log, title) -> Figure         Figs. 5.4-5.5: x, y, z of the drone (solid) against the
                                            generator's reference (dotted) and the UGV, against time
    hopf_timeline(log, hopf, title) -> Figure   the stages against time, the commands, T_F1 and T_F2

ORBIT_PAIR (§5.2), from an in-process run of ORBIT_PAIR drones (missions/runner.py RunResult; each
log has the target's true track as target_x, target_y):

    orbit_top_view(result) -> Figure     Figs. 5.17, 5.22, 5.26, 5.29, 5.33: the horizontal paths, the
                                         target's, the circle d_iT about its last place, and arrows
                                         for the fronts (body x, the camera) every ARROW_EVERY s
    orbit_distances(result) -> Figure    Figs. 5.20, 5.25, 5.36: d_ij and d_iT against time with the
                                         desired values and c; the phase gap and each front's
                                         angle to the target; disturbances shaded
    orbit_axes(result) -> Figure         Figs. 5.18-5.19, 5.23-5.24, 5.30-5.31, 5.27: x and y of each
                                         drone with the PSO reference p_i + h* (dotted) and the
                                         target; the yaw quaternion's q0 and q3
    (written with missions/plots.py save_figure)
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from missions.track_metrics import orbit_series

STAGE_LABELS = ("approach", "circle", "centre", "land", "landed")


def _target(log: dict) -> tuple[np.ndarray, np.ndarray]:
    """The UGV's true horizontal track, NaN-free (held over samples the filter did not log)."""
    x, y = log["tgt_true_x"].copy(), log["tgt_true_y"].copy()
    for a in (x, y):
        good = np.flatnonzero(np.isfinite(a))
        if good.size:
            a[:] = np.interp(np.arange(a.size), good, a[good])
    return x, y


def hopf_top_view(log: dict, title: str = "") -> Figure:
    fig = Figure(figsize=(5.6, 5.2))
    ax = fig.add_subplot(1, 1, 1)
    gx, gy = _target(log)
    ax.plot(log["p_x"], log["p_y"], color="C0", lw=0.9, label="drone")
    ax.plot(gx, gy, color="C3", lw=1.6, label="UGV")
    stage = log["tm_HOPF_STAGE"]
    circle = np.linspace(0.0, 2 * np.pi, 120)
    circling = np.flatnonzero(stage == 1)
    for k, i in enumerate(circling[:: max(1, len(circling) // 4)][1:]):
        ax.plot(gx[i] + np.cos(circle), gy[i] + np.sin(circle), color="0.6", ls=":", lw=0.8,
                label="1 m about the UGV" if k == 0 else None)
    ax.plot(log["p_x"][0], log["p_y"][0], "o", color="C0", ms=4, label="take-off")
    ax.plot(log["p_x"][-1], log["p_y"][-1], "v", color="k", ms=6, label="landed")
    ax.set_xlabel("x north (m)")
    ax.set_ylabel("y west (m)")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title or "HOPF_TRACK: top view (truth)", fontsize=10)
    fig.tight_layout()
    return fig


def hopf_axes(log: dict, title: str = "") -> Figure:
    fig = Figure(figsize=(9.0, 6.6))
    t = log["t"]
    gx, gy = _target(log)
    for row, (axis, ugv) in enumerate((("x", gx), ("y", gy), ("z", None))):
        ax = fig.add_subplot(3, 1, row + 1)
        ax.plot(t, log[f"p_{axis}"], color="C0", lw=1.0, label=f"{axis} drone")
        ax.plot(t, log[f"ref_p_{axis}"], color="k", ls=":", lw=1.0, label=f"{axis}_d generator")
        if ugv is not None:
            ax.plot(t, ugv, color="C3", lw=0.9, alpha=0.8, label=f"{axis} UGV")
        ax.set_ylabel(f"{axis} (m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right", ncol=3)
    ax.set_xlabel("t (s)")
    fig.suptitle(title or "HOPF_TRACK: position against the reference", fontsize=10)
    fig.tight_layout()
    return fig


def hopf_timeline(log: dict, hopf: dict, title: str = "") -> Figure:
    fig = Figure(figsize=(9.0, 3.4))
    ax = fig.add_subplot(1, 1, 1)
    t, stage = log["t"], log["tm_HOPF_STAGE"]
    ax.step(t, stage, where="post", color="C0", lw=1.6, label="HOPF_STAGE")
    ax.plot(t, log["tm_HOPF_R"], color="C1", lw=0.8, label="distance to the UGV's estimate (m)")
    for name, key in (("T_F1", "tm_HOPF_TF1"), ("T_F2", "tm_HOPF_TF2")):
        values = log[key][np.isfinite(log[key]) & (log[key] > 0)]
        if values.size:
            ax.axvline(values[-1], color="0.5", ls="--", lw=0.9)
            ax.text(values[-1], 4.3, name, fontsize=8, ha="center")
    for what, delay in hopf.get("stage_delays", {}).items():
        target = {"centre": 2, "land": 3}[what]
        at = hopf["stages"][target] - delay
        ax.axvline(at, color="C3", lw=0.9)
        ax.text(at, 3.8, f"{what} sent", fontsize=8, ha="center", color="C3")
    ax.set_yticks(range(len(STAGE_LABELS)))
    ax.set_yticklabels(STAGE_LABELS, fontsize=8)
    ax.set_ylim(-0.3, 4.6)
    ax.set_xlabel("t (s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left")
    ax.set_title(title or "HOPF_TRACK: stages", fontsize=10)
    fig.tight_layout()
    return fig


__all__ = ["hopf_axes", "hopf_timeline", "hopf_top_view", "save"]


# -- ORBIT_PAIR

ARROW_EVERY = 2.0  # s between the front arrows of the top view


def _orbit_logs(result) -> list[dict]:
    logs = [log for log in result.logs.values() if "target_x" in log]
    if len(logs) < 2:
        raise ValueError("orbit plots need a run of two or more ORBIT_PAIR drones around a ground target")
    return logs


def _heading(log: dict) -> np.ndarray:
    return np.arctan2(2.0 * (log["q_w"] * log["q_z"] + log["q_x"] * log["q_y"]),
                      1.0 - 2.0 * (log["q_y"] ** 2 + log["q_z"] ** 2))


def _shade(ax, result) -> None:
    orbit = next(iter(result.metrics.values())).get("orbit", {})
    for k, d in enumerate(orbit.get("disturbances", ())):
        ax.axvspan(d["start"], d["end"], color="C3", alpha=0.12, label="disturbance" if k == 0 else None)


def orbit_top_view(result) -> Figure:
    logs = _orbit_logs(result)
    orbit = next(iter(result.metrics.values()))["orbit"]
    fig = Figure(figsize=(6.0, 5.6))
    ax = fig.add_subplot(1, 1, 1)
    t = logs[0]["t"]
    every = max(1, int(round(ARROW_EVERY / (t[1] - t[0]))))
    for k, log in enumerate(logs):
        ax.plot(log["p_x"], log["p_y"], color=f"C{k}", lw=0.8, label=f"drone {k + 1}")
        ax.plot(log["p_x"][0], log["p_y"][0], "o", color=f"C{k}", ms=4)
        psi = _heading(log)[::every]
        ax.quiver(log["p_x"][::every], log["p_y"][::every], np.cos(psi), np.sin(psi), color=f"C{k}",
                  angles="xy", scale_units="xy", scale=2.5, width=0.004)
    target = np.stack([logs[0]["target_x"], logs[0]["target_y"]], axis=-1)
    ax.plot(target[:, 0], target[:, 1], "k-", lw=1.2, label="target")
    ax.plot(*target[-1], "k*", ms=10)
    circle = np.linspace(0.0, 2.0 * np.pi, 200)
    d = orbit["d_target"]
    ax.plot(target[-1, 0] + d * np.cos(circle), target[-1, 1] + d * np.sin(circle), "k--", lw=0.8,
            label=f"d_iT = {d:g} m")
    ax.set_title(f"{result.scenario.name}: paths, arrows = fronts every {ARROW_EVERY:g} s", fontsize=10)
    ax.set_xlabel("x north (m)")
    ax.set_ylabel("y west (m)")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig


def orbit_distances(result) -> Figure:
    logs = _orbit_logs(result)
    orbit = next(iter(result.metrics.values()))["orbit"]
    t = logs[0]["t"]
    positions = np.stack([np.stack([log["p_x"], log["p_y"]], axis=-1) for log in logs], axis=1)
    target = np.stack([logs[0]["target_x"], logs[0]["target_y"]], axis=-1)
    series = orbit_series(t, positions, np.stack([_heading(log) for log in logs], axis=1), target)
    fig = Figure(figsize=(10, 6.4))
    panels = ((series.to_next, orbit["d_agents"], "distance to the next drone clockwise (m)", "d_ij"),
              (series.to_target, orbit["d_target"], "distance to the target (m)", "d_iT"),
              (series.gap, orbit["phase"], "angle about the target to the next drone (deg)", "phase"),
              (series.bearing_error, 0.0, "front vs bearing to the target (deg)", "front"))
    for k, (values, desired, title, short) in enumerate(panels):
        ax = fig.add_subplot(2, 2, k + 1)
        for j in range(values.shape[1]):
            ax.plot(t, values[:, j], color=f"C{j}", lw=0.8, label=f"drone {j + 1}")
        ax.axhline(desired, color="k", ls="--", lw=1.0, label=f"desired {desired:.3g}")
        if k == 0:
            ax.axhspan(0.0, orbit["safety"], color="C3", alpha=0.15, label=f"closer than c = {orbit['safety']:g} m")
        _shade(ax, result)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig


def orbit_axes(result) -> Figure:
    logs = _orbit_logs(result)
    t = logs[0]["t"]
    fig = Figure(figsize=(10, 7.0))
    for k, axis in enumerate("xy"):
        ax = fig.add_subplot(3, 1, k + 1)
        for j, log in enumerate(logs):
            ax.plot(t, log[f"p_{axis}"], color=f"C{j}", lw=1.0, label=f"drone {j + 1}")
            ax.plot(t, log[f"ref_p_{axis}"], color=f"C{j}", lw=0.7, ls=":", label=f"p_{j + 1} + h* (PSO)")
        ax.plot(t, logs[0][f"target_{axis}"], "k-", lw=1.0, label="target")
        _shade(ax, result)
        ax.set_ylabel(f"{axis} (m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right", ncol=3)
    ax = fig.add_subplot(3, 1, 3)
    for j, log in enumerate(logs):
        q = np.stack([log["q_w"], log["q_x"], log["q_y"], log["q_z"]], axis=-1)
        # the double cover: each sample on the side of the one before, so q0 and q3 stay continuous
        step = np.sign(np.einsum("ij,ij->i", q[1:], q[:-1]))
        sign = np.concatenate([[1.0], np.cumprod(np.where(step == 0.0, 1.0, step))])
        ax.plot(t, sign * log["q_w"], color=f"C{j}", lw=1.0, label=f"q0, drone {j + 1}")
        ax.plot(t, sign * log["q_z"], color=f"C{j}", lw=1.0, ls="--", label=f"q3, drone {j + 1}")
    ax.set_ylabel("attitude")
    ax.set_xlabel("t (s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right", ncol=4)
    fig.tight_layout()
    return fig


