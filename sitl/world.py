"""The simulated world: N vehicles and M ground targets, wind, impulses and shoves, one clock.

The world owns time.  `step()` advances one fixed physics step (1 kHz by default) holding each
vehicle's last motor commands; whoever flies the vehicles (the in-process runner, or the HIL
server of a later issue) sets `vehicle.commands` between steps.  Deterministic for a seed.

A vehicle added with a hand (sitl/hand.py) is held by it: its body is a HeldBody that the hand
moves until it lets go; `SimVehicle.armed_at` tells the hand when the flight stack armed (the
bridges call `set_armed`).  Vehicles without a hand step exactly as before.

`World(sleep=True)` (the default) lets built-in bodies that rest on the ground with their motors
off fall asleep (sitl/quadrotor.py: no integration until a command, a force, wind or a shove
wakes them); `sleep=False` integrates every body at every step.  JSBSim bodies never sleep.

`world.faults` (sitl/faults.py) holds the injected faults: a failed motor changes the commands the
body is stepped with here; the sensor faults and link cuts are applied where the sensors are read
(the HIL server, the local bridge, the runner).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sitl.airframe import Airframe
from sitl.battery import Battery
from sitl.body import RigidState
from sitl.deck import DeckContact
from sitl.disturbances import Impulse, Shove, Wind
from sitl.faults import Faults
from sitl.hand import Hand, HeldBody
from sitl.quadrotor import Quadrotor
from sitl.sensors import Barometer, Gps, Imu, Mocap
from sitl.targets import GroundTarget


CONTACT_DEBOUNCE = 0.1  # s
_ZERO = (0.0, 0.0, 0.0)


def make_body(airframe: Airframe, state: RigidState, dt: float, sleep: bool = True):
    """The physics back end the airframe asks for (`sleep`: built-in bodies may sleep at rest)."""
    if airframe.physics == "jsbsim":
        from sitl.jsbsim_body import JSBSimBody  # imported lazily: JSBSim loads slowly
        return JSBSimBody(airframe, state, dt=dt)
    return Quadrotor(airframe, state, sleep=sleep)


def resting_height(airframe: Airframe) -> float:
    """Centre-of-mass height of a level vehicle resting on its legs (built-in contact model)."""
    from sitl.quadrotor import CONTACT_REST_PENETRATION
    lowest = min(z for _, _, z in airframe.contact_points())
    return -lowest - CONTACT_REST_PENETRATION


@dataclass
class SimVehicle:
    name: str
    airframe: Airframe
    body: object
    imu: Imu
    mocap: Mocap | None = None
    gps: Gps | None = None
    baro: Barometer | None = None
    battery: Battery | None = None
    commands: list = field(default_factory=list)
    events: list = field(default_factory=list)  # (t, "touchdown" | "liftoff" | "release")
    hand: Hand | None = None  # holds the vehicle (body is then a HeldBody) until it lets go
    armed_at: float | None = None  # world time at which the flight stack armed; None: disarmed
    was_in_contact: bool = False  # ground or deck, as the touchdown / lift-off events last said
    deck: DeckContact | None = None  # its contact with the ground targets' decks (worlds with decks)
    on_deck: int | None = None  # the target whose deck it stood on in the last step
    _change_since: float | None = None  # when the contact state started to differ

    def set_armed(self, armed: bool, t: float) -> None:
        """The flight stack's arming state at world time t (the bridges report every answer)."""
        if not armed:
            self.armed_at = None
        elif self.armed_at is None:
            self.armed_at = t


