"""The soak's websocket clients: connected throughout, one replaced every few seconds."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..wsclient import ViserClient, connect
from .report import SoakReport

__all__ = ["ClientPool"]


class ClientPool:
    """Raw websocket clients of the demo's viser server, as browsers that come and go.

    Args:
        server: The demo's viser server (on loopback).
        rng: The soak's random generator (which client acts, how one leaves).
        report: Counts connects, disconnects and failed connections.
    """

    def __init__(self, server: Any, rng: np.random.Generator, report: SoakReport) -> None:
        self.server = server
        self.rng = rng
        self.report = report
        self.clients: list[ViserClient] = []

    def connect(self) -> None:
        """A new client, once viser registered it (its GUI messages count only then)."""
        try:
            client = connect(self.server, keep=2000, timeout_s=20.0)
        except TimeoutError as error:  # a loopback server that cannot take a client
            self.report.driver_errors += 1
            self.report.note_error(f"soak client: {error}")
            return
        self.clients.append(client)
        self.report.connects += 1

    def churn(self, dragging: ViserClient | None) -> ViserClient | None:
        """One client leaves (politely or by dropping its socket) and a new one joins.

        Args:
            dragging: The client of the gesture in progress, if any: it is the one to leave
                half of the time (a disconnect mid-drag).

        Returns:
            The client that left; None when there was none.
        """
        if not self.clients:
            return None
        if dragging is not None and self.rng.random() < 0.5:
            victim = dragging
        else:
            victim = self.clients[int(self.rng.integers(len(self.clients)))]
        self._disconnect(victim, dragging)
        self.connect()
        return victim

    def _disconnect(self, client: ViserClient, dragging: ViserClient | None) -> None:
        r = self.report
        if client is dragging:
            r.mid_drag_disconnects += 1
        self.clients.remove(client)
        if self.rng.random() < 0.5:
            client.close()
        else:
            client.drop()
        r.disconnects += 1

    def pick(self) -> ViserClient | None:
        """A random connected client; None when there is none."""
        alive = [c for c in self.clients if not c.closed.is_set()]
        return alive[int(self.rng.integers(len(alive)))] if alive else None

    def set_gui(self, handle: Any, value: Any) -> None:
        """Set a GUI value through a client (as a browser would) or on the server."""
        client = self.pick()
        if client is not None:
            client.set_gui(handle, value)
        else:
            handle.value = value

    def close_all(self) -> None:
        """Close every client politely."""
        for client in list(self.clients):
            client.close()
        self.clients.clear()
