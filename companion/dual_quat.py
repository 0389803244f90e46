"""Dual-quaternion algebra and the rigid-body pose model of thesis §2.4 (docs/thesis.md S1).

Optional library for aerial manipulators: nothing in flight uses it yet.

Contract:
    DualQuat = (q_R, q_D)   q_R + q_D eps with eps^2 = 0 (2.46); both parts are Quat tuples
    DualVec  = (a, b)       a + b eps with pure-quaternion parts, both Vec3 (twists, accelerations)
    pose(q, p): q rotates body to inertial (v_I = q (x) v_B (x) q*, (2.31)) and p is the body's
    position in the inertial frame; p_B = q* (x) p (x) q is the same translation in body axes.

Pure functions (no I/O, no clock, no state) on tuples, built on companion.quat.
Functions documented "unit" assume a unit dual quaternion (||q_R|| = 1, q_R . q_D = 0).
"""

from __future__ import annotations

from math import atan2, cos, sin

from companion import quat as Q
from companion.quat import Quat, Vec3

DualQuat = tuple[Quat, Quat]
DualVec = tuple[Vec3, Vec3]

ONE: DualQuat = (Q.IDENTITY, (0.0, 0.0, 0.0, 0.0))

# Below this rotation half-angle sine, a screw is treated as a pure translation (its axis is
# undefined); the resulting error in sclerp is of order this value times the translation.
_PURE_TRANSLATION_SIN = 1e-9

__all__ = [
    "DualQuat", "DualVec", "ONE",
    "add", "mul", "conj", "inv", "norm2", "normalize",
    "pose", "rotation", "translation", "translation_body", "transform_point",
    "log", "exp", "power", "sclerp",
    "twist", "pose_rate", "body_force", "dual_acceleration", "dual_input", "twist_rate",
    "simplified_input",
]


def _pure(v: Vec3) -> Quat:
    return (0.0, v[0], v[1], v[2])


def _vec(q: Quat) -> Vec3:
    return (q[1], q[2], q[3])


def _qadd(q: Quat, r: Quat) -> Quat:
    return (q[0] + r[0], q[1] + r[1], q[2] + r[2], q[3] + r[3])


def _qscale(q: Quat, s: float) -> Quat:
    return (q[0] * s, q[1] * s, q[2] * s, q[3] * s)


# ---------------------------------------------------------------- algebra

def add(a: DualQuat, b: DualQuat) -> DualQuat:
    """a + b, part by part (2.47)."""
    return (_qadd(a[0], b[0]), _qadd(a[1], b[1]))


def mul(a: DualQuat, b: DualQuat) -> DualQuat:
    """a (x) b = a_R b_R + (a_R b_D + a_D b_R) eps (2.48); eps^2 = 0 drops a_D b_D."""
    return (Q.mul(a[0], b[0]), _qadd(Q.mul(a[0], b[1]), Q.mul(a[1], b[0])))


def conj(a: DualQuat, literal: bool = False) -> DualQuat:
    """The conjugate q_R* + q_D* eps, which inverts a unit dual quaternion (S1 item 2).

    literal=True gives (2.50) as printed, q_R* - q_D* eps: not an inverse once the pose has a
    translation (its product with a is 1 + 2 q_D q_R* eps), but it is the conjugate that
    carries points, see transform_point."""
    d = Q.conj(a[1])
    return (Q.conj(a[0]), _qscale(d, -1.0) if literal else d)


def inv(a: DualQuat) -> DualQuat:
    """a^-1 = q_R^-1 - q_R^-1 q_D q_R^-1 eps, any a with q_R != 0; conj(a) for unit a."""
    r = Q.inv(a[0])
    return (r, _qscale(Q.mul(Q.mul(r, a[1]), r), -1.0))


def norm2(a: DualQuat) -> tuple[float, float]:
    """||a||^2 = a (x) a* (2.49), the dual number ||q_R||^2 + 2 (q_R . q_D) eps; (1, 0) if unit."""
    r, d = a
    return (Q.dot(_vec(r), _vec(r)) + r[0] * r[0], 2.0 * (Q.dot(_vec(r), _vec(d)) + r[0] * d[0]))


def normalize(a: DualQuat) -> DualQuat:
    """The nearest unit dual quaternion: q_R/||q_R||, and q_D scaled alike with its part along
    q_R removed (drift after integrating (2.58)); ValueError if q_R = 0."""
    n = Q.norm(a[0])
    if n == 0.0:
        raise ValueError("cannot normalise a dual quaternion whose real part is zero")
    r = _qscale(a[0], 1.0 / n)
    d = _qscale(a[1], 1.0 / n)
    along = r[0] * d[0] + Q.dot(_vec(r), _vec(d))
    return (r, _qadd(d, _qscale(r, -along)))


