"""Figures of a hand toss in the thesis's style (Figs. 4.37-4.44) and of a toss campaign, headless.

Same conventions as missions/plots.py (object-oriented matplotlib on the Agg canvas, no pyplot):
- plot_toss_timeline (toss_timeline_figure builds the Figure; likewise below): Fig. 4.37, the gates gamma_mu, gamma_a, gamma_R of the THROW mode
  (log columns tm_THR_GMU, tm_THR_GA, tm_THR_GR) with the instants "tossing detected", "motors on"
  (the same instant when the motors start at the launch), "free fall detected" and "recovery
  achieved" (THROW's timeline), above tilt, body rate and height;
- plot_toss_quaternion: Figs. 4.38-4.41, q0..q3 against the desired attitude q_d through the tumble;
- plot_toss_euler: Figs. 4.42-4.44, roll, pitch, yaw (Z-Y-X, (3.51)) of q and q_d;
- plot_toss: the three above beside a flight figure, for `quatstack run --plot`;
- plot_toss_campaign: success rate against the initial tilt and the initial rate, the altitude-loss
  histogram and method against baseline, from campaign rows (dicts of toss metrics);
  plot_campaign_summary is it as `quatstack campaign`'s summary (`[campaign.summary] plot = "toss"`).
Times are seconds from the release; a toss is shown from RELEASE_LEAD s before the release to
AFTER_RECOVERY s after the recovery (or TOSS_SPAN s after the release when it never recovers).
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib import rc_context
from matplotlib.figure import Figure

from missions.metrics import tilt_angles
from missions.plots import _ACT, _QCOMP, _REF, _RC, CMP_FIGSIZE, _add_title, _align_hemisphere, \
    _euler_zyx_deg, _group, _layout, _legend_top, _not_logged, save_figure, _sign_continuous

__all__ = ["plot_campaign_summary", "plot_toss", "plot_toss_campaign", "plot_toss_euler", "plot_toss_quaternion", "plot_toss_timeline",
           "toss_campaign_figure", "toss_euler_figure", "toss_instants", "toss_quaternion_figure",
           "toss_timeline_figure"]

RELEASE_LEAD = 0.5  # s shown before the release
AFTER_RECOVERY = 1.5  # s shown after the recovery
TOSS_SPAN = 4.0  # s shown after the release when the toss never recovers
TIMELINE_FIGSIZE = (11.0, 8.0)
CAMPAIGN_FIGSIZE = (13.0, 8.5)
TILT_BINS = np.arange(0.0, 181.0, 30.0)  # deg
RATE_BINS = np.arange(0.0, 721.0, 120.0)  # deg/s
_GATES = (("tm_THR_GMU", "$\\gamma_\\mu$ (motors)", "tab:red"),
          ("tm_THR_GA", "$\\gamma_a$ (free fall)", "tab:blue"),
          ("tm_THR_GR", "$\\gamma_R$ (recovery)", "tab:green"))
_INSTANT_STYLE = {"tossing detected": ("tab:red", "--"), "motors on": ("tab:orange", "--"),
                  "free fall detected": ("tab:blue", "-."),
                  "recovery achieved": ("tab:green", ":")}


def toss_instants(metrics: Mapping) -> list[tuple[float, str]]:
    """(t from release, label) of the Fig. 4.37 instants that were reached, from toss metrics."""
    def pick(*keys):
        for key in keys:
            if metrics.get(key) is not None:
                return float(metrics[key])
        return None
    found = [(pick("stage_launched"), "tossing detected"), (pick("stage_motors_on"), "motors on"),
             (pick("stage_free_fall"), "free fall detected"),
             (pick("stage_recovered", "t_recovered"), "recovery achieved")]
    return [(t, label) for t, label in found if t is not None]


def _window(t: np.ndarray, metrics: Mapping) -> np.ndarray:
    rel = t - float(metrics.get("released_at", t[0]))
    rec = metrics.get("t_recovered")
    hi = rec + AFTER_RECOVERY if rec is not None else TOSS_SPAN
    mask = (rel >= -RELEASE_LEAD) & (rel <= hi)
    return mask if mask.any() else np.ones_like(t, bool)


def _mark_instants(ax, instants, label: bool = False) -> None:
    ax.axvline(0.0, color="0.3", lw=0.9, label="release" if label else None)
    for t, name in instants:
        color, style = _INSTANT_STYLE[name]
        ax.axvline(t, color=color, ls=style, lw=1.2, label=name if label else None)


def _rel_time(log: Mapping, metrics: Mapping) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(log["t"], dtype=float)
    mask = _window(t, metrics)
    return t[mask] - float(metrics.get("released_at", t[0])), mask


def plot_toss_timeline(log: Mapping, metrics: Mapping, path, title: str = "") -> pathlib.Path:
    """Write toss_timeline_figure as a PNG; returns the path."""
    return save_figure(toss_timeline_figure(log, metrics, title), path)


def toss_timeline_figure(log: Mapping, metrics: Mapping, title: str = "") -> Figure:
    """Fig. 4.37: the gates and the three instants, over tilt, body rate and height (4 panels)."""
    t, mask = _rel_time(log, metrics)
    instants = toss_instants(metrics)
    with rc_context(_RC):
        fig = Figure(figsize=TIMELINE_FIGSIZE)
        grid = fig.add_gridspec(4, 1, height_ratios=(1.3, 1.0, 1.0, 1.0))
        ax_g = fig.add_subplot(grid[0])
        gates = [(key, name, c) for key, name, c in _GATES if key in log]
        if gates:
            for key, name, color in gates:
                ax_g.plot(t, np.asarray(log[key], float)[mask], color=color, label=name)
            ax_g.set_ylim(-0.05, 1.05)
            ax_g.set_ylabel("gate (0..1)")
        else:
            ax_g.text(0.5, 0.5, "THROW mode telemetry not logged", transform=ax_g.transAxes,
                      ha="center", va="center", color="0.45", style="italic")
        _mark_instants(ax_g, instants, label=True)
        ax_g.set_title("switching gates (4.47), (4.52), (4.56) and the detection timeline", loc="left",
                       fontweight="bold")
        ax_g.legend(loc="center right", fontsize=8)
        ax_a = fig.add_subplot(grid[1], sharex=ax_g)
        ax_a.plot(t, np.degrees(tilt_angles(log))[mask], color="tab:purple")
        ax_a.set_ylabel("tilt (deg)")
        ax_a.set_ylim(-5, 185)
        _mark_instants(ax_a, instants)
        ax_w = fig.add_subplot(grid[2], sharex=ax_g)
        rate = np.degrees(np.sqrt(sum(np.asarray(log[f"w_{a}"], float) ** 2 for a in "xyz")))
        ax_w.plot(t, rate[mask], color="tab:orange")
        ax_w.set_ylabel("|$\\Omega$| (deg/s)")
        _mark_instants(ax_w, instants)
        ax_z = fig.add_subplot(grid[3], sharex=ax_g)
        ax_z.plot(t, np.asarray(log["p_z"], float)[mask], **{**_ACT, "label": "height z"})
        if "release_height" in metrics:
            ax_z.axhline(metrics["release_height"], color="0.5", lw=0.8, ls="--", label="release height")
        ax_z.set_ylabel("z (m)")
        ax_z.set_xlabel("t from release (s)")
        _legend_top(ax_z, ncol=2)
        _mark_instants(ax_z, instants)
        _add_title(fig, title)
        _layout(fig, bool(title))
        return fig


def _quaternions(log: Mapping) -> tuple[np.ndarray | None, np.ndarray | None]:
    q = _group(log, "q_", _QCOMP)
    q_d = _group(log, "ref_q_", _QCOMP)
    if q_d is not None:
        q_d = _sign_continuous(q_d)
    if q is not None:
        q = _align_hemisphere(q, q_d) if q_d is not None else _sign_continuous(q)
    return q, q_d


def plot_toss_quaternion(log: Mapping, metrics: Mapping, path, title: str = "") -> pathlib.Path:
    """Write toss_quaternion_figure as a PNG; returns the path."""
    return save_figure(toss_quaternion_figure(log, metrics, title), path)


def toss_quaternion_figure(log: Mapping, metrics: Mapping, title: str = "") -> Figure:
    """Figs. 4.38-4.41: q0..q3 of the attitude against q_d through the tumble (4 panels)."""
    t, mask = _rel_time(log, metrics)
    q, q_d = _quaternions(log)
    instants = toss_instants(metrics)
    with rc_context(_RC):
        fig = Figure(figsize=TIMELINE_FIGSIZE)
        axes = [fig.add_subplot(4, 1, 1)]
        axes += [fig.add_subplot(4, 1, i, sharex=axes[0]) for i in (2, 3, 4)]
        if q is None:
            _not_logged(axes[0], "attitude", *axes[1:])
        for i, ax in enumerate(axes):
            if q is None:
                break
            if q_d is not None:
                ax.plot(t, q_d[mask, i], **{**_REF, "label": "desired $q_d$"})
            ax.plot(t, q[mask, i], **_ACT)
            ax.set_ylabel(f"$q_{i}$")
            ax.set_ylim(-1.1, 1.1)
            _mark_instants(ax, instants, label=i == 0)
        axes[0].set_title("attitude quaternion through the tumble", loc="left", fontweight="bold")
        if q is not None:
            _legend_top(axes[0], ncol=3 + len(instants))
        axes[-1].set_xlabel("t from release (s)")
        _add_title(fig, title)
        _layout(fig, bool(title))
        return fig


def plot_toss_euler(log: Mapping, metrics: Mapping, path, title: str = "") -> pathlib.Path:
    """Write toss_euler_figure as a PNG; returns the path."""
    return save_figure(toss_euler_figure(log, metrics, title), path)


def toss_euler_figure(log: Mapping, metrics: Mapping, title: str = "") -> Figure:
    """Figs. 4.42-4.44: roll, pitch, yaw (Z-Y-X) of the attitude and of q_d (3 panels)."""
    t, mask = _rel_time(log, metrics)
    q, q_d = _quaternions(log)
    if q is None:
        raise KeyError("plot_toss_euler needs q_w, q_x, q_y, q_z")
    euler = _euler_zyx_deg(q[mask])
    ref = _euler_zyx_deg(q_d[mask]) if q_d is not None else None
    instants = toss_instants(metrics)
    with rc_context(_RC):
        fig = Figure(figsize=CMP_FIGSIZE)
        axes = [fig.add_subplot(3, 1, 1)]
        axes += [fig.add_subplot(3, 1, i, sharex=axes[0]) for i in (2, 3)]
        for i, (ax, name) in enumerate(zip(axes, ("roll \u03c6", "pitch \u03b8", "yaw \u03c8"))):
            if ref is not None:
                ax.plot(t, ref[:, i], **{**_REF, "label": "desired"})
            ax.plot(t, euler[:, i], **_ACT)
            ax.set_ylabel(f"{name} (deg)")
            ax.set_ylim(-195, 195)
            ax.set_yticks((-180, -90, 0, 90, 180))
            _mark_instants(ax, instants, label=i == 0)
        axes[0].set_title("Euler angles (3.51) through the tumble", loc="left", fontweight="bold")
        _legend_top(axes[0], ncol=3 + len(instants))
        axes[-1].set_xlabel("t from release (s)")
        _add_title(fig, title)
        _layout(fig, bool(title))
        return fig


def plot_toss(log: Mapping, metrics: Mapping, path, title: str = "") -> list[pathlib.Path]:
    """The toss figures beside PATH: PATH_timeline.png, PATH_quaternion.png, PATH_euler.png."""
    path = pathlib.Path(path)
    out = []
    for suffix, plot in (("timeline", plot_toss_timeline), ("quaternion", plot_toss_quaternion),
                         ("euler", plot_toss_euler)):
        out.append(plot(log, metrics, path.with_name(f"{path.stem}_{suffix}{path.suffix or '.png'}"), title))
    return out


# ------------------------------------------------------------------------------ campaign summary


def _success(row: Mapping) -> bool:
    if "success" in row:
        return bool(row["success"])
    return bool(row.get("recovered")) and not row.get("crashed")


def _binned_rate(rows: Sequence[Mapping], key: str, bins: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bin centres, success rate %, trials) of rows binned by row[key]."""
    values = np.array([float(r.get(key, math.nan)) for r in rows])
    ok = np.array([_success(r) for r in rows])
    idx = np.digitize(values, bins[1:-1])
    centres = 0.5 * (bins[:-1] + bins[1:])
    counts = np.array([np.sum(idx == k) for k in range(len(centres))])
    rate = np.array([100.0 * ok[idx == k].mean() if counts[k] else math.nan for k in range(len(centres))])
    return centres, rate, counts


