"""Paper-ready figures of a flight log (the thesis's Figs. 3.3-3.5), headless.

Uses matplotlib's object-oriented API (``Figure`` + ``FigureCanvasAgg``): no pyplot,
no global backend switch, so it is safe to call from tests, campaigns and worker
processes alike. Only ``rc_context`` is used, and it restores the rc settings on exit.

Log contract (the input of :func:`plot_flight`)
-----------------------------------------------
A ``dict[str, numpy.ndarray]``; every value is a 1-D array, all of one length, one row
per control step. Frame: inertial, x north, y west, z up (the thesis's); SI units.

==============================  =====================================================
key                             meaning
==============================  =====================================================
``t``                           time, s                                   (required)
``p_x p_y p_z``                 ground-truth position, m                  (required)
``ref_p_x ref_p_y ref_p_z``     reference position, m                     (required)
``v_x v_y v_z``                 ground-truth velocity, m/s
``q_w q_x q_y q_z``             ground-truth attitude, body -> inertial, scalar first
``w_x w_y w_z``                 body rates, rad/s
``ref_v_x ref_v_y ref_v_z``     reference velocity, m/s
``ref_q_w .. ref_q_z``          desired attitude q_d
``est_p_x .. est_p_z``          position estimate the controller used, m
``est_q_w .. est_q_z``          attitude estimate the controller used
``thrust``                      total thrust command, N
``tau_x tau_y tau_z``           body torque command, N m
``u_0 .. u_{n-1}``              motor commands, 0..1
``err``                         position error norm, m (computed from p - ref_p if absent)
==============================  =====================================================

Every optional group may be absent: its panel then says "not logged" instead of failing.

Quaternions are plotted hemisphere-aligned: q and -q are the same rotation, so the
actual and estimated attitudes are sign-flipped, sample by sample, onto the hemisphere of
q_d before plotting (otherwise a perfect tracker could show curves of opposite sign).
"""

from __future__ import annotations

import pathlib
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from companion.quat import euler_zyx

__all__ = ["plot_flight", "plot_comparison"]

FIGSIZE = (14.0, 10.0)  # plot_flight, inches
CMP_FIGSIZE = (14.0, 6.5)  # plot_comparison, inches
DPI = 110

_RC = {
    "font.size": 9.5,
    "axes.titlesize": 10.5,
    "axes.labelsize": 9.5,
    "legend.fontsize": 8.5,
    "xtick.labelsize": 8.5,
    "ytick.labelsize": 8.5,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.4,
    "legend.framealpha": 0.85,
    "savefig.facecolor": "white",
}

_AXES = ("x", "y", "z")
_QCOMP = ("w", "x", "y", "z")
_ACT = dict(color="tab:blue", lw=1.5, label="actual")
_REF = dict(color="black", lw=1.2, ls="--", label="reference")
_EST = dict(color="tab:orange", lw=0.9, ls=":", label="estimate")
_PRE_SHADE = dict(color="0.55", alpha=0.13, lw=0, zorder=0)


# --------------------------------------------------------------------------- helpers


def _col(log: Mapping[str, np.ndarray], key: str) -> np.ndarray | None:
    v = log.get(key)
    return None if v is None else np.asarray(v, dtype=float).ravel()


def _group(log: Mapping[str, np.ndarray], prefix: str, comps: Sequence[str]) -> np.ndarray | None:
    """Stack ``prefix+c`` columns as an (N, len(comps)) array, or None if any is absent."""
    cols = [_col(log, prefix + c) for c in comps]
    if any(c is None for c in cols):
        return None
    return np.column_stack(cols)


