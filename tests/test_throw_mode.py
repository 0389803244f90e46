"""The THROW mode (companion/modes/throw.py): entered from a ground station over MAVLink and from
`quatstack gcs mode THROW`, its stages on the wire (STATUSTEXT, NAMED_VALUE_INT THR_STAGE), the
disarm of a vehicle never thrown, and flights in-process: thrown upside down, propellers down,
spinning 3 rev/s about yaw and tumbling at 720 deg/s, the AR.Drone 2 recovers and hands over."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).parent))

from companion.modes import throw as throw_mode  # noqa: E402
from companion.onboard import Onboard  # noqa: E402
from companion.quat import rotate  # noqa: E402
from companion.tick import OnboardTick  # noqa: E402
from companion.vehicle import Vehicle  # noqa: E402
from conftest import ORIGIN  # noqa: E402
from firmware_bridge.local import LocalSim  # noqa: E402
from missions import gcs_cli  # noqa: E402
from missions.runner import vehicle_model  # noqa: E402
from missions.scenario import scenario_from_dict  # noqa: E402
from sitl.scenario import build_world  # noqa: E402
from vehicle_harness import Harness, MiniGcs  # noqa: E402
from vocabulary import px4_modes  # noqa: E402

THROW = px4_modes.encode(throw_mode.THROW_MAIN, 0)


def test_a_ground_station_selects_throw_by_name_and_number_and_sees_its_stages(tmp_path):
    with Harness(tmp_path / "state", params={"TH_WAIT_TOUT": 3.0}) as h:
        g = MiniGcs(h.port)
        try:
            g.connect()
            g.wait_until(lambda: not h.vehicle.prearm_failures(), 5.0, "ready")
            # `quatstack gcs mode THROW`, disarmed: shown, and entered on arming
            assert gcs_cli.main(["gcs", "--connect", f"udpout:127.0.0.1:{h.port}", "mode", "THROW"]) == 0
            assert h.vehicle.selected == "THROW" and not h.vehicle.armed
            assert g.command(400, 1) == 0  # arm
            hb = g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.base_mode & 128)
            assert hb.custom_mode == THROW and h.vehicle.mode == "THROW"
            g.wait("NAMED_VALUE_INT", lambda m: m.name == "THR_STAGE" and m.value == throw_mode.WAITING)
            g.wait("NAMED_VALUE_FLOAT", lambda m: m.name == "THR_GMU" and m.value < 1e-3)
            g.wait_text("Throw: waiting")
            # nobody throws it: disarmed after TH_WAIT_TOUT (flight clock)
            g.wait_text("Throw: not thrown within 3 s: disarmed", timeout=20.0)
            g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and not m.base_mode & 128)
            # armed on the ground, then DO_SET_MODE with its number; disarming while it waits works
            assert g.command(400, 1) == 0
            g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.base_mode & 128)
            assert g.set_mode(throw_mode.THROW_MAIN, 0) == 0
            g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.custom_mode == THROW)
            assert g.command(400, 0) == 0 and not h.vehicle.armed
        finally:
            g.close()


class Thrown:
    """An AR.Drone 2 released in the air at t = 0 with motors stopped, armed in THROW: the throw's
    free flight after the hand let go (the in-process tick on the local bridge, motion capture).
    No push precedes it, so the drop rule starts the motors: TH_DROP_H = 0.05 m makes that the
    0.1 s after the release that TH_REL_TIME gives a throw."""

    def __init__(self, attitude_deg=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 4.0),
                 height=1.5, params=None):
        sc = scenario_from_dict({"origin": list(ORIGIN), "vehicles": [{
            "airframe": "ardrone2", "position": [0.0, 0.0, height], "attitude_deg": list(attitude_deg),
            "rates": list(rates), "velocity": list(velocity), "motors_spinning": False,
            "mocap": {"rate": 100.0}}]}, "thrown")
        self.world = build_world(sc)
        self.sim = self.world.vehicles[0]
        self.bridge = LocalSim(self.world, sc.control_rate, ORIGIN).bridge(0)
        self.onboard = Onboard(vehicle_model(sc.vehicles[0].airframe), "sliding_mode", "mocap")
        self.v = Vehicle(self.onboard.model, {"TH_DROP_H": 0.05, **(params or {})})
        self.v.home = (0.0, 0.0, 0.0)  # armed on the ground before it was picked up
        self.tick = OnboardTick(self.onboard, self.v)
        self.rate = sc.control_rate
        self.lowest = height
        assert self.v.manager.start_scripted("THROW").ok

    def fly(self, seconds):
        for _ in range(int(seconds * self.rate)):
            frame = self.bridge.sense()
            self.bridge.answer(self.tick.commands(frame), self.v.armed)
            self.lowest = min(self.lowest, self.sim.body.state.p[2])
        return self

    @property
    def mode(self):
        return self.v.modes["THROW"]


def tilt_deg(q) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, rotate(q, (0.0, 0.0, 1.0))[2]))))


THROWS = {
    "upside_down": dict(attitude_deg=(180.0, 0.0, 0.0)),
    "propellers_down_tilted": dict(attitude_deg=(160.0, 25.0, 40.0)),
    "yaw_spin_3_rev_s": dict(attitude_deg=(20.0, -15.0, 0.0), rates=(0.0, 0.0, 6.0 * math.pi)),
    "tumble_720_deg_s": dict(attitude_deg=(30.0, 0.0, 0.0), rates=(4.0 * math.pi / math.sqrt(2.0),
                                                                   4.0 * math.pi / math.sqrt(2.0), 0.0)),
}


# Open: these two recover and hand over, but touch the ground first (released at 1.5 m, 4 m/s up).
# Upside down, F_min (>= alpha_a m, or the attitude term never engages) pushes it down while it turns,
# and the turn overshoots (the Table 4.4 K_d2/K_p switches the sliding mode late), so the braking
# thrust goes to the roll torque (the mixer's attitude priority).  Spinning, the tilt torque the
# law asks for against the spin's gyroscopic stiffness leaves the collective about the weight.
TOUCHES_DOWN = pytest.mark.xfail(strict=True, reason="open: touches the ground before it recovers (see above)")


@pytest.mark.parametrize("name", [pytest.param(n, marks=TOUCHES_DOWN if n in ("upside_down", "yaw_spin_3_rev_s")
                                               else ()) for n in THROWS])
def test_thrown_in_any_attitude_the_ar_drone_recovers_and_hands_over(name):
    f = Thrown(**THROWS[name]).fly(15.0)
    s = f.sim.body.state
    timeline = f.mode.timeline
    assert "recovered" in timeline and "handed_over" in timeline, timeline
    assert f.v.mode == "HOLD" and f.v.armed
    assert f.lowest > 0.1  # never reached the ground
    assert tilt_deg(s.q) < 5.0 and math.hypot(*s.w) < 0.5  # hovering...
    assert f.mode.z_hold >= 1.5 and s.p[2] > 1.2  # ... aiming at the throw's highest point, not far below it
    order = [timeline[k] for k in ("motors_on", "recovering", "recovered", "handed_over")]
    assert order == sorted(order)
