"""The same ground-station jobs through MAVSDK's native v4 binding (`--client mavsdk`).

    async with MavsdkGcs(connect, sysid=None, timeout=10.0, log=print) as gcs:
        await gcs.upload(items)         # mission_raw.upload_mission (MISSION_ITEM_INT, x/y degE7)
        await gcs.download() -> items   # mission_raw.download_mission
        await gcs.clear()               # mission_raw.clear_mission
        await gcs.start()               # mission_raw.start_mission (MAVSDK picks the command)
        await gcs.arm(force) / disarm() # action.arm / arm_force / disarm
        await gcs.set_mode(name) -> (main, sub), confirmed   # DO_SET_MODE through MavlinkDirect
        await gcs.monitor(duration, on_line)  # telemetry + mission progress subscriptions
        await gcs.import_plan_text(text) -> MAVSDK's own reading of a .plan (for cross-checks)

    run_mavsdk(args, mission) -> exit status, for missions/gcs_cli.py

Asyncio, as MAVSDK's binding is.  The connection string uses pymavlink's grammar like every
other here and is translated (`mavsdk_url`): udpin:H:P -> udpin://H:P, udpout: -> udpout://,
tcp: -> tcpout://, tcpin: -> tcpin://, /dev/ttyX:BAUD -> serial:///dev/ttyX:BAUD (udpbcast: has no
MAVSDK equivalent and is refused).  MAVSDK finds a vehicle by a HEARTBEAT from component 1 and
then asks it for AUTOPILOT_VERSION; a vehicle that does not answer commands (COMMAND_ACK) makes
MAVSDK's calls time out.  MAVSDK's failures (MissionRawError, ActionError) become GcsError naming
MAVSDK's result.

Modes: MAVSDK's `action` and `offboard` plugins select only the modes MAVSDK knows by name; a
custom mode of the companion's own (THROW, ...) is selected with MAV_CMD_DO_SET_MODE sent through
MAVSDK's `mavlink_direct` plugin (`send_command`: COMMAND_LONG as JSON, retried until its
COMMAND_ACK), and confirmed from the HEARTBEAT's custom_mode heard through the same plugin.
"""

from __future__ import annotations

import asyncio
import math
import sys
import time
from typing import Callable

from missions.gcs_client import GcsError, GcsTimeout, GcsUsageError, check_connection, parse_mode
from missions.mission_files import Mission, PlanItem, format_wpl, write_mission

from vocabulary import px4_modes

DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_RESULT_ACCEPTED = 176, 1, 0
MAVSDK_STARTUP_S = 3.0  # MAVSDK's first calls wait for AUTOPILOT_VERSION and its own handshakes


_MAVSDK_SCHEMES = {"udpin": "udpin", "udpout": "udpout", "tcp": "tcpout", "tcpin": "tcpin"}


def mavsdk_url(connect: str) -> str:
    """A pymavlink-grammar connection string -> MAVSDK's URL; MAVSDK has no udpbcast:."""
    conn = check_connection(connect)
    if conn.kind == "serial":
        return f"serial://{conn.device}:{conn.baud}"
    if conn.kind not in _MAVSDK_SCHEMES:
        raise GcsUsageError(f"--connect {connect!r}: MAVSDK has no {conn.kind} link; use udpin:HOST:PORT "
                            f"or udpout:HOST:PORT, or drop --client mavsdk")
    return f"{_MAVSDK_SCHEMES[conn.kind]}://{conn.host}:{conn.port}"


def _mavsdk_error(what: str, exc: Exception) -> GcsError:
    result = getattr(exc, "result", None)
    name = getattr(result, "name", None) or str(exc) or type(exc).__name__
    return GcsError(f"{what} (MAVSDK): {name}")


