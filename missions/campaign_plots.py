"""The summary figure of a campaign (DIR/summary.png), chosen by `[campaign.summary] plot`.

SUMMARY_PLOTS maps a name to "module:function"; the function is called as
`function(campaign, rows, path) -> path` with the rows sorted by trial. A scenario family with
its own figure (a toss campaign's) adds one entry here and names it in its files; matplotlib
is imported only when a figure is drawn, so the scenario schema can list the names cheaply.

The generic figure: the success rate against one drawn value (binned, with the binomial
standard error and the count of each bin), two columns against each other with each trial
marked success or failure, and the histogram of one metric split the same way.
"""

from __future__ import annotations

import importlib
import math
from pathlib import Path

SUMMARY_PLOTS = {"generic": "missions.campaign_plots:plot_generic_summary",
                 "toss": "missions.toss_plots:plot_campaign_summary"}
BINS = 10  # at most, for the success rate against x
_OK = dict(color="tab:green", label="success")
_FAIL = dict(color="tab:red", label="failure")


def plot_summary(campaign, rows: list[dict], path) -> Path:
    module, function = SUMMARY_PLOTS[campaign.summary["plot"]].split(":")
    return getattr(importlib.import_module(module), function)(campaign, rows, path)


def _numbers(rows, name) -> list:
    """The column as floats (None where a row has no number there)."""
    out = []
    for row in rows:
        v = row.get(name)
        out.append(float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None)
    return out


def _rate_by_bin(ax, rows, name: str) -> None:
    import numpy as np
    values, ok = _numbers(rows, name), [bool(r["success"]) for r in rows]
    pairs = [(v, s) for v, s in zip(values, ok) if v is not None]
    if not pairs:
        labels = [str(r.get(name)) for r in rows]  # not numbers: one bar per value
        cats = sorted(set(labels))
        rates = [np.mean([s for lab, s in zip(labels, ok) if lab == c]) for c in cats]
        counts = [labels.count(c) for c in cats]
        ax.bar(cats, rates, color="tab:blue", alpha=0.7)
        centres = range(len(cats))
    else:
        x = np.array([v for v, _ in pairs])
        s = np.array([s for _, s in pairs], dtype=float)
        edges = np.linspace(x.min(), x.max(), min(BINS, max(2, int(math.sqrt(len(x))))) + 1)
        which = np.clip(np.digitize(x, edges) - 1, 0, len(edges) - 2)
        centres, rates, counts, errors = [], [], [], []
        for b in range(len(edges) - 1):
            inside = s[which == b]
            if inside.size:
                p = float(inside.mean())
                centres.append(0.5 * (edges[b] + edges[b + 1]))
                rates.append(p)
                counts.append(inside.size)
                errors.append(math.sqrt(p * (1 - p) / inside.size))
        ax.errorbar(centres, rates, yerr=errors, fmt="o-", color="tab:blue", capsize=3)
    for c, n in zip(centres, counts):  # each bin's count along the bottom, clear of the error bars
        ax.text(c, -0.08, str(n), ha="center", va="center", fontsize=7, color="0.35")
    ax.set_ylim(-0.14, 1.05)
    ax.set_xlabel(name)
    ax.set_ylabel("success rate")
    ax.set_title("success rate (n per bin)")


def _scatter(ax, rows, x_name: str, y_name: str) -> None:
    xs, ys = _numbers(rows, x_name), _numbers(rows, y_name)
    for style, wanted, marker in ((_OK, True, "o"), (_FAIL, False, "x")):
        pts = [(x, y) for x, y, r in zip(xs, ys, rows) if x is not None and y is not None and r["success"] == wanted]
        if pts:
            ax.scatter(*zip(*pts), s=14, marker=marker, alpha=0.8, **style)
    ax.set_xlabel(x_name)
    ax.set_ylabel(y_name)
    ax.set_title("each trial")
    ax.legend(loc="best")


def _histogram(ax, rows, name: str) -> None:
    values = _numbers(rows, name)
    groups = [[v for v, r in zip(values, rows) if v is not None and r["success"] == wanted] for wanted in (True, False)]
    present = [g for g in groups if g]
    if present:
        ax.hist(groups, bins=20, stacked=True, color=[_OK["color"], _FAIL["color"]],
                label=[_OK["label"], _FAIL["label"]])
        ax.legend(loc="best")
    missing = values.count(None)
    ax.set_title(f"{name}" + (f" ({missing} trials without a value)" if missing else ""))
    ax.set_xlabel(name)
    ax.set_ylabel("trials")


def plot_generic_summary(campaign, rows: list[dict], path) -> Path:
    from matplotlib import rc_context
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from missions.plots import _RC, save_figure
    summary = campaign.summary
    x, y, metric = summary["x"], summary["y"], summary["metric"]
    with rc_context(_RC):
        fig = Figure(figsize=(15.0, 4.6))
        FigureCanvasAgg(fig)
        axes = fig.subplots(1, 3)
        if x:
            _rate_by_bin(axes[0], rows, x)
            _scatter(axes[1], rows, x, y or metric)
        else:
            for ax in axes[:2]:
                ax.text(0.5, 0.5, "nothing drawn is a number", ha="center", va="center", transform=ax.transAxes)
        _histogram(axes[2], rows, metric)
        won = sum(bool(r["success"]) for r in rows)
        fig.suptitle(f"{campaign.name}: {won} of {len(rows)} trials succeed ({won / max(len(rows), 1):.1%}); "
                     f"success = {campaign.success}", fontsize=12, fontweight="bold")
        fig.tight_layout(rect=(0, 0, 1, 0.93))
        return save_figure(fig, path)
