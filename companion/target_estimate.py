"""The ground target as a drone knows it: a Kalman filter over the reports it hears (pure: no clock).

    tracker = TargetTracker(params)               # TGT_* read live from a ParamStore-like mapping
    estimate = tracker.update(t, ctx.contacts)    # each planner tick: new reports in, predicted to t
    estimate.p, estimate.v, estimate.age, estimate.sigma_p   # None: no target, or lost (TGT_TOUT)
    tracker.predict(t)                            # the same from the reports taken in so far (logs)

The target is a MAVLink system the vehicle hears (companion/contacts.py): GLOBAL_POSITION_INT of a
ground vehicle, or FOLLOW_TARGET of a ground station's follow-me. Its reports are noisy (motion
capture's ±0.5 m of §5.1.4, docs/thesis.md S8) and may stop for a while; the tracking modes need a
smooth position and the target's velocity ṗ_G, which no report is trusted for: the filter
measures positions only and estimates the velocity (and, in the constant-acceleration model, the
acceleration) itself. Built on filterpy's KalmanFilter; the three axes are independent and share
one model, so the state is [p (3), v (3)] or [p, v, a (9)] with matrices kron(axis model, I3).

Process noise: in the constant-velocity model (TGT_MODEL 0) the acceleration is white, constant
over a report interval, with standard deviation TGT_ACC_SD; in the constant-acceleration model (1)
the acceleration starts with that spread and then changes with a white jerk of TGT_JERK_SD. The
first report sets the position (variance TGT_POS_SD²); the velocity starts uninformed, so the
second report sets it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.params import Param

Vec3 = tuple[float, float, float]

MAV_TYPE_GROUND_ROVER = 10  # HEARTBEAT type of a ground vehicle
UNINFORMED_VARIANCE = 1.0e4  # (m/s)^2: a prior so wide that the first reports decide the velocity

PARAMS = [
    Param("TGT_SYSID", 0, "", "system id of the tracked target; 0 = the sender of FOLLOW_TARGET if one is "
          "heard, else the lowest ground vehicle (HEARTBEAT type 10)", min=0, max=255, integer=True),
    Param("TGT_MODEL", 0, "", "target filter motion model: 0 constant velocity, 1 constant acceleration",
          min=0, max=1, integer=True),
    Param("TGT_ACC_SD", 1.0, "m/s^2", "target filter: standard deviation of the target's acceleration "
          "(constant velocity: the process noise; constant acceleration: its initial spread)", min=0.001),
    Param("TGT_JERK_SD", 1.0, "m/s^3", "target filter, constant acceleration model: standard deviation of "
          "the jerk that changes the acceleration", min=0.001),
    Param("TGT_POS_SD", 0.29, "m", "target filter: standard deviation of a reported position "
          "(0.29 = a uniform ±0.5 m, §5.1.4)", min=0.001, thesis="§5.1.4"),
    Param("TGT_TOUT", 2.0, "s", "target filter: coast on the prediction this long after the last report, "
          "then the target is lost (no estimate until it reports again)", min=0.0),
]


@dataclass(frozen=True, slots=True)
class TargetEstimate:
    sysid: int
    p: Vec3  # m, thesis frame, filtered, predicted to the asked time
    v: Vec3  # m/s
    age: float  # s since the last report used
    sigma_p: float  # m, sqrt of the largest horizontal position variance


def axis_model(order: int, dt: float, acc_sd: float, jerk_sd: float) -> tuple[np.ndarray, np.ndarray]:
    """One axis's transition F and process noise Q over dt: order 2 = [p, v], 3 = [p, v, a]."""
    if order == 2:
        f = np.array([[1.0, dt], [0.0, 1.0]])
        g = np.array([[0.5 * dt * dt], [dt]])  # a constant acceleration over the interval
        return f, g @ g.T * acc_sd ** 2
    f = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    g = np.array([[dt ** 3 / 6.0], [0.5 * dt * dt], [dt]])  # a constant jerk over the interval
    return f, g @ g.T * jerk_sd ** 2


def chosen_sysid(wanted: int, contacts) -> int | None:
    """The target's system id: `wanted`, or (0) a FOLLOW_TARGET sender, else the lowest ground vehicle."""
    if wanted:
        return wanted
    located = [c for c in contacts.known.values() if c.p is not None]
    for group in ([c for c in located if c.follow], [c for c in located if c.kind == MAV_TYPE_GROUND_ROVER]):
        if group:
            return min(c.sysid for c in group)
    return None


