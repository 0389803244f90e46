"""What a hand-toss law answers every attitude tick, and how that becomes rotor commands.

Both toss laws return a ThrowStep: the thesis method (companion/control/toss.py, §4.3) and the
ArduCopter-like baseline (companion/control/throw_baseline.py), so the THROW mode and the
campaigns run either one the same way.

    thrust      total thrust along body z, N (>= 0)
    torque      body torque, N m
    gate        rotor-speed gate 0..1: rotor i turns at gate * sqrt(f_i / k_T), f_i the rotor
                thrust the mixer gives for (thrust, torque) ((4.56)); 0 = motors stopped
    q_d         the attitude the law steered to (logs, plots)
    upright     the law has brought the body upright
    recovered   the law has finished: the mode may hand over
    values      the law's own diagnostics by name (stages, gates, timers), for logs and telemetry
"""

from __future__ import annotations

from dataclasses import dataclass, field

from companion.control.base import Quat, Vec3


@dataclass(frozen=True, slots=True)
class ThrowStep:
    thrust: float
    torque: Vec3
    gate: float
    q_d: Quat
    upright: bool
    recovered: bool
    values: dict[str, float] = field(default_factory=dict)


def gated_commands(mixer, step: ThrowStep) -> list[float]:
    """Motor commands 0..1 for a ThrowStep: the mixer's rotor thrusts, each rotor's speed scaled
    by the gate (thrust by gate squared, since f = k_T omega^2), through the ESC curve."""
    g2 = min(max(step.gate, 0.0), 1.0) ** 2
    if g2 == 0.0:
        return [0.0] * len(mixer.model.rotors)
    return [mixer.command_from_thrust(g2 * f) for f in mixer.rotor_thrusts(step.thrust, step.torque)]
