"""The in-process peer link of a fleet (`quatstack run`): the vehicles hear each other as a radio
would carry it (docs/FLEETS.md "FORMATION mode"; the scenario's `[peers]` table).

    channel = PeerChannel(n, rate=10.0, loss=0.2, delay=0.1, jitter=0.02, seed=scenario.seed)
    if channel.due(t, i): channel.send(t, i, own_reports(vehicle_i, sysid_i))
    reports = channel.receive(t, j)          # ContactReports for vehicle j, due by t

Every `1 / rate` s of flight time each vehicle sends what a companion would put on the air: its
HEARTBEAT (type quadrotor, its system_status: EMERGENCY once faulty) and a GLOBAL_POSITION_INT of
its own estimate (not the ground truth). Each message to each other vehicle is lost with
probability `loss`, on its own, or arrives after `delay` + a uniform spread of +-`jitter` (never
before it was sent; messages may overtake each other, as datagrams do). The draws come from a
generator of the scenario's seed kept for this link alone, so a run is reproducible and the rest
of the world's noise does not change with the link's settings.
"""

from __future__ import annotations

import heapq

import numpy as np

from firmware_bridge.base import ContactReport

MAV_TYPE_QUADROTOR = 2
LINK_STREAM = 0x9EE2  # keeps the link's draws apart from the world's, for the same seed


def own_reports(vehicle, sysid: int) -> list[ContactReport]:
    """What vehicle says about itself on the link: HEARTBEAT, then its estimate as GLOBAL_POSITION_INT."""
    out = [ContactReport(sysid, kind=MAV_TYPE_QUADROTOR, status=vehicle.system_status)]
    state = vehicle.state
    if state is not None and vehicle.frame.known:
        lat, lon, alt = vehicle.local_to_global(state.p)
        out.append(ContactReport(sysid, lat=lat, lon=lon, alt=alt, v=tuple(state.v)))
    return out


class PeerChannel:
    def __init__(self, count: int, rate: float = 10.0, loss: float = 0.0, delay: float = 0.0,
                 jitter: float = 0.0, seed: int = 0):
        if rate <= 0.0:
            raise ValueError(f"peer link: rate must be > 0 Hz, got {rate}")
        if not 0.0 <= loss <= 1.0:
            raise ValueError(f"peer link: loss must be within 0..1, got {loss}")
        self.count, self.period = count, 1.0 / rate
        self.loss, self.delay, self.jitter = loss, delay, jitter
        self.rng = np.random.default_rng([seed, LINK_STREAM])
        self.next_send = [0.0] * count
        self.queues: list[list] = [[] for _ in range(count)]  # heaps of (arrival t, order, report)
        self._order = 0
        self.sent = self.lost = 0

    def due(self, t: float, sender: int) -> bool:
        """Whether vehicle `sender` speaks at flight time t (every 1 / rate s)."""
        return t >= self.next_send[sender] - 1e-9

    def send(self, t: float, sender: int, reports) -> None:
        self.next_send[sender] = max(self.next_send[sender] + self.period, t)
        for receiver in range(self.count):
            if receiver == sender:
                continue
            for report in reports:
                self.sent += 1
                if self.loss and self.rng.random() < self.loss:
                    self.lost += 1
                    continue
                latency = self.delay
                if self.jitter:
                    latency = max(0.0, latency + self.jitter * (2.0 * self.rng.random() - 1.0))
                self._order += 1
                heapq.heappush(self.queues[receiver], (t + latency, self._order, report))

    def receive(self, t: float, receiver: int) -> list[ContactReport]:
        """The reports that have reached vehicle `receiver` by flight time t, in arrival order."""
        queue, out = self.queues[receiver], []
        while queue and queue[0][0] <= t + 1e-9:
            out.append(heapq.heappop(queue)[2])
        return out
