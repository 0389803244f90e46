"""Who holds a local port: the pid and command line of the process whose socket is bound to it.

    port_holder(4560, "tcp")   # "pid 4242 (python -m missions.cli sitl demo_field --base-port 4560)", or None

Linux only, from /proc: the socket's inode in /proc/net/{tcp,tcp6,udp,udp6} (a TCP socket only
when it listens), then the process with that inode among its /proc/PID/fd links.  None where
/proc is absent, nothing holds the port, or the holder is another user's process (its fds are
not ours to read).
"""

from __future__ import annotations

import os
from pathlib import Path

TCP_LISTEN = "0A"  # /proc/net/tcp st


def port_inodes(port: int, kind: str, proc: Path = Path("/proc")) -> set[str]:
    """The inodes of the `kind` ("tcp" / "udp") sockets bound to local `port`."""
    found = set()
    for table in (proc / "net" / kind, proc / "net" / f"{kind}6"):
        try:
            lines = table.read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) < 10 or int(fields[1].rsplit(":", 1)[1], 16) != port:
                continue
            if kind == "tcp" and fields[3] != TCP_LISTEN:
                continue
            found.add(fields[9])
    found.discard("0")
    return found


def port_holder(port: int, kind: str = "tcp", proc: Path = Path("/proc")) -> str | None:
    """"pid N (command line)" of a process holding `port`, or None (module docstring)."""
    inodes = {f"socket:[{inode}]" for inode in port_inodes(port, kind, proc)}
    if not inodes:
        return None
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            links = {os.readlink(fd) for fd in (entry / "fd").iterdir()}
            if links & inodes:
                command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
                return f"pid {entry.name} ({command[:200] or '?'})"
        except OSError:  # gone meanwhile, or not ours
            continue
    return None