class MavsdkGcs:
    """One MAVSDK instance talking to one vehicle; see the module docstring."""

    def __init__(self, connect: str, sysid: int | None = None, timeout: float = 10.0,
                 log: Callable[[str], None] | None = None):
        self.url = mavsdk_url(connect)
        self.connect_string = connect
        self.wanted_sysid = sysid
        self.timeout = timeout
        self.log = log or (lambda line: None)
        self.mavsdk = None
        self.system = None
        self.sysid: int | None = None

    async def __aenter__(self) -> "MavsdkGcs":
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        self.mavsdk = Mavsdk(config)
        try:
            await self.mavsdk.add_any_connection(self.url)
            self.system = await self._find_system()
        except BaseException:
            self.mavsdk.destroy()
            self.mavsdk = None
            raise
        return self

    async def __aexit__(self, *exc) -> None:
        if self.mavsdk is not None:
            self.mavsdk.destroy()
            self.mavsdk = None

    async def _find_system(self):
        deadline = time.monotonic() + self.timeout
        if self.wanted_sysid is None:
            system = await self.mavsdk.first_autopilot(timeout_s=self.timeout)
            if system is None:
                raise GcsTimeout(f"no HEARTBEAT from any autopilot on {self.connect_string} within "
                                 f"{self.timeout:g} s (MAVSDK)")
            self.sysid = await system.get_system_id()
            return system
        while time.monotonic() < deadline:
            for system in await self.mavsdk.get_systems():
                if await system.get_system_id() == self.wanted_sysid and await system.has_autopilot():
                    self.sysid = self.wanted_sysid
                    return system
            await asyncio.sleep(0.1)
        raise GcsTimeout(f"no HEARTBEAT from system {self.wanted_sysid} within {self.timeout:g} s (MAVSDK)")

    async def _call(self, what: str, coro):
        try:
            return await asyncio.wait_for(coro, self.timeout + MAVSDK_STARTUP_S)
        except asyncio.TimeoutError:
            raise GcsTimeout(f"{what} (MAVSDK): no answer within {self.timeout + MAVSDK_STARTUP_S:g} s") from None
        except GcsError:
            raise
        except Exception as exc:  # MissionRawError, ActionError, ...
            raise _mavsdk_error(what, exc) from None

    def _mission_raw(self):
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
        return MissionRawAsync(self.system)

    def _action(self):
        from mavsdk.asyncio.plugins.action import ActionAsync
        return ActionAsync(self.system)

    async def upload(self, items: list[PlanItem]) -> float:
        from mavsdk.plugins.mission_raw import MissionItem as RawItem
        try:
            raw = [RawItem(**item.to_wire()) for item in items]
        except ValueError as exc:
            raise GcsError(f"upload: {exc}") from None
        t0 = time.monotonic()
        await self._call("upload", self._mission_raw().upload_mission(raw))
        return time.monotonic() - t0

    async def download(self) -> list[PlanItem]:
        raw = await self._call("download", self._mission_raw().download_mission())
        return [PlanItem.from_wire(item) for item in raw]

    async def clear(self) -> None:
        await self._call("clear", self._mission_raw().clear_mission())

    async def start(self) -> None:
        await self._call("mission start", self._mission_raw().start_mission())

    async def arm(self, force: bool = False) -> None:
        action = self._action()
        await self._call("arm", action.arm_force() if force else action.arm())

    async def disarm(self) -> None:
        await self._call("disarm", self._action().disarm())

    async def set_mode(self, name: str) -> tuple[tuple[int, int], bool]:
        """DO_SET_MODE (param1 = custom mode enabled, param2/3 = PX4 main/sub mode) for a mode name or
        MAIN[:SUB]; then wait up to `timeout` for a HEARTBEAT showing it. -> ((main, sub), confirmed)."""
        import json

        from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
        from mavsdk.plugins.mavlink_direct import MavlinkMessage
        main, sub = parse_mode(name)
        direct = MavlinkDirectAsync(self.system)
        wanted = px4_modes.encode(main, sub)

        async def shown() -> bool:
            async for message in direct.subscribe_message("HEARTBEAT"):
                if message.system_id == self.sysid and json.loads(message.fields_json).get("custom_mode") == wanted:
                    return True
            return False

        watcher = asyncio.create_task(shown())  # listening before the command goes out
        try:
            fields = {"target_system": self.sysid, "target_component": 1, "command": DO_SET_MODE,
                      "confirmation": 0, "param1": float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                      "param2": float(main), "param3": float(sub), "param4": 0.0, "param5": 0.0,
                      "param6": 0.0, "param7": 0.0}
            command = MavlinkMessage("COMMAND_LONG", 0, 0, self.sysid, 1, json.dumps(fields))
            ack = await self._call(f"mode {name}", direct.send_command(command))
            result = json.loads(ack.fields_json).get("result")
            if result != MAV_RESULT_ACCEPTED:
                raise GcsError(f"mode {name} (MAVSDK): refused, MAV_RESULT {result}")
            try:
                confirmed = await asyncio.wait_for(asyncio.shield(watcher), self.timeout)
            except asyncio.TimeoutError:
                confirmed = False
        finally:
            watcher.cancel()
            await asyncio.gather(watcher, return_exceptions=True)
        return (main, sub), confirmed

    async def import_plan_text(self, text: str) -> list:
        """MAVSDK's own reading of a .plan (its raw items, x / y as int32)."""
        data = await self._call("import .plan", self._mission_raw().import_qgroundcontrol_mission_from_string(text))
        return list(data.mission_items)

    async def monitor(self, duration: float | None, on_line: Callable[[str], None], period: float = 1.0) -> None:
        """One status line every `period` s from MAVSDK's telemetry, for `duration` s (None: forever)."""
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
        telemetry, mission = TelemetryAsync(self.system), self._mission_raw()
        state: dict = {}

        async def follow(name, generator, convert=lambda v: v):
            async for value in generator:
                state[name] = convert(value)

        async def follow_text():
            async for text in telemetry.subscribe_status_text():
                on_line(f"vehicle: {text.type.name}: {text.text}")

        async def follow_progress():
            async for progress in mission.subscribe_mission_progress():
                state["mission"] = (progress.current, progress.total)
                on_line(f"mission progress {progress.current}/{progress.total}")

        tasks = [asyncio.create_task(c) for c in (
            follow("position", telemetry.subscribe_position()),
            follow("mode", telemetry.subscribe_flight_mode(), lambda m: m.name),
            follow("armed", telemetry.subscribe_armed()),
            follow("landed", telemetry.subscribe_landed_state(), lambda s: s.name),
            follow_text(), follow_progress())]
        try:
            end = time.monotonic() + duration if duration is not None else math.inf
            while True:
                await asyncio.sleep(max(0.0, min(period, end - time.monotonic())))
                on_line(_status_line(self.sysid, state))
                if time.monotonic() >= end:
                    return
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)


