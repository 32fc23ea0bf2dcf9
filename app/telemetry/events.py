"""The event log (``/events``): the level a session notice gets, and how lines are sent.

Events are the session's coalesced notices (object/controller/parameter switches, reset,
tare, protective stops), pause/resume, and telemetry's own (outputs started, stopped, failed).
"""

from __future__ import annotations

import numpy as np
import rerun.archetypes as rra
from rerun._send_columns import TimeColumn
from rerun.recording_stream import RecordingStream

from ..core.snapshot import Snapshot
from . import blueprint as bp

__all__ = ["new_notices", "notice_level", "send_events"]

Event = tuple[int, str, str]
"""An event-log line: (step, text, level)."""


def notice_level(text: str) -> str:
    """``ERROR`` (protective stop, divergence, failure), ``WARN`` (rejected or clamped input)
    or ``INFO`` for a session notice."""
    low = text.lower()
    if "protective stop" in low or "diverged" in low or "failed" in low:
        return "ERROR"
    if "rejected" in low or "clamped" in low:
        return "WARN"
    return "INFO"


def new_notices(
    snap: Snapshot, seen: int, step: int | None = None, prefix: str = ""
) -> tuple[list[Event], int]:
    """The notices of ``snap`` after the first ``seen`` as events, and the new ``seen``.

    Args:
        snap: A session's snapshot (its last notices and their count).
        seen: ``notice_count`` of the last scan.
        step: The events' step (default ``snap.step``).
        prefix: Put before each text (``twin: ``).
    """
    new = snap.notice_count - seen
    if new <= 0:
        return [], seen
    at = snap.step if step is None else step
    kept = len(snap.notices)
    out: list[Event] = []
    if new > kept:
        out.append((at, f"{prefix}({new - kept} earlier messages missed)", "WARN"))
    for text in snap.notices[-min(new, kept) :] if kept else ():
        out.append((at, prefix + text, notice_level(text)))
    return out, snap.notice_count


def send_events(rec: RecordingStream, events: list[Event], dt_ns: int) -> None:
    """Send ``(step, text, level)`` lines to ``/events`` on both timelines (``dt_ns``: the
    control period [ns])."""
    steps = np.array([e[0] for e in events], dtype=np.int64)
    rec.send_columns(
        bp.EVENTS,
        indexes=[
            TimeColumn(bp.STEP_TIMELINE, sequence=steps),
            TimeColumn(bp.TIME_TIMELINE, duration=(steps * dt_ns).astype("m8[ns]")),
        ],
        columns=rra.TextLog.columns(text=[e[1] for e in events], level=[e[2] for e in events]),
    )
