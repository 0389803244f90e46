"""Run a MAVSDK session in a test with a deadline that holds even when MAVSDK does not.

    result = run_session(lambda: scenario(), 20.0)

MAVSDK 4's asyncio calls run its blocking C calls in the loop's default executor, and
`asyncio.run` joins that executor's threads when it ends. A C call that never returns then hangs
the test for ever: cancelling the task (`asyncio.wait_for`) cannot stop a thread inside C. So
the session runs on its own loop in a daemon thread; the test waits for its result at most
`timeout` s (and fails naming the hang), and the loop's executor runs each call in a daemon
thread of its own, so a C call still blocked there keeps neither the test nor pytest's exit waiting
(a ThreadPoolExecutor's threads are joined at exit).
This is a helper module for the tests, not a test.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import threading
from typing import Awaitable, Callable

import pytest


def run_session(make: Callable[[], Awaitable], timeout: float):
    """The value of the coroutine `make()` run on a fresh event loop, within `timeout` s."""
    outcome: dict = {}
    done = threading.Event()

    def main() -> None:
        loop = asyncio.new_event_loop()
        try:
            loop.set_default_executor(_DaemonExecutor())
            outcome["value"] = loop.run_until_complete(asyncio.wait_for(make(), timeout))
        except BaseException as exc:  # handed to the test's thread, raised there
            outcome["error"] = exc
        finally:
            done.set()
            try:
                _cancel_remaining(loop)
            finally:
                loop.close()

    thread = threading.Thread(target=main, name="mavsdk-session", daemon=True)
    thread.start()
    if not done.wait(timeout + 5.0):  # wait_for's cancellation did not end the session
        pytest.fail(f"the MAVSDK session did not end within {timeout:g} s, even when cancelled "
                    f"(a call blocked inside MAVSDK)")
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


def _cancel_remaining(loop: asyncio.AbstractEventLoop) -> None:
    """Cancel the tasks a session left behind and let them end, within a second."""
    tasks = [t for t in asyncio.all_tasks(loop) if not t.done()]
    for task in tasks:
        task.cancel()
    if tasks:
        loop.run_until_complete(asyncio.wait(tasks, timeout=1.0))


class _DaemonExecutor(concurrent.futures.ThreadPoolExecutor):
    """Each call in a new daemon thread: nothing waits for one that never returns.  (A
    ThreadPoolExecutor only because asyncio takes no other kind; its pool is never used.)"""

    def submit(self, fn, /, *args, **kwargs):
        future: concurrent.futures.Future = concurrent.futures.Future()

        def run() -> None:
            if not future.set_running_or_notify_cancel():
                return
            try:
                future.set_result(fn(*args, **kwargs))
            except BaseException as exc:
                future.set_exception(exc)

        threading.Thread(target=run, name="mavsdk-call", daemon=True).start()
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        pass  # nothing to join
