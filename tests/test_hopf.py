"""The Hopf generator of §5.1 (companion/hopf.py): the limit cycle, the stage schedule, and one test
per reading of docs/thesis.md S8 showing what the printed form does instead."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.hopf import (PARAMS, STAGE_CENTRE, STAGE_CIRCLE, STAGE_IDLE, STAGE_LAND, HopfGenerator, pd_gains)

STILL = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
DT = 0.02  # the companion's 50 Hz position loop; the generator sub-steps it at HOPF_DT


def generator(**values) -> HopfGenerator:
    params = {p.name: p.default for p in PARAMS}
    params.update(values)
    return HopfGenerator(params)


def fly(gen: HopfGenerator, until: float, ugv=lambda t: STILL, commands=(), dt: float = DT) -> dict:
    """Step the generator to `until`; commands: (t, callable(t)) run when the clock passes t."""
    rows, pending = [], sorted(commands, key=lambda c: c[0])
    while gen.t < until - 1e-9:
        while pending and pending[0][0] <= gen.t + 1e-9:
            pending.pop(0)[1](gen.t)
        p_g, v_g = ugv(gen.t)
        p, v, _ = gen.step(dt, p_g, v_g)
        g_end = ugv(gen.t)[0]
        rows.append((gen.t, *p, *v, *g_end, gen.stage()))
    a = np.array(rows)
    return {"t": a[:, 0], "p": a[:, 1:4], "v": a[:, 4:7], "g": a[:, 7:10], "stage": a[:, 10].astype(int)}


def at(log: dict, t: float) -> int:
    return int(np.searchsorted(log["t"], t - 1e-9))


def started(gen: HopfGenerator, offset=(0.2, 0.0, 0.5)) -> HopfGenerator:
    gen.start(0.0, offset, (0.0, 0.0, 0.0), *STILL)
    return gen


@pytest.mark.parametrize("mu", [1.0, 4.0])
def test_mu_sets_a_clockwise_circle_of_radius_sqrt_mu_at_one_rad_per_s(mu):
    """S8 item 9: r = sqrt(mu), clockwise seen from +z, 1 rad/s whatever the radius (speed r m/s)."""
    log = fly(started(generator(HOPF_MU=mu)), 25.0)
    last = log["t"] > 25.0 - 2 * math.pi
    e = log["p"][last]
    r = np.hypot(e[:, 0], e[:, 1])
    assert np.all(np.abs(r - math.sqrt(mu)) < 1e-3), (r.min(), r.max())
    turn = np.unwrap(np.arctan2(e[:, 1], e[:, 0]))
    rate = (turn[-1] - turn[0]) / (log["t"][last][-1] - log["t"][last][0])
    assert rate == pytest.approx(-1.0, abs=1e-3)  # negative about +z: clockwise seen from above
    speed = np.hypot(log["v"][last, 0], log["v"][last, 1])
    assert np.all(np.abs(speed - math.sqrt(mu)) < 2e-3)
    assert np.all(np.abs(e[:, 2] - 1.5) < 1e-3)  # at HOPF_H above the centre


def test_the_three_stage_schedule_each_stage_10_s_after_its_command():
    """§5.1.4: T_F1 = t + 10 while circling; centre freezes it; land freezes T_F2 = t + 10. The vehicle
    centres at altitude, then lands on the centre (Fig. 5.5)."""
    gen = started(generator())
    log = fly(gen, 60.0, commands=[(20.0, gen.centre), (30.0, gen.land)])
    assert gen.t_f1 == pytest.approx(30.0) and gen.t_f2 == pytest.approx(40.0)
    t, stages = log["t"], log["stage"]
    changes = [(t[i], stages[i]) for i in range(len(t)) if i == 0 or stages[i] != stages[i - 1]]
    assert [s for _, s in changes] == [STAGE_CIRCLE, STAGE_CENTRE, STAGE_LAND]
    assert changes[1][0] == pytest.approx(30.0, abs=DT) and changes[2][0] == pytest.approx(40.0, abs=DT)
    p = log["p"][at(log, 39.9)]  # centred at altitude before T_F2
    assert math.hypot(p[0], p[1]) < 0.02 and abs(p[2] - 1.5) < 0.02
    assert np.linalg.norm(log["p"][-1]) < 0.02  # landed on the centre


def test_the_two_stage_ending_descends_straight_from_the_circle():
    """[P] two-stage: land while circling freezes T_F1 and sets T_F2 = T_F1 (Fig. 5.4)."""
    gen = started(generator())
    log = fly(gen, 45.0, commands=[(20.0, gen.land)])
    assert gen.t_f1 == gen.t_f2 == pytest.approx(30.0)
    t, stages = log["t"], log["stage"]
    assert t[np.argmax(stages == STAGE_LAND)] == pytest.approx(30.0, abs=DT)
    assert STAGE_CENTRE not in stages
    i = at(log, 31.5)
    assert math.hypot(*log["p"][i, :2]) > 0.2 and log["p"][i, 2] < 1.2  # descending while still off centre
    assert np.linalg.norm(log["p"][-1]) < 0.05


def test_commands_out_of_order_are_refused():
    gen = generator()
    assert not gen.centre(0.0) and gen.stage() == STAGE_IDLE  # not started
    started(gen)
    assert gen.land(1.0, three_stage=True)
    assert gen.t_f1 == pytest.approx(11.0) and gen.t_f2 == pytest.approx(21.0)
    assert not gen.centre(2.0) and not gen.land(2.0)


def test_item1_with_f_tilde_in_the_z_row_the_centring_stage_cannot_happen():
    """S8 item 1: the printed (5.8) switches z with f~, so at T_F1 the vehicle lands while it centres;
    with f- it holds its altitude until T_F2."""
    heights = {}
    for literal in (0, 1):
        gen = started(generator(HOPF_FBAR_LIT=literal))
        log = fly(gen, 36.0, commands=[(20.0, gen.centre)])  # no land command at all
        heights[literal] = log["p"][at(log, 35.0), 2]
    assert heights[0] == pytest.approx(1.5, abs=0.01)
    assert heights[1] < 0.1  # landed, though only "centre" was asked for


def test_item2_the_corrected_gains_give_the_poles_alpha_and_beta_ask_for():
    """S8 item 2: after T_F1 the offset obeys e'' + k_d e' + k_p e = 0; with k_d = 2 alpha and k_p =
    alpha^2 + beta^2 it is e^(-alpha t)(A cos beta t + B sin beta t); the printed pair is another system."""
    alpha, beta = 0.3, 1.2
    assert pd_gains(0.5, math.sqrt(0.75)) == pytest.approx((1.0, 1.0))  # (5.11): the same in both readings
    errors = {}
    for literal in (0, 1):
        gen = started(generator(HOPF_GAIN_LIT=literal, **{f"HOPF_{w}_{a}": v for a in "XYZ"
                                                         for w, v in (("ALPHA", alpha), ("BETA", beta))}))
        fly(gen, 10.0, commands=[(0.0, gen.centre)])  # T_F1 = 10: f~ = 1 from here on
        (x0, y0, _), (vx0, vy0, _) = gen.p, gen.v
        log = fly(gen, 18.0)
        s = log["t"] - 10.0
        envelope = np.exp(-alpha * s)
        expected_x = envelope * (x0 * np.cos(beta * s) + (vx0 + alpha * x0) / beta * np.sin(beta * s))
        expected_y = envelope * (y0 * np.cos(beta * s) + (vy0 + alpha * y0) / beta * np.sin(beta * s))
        errors[literal] = max(np.abs(log["p"][:, 0] - expected_x).max(), np.abs(log["p"][:, 1] - expected_y).max())
    assert errors[0] < 1e-4
    assert errors[1] > 0.1


def test_item3_h_is_an_altitude_and_the_printed_start_makes_it_a_rise():
    """S8 item 3: z'' = -k z' conserves z' + k z, so the printed z'(0) = k h ends at z(0) + h; the
    experiment's 0.5 m start with h = 1 m "rises 1 m more" to 1.5 m. With z'(0) = k (h - z(0)) the
    circle flies at h whatever the start."""
    ends = {}
    for literal, h in ((0, 1.5), (1, 1.5), (1, 1.0)):
        for z0 in (0.0, 0.5):
            log = fly(started(generator(HOPF_H_LIT=literal, HOPF_H=h), (0.2, 0.0, z0)), 15.0)
            ends[literal, h, z0] = log["p"][-1, 2]
    assert ends[0, 1.5, 0.0] == pytest.approx(1.5, abs=0.01) and ends[0, 1.5, 0.5] == pytest.approx(1.5, abs=0.01)
    assert ends[1, 1.5, 0.5] == pytest.approx(2.0, abs=0.01)  # h read as an altitude, flown as a rise
    assert ends[1, 1.0, 0.5] == pytest.approx(1.5, abs=0.01)  # the experiment: 0.5 m + 1 m
    assert ends[1, 1.5, 0.0] == pytest.approx(1.5, abs=0.01)  # the two agree only from z(0) = 0


def test_item4_an_accelerating_ugv_shifts_the_printed_circle_and_not_the_corrected_one():
    """S8 item 4: a UGV that starts at 0.3 m/s from rest at t = 5 s (p_g'' != 0 once) leaves the printed
    form with w = -0.3 m/s for ever: the circle is shifted and deformed. Applying the velocity change
    (w reset) keeps a unit circle about the UGV."""
    def ugv(t):
        return ((0.3 * (t - 5.0), 0.0, 0.0), (0.3, 0.0, 0.0)) if t >= 5.0 else STILL

    shapes = {}
    for literal in (0, 1):
        log = fly(started(generator(HOPF_UGV_LIT=literal)), 40.0, ugv)
        last = log["t"] > 40.0 - 2 * math.pi
        e = log["p"][last, :2] - log["g"][last, :2]
        r = np.hypot(e[:, 0], e[:, 1])
        shapes[literal] = (np.hypot(*e.mean(axis=0)), r.min(), r.max())
    centre, r_min, r_max = shapes[0]
    assert centre < 0.005 and r_min > 0.995 and r_max < 1.005
    centre, r_min, r_max = shapes[1]
    assert centre > 0.15 and r_max - r_min > 0.2


def test_item5_a_start_exactly_over_the_ugv_stays_there_without_the_nudge():
    """S8 item 5: the origin is an equilibrium of (5.1); started exactly above it the printed generator
    only climbs. Nudged out by HOPF_NUDGE it joins the circle."""
    radii = {}
    for nudge in (0.0, 0.1):
        log = fly(started(generator(HOPF_NUDGE=nudge), (0.0, 0.0, 0.5)), 15.0)
        radii[nudge] = math.hypot(*log["p"][-1, :2])
    assert radii[0.0] == 0.0
    assert radii[0.1] == pytest.approx(1.0, abs=1e-3)


def test_the_integration_step_matches_a_millisecond_solution():
    """HOPF_DT = 0.01 s (the default sub-step) against 1 ms over a whole three-stage flight, through the
    f~ and f- switches (rise time 1/n = 0.08 s): within 1 mm. The step is set by the stiff start: 3 m
    off the centre the Hopf term's radial rate is -(3 r^2 - mu) = -26/s, and RK4 at the planner's 0.1 s
    blows up there, while 0.01 s follows the 1 ms solution."""
    def three_stage(hopf_dt):
        gen = started(generator(HOPF_DT=hopf_dt))
        return fly(gen, 45.0, commands=[(12.0, gen.centre), (20.0, gen.land)], dt=0.1)["p"]

    fine = three_stage(0.001)
    assert np.abs(three_stage(0.01) - fine).max() < 1e-3

    def far_start(hopf_dt):
        return fly(started(generator(HOPF_DT=hopf_dt), (3.0, 0.0, 0.5)), 10.0, dt=0.1)["p"]

    fine = far_start(0.001)
    assert np.abs(far_start(0.01) - fine).max() < 1e-3
    with np.errstate(all="ignore"):
        assert not np.all(np.isfinite(far_start(0.1)))