def _status_line(sysid, state: dict) -> str:
    parts = [f"sys {sysid}", f"{state.get('mode', '?'):10s}",
             "ARMED   " if state.get("armed") else "disarmed", f"{state.get('landed', '?'):9s}"]
    position = state.get("position")
    if position is not None and math.isfinite(position.latitude_deg):
        parts.append(f"lat {position.latitude_deg:.7f} lon {position.longitude_deg:.7f} "
                     f"alt {position.relative_altitude_m:6.2f} m rel ({position.absolute_altitude_m:.2f} AMSL)")
    if "mission" in state:
        parts.append(f"mission {state['mission'][0]}/{state['mission'][1]}")
    return " | ".join(parts)


def _say(line: str) -> None:
    print(line, flush=True)


def quiet_mavsdk_logs() -> None:
    """Keep MAVSDK's warnings and errors on stderr, drop its debug and info chatter."""
    from mavsdk.logging import LogLevel, log_subscribe
    log_subscribe(lambda level, message, file, line: level < LogLevel.WARN)  # True: suppressed


def run_mavsdk(args, mission: Mission | None) -> int:
    """`quatstack gcs --client mavsdk ...` (upload, download, clear, start, arm, disarm, monitor)."""
    if args.gcs_command == "disarm" and args.force:
        raise GcsUsageError("disarm --force: MAVSDK has no forced disarm; use the default pymavlink client")
    quiet_mavsdk_logs()
    return asyncio.run(_run(args, mission))


async def _run(args, mission: Mission | None) -> int:
    async with MavsdkGcs(args.connect, sysid=args.sysid, timeout=args.timeout, log=_say) as gcs:
        command = args.gcs_command
        if command == "upload":
            took = await gcs.upload(mission.items)
            _say(f"uploaded {len(mission.items)} items to system {gcs.sysid} in {took:.2f} s (MAVSDK)")
        elif command == "download":
            downloaded = Mission(items=await gcs.download())
            if args.output:
                path = write_mission(downloaded, args.output)
                _say(f"downloaded {len(downloaded.items)} items from system {gcs.sysid} to {path} (MAVSDK)")
            else:
                sys.stdout.write(format_wpl(downloaded))
        elif command == "clear":
            await gcs.clear()
            _say(f"cleared the mission of system {gcs.sysid} (MAVSDK)")
        elif command == "start":
            await gcs.start()
            _say(f"mission started on system {gcs.sysid} (MAVSDK)")
        elif command == "arm":
            await gcs.arm(force=args.force)
            _say("armed (MAVSDK)")
        elif command == "disarm":
            await gcs.disarm()
            _say("disarmed (MAVSDK)")
        elif command == "mode":
            (main, sub), confirmed = await gcs.set_mode(args.name)
            _say(f"mode {args.name} ({main}:{sub})" + (" (HEARTBEAT confirms, MAVSDK)" if confirmed else
                                                       " accepted, but no HEARTBEAT shows it yet (MAVSDK)"))
        elif command == "monitor":
            try:
                await gcs.monitor(args.duration, _say)
            except asyncio.CancelledError:
                return 130
    return 0
