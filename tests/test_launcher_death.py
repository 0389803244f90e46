"""Processes that die together: `quatstack up` killed with SIGKILL leaves no simulator or companion
running (PR_SET_PDEATHSIG, and the parent-pid watchdog where prctl is absent), and a port that a
stale process holds is reported with that process's pid and command line. Real processes: the
launcher, its children and the holder are what a user runs."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from missions.parent_watch import PARENT_ENV
from test_launcher import children  # noqa: E402  (pid -> command line of a process's children)

ROOT = Path(__file__).resolve().parents[1]
UP = [sys.executable, "-m", "missions.cli", "up", "hover", "--gcs-port", "0", "--api-port", "0", "--sim-port", "0",
      "--armband-port", "0"]
linux_only = pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux /proc")


def gone(pid: int) -> bool:
    """Exited (a zombie waiting for a reaper counts: it runs no more and holds no socket)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True
    return "\nState:\tZ" in status


def wait_until(predicate, what: str, seconds: float = 20.0) -> None:
    """Poll `predicate` (a hang guard, not a timing claim: the bound is far above the need)."""
    end = time.monotonic() + seconds
    while not predicate():
        assert time.monotonic() < end, what
        time.sleep(0.05)


def says(path: Path, text: str) -> bool:
    return path.exists() and text in path.read_text(errors="replace")


@linux_only
def test_killing_up_with_sigkill_stops_the_simulator_and_the_companion(tmp_path):
    state = tmp_path / "state"
    up = subprocess.Popen([*UP, "--state-dir", str(state)], cwd=ROOT, stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL)
    kids = {}
    try:
        wait_until(lambda: says(state / "sitl.log", "clock started") and says(state / "companion-sys1.log",
                                                                               "controller "), "up never started", 60)
        kids = children(up.pid)
        assert {"sitl", "companion"} <= {cmd.split()[3] for cmd in kids.values()}, kids
        up.send_signal(signal.SIGKILL)
        up.wait()
        wait_until(lambda: all(gone(pid) for pid in kids), f"children outlived the launcher: {kids}")
    finally:
        for pid in kids:
            if not gone(pid):
                os.kill(pid, signal.SIGKILL)
    # they stopped on the SIGTERM the kernel sent, cleanly: the logs end as a normal stop ends
    assert "companion sys1: stopped (SIGTERM)" in (state / "companion-sys1.log").read_text()
    assert "simulated " in (state / "sitl.log").read_text()


@linux_only
def test_the_watchdog_stops_a_child_where_prctl_is_not_used(tmp_path):
    """The fallback alone: a child that watches its parent's pid ends when the parent is killed."""
    child = ("import time; from missions.parent_watch import follow_parent; "
             "print(follow_parent(kernel=False), flush=True); time.sleep(60)")
    parent = ("import os, subprocess, sys; "
              f"p = subprocess.Popen([sys.executable, '-c', {child!r}], env={{**os.environ, {PARENT_ENV!r}: "
              "str(os.getpid())}); print(p.pid, flush=True); p.wait()")
    proc = subprocess.Popen([sys.executable, "-c", parent], cwd=ROOT, stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    grandchild = int(proc.stdout.readline())
    try:
        assert proc.stdout.readline().strip() == "watchdog"
        assert not gone(grandchild)
        proc.kill()
        proc.wait()
        wait_until(lambda: gone(grandchild), "the watched child outlived its parent")
    finally:
        if not gone(grandchild):
            os.kill(grandchild, signal.SIGKILL)


@linux_only
def test_a_port_held_by_a_stale_process_is_named_with_its_pid_and_command(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", "import socket, sys, time; s = socket.socket(); "
                               "s.bind(('127.0.0.1', 0)); s.listen(); print(s.getsockname()[1], flush=True); "
                               "time.sleep(60)"], stdout=subprocess.PIPE, text=True)
    try:
        port = int(holder.stdout.readline())
        up = subprocess.run([*UP[:-8], "--sim-port", str(port), "--gcs-port", "0", "--api-port", "0",
                             "--no-armband", "--state-dir", str(tmp_path / "state")], cwd=ROOT,
                            capture_output=True, text=True, timeout=60)
    finally:
        holder.kill()
        holder.wait()
    assert up.returncode == 1
    lines = up.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in up.stderr, up.stderr
    assert lines[0] == (f"quatstack up: error: port {port} (TCP, the simulator's vehicle 1) is held by pid "
                        f"{holder.pid} ({sys.executable} -c import socket, sys, time; s = socket.socket(); "
                        f"s.bind(('127.0.0.1', 0)); s.listen(); print(s.getsockname()[1], flush=True); "
                        f"time.sleep(60)): stop it (kill {holder.pid}) or choose another port")
    assert not (tmp_path / "state" / "sitl.log").exists()  # nothing was started
