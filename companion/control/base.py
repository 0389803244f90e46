"""The contract every controller meets (no I/O, no clock: time arrives as dt).

    controller = SomeController(model: VehicleModel, params: dict | None = None)
    output = controller.update(state: VehicleState, ref: Reference, dt: float) -> ControlOutput

Inputs, thesis frame (inertial z up, body z along thrust, q body -> inertial, SI units):
    state.p, state.v        position m, velocity m/s, inertial
    state.q                 attitude quaternion (w, x, y, z), body -> inertial
    state.w                 body angular rate, rad/s
    ref.p, ref.v, ref.a     desired position, velocity, acceleration, inertial
    ref.q_yaw               desired heading as a yaw quaternion q_z (2.44), sign-continuous
    ref.q, ref.w            optional attitude reference and body-rate reference (None: derive
                            the attitude from the force via (2.40)-(2.41))
    ref.thrust              optional thrust with an attitude reference, N (None: |F_u|)
    dt                      seconds since the previous call (for filters and integrators)
Output:
    thrust                  total thrust along body z, N (>= 0)
    torque                  body torque, N m
    q_d                     the desired attitude the controller used (for logs and plots)
    force                   the inertial force F_u it designed, N

Each controller lists its parameters in PARAMS (companion/params.py) so that scenario files
and the MAVLink PARAM protocol reach them by name.
"""

from __future__ import annotations

from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(slots=True)
class VehicleState:
    p: Vec3 = (0.0, 0.0, 0.0)
    v: Vec3 = (0.0, 0.0, 0.0)
    q: Quat = (1.0, 0.0, 0.0, 0.0)
    w: Vec3 = (0.0, 0.0, 0.0)


@dataclass(slots=True)
class Reference:
    p: Vec3 = (0.0, 0.0, 0.0)
    v: Vec3 = (0.0, 0.0, 0.0)
    a: Vec3 = (0.0, 0.0, 0.0)
    q_yaw: Quat = (1.0, 0.0, 0.0, 0.0)
    q: Quat | None = None
    w: Vec3 | None = None
    thrust: float | None = None


@dataclass(slots=True)
class ControlOutput:
    thrust: float
    torque: Vec3
    q_d: Quat = (1.0, 0.0, 0.0, 0.0)
    force: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RotorSpec:
    position: Vec3  # body frame, m
    spin: int  # +1 counter-clockwise seen from above, -1 clockwise


@dataclass(frozen=True)
class VehicleModel:
    """What the onboard software knows of its vehicle (from its configured airframe)."""
    mass: float
    inertia: Vec3
    rotors: tuple[RotorSpec, ...]
    k_thrust: float
    k_torque: float
    max_rotor_thrust: float
    thrust_model_factor: float = 0.0
    motor_time_constant: float = 0.0  # s, first-order rotor-speed lag (0: not known)
    extra: dict = field(default_factory=dict)
