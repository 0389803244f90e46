"""Who may command the vehicle, as parameters: GCS_ALLOW1..GCS_ALLOW4 (system ids; 0 unused,
all 0: any) and SIGN_SETUP (where a SETUP_SIGNING is taken from; companion/signing.py applies it).
Pure: the server asks `may_command` and answers the others with DENIED.

What is guarded: every command but the ones that only read or tune a link's streams
(READ_COMMANDS), SET_MODE, mission writes (MISSION_COUNT, MISSION_CLEAR_ALL, MISSION_SET_CURRENT),
PARAM_SET (or an unlisted station could empty the list) and the setpoints and stick inputs
(SET_POSITION_TARGET_LOCAL_NED, SET_ATTITUDE_TARGET, MANUAL_CONTROL).  The sender's system id is
the frame header's: without a signing key anyone can claim an allowed one.
"""

from __future__ import annotations

from companion.params import Param

SLOTS = 4
PARAMS = [Param(f"GCS_ALLOW{i}", 0, "", f"a ground-station system id allowed to arm, change modes and write "
                f"missions (slot {i} of {SLOTS}; 0 unused; all 0: any station)", min=0, max=255, integer=True)
          for i in range(1, SLOTS + 1)] + [
    Param("SIGN_SETUP", 1, "", "SETUP_SIGNING without a key set: 1 accepted from a serial link or a sender on "
          "this computer (loopback), 0 never; with a key set only one signed with the key changes it",
          min=0, max=1, integer=True)]

GUARDED_MESSAGES = frozenset({"SET_MODE", "MISSION_COUNT", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "PARAM_SET",
                              "SET_POSITION_TARGET_LOCAL_NED", "SET_ATTITUDE_TARGET", "MANUAL_CONTROL"})


def allowed_ids(params) -> frozenset[int]:
    return frozenset(int(params[f"GCS_ALLOW{i}"]) for i in range(1, SLOTS + 1)) - {0}


def may_command(params, sysid: int) -> bool:
    ids = allowed_ids(params)
    return not ids or sysid in ids


def denial_text(what: str, sysid: int, params) -> str:
    ids = ", ".join(str(i) for i in sorted(allowed_ids(params)))
    return f"{what} denied: system {sysid} is not allowed (GCS_ALLOW: {ids})"