class World:
    def __init__(self, dt: float = 0.001, seed: int = 0, wind: Wind | None = None, sleep: bool = True):
        self.dt = dt
        self.sleep = sleep  # resting built-in bodies may sleep (module docstring)
        self.t = 0.0
        self.steps = 0
        self.seed = seed
        self.vehicles: list[SimVehicle] = []
        self.targets: list[GroundTarget] = []
        self.wind = wind or Wind()
        self.impulses: list[Impulse] = []
        self.shoves: list[Shove] = []
        self.decks: list[GroundTarget] = []  # the targets with a landing deck
        self.faults = Faults(seed=seed)  # injected faults (sitl/faults.py): the scenario's and the SIM_* ones

    def sensor_seed(self, vehicle_index: int, sensor: int) -> int:
        """Independent, reproducible stream per (vehicle, sensor)."""
        return hash((self.seed, vehicle_index, sensor)) & 0xFFFFFFFF

    def target_seed(self, target_index: int) -> int:
        """Independent, reproducible stream for ground target j's report noise."""
        return hash((self.seed, -1 - target_index, 0)) & 0xFFFFFFFF

    def add_vehicle(self, airframe: Airframe, state: RigidState | None = None, name: str = "",
                    imu: dict | None = None, mocap: dict | None = None, gps: dict | None = None,
                    baro: dict | None = None, battery: dict | None = None, hand: Hand | None = None) -> SimVehicle:
        """A vehicle at `state` (default: resting at the origin), or held by `hand` at its start."""
        i = len(self.vehicles)
        if hand is not None:
            state = hand.profile.start.state
        state = state or RigidState(p=(0.0, 0.0, resting_height(airframe)))
        vehicle = SimVehicle(
            name=name or f"vehicle{i + 1}", airframe=airframe, body=make_body(airframe, state, self.dt, self.sleep),
            imu=Imu(self.sensor_seed(i, 0), **(imu or {})),
            mocap=Mocap(self.sensor_seed(i, 1), **mocap) if mocap is not None else None,
            gps=Gps(self.sensor_seed(i, 2), **gps) if gps is not None else None,
            baro=Barometer(self.sensor_seed(i, 3), **baro) if baro is not None else None,
            battery=Battery(**battery) if battery is not None else None,
            commands=[0.0] * len(airframe.rotors), hand=hand)
        if hand is not None:
            vehicle.body = HeldBody(vehicle.body, hand, vehicle, self.steps)
        vehicle.was_in_contact = vehicle.body.in_contact
        self.vehicles.append(vehicle)
        return vehicle

    def add_target(self, target: GroundTarget) -> GroundTarget:
        self.targets.append(target)
        if target.deck_height > 0.0:
            self.decks.append(target)
        return target

    def in_contact(self, vehicle: SimVehicle) -> bool:
        """On the ground or on a target's deck."""
        return vehicle.body.in_contact or vehicle.on_deck is not None

    def step(self) -> None:
        t, dt = self.t, self.dt
        wind = self.wind.step(t, dt)
        decks = self._deck_states()
        for i, vehicle in enumerate(self.vehicles):
            self._step_vehicle(i, vehicle, t, dt, wind, decks)
        for target in self.targets:
            target.step(t, dt)
        self.steps += 1
        self.t = self.steps * dt  # no drift from repeated addition

    # Vehicle by vehicle: n steps of one vehicle, then of the next (the HIL server integrates each
    # vehicle as soon as its flight stack answers).  The vehicles do not interact and the wind
    # does not depend on them, so begin_steps(n), step_vehicle(i, plan) for every i, then
    # end_steps(plan) is bit for bit what n calls of step() do.  A world with decks moves its
    # targets in begin_steps (a vehicle on a deck feels where the deck is at each step).
    def begin_steps(self, n: int) -> list:
        """The plan of the next n steps: (t, wind, decks) each, the wind drawn in step order; decks:
        where the targets' decks are at each step (None: no decks)."""
        dt, plan = self.dt, []
        for k in range(n):
            t = self.t if k == 0 else (self.steps + k) * dt
            decks = self._deck_states()
            plan.append((t, self.wind.step(t, dt), decks))
            if decks is not None:
                for target in self.targets:
                    target.step(t, dt)
        return plan

    def step_vehicle(self, i: int, plan: list) -> None:
        """Integrate vehicle i over the planned steps (the clock does not move: end_steps)."""
        vehicle, dt = self.vehicles[i], self.dt
        for t, wind, decks in plan:
            self._step_vehicle(i, vehicle, t, dt, wind, decks)

    def end_steps(self, plan: list) -> None:
        """After every vehicle's step_vehicle(plan): the targets' steps (unless begin_steps made
        them) and the clock."""
        dt = self.dt
        for t, _, decks in plan:
            if decks is None:
                for target in self.targets:
                    target.step(t, dt)
            self.steps += 1
            self.t = self.steps * dt

    def _deck_states(self):
        """(position, velocity) of every target now, for the decks; None in a world without decks."""
        return [(target.p, target.v) for target in self.targets] if self.decks else None

    def _step_vehicle(self, i: int, vehicle: SimVehicle, t: float, dt: float, wind, decks=None) -> None:
        force = torque = _ZERO
        for imp in self.impulses:
            if imp.vehicle == i and imp.active(t):
                force = tuple(a + b for a, b in zip(force, imp.force))
                torque = tuple(a + b for a, b in zip(torque, imp.torque))
        body = vehicle.body
        if decks is not None:
            force, torque = self._on_decks(vehicle, force, torque, decks)
        commands = self.faults.motors(i, t, vehicle.commands) if self.faults else vehicle.commands
        body.step(dt, commands, wind, force, torque)
        for shove in self.shoves:
            if shove.vehicle == i:
                delta = shove.increment(t, dt, body.state.v)
                if delta is not None:
                    s = body.state
                    s.p = (s.p[0] + delta[0], s.p[1] + delta[1], s.p[2] + delta[2])
                    body.set_state(s)
        contact = body.in_contact or vehicle.on_deck is not None
        if contact != vehicle.was_in_contact or vehicle._change_since is not None:
            self._debounce_contact(vehicle, contact, t + dt)

    def _on_decks(self, vehicle: SimVehicle, force, torque, decks):
        """The decks' push and friction (sitl/deck.py), added to the step's external force and torque."""
        if vehicle.deck is None:
            vehicle.deck = DeckContact(vehicle.airframe)
        vehicle.on_deck = None
        if getattr(vehicle.body, "held", False):  # in a hand: the hand holds it, not a deck
            return force, torque
        state = vehicle.body.state
        for j, (target, (p, v)) in enumerate(zip(self.targets, decks)):
            if target.deck_height <= 0.0:
                continue
            f, tau = vehicle.deck.forces(state, p, v, target.deck_height, target.deck_radius)
            if vehicle.deck.touching:
                vehicle.on_deck = j
                force = (force[0] + f[0], force[1] + f[1], force[2] + f[2])
                torque = (torque[0] + tau[0], torque[1] + tau[1], torque[2] + tau[2])
        return force, torque

    @staticmethod
    def _debounce_contact(vehicle: SimVehicle, contact: bool, now: float) -> None:
        """Report touchdown/lift-off once the new contact state has lasted CONTACT_DEBOUNCE
        (a landing's small rebounds are not lift-offs); the event carries the first instant."""
        if contact == vehicle.was_in_contact:
            vehicle._change_since = None
            return
        if vehicle._change_since is None:
            vehicle._change_since = now
        if now - vehicle._change_since >= CONTACT_DEBOUNCE - 1e-9:
            vehicle.events.append((vehicle._change_since, "touchdown" if contact else "liftoff"))
            vehicle.was_in_contact = contact
            vehicle._change_since = None

    def run(self, seconds: float) -> None:
        for _ in range(int(round(seconds / self.dt))):
            self.step()


def finite_state(state: RigidState) -> bool:
    return all(math.isfinite(v) for v in (*state.p, *state.v, *state.q, *state.w))
