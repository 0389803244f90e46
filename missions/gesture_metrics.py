"""Figures of a gesture flight read from its log (missions/runner.py COLUMNS): loops flown,
altitude lost, heading jumps.  Attitude arrays are N x 4 quaternions (w, x, y, z), body -> inertial,
thesis frame (z up).

count_loops: full turns of the body x axis about the pitch axis, from the attitude alone.  The
pitch axis is the body y axis as it points at each sample; the body x axis is measured in the
plane normal to it, against the horizontal forward direction f = y_B x z_up, as the angle
atan2(x_B . z_up, x_B . f), unwrapped.  A turn counts once the angle has gone LOOP_TOLERANCE
short of a whole 360 deg from where it started (the controller may end a loop a few degrees
late; a climb to 200 deg and back is no loop).  Samples where y_B is near vertical (rolled on
its side) give no pitch angle and are skipped.
"""

from __future__ import annotations

import math

import numpy as np

LOOP_TOLERANCE = math.radians(20.0)  # rad short of 2 pi k that still counts as k turns
_SIDEWAYS = 0.2  # |y_B x z_up| below this: the pitch angle is not defined


def _axes(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body x and y axes in the inertial frame, N x 3 each."""
    w, x, y, z = (q[:, i] for i in range(4))
    bx = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=1)
    by = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], axis=1)
    return bx, by


def pitch_angles(q) -> np.ndarray:
    """The unwrapped angle of the body x axis about the pitch axis (rad, positive nose up),
    one per sample where it is defined."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4:
        raise ValueError(f"expected an N x 4 array of quaternions, got shape {q.shape}")
    q = q[np.all(np.isfinite(q), axis=1)]
    if len(q) == 0:
        return np.zeros(0)
    bx, by = _axes(q)
    f = np.stack([by[:, 1], -by[:, 0], np.zeros(len(q))], axis=1)  # y_B x z_up
    n = np.linalg.norm(f, axis=1)
    ok = n > _SIDEWAYS
    f = f[ok] / n[ok, None]
    angle = np.arctan2(bx[ok, 2], np.sum(bx[ok] * f, axis=1))
    return np.unwrap(angle)


def count_loops(q) -> int:
    """Whole turns of the body x axis about the pitch axis (either way) over the samples."""
    angle = pitch_angles(q)
    if angle.size == 0:
        return 0
    reach = float(np.max(np.abs(angle - angle[0])))
    return int((reach + LOOP_TOLERANCE) // (2.0 * math.pi))


def altitude_loss(log, start: float, end: float) -> float:
    """How far (m) the vehicle went below its height at `start` between `start` and `end` (>= 0)."""
    t, z = np.asarray(log["t"]), np.asarray(log["p_z"])
    window = (t >= start) & (t <= end)
    if not window.any():
        raise ValueError(f"no samples between t = {start} and {end} s")
    z0 = z[np.argmax(window)]
    return float(max(0.0, z0 - np.min(z[window])))


def headings(q) -> np.ndarray:
    """The unwrapped heading (rad) of the body x axis projected on the ground (the yaw of (3.51))."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = (q[:, i] for i in range(4))
    return np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def heading_jumps(q) -> float:
    """The largest step (rad) of the unwrapped heading between successive samples: a few
    milliradians for a smooth turn, near pi where the heading reference jumped."""
    h = headings(q)
    return float(np.max(np.abs(np.diff(h)))) if h.size > 1 else 0.0
