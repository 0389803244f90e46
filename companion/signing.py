"""MAVLink 2 message signing for every link the companion serves, on pymavlink's own signing.

    signing = LinkSigning.from_key_file("vehicle.key", state_dir)   # or LinkSigning(None, ...)
    parser = signing.parser(sysid, compid)   # a pymavlink MAVLink that checks what it reads
    signing.attach_sender(link.mav, link_id) # what the link packs is signed
    signing.refresh()                        # every server tick: timestamps follow the wall clock

The key file: its first line is a passphrase and the key is SHA-256 of it (MAVProxy's
`signing key PASSPHRASE` derives the same key), or `hex:` and 64 hex digits (a raw key, as a
SETUP_SIGNING leaves it).  `create_key_file` writes a new random passphrase, owner-only (0600); a
key file that others may read is refused, like ssh refuses such a private key.  The key is never
logged, never a parameter, never in the tlog.

One signing state (pymavlink's MAVLinkSigning) is shared by every parser of every link: one
clock, one table of the senders' last timestamps, so a frame captured on one link cannot be
replayed on another.  Each link signs with its own link id.  The timestamp (10 us units since
2015-01-01) starts at max(wall clock, the one stored in STATE_DIR/signing.json) and the senders'
last timestamps are stored there too (0600, at most once a second while they change, and at
close), so a restart does not accept again what was heard before it.

With a key: a frame that is unsigned, signed with another key, or replayed (a timestamp not newer
than the last one of its stream, or a new stream over a minute behind our clock) is refused, unless
it is one of UNSIGNED_READS (reading, not commanding).  `refusal` names why, for the warning.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import stat
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

M = mavlink
EPOCH_2015 = 1420070400  # the signing timestamp's epoch (UNIX seconds)
NEW_STREAM_SLACK = 6000 * 1000  # 1 min in 10 us units: pymavlink's limit for a new stream
SAVE_EVERY = 1.0  # s of wall clock between two writes of the stored timestamps
STATE_FILE = "signing.json"
STATE_KEY_FILE = "signing.key"  # where a SETUP_SIGNING key goes without --key
PEER_LINK_ID = 250  # the peer link's own link id (the ground-station links count from 0)

# Accepted unsigned with a key set: discovery and reading, never a change (decision in docs/mavlink.md)
UNSIGNED_READS = frozenset({
    M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_PARAM_REQUEST_READ, M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
    M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, M.MAVLINK_MSG_ID_MISSION_REQUEST_INT, M.MAVLINK_MSG_ID_MISSION_REQUEST,
    M.MAVLINK_MSG_ID_MISSION_ACK, M.MAVLINK_MSG_ID_TIMESYNC, M.MAVLINK_MSG_ID_RADIO_STATUS,
})

class KeyFileError(ValueError):
    """A key file that is missing, unreadable, empty or readable by others; one line."""


def key_of_passphrase(passphrase: str) -> bytes:
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def read_key_file(path: str | Path) -> bytes:
    """The 32-byte key a key file holds (module docstring); KeyFileError otherwise."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
        if not stat.S_ISREG(mode):
            raise KeyFileError(f"key file {path} is not a file")
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise KeyFileError(f"key file {path} may be read by others (mode {stat.S_IMODE(mode):04o}): "
                               f"chmod 600 {path}")
        text = path.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise KeyFileError(f"key file {path} does not exist") from None
    except (OSError, UnicodeError) as exc:
        raise KeyFileError(f"key file {path}: cannot read it ({getattr(exc, 'strerror', None) or exc})") from None
    line = text.strip().splitlines()[0].strip() if text.strip() else ""
    if not line:
        raise KeyFileError(f"key file {path} is empty: its first line is the passphrase")
    if line.startswith("hex:"):
        try:
            key = bytes.fromhex(line[4:])
        except ValueError:
            key = b""
        if len(key) != 32:
            raise KeyFileError(f"key file {path}: 'hex:' must be followed by 64 hex digits")
        return key
    return key_of_passphrase(line)


