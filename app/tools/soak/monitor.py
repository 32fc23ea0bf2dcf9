"""The soak's checks while it runs: every control step, the notices and the process figures."""

from __future__ import annotations

from typing import Any

import numpy as np

from .process import rss_mb
from .report import SoakReport

__all__ = ["SNAPSHOT_FIELDS", "Monitor"]

SNAPSHOT_FIELDS = ("qpos", "f_h", "p_world_ee", "p_world_hand", "p_world_target", "qdot_cmd")
"""Snapshot arrays that must stay finite."""


class Monitor:
    """Reads what happened since the last check into the report.

    Args:
        session: The demo's session (its step log, snapshot and notices).
        runner: The demo's real-time runner (is the control loop alive?).
        report: Receives the counts.
    """

    def __init__(self, session: Any, runner: Any, report: SoakReport) -> None:
        self.session = session
        self.runner = runner
        self.report = report
        self._seq = 0  # every control step since the session started is checked
        self._notice_seen = session.notice_count

    def check(self, final: bool = False) -> None:
        """Read the step log (every step checked), the notices and the process figures;
        ``final``: after the loop was stopped (it is not counted as dead)."""
        r = self.report
        self._check_rows()
        snap = self.session.latest()
        for name in SNAPSHOT_FIELDS:
            if not np.all(np.isfinite(getattr(snap, name))):
                r.nan_states += 1
                r.note_error(f"non-finite snapshot {name} at step {snap.step}")
        self._read_notices(snap)
        r.rss_peak_mb = max(r.rss_peak_mb, rss_mb())
        if not final and not self.runner.running:
            r.loop_alive = False

    def _check_rows(self) -> None:
        """Count the step log's rows since the last check with a non-finite value."""
        r = self.report
        rows, self._seq = self.session.log.since(self._seq)
        r.rows_checked += len(rows)
        if len(rows):
            bad = ~np.isfinite(rows).all(axis=1)
            n_bad = int(bad.sum())
            if n_bad and r.nan_states == 0:
                r.note_error(f"non-finite step log row at step {rows[bad][0, 0]:.0f}")
            r.nan_states += n_bad

    def _read_notices(self, snap: Any) -> None:
        """Count the fresh notices: rejected, clamped, protective stops, automatic resets."""
        r = self.report
        fresh = snap.notice_count - self._notice_seen
        for text in snap.notices[-fresh:] if fresh > 0 else ():
            r.rejected += text.startswith("rejected")
            r.clamped += "clamped" in text
            r.protective_stops += text.startswith("protective stop:")
            if ("diverged" in text or "step failed" in text) and len(r.fault_notices) < 20:
                r.fault_notices.append(f"t={snap.t_s:.2f} s: {text}")
        r.notices += max(0, fresh)
        self._notice_seen = snap.notice_count
