"""Loopback networking helpers shared by the servers and their tests."""

from __future__ import annotations

import socket

__all__ = ["LOOPBACK_HOSTS", "free_port"]

LOOPBACK_HOSTS: frozenset[str] = frozenset({"127.0.0.1", "localhost", "::1"})
"""Host names that keep a server on this machine."""


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free on ``host`` right now (the OS picks it; another process may
    take it before it is bound, so servers that can bind port 0 should do that instead)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])
