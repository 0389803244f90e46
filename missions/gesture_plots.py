"""Figures of a GESTURE flight in the thesis's style (Figs. 4.7-4.15), from a runner log (the mode's
telemetry columns tm_GST_*, missions/runner.py) and the law's parameters. Headless (Figure +
FigureCanvasAgg, as missions/plots.py).

    angle_figure(log, "roll", limits) -> Figure     arm angle, reference, vehicle; +-max, +-lim
    yaw_figure(log) -> Figure                       the heading in Euler angles (jumps) and q_3 (none)
    lock_figure(log) -> Figure                      the lock state over the arm's pitch and the reference
    emg_figure(log, b) -> Figure                    sigma_EMG against b, and the trigger f3
    loops_figure(log, b_theta) -> Figure            the sequence (f_G1 regions), its state and rho,
                                                    the loops asked and flown, the attitude quaternion
    (written with missions/plots.py save_figure)
"""

from __future__ import annotations


import numpy as np
from matplotlib.figure import Figure

from companion.gesture import SEQ_WORDS


def _vehicle_euler(log) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    w, x, y, z = (log[k] for k in ("q_w", "q_x", "q_y", "q_z"))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.degrees(roll), np.degrees(pitch), np.degrees(yaw)


def angle_figure(log, axis: str, a_max: float, a_lim: float) -> Figure:
    """Fig. 4.7/4.12 (roll) or 4.8/4.13 (pitch): the arm angle, the reference it gives and the
    vehicle's angle, deg, with the saturation +-a_max and the cut-off +-a_lim (deg)."""
    key = {"roll": "PH", "pitch": "TH"}[axis]
    roll, pitch, _ = _vehicle_euler(log)
    t = log["t"]
    fig = Figure(figsize=(9, 3.6))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, log[f"tm_GST_{key}M"], color="0.6", lw=1.0, label=f"arm {axis} (band)")
    ax.plot(t, log[f"tm_GST_{key}R"], color="C3", lw=1.4, label=f"reference {axis}")
    ax.plot(t, roll if axis == "roll" else pitch, color="C0", lw=1.0, label=f"vehicle {axis}")
    for level, style, words in ((a_max, "--", "max"), (a_lim, ":", "lim")):
        for sign in (1, -1):
            ax.axhline(sign * level, color="k", ls=style, lw=0.8,
                       label=f"$\\pm${words} ({level:g} deg)" if sign > 0 else None)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"{axis} (deg)")
    ax.set_ylim(-max(90.0, a_lim + 10), max(90.0, a_lim + 10))
    ax.legend(loc="upper right", fontsize=7, ncol=3)
    ax.set_title(f"{axis}: arm angle, shaped reference (4.18)-(4.19), vehicle")
    fig.tight_layout()
    return fig


def yaw_figure(log) -> Figure:
    """Fig. 4.11D / 4.14: through full turns the Euler heading jumps at +-180 deg, q_3 does not."""
    _, _, yaw = _vehicle_euler(log)
    t = log["t"]
    fig = Figure(figsize=(9, 5))
    top, bottom = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2, sharex=None)
    psi_r = log["tm_GST_PSR"]
    top.plot(t, (psi_r + 180.0) % 360.0 - 180.0, color="C3", lw=1.2, label="reference psi (Euler, wrapped)")
    top.plot(t, yaw, color="C0", lw=0.9, label="vehicle psi (Euler)")
    top.set_ylabel("psi (deg)")
    top.legend(loc="upper left", fontsize=7)
    top.set_title("heading: Euler angles jump at +-180 deg, the quaternion does not")
    ref_q3 = log["ref_q_z"]
    q3 = np.where(np.sign(log["q_w"] * log["ref_q_w"] + log["q_z"] * ref_q3) < 0, -log["q_z"], log["q_z"])
    bottom.plot(t, ref_q3, color="C3", lw=1.2, label="q_d3")
    bottom.plot(t, q3, color="C0", lw=0.9, label="q_3 (vehicle, sign of q_d)")
    bottom.set_ylabel("q_3")
    bottom.set_xlabel("t (s)")
    bottom.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    return fig


