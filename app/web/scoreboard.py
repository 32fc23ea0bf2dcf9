"""The live scoreboard's reader: one world's step log, kept over the last window.

:class:`ScoreWindow` takes the rows a session logged since it last looked
(:meth:`~cocarry.app.core.steplog.StepLog.since`), keeps those of the last
:data:`~cocarry.app.paper.live_score.LIVE_WINDOW_S` of simulated time and the first row of
the current run (the reference of the robot lag and of the alignment), and scores them with
:func:`~cocarry.app.paper.live_score.live_score`. A reset (time going back) starts the run
over; a new log (another world attached) starts the reader over.
"""

from __future__ import annotations

import numpy as np

from ..core.steplog import CHANNELS, COLUMN, StepLog
from ..paper.live_score import LIVE_WINDOW_S, LiveScore, live_score, window_rows

__all__ = ["ScoreWindow"]

_T = COLUMN["t"]


class ScoreWindow:
    """The last ``window_s`` [s] of one world's step log and the run's first row.

    Args:
        window_s: Window length [s of simulated time].
    """

    def __init__(self, window_s: float = LIVE_WINDOW_S) -> None:
        self.window_s = float(window_s)
        self._log: StepLog | None = None
        self._seq = 0
        self._rows = np.zeros((0, len(CHANNELS)))
        self.reference: np.ndarray | None = None
        """The first row of the current run, Shape (len(CHANNELS),); None before any row."""

    def update(self, log: StepLog) -> LiveScore:
        """Read ``log``'s new rows and score the window (the reader thread only)."""
        if log is not self._log:
            self._log, self._seq = log, 0
            self._rows, self.reference = self._rows[:0], None
        rows, self._seq = log.since(self._seq)
        if len(rows):
            self._append(rows)
        if self.reference is None:
            return live_score(self._rows, np.zeros(len(CHANNELS)), self.window_s)
        return live_score(self._rows, self.reference, self.window_s)

    def _append(self, rows: np.ndarray) -> None:
        """Append ``rows``; from the last time jump back on they are a new run."""
        t = rows[:, _T]
        back = np.flatnonzero(np.diff(t) < 0)
        if len(back):
            rows = rows[int(back[-1]) + 1 :]
            self._rows = self._rows[:0]
            self.reference = rows[0].copy()
        elif len(self._rows) and t[0] < self._rows[-1, _T]:
            self._rows = self._rows[:0]
            self.reference = rows[0].copy()
        if self.reference is None:
            self.reference = rows[0].copy()
        self._rows = window_rows(np.concatenate([self._rows, rows]), self.window_s)
