"""THROW end to end over MAVLink, as a user flies it: `quatstack up` with a toss scenario starts the
simulator (the hand holds the vehicle) and the companion process; a ground station uploads a
mission, selects THROW, arms; one second later the simulated hand throws the vehicle; the companion
process detects the launch, recovers, hands over to the mission, and the ground station sees every
stage (STATUSTEXT and the THR_STAGE NAMED_VALUE_INT) and the mission's progress.  Once with the
product's pymavlink ground station, once with MAVSDK (a custom mode: DO_SET_MODE through MAVSDK's
mavlink_direct plugin, as `quatstack gcs --client mavsdk mode THROW` sends it)."""

import asyncio
import math
import time
from pathlib import Path

import pytest

from missions.gcs_client import GcsClient  # noqa: E402
from missions.launcher import Launch  # noqa: E402
from missions.mission_files import PlanItem  # noqa: E402
from missions.scenario import SCENARIO_DIR, load_scenario  # noqa: E402
from vocabulary import geodesy, px4_modes  # noqa: E402
from mavsdk_session import run_session  # noqa: E402

REL_ALT = 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT
NAV_WAYPOINT = 16
THROW, MISSION = px4_modes.encode(13, 0), px4_modes.encode(4, 4)
STAGES = ("Throw: launched", "Throw: recovering", "Throw: recovered", "Throw: handed over to MISSION")


def toss_scenario(tmp_path) -> Path:
    """The built-in toss with TH_NEXT_MODE 2: after the recovery the uploaded mission flies."""
    text = (SCENARIO_DIR / "toss.toml").read_text()
    text = text.replace('estimator = "ins"', 'estimator = "ins"\n\n[vehicles.params]\nTH_NEXT_MODE = 2')
    path = tmp_path / "toss_mission.toml"
    path.write_text(text)
    assert "TH_NEXT_MODE" in text
    return path


class Station(GcsClient):
    """The product's ground station, keeping every message it hears and waiting on them."""

    def __init__(self, port: int):
        super().__init__(f"udpin:127.0.0.1:{port}", sysid=1, timeout=20.0)
        self.received = []
        self._on_message = lambda msg, now: self.received.append(msg)

    def wait_until(self, done, seconds: float, what: str) -> None:
        for _ in self._pump(time.monotonic() + seconds):
            if done():
                return
        raise AssertionError(f"{what}: not within {seconds} s; the vehicle said {self.state.statustexts[-6:]}")

    def said(self, words: str) -> bool:
        return any(words in text for text in self.state.statustexts)


def mission(origin) -> list[PlanItem]:
    """Two waypoints 2 m above home (the arming point, in the hand), 3 m apart."""
    items = []
    for seq, (north, east) in enumerate(((3.0, 0.0), (3.0, 3.0))):
        lat, lon, _ = geodesy.local_to_geodetic((north, -east, 0.0), origin)
        items.append(PlanItem(seq, REL_ALT, NAV_WAYPOINT, int(seq == 0), 1, 0.0, 0.5, 0.0, math.nan, lat, lon, 2.0))
    return items


def test_pymavlink_ground_station_arms_in_throw_and_follows_the_throw_into_the_mission(tmp_path):
    path = toss_scenario(tmp_path)
    origin = load_scenario(path).origin
    with Launch(path, gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state") as launch:
        with Station(launch.gcs_port) as gcs:
            assert gcs.wait_ready(30.0), "pre-arm checks never passed"
            gcs.upload_mission(mission(origin))
            name, confirmed = gcs.set_mode("THROW")  # by name, as `quatstack gcs mode THROW`
            assert confirmed and gcs.state.custom_mode == THROW  # disarmed: selected, shown
            assert gcs.arm()
            for words in STAGES:
                gcs.wait_until(lambda: gcs.said(words), 30.0, words)
            gcs.wait_until(lambda: gcs.state.custom_mode == MISSION, 10.0, "MISSION in the HEARTBEAT")
            gcs.wait_until(lambda: 1 in gcs.state.reached, 40.0, "the mission's last waypoint")
            assert launch.alive(), launch.exited()
    stages = [m.value for m in gcs.received if m.get_type() == "NAMED_VALUE_INT" and m.name == "THR_STAGE"]
    gammas = [m.value for m in gcs.received if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "THR_GMU"]
    order = [s for i, s in enumerate(stages) if i == 0 or s != stages[i - 1]]
    # waiting, launched, recovering, recovered, handed over, in order; free fall lasts a tenth of a second
    # of simulated time, under one NAMED_VALUE period in lockstep (its STATUSTEXT says it)
    assert order == sorted(order) and {1, 2, 4, 5, 6} <= set(order), order
    assert max(gammas) > 0.9  # gamma_mu (4.55) rose with the push
    texts = gcs.state.statustexts
    assert [texts.index(next(t for t in texts if w in t)) for w in STAGES] == sorted(
        texts.index(next(t for t in texts if w in t)) for w in STAGES)


def test_mavsdk_selects_throw_by_mavlink_direct_and_sees_the_recovery(tmp_path):
    mavsdk = pytest.importorskip("mavsdk.asyncio")  # noqa: F841
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from missions.gcs_mavsdk import MavsdkGcs
    path = toss_scenario(tmp_path)
    origin = load_scenario(path).origin

    async def fly(port: int) -> list[str]:
        async with MavsdkGcs(f"udpin:127.0.0.1:{port}", timeout=20.0) as gcs:
            telemetry = TelemetryAsync(gcs.system)
            texts: list[str] = []

            async def follow():
                async for text in telemetry.subscribe_status_text():
                    texts.append(text.text)

            follower = asyncio.create_task(follow())
            try:
                async for health in telemetry.subscribe_health():
                    if health.is_armable:
                        break
                await gcs.upload(mission(origin))  # mission_raw
                (main, sub), confirmed = await gcs.set_mode("THROW")
                assert (main, sub) == (13, 0) and confirmed
                await ActionAsync(gcs.system).arm()
                for _ in range(600):
                    if any("handed over" in t for t in texts):
                        break
                    await asyncio.sleep(0.05)
                async for in_air in telemetry.subscribe_in_air():
                    assert in_air
                    break
            finally:
                follower.cancel()
            return texts

    with Launch(path, gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state") as launch:
        texts = run_session(lambda: fly(launch.gcs_port), 90.0)
        assert launch.alive(), launch.exited()
    for words in STAGES:
        assert any(words in t for t in texts), (words, texts)