# ---------------------------------------------------------------- poses

def pose(q: Quat, p: Vec3) -> DualQuat:
    """q + 1/2 p (x) q eps (2.55), p inertial; unit q gives a unit dual quaternion."""
    return (q, _qscale(Q.mul(_pure(p), q), 0.5))


def rotation(a: DualQuat) -> Quat:
    return a[0]


def translation(a: DualQuat) -> Vec3:
    """p = 2 q_D (x) q_R* (vector part), inverting (2.55); unit a."""
    return Q.scale(_vec(Q.mul(a[1], Q.conj(a[0]))), 2.0)


def translation_body(a: DualQuat) -> Vec3:
    """p_B = 2 q_R* (x) q_D (vector part), from the second form of (2.55); unit a."""
    return Q.scale(_vec(Q.mul(Q.conj(a[0]), a[1])), 2.0)


def transform_point(a: DualQuat, x: Vec3) -> Vec3:
    """q (x) x (x) q* + p: the body point x in inertial coordinates, computed as the sandwich
    a (x) (1 + x eps) (x) conj(a, literal=True), where (2.50)'s form is the right conjugate."""
    moved = mul(mul(a, (Q.IDENTITY, _pure(x))), conj(a, literal=True))
    return _vec(moved[1])


# ---------------------------------------------------------------- logarithm and screws

def log(a: DualQuat) -> DualVec:
    """(theta, p_B) with 2 ln a = theta + p_B eps (2.51), theta = 2 ln q_R; unit a.

    This is (2.51)'s logarithm, rotation and body translation side by side; it is not the
    exponential-map logarithm of screw theory (that one is used by power/sclerp)."""
    return (Q.rotation_vector(a[0]), translation_body(a))


def exp(theta: Vec3, p_body: Vec3) -> DualQuat:
    """The inverse of log: exp(theta/2) + 1/2 exp(theta/2) (x) p_B eps ((2.51), (2.55))."""
    q = Q.from_rotation_vector(theta)
    return (q, _qscale(Q.mul(q, _pure(p_body)), 0.5))


def power(a: DualQuat, t: float) -> DualQuat:
    """a^t for unit a: the same screw (axis, pitch) with t times its angle and its slide."""
    r = a[0]
    p = translation(a)
    s = Q.norm3(_vec(r))
    if s < _PURE_TRANSLATION_SIN:
        # no defined screw axis: a pure translation (t p) after the rotation's own power
        return pose(Q.qpow(r, t), Q.scale(p, t))
    axis = Q.scale(_vec(r), 1.0 / s)
    angle = 2.0 * atan2(s, r[0])
    slide = Q.dot(p, axis)
    # moment of the screw axis about the origin (Plücker coordinates)
    pxl = Q.cross(p, axis)
    moment = Q.scale(Q.add(pxl, Q.scale(Q.cross(axis, pxl), r[0] / s)), 0.5)
    h, d = 0.5 * t * angle, 0.5 * t * slide
    sh, ch = sin(h), cos(h)
    real = (ch, axis[0] * sh, axis[1] * sh, axis[2] * sh)
    dual_v = Q.add(Q.scale(moment, sh), Q.scale(axis, d * ch))
    return (real, (-d * sh, dual_v[0], dual_v[1], dual_v[2]))


def sclerp(a: DualQuat, b: DualQuat, t: float) -> DualQuat:
    """Screw interpolation a (x) (a^-1 (x) b)^t, t in [0, 1], the shorter way round; unit a, b."""
    step = mul(conj(a), b)
    if step[0][0] < 0.0:
        # -step is the same pose (double cover (2.19)); take the shorter screw
        step = (_qscale(step[0], -1.0), _qscale(step[1], -1.0))
    return mul(a, power(step, t))


# ---------------------------------------------------------------- kinematics and dynamics

def twist(omega: Vec3, p_body: Vec3, p_body_rate: Vec3) -> DualVec:
    """xi = Omega + (Omega x p_B + dp_B/dt) eps (2.57); the dual part is the body-axis velocity
    q* (x) dp/dt (x) q."""
    return (omega, Q.add(Q.cross(omega, p_body), p_body_rate))


