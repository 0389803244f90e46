"""The tests' MAVSDK session guard (tests/mavsdk_session.py): a call blocked for ever in the
executor (as a MAVSDK C call may be) ends the session at its deadline instead of hanging it."""

from __future__ import annotations

import asyncio
import threading
import time

import pytest

from mavsdk_session import run_session


def test_a_session_returns_its_value_and_raises_its_error():
    async def fine():
        await asyncio.sleep(0.01)
        return 42

    async def broken():
        raise ValueError("inside the session")

    assert run_session(fine, 5.0) == 42
    with pytest.raises(ValueError, match="inside the session"):
        run_session(broken, 5.0)


def test_an_executor_call_that_never_returns_ends_at_the_deadline():
    release = threading.Event()

    async def stuck():
        await asyncio.get_running_loop().run_in_executor(None, release.wait)

    start = time.monotonic()
    try:
        with pytest.raises(asyncio.TimeoutError):
            run_session(stuck, 0.5)
        waited = time.monotonic() - start
        assert waited < 5.0, f"the session took {waited:.1f} s to give up"  # asyncio.run would wait for ever
    finally:
        release.set()
