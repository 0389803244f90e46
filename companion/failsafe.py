"""Failsafes: what the vehicle does when a link, its position, or an input stream goes quiet.

    failsafes.gcs_heartbeat(now); failsafes.firmware_alive(now)
    failsafes.check_links(now)         # link clock: GCS heartbeat, firmware link, input streams, idle arming
    failsafes.check_position(t)        # flight clock, each position-loop tick: blind descent and back
    failsafes.check_battery()          # each position-loop tick, armed: low / critical / emergency charge
    failsafes.check_faults(t, accel, gyro, q_mocap, q, q_d)   # each tick: the fault detectors' news
    failsafes.act(action, reason)      # "HOLD" | "LAND" | "RTL" | None, as the active mode allows

Link-clock timeouts run on the clock ground stations live on (`now`), so a lockstep simulation
20x faster than real time does not declare a 1 Hz GCS lost; the position source runs on the
flight clock. A failsafe replaces the active mode only if the mode lists the action in its
FAILSAFE_MAY trait (companion/modes/base.py); on the ground it only warns. RTL without a home
lands instead. The battery failsafe follows PX4's COM_LOW_BAT_ACT with its thresholds
BAT_LOW_THR / BAT_CRIT_THR / BAT_EMERGEN_THR (fractions of the charge the firmware reports): a
warning at the low level, the action at the critical level, a landing at the emergency level
(action 3); each level once, in the air (on the ground VEH_BAT_ARM_PCT refuses arming), as the
charge only falls. The fault detectors (companion/fault_detector.py) act once per flight: an IMU
fault by FD_IMU_ACT (default land, as ArduPilot's EKF failsafe), a thrust loss by FD_TLOSS_ACT
(default land), an attitude failure (a failed motor) by FD_ACT (default disarm: PX4's flight termination, ArduPilot's crash check); modes that
tumble on purpose (FAULT_CHECKS false: THROW, TRAJECTORY) are not watched. Pure:
clocks are given.
"""

from __future__ import annotations

from companion.fault_detector import FaultDetector
from companion.params import Param
from companion.reports import Severity

ACTION_DOC = "0 none (warn only), 1 hold, 2 land, 3 return to launch"
ACTIONS = {0: None, 1: "HOLD", 2: "LAND", 3: "RTL"}
ACTION_TEXT = {"HOLD": "holding", "LAND": "landing", "RTL": "returning to launch"}

PARAMS = [
    # off by default, as PX4's NAV_DLL_ACT and ArduPilot's FS_GCS_ENABLE: a one-shot ground station
    # (`quatstack gcs arm`, then `takeoff` a minute later) is silent between its commands
    Param("FS_GCS_ACT", 0, "", "GCS heartbeat loss in flight: " + ACTION_DOC + " (default 0, as PX4 and "
          "ArduPilot ship)", min=0, max=3, integer=True),
    Param("FS_GCS_TIMEOUT", 5.0, "s", "GCS heartbeat loss after this long without one (link clock); armed only "
          "once a GCS heartbeat has been heard", min=0.5),
    Param("FS_FC_TIMEOUT", 1.0, "s", "firmware link lost after this long without a sensor frame (link clock)",
          min=0.05),
    Param("FS_FC_ACT", 2, "", "firmware link loss in flight: " + ACTION_DOC, min=0, max=3, integer=True),
    Param("COM_LOW_BAT_ACT", 0, "", "battery failsafe (PX4's values): 0 warn only, 2 land at the critical level, "
          "3 return to launch at the critical level and land at the emergency level; 1 (not a PX4 value) "
          "lands as 2 does", min=0, max=3, integer=True),
    Param("BAT_LOW_THR", 0.15, "", "low battery: a warning below this fraction of the charge (PX4's default); "
          "0 never", min=0.0, max=0.5),
    Param("BAT_CRIT_THR", 0.07, "", "critical battery: COM_LOW_BAT_ACT acts below this fraction of the charge; "
          "0 never", min=0.0, max=0.5),
    Param("BAT_EMERGEN_THR", 0.05, "", "emergency battery: below this fraction of the charge, land "
          "(COM_LOW_BAT_ACT 1-3); 0 never", min=0.0, max=0.5),
    Param("VEH_DISARM_PRE", 10.0, "s", "disarm when armed on the ground this long without taking off (link "
          "clock: an operator's timeout); <= 0 never", min=-1.0),
]


