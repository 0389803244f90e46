"""Has the vehicle been thrown (or dropped)?  The THROW mode's safety gate on its motors, from the
accelerometer alone (the specific force: ~g held, ~0 in free fall).

    detector = LaunchDetector(params)          # TH_* of companion/control/toss.py and PARAMS below
    detector.start(t)                          # armed in THROW, waiting in the hand
    if detector.update(t, dt, accel): ...      # True from the tick the motors may start

The motors may start after either
  - a throw: a push (gamma_mu of (4.55) above 0.5: TH_ALPHA_MU = 2 g felt long enough) and, within
    TH_REL_WIN of the push's last instant above TH_ALPHA_MU, a free fall (|a| < TH_ALPHA_A, the
    gamma_a < 0.5 of (4.47)) that lasts TH_REL_TIME: the vehicle has left the hand; or
  - a drop: a free fall lasting sqrt(2 TH_DROP_H / g), the time to fall TH_DROP_H from rest.
And never for what a hand does with a vehicle it keeps:
  - carried at walking pace: the specific force stays near g (a bob of ~0.3 g), no push, no free fall;
  - set down on a table, let go a few cm above it: a free fall of ~0.1 s, shorter than the drop's;
  - dropped from below TH_DROP_H: it lands before the drop time;
  - shaken (peaks of 3 g): pushes, but the free-fall dips between them last a few hundredths of a
    second (at 3 Hz, 0.03 s), far below TH_REL_TIME.
A push not followed by a release within TH_REL_WIN is forgotten (the (4.55) integral starts over),
so a shake long ago does not arm a later set-down.  Pure: no I/O, no clock.
"""

from __future__ import annotations

from math import sqrt

from companion.control.toss import G, PushGate
from companion.params import Param

PARAMS = [
    Param("TH_REL_TIME", 0.1, "s", "throw detector: how long a free fall after a push must last to count as a "
          "release (the motors start then)", min=0.0, max=2.0),
    Param("TH_REL_WIN", 0.5, "s", "throw detector: the release must begin this soon after the push", min=0.0,
          max=5.0),
    Param("TH_DROP_H", 0.5, "m", "throw detector: a free fall without a push starts the motors once it means a "
          "drop from higher than this (sqrt(2 h / g) of falling)", min=0.05, max=50.0),
]


class LaunchDetector:
    def __init__(self, params):
        self.params = params
        self.start(0.0)

    def start(self, t: float) -> None:
        p = self.params
        self.push = PushGate(p["TH_ALPHA_MU"], p["TH_BETA_MU"], p["TH_ZETA_MU"])
        self.pushed_at: float | None = None  # gamma_mu first above 0.5 in this episode
        self.last_hard: float | None = None  # last instant with |a| > TH_ALPHA_MU
        self.falling_since: float | None = None  # the free fall now under way, if any
        self.launched_at: float | None = None
        self.kind = ""  # "throw" or "drop"
        self.fall_started: float | None = None  # onset of the free fall that launched

    @property
    def gamma_mu(self) -> float:
        return self.push.value

    def update(self, t: float, dt: float, accel) -> bool:
        if self.launched_at is not None:
            return True
        p = self.params
        a = sqrt(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2])
        if self.push.update(a, dt) > 0.5 and self.pushed_at is None:
            self.pushed_at = t
        if a > p["TH_ALPHA_MU"] or (self.last_hard is None and self.pushed_at is not None):
            self.last_hard = t  # (gamma_mu also grows just below the threshold: the push's end then)
        if a < p["TH_ALPHA_A"]:
            if self.falling_since is None:
                self.falling_since = t
        else:
            self.falling_since = None
        window = p["TH_REL_WIN"]
        if self.pushed_at is not None and self.falling_since is None and t - self.last_hard > window:
            self.push.integral, self.pushed_at = 0.0, None  # a push with no release: forgotten
        if self.falling_since is None:
            return False
        fall = t - self.falling_since
        if self.pushed_at is not None and self.falling_since - self.last_hard <= window \
                and fall >= p["TH_REL_TIME"]:
            return self._launch(t, "throw")
        if fall >= sqrt(2.0 * p["TH_DROP_H"] / G):
            return self._launch(t, "drop")
        return False

    def _launch(self, t: float, kind: str) -> bool:
        self.launched_at, self.kind, self.fall_started = t, kind, self.falling_since
        return True
