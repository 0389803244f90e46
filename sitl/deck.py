"""A ground target's landing deck: the flat top of a UGV that a vehicle lands on and rides.

    contact = DeckContact(airframe)                         # the vehicle's legs, its penalty constants
    force, torque = contact.forces(state, target.p, target.v, height, radius)
    contact.touching                                        # some point pressed on the deck

The deck is a disc of `radius` m, `height` m above the ground, centred on the target and moving
with it (it translates; its turning is not felt by what stands on it). Each of the vehicle's
contact points (legs and tops, sitl/airframe.py) inside the disc and below its top (by at most
`height`: a point deeper in came from the side) is pushed up by a penalty spring-damper and
dragged by regularised Coulomb friction on its slip relative to the deck's velocity, so a vehicle
that comes down on a moving deck is carried at the deck's speed. The result is an external force
(inertial) and torque (body) that the world hands to the body's step (sitl/body.py), computed at
the start of each physics step and held over it: both the compiled and the Python steps take it,
and so does JSBSim. Held over a step, the contact is explicit, so it is softer than the built-in
ground's (a few millimetres of sink at rest, critically damped), stable at the world's 1-4 ms steps.
"""

from __future__ import annotations

import math

from sitl.body import G, RigidState

DECK_REST_PENETRATION = 0.002  # m: static sink of a vehicle resting on its legs on the deck
DECK_DAMPING_RATIO = 1.0       # per point: critically damped
DECK_FRICTION = 0.8            # Coulomb coefficient (a rubber mat)
DECK_SLIP_TIME = 0.02          # s: viscous regularisation; a slide relative to the deck stops this fast

_NONE = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


class DeckContact:
    def __init__(self, airframe):
        self.points = airframe.contact_points()
        self.reach = max(math.sqrt(x * x + y * y + z * z) for x, y, z in self.points)
        legs = len(airframe.rotors)
        m = airframe.mass
        self.k = m * G / (legs * DECK_REST_PENETRATION)
        self.c = 2.0 * DECK_DAMPING_RATIO * math.sqrt(self.k * m / legs)
        self.c_slip = m / (legs * DECK_SLIP_TIME)
        self.touching = False

    def forces(self, state: RigidState, centre, deck_v, height: float, radius: float):
        """(force inertial N, torque body N m) of the deck on the vehicle now; sets `touching`."""
        px, py, pz = state.p
        reach = self.reach
        self.touching = False
        if pz - reach > height or math.hypot(px - centre[0], py - centre[1]) > radius + reach:
            return _NONE
        qw, qx, qy, qz = state.q
        r00, r01, r02 = 1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy)
        r10, r11, r12 = 2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx)
        r20, r21, r22 = 2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
        wx, wy, wz = state.w
        ox, oy, oz = r00 * wx + r01 * wy + r02 * wz, r10 * wx + r11 * wy + r12 * wz, r20 * wx + r21 * wy + r22 * wz
        vx, vy, vz = state.v
        fx = fy = fz = tx = ty = tz = 0.0
        for bx, by, bz in self.points:
            rx, ry, rz = r00 * bx + r01 * by + r02 * bz, r10 * bx + r11 * by + r12 * bz, r20 * bx + r21 * by + r22 * bz
            depth = height - (pz + rz)
            if not 0.0 < depth <= height or math.hypot(px + rx - centre[0], py + ry - centre[1]) > radius:
                continue
            # the point's velocity v + (R w) x r, relative to the deck
            sx, sy = vx + oy * rz - oz * ry - deck_v[0], vy + oz * rx - ox * rz - deck_v[1]
            normal = self.k * depth - self.c * (vz + ox * ry - oy * rx)
            if normal <= 0.0:
                continue
            self.touching = True
            slip = math.hypot(sx, sy)
            drag = min(DECK_FRICTION * normal, self.c_slip * slip) / slip if slip > 1e-12 else 0.0
            gx, gy = -drag * sx, -drag * sy
            fx, fy, fz = fx + gx, fy + gy, fz + normal
            tx, ty, tz = tx + ry * normal - rz * gy, ty + rz * gx - rx * normal, tz + rx * gy - ry * gx
        if not self.touching:
            return _NONE
        # the torque into body axes: R^T tau
        return (fx, fy, fz), (r00 * tx + r10 * ty + r20 * tz, r01 * tx + r11 * ty + r21 * tz,
                              r02 * tx + r12 * ty + r22 * tz)
