"""Runs a :class:`cocarry.app.core.session.Session` in its own thread, paced to real time.

The loop advances the session one control period at a time and sleeps so that simulated time
tracks wall time times a speed factor (0.25x ... 2x for slow motion). When the machine cannot
keep up, it does not pretend: it skips the sleep, the measured real-time factor drops below the
requested speed, and the session's snapshot says so. An exception inside a step is caught and
reported (the loop goes on after the session resets itself), so the thread never dies silently.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Protocol

__all__ = ["SPEEDS", "SessionRunner", "Steppable", "check_speed"]

_LOG = logging.getLogger(__name__)

SPEEDS = (0.25, 0.5, 1.0, 2.0)
"""Simulation speeds offered in the UI (simulated seconds per wall second)."""


def check_speed(speed: float, name: str = "speed") -> float:
    """``speed`` (simulated s per wall s) as a float; ValueError unless in (0, 8]."""
    if not (0.0 < float(speed) <= 8.0):
        raise ValueError(f"{name} must be in (0, 8], e.g. 0.25, 0.5, 1 or 2; got {speed!r}")
    return float(speed)


class Steppable(Protocol):
    """What the runner needs from a session (a :class:`~.session.Session` or a twin pair)."""

    @property
    def control_dt_s(self) -> float: ...

    def step(self) -> None: ...

    def set_loop_stats(self, rtf: float, control_rate_hz: float) -> None: ...

    def recover(self, error: BaseException) -> None: ...

    @property
    def paused(self) -> bool: ...


class SessionRunner:
    """Steps ``session`` in a daemon thread at ``speed`` x real time.

    Args:
        session: The session to drive.
        speed: Initial speed factor (simulated s per wall s), one of :data:`SPEEDS` or any
            value in (0, 8].
        stats_window_s: Wall-time window over which RTF and control rate are measured [s].
    """

    def __init__(self, session: Steppable, speed: float = 1.0, stats_window_s: float = 0.5):
        self.session = session
        self._speed = check_speed(speed)
        self._stats_window_s = stats_window_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.errors = 0
        """Control steps that raised (each one was followed by ``session.recover``)."""
        self.consecutive_errors = 0
        """Failed steps since the last one that succeeded."""
        self.last_error = ""
        """``Type: message`` of the last exception in a step ('' before the first)."""
        self.deadline_misses = 0
        """Control periods that started later than one period behind schedule."""

    @property
    def speed(self) -> float:
        """Current speed factor."""
        return self._speed

    def set_speed(self, speed: float) -> None:
        """Change the speed factor; takes effect at the next step."""
        self._speed = check_speed(speed)

    @property
    def running(self) -> bool:
        """Whether the loop thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start the loop thread (idempotent)."""
        if self.running:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="cocarry-control", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the loop thread and wait for it."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._thread = None

    def _loop(self) -> None:
        dt = self.session.control_dt_s
        sim_elapsed = 0.0
        wall_start = time.perf_counter()
        speed = self._speed
        win_wall0, win_steps, win_sim = wall_start, 0, 0.0
        while not self._stop.is_set():
            if speed != self._speed or self.session.paused:
                # Re-anchor the schedule after a speed change or while paused.
                speed = self._speed
                wall_start, sim_elapsed = time.perf_counter(), 0.0
            if self.session.paused:
                self._safe_step()  # applies commands (e.g. resume), does not advance time
                time.sleep(0.01)
                continue
            self._safe_step()
            sim_elapsed += dt
            win_steps += 1
            win_sim += dt
            now = time.perf_counter()
            target = wall_start + sim_elapsed / speed
            lag = now - target
            if lag < 0:
                time.sleep(-lag)
            else:
                # Behind schedule: still yield, or readers waiting for the session's lock
                # (the UI's latest()) starve exactly when they should show the slowdown.
                time.sleep(0)
            if lag > dt / speed:
                self.deadline_misses += 1
                if lag > 0.25:  # far behind: drop the backlog instead of racing to catch up
                    wall_start, sim_elapsed = now, 0.0
            now = time.perf_counter()
            if now - win_wall0 >= self._stats_window_s:
                wall = now - win_wall0
                self.session.set_loop_stats(win_sim / wall, win_steps / wall)
                win_wall0, win_steps, win_sim = now, 0, 0.0

    def _safe_step(self) -> None:
        try:
            self.session.step()
            self.consecutive_errors = 0
        except Exception as error:  # supervised: report, recover, go on
            self.errors += 1
            self.consecutive_errors += 1
            self.last_error = f"{type(error).__name__}: {error}"
            _LOG.exception("control step failed; resetting the session")
            backoff_s = 0.0
            try:
                self.session.recover(error)
            except Exception:
                _LOG.exception("recovery failed")
                backoff_s = 0.1
            if self.consecutive_errors > 2:
                # A fault that survives the resets: retry, but do not spin re-raising it.
                backoff_s = max(backoff_s, min(1.0, 0.05 * 2 ** (self.consecutive_errors - 3)))
            if backoff_s:
                time.sleep(backoff_s)
