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
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import threading
import time

PARENT_ENV = "QUATSTACK_PARENT_PID"
PR_SET_PDEATHSIG = 1  # linux/prctl.h
WATCH_EVERY = 0.5  # s between looks at the parent pid where prctl is absent


def follow_parent(environ=os.environ, kernel: bool = True) -> str | None:
    """Die (SIGTERM to ourselves) when the launcher that set PARENT_ENV dies; returns how it is
    watched: "prctl", "watchdog", or None when no launcher asked.  kernel=False: the watchdog
    even where prctl works (its test)."""
    wanted = environ.pop(PARENT_ENV, None)
    if not wanted:
        return None
    try:
        parent = int(wanted)
    except ValueError:
        return None
    how = "prctl" if kernel and _kernel_signals_on_parent_death() else "watchdog"
    if how == "watchdog":
        threading.Thread(target=_watch, args=(parent,), name="parent-watch", daemon=True).start()
    if os.getppid() != parent:  # gone before we asked: nobody will tell us
        os.kill(os.getpid(), signal.SIGTERM)
    return how


def _kernel_signals_on_parent_death() -> bool:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        prctl = libc.prctl
    except (OSError, AttributeError):
        return False
    return prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) == 0


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_EVERY)
    os.kill(os.getpid(), signal.SIGTERM)