BATTERY_LEVELS = ("", "Low", "Critical", "Emergency")  # by level 0..3
_DETECTOR_ACTIONS = {"imu": "FD_IMU_ACT", "thrust": "FD_TLOSS_ACT"}  # the detectors' kinds acted on as a mode
_BATTERY_THRESHOLDS = ((3, "BAT_EMERGEN_THR"), (2, "BAT_CRIT_THR"), (1, "BAT_LOW_THR"))
_BATTERY_ACTIONS = {0: (None, None), 1: ("LAND", "LAND"), 2: ("LAND", "LAND"), 3: ("RTL", "LAND")}


def battery_level(percent: float | None, params) -> int:
    """0 fine (or not reported), 1 low, 2 critical, 3 emergency, by the BAT_*_THR parameters."""
    if percent is None:
        return 0
    for level, name in _BATTERY_THRESHOLDS:
        if percent / 100.0 < params[name]:  # as fractions: 100 * 0.07 is 7.000000000000001
            return level
    return 0


class InputStreams:
    """The last sample of each input stream a mode may read (offboard targets, an armband,
    MANUAL_CONTROL), with the link-clock time it arrived."""

    def __init__(self):
        self._latest: dict[str, tuple] = {}
        self._lost: set[str] = set()

    def feed(self, stream: str, now: float, sample) -> None:
        self._latest[stream] = (now, sample)
        self._lost.discard(stream)

    def latest(self, stream: str):
        return self._latest.get(stream)

    def forget(self, stream: str) -> None:
        self._latest.pop(stream, None)

    def check(self, now: float, mode, params) -> None:
        """Tell the active mode, once, of each of its streams silent past its timeout parameter."""
        for stream, timeout in mode.INPUTS.items():
            entry = self._latest.get(stream)
            if entry is not None and stream not in self._lost and now - entry[0] > params[timeout]:
                self._lost.add(stream)
                mode.on_input_lost(stream, now)


