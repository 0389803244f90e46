"""Dual-quaternion algebra and pose model of thesis §2.4 (companion/dual_quat.py, docs/thesis.md S1)."""

from math import cos, sin, sqrt

import pytest
from hypothesis import given, settings, strategies as st

from companion import dual_quat as D
from companion import quat as Q

# a profile would leak into other modules of the session: settings per test instead
property_settings = settings(max_examples=60, deadline=None)

_coord = st.floats(-10.0, 10.0, allow_nan=False)
vectors = st.tuples(_coord, _coord, _coord)
unit_quats = (
    st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 4)
    .filter(lambda q: Q.norm(q) > 0.1)
    .map(Q.normalize)
)
poses = st.builds(D.pose, unit_quats, vectors)
duals = st.tuples(
    st.tuples(*[_coord] * 4), st.tuples(*[_coord] * 4)
)

MASS = 1.3  # kg, the thesis quadrotor (3.47)
INERTIA = (0.177, 0.177, 0.354)  # kg m^2, (3.47)
GRAVITY = (0.0, 0.0, -9.81)  # m/s^2, thesis frame z up (4.61)


def close(a, b, tol=1e-9):
    """Flat element-wise closeness of nested tuples, relative to their size."""
    fa, fb = _flat(a), _flat(b)
    scale = 1.0 + max(abs(x) for x in fa + fb)
    return all(abs(x - y) <= tol * scale for x, y in zip(fa, fb))


def _flat(t):
    return [x for part in t for x in (_flat(part) if isinstance(part, tuple) else [part])]


def attitude_angle(q, r):
    """Rotation angle (rad) between two unit quaternions, sign of the double cover ignored."""
    return Q.norm3(Q.rotation_vector(Q.canonical(Q.mul(Q.conj(q), r))))


# ---------------------------------------------------------------- algebra

@property_settings
@given(duals, duals, duals)
def test_product_is_associative(a, b, c):
    assert close(D.mul(D.mul(a, b), c), D.mul(a, D.mul(b, c)), 1e-10)


@property_settings
@given(duals, duals)
def test_conjugate_of_a_product_reverses_the_order(a, b):
    assert close(D.conj(D.mul(a, b)), D.mul(D.conj(b), D.conj(a)), 1e-10)


@property_settings
@given(duals)
def test_sum_is_part_by_part(a):
    doubled = D.add(a, a)
    assert close(doubled, tuple(tuple(2.0 * x for x in part) for part in a), 0.0)


@property_settings
@given(poses, poses)
def test_products_of_unit_poses_stay_unit(a, b):
    real, dual = D.norm2(D.mul(a, b))
    assert abs(real - 1.0) < 1e-12 and abs(dual) < 1e-10


@property_settings
@given(poses)
def test_conjugate_inverts_a_unit_dual_quaternion(a):
    assert close(D.mul(a, D.conj(a)), D.ONE, 1e-12)
    assert close(D.mul(D.conj(a), a), D.ONE, 1e-12)
    assert close(D.inv(a), D.conj(a), 1e-12)


@property_settings
@given(duals.filter(lambda a: Q.norm(a[0]) > 0.5))
def test_general_inverse(a):
    assert close(D.mul(a, D.inv(a)), D.ONE, 1e-9)


@property_settings
@given(unit_quats, vectors.filter(lambda p: Q.norm3(p) > 0.1))
def test_the_printed_conjugate_2_50_is_not_an_inverse(q, p):
    """S1 item 2: q_R* - q_D* eps leaves 1 + p eps, a translation twice too far, not 1."""
    a = D.pose(q, p)
    literal = D.mul(a, D.conj(a, literal=True))
    assert close(literal, (Q.IDENTITY, (0.0,) + p), 1e-10)
    assert not close(literal, D.ONE, 1e-3)
    # composition undone by (2.53) works only with the default conjugate
    b = D.pose(Q.IDENTITY, (1.0, 0.0, 0.0))
    assert close(D.mul(D.mul(b, a), D.conj(a)), b, 1e-10)
    assert not close(D.mul(D.mul(b, a), D.conj(a, literal=True)), b, 1e-3)


