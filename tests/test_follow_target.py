"""FOLLOW_TARGET (a ground station's follow-me) over a real socket: the vehicle hears its sender as a
target to follow, in the local frame, and the target filter tracks it."""

import math
import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from vocabulary import geodesy  # noqa: E402
from vehicle_harness import ORIGIN, Harness, MiniGcs  # noqa: E402

FOLLOWER_SYSID = 245  # a second ground station: the one with the follow-me tablet
POS, VEL = 1, 2  # est_capabilities bits


def follow_target(conn, north: float, east: float, up: float, v_ned=(0.0, 0.0, 0.0), caps=POS | VEL):
    lat, lon, alt = geodesy.local_to_geodetic((north, -east, up), ORIGIN)
    conn.mav.follow_target_send(0, caps, round(lat * 1e7), round(lon * 1e7), alt, list(v_ned), [0.0] * 3,
                                [1.0, 0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3, 0)


def test_follow_target_from_a_ground_station_becomes_the_tracked_target(tmp_path):
    with Harness(tmp_path / "state") as h:
        gcs = MiniGcs(h.port)
        gcs.connect()
        tablet = mavutil.mavlink_connection(f"udpout:127.0.0.1:{h.port}", source_system=FOLLOWER_SYSID,
                                            source_component=mavutil.mavlink.MAV_COMP_ID_MISSIONPLANNER)
        vehicle = h.vehicle
        # a report without a valid position (est_capabilities 0) says nothing
        follow_target(tablet, 50.0, 0.0, 0.0, caps=0)
        gcs.pump(0.3)
        assert vehicle.contacts.get(FOLLOWER_SYSID) is None

        def heard():
            c = vehicle.contacts.get(FOLLOWER_SYSID)
            return c is not None and c.follow and c.p is not None

        follow_target(tablet, 10.0, 5.0, 1.0, v_ned=(1.0, 2.0, 0.0))
        gcs.wait_until(heard, 5.0, "the FOLLOW_TARGET sender heard")
        contact = vehicle.contacts.get(FOLLOWER_SYSID)
        assert math.dist(contact.p, (10.0, -5.0, 1.0)) < 0.05  # thesis frame: north, west, up
        assert contact.v == (1.0, -2.0, -0.0) and contact.kind is None
        estimate = h.call(lambda: vehicle.ctx.target.update(vehicle.t, vehicle.contacts))
        assert estimate.sysid == FOLLOWER_SYSID and math.dist(estimate.p, contact.p) < 0.05
        tablet.close()
        gcs.close()
