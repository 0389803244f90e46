"""Figures of the tracking modes in the thesis's style (chapter 5), from runner logs (missions/runner.py)
and their metrics (missions/track_metrics.py). Headless (Figure + FigureCanvasAgg, as fleet_plots.py).

HOPF_TRACK (§5.1):
    hopf_top_view(log, title) -> Figure     the drone's and the UGV's horizontal paths (truth), the
                                            landing point, the unit circle about the UGV at a few times
    hopf_axes(log, title) -> Figure         Figs. 5.4-5.5: x, y, z of the drone (solid) against the
                                            generator's reference (dotted) and the UGV, against time
    hopf_timeline(log, hopf, title) -> Figure   the stages against time, the commands, T_F1 and T_F2
    save(fig, path)
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from missions.fleet_plots import save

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
