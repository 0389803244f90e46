"""The coordinated-circling cost of §5.2.1, (5.14)-(5.18), for a whole swarm of candidate
displacements at once (pure numpy: no clock, no I/O; docs/TRACKING.md "ORBIT_PAIR").

    settings = OrbitSettings.from_params(params)             # the ORB_* values below
    terms = orbit_terms(settings, own, peers, target)         # this tick's η_i, ω_i, neighbours
    cost = OrbitCost(settings, terms)                         # Λ_i as a function of h
    cost(H)                                                   # H (P, 2) -> Λ_i, shape (P,)

with, for drone i at p_i (horizontal), candidate h and x = p_i − η_i + h (5.16):
    Λ_i(h) = ρ |‖p_T − x‖ − d_iT| + Σ_{j ∈ N_i} a_ij |‖p_j − x‖ − d_ij|
    a_ij   = 1 + exp((c − d_ij(t)) / γ)                                      (5.15)
    η_i    = ω_i · (e_z × u_i),  u_i = (p_T − p_i)/‖p_T − p_i‖                (5.17)
    ω_i    = ω_d exp(−Σ_{j ∈ N_i} |d_ij(t) − d_ij| − |d_iT(t) − d_iT|)        (5.18)
so the minimum, 0 in formation, is at h* = η_i (5.19): a step along the circle, clockwise seen
from above for ω_d > 0 (e_z × u_i is u_i turned +90°, and u_i points inwards).

ω_d is a length per planning step (docs/thesis.md S9 item 1): η_i is added to a displacement.
A point that moves by h* every ORB_DT turns about the target at ω_i / (ORB_DT d_iT) rad/s
(`kinematic_rate`); ORB_RATE sets ω_d from that rate instead. A flown drone turns at whatever
speed its controller gives the displacement (docs/TRACKING.md measures it).

n drones on one circle (beyond the thesis, which flies two): the desired spacing is the side of the
regular n-gon, d_ij = 2 d_iT sin(π/n) (ORB_D_AGT 0), and N_i is the drone's two neighbours on
the circle, the nearest by bearing about the target on either side. For n = 2 both sides are the
other drone, counted once, and d_ij = 2 d_iT: the thesis's cost exactly.

The thesis's symbols γ and c are (4.31)'s σ and the safety distance, not the bounds of σ_c in
(5.24) (docs/thesis.md S9 item 2): here ORB_GAMMA and ORB_SAFETY.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.params import Param
from companion.planners.fleet_cost import own_param_set

Vec2 = tuple[float, float]

ORBIT_COST_PARAMS = [
    Param("ORB_DT", 0.1, "s", "orbit: planning step t_δ, a new reference p_i + h* this often (not given in §5.2: "
          "§4.2's 0.1 s)", min=0.02, max=2.0),
    Param("ORB_D_TGT", 1.5, "m", "orbit: desired distance d_iT^d from each drone to the target", min=0.1,
          max=100.0, thesis="Figs. 5.20, 5.25"),
    Param("ORB_D_AGT", 0.0, "m", "orbit: desired distance d_ij^d between circle neighbours; 0: the side of the "
          "regular n-gon 2 d_iT sin(π/n) of the n drones heard (2 d_iT = 3 m for a pair)", min=0.0, max=200.0),
    Param("ORB_RHO", 5.0, "", "orbit: target weight ρ of (5.14) (not given in §5.2: §4.2's Table 4.3 value)",
          min=0.0, max=1000.0),
    Param("ORB_GAMMA", 0.4, "m", "orbit: collision weight width γ of (5.15) (not given in §5.2: §4.2's σ)",
          min=0.01, max=100.0),
    Param("ORB_SAFETY", 0.5, "m", "orbit: safety separation c of (5.15) (not given in §5.2: §4.2's c)",
          min=0.0, max=10.0),
    Param("ORB_OMEGA", 0.15, "m", "orbit: ω_d of (5.18), the tangential step per planning step (a length: "
          "docs/thesis.md S9 item 1); > 0 clockwise seen from above", min=-5.0, max=5.0),
    Param("ORB_RATE", 0.0, "rad/s", "orbit: ω_d as the rate a point moved by h* each ORB_DT turns at, ω_d = "
          "rate ORB_DT d_iT (S9 item 1); 0: ORB_OMEGA is used", min=-20.0, max=20.0),
    Param("ORB_H_MAX", 0.5, "m", "orbit: h_imax, the search region of (5.20): ‖h‖ <= h_imax", min=0.01,
          max=10.0),
    Param("ORB_H_LIT", 0, "", "orbit: 1: (5.20) read per component, 0 < h_x, h_y < h_imax (positive steps only: "
          "docs/thesis.md S9 item 3); 0: ‖h‖ <= h_imax", min=0, max=1, integer=True),
]


@dataclass(frozen=True, slots=True)
class OrbitSettings:
    d_target: float = 1.5
    d_agents: float = 0.0  # 0: the n-gon's side
    rho: float = 5.0
    gamma: float = 0.4
    safety: float = 0.5
    omega: float = 0.15  # m per planning step
    rate: float = 0.0  # rad/s; 0: omega is used
    h_max: float = 0.5
    h_literal: bool = False
    dt: float = 0.1  # the planning step t_δ

    @classmethod
    def from_params(cls, params) -> OrbitSettings:
        p = own_param_set(ORBIT_COST_PARAMS, params)
        return cls(d_target=p["ORB_D_TGT"], d_agents=p["ORB_D_AGT"], rho=p["ORB_RHO"], gamma=p["ORB_GAMMA"],
                   safety=p["ORB_SAFETY"], omega=p["ORB_OMEGA"], rate=p["ORB_RATE"], h_max=p["ORB_H_MAX"],
                   h_literal=bool(p["ORB_H_LIT"]), dt=p["ORB_DT"])

    @property
    def omega_d(self) -> float:
        """ω_d in m per planning step (from ORB_RATE when it is set)."""
        return self.rate * self.dt * self.d_target if self.rate else self.omega

    def box(self) -> tuple[np.ndarray, np.ndarray, float | None]:
        """(lo, hi, max_norm) of the search region (5.20)."""
        if self.h_literal:
            return np.zeros(2), np.full(2, self.h_max), None
        return np.full(2, -self.h_max), np.full(2, self.h_max), self.h_max

    def spacing(self, drones: int) -> float:
        """d_ij^d for `drones` drones on the circle (this one included)."""
        if self.d_agents > 0.0:
            return self.d_agents
        return 2.0 * self.d_target * math.sin(math.pi / max(drones, 2))


def kinematic_rate(omega_step: float, dt: float, radius: float) -> float:
    """rad/s about the target of a point moved tangentially by omega_step every dt on a circle of
    `radius` (S9 item 1's rad/s form; > 0 clockwise seen from above)."""
    return omega_step / (dt * radius)


def bearing(frm: Vec2, to: Vec2) -> float:
    """Angle (rad) of the direction frm -> to, counter-clockwise from x."""
    return math.atan2(to[1] - frm[1], to[0] - frm[0])


def circle_neighbours(own: Vec2, peers: list[Vec2], target: Vec2) -> list[int]:
    """Indices of N_i: the peers nearest by bearing about the target on the clockwise and the
    counter-clockwise side (one index when they are the same peer, none without peers)."""
    if not peers:
        return []
    here = bearing(target, own)
    gaps = [(bearing(target, q) - here) % (2.0 * math.pi) for q in peers]
    ahead = min(range(len(peers)), key=lambda j: gaps[j])  # counter-clockwise side
    behind = max(range(len(peers)), key=lambda j: gaps[j])  # clockwise side
    return [ahead] if ahead == behind else [ahead, behind]


@dataclass(frozen=True, slots=True)
class OrbitTerms:
    """What drone i's cost is made of this tick (horizontal, thesis frame)."""
    p: np.ndarray  # p_i
    target: np.ndarray  # p_T
    neighbours: np.ndarray  # (k, 2) p_j of N_i
    d_target: float  # d_iT^d
    d_agents: float  # d_ij^d
    distance_target: float  # d_iT(t)
    distance_now: np.ndarray  # (k,) d_ij(t)
    weight_now: np.ndarray  # (k,) a_ij (5.15)
    omega: float  # ω_i (5.18), m per step
    eta: np.ndarray  # η_i (5.17), m

    @property
    def formation_error(self) -> float:
        """The exponent of (5.18): Σ |d_ij − d_ij^d| + |d_iT − d_iT^d| (m)."""
        return float(np.sum(np.abs(self.distance_now - self.d_agents))) + abs(self.distance_target - self.d_target)


def orbit_terms(settings: OrbitSettings, own: Vec2, peers: list[Vec2], target: Vec2) -> OrbitTerms:
    """η_i, ω_i, N_i and the weights for drone `own` among `peers` (every other drone heard)."""
    p, p_t = np.array(own[:2], dtype=float), np.array(target[:2], dtype=float)
    chosen = [peers[j][:2] for j in circle_neighbours(own, peers, target)]
    points = np.array(chosen, dtype=float).reshape(len(chosen), 2)
    d_ij = settings.spacing(1 + len(peers))
    now = np.hypot(*(points - p).T) if len(points) else np.zeros(0)
    weight = 1.0 + np.exp((settings.safety - now) / settings.gamma)
    radial = p_t - p
    d_t = float(math.hypot(*radial))
    error = float(np.sum(np.abs(now - d_ij))) + abs(d_t - settings.d_target)
    omega = settings.omega_d * math.exp(-error)
    # e_z × u: u = (u_x, u_y) turned +90° about z is (−u_y, u_x)
    u = radial / d_t if d_t > 1e-9 else np.zeros(2)
    eta = omega * np.array([-u[1], u[0]])
    return OrbitTerms(p, p_t, points, settings.d_target, d_ij, d_t, now, weight, omega, eta)


class OrbitCost:
    """Λ_i(h) of (5.16) for one tick; call it on a swarm of candidates H (P, 2)."""

    def __init__(self, settings: OrbitSettings, terms: OrbitTerms):
        self.terms = terms
        self._desired = np.array([terms.d_target] + [terms.d_agents] * len(terms.neighbours))[:, None]
        self._weights = np.concatenate([[settings.rho], terms.weight_now])
        # the points relative to p_i − η_i, so that a candidate h is compared with them directly; in the
        # plane a point is a complex number: one subtraction and one abs() give every distance
        relative = np.vstack([terms.target[None, :], terms.neighbours]) - (terms.p - terms.eta)
        self._relative = (relative[:, 0] + 1j * relative[:, 1])[:, None]

    def __call__(self, h: np.ndarray) -> np.ndarray:
        h = np.ascontiguousarray(h, dtype=float)
        error = np.abs(self._relative - h.view(np.complex128)[:, 0])
        error -= self._desired
        np.abs(error, out=error)
        return self._weights.dot(error)

    def at(self, h) -> float:
        """Λ_i at one displacement h (2,)."""
        return float(self(np.asarray(h, dtype=float).reshape(1, 2))[0])