def _check(log: Mapping[str, np.ndarray], name: str = "log") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    missing = [k for k in ("t", "p_x", "p_y", "p_z", "ref_p_x", "ref_p_y", "ref_p_z") if k not in log]
    if missing:
        raise KeyError(f"{name}: required column(s) missing: {', '.join(missing)}")
    t = _col(log, "t")
    if t.size == 0:
        raise ValueError(f"{name}: empty log")
    n = t.size
    bad = [k for k, v in log.items() if np.asarray(v).ravel().size != n]
    if bad:
        raise ValueError(f"{name}: column(s) {', '.join(sorted(bad))} differ in length from t ({n})")
    return t, _group(log, "p_", _AXES), _group(log, "ref_p_", _AXES)


def _error_norm(log: Mapping[str, np.ndarray], p: np.ndarray, ref: np.ndarray) -> np.ndarray:
    err = _col(log, "err")
    return err if err is not None else np.linalg.norm(p - ref, axis=1)


def _align_hemisphere(q: np.ndarray, ref: np.ndarray | None) -> np.ndarray:
    """Flip q[k] -> -q[k] where it lies on the other hemisphere from ref[k] (same rotation)."""
    if ref is None:
        return q
    s = np.where(np.einsum("ij,ij->i", q, ref) < 0.0, -1.0, 1.0)
    return q * s[:, None]


def _rotate_ex(q: np.ndarray) -> np.ndarray:
    """Body x axis (the vehicle's front) in the inertial frame, for unit quaternions q (N, 4)."""
    w, x, y, z = q.T
    return np.column_stack((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)))


def _metrics_mask(t: np.ndarray, metrics_start: float | None) -> np.ndarray:
    return np.ones_like(t, bool) if metrics_start is None else t >= metrics_start


def _rms(e: np.ndarray) -> float:
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e * e))) if e.size else float("nan")


def _shade(ax: Axes, t: np.ndarray, metrics_start: float | None, label: bool = False) -> None:
    """Grey out the time before metrics_start; optionally mark the window on this axes."""
    if metrics_start is None:
        return
    t0, t1 = float(np.nanmin(t)), float(np.nanmax(t))
    if metrics_start > t0:
        ax.axvspan(t0, min(metrics_start, t1) if t1 > t0 else metrics_start, **_PRE_SHADE)
    if not t0 <= metrics_start < t1:
        return  # window starts outside the log: nothing to mark
    ax.axvline(metrics_start, color="0.45", lw=0.8, ls="-.", zorder=1)
    if label:
        note = ax.annotate(
            "metrics window \u2192",
            xy=(metrics_start, 1.0), xycoords=("data", "axes fraction"),
            xytext=(4, -3), textcoords="offset points",
            ha="left", va="top", fontsize=8, color="0.3", zorder=6,
            bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.85),
        )
        note.set_in_layout(False)


def _legend_top(ax: Axes, ncol: int = 3) -> None:
    """Legend in the panel's title row (right-aligned), so it never covers data."""
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=ncol, frameon=False,
              borderaxespad=0.1, handlelength=1.8, columnspacing=1.0)


def _not_logged(ax: Axes, what: str, *blank: Axes) -> None:
    """Mark a panel whose columns are absent: frameless, one grey note; ``blank`` axes hidden."""
    for a in (ax, *blank):
        a.axis("off")
    ax.text(0.5, 0.5, f"{what} not logged", transform=ax.transAxes,
            ha="center", va="center", color="0.45", fontsize=10, style="italic")


def _equal_3d(ax, pts: np.ndarray, min_frac: float = 0.35) -> None:
    """Equal-ish aspect for a 3-D axes: equal scales, but no axis flatter than min_frac."""
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.size == 0:
        return
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, span = (lo + hi) / 2, hi - lo
    big = max(float(span.max()), 1e-3)
    span = np.maximum(span, min_frac * big) * 1.08 + 0.05 * big
    for setter, m, s in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid, span):
        setter(m - s / 2, m + s / 2)
    ax.set_box_aspect(tuple(span / span.max()))


def _style_3d(ax) -> None:
    ax.set_xlabel("x, north (m)", labelpad=2)
    ax.set_ylabel("y, west (m)", labelpad=2)
    ax.set_zlabel("z, up (m)", labelpad=-1)
    ax.tick_params(pad=0)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.pane.set_alpha(0.04)
    ax.view_init(elev=28, azim=-58)


