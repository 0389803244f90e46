"""The Hopf-bifurcation trajectory generator of §5.1, (5.1)-(5.8), with its stage schedule
(docs/thesis.md S8). Pure: no I/O, no clock; time advances by the dt it is given.

    gen = HopfGenerator(params)                   # a ParamStore-like mapping, read live (HOPF_*)
    gen.start(t, p, v, p_g, v_g)                  # from the vehicle's measured state (item 5)
    p_d, v_d, a_d = gen.step(dt, p_g, v_g)        # advance by dt; p_g, v_g: the UGV at the step's start
    gen.centre(t), gen.land(t, three_stage=False) # the commands: True if they changed the schedule
    gen.stage(t), gen.t_f1, gen.t_f2, gen.f_tilde(t), gen.f_bar(t)

Frame: the thesis's (z up), m and s. p_g is the point the generator is centred on and lands on
(the target's position, raised to the deck's top by the caller); h is measured from its z.

State [p_d, v_d] (5.3). With e = p_d - p_g and e' = v_d - v_g, each row of (5.8) blends the Hopf
term of (5.7) by (1 - f~) with a PD -f~(k_p e + k_d e'); the z row switches with f- (item 1). The
UGV moves at constant velocity within a step (p_g + v_g tau), as (5.7) assumes.

Stage schedule (S8, "How T_F1 and T_F2 advance"): while circling T_F1 = t + HOPF_DELAY and
T_F2 = T_F1 + HOPF_DELAY at every step; centre() freezes T_F1 and keeps T_F2 = t + HOPF_DELAY;
land() freezes T_F2; land() while still circling is the two-stage ending (T_F2 = T_F1, both frozen
HOPF_DELAY ahead), or with three_stage the whole three-stage ending at once (T_F1 HOPF_DELAY ahead,
T_F2 HOPF_DELAY later). Each transition therefore happens HOPF_DELAY after its command.

Readings (docs/thesis.md S8), each the coherent one by default, the literal one by a switch:
    item 1  HOPF_FBAR_LIT  0: the z row switches with f-, so the vehicle centres at altitude before
                           it lands; 1: with f~ as printed (centring and landing start together)
    item 2  HOPF_GAIN_LIT  0: k_d = 2 alpha, k_p = alpha^2 + beta^2 (poles -alpha +- j beta);
                           1: k_p = 2 alpha, k_d = alpha^2 + beta^2 as printed
    item 3  HOPF_H_LIT     0: h is the altitude above p_g, z_d'(0) = k (h - e_z(0));
                           1: z_d'(0) = k h as printed, so h is a rise above the start
    item 4  HOPF_UGV_LIT   0: each step adds the UGV's velocity change to v_d (the p_g'' (5.8) takes
                           as zero) and re-derives the Hopf stage's velocity from the first-order
                           (5.6), weighted by 1 - f~ (w = e' - f(e) reset); 1: (5.8) as printed
    item 5  HOPF_NUDGE     a start closer than this to the centre is moved out to it (0: none, a
                           start exactly above the UGV stays there)
Integration: RK4 in sub-steps of at most HOPF_DT (0.01 s): f~ rises over 1/n = 0.08 s (n = 12), and
far from the circle the Hopf term is stiff (-(3 r^2 - mu)); tests/test_hopf.py holds it to a 1 ms
solution.
"""

from __future__ import annotations

import math

from companion.params import Param

Vec3 = tuple[float, float, float]

# stages, as HOPF_STAGE reports them
STAGE_IDLE, STAGE_CIRCLE, STAGE_CENTRE, STAGE_LAND = 0, 1, 2, 3
STAGE_NAMES = {STAGE_IDLE: "not started", STAGE_CIRCLE: "lifting and circling", STAGE_CENTRE: "centring at altitude",
               STAGE_LAND: "landing"}

# the PD gains of (5.11), k_p = k_d = 1: alpha = 1/2, beta = sqrt(3)/2 in both readings of item 2
_ALPHA, _BETA = 0.5, math.sqrt(0.75)

