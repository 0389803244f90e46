"""What the vehicle ignored and why: counted per reason, told in one rate-limited line.

    rejections = Rejections(every=10.0)
    rejections.count("bytes that are not MAVLink")
    line = rejections.news(now)   # "ignored in the last 10 s: 1200 frames with a bad CRC, ..." or None
    rejections.counts             # reason -> count since start

A flood of bad input must not become a flood of log lines or STATUSTEXTs: each reason is counted
as it happens, and `news` sums up what is new at most once per `every` seconds.  Pure: the caller
gives the time.
"""

from __future__ import annotations

import re
from collections import Counter

_NUMBERS = re.compile(r"0x[0-9a-fA-F]+|\d+")


def frame_reason(parser_reason: str) -> str:
    """A pymavlink BAD_DATA reason as a person reads it, without the numbers that differ per frame."""
    text = str(parser_reason)
    if text.startswith("Bad prefix"):
        return "bytes that are not MAVLink"
    if "invalid MAVLink CRC" in text:
        return "frames with a bad CRC"
    if "incompat_flags" in text:
        return "frames with unknown incompatibility flags"
    if "signature" in text.lower():
        return "frames with an invalid signature"
    if "unknown MAVLink message ID" in text:
        return "frames of an unknown message id"
    return "frames pymavlink refused: " + _NUMBERS.sub("N", text)[:60]


class Rejections:
    def __init__(self, every: float = 10.0):
        self.every = every
        self.counts: Counter = Counter()
        self._told: Counter = Counter()
        self._last: float | None = None

    def count(self, reason: str, n: int = 1) -> None:
        self.counts[reason] += n

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def news(self, now: float) -> str | None:
        """One line of what was ignored since the last line (None: nothing new, or too soon)."""
        if self._last is not None and now - self._last < self.every:
            return None
        new = self.counts - self._told
        if not new:
            return None
        since = "start" if self._last is None else f"the last {now - self._last:.0f} s"
        self._last = now
        self._told = Counter(self.counts)
        parts = ", ".join(f"{n} {reason}" for reason, n in new.most_common())
        return f"ignored since {since}: {parts}"
