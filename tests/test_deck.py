"""The landing deck on a ground target (sitl/deck.py): a vehicle on it rides along on either physics
step, and one that lands on the moving deck is judged landed when its mode tells the landing
detector the deck's velocity (companion/landing_detector.py), and not otherwise."""

import math

import pytest

import sitl.quadrotor as quadrotor
from companion.control.base import Reference
from companion.landing_detector import PARAMS as DETECTOR_PARAMS, LandingDetector
from companion.modes.base import Mode
from companion.modes.registry import MODES
from companion.params import ParamSet
from companion.reference import yaw_quaternion
from companion.reports import ACCEPTED, LandedState
from conftest import Flight
from sitl.body import RigidState
from sitl.scenario import build_world, world_from_dict
from sitl.world import resting_height

DECK = {"deck_height": 0.25, "deck_radius": 0.5}


def deck_world(airframe="thesis_quad", velocities=((1.0, 0.5, 0.0), (4.0, 0.0, 0.5))):
    """A vehicle resting on the deck of a UGV that starts, turns a corner and drives on."""
    from sitl.airframe import load_airframe
    z = DECK["deck_height"] + resting_height(load_airframe(airframe))
    return build_world(world_from_dict({"vehicles": [{"airframe": airframe, "position": [0.0, 0.0, z]}],
                                        "targets": [{**DECK, "velocities": [list(v) for v in velocities]}]}, "deck"))


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.skipif(
    not quadrotor.COMPILED, reason="the compiled physics step is not built"))])
@pytest.mark.parametrize("airframe", ["thesis_quad", "crazyflie"])
def test_a_vehicle_on_the_deck_is_carried_at_the_ugvs_velocity(compiled, airframe):
    world = deck_world(airframe)
    vehicle, ugv = world.vehicles[0], world.targets[0]
    vehicle.body = quadrotor.Quadrotor(vehicle.airframe, vehicle.body.state, compiled=compiled)
    offsets = []
    for _ in range(8000):  # 8 s: at rest, 0.5 m/s north, then 0.5 m/s west (a velocity step each)
        world.step()
        s = vehicle.body.state
        offsets.append(math.hypot(s.p[0] - ugv.p[0], s.p[1] - ugv.p[1]))
    s = vehicle.body.state
    assert ugv.p[0] == pytest.approx(1.5) and ugv.p[1] == pytest.approx(2.0)  # it went 3.5 m
    assert vehicle.on_deck == 0 and world.in_contact(vehicle)
    assert max(offsets) < 0.05  # each velocity step slides it a little (friction 0.8 g), no more
    assert math.dist(s.v, ugv.v) < 0.01
    assert s.p[2] == pytest.approx(DECK["deck_height"] + resting_height(vehicle.airframe), abs=0.005)
    assert [e for _, e in vehicle.events] == ["touchdown"]  # on the deck from the start, never off it


def test_a_vehicle_beside_the_deck_or_above_it_is_not_touched():
    world = deck_world(velocities=())
    vehicle = world.vehicles[0]
    vehicle.body.set_state(RigidState((0.9, 0.0, 0.2)))  # beside the deck, below its top: falls to the ground
    world.run(1.0)
    assert vehicle.on_deck is None and vehicle.body.in_contact
    assert vehicle.body.state.p[2] == pytest.approx(resting_height(vehicle.airframe), abs=0.005)


def test_the_landing_detector_judges_speed_relative_to_the_deck_it_was_told_of():
    detector = LandingDetector(ParamSet(DETECTOR_PARAMS), hover_thrust=10.0)
    riding = RigidState((0.0, 0.0, 0.3), (0.8, 0.3, 0.0))
    assert not any(detector.settled(t / 10, riding, 0.2, 2.0) for t in range(20))  # 0.85 m/s over the ground
    detector.landing_on((0.8, 0.3, 0.0))
    assert [detector.settled(t / 10, riding, 0.2, 2.0) for t in range(7)] == [False] * 5 + [True] * 2
    detector.restart()  # another landing (a failsafe LAND): the ground again
    assert detector.surface_v is None and not detector.settled(1.0, riding, 0.2, 2.0)


class DeckLand(Mode):
    """Test-only: come over the tracked target (ctx.target), hover, then descend onto it at its
    velocity; TELL: give the landing detector the deck's velocity."""
    NAME = "DECK_LAND"
    PX4 = (12, 7)
    SELECTABLE = True
    TELL = True
    APPROACH = 1.0  # s: time constant of closing the offset to the target
    HOVER = 4.0  # s over the deck before coming down
    DESCENT = 0.4  # m/s

    def enter(self, **args):
        ctx = self.ctx
        ctx.ensure_references()
        ctx.detector.restart()
        self.t0, self.z0 = ctx.t, ctx.state.p[2]
        self.offset = None
        return ACCEPTED

    def is_landing(self) -> bool:
        return True

    def run(self, t, state):
        ctx = self.ctx
        estimate = ctx.target.update(t, ctx.contacts)
        if estimate is None:
            return ctx.track(t, state.p)
        if self.offset is None:
            self.offset = (state.p[0] - estimate.p[0], state.p[1] - estimate.p[1])
        fade = math.exp(-(t - self.t0) / self.APPROACH)
        ox, oy = self.offset[0] * fade, self.offset[1] * fade
        down = max(0.0, t - self.t0 - self.HOVER)
        z = max(self.z0 - self.DESCENT * down, ctx.home[2] - 1.0)  # below the deck: it settles on it
        vz = -self.DESCENT if down > 0.0 and z > ctx.home[2] - 1.0 else 0.0
        if self.TELL:
            ctx.detector.landing_on(estimate.v)
        return Reference((estimate.p[0] + ox, estimate.p[1] + oy, z),
                         (estimate.v[0] - ox / self.APPROACH, estimate.v[1] - oy / self.APPROACH, vz),
                         q_yaw=yaw_quaternion(0.0))


class DeckLandUntold(DeckLand):
    NAME = "DECK_LAND_UNTOLD"
    PX4 = (12, 8)
    TELL = False


@pytest.mark.parametrize("mode", [DeckLand, DeckLandUntold])
def test_a_landing_on_the_moving_deck_is_landed_only_when_the_detector_knows_the_decks_speed(mode):
    ugv = {**DECK, "position": [1.0, 1.0], "velocities": [[3.0, 0.8, 0.0]],
           "report_noise": 0.05}
    f = Flight(modes=(*MODES, mode), targets=[ugv], params={"VEH_LAND_TIME": 0.5})
    v, world = f.v, f.world
    f.take_off(2.0)
    assert v.set_mode(mode.NAME).ok
    landed = f.run(16.0, lambda: not v.armed)
    target = world.targets[0]
    if not mode.TELL:  # 0.8 m/s over the ground is more than VEH_LAND_VXY: still "landing"
        assert not landed and v.armed and v.landed_state == LandedState.LANDING
        assert world.vehicles[0].on_deck == 0  # it is on the deck all the same
        return
    assert landed and "Landed" in f.texts() and "Landed: disarmed" in f.texts()
    assert v.landed_state == LandedState.ON_GROUND and not v.in_air
    f.run(3.0)  # disarmed, it rides on
    s = f.sim.body.state
    assert world.vehicles[0].on_deck == 0
    assert math.hypot(s.p[0] - target.p[0], s.p[1] - target.p[1]) < 0.15
    assert math.dist(s.v, target.v) < 0.02