def plot_toss_campaign(rows: Sequence[Mapping], path, title: str = "", group: str = "method") -> pathlib.Path:
    """Write toss_campaign_figure as a PNG; returns the path."""
    return save_figure(toss_campaign_figure(rows, title, group), path)


def plot_campaign_summary(campaign, rows: Sequence[Mapping], path) -> pathlib.Path:
    """`[campaign.summary] plot = "toss"` of missions/campaign_plots.py: the figure above for one campaign."""
    return plot_toss_campaign(rows, path, title=f"{campaign.name}: {len(rows)} throws")


def toss_campaign_figure(rows: Sequence[Mapping], title: str = "", group: str = "method") -> Figure:
    """Four panels: success rate vs initial tilt, vs initial rate (per value of row[group]), the
    altitude-loss histogram of the successful throws, and the raw and feasible-throw success
    rates per group (method against baseline)."""
    if not rows:
        raise ValueError("plot_toss_campaign: no rows")
    groups: dict[str, list] = {}
    for row in rows:
        groups.setdefault(str(row.get(group, "all")), []).append(row)
    colours = {name: f"C{i}" for i, name in enumerate(groups)}
    with rc_context(_RC):
        fig = Figure(figsize=CAMPAIGN_FIGSIZE)
        ax_tilt, ax_rate, ax_loss, ax_bar = (fig.add_subplot(2, 2, i) for i in (1, 2, 3, 4))
        for ax, key, bins, label in ((ax_tilt, "initial_tilt_deg", TILT_BINS, "initial tilt (deg)"),
                                     (ax_rate, "initial_rate_dps", RATE_BINS, "initial body rate (deg/s)")):
            for name, members in groups.items():
                centres, rate, counts = _binned_rate(members, key, bins)
                ax.plot(centres, rate, marker="o", color=colours[name], label=name)
            ax.set_xlabel(label)
            ax.set_ylabel("success (%)")
            ax.set_ylim(-3, 103)
            ax.set_xticks(bins)
        ax_tilt.set_title("success rate vs initial tilt", loc="left", fontweight="bold")
        ax_rate.set_title("success rate vs initial rate", loc="left", fontweight="bold")
        _legend_top(ax_tilt, ncol=len(groups))
        losses = {n: [float(r["altitude_loss"]) for r in m if _success(r) and r.get("altitude_loss") is not None]
                  for n, m in groups.items()}
        top = max((max(v) for v in losses.values() if v), default=1.0)
        edges = np.linspace(0.0, max(top, 0.1) * 1.05, 25)
        for name, values in losses.items():
            if values:
                ax_loss.hist(values, bins=edges, histtype="step", lw=1.6, color=colours[name],
                             label=f"{name} (median {np.median(values):.2f} m)")
        ax_loss.set_xlabel("altitude lost below the release point (m)")
        ax_loss.set_ylabel("successful throws")
        ax_loss.set_title("altitude loss", loc="left", fontweight="bold")
        if any(losses.values()):
            ax_loss.legend(loc="upper right")
        names = list(groups)
        x = np.arange(len(names))
        raw = [100.0 * np.mean([_success(r) for r in groups[n]]) for n in names]
        feas = []
        for n in names:
            members = [r for r in groups[n] if r.get("feasible")]
            feas.append(100.0 * np.mean([_success(r) for r in members]) if members else math.nan)
        ax_bar.bar(x - 0.2, raw, width=0.4, color="0.6", label="all throws")
        ax_bar.bar(x + 0.2, feas, width=0.4, color=[colours[n] for n in names], label="feasible throws")
        for xi, (a, b) in enumerate(zip(raw, feas)):
            ax_bar.text(xi - 0.2, a + 1, f"{a:.1f}", ha="center", fontsize=8)
            if math.isfinite(b):
                ax_bar.text(xi + 0.2, b + 1, f"{b:.1f}", ha="center", fontsize=8)
        ax_bar.set_xticks(x, names)
        ax_bar.set_ylim(0, 110)
        ax_bar.set_ylabel("success (%)")
        ax_bar.set_title("method vs baseline", loc="left", fontweight="bold")
        _legend_top(ax_bar, ncol=2)
        _add_title(fig, title)
        _layout(fig, bool(title))
        return fig