def save_figure(fig: Figure, path: str | pathlib.Path) -> pathlib.Path:
    """Every figure of the project is written here: PNG at DPI, its directory made."""
    out = pathlib.Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.savefig(out, dpi=DPI, format="png")  # no bbox_inches: pixel size == figsize * dpi
    return out


_TOP_TITLE = 0.965  # top of the axes area (figure fraction) when there is a title


def _add_title(fig: Figure, title: str) -> None:
    if title:
        fig.suptitle(title, fontsize=14, fontweight="bold", y=0.99)


def _layout(fig: Figure, title: bool, legend: bool = False) -> None:
    top = (_TOP_TITLE if title else 1.0) - (0.035 if legend else 0.0)
    FigureCanvasAgg(fig)  # attaches itself to fig
    fig.tight_layout(rect=(0, 0, 1, top), h_pad=0.6, w_pad=1.2)
    _fit_3d(fig)


def _fit_3d(fig: Figure, gap_px: float = 8.0) -> None:
    """Shrink 3-D axes whose axis labels spill into the next column.

    tight_layout leaves 3-D axis labels out of its sums (mplot3d excludes them from the
    layout bbox), and a 3-D z label sits well outside the axes box: without this, the z
    label of panel A lands on the y label of panel B.
    """
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        if ax.name != "3d":
            continue
        right_neighbours = [o for o in fig.axes if o is not ax and o.name != "3d"
                            and o.get_position().x0 > ax.get_position().x1 - 1e-6]
        if not right_neighbours:
            continue
        limit = min(o.get_tightbbox(renderer).x0 for o in right_neighbours) - gap_px
        for _ in range(4):
            # get_tightbbox (not for_layout_only) re-places the 3-D axis labels itself
            over = ax.get_tightbbox(renderer).x1 - limit
            if over <= 0.5:
                break
            pos = ax.get_position()
            ax.set_position([pos.x0, pos.y0, pos.width - over / fig.bbox.width, pos.height])


# --------------------------------------------------------------------------- plot_flight


