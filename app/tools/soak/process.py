"""Figures of this process read from ``/proc`` (Linux): memory and listening sockets."""

from __future__ import annotations

import contextlib
import math
import os
import socket
from pathlib import Path

__all__ = ["LOOPBACK_IPS", "listening_sockets", "peak_rss_mb", "rss_mb"]

LOOPBACK_IPS = ("127.0.0.1", "::1", "::ffff:127.0.0.1")
"""Addresses of a listening socket that only this machine can reach."""


def _status_kb(field: str) -> float:
    """A ``/proc/self/status`` field in kB (NaN when absent)."""
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith(field + ":"):
                return float(line.split()[1])
    return math.nan  # pragma: no cover - not Linux


def rss_mb() -> float:
    """Resident set size of this process [MB] (``VmRSS``)."""
    return _status_kb("VmRSS") / 1024.0


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far [MB] (``VmHWM``)."""
    return _status_kb("VmHWM") / 1024.0


def _hex_ip(text: str) -> str:
    """An address as ``/proc/net/tcp[6]`` writes it (hex, host byte order per word)."""
    raw = bytes.fromhex(text)
    if len(raw) == 4:
        return socket.inet_ntop(socket.AF_INET, raw[::-1])
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words)


def listening_sockets(pid: int | None = None) -> list[tuple[str, int]]:
    """TCP sockets in LISTEN state owned by process ``pid`` (default: this one).

    Read from ``/proc/net/tcp``/``tcp6`` and the process' open file descriptors.

    Returns:
        ``(ip, port)`` for each listening socket, e.g. ``("127.0.0.1", 8080)``.
    """
    pid = os.getpid() if pid is None else pid
    inodes: set[str] = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in fd_dir.iterdir():
        with contextlib.suppress(OSError):
            target = os.readlink(fd)
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    out: list[tuple[str, int]] = []
    for table in ("tcp", "tcp6"):
        path = Path(f"/proc/{pid}/net/{table}")
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            fields = line.split()
            if len(fields) < 10 or fields[3] != "0A" or fields[9] not in inodes:  # 0A: LISTEN
                continue
            ip_hex, port_hex = fields[1].split(":")
            out.append((_hex_ip(ip_hex), int(port_hex, 16)))
    return out