def _write_private(path: Path, text: str, sync: bool = True) -> None:
    """Write `text` to `path` atomically (temporary file, fsync unless not `sync`, rename), owner-only
    from the start."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)  # O_CREAT's mode is masked by the umask; a stale file keeps its own
        os.write(fd, text.encode("utf-8"))
        if sync:
            os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def create_key_file(path: str | Path) -> bytes:
    """A new key file with a random passphrase (0600); its key.  An existing file is left alone."""
    path = Path(path)
    if path.exists():
        raise KeyFileError(f"key file {path} exists already")
    if not path.parent.is_dir():
        raise KeyFileError(f"key file {path}: no directory {path.parent}")
    try:
        _write_private(path, secrets.token_urlsafe(32) + "\n")
    except OSError as exc:
        raise KeyFileError(f"key file {path}: cannot create it ({exc.strerror or exc})") from None
    return read_key_file(path)


def key_from_option(path: str | Path, create: bool) -> tuple[bytes, bool]:
    """The key of a --key FILE option and whether the file was created now (`create`: a missing
    file gets a new random passphrase)."""
    path = Path(path)
    if create and not path.exists():
        return create_key_file(path), True
    return read_key_file(path), False


def signing_now(wall: float | None = None) -> int:
    """The wall clock as a signing timestamp (10 us units since 2015-01-01)."""
    wall = time.time() if wall is None else wall
    return int(max(0.0, wall - EPOCH_2015) * 100_000)


class _CheckingParser(mavlink.MAVLink):
    """pymavlink's parser with the reason of its last refused signature kept (`refusal`), and one
    fix: pymavlink records a stream's timestamp before it checks the signature, so one forged
    frame with a far-future timestamp would lock the real sender out; a failed check leaves the
    stream's timestamp as it was."""

    refusal = ""

    def check_signature(self, msgbuf, srcSystem, srcComponent) -> bool:
        streams = self.signing.stream_timestamps
        stream = (msgbuf[-13], srcSystem, srcComponent)
        stamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
        before = streams.get(stream)
        if super().check_signature(msgbuf, srcSystem, srcComponent):
            return True
        if before is not None and stamp <= before:
            self.refusal = "replayed (old timestamp)"
        elif before is None and stamp + NEW_STREAM_SLACK < self.signing.timestamp:
            self.refusal = "timestamp over a minute old"
        else:
            self.refusal = "wrongly signed"
        if before is None:
            streams.pop(stream, None)
        else:
            streams[stream] = before
        return False


class _LinkSigner:
    """What pymavlink's packer reads from `mav.signing`: this link's id, the shared key and clock."""

    def __init__(self, shared: mavlink.MAVLinkSigning, link_id: int):
        self._shared, self.link_id = shared, link_id

    @property
    def secret_key(self):
        return self._shared.secret_key

    @property
    def sign_outgoing(self) -> bool:
        return self._shared.secret_key is not None

    @property
    def timestamp(self) -> int:
        return self._shared.timestamp

    @timestamp.setter
    def timestamp(self, value: int) -> None:
        self._shared.timestamp = value