def plot_flight(
    log: dict[str, np.ndarray],
    path: str | pathlib.Path,
    title: str = "",
    metrics_start: float | None = None,
) -> pathlib.Path:
    """Write one PNG summarising a flight, in the style of the thesis's Figs. 3.3-3.5.

    Layout (14 x 10 in at 110 dpi = 1540 x 1100 px, tight layout):

    * A (top left): 3-D path, actual solid vs reference dashed, start/end markers and the
      vehicle's front (body x axis) as arrows along the path when attitude is logged;
    * D (bottom left): control inputs, total thrust (N) over body torques (N m); motor
      commands u_i (0..1) stand in for whichever of the two is absent;
    * B (middle column): x, y, z vs time, actual vs reference (estimate dotted), and the
      position-error norm with its RMS over the metrics window;
    * C (right column): q0..q3 vs time, actual vs desired attitude q_d (estimate dotted).

    One figure-level legend explains the line styles. If ``metrics_start`` is given, time
    before it is shaded in every time panel (boundary dash-dotted), the error panel labels
    the part after it "metrics window", and the RMS error is taken over that window only.
    Missing optional columns leave their panel reading "... not logged". Raises KeyError if
    a required column is missing and ValueError on an empty log or unequal column lengths.
    Returns the path written (parent directories are created).
    """
    t, p, ref = _check(log)
    mask = _metrics_mask(t, metrics_start)
    err = _error_norm(log, p, ref)
    est_p = _group(log, "est_p_", _AXES)
    q = _group(log, "q_", _QCOMP)
    q_ref = _group(log, "ref_q_", _QCOMP)
    q_est = _group(log, "est_q_", _QCOMP)
    if q is not None:
        q = _align_hemisphere(q, q_ref)
    if q_est is not None:
        q_est = _align_hemisphere(q_est, q_ref if q_ref is not None else q)

    with rc_context(_RC):
        fig = Figure(figsize=FIGSIZE, dpi=DPI)
        gs = fig.add_gridspec(4, 3, width_ratios=(1.25, 1.0, 1.0))

        # ---- A: 3-D path
        ax3 = fig.add_subplot(gs[0:2, 0], projection="3d")
        _panel_path(ax3, p, ref, q)
        ax3.set_title("A  3-D path", loc="left", fontweight="bold")

        # ---- B: position per axis + error norm
        axb = [fig.add_subplot(gs[0, 1])]
        axb += [fig.add_subplot(gs[i, 1], sharex=axb[0]) for i in (1, 2, 3)]
        for i, (ax, name) in enumerate(zip(axb, _AXES)):
            ax.plot(t, ref[:, i], **_REF)
            if est_p is not None:
                ax.plot(t, est_p[:, i], **_EST)
            ax.plot(t, p[:, i], **_ACT)
            ax.set_ylabel(f"{name} (m)")
        axb[0].set_title("B  position", loc="left", fontweight="bold")
        axb[3].plot(t, err, color="tab:red", lw=1.3)
        axb[3].set_ylabel("\u2016p \u2212 p$_{ref}$\u2016 (m)")
        axb[3].set_ylim(bottom=0)
        axb[3].set_title(f"position error, RMS {_rms(err[mask]):.3f} m"
                         + (" in metrics window" if metrics_start is not None else ""),
                         loc="right", fontsize=8.5, color="0.25", pad=3)

        # ---- C: quaternion components
        axc = [fig.add_subplot(gs[0, 2])]
        axc += [fig.add_subplot(gs[i, 2], sharex=axc[0]) for i in (1, 2, 3)]
        if q is None and q_ref is None:
            _not_logged(axc[0], "attitude", *axc[1:])
        else:
            for i, ax in enumerate(axc):
                if q_ref is not None:
                    ax.plot(t, q_ref[:, i], **{**_REF, "label": "desired $q_d$"})
                if q_est is not None:
                    ax.plot(t, q_est[:, i], **_EST)
                if q is not None:
                    ax.plot(t, q[:, i], **_ACT)
                ax.set_ylabel(f"$q_{i}$")
        axc[0].set_title("C  attitude quaternion", loc="left", fontweight="bold")

        # ---- D: control inputs
        axd = [fig.add_subplot(gs[2, 0])]
        axd.append(fig.add_subplot(gs[3, 0], sharex=axd[0]))
        _panel_controls(axd, t, log)
        axd[0].set_title("D  control inputs", loc="left", fontweight="bold")

        # ---- shared time-axis dressing
        for col in (axb, axc, axd):
            for ax in col[:-1]:
                ax.tick_params(labelbottom=False)
            if col[-1].has_data():
                col[-1].set_xlabel("t (s)")
            for k, ax in enumerate(col):
                if ax.has_data():
                    # the label goes on the error panel only: after the transient its
                    # upper part is usually empty, where the label hides no data
                    _shade(ax, t, metrics_start, label=ax is axb[3])
            if col[0].has_data() and np.nanmax(t) > np.nanmin(t):
                col[0].set_xlim(float(np.nanmin(t)), float(np.nanmax(t)))

        shaded = metrics_start is not None and metrics_start > float(np.nanmin(t))
        _figure_legend(fig, est=est_p is not None or q_est is not None, qd=q_ref is not None,
                       title=bool(title), before=metrics_start if shaded else None)
        _add_title(fig, title)
        _layout(fig, bool(title), legend=True)
        return save_figure(fig, path)