PARAMS = [
    Param("HOPF_MU", 1.0, "m^2", "Hopf: bifurcation parameter mu = r^2 of the circle", min=0.01, max=100.0,
          thesis="(5.11)"),
    Param("HOPF_K", 1.0, "1/s", "Hopf: altitude rate k of (5.2) (not given)", min=0.05, max=20.0),
    Param("HOPF_H", 1.5, "m", "Hopf: circle altitude h above the landing point (HOPF_H_LIT 1: the rise above the "
          "start), not given: the experiment's 0.5 m + 1 m", min=0.1, max=100.0),
    Param("HOPF_N", 12.0, "1/s", "Hopf: switching rate n of f~ and f- (5.5)", min=0.5, max=100.0, thesis="(5.11)"),
    *(Param(f"HOPF_ALPHA_{a}", _ALPHA, "1/s", f"Hopf: alpha_{i} of the centring/landing PD (poles -alpha +- j beta), "
            f"{a.lower()} axis", min=0.01, max=20.0, thesis="(5.11)") for i, a in enumerate("XYZ", 1)),
    *(Param(f"HOPF_BETA_{a}", _BETA, "1/s", f"Hopf: beta_{i} of the centring/landing PD, {a.lower()} axis",
            min=0.0, max=20.0, thesis="(5.11)") for i, a in enumerate("XYZ", 1)),
    Param("HOPF_DELAY", 10.0, "s", "Hopf: a stage begins this long after its command (T_F1 = t + 10, "
          "T_F2 = T_F1 + 10 while circling)", min=0.5, max=600.0, thesis="§5.1.4"),
    Param("HOPF_DT", 0.01, "s", "Hopf: largest RK4 sub-step of the generator", min=0.0005, max=0.1),
    Param("HOPF_NUDGE", 0.1, "m", "Hopf: a start closer than this to the centre starts this far out (the origin "
          "is an equilibrium, docs/thesis.md S8 item 5); 0: none", min=0.0, max=1.0),
    Param("HOPF_FBAR_LIT", 0, "", "1: the z row switches with f~ as printed (5.4)/(5.8): no centring stage "
          "(docs/thesis.md S8 item 1); 0: with f-", min=0, max=1, integer=True),
    Param("HOPF_GAIN_LIT", 0, "", "1: k_p = 2 alpha, k_d = alpha^2 + beta^2 as printed (docs/thesis.md S8 item 2); "
          "0: k_d = 2 alpha, k_p = alpha^2 + beta^2", min=0, max=1, integer=True),
    Param("HOPF_H_LIT", 0, "", "1: z_d'(0) = k h, h a rise above the start (docs/thesis.md S8 item 3); "
          "0: z_d'(0) = k (h - z_d(0)), h an altitude", min=0, max=1, integer=True),
    Param("HOPF_UGV_LIT", 0, "", "1: (5.8) as printed, the UGV's acceleration taken as zero (an accelerating UGV "
          "leaves an offset, docs/thesis.md S8 item 4); 0: its velocity change applied, w reset", min=0, max=1,
          integer=True),
]


def pd_gains(alpha: float, beta: float, literal: bool = False) -> tuple[float, float]:
    """(k_p, k_d) of e'' + k_d e' + k_p e = 0 for the poles -alpha +- j beta (docs/thesis.md S8 item 2);
    literal: the printed, swapped pair."""
    two_alpha, radius = 2.0 * alpha, alpha * alpha + beta * beta
    return (two_alpha, radius) if literal else (radius, two_alpha)


def hopf_velocity(mu: float, x: float, y: float) -> tuple[float, float]:
    """(5.1): the planar velocity at offset (x, y) from the centre (clockwise seen from +z)."""
    r2 = x * x + y * y
    return mu * x + y - x * r2, -x + mu * y - y * r2


def switch(n: float, t: float, t_f: float) -> float:
    """f~ / f- of (5.5): exp(n (t - T_F)) before T_F, 1 from T_F on."""
    return 1.0 if t >= t_f else math.exp(max(n * (t - t_f), -700.0))