class LinkSigning:
    """The companion's signing: key, shared state, parsers and senders (module docstring)."""

    def __init__(self, key: bytes | None, key_path: str | Path | None = None, state_dir: str | Path | None = None):
        self.key_path = Path(key_path) if key_path is not None else None
        self.state_dir = Path(state_dir) if state_dir is not None else None
        self.state = mavlink.MAVLinkSigning()
        self.state.secret_key = key
        self.state.allow_unsigned_callback = lambda mav, msg_id: msg_id in UNSIGNED_READS
        self.state.timestamp = signing_now()
        self.refused: dict[str, int] = {}  # reason -> frames refused
        self._saved_good = -1
        self._last_save = 0.0
        self._load()

    @classmethod
    def from_state_dir(cls, key: bytes | None, key_path, state_dir) -> "LinkSigning":
        """The key given (--key FILE), else the one a SETUP_SIGNING left in STATE_DIR/signing.key."""
        if key is None and key_path is None and state_dir is not None:
            stored = Path(state_dir) / STATE_KEY_FILE
            if stored.exists():
                key, key_path = read_key_file(stored), stored
        return cls(key, key_path, state_dir)

    @property
    def enabled(self) -> bool:
        return self.state.secret_key is not None

    # -- parsers and senders

    def parser(self, sysid: int, compid: int) -> mavlink.MAVLink:
        parser = _CheckingParser(None, srcSystem=sysid, srcComponent=compid)
        parser.robust_parsing = True
        parser.signing = self.state
        return parser

    def attach_sender(self, mav: mavlink.MAVLink, link_id: int) -> None:
        mav.signing = _LinkSigner(self.state, link_id)

    def trusted(self, msg) -> bool:
        """Whether a received message may count as the operator's: any without a key, signed with one."""
        return not self.enabled or msg.get_signed()

    def refusal(self, bad, parser) -> tuple[str, int, str]:
        """(message name, sender system id, why) of a frame pymavlink refused as 'Invalid signature'."""
        data = bytes(bad.data)
        v2 = data[:1] == bytes([mavlink.PROTOCOL_MARKER_V2])
        msg_id = data[7] | data[8] << 8 | data[9] << 16 if v2 and len(data) >= 10 else (data[5] if len(data) > 5 else -1)
        sysid = data[5] if v2 and len(data) > 5 else (data[3] if len(data) > 3 else 0)
        signed = v2 and len(data) > 2 and data[2] & mavlink.MAVLINK_IFLAG_SIGNED
        why = getattr(parser, "refusal", "") if signed else "unsigned"
        name = mavlink.mavlink_map[msg_id].msgname if msg_id in mavlink.mavlink_map else f"message {msg_id}"
        self.refused[why] = self.refused.get(why, 0) + 1
        return name, sysid, why

    # -- the clock and its storage

    def refresh(self, wall: float | None = None) -> None:
        """Keep the timestamp at least the wall clock (an idle link's would fall behind) and store
        the senders' timestamps when they changed (at most every SAVE_EVERY s)."""
        wall = time.time() if wall is None else wall
        self.state.timestamp = max(self.state.timestamp, signing_now(wall))
        if self.state.goodsig_count != self._saved_good and wall - self._last_save >= SAVE_EVERY:
            self.save(wall)

    def _state_path(self) -> Path | None:
        return self.state_dir / STATE_FILE if self.state_dir is not None else None

    def _load(self) -> None:
        path = self._state_path()
        if path is None or not path.exists():
            return
        try:
            stored = json.loads(path.read_text())
            self.state.timestamp = max(self.state.timestamp, int(stored["timestamp"]))
            for link_id, sysid, compid, stamp in stored.get("streams", []):
                self.state.stream_timestamps[(int(link_id), int(sysid), int(compid))] = int(stamp)
        except (OSError, ValueError, TypeError, KeyError):
            pass  # unreadable: start from the wall clock (a replay window of one minute at most)

    def save(self, wall: float | None = None) -> None:
        path = self._state_path()
        if path is None:
            return
        streams = [[*stream, stamp] for stream, stamp in self.state.stream_timestamps.items()]
        # no fsync: this runs on the flight loop, and an SD card's fsync can stall it; a file lost to
        # a power cut means a start from the wall clock (a one-minute window for new streams)
        _write_private(path, json.dumps({"timestamp": self.state.timestamp, "streams": streams}), sync=False)
        self._saved_good = self.state.goodsig_count
        self._last_save = time.time() if wall is None else wall

    # -- SETUP_SIGNING

    def setup(self, msg, from_setup_link: bool, setup_allowed: bool) -> tuple[bool, str]:
        """Apply a SETUP_SIGNING: (accepted, what to tell the ground station; never the key)."""
        key = bytes(msg.secret_key)
        if self.enabled and not msg.get_signed():
            return False, "Signing: SETUP_SIGNING refused: not signed with the current key"
        if not self.enabled and not (setup_allowed and from_setup_link):
            return False, ("Signing: SETUP_SIGNING refused: only from a serial link or this computer "
                           "(SIGN_SETUP 1)")
        if not any(key):
            return False, "Signing: cannot be turned off over MAVLink: remove the key file and restart"
        self.state.secret_key = key
        self.state.timestamp = max(self.state.timestamp, int(msg.initial_timestamp))
        path = self.key_path
        if path is None and self.state_dir is not None:
            path = self.key_path = self.state_dir / STATE_KEY_FILE
        if path is not None:
            _write_private(path, f"hex:{key.hex()}\n")
        return True, "Signing: new key set" + (f", stored in {path.name}" if path is not None else "")