def _figure_legend(fig: Figure, est: bool, qd: bool, title: bool, before: float | None = None) -> None:
    """One legend for the line styles shared by panels B and C (and the path in A)."""
    ref_label = "reference  (desired attitude $q_d$ in C)" if qd else "reference"
    handles = [Line2D([], [], **_ACT), Line2D([], [], **{**_REF, "label": ref_label})]
    if est:
        handles.append(Line2D([], [], **{**_EST, "lw": 1.6, "label": "estimate used by the controller"}))
    if before is not None:
        handles.append(Patch(facecolor=_PRE_SHADE["color"], alpha=2 * _PRE_SHADE["alpha"], edgecolor="none",
                             label=f"before the metrics window (t < {before:g} s)"))
    fig.legend(handles=handles, loc="upper center", ncol=len(handles), frameon=False,
               bbox_to_anchor=(0.5, _TOP_TITLE - 0.012 if title else 0.995), fontsize=9.5)


def _panel_path(ax3, p: np.ndarray, ref: np.ndarray, q: np.ndarray | None) -> None:
    ax3.plot(*ref.T, **{**_REF, "lw": 1.1})
    ax3.plot(*p.T, **_ACT)
    ax3.scatter(*p[0], s=40, marker="o", color="tab:green", depthshade=False, label="start", zorder=5)
    ax3.scatter(*p[-1], s=40, marker="s", color="tab:red", depthshade=False, label="end", zorder=5)
    pts = np.vstack((p, ref))
    _equal_3d(ax3, pts)
    if q is not None and len(p) > 1:
        # the vehicle's front, as in the thesis's Fig. 3.3
        span = float(np.ptp(pts[np.all(np.isfinite(pts), axis=1)], axis=0).max() or 1.0)
        idx = np.linspace(0, len(p) - 1, 16).astype(int)
        ok = np.all(np.isfinite(q[idx]), axis=1)
        idx = idx[ok]
        if idx.size:
            fx = _rotate_ex(q[idx])
            ax3.quiver(*p[idx].T, *fx.T, length=0.09 * span, color="tab:purple",
                       lw=1.0, arrow_length_ratio=0.35, label="front (body x)")
    _style_3d(ax3)
    ax3.legend(loc="upper left", fontsize=8)


def _panel_controls(axd: list[Axes], t: np.ndarray, log: Mapping[str, np.ndarray]) -> None:
    thrust = _col(log, "thrust")
    tau = _group(log, "tau_", _AXES)
    motors = sorted((k for k in log if k.startswith("u_") and k[2:].isdigit()), key=lambda k: int(k[2:]))
    top, bottom = axd
    if thrust is None and tau is None and not motors:
        _not_logged(top, "control inputs", bottom)
        return

    if thrust is not None:
        top.plot(t, thrust, color="tab:blue", label="total thrust $f$")
        top.set_ylabel("total thrust (N)")
    elif motors:
        _plot_motors(top, t, log, motors)
    else:
        _not_logged(top, "thrust")

    if tau is not None:
        for i, (name, c) in enumerate(zip(_AXES, ("tab:red", "tab:green", "tab:blue"))):
            bottom.plot(t, tau[:, i], color=c, lw=1.1, label=f"$\\tau_{name}$")
        bottom.set_ylabel("torque (N m)")
        _legend_top(bottom)
    elif motors and thrust is not None:
        _plot_motors(bottom, t, log, motors)
    else:
        _not_logged(bottom, "torques")


def _plot_motors(ax: Axes, t: np.ndarray, log: Mapping[str, np.ndarray], motors: list[str]) -> None:
    for k in motors:
        ax.plot(t, _col(log, k), lw=1.0, label=f"$u_{{{k[2:]}}}$")
    ax.set_ylabel("motor cmd (0..1)")
    ax.set_ylim(-0.02, 1.02)
    if len(motors) <= 4:
        _legend_top(ax, ncol=len(motors))
    else:  # hexa/octo: one row inside, near the bottom (commands rarely sit near 0)
        ax.legend(loc="lower center", ncol=len(motors), fontsize=7.5, handlelength=1.2, columnspacing=0.8)


# --------------------------------------------------------------------------- plot_comparison


