"""Load clients for the render benchmark: raw websocket clients in a subprocess.

:func:`raw_clients` runs this module (``python -m cocarry.app.tools.bench.clients PORT N``) so
the clients' reading costs no CPU of the measured process. Each client is a
:class:`~cocarry.app.tools.wsclient.ViserClient` that reports a camera, as a browser does, and
reads every frame without decoding it; all close when stdin ends.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

from ..wsclient import ViserClient

__all__ = ["main", "raw_clients"]


@contextlib.contextmanager
def raw_clients(server: Any, n: int, timeout_s: float = 30.0) -> Iterator[None]:
    """``n`` raw websocket clients of the viser ``server``, connected (registered by viser) on
    entry and closed on exit.

    Raises:
        RuntimeError: They did not connect within ``timeout_s`` [s], or their process ended.
    """
    if n == 0:
        yield
        return
    n_before = len(server.get_clients())
    proc = subprocess.Popen(
        [sys.executable, "-m", __name__, str(int(server.get_port())), str(n)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + timeout_s
        while len(server.get_clients()) < n_before + n:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f"{n} raw websocket clients did not connect")
            time.sleep(0.02)
        time.sleep(0.3)  # the initial scene goes out to the new clients
        yield
    finally:
        with contextlib.suppress(Exception):
            assert proc.stdin is not None
            proc.stdin.close()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def main(argv: list[str] | None = None) -> int:
    """Connect ``N`` clients to the loopback port ``PORT``, print ``ready``, read stdin to its
    end, then close them."""
    port, n = (int(v) for v in (sys.argv[1:] if argv is None else argv))
    clients = [ViserClient(port, keep=0, decode=False) for _ in range(n)]
    print("ready", flush=True)
    sys.stdin.read()
    for client in clients:
        client.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