def _latest_run(reports) -> list:
    """The newest reports in increasing time (before a clock went back, none of the older ones)."""
    reports = list(reports)
    start = len(reports) - 1
    while start > 0 and reports[start - 1][0] < reports[start][0]:
        start -= 1
    return reports[max(start, 0):]


class TargetTracker:
    PARAMS = PARAMS

    def __init__(self, params):
        self.params = params
        self.last: TargetEstimate | None = None  # the last estimate update returned (None included)
        self.reset()

    def reset(self) -> None:
        """Forget the target: the next report starts a new track."""
        self.sysid: int | None = None
        self._kf = None  # a filterpy KalmanFilter from the first report
        self._order = 0
        self._t: float | None = None  # flight clock of the filter's state: the last report used
        self.last = None

    def update(self, t: float, contacts) -> TargetEstimate | None:
        """Feed every new report (Contact.t changed; those of Contact.recent since the last one
        taken in) of the chosen target, predict to t."""
        prm = self.params
        sysid = chosen_sysid(int(prm["TGT_SYSID"]), contacts)
        contact = contacts.get(sysid) if sysid is not None else None
        if contact is None or contact.p is None or contact.t is None:
            self.reset()
            return None
        order = 3 if int(prm["TGT_MODEL"]) == 1 else 2
        if sysid != self.sysid or order != self._order or (self._t is not None and contact.t < self._t):
            self.reset()  # another target, another model, or its clock went back (a restart)
            self.sysid, self._order = sysid, order
        for t_report, p in _latest_run(contact.recent):  # every report since the last one taken in
            if self._t is None or t_report > self._t:
                if self._t is not None and t_report - self._t > prm["TGT_TOUT"]:
                    self._kf = None  # back after being lost: a new track
                self._report(t_report, p)
        age = t - self._t
        self.last = None if age > prm["TGT_TOUT"] else self._predicted(t, age)
        return self.last

    def predict(self, t: float) -> TargetEstimate | None:
        """The estimate at t from the reports taken in so far, taking in none (for logs: asking
        does not change what the filter has seen)."""
        if self._kf is None or self._t is None or t - self._t > self.params["TGT_TOUT"]:
            return None
        return self._predicted(t, t - self._t)

    def _report(self, t: float, p: Vec3) -> None:
        pos_var = self.params["TGT_POS_SD"] ** 2
        if self._kf is None:
            self._kf = self._start(p, pos_var)
        else:
            self._kf.F, self._kf.Q = self._matrices(t - self._t)
            self._kf.predict()
            self._kf.R = np.eye(3) * pos_var
            self._kf.update(np.asarray(p, dtype=float))
        self._t = t

    def _start(self, p: Vec3, pos_var: float) -> "KalmanFilter":
        # imported at the first report: filterpy pulls in scipy.stats, about 0.5 s of every process's start
        from filterpy.kalman import KalmanFilter
        n = 3 * self._order
        kf = KalmanFilter(dim_x=n, dim_z=3)
        kf.x = np.zeros(n)
        kf.x[:3] = p
        kf.H = np.hstack([np.eye(3), np.zeros((3, n - 3))])
        axis_var = [pos_var, UNINFORMED_VARIANCE, self.params["TGT_ACC_SD"] ** 2][:self._order]
        kf.P = np.kron(np.diag(axis_var), np.eye(3))
        kf.R = np.eye(3) * pos_var
        return kf

    def _matrices(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        f, q = axis_model(self._order, dt, self.params["TGT_ACC_SD"], self.params["TGT_JERK_SD"])
        eye = np.eye(3)
        return np.kron(f, eye), np.kron(q, eye)

    def _predicted(self, t: float, age: float) -> TargetEstimate:
        """The filter's state carried to t (the filter itself stays at its last report)."""
        kf = self._kf
        f, q = self._matrices(age)
        x = f @ kf.x
        var = np.einsum("ij,jk,ik->i", f, kf.P, f) + np.diag(q)  # diag(F P F' + Q)
        return TargetEstimate(sysid=self.sysid, p=tuple(float(c) for c in x[:3]),
                              v=tuple(float(c) for c in x[3:6]), age=age,
                              sigma_p=math.sqrt(max(var[0], var[1])))