class HopfGenerator:
    def __init__(self, params):
        self.params = params
        self.started = False
        self.t = 0.0
        self.p: Vec3 = (0.0, 0.0, 0.0)
        self.v: Vec3 = (0.0, 0.0, 0.0)
        self.a: Vec3 = (0.0, 0.0, 0.0)
        self.t_f1 = self.t_f2 = math.inf
        self.f1_frozen = self.f2_frozen = False
        self._v_g: Vec3 | None = None

    # -- schedule

    def start(self, t: float, p: Vec3, v: Vec3, p_g: Vec3, v_g: Vec3) -> None:
        """Start at the vehicle's measured position p (docs/thesis.md S8 item 5); the initial velocity is
        (5.1)'s at that offset (v is the measured one, unused by the thesis's start) plus the UGV's."""
        prm = self.params
        ex, ey, ez = (p[0] - p_g[0], p[1] - p_g[1], p[2] - p_g[2])
        r = math.hypot(ex, ey)
        nudge = prm["HOPF_NUDGE"]
        if r < nudge:
            ux, uy = (ex / r, ey / r) if r > 1e-9 else (1.0, 0.0)
            ex, ey = nudge * ux, nudge * uy
        vx, vy = hopf_velocity(prm["HOPF_MU"], ex, ey)
        k, h = prm["HOPF_K"], prm["HOPF_H"]
        vz = k * h if prm["HOPF_H_LIT"] else k * (h - ez)
        self.t = t
        self.p = (p_g[0] + ex, p_g[1] + ey, p_g[2] + ez)
        self.v = (v_g[0] + vx, v_g[1] + vy, v_g[2] + vz)
        self.a = (0.0, 0.0, 0.0)
        self.started = True
        self.f1_frozen = self.f2_frozen = False
        self._v_g = tuple(v_g)
        self._advance_schedule(t)

    def _advance_schedule(self, t: float) -> None:
        delay = self.params["HOPF_DELAY"]
        if not self.f1_frozen:
            self.t_f1 = t + delay
        if not self.f2_frozen:
            self.t_f2 = (self.t_f1 if not self.f1_frozen else t) + delay

    def centre(self, t: float) -> bool:
        """The "centre" command: T_F1 frozen HOPF_DELAY ahead (three-stage ending). False once centring
        or landing was already asked for."""
        if not self.started or self.f1_frozen:
            return False
        self._advance_schedule(t)
        self.f1_frozen = True
        return True

    def land(self, t: float, three_stage: bool = False) -> bool:
        """The "land" command. Circling: two-stage (T_F2 = T_F1, HOPF_DELAY ahead), or with three_stage
        centre then land (T_F1 HOPF_DELAY ahead, T_F2 HOPF_DELAY after it); after centre(): T_F2 frozen
        HOPF_DELAY ahead. False when already landing."""
        if not self.started or self.f2_frozen:
            return False
        self._advance_schedule(t)
        if not self.f1_frozen:
            self.f1_frozen = True
            if not three_stage:
                self.t_f2 = self.t_f1
        self.f2_frozen = True
        return True

    def stage(self, t: float | None = None) -> int:
        t = self.t if t is None else t
        if not self.started:
            return STAGE_IDLE
        if t < self.t_f1:
            return STAGE_CIRCLE
        return STAGE_CENTRE if t < self.t_f2 else STAGE_LAND

    def f_tilde(self, t: float) -> float:
        return switch(self.params["HOPF_N"], t, self.t_f1)

    def f_bar(self, t: float) -> float:
        return switch(self.params["HOPF_N"], t, self.t_f2)

    def gains(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """((k_p1, k_p2, k_p3), (k_d1, k_d2, k_d3)) from the HOPF_ALPHA_* and HOPF_BETA_* (item 2)."""
        prm = self.params
        literal = bool(prm["HOPF_GAIN_LIT"])
        pairs = [pd_gains(prm[f"HOPF_ALPHA_{a}"], prm[f"HOPF_BETA_{a}"], literal) for a in "XYZ"]
        return tuple(kp for kp, _ in pairs), tuple(kd for _, kd in pairs)

    # -- integration

    def step(self, dt: float, p_g: Vec3, v_g: Vec3) -> tuple[Vec3, Vec3, Vec3]:
        """Advance by dt (s) with the UGV at p_g moving at v_g (its position at the step's start);
        returns (p_d, v_d, p_d'') at the step's end."""
        if not self.started:
            raise RuntimeError("HopfGenerator.step before start")
        if dt <= 0.0:
            return self.p, self.v, self.a
        prm = self.params
        t0 = self.t
        self._advance_schedule(t0)
        coherent = not prm["HOPF_UGV_LIT"]
        if coherent:
            self._reset_velocity(t0, p_g, v_g)
        self._v_g = tuple(v_g)
        mu, k, n = prm["HOPF_MU"], prm["HOPF_K"], prm["HOPF_N"]
        kp, kd = self.gains()
        z_switch_t = self.t_f1 if prm["HOPF_FBAR_LIT"] else self.t_f2
        substeps = max(1, math.ceil(dt / prm["HOPF_DT"] - 1e-9))
        h = dt / substeps
        state = (*self.p, *self.v)
        for i in range(substeps):
            state = _rk4(state, t0 + i * h, h, t0, p_g, v_g, mu, k, n, self.t_f1, z_switch_t, kp, kd)
        self.t = t0 + dt
        self.p, self.v = state[:3], state[3:]
        self.a = _derivative(state, self.t, t0, p_g, v_g, mu, k, n, self.t_f1, z_switch_t, kp, kd)[3:]
        return self.p, self.v, self.a

    def _reset_velocity(self, t: float, p_g: Vec3, v_g: Vec3) -> None:
        """Item 4: the UGV's velocity change since the last step goes into v_d (the p_g'' that (5.8) drops),
        and the Hopf stage's invariant w = e' - f(e) of the first-order (5.6) is set back to zero in the
        measure the Hopf term flies (1 - f~)."""
        dvx, dvy, dvz = ((v_g[i] - self._v_g[i]) for i in range(3)) if self._v_g is not None else (0.0, 0.0, 0.0)
        vx, vy, vz = self.v[0] + dvx, self.v[1] + dvy, self.v[2] + dvz
        weight = 1.0 - self.f_tilde(t)
        if weight > 0.0:
            ex, ey = self.p[0] - p_g[0], self.p[1] - p_g[1]
            fx, fy = hopf_velocity(self.params["HOPF_MU"], ex, ey)
            vx -= weight * ((vx - v_g[0]) - fx)
            vy -= weight * ((vy - v_g[1]) - fy)
        self.v = (vx, vy, vz)


def _derivative(s, t, t0, p_g, v_g, mu, k, n, t_f1, t_fz, kp, kd):
    """d/dt [p_d, v_d] of (5.8), the UGV at p_g + v_g (t - t0)."""
    tau = t - t0
    ex, ey, ez = s[0] - p_g[0] - v_g[0] * tau, s[1] - p_g[1] - v_g[1] * tau, s[2] - p_g[2] - v_g[2] * tau
    dx, dy, dz = s[3] - v_g[0], s[4] - v_g[1], s[5] - v_g[2]
    ft, fz = switch(n, t, t_f1), switch(n, t, t_fz)
    hx = (mu - 3.0 * ex * ex - ey * ey) * dx + (1.0 - 2.0 * ex * ey) * dy  # (5.7)
    hy = (mu - ex * ex - 3.0 * ey * ey) * dy - (1.0 + 2.0 * ey * ex) * dx
    hz = -k * dz
    ax = (1.0 - ft) * hx - ft * (kp[0] * ex + kd[0] * dx)  # (5.8)
    ay = (1.0 - ft) * hy - ft * (kp[1] * ey + kd[1] * dy)
    az = (1.0 - fz) * hz - fz * (kp[2] * ez + kd[2] * dz)  # (f- - 1) k e_z' - f- (k_p3 e_z + k_d3 e_z')
    return (s[3], s[4], s[5], ax, ay, az)


def _rk4(s, t, h, t0, *args):
    k1 = _derivative(s, t, t0, *args)
    k2 = _derivative(tuple(a + 0.5 * h * b for a, b in zip(s, k1)), t + 0.5 * h, t0, *args)
    k3 = _derivative(tuple(a + 0.5 * h * b for a, b in zip(s, k2)), t + 0.5 * h, t0, *args)
    k4 = _derivative(tuple(a + h * b for a, b in zip(s, k3)), t + h, t0, *args)
    return tuple(a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(s, k1, k2, k3, k4))