def pose_rate(a: DualQuat, xi: DualVec) -> DualQuat:
    """da/dt = 1/2 a (x) xi (2.58)."""
    prod = mul(a, (_pure(xi[0]), _pure(xi[1])))
    return (_qscale(prod[0], 0.5), _qscale(prod[1], 0.5))


def body_force(q: Quat, thrust_body: Vec3, mass: float, gravity: Vec3) -> Vec3:
    """F_v = F_th + q* (x) m g_v (x) q (2.60): thrust plus gravity in body axes, N."""
    return Q.add(thrust_body, Q.rotate_inv(q, Q.scale(gravity, mass)))


def _gyroscopic(omega: Vec3, inertia: Vec3) -> Vec3:
    """a_v = -J^-1 (Omega x J Omega) (2.60), rad/s^2; J diagonal (principal axes)."""
    c = Q.cross(omega, (inertia[0] * omega[0], inertia[1] * omega[1], inertia[2] * omega[2]))
    return (-c[0] / inertia[0], -c[1] / inertia[1], -c[2] / inertia[2])


def _torque_acceleration(torque: Vec3, inertia: Vec3) -> Vec3:
    """J^-1 tau, rad/s^2; J diagonal."""
    return (torque[0] / inertia[0], torque[1] / inertia[1], torque[2] / inertia[2])


def _dual_add(a: DualVec, b: DualVec) -> DualVec:
    return (Q.add(a[0], b[0]), Q.add(a[1], b[1]))


def dual_acceleration(a: DualQuat, xi: DualVec, inertia: Vec3, literal: bool = False) -> DualVec:
    """F^_v of (2.59)-(2.60), the torque-free part of the twist rate (an acceleration, not the
    force F_v: S1 item 3); unit a, inertia the diagonal of J in kg m^2.

    Default: a_v - (Omega x v_B) eps, exact because the dual part v_B of xi is the velocity in
    rotating body axes (S1 item 5).  literal=True: (2.60) as printed,
    a_v + (a_v x p_v + Omega x p_v') eps, which sets p_v'' = F_v/m and so leaves out the rotating
    frame's Euler, Coriolis and centripetal terms: it departs from (2.31) once Omega != 0."""
    omega, v_body = xi
    a_v = _gyroscopic(omega, inertia)
    if literal:
        p_v = translation_body(a)
        p_v_rate = Q.sub(v_body, Q.cross(omega, p_v))  # (2.57) solved for p_v'
        return (a_v, Q.add(Q.cross(a_v, p_v), Q.cross(omega, p_v_rate)))
    return (a_v, Q.scale(Q.cross(omega, v_body), -1.0))


def dual_input(a: DualQuat, force_body: Vec3, torque: Vec3, mass: float, inertia: Vec3,
               literal: bool = False) -> DualVec:
    """u^_v of (2.59)-(2.60) for the wrench (force_body = F_v in N, torque tau in N m); unit a.

    Default: J^-1 tau + m^-1 F_v eps.  literal=True: (2.60) as printed,
    J^-1 tau + (J^-1 tau x p_v + m^-1 F_v) eps (see dual_acceleration for why it is not exact)."""
    torque_acc = _torque_acceleration(torque, inertia)
    linear = Q.scale(force_body, 1.0 / mass)
    if literal:
        return (torque_acc, Q.add(Q.cross(torque_acc, translation_body(a)), linear))
    return (torque_acc, linear)


def twist_rate(a: DualQuat, xi: DualVec, force_body: Vec3, torque: Vec3, mass: float,
               inertia: Vec3, literal: bool = False) -> DualVec:
    """d xi/dt = F^_v + u^_v (2.59): Omega' = J^-1 (tau - Omega x J Omega) and, by default,
    v_B' = F_v/m - Omega x v_B, the rigid body of (2.31) in twist form; literal=True sums the
    printed (2.60) terms instead."""
    return _dual_add(dual_acceleration(a, xi, inertia, literal),
                     dual_input(a, force_body, torque, mass, inertia, literal))


def simplified_input(omega: Vec3, force_body: Vec3, torque: Vec3, mass: float,
                     inertia: Vec3) -> DualVec:
    """u^_v = -J^-1 (Omega x J Omega - tau) + m^-1 F_v eps (2.62), the twist rate of the
    simplified model (2.61) with xi = Omega + p_v' eps.  (2.61) drops Omega x v_B, so it matches
    the rigid body only while Omega x v_B = 0 (e.g. no rotation)."""
    return (Q.add(_gyroscopic(omega, inertia), _torque_acceleration(torque, inertia)),
            Q.scale(force_body, 1.0 / mass))
