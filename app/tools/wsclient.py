"""A raw websocket client of a viser server, speaking its wire protocol as a browser does.

The soak (:mod:`.soak`), the benchmark's load clients (:mod:`.bench.clients`) and the tests
drive the demo through it: it connects to ``ws://127.0.0.1:<port>`` with the subprotocol
``viser-v<version>``, reports a camera first (viser registers a client, and runs GUI
callbacks for it, only after that first camera message), decodes every server frame (an
8-byte size, an 8-byte compressed size, a zstd block holding a msgpack batch
``{"messages": [...]}``) in a reader thread, and sends plain msgpack messages: GUI value
updates and the gizmo's drag start / update / end.

viser ends the replay of its persistent state to a new connection with a
``ReplayDoneMessage``: :meth:`ViserClient.wait_replayed` waits for it, so a test knows it
holds the whole initial state without sleeping. :meth:`ViserClient.sync` is a barrier for
live traffic: everything the server broadcast before the call has arrived when it returns.

Typical use::

    client = connect(server)  # registered, initial state received
    try:
        client.drag(None, "start")
        client.drag((1.0, 0.0, 1.0))
        client.set_gui(ui.object_dropdown, "rope")
        messages = client.snapshot()
    finally:
        client.close()  # or client.drop(): cut the connection without a goodbye
"""

from __future__ import annotations

import collections
import contextlib
import itertools
import socket
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any
from urllib.parse import urlencode

import msgspec
import viser
import zstandard
from websockets.sync.client import ClientConnection
from websockets.sync.client import connect as _ws_connect

__all__ = ["GIZMO", "ViserClient", "camera_message", "connect", "wait_until"]

GIZMO = "/human/gizmo"
"""Scene name of the hand's transform control (:class:`cocarry.app.web.panel.DemoUI`)."""

REPLAY_DONE = "ReplayDoneMessage"
"""Type of the message that ends viser's replay of its state to a new connection."""

_sync_ids = itertools.count(1)