class Failsafes:
    def __init__(self, ctx, manager):
        self.ctx, self.manager = ctx, manager
        self.gcs_last: float | None = None
        self.gcs_lost = False
        self.fc_last: float | None = None
        self.fc_lost = False
        self.armed_at: float | None = None  # link clock of the last arming
        self.battery_level = 0  # the highest battery level acted on (BATTERY_LEVELS)
        self.detector = FaultDetector()

    # -- links

    def gcs_heartbeat(self, now: float) -> None:
        self.gcs_last = now
        if self.gcs_lost:
            self.gcs_lost = False
            self.ctx.text(Severity.INFO, "GCS link regained")

    def firmware_alive(self, now: float) -> None:
        self.fc_last = now
        if self.fc_lost:
            self.fc_lost = False
            self.ctx.text(Severity.INFO, "Firmware link regained")

    def firmware_link_ok(self, now: float | None) -> bool:
        if self.fc_last is None or now is None:
            return False
        return now - self.fc_last <= self.ctx.params["FS_FC_TIMEOUT"]

    def check_links(self, now: float) -> None:
        ctx, manager, prm = self.ctx, self.manager, self.ctx.params
        flying = manager.armed and ctx.in_air
        if self.gcs_last is not None and not self.gcs_lost and now - self.gcs_last > prm["FS_GCS_TIMEOUT"]:
            self.gcs_lost = True
            if flying:
                self.act(ACTIONS[int(prm["FS_GCS_ACT"])], "GCS heartbeat lost")
            else:
                ctx.text(Severity.WARNING, "GCS heartbeat lost")
        if self.fc_last is not None and not self.fc_lost and now - self.fc_last > prm["FS_FC_TIMEOUT"]:
            self.fc_lost = True
            if manager.armed:
                self.act(ACTIONS[int(prm["FS_FC_ACT"])], "Firmware link lost")
            else:
                ctx.text(Severity.WARNING, "Firmware link lost")
        # armed on the ground and nobody took off: an operator's timeout, so on the link clock
        if manager.mode == "ARMED" and not manager.detector.took_off and self.armed_at is not None:
            delay = prm["VEH_DISARM_PRE"]
            if delay > 0.0 and now - self.armed_at >= delay:
                manager.disarm_now(f"Disarmed: no takeoff within {delay:.0f} s")
        manager.inputs.check(now, manager.active, prm)

    # -- the position source

    def check_position(self, t: float) -> None:
        ctx, manager = self.ctx, self.manager
        fresh = manager.pose_ok
        active = manager.active
        if not fresh and ctx.in_air and active.NEEDS_POSITION:
            ctx.text(Severity.CRITICAL, "Position source lost: holding attitude and descending")
            manager.force_mode("DESCEND")
        elif fresh and active.NAME == "DESCEND":
            ctx.text(Severity.WARNING, "Position source regained: landing")
            ctx.reset_references()
            manager.force_mode("LAND")

    # -- the battery

    def check_battery(self) -> None:
        ctx, prm = self.ctx, self.ctx.params
        pct = ctx.health.battery_pct
        level = battery_level(pct, prm)
        if level <= self.battery_level or not ctx.in_air:  # on the ground the pre-arm check guards
            return
        self.battery_level = level
        reason = f"{BATTERY_LEVELS[level]} battery {pct:.0f} %"  # texts fit one STATUSTEXT (50 chars)
        if level == 1:
            ctx.text(Severity.WARNING, f"{reason} (BAT_LOW_THR {100.0 * prm['BAT_LOW_THR']:g} %)")
            return
        action = _BATTERY_ACTIONS[int(prm["COM_LOW_BAT_ACT"])][level - 2]
        if action is None:
            ctx.text(Severity.CRITICAL, f"{reason}: land now (warning only)")
            return
        self.act(action, reason)

    # -- the fault detectors

    def check_faults(self, t: float, accel, gyro, q_mocap, q, q_d, thrust=None, vz=None) -> None:
        """The fault detectors' news of this tick (thrust: the fraction of full thrust asked for; vz:
        the estimated vertical speed, up positive)."""
        ctx, manager = self.ctx, self.manager
        active = manager.active
        watched = manager.armed and ctx.in_air and active.FAULT_CHECKS
        found = self.detector.update(t, ctx.params, watched, accel, gyro, q_mocap, q, q_d, thrust, vz)
        if found is None:
            return
        kind, reason = found
        if kind in _DETECTOR_ACTIONS:
            self.act(ACTIONS[int(ctx.params[_DETECTOR_ACTIONS[kind]])], reason)
        elif int(ctx.params["FD_ACT"]) == 1:
            ctx.text(Severity.CRITICAL, f"{reason}: motors off")
            manager.disarm_now("Disarmed: attitude failure")
        else:
            ctx.text(Severity.CRITICAL, f"{reason} (FD_ACT 0: warning only)")

    # -- acting

    def act(self, action: str | None, reason: str) -> None:
        ctx, manager = self.ctx, self.manager
        if action is None:
            ctx.text(Severity.CRITICAL, f"{reason}: no action (failsafe disabled)")
            return
        active = manager.active
        if not active.ON_GROUND and action not in active.FAILSAFE_MAY:
            ctx.text(Severity.CRITICAL, f"{reason}: continuing {active.NAME.lower()}")
            return
        if action == "RTL" and ctx.home is None:
            action = "LAND"
        ctx.text(Severity.CRITICAL, f"{reason}: {ACTION_TEXT[action]}")
        if not ctx.in_air or active.ON_GROUND:
            return
        manager.force_mode(action)
