"""Notices of accepted parameter changes: their wording and their coalescing during a drag.

A notice says the old and new values with their units (``admittance: M 6 → 8 kg``). While a
slider is dragged, at most one per parameter per :data:`CHANGE_NOTICE_WINDOW_S` of simulated
time, the last one with the final value.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["CHANGE_NOTICE_WINDOW_S", "ChangeNotices", "change_text", "format_value"]

CHANGE_NOTICE_WINDOW_S = 0.5
"""At most one notice per parameter per this much simulated time [s]: a slider drag sends
tens of updates per second; the notices say where it went, not every step on the way."""


def format_value(value: Any, digits: int) -> str:
    """A parameter value for a notice: ``6``, ``0.25``, ``(6, 6, 8)`` for unequal axes."""
    if isinstance(value, (tuple, list, np.ndarray)):
        values = [float(v) for v in value]
        if values and all(v == values[0] for v in values):
            return f"{values[0]:.{digits}g}"
        return "(" + ", ".join(f"{v:.{digits}g}" for v in values) + ")"
    return f"{float(value):.{digits}g}"


def change_text(label: str, old: Any, new: Any, unit: str) -> str:
    """``"<label> <old> → <new> <unit>"``, with enough digits that old and new differ."""
    for digits in (4, 6, 9, 17):
        a, b = format_value(old, digits), format_value(new, digits)
        if a != b:
            break
    if unit.startswith("\u00d7"):  # a factor (multiplication sign): 1x -> 0.5x, no spaces
        return f"{label} {a}{unit} → {b}{unit}"
    return f"{label} {a} → {b} {unit}".rstrip()


class ChangeNotices:
    """Coalesces the notices of parameter changes (see :data:`CHANGE_NOTICE_WINDOW_S`).

    The first change of a parameter is noticed at once. Changes within the window after a
    notice wait; when the window has passed, one notice says where they went (from the
    value before the first of them to the last). Time is counted in control periods
    (``Session.step`` calls, paused ones included: a paused session's time stands still,
    but its commands are still applied and noticed).

    Args:
        notice: Records a message (``Session.notice``).
        window_ticks: The window in control periods, >= 1.
    """

    def __init__(self, notice: Callable[[str], None], window_ticks: int) -> None:
        self._notice = notice
        self._window = max(1, int(window_ticks))
        self._last: dict[str, int] = {}
        """label -> tick of its last notice."""
        self.pending: dict[str, tuple[Any, Any, str]] = {}
        """label -> (value before the first waiting change, latest value, unit)."""

    def changed(self, label: str, old: Any, new: Any, unit: str, tick: int) -> None:
        """``label`` went from ``old`` to ``new`` [``unit``] at control period ``tick``."""
        if _same(old, new):
            return
        waiting = self.pending.get(label)
        if waiting is not None:
            self.pending[label] = (waiting[0], new, unit)
        elif tick - self._last.get(label, -(10**12)) >= self._window:
            self._last[label] = tick
            self._notice(change_text(label, old, new, unit))
        else:
            self.pending[label] = (old, new, unit)

    def flush(self, tick: int, force: bool = False) -> None:
        """Notice the waiting changes whose window has passed (every one if ``force``)."""
        for label, (old, new, unit) in list(self.pending.items()):
            if force or tick - self._last.get(label, -(10**12)) >= self._window:
                del self.pending[label]
                if not _same(old, new):  # a drag that came back where it started says nothing
                    self._last[label] = tick
                    self._notice(change_text(label, old, new, unit))

    def clear(self) -> None:
        """Forget waiting changes (the settings were restored from the start parameters)."""
        self.pending.clear()
        self._last.clear()


def _same(a: Any, b: Any) -> bool:
    return bool(np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float)))