def wait_until(
    pred: Callable[[], object],
    timeout_s: float = 30.0,
    what: str = "condition",
    interval_s: float = 0.01,
) -> None:
    """Poll ``pred()`` until it is true.

    Args:
        pred: The condition; called every ``interval_s`` (and once more at the deadline).
        timeout_s: How long to wait at the most [s].
        what: What is awaited, for the error message.
        interval_s: Poll period [s].

    Raises:
        TimeoutError: ``pred()`` was still false after ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        if pred():
            return
        if time.monotonic() >= deadline:
            raise TimeoutError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(interval_s)


def camera_message(
    position: Sequence[float] = (1.0, -3.0, 2.0),
    look_at: Sequence[float] = (1.5, 0.0, 0.8),
) -> dict[str, Any]:
    """A ``ViewerCameraMessage`` as a browser sends it (800 × 600 view, +z up)."""
    return {
        "type": "ViewerCameraMessage",
        "wxyz": [1.0, 0.0, 0.0, 0.0],
        "position": [float(v) for v in position],
        "fov": 0.9,
        "near": 0.01,
        "far": 100.0,
        "image_height": 600,
        "image_width": 800,
        "look_at": [float(v) for v in look_at],
        "up_direction": [0.0, 0.0, 1.0],
    }


class ViserClient:
    """One websocket connection to a viser server, with a thread that decodes its frames.

    The constructor connects and sends the camera message; it does not wait for the server
    to register the client (see :func:`connect`, which does).

    Args:
        port: The server's port.
        keep: How many decoded messages to keep, oldest dropped first [-]; None: all.
        timeout_s: Connection (opening handshake) timeout [s].
        host: The server's address.
        decode: Decode every frame; False only reads and counts the frames (a load client
            whose own CPU stays small, as the benchmark's).
        token: The server's access token (sent as ``?token=``); None: none.
    """

    def __init__(
        self,
        port: int,
        keep: int | None = 2000,
        timeout_s: float = 20.0,
        host: str = "127.0.0.1",
        decode: bool = True,
        token: str | None = None,
    ) -> None:
        self.port = int(port)
        self.decode = decode
        query = "" if token is None else f"/?{urlencode({'token': token})}"
        self.ws: ClientConnection = _ws_connect(
            f"ws://{host}:{self.port}{query}",
            subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
            max_size=None,
            open_timeout=timeout_s,
        )
        self.messages: collections.deque[dict[str, Any]] = collections.deque(maxlen=keep)
        self.count = 0
        """Messages received so far."""
        self.bytes = 0
        """Frame bytes received so far."""
        self.decode_errors = 0
        """Frames that could not be decoded (counted and skipped)."""
        self.initial: int | None = None
        """Messages of the initial state, its end marker included (None before it ended):
        with ``keep=None``, ``snapshot()[initial:]`` is the live traffic."""
        self.closed = threading.Event()
        """Set once the connection is closed (by either side) and the reader has ended."""
        self.replayed = threading.Event()
        """Set once the replay of the server's state has arrived (``ReplayDoneMessage``)."""
        self._lock = threading.Lock()
        self._dctx = zstandard.ZstdDecompressor()
        self._thread = threading.Thread(target=self._read, name="viser-ws-client", daemon=True)
        self._thread.start()
        self.send(camera_message())

    def __enter__(self) -> ViserClient:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ receiving
    def _read(self) -> None:
        try:
            for frame in self.ws:
                if not isinstance(frame, bytes):
                    continue
                self.bytes += len(frame)
                if not self.decode:
                    continue
                try:
                    size = int.from_bytes(frame[0:8], "little")
                    csize = int.from_bytes(frame[8:16], "little")
                    inner = self._dctx.decompress(frame[16 : 16 + csize], max_output_size=size)
                    batch = msgspec.msgpack.decode(inner)["messages"]
                except Exception:  # a frame we cannot read is counted, not fatal
                    self.decode_errors += 1
                    continue
                with self._lock:
                    for m in batch:
                        self.messages.append(m)
                        self.count += 1
                        if self.initial is None and m.get("type") == REPLAY_DONE:
                            self.initial = self.count
                            self.replayed.set()
        except Exception:  # closed
            pass
        finally:
            self.closed.set()

    def snapshot(self) -> list[dict[str, Any]]:
        """The kept messages, oldest first (a copy)."""
        with self._lock:
            return list(self.messages)

    def wait_replayed(self, timeout_s: float = 30.0) -> None:
        """Wait until the whole initial state has arrived.

        Raises:
            TimeoutError: Not within ``timeout_s``.
        """
        if not self.replayed.wait(timeout_s):
            raise TimeoutError(f"no end of the initial state ({REPLAY_DONE}) in {timeout_s:g} s")

    def sync(self, server: viser.ViserServer, timeout_s: float = 30.0) -> None:
        """Barrier: return once every message ``server`` broadcast before the call arrived.

        Adds an empty scene frame (``/_wsclient_sync/<n>``), waits for it (the broadcast
        stream is ordered) and removes it again.

        Raises:
            TimeoutError: The marker did not arrive within ``timeout_s``.
        """
        name = f"/_wsclient_sync/{next(_sync_ids)}"
        handle = server.scene.add_frame(name, show_axes=False)
        try:

            def arrived() -> bool:
                with self._lock:
                    return any(m.get("name") == name for m in reversed(self.messages))

            wait_until(arrived, timeout_s, f"the sync marker {name}")
        finally:
            handle.remove()

    # ------------------------------------------------------------------ sending
    def send(self, message: dict[str, Any]) -> None:
        """Send one message (msgpack), as the browser does."""
        self.ws.send(msgspec.msgpack.encode(message))

    def drag(self, position: Any = None, phase: str = "update", name: str = GIZMO) -> None:
        """A gizmo drag message: ``start``, ``update`` (to ``position`` [m]) or ``end``."""
        if phase == "start":
            self.send({"type": "TransformControlsDragStartMessage", "name": name, "owner": ""})
        elif phase == "end":
            self.send({"type": "TransformControlsDragEndMessage", "name": name, "owner": ""})
        elif phase == "update":
            self.send(
                {
                    "type": "TransformControlsUpdateMessage",
                    "name": name,
                    "wxyz": [1.0, 0.0, 0.0, 0.0],
                    "position": [float(v) for v in position],
                    "owner": "",
                }
            )
        else:
            raise ValueError(f"phase must be 'start', 'update' or 'end', got {phase!r}")

    def set_gui(self, handle: Any, value: Any) -> None:
        """Set a GUI input's value as a browser would (``GuiUpdateMessage``; buttons: True).

        Args:
            handle: A viser GUI handle, or its uuid.
            value: The new value (not clamped: a browser may send anything).
        """
        uuid = handle if isinstance(handle, str) else handle._impl.uuid
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})

    # ------------------------------------------------------------------ leaving
    def close(self) -> None:
        """Close politely (websocket close handshake) and wait for the reader."""
        with contextlib.suppress(Exception):
            self.ws.close()
        self._thread.join(5.0)

    def drop(self) -> None:
        """Vanish without a goodbye (the TCP connection is cut, as by a closed laptop)."""
        with contextlib.suppress(Exception):
            self.ws.socket.shutdown(socket.SHUT_RDWR)
        with contextlib.suppress(Exception):
            self.ws.socket.close()
        self._thread.join(5.0)


def connect(
    server: viser.ViserServer,
    keep: int | None = 2000,
    timeout_s: float = 30.0,
    token: str | None = None,
) -> ViserClient:
    """Connect to ``server`` and wait until it registered the client and sent its state.

    A registered client is in ``server.get_clients()`` (its GUI messages run callbacks);
    the initial state is everything up to viser's end-of-replay marker.

    Args:
        server: A running viser server (on loopback).
        keep: Messages to keep (see :class:`ViserClient`); None: all.
        timeout_s: How long each of connecting, registering and the replay may take [s].
        token: The server's access token, if it requires one.

    Raises:
        TimeoutError: Not registered, or no initial state, within ``timeout_s``.
    """
    before = set(server.get_clients())
    client = ViserClient(int(server.get_port()), keep=keep, timeout_s=timeout_s, token=token)
    try:
        wait_until(
            lambda: bool(set(server.get_clients()) - before),
            timeout_s,
            "viser to register the client (after its camera message)",
        )
        client.wait_replayed(timeout_s)
    except BaseException:
        client.close()
        raise
    return client