@property_settings
@given(duals)
def test_normalize_gives_a_unit_dual_quaternion(a):
    if Q.norm(a[0]) < 1e-3:
        return
    real, dual = D.norm2(D.normalize(a))
    assert abs(real - 1.0) < 1e-12 and abs(dual) < 1e-9


def test_normalize_rejects_a_zero_real_part():
    with pytest.raises(ValueError):
        D.normalize(((0.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))


# ---------------------------------------------------------------- poses

@property_settings
@given(unit_quats, vectors)
def test_pose_round_trip(q, p):
    """(2.55): both forms give the same dual quaternion, and rotation/translation come back."""
    a = D.pose(q, p)
    p_body = Q.rotate_inv(q, p)
    assert close(a[1], tuple(0.5 * x for x in Q.mul(q, (0.0,) + p_body)), 1e-12)
    assert D.rotation(a) == q
    assert close(D.translation(a), p, 1e-12)
    assert close(D.translation_body(a), p_body, 1e-12)


@property_settings
@given(poses, poses, vectors)
def test_composition_applies_the_transforms_in_turn(a, b, x):
    """(2.52): a (x) b maps a point as b first, then a; (2.53)-(2.54) recover each factor."""
    c = D.mul(a, b)
    assert close(D.transform_point(c, x), D.transform_point(a, D.transform_point(b, x)), 1e-10)
    expected = Q.add(Q.rotate(a[0], Q.add(Q.rotate(b[0], x), D.translation(b))), D.translation(a))
    assert close(D.transform_point(c, x), expected, 1e-10)
    assert close(D.mul(c, D.conj(b)), a, 1e-10)  # (2.53)
    assert close(D.mul(D.conj(a), c), b, 1e-10)  # (2.54)


@property_settings
@given(unit_quats, vectors)
def test_log_exp_round_trip(q, p):
    """(2.51): 2 ln q^ = theta + p_B eps, and exp brings the pose back."""
    a = D.pose(q, p)
    theta, p_body = D.log(a)
    assert close(theta, Q.rotation_vector(q), 1e-12)
    assert close(p_body, Q.rotate_inv(q, p), 1e-12)
    back = D.exp(theta, p_body)
    assert attitude_angle(back[0], q) < 1e-9
    assert close(D.translation(back), p, 1e-9)


# ---------------------------------------------------------------- screw interpolation

@property_settings
@given(poses, poses)
def test_sclerp_endpoints(a, b):
    assert close(D.sclerp(a, b, 0.0), a, 1e-10)
    end = D.sclerp(a, b, 1.0)
    assert attitude_angle(end[0], b[0]) < 1e-7
    assert close(D.translation(end), D.translation(b), 1e-7)


@property_settings
@given(poses, poses)
def test_sclerp_midpoint_is_half_the_screw(a, b):
    """The midpoint's rotation is the slerp midpoint, and applying the half step twice lands on b."""
    mid = D.sclerp(a, b, 0.5)
    rel = Q.canonical(Q.mul(Q.conj(a[0]), b[0]))
    slerp_mid = Q.mul(a[0], Q.qpow(rel, 0.5))
    assert attitude_angle(mid[0], slerp_mid) < 1e-9
    half = D.mul(D.conj(a), mid)
    twice = D.mul(a, D.mul(half, half))
    assert attitude_angle(twice[0], b[0]) < 1e-7
    assert close(D.translation(twice), D.translation(b), 1e-7)
    real, dual = D.norm2(mid)
    assert abs(real - 1.0) < 1e-12 and abs(dual) < 1e-9


@property_settings
@given(unit_quats, vectors, vectors, st.floats(0.0, 1.0))
def test_sclerp_of_a_pure_translation_is_linear(q, p0, p1, t):
    mid = D.sclerp(D.pose(q, p0), D.pose(q, p1), t)
    assert attitude_angle(mid[0], q) < 1e-9
    assert close(D.translation(mid), Q.add(Q.scale(p0, 1.0 - t), Q.scale(p1, t)), 1e-9)


def test_sclerp_follows_a_screw_not_a_straight_line():
    """Quarter turn about z with a 1 m rise, from x = 1: the midpoint stays on the unit circle."""
    a = D.pose(Q.IDENTITY, (1.0, 0.0, 0.0))
    turn = Q.from_axis_angle(Q.E_Z, 0.5 * 3.141592653589793)
    b = D.pose(turn, (0.0, 1.0, 1.0))
    mid = D.translation(D.sclerp(a, b, 0.5))
    assert close(mid, (sqrt(0.5), sqrt(0.5), 0.5), 1e-12)


# ---------------------------------------------------------------- kinematics (2.57)-(2.58)

@property_settings
@given(unit_quats, vectors, vectors, vectors)
def test_pose_rate_matches_the_derivative_of_2_55(q, p, omega, p_rate):
    """(2.56)-(2.58): 1/2 q^ (x) xi equals d/dt of q + 1/2 q (x) p_B eps, with q' = 1/2 q Omega."""
    a = D.pose(q, p)
    p_body = D.translation_body(a)
    xi = D.twist(omega, p_body, p_rate)
    q_rate = Q.qdot(q, omega)
    dual_rate = tuple(0.5 * (x + y) for x, y in
                      zip(Q.mul(q_rate, (0.0,) + p_body), Q.mul(q, (0.0,) + p_rate)))
    assert close(D.pose_rate(a, xi), (q_rate, dual_rate), 1e-10)
    # the twist's dual part is the velocity in body axes
    inertial_velocity = Q.rotate(q, Q.add(p_rate, Q.cross(omega, p_body)))
    assert close(xi[1], Q.rotate_inv(q, inertial_velocity), 1e-10)


# ---------------------------------------------------------------- the model (2.59)-(2.62)

def wrench(t):
    """A time-varying thrust (body z, N) and torque (N m) around hover."""
    thrust = (0.0, 0.0, MASS * 9.81 * (1.0 + 0.3 * sin(2.0 * t)))
    torque = (0.04 * sin(3.0 * t), 0.03 * cos(2.0 * t), 0.02 * sin(1.3 * t + 0.4))
    return thrust, torque


def newton_euler(t, state):
    """The quaternion model (2.31): p'' = q F_B q*/m + g_v, q' = 1/2 q Omega, J Omega' = tau - Omega x J Omega."""
    p, v, q, omega = state
    thrust, torque = wrench(t)
    accel = Q.add(Q.scale(Q.rotate(q, thrust), 1.0 / MASS), GRAVITY)
    h = tuple(j * w for j, w in zip(INERTIA, omega))
    omega_rate = tuple((tau - c) / j for tau, c, j in zip(torque, Q.cross(omega, h), INERTIA))
    return (v, accel, Q.qdot(q, omega), omega_rate)


def dual_model(simplified=False, **printed):
    """(2.59)-(2.60) in the library's default form, or as printed (literal=True), or (2.61)-(2.62)."""
    def deriv(t, state):
        a, xi = state
        thrust, torque = wrench(t)
        force = D.body_force(a[0], thrust, MASS, GRAVITY)
        if simplified:
            rate = D.simplified_input(xi[0], force, torque, MASS, INERTIA)  # (2.61)-(2.62)
        else:
            rate = D.twist_rate(a, xi, force, torque, MASS, INERTIA, **printed)  # (2.59)-(2.60)
        return (D.pose_rate(a, xi), rate)
    return deriv


def _combine(x, k, h):
    if isinstance(x, tuple):
        return tuple(_combine(xi, ki, h) for xi, ki in zip(x, k))
    return x + h * k


def rk4(deriv, state, dt, duration):
    t = 0.0
    for _ in range(round(duration / dt)):
        k1 = deriv(t, state)
        k2 = deriv(t + 0.5 * dt, _combine(state, k1, 0.5 * dt))
        k3 = deriv(t + 0.5 * dt, _combine(state, k2, 0.5 * dt))
        k4 = deriv(t + dt, _combine(state, k3, dt))
        incr = _combine(_combine(_combine(k1, k2, 2.0), k3, 2.0), k4, 1.0)
        state = _combine(state, incr, dt / 6.0)
        t += dt
    return state


P0, V0 = (1.0, -2.0, 3.0), (0.5, 0.3, -0.2)
Q0 = Q.from_euler_zyx(0.2, -0.1, 0.7)
W0 = (0.6, -0.4, 0.9)  # rad/s, so rotation and translation couple
DURATION = 3.0


def model_errors(dt, **form):
    """(position error m, attitude error rad) between the dual model and (2.31) after DURATION."""
    p, _, q, _ = rk4(newton_euler, (P0, V0, Q0, W0), dt, DURATION)
    start = (D.pose(Q0, P0), (W0, Q.rotate_inv(Q0, V0)))
    a, _ = rk4(dual_model(**form), start, dt, DURATION)
    a = D.normalize(a)
    return Q.norm3(Q.sub(D.translation(a), p)), attitude_angle(a[0], Q.normalize(q))


def test_dual_model_reproduces_the_quaternion_rigid_body():
    """(2.57)-(2.60), exact form: same motion as (2.31) for the same wrench, to RK4 accuracy."""
    pos_fine, att_fine = model_errors(1e-3)
    assert pos_fine < 1e-6 and att_fine < 1e-6
    # the position gap is integration error: fourth order, 16x smaller when dt halves
    # (measured 4.7e-6 m -> 2.9e-7 m); the attitude equations of the two models are the same
    # ODE, q' = 1/2 q Omega, so their attitudes agree to rounding
    pos_a, att_a = model_errors(0.04)
    pos_b, att_b = model_errors(0.02)
    assert 1e-9 < pos_a and 12.0 < pos_a / pos_b < 20.0
    assert att_a < 1e-12 and att_b < 1e-12


def test_the_printed_2_60_and_2_62_depart_from_the_rigid_body():
    """S1 item 5: with Omega != 0 the printed forms miss the rotating-frame terms (metres off in
    3 s), so the exact form must be the default."""
    for form in ({"literal": True}, {"simplified": True}):
        pos, _ = model_errors(1e-2, **form)
        assert pos > 0.1, form


def test_without_rotation_the_printed_forms_agree():
    """Omega = 0 and no torque: Omega x v_B vanishes and (2.60), (2.62) are exact."""
    start = (D.pose(Q0, P0), ((0.0, 0.0, 0.0), Q.rotate_inv(Q0, V0)))
    thrust = (0.0, 0.0, 12.0)
    ends = []
    for literal in (False, True):
        a = start
        for _ in range(100):
            force = D.body_force(a[0][0], thrust, MASS, GRAVITY)
            rate = D.twist_rate(a[0], a[1], force, (0.0, 0.0, 0.0), MASS, INERTIA, literal=literal)
            a = _combine(a, (D.pose_rate(*a), rate), 0.01)
        ends.append(a)
    assert close(ends[0], ends[1], 1e-12)
    simplified = D.simplified_input((0.0, 0.0, 0.0), thrust, (0.0, 0.0, 0.0), MASS, INERTIA)
    assert close(simplified, D.twist_rate(start[0], start[1], thrust, (0.0, 0.0, 0.0), MASS,
                                          INERTIA), 1e-12)


@property_settings
@given(unit_quats)
def test_body_force_is_thrust_plus_gravity_in_body_axes(q):
    """(2.60): F_v rotated back to inertial axes is q F_th q* + m g_v."""
    thrust = (0.0, 0.0, 15.0)
    f_v = D.body_force(q, thrust, MASS, GRAVITY)
    assert close(Q.rotate(q, f_v), Q.add(Q.rotate(q, thrust), Q.scale(GRAVITY, MASS)), 1e-12)


@property_settings
@given(poses, vectors, vectors, vectors, vectors)
def test_twist_rate_is_the_sum_of_the_dual_acceleration_and_input(a, omega, v_body, force, torque):
    """(2.59)-(2.60): F^_v (dual acceleration) + u^_v (dual input), each as printed or exact."""
    xi = (omega, v_body)
    for literal in (False, True):
        drift = D.dual_acceleration(a, xi, INERTIA, literal=literal)
        u = D.dual_input(a, force, torque, MASS, INERTIA, literal=literal)
        total = D.twist_rate(a, xi, force, torque, MASS, INERTIA, literal=literal)
        assert close(total, (Q.add(drift[0], u[0]), Q.add(drift[1], u[1])), 1e-12)
    # as printed, the dual parts carry the lever terms a_v x p_v and J^-1 tau x p_v
    p_v = D.translation_body(a)
    printed = D.dual_input(a, force, torque, MASS, INERTIA, literal=True)
    exact = D.dual_input(a, force, torque, MASS, INERTIA)
    assert close(Q.sub(printed[1], exact[1]), Q.cross(printed[0], p_v), 1e-10)
