"""The soak's drags of the hand's gizmo: minimum-jerk moves at 20 Hz, some with bad values."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ...core import commands as cmd
from ...core.session import Session
from ...paper.path import min_jerk
from ..wsclient import ViserClient
from .report import SoakReport

__all__ = ["BAD_TARGETS", "Gesture", "Gestures"]

BAD_TARGETS: tuple[tuple[float, float, float], ...] = (
    (math.nan, 0.0, 1.0),
    (math.inf, 0.0, 0.0),
    (0.0, -math.inf, 1.0),
    (1e9, -1e9, 1e9),
    (-1e9, 0.0, 0.0),
    (40.0, 0.0, 1.0),
    (2.0, 0.0, -5.0),
)
"""Gizmo positions a broken or hostile client may send [m]."""


@dataclasses.dataclass
class Gesture:
    """One drag from ``start`` to ``goal`` [m], Shape (3,), over ``duration_s`` from ``t0``
    (``time.monotonic`` [s]), sent by ``client`` (None: submitted to the session)."""

    start: np.ndarray
    goal: np.ndarray
    t0: float
    duration_s: float
    client: ViserClient | None
    started: bool = False


class Gestures:
    """The drag in progress, or a random pause before the next one.

    Args:
        session: The demo's session (hand target, rest pose; receives drags without client).
        rng: The soak's random generator.
        report: Counts drag updates and bad ones.
        bad_fraction: Fraction of the updates sent with one of :data:`BAD_TARGETS` [-].
        pick_client: A connected client to drag through, or None.
    """

    def __init__(
        self,
        session: Session,
        rng: np.random.Generator,
        report: SoakReport,
        bad_fraction: float,
        pick_client: Callable[[], ViserClient | None],
    ) -> None:
        self.session = session
        self.rng = rng
        self.report = report
        self.bad_fraction = bad_fraction
        self.pick_client = pick_client
        self.gesture: Gesture | None = None

    @property
    def client(self) -> ViserClient | None:
        """The client of the drag in progress (None without one)."""
        return None if self.gesture is None else self.gesture.client

    def cancel(self) -> None:
        """Forget the drag in progress (its client left)."""
        self.gesture = None

    def tick(self, now: float) -> None:
        """One 20 Hz tick at ``now`` (``time.monotonic`` [s]) of the current gesture."""
        g = self.gesture
        if g is None:
            if self.rng.random() < 0.08:
                self._new_gesture(now)
            return
        if g.client is not None and g.client.closed.is_set():
            self.gesture = None
            return
        if not g.started:
            self._drag_to(None, g.client, "start")
            g.started = True
        u = (now - g.t0) / g.duration_s
        p = g.start + min_jerk(u) * (g.goal - g.start)
        r = self.report
        if self.rng.random() < self.bad_fraction:
            p = np.array(BAD_TARGETS[int(self.rng.integers(len(BAD_TARGETS)))])
            r.bad_drags += 1
        self._drag_to(p, g.client)
        r.drags += 1
        if u >= 1.0:
            self._drag_to(None, g.client, "end")
            self.gesture = None

    def _home(self) -> np.ndarray:
        return np.asarray(self.session.world.rest_target(), dtype=float)

    def _drag_to(self, p: Any, client: ViserClient | None, phase: str = "update") -> None:
        if client is not None and not client.closed.is_set():
            client.drag(p, phase)
        elif phase == "update":
            self.session.submit(cmd.SetHandTarget.of(p))

    def _new_gesture(self, now: float) -> None:
        """From the current target to a random goal near the rest pose; one in ten is wild
        (far and fast)."""
        rng = self.rng
        start = np.asarray(self.session.latest().p_world_target, dtype=float)
        if not np.all(np.isfinite(start)):
            start = self._home()
        wild = rng.random() < 0.1
        span = np.array([1.5, 1.5, 1.0]) if wild else np.array([0.6, 0.6, 0.35])
        goal = self._home() + rng.uniform(-span, span) + np.array([0.2, 0.0, 0.0])
        duration = float(rng.uniform(0.3, 1.0) if wild else rng.uniform(1.0, 4.0))
        self.gesture = Gesture(start, goal, now, duration, self.pick_client())
