"""The other MAVLink systems a vehicle hears: ground targets, other vehicles (pure: no I/O, no clock).

    contacts = Contacts()
    contacts.heard(t, sysid, p=(x, y, z), v=(vx, vy, vz))   # a position report, local thesis frame
    contacts.heard(t, sysid, kind=MAV_TYPE, status=MAV_STATE)  # a HEARTBEAT: what it is, how it is
    contacts.heard(t, sysid, p=..., v=..., follow=True)        # a FOLLOW_TARGET: a target to follow
    contacts.expire(t, max_age)                              # the planner loop, LOOP_PLAN_HZ
    contacts.get(200).p, contacts.fresh(t, 1.0)

This is how the thesis's drones knew their targets and each other (a motion-capture broadcast):
here from the GLOBAL_POSITION_INT the targets and peers send on the vehicle's MAVLink links
(`quatstack sitl` broadcasts its ground targets from system ids 200 + j). Positions are local,
about the vehicle's origin; `t` is the flight clock of the frame the report arrived with.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from companion.params import Param

Vec3 = tuple[float, float, float]
RECENT = 10  # position reports kept per contact: a second of 10 Hz reports for a filter asking less often


PARAMS = [Param("NAV_CONT_TOUT", 5.0, "s", "a target or peer not heard from this long is forgotten (flight clock)",
                min=0.1),
          Param("PEER_RATE", 10.0, "Hz", "own HEARTBEAT + GLOBAL_POSITION_INT sent on the peer link (--peer), "
                "flight clock; 0 = listen only", min=0.0, max=100.0)]


@dataclass(slots=True)
class Contact:
    sysid: int
    kind: int | None = None  # MAV_TYPE from its HEARTBEAT (10 ground rover, 2 quadrotor, ...)
    p: Vec3 | None = None  # m, local thesis frame (north, west, up)
    v: Vec3 | None = None  # m/s
    t: float | None = None  # flight clock of the last position report
    status: int | None = None  # MAV_STATE from its HEARTBEAT's system_status (5 CRITICAL, 6 EMERGENCY, ...)
    follow: bool = False  # it sent FOLLOW_TARGET (a ground station's follow-me): a target to follow
    recent: deque = field(default_factory=lambda: deque(maxlen=RECENT))  # (t, p) of its last reports, oldest first

    def position_at(self, t: float) -> Vec3 | None:
        """The last position carried forward with its velocity to flight time t."""
        if self.p is None or self.t is None:
            return None
        if self.v is None:
            return self.p
        dt = t - self.t
        return (self.p[0] + self.v[0] * dt, self.p[1] + self.v[1] * dt, self.p[2] + self.v[2] * dt)


class Contacts:
    def __init__(self):
        self.known: dict[int, Contact] = {}

    def heard(self, t: float, sysid: int, kind: int | None = None, p: Vec3 | None = None,
              v: Vec3 | None = None, status: int | None = None, follow: bool = False) -> Contact:
        contact = self.known.get(sysid)
        if contact is None:
            contact = self.known[sysid] = Contact(sysid)
        if kind is not None:
            contact.kind = kind
        if status is not None:
            contact.status = status
        if follow:
            contact.follow = True
        if p is not None:
            contact.p, contact.v, contact.t = p, v, t
            contact.recent.append((t, p))
        return contact

    def get(self, sysid: int) -> Contact | None:
        return self.known.get(sysid)

    def fresh(self, t: float, max_age: float) -> list[Contact]:
        """Contacts with a position report at most max_age s old."""
        return [c for c in self.known.values() if c.t is not None and t - c.t <= max_age]

    def expire(self, t: float, max_age: float) -> list[int]:
        """Forget contacts not heard from for max_age s (or whose clock is ahead of ours: a
        restart); returns the system ids dropped."""
        gone = [s for s, c in self.known.items() if c.t is not None and not (0.0 <= t - c.t <= max_age)]
        for sysid in gone:
            del self.known[sysid]
        return gone

    def __len__(self) -> int:
        return len(self.known)
