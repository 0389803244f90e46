"""Figures of the fleet studies in the thesis's style (Figs. 4.18-4.20), from the per-trial series of
missions/fleet_metrics.py. Headless (Figure + FigureCanvasAgg, as missions/plots.py).

    averages_figure(runs, goal) -> Figure     Fig. 4.20: per method, each trial's mean distance
                                              between agents and to the target against time from
                                              the planning start, the average of the trials, the
                                              desired values and the safety distance c
    top_view_figure(runs, goal) -> Figure     Figs. 4.18-4.19: every trial's horizontal paths, the
                                              starts, the target and the circle of radius d_ip
    (written with missions/plots.py save_figure)

`runs` maps a method's name to its trials, each a dict with t (from the planning start, s),
mean_between, mean_to_target (T,) and positions (T, n, 2), target (2,).
"""

from __future__ import annotations


import numpy as np
from matplotlib.figure import Figure

from missions.fleet_metrics import FormationGoal


def _average(trials: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    """The mean over trials on the shortest trial's time grid."""
    length = min(len(trial["t"]) for trial in trials)
    return trials[0]["t"][:length], np.mean([trial[key][:length] for trial in trials], axis=0)


def averages_figure(runs: dict[str, list[dict]], goal: FormationGoal) -> Figure:
    fig = Figure(figsize=(10, 2.9 * len(runs)))
    for row, (method, trials) in enumerate(runs.items()):
        for col, (key, desired, label) in enumerate((("mean_between", goal.d_agents, "distance between agents"),
                                                     ("mean_to_target", goal.d_target, "distance to target"))):
            ax = fig.add_subplot(len(runs), 2, 2 * row + col + 1)
            for trial in trials:
                ax.plot(trial["t"], trial[key], color="0.7", lw=0.7)
            t, mean = _average(trials, key)
            ax.plot(t, mean, color="C0", lw=2.0, label=f"average of {len(trials)}")
            ax.axhline(desired, color="C2", ls="--", lw=1.2, label=f"desired {desired:.3g} m")
            if col == 0:
                ax.axhspan(0.0, goal.safety, color="C3", alpha=0.15, label=f"closer than c = {goal.safety:g} m")
            ax.set_title(f"{method.upper()}: mean {label}", fontsize=10)
            ax.set_xlabel("time from the planning start (s)")
            ax.set_ylabel("m")
            ax.set_ylim(bottom=0.0)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig


def top_view_figure(runs: dict[str, list[dict]], goal: FormationGoal) -> Figure:
    fig = Figure(figsize=(4.2 * len(runs), 4.4))
    circle = np.linspace(0.0, 2.0 * np.pi, 200)
    for col, (method, trials) in enumerate(runs.items()):
        ax = fig.add_subplot(1, len(runs), col + 1)
        for trial in trials:
            p = trial["positions"]
            for agent in range(p.shape[1]):
                ax.plot(p[:, agent, 0], p[:, agent, 1], color=f"C{agent}", lw=0.6, alpha=0.7)
                ax.plot(p[0, agent, 0], p[0, agent, 1], "o", color=f"C{agent}", ms=3)
        target = trials[0]["target"]
        ax.plot(target[0] + goal.d_target * np.cos(circle), target[1] + goal.d_target * np.sin(circle),
                "k--", lw=1.0, label=f"d_ip = {goal.d_target:g} m")
        ax.plot(*target[:2], "k*", ms=10, label="target")
        ax.set_title(f"{method.upper()}: {len(trials)} trials, horizontal paths", fontsize=10)
        ax.set_xlabel("x north (m)")
        ax.set_ylabel("y west (m)")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig


