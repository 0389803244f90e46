"""Flight metrics from a log (dict of numpy columns, see missions/runner.py COLUMNS).

Attitude error: the angle between q and the desired attitude q_d. Settling time: from the window
start until the position error stays below SETTLE_TOLERANCE. Control effort: RMS thrust and RMS
torque norm the controller asked for (the mixer may deliver less: time_saturated_s).
crashed: the state went non-finite, or after lifting off the vehicle touched the ground
upside-down-ish (tilt > 60 deg) or faster than CRASH_SPEED; diverged: position error
above DIVERGED_ERROR at the end of the window.
Ticks without a reference (motors off: disarmed, or a mode such as THROW waiting; the runner
logs NaN there) are left out of every figure but `crashed`, which looks at the whole flight.
Estimate error (est_*): the state the controller was given (columns est_*) against ground truth
over the same window: RMS and max position error (m), RMS velocity error (m/s), RMS and max
attitude error (deg, the angle of q_est* (x) q).  Zero when the controller flies on truth.
"""

from __future__ import annotations

import math

import numpy as np

SETTLE_TOLERANCE = 0.05  # m: "settled" once the position error stays below this
CRASH_SPEED = 3.0  # m/s at touchdown
CRASH_TILT = math.radians(60.0)
DIVERGED_ERROR = 5.0  # m


def tilt_angles(log) -> np.ndarray:
    cz = 1.0 - 2.0 * (log["q_x"] ** 2 + log["q_y"] ** 2)
    return np.arccos(np.clip(cz, -1.0, 1.0))


def attitude_errors(log) -> np.ndarray:
    """Angle between the attitude and the desired attitude q_d, rad (sign-blind: q ~ -q)."""
    d = np.abs(log["q_w"] * log["ref_q_w"] + log["q_x"] * log["ref_q_x"]
               + log["q_y"] * log["ref_q_y"] + log["q_z"] * log["ref_q_z"])
    return 2.0 * np.arccos(np.clip(d, -1.0, 1.0))


def estimate_errors(log) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position (m), velocity (m/s) and attitude (rad, sign-blind) error of the estimate vs truth."""
    dp = np.sqrt(sum((log[f"est_p_{a}"] - log[f"p_{a}"]) ** 2 for a in "xyz"))
    dv = np.sqrt(sum((log[f"est_v_{a}"] - log[f"v_{a}"]) ** 2 for a in "xyz"))
    d = np.abs(sum(log[f"est_q_{c}"] * log[f"q_{c}"] for c in "wxyz"))
    return dp, dv, 2.0 * np.arccos(np.clip(d, -1.0, 1.0))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x ** 2))) if x.size else float("nan")


def settling_time(t: np.ndarray, err: np.ndarray, tolerance: float = SETTLE_TOLERANCE) -> float | None:
    """Time from t[0] after which err stays below tolerance to the end; None if it never does."""
    outside = np.nonzero(~(err < tolerance))[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    return None if last == err.size - 1 else float(t[last + 1] - t[0])


def flight_metrics(log: dict, start: float, end: float, events=()) -> dict:
    tilt = tilt_angles(log)
    speed = np.sqrt(log["v_x"] ** 2 + log["v_y"] ** 2 + log["v_z"] ** 2)
    contact = log["in_contact"] > 0.5
    airborne_once = np.cumsum(~contact) > 0
    bad_contact = contact & airborne_once & ((tilt > CRASH_TILT) | (speed > CRASH_SPEED))
    max_tilt = float(np.degrees(np.max(tilt)))
    # ticks with the motors off (no reference: disarmed, or a mode waiting) have no tracking error
    has_ref = np.isfinite(log["ref_p_x"])
    finite = bool(np.all(np.isfinite(log["err"][has_ref]))
                  and all(np.all(np.isfinite(log[c])) for c in ("p_x", "p_y", "p_z")))
    if not has_ref.all():
        log = {k: v[has_ref] for k, v in log.items()}
        tilt = tilt[has_ref]
    t = log["t"]
    window = (t >= start - 1e-9) & (t <= end + 1e-9)
    err = log["err"]
    w_err = err[window] if window.any() else err
    rms = float(np.sqrt(np.mean(w_err ** 2))) if w_err.size else float("nan")
    att = attitude_errors(log)
    w_att = att[window] if window.any() else att
    torque = np.sqrt(log["tau_x"] ** 2 + log["tau_y"] ** 2 + log["tau_z"] ** 2)
    w_t = t[window] if window.any() else t
    metrics = {
        "window": [float(start), float(end)],
        "rms_position_error": rms,
        "max_position_error": float(np.max(w_err)) if w_err.size else float("nan"),
        "final_position_error": float(err[-1]) if err.size else float("nan"),
        "rms_attitude_error_deg": float(np.degrees(np.sqrt(np.mean(w_att ** 2)))) if w_att.size else float("nan"),
        "max_attitude_error_deg": float(np.degrees(np.max(w_att))) if w_att.size else float("nan"),
        "settling_time_s": settling_time(w_t, w_err) if finite else None,
        "max_tilt_deg": max_tilt,
        "max_tilt_in_window_deg": float(np.degrees(np.max(tilt[window]))) if window.any() else float("nan"),
        "rms_thrust_n": float(np.sqrt(np.mean(log["thrust"][window] ** 2))) if window.any() else float("nan"),
        "rms_torque_nm": float(np.sqrt(np.mean(torque[window] ** 2))) if window.any() else float("nan"),
        "time_saturated_s": float(np.sum(log["saturated"][window]) * (t[1] - t[0])) if t.size > 1 else 0.0,
        "crashed": (not finite) or bool(bad_contact.any()),
        "diverged": (not finite) or bool(w_err.size and w_err[-1] > DIVERGED_ERROR),
        "touchdowns": sum(1 for _, e in events if e == "touchdown"),
        "liftoffs": sum(1 for _, e in events if e == "liftoff"),
    }
    if "est_p_x" in log:
        dp, dv, dq = (x[window] if window.any() else x for x in estimate_errors(log))
        metrics.update({
            "est_rms_position_error": _rms(dp),
            "est_max_position_error": float(np.max(dp)) if dp.size else float("nan"),
            "est_rms_velocity_error": _rms(dv),
            "est_rms_attitude_error_deg": float(np.degrees(_rms(dq))),
            "est_max_attitude_error_deg": float(np.degrees(np.max(dq))) if dq.size else float("nan"),
        })
    return metrics
