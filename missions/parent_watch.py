"""A child of the launcher dies with it, however the launcher ends (kill -9 included).

    env[PARENT_ENV] = str(os.getpid())     # the launcher, for each child it starts (missions/launcher.py)
    follow_parent()                        # the child, first thing at start (missions/cli.py main)

On Linux the child asks the kernel for SIGTERM when its parent dies (prctl PR_SET_PDEATHSIG, through
ctypes): the child's own SIGTERM handling then stops it cleanly (links closed, logs written).  The
kernel sends it when the *thread* that started the child ends, so the launcher starts its children
from a thread that lives as long as they do (the main thread of `quatstack up`).  Where prctl is
absent, a daemon thread looks at the parent pid every WATCH_EVERY s and sends the SIGTERM itself
when the child has been re-parented.  Either way, a parent already gone before the child got here
is caught at once (the parent pid is not the one the launcher wrote).  The variable is removed from
the child's environment, so that its own children do not take the launcher for their parent.
GRACE_ENV (s) delays that SIGTERM: the simulator waits so that its companions, told at the same
moment, stop on their own SIGTERM before it closes their connection (as `Launch.stop` orders it).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import threading
import time

PARENT_ENV = "QUATSTACK_PARENT_PID"
GRACE_ENV = "QUATSTACK_PARENT_GRACE"  # s between the parent's death and this child's SIGTERM
PR_SET_PDEATHSIG = 1  # linux/prctl.h
WATCH_EVERY = 0.5  # s between looks at the parent pid where prctl is absent


def follow_parent(environ=os.environ, kernel: bool = True) -> str | None:
    """Die (SIGTERM to ourselves) when the launcher that set PARENT_ENV dies; returns how it is
    watched: "prctl", "watchdog", or None when no launcher asked.  kernel=False: the watchdog
    even where prctl works (its test)."""
    wanted, grace = environ.pop(PARENT_ENV, None), environ.pop(GRACE_ENV, None)
    if not wanted:
        return None
    try:
        parent = int(wanted)
        grace = max(0.0, float(grace or 0.0))
    except ValueError:
        return None
    death_signal = signal.SIGTERM
    if grace > 0.0:  # the kernel signals SIGUSR1, whose handler sends the SIGTERM `grace` s later
        death_signal = signal.SIGUSR1
        signal.signal(signal.SIGUSR1, lambda *_: _terminate_later(grace))
    how = "prctl" if kernel and _kernel_signals_on_parent_death(death_signal) else "watchdog"
    if how == "watchdog":
        threading.Thread(target=_watch, args=(parent, grace), name="parent-watch", daemon=True).start()
    if os.getppid() != parent:  # gone before we asked: nobody will tell us
        _terminate_later(grace)
    return how


def _terminate_later(grace: float) -> None:
    if grace > 0.0:
        threading.Timer(grace, os.kill, (os.getpid(), signal.SIGTERM)).start()
    else:
        os.kill(os.getpid(), signal.SIGTERM)


def _kernel_signals_on_parent_death(death_signal: int) -> bool:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        prctl = libc.prctl
    except (OSError, AttributeError):
        return False
    return prctl(PR_SET_PDEATHSIG, int(death_signal), 0, 0, 0) == 0


def _watch(parent: int, grace: float) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_EVERY)
    _terminate_later(grace)
