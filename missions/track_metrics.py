"""Metrics of the tracking chapter (docs/TRACKING.md) from a flight log (missions/runner.py).

    estimate_error(log)   the target filter's estimate against the simulator's truth
    target_line(m)        it in one line (`quatstack run`'s summary)

The in-process runner logs, for a vehicle whose target filter tracked a simulated ground target,
per control tick: the truth (`tgt_true_x`, `_y`, `_vx`, `_vy`), the filter's estimate at that
tick (`tgt_est_x`, `_y`, `_vx`, `_vy`; companion/target_estimate.py `predict`), its `tgt_age`
(s since the last report it took in) and `tgt_sigma` (m), and the raw alternative: the last report
carried forward with its own velocity (`tgt_raw_x`, `_y`, Contact.position_at). NaN where there
is no estimate. Errors are horizontal (the target drives on the ground).
"""

from __future__ import annotations

import numpy as np

SETTLE = 1.0  # s after the first estimate before the errors count (the filter's start-up)
GAP = 0.3  # s: an estimate older than this (three report periods at 10 Hz) is coasting through a dropout


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values ** 2))) if values.size else float("nan")


def _max(values: np.ndarray) -> float:
    return float(np.max(values)) if values.size else float("nan")


def estimate_error(log: dict, settle: float = SETTLE, gap: float = GAP) -> dict:
    """rms, max (m): horizontal estimate error from `settle` s after the first estimate on;
    dropout_max (m): the largest while coasting (age > gap s; NaN if it never did), coasting (s);
    v_rms (m/s): velocity error; raw_rms (m): the last report carried forward instead;
    sigma_rms (m): the filter's own spread (RMS of sigma_p). {"estimated": False} without estimates."""
    if "tgt_est_x" not in log:
        return {"estimated": False}
    t = log["t"]
    have = np.isfinite(log["tgt_est_x"]) & np.isfinite(log["tgt_true_x"])
    if not have.any():
        return {"estimated": False}
    window = have & (t >= t[have][0] + settle - 1e-9)
    error = np.hypot(log["tgt_est_x"] - log["tgt_true_x"], log["tgt_est_y"] - log["tgt_true_y"])[window]
    v_error = np.hypot(log["tgt_est_vx"] - log["tgt_true_vx"], log["tgt_est_vy"] - log["tgt_true_vy"])[window]
    raw = np.hypot(log["tgt_raw_x"] - log["tgt_true_x"], log["tgt_raw_y"] - log["tgt_true_y"])[window]
    coasting = log["tgt_age"][window] > gap
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    return {"estimated": True, "rms": _rms(error), "max": _max(error), "dropout_max": _max(error[coasting]),
            "coasting": float(np.count_nonzero(coasting) * dt), "v_rms": _rms(v_error),
            "raw_rms": _rms(raw[np.isfinite(raw)]), "sigma_rms": _rms(log["tgt_sigma"][window])}


def target_line(m: dict) -> str:
    """estimate_error's figures as `quatstack run` prints them."""
    coasting = (f", coasting {m['coasting']:.1f} s (max {m['dropout_max']:.3f} m)" if m["coasting"] > 0.0
                else "")
    return (f"target filter vs truth: RMS {m['rms']:.3f} m (last report carried forward: {m['raw_rms']:.3f} m), "
            f"max {m['max']:.3f} m{coasting}, velocity RMS {m['v_rms']:.3f} m/s")
