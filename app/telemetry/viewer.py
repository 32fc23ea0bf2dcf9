"""Rerun's web viewer served on loopback, in a subprocess that cannot outlive this process.

The SDK's own ``serve_grpc``/``serve_web_viewer`` listen on every interface (0.0.0.0); the
rerun CLI takes ``--bind``, so :class:`ServedViewer` runs ``rerun --serve-web --bind
127.0.0.1`` (web viewer over HTTP + gRPC proxy) under a tiny ``sh`` watchdog that ends it when
this process goes away.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
from pathlib import Path
from typing import Any

from ..core.net import free_port
from .params import TelemetryError

__all__ = ["ServedViewer", "rerun_cli"]

_LOG = logging.getLogger(__name__)

_WATCHDOG_SH = """
"$@" &
child=$!
echo "$child"
read -r _ignored
kill "$child" 2>/dev/null
wait "$child"
"""
"""Runs the viewer and kills it when stdin reaches EOF: when this process closes the pipe or
dies in any way (even SIGKILL), so no viewer server outlives the app."""


def rerun_cli() -> str:
    """Path of the ``rerun`` executable: ``$RERUN_CLI_PATH``, rerun-sdk's own, or on ``PATH``.

    Raises:
        TelemetryError: None found.
    """
    env = os.environ.get("RERUN_CLI_PATH")
    if env:
        return env
    import rerun_cli as package

    exe = Path(package.__file__).parent / ("rerun.exe" if sys.platform == "win32" else "rerun")
    if exe.is_file():
        return str(exe)
    found = shutil.which("rerun")
    if found is None:
        raise TelemetryError("the rerun CLI is missing: reinstall rerun-sdk")
    return found


class ServedViewer:
    """``rerun --serve-web`` bound to 127.0.0.1: web viewer (HTTP) + gRPC proxy, loopback only.

    Args:
        memory_limit: Memory the gRPC proxy keeps for late viewers (e.g. ``512MiB``).
        timeout_s: How long both ports may take to listen [s].

    Raises:
        TelemetryError: The viewer exited at start or did not listen in time.
    """

    def __init__(self, memory_limit: str, timeout_s: float = 20.0) -> None:
        self.grpc_port, self.web_port = free_port(), free_port()
        args = [
            rerun_cli(), "--serve-web", "--bind", "127.0.0.1",
            "--port", str(self.grpc_port), "--web-viewer-port", str(self.web_port),
            "--server-memory-limit", memory_limit,
        ]  # fmt: skip
        env = dict(os.environ, RERUN_ANALYTICS="false")
        sh = shutil.which("sh")
        # Not a POSIX system (no sh): no watchdog.
        cmd_line = args if sh is None else [sh, "-c", _WATCHDOG_SH, "sh", *args]
        self.proc = subprocess.Popen(
            cmd_line,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
        )
        self._pid = self.proc.pid
        if sh is not None and self.proc.stdout is not None:
            first = self.proc.stdout.readline().decode(errors="replace").strip()
            if first.isdigit():
                self._pid = int(first)
        for stream in (self.proc.stdout, self.proc.stderr):  # never block the viewer on a pipe
            if stream is not None:
                threading.Thread(target=self._drain, args=(stream,), daemon=True).start()
        self._wait_listening(timeout_s)
        self.grpc_url = f"rerun+http://127.0.0.1:{self.grpc_port}/proxy"
        """Where a recording stream connects (``rerun --connect URL`` opens a native viewer)."""
        quoted = urllib.parse.quote(self.grpc_url, safe="")
        self.viewer_url = f"http://127.0.0.1:{self.web_port}/?url={quoted}"
        """The link a browser opens: the web viewer, pointed at the proxy."""

    def _wait_listening(self, timeout_s: float) -> None:
        """Block until both ports accept connections (TelemetryError when it cannot)."""
        deadline = time.monotonic() + timeout_s
        pending = {self.grpc_port, self.web_port}
        while pending:
            if self.proc.poll() is not None:
                raise TelemetryError(
                    f"the rerun web viewer exited at start (status {self.proc.returncode}); "
                    "run `rerun --serve-web --bind 127.0.0.1` to see why"
                )
            if time.monotonic() > deadline:
                self.close()
                raise TelemetryError(f"the rerun web viewer did not listen within {timeout_s} s")
            for port in list(pending):
                with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
                    probe.settimeout(0.2)
                    if probe.connect_ex(("127.0.0.1", port)) == 0:
                        pending.discard(port)
            time.sleep(0.05)

    @staticmethod
    def _drain(stream: Any) -> None:
        try:
            for line in stream:
                _LOG.debug("rerun viewer: %s", line.decode(errors="replace").rstrip())
        except (OSError, ValueError):
            pass

    @property
    def pid(self) -> int:
        """Process id of the viewer itself (not of its watchdog)."""
        return self._pid

    def close(self) -> None:
        """End the viewer (EOF to its watchdog; SIGKILL after 5 s)."""
        if self.proc.stdin is not None:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()  # EOF: the watchdog ends the viewer
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(OSError):
                os.kill(self._pid, signal.SIGKILL)
            self.proc.kill()
            self.proc.wait(timeout=5)