def plot_comparison(
    logs: dict[str, dict[str, np.ndarray]],
    path: str | pathlib.Path,
    title: str = "",
    metrics_start: float | None = None,
) -> pathlib.Path:
    """Overlay several runs (e.g. feed-forward on vs off), one colour per run label.

    Left: 3-D paths of every run (solid) over the reference of the first run (dashed).
    Right: position-error norm vs time; the legend gives each run's RMS error (over the
    metrics window if ``metrics_start`` is given, whose earlier part is shaded).
    Figure 14 x 6.5 in at 110 dpi. Returns the path written.
    """
    if not logs:
        raise ValueError("plot_comparison: no runs given")
    runs = {label: _check(log, name=f"run {label!r}") for label, log in logs.items()}
    colours = [f"C{i}" for i in range(10)]

    with rc_context(_RC):
        fig = Figure(figsize=CMP_FIGSIZE, dpi=DPI)
        gs = fig.add_gridspec(1, 2, width_ratios=(1.0, 1.25))
        ax3 = fig.add_subplot(gs[0, 0], projection="3d")
        axe = fig.add_subplot(gs[0, 1])

        first_ref = next(iter(runs.values()))[2]
        ax3.plot(*first_ref.T, **{**_REF, "lw": 1.1})
        all_pts = [first_ref]
        t_lo, t_hi = np.inf, -np.inf
        for k, (label, (t, p, ref)) in enumerate(runs.items()):
            c = colours[k % len(colours)]
            ax3.plot(*p.T, color=c, lw=1.4, label=label)
            ax3.scatter(*p[0], s=30, marker="o", color=c, edgecolor="k", linewidth=0.5, depthshade=False,
                        label="start" if k == len(runs) - 1 else None)
            all_pts.append(p)
            err = _error_norm(logs[label], p, ref)
            rms = _rms(err[_metrics_mask(t, metrics_start)])
            axe.plot(t, err, color=c, lw=1.4, label=f"{label}  (RMS {rms:.3f} m)")
            t_lo, t_hi = min(t_lo, float(np.nanmin(t))), max(t_hi, float(np.nanmax(t)))
        _equal_3d(ax3, np.vstack(all_pts))
        _style_3d(ax3)
        ax3.legend(loc="upper left", fontsize=8)
        ax3.set_title("3-D path", loc="left", fontweight="bold")

        if t_hi > t_lo:
            axe.set_xlim(t_lo, t_hi)
        axe.set_ylim(bottom=0)
        _shade(axe, np.array([t_lo, t_hi]), metrics_start, label=True)
        axe.set_xlabel("t (s)")
        axe.set_ylabel("position error \u2016p \u2212 p$_{ref}$\u2016 (m)")
        axe.set_title("position-error norm", loc="left", fontweight="bold")
        if len(runs) <= 3:
            _legend_top(axe, ncol=len(runs))
        else:
            axe.legend(loc="best")

        _add_title(fig, title)
        _layout(fig, bool(title))
        return save_figure(fig, path)


def _euler_zyx_deg(q: np.ndarray) -> np.ndarray:
    """companion.quat.euler_zyx (3.51) of each row, degrees; columns roll, pitch, yaw.

    A call per row, not a numpy copy of the formula: one implementation to trust, and on a
    10 000-sample flight it costs about 15 ms beside the figure's second or so."""
    return np.degrees(np.array([euler_zyx(row) for row in q.tolist()]).reshape(-1, 3))


def _sign_continuous(q: np.ndarray) -> np.ndarray:
    """Flip samples so consecutive quaternions never jump to the other cover (q ~ -q)."""
    flips = np.sum(q[1:] * q[:-1], axis=1) < 0.0
    sign = np.concatenate(([1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)))
    return q * sign[:, None]


