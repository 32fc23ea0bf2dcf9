"""The event log (``/events``): the level a session notice gets, and how lines are sent.

Events are the session's coalesced notices (object/controller/parameter switches, reset,
tare, protective stops), pause/resume, and telemetry's own (outputs started, stopped, failed).
"""

from __future__ import annotations

import numpy as np
import rerun.archetypes as rra
from rerun._send_columns import TimeColumn
from rerun.recording_stream import RecordingStream

from . import blueprint as bp

__all__ = ["notice_level", "send_events"]


def notice_level(text: str) -> str:
    """``ERROR`` (protective stop, divergence, failure), ``WARN`` (rejected or clamped input)
    or ``INFO`` for a session notice."""
    low = text.lower()
    if "protective stop" in low or "diverged" in low or "failed" in low:
        return "ERROR"
    if "rejected" in low or "clamped" in low:
        return "WARN"
    return "INFO"


def send_events(rec: RecordingStream, events: list[tuple[int, str, str]], dt_ns: int) -> None:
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
