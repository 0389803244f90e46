"""The fuzz tests' client of a vehicle's GCS link (raw UDP: sends bytes, parses what comes back)
and their hypothesis settings.  This is a helper module for the tests, not a test."""

from __future__ import annotations

import os
import socket
import time

from hypothesis import HealthCheck, Phase, settings

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from fuzz_frames import FUZZ_COMPID, FUZZ_SYSID  # noqa: E402


def fuzz(examples: int):
    """hypothesis settings of these tests: no deadline (a real process answers), the same examples
    every run (derandomize: a failure is reproduced by running the test again), and no shrinking:
    each example costs a real round trip, and shrinking one failure took ten minutes."""
    return settings(max_examples=examples, deadline=None, derandomize=True, database=None,
                    phases=(Phase.explicit, Phase.generate),
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


class Client:
    """A raw UDP client of the vehicle's link: sends bytes, parses what comes back."""

    def __init__(self, port: int, sysid: int = FUZZ_SYSID):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(("127.0.0.1", port))
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=FUZZ_COMPID)
        self.mav.robust_parsing = True
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.seen: list = []  # messages the last `wait` went through
        self.nonce = 0

    def send(self, data: bytes) -> None:
        self.sock.send(data)

    def send_msg(self, msg) -> None:
        self.sock.send(msg.pack(self.mav))

    def receive(self, timeout: float):
        """Messages from the vehicle until `timeout` s pass with nothing more."""
        self.sock.settimeout(timeout)
        out = []
        try:
            while True:
                data = self.sock.recv(65536)
                out += [m for m in (self.parser.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
        except (socket.timeout, ConnectionRefusedError):
            return out

    def wait(self, match, timeout: float = 5.0, resend=None):
        """The first message `match(msg)` accepts; `resend()` every 0.5 s meanwhile (a restart
        may swallow a request); None after `timeout`."""
        end = time.monotonic() + timeout
        next_send = 0.0
        while time.monotonic() < end:
            if resend is not None and time.monotonic() >= next_send:
                resend()
                next_send = time.monotonic() + 0.5
            self.sock.settimeout(0.05)
            try:
                data = self.sock.recv(65536)
            except (socket.timeout, ConnectionRefusedError):
                continue
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA":
                    self.seen.append(m)
                    if match(m):
                        return m
        return None

    def alive(self) -> bool:
        """A PARAM_REQUEST_READ answered: everything sent before it was handled.  Each asks for the
        next index in turn, so a late answer to an earlier one cannot pass for this one's."""
        self.seen.clear()
        self.nonce = (self.nonce + 1) % 50
        index = self.nonce
        request = mavlink.MAVLink_param_request_read_message(1, 1, b"", index)
        return self.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_index == index,
                         resend=lambda: self.send_msg(request)) is not None

    def close(self) -> None:
        self.sock.close()


def new_errors(h, before: int) -> list[str]:
    return h.process.handler_errors[before:]


def new_errors(h, before: int) -> list[str]:
    """The handler errors the vehicle of harness `h` logged since there were `before`."""
    return h.process.handler_errors[before:]