def plot_euler_view(log: Mapping[str, np.ndarray], path: str | pathlib.Path, title: str = "") -> pathlib.Path:
    """Euler angles (3.51) next to the quaternion they come from, as in Figs. 3.6 and 4.16:
    the angles jump by 360 deg at +/-180 deg and misbehave near 90 deg of pitch (gimbal lock),
    while the quaternion components stay continuous."""
    t = _check(log)[0]
    q = _group(log, "q_", _QCOMP)
    if q is None:
        raise KeyError("plot_euler_view needs q_w, q_x, q_y, q_z")
    ref_q = _group(log, "ref_q_", _QCOMP)
    if ref_q is not None:
        ref_q = _sign_continuous(ref_q)
    q = _align_hemisphere(q, ref_q) if ref_q is not None else _sign_continuous(q)
    euler = _euler_zyx_deg(q)
    ref_euler = _euler_zyx_deg(ref_q) if ref_q is not None else None
    with rc_context(_RC):
        fig = Figure(figsize=CMP_FIGSIZE)
        grid = fig.add_gridspec(4, 2)
        for i, name in enumerate(("roll \u03c6", "pitch \u03b8", "yaw \u03c8")):
            ax = fig.add_subplot(grid[i, 0])
            ax.plot(t, euler[:, i], **_ACT)
            if ref_euler is not None:
                ax.plot(t, ref_euler[:, i], **_REF)
            ax.set_ylabel(f"{name} (deg)")
            ax.set_ylim(-195, 195)
            ax.set_yticks((-180, -90, 0, 90, 180))
            if i == 0:
                ax.set_title("Euler angles (3.51), Z-Y-X", loc="left", fontweight="bold")
                _legend_top(ax, ncol=2)
        ax.set_xlabel("t (s)")
        for i, c in enumerate(_QCOMP):
            ax = fig.add_subplot(grid[i, 1])
            ax.plot(t, q[:, i], **_ACT)
            if ref_q is not None:
                ax.plot(t, ref_q[:, i], **_REF)
            ax.set_ylabel(f"q$_{i}$")
            ax.set_ylim(-1.1, 1.1)
            if i == 0:
                ax.set_title("attitude quaternion (continuous)", loc="left", fontweight="bold")
        ax.set_xlabel("t (s)")
        _add_title(fig, title)
        _layout(fig, bool(title))
        return save_figure(fig, path)


def plot_mission(truth: Mapping[str, np.ndarray], waypoints, path: str | pathlib.Path, title: str = "") -> pathlib.Path:
    """A flown mission from ground truth: 3-D path with the waypoints, position and motors vs time."""
    t = truth["t"]
    p = np.column_stack((truth["p_x"], truth["p_y"], truth["p_z"]))
    wp = np.array(waypoints, dtype=float).reshape(-1, 3)
    with rc_context(_RC):
        fig = Figure(figsize=CMP_FIGSIZE)
        grid = fig.add_gridspec(3, 2)
        ax = fig.add_subplot(grid[:, 0], projection="3d")
        ax.plot(p[:, 0], p[:, 1], p[:, 2], **_ACT)
        if wp.size:
            ax.scatter(wp[:, 0], wp[:, 1], wp[:, 2], color="tab:red", s=40, label="waypoints", depthshade=False)
            for i, w in enumerate(wp):
                ax.text(w[0], w[1], w[2] + 0.15, str(i + 1), color="tab:red")
        ax.set_xlabel("x, north (m)")
        ax.set_ylabel("y, west (m)")
        ax.set_zlabel("z, up (m)")
        ax.set_title("path (ground truth)", loc="left", fontweight="bold")
        ax.legend(loc="upper left")
        _equal_3d(ax, np.vstack((p, wp)) if wp.size else p)
        for i, axis in enumerate(_AXES):
            a = fig.add_subplot(grid[i, 1])
            a.plot(t, p[:, i], **_ACT)
            a.set_ylabel(f"{axis} (m)")
            if i == 0:
                a.set_title("position vs time", loc="left", fontweight="bold")
        a.set_xlabel("t (s)")
        _add_title(fig, title)
        _layout(fig, bool(title))
        return save_figure(fig, path)