def lock_figure(log) -> Figure:
    """The lock l(t) (4.17) over the arm's pitch and the reference it gates (4.18)."""
    t = log["t"]
    fig = Figure(figsize=(9, 3.6))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, log["tm_GST_THM"], color="0.6", lw=1.0, label="arm pitch (deg)")
    ax.plot(t, log["tm_GST_THR"], color="C3", lw=1.2, label="reference pitch (deg)")
    twin = ax.twinx()
    twin.step(t, 1 - log["tm_GST_LOCK"], where="post", color="C2", lw=1.4, label="l (1: unlocked)")
    twin.set_ylim(-0.1, 1.4)
    twin.set_ylabel("state")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("deg")
    handles = ax.get_legend_handles_labels()
    more = twin.get_legend_handles_labels()
    ax.legend(handles[0] + more[0], handles[1] + more[1], loc="upper right", fontsize=7, ncol=2)
    ax.set_title("lock (4.17): locked until a double tap, again on pose 6 or a silent band")
    fig.tight_layout()
    return fig


def emg_figure(log, b: float) -> Figure:
    """The custom pose (4.8)-(4.11): sigma_EMG against b, and the trigger f3 > 0."""
    t = log["t"]
    fig = Figure(figsize=(9, 3.6))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, log["tm_GST_EMG"], color="C0", lw=1.0, label="sigma_EMG = sum |EMG_i| (4.8)")
    ax.axhline(b, color="k", ls="--", lw=0.8, label=f"b = {b:g} (4.9)")
    twin = ax.twinx()
    twin.step(t, log["tm_GST_GRIP"], where="post", color="C3", lw=1.4, label="f_3 > 0 (4.11): neutral captured")
    twin.set_ylim(-0.1, 1.4)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("sigma_EMG")
    handles, more = ax.get_legend_handles_labels(), twin.get_legend_handles_labels()
    ax.legend(handles[0] + more[0], handles[1] + more[1], loc="upper right", fontsize=7)
    ax.set_title("EMG custom pose: a firm grip re-captures the neutral pose q_M0")
    fig.tight_layout()
    return fig


def loops_figure(log, b_theta: float) -> Figure:
    """Fig. 4.6 / 4.15: the loop sequences (the elevation -theta_M against +-b_thetaM, f_G1 (4.12)),
    the classifier's state and rho, the loops asked and flown, and the attitude quaternion."""
    t = log["t"]
    fig = Figure(figsize=(9, 7.5))
    arm, seq, quat = (fig.add_subplot(3, 1, i) for i in (1, 2, 3))
    arm.plot(t, -log["tm_GST_THM"], color="C0", lw=1.0, label="elevation -theta_M (deg; up = hand raised)")
    for sign in (1, -1):
        arm.axhline(sign * b_theta, color="k", ls="--", lw=0.8, label="+-b_thetaM" if sign > 0 else None)
    arm.set_ylabel("deg")
    arm.legend(loc="upper right", fontsize=7)
    arm.set_title("loop sequences: double tap, then down-up-down (3), up-down-up (2), nothing (1)")
    seq.step(t, log["tm_GST_SEQ"], where="post", color="C1", lw=1.2, label="sequence state")
    seq.step(t, log["tm_GST_LOOPS"], where="post", color="C3", lw=1.2, label="loops asked")
    seq.step(t, log["tm_GST_DONE"], where="post", color="C2", lw=1.2, label="loops flown (total)")
    seq.step(t, log["tm_GST_RHO"], where="post", color="C4", lw=0.9, label="rho (Table 4.1)")
    seq.set_yticks(range(-2, 7))
    seq.legend(loc="upper left", fontsize=7, ncol=2)
    seq.set_ylabel(" / ".join(f"{i} {w.split(' ')[0]}" for i, w in enumerate(SEQ_WORDS)), fontsize=6)
    q = np.stack([log[k] for k in ("q_w", "q_x", "q_y", "q_z")], axis=1)
    steps = np.sign(np.sum(q[1:] * q[:-1], axis=1))  # keep q continuous sample to sample (double cover)
    q[1:] *= np.cumprod(np.where(steps == 0, 1.0, steps))[:, None]
    for i, name in enumerate(("q_0", "q_1", "q_2", "q_3")):
        quat.plot(t, q[:, i], lw=0.9, label=name)
    quat.set_ylabel("vehicle q")
    quat.set_xlabel("t (s)")
    quat.legend(loc="upper left", fontsize=7, ncol=4)
    fig.tight_layout()
    return fig



