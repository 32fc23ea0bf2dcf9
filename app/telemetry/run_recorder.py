"""Recordings of runs driven from outside the demo: a ``cocarry trial``, a study run.

Each :meth:`RunRecorder.start` opens a fresh :class:`~cocarry.app.telemetry.stream.Telemetry`
with live output off; it reads the step log from where the log is at that moment, so one file
holds one run. The caller drives it on simulated time, per step (:meth:`RunRecorder.on_step`)
or per poll (:meth:`RunRecorder.pump`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.snapshot import SessionLike
from .params import TelemetryParams
from .stream import Telemetry

__all__ = ["RunRecorder"]


class RunRecorder:
    """One ``.rrd`` file at a time for ``session``, with ``track_points`` drawn in each.

    Args:
        session: The session whose steps are recorded.
        track_points: The path to draw [m], Shape (N, 3); None: the default track.
    """

    def __init__(self, session: SessionLike, track_points: np.ndarray | None = None) -> None:
        self.session = session
        self.track_points = track_points
        self.telemetry: Telemetry | None = None

    @property
    def recording(self) -> bool:
        """Whether a file is open."""
        return self.telemetry is not None and self.telemetry.recording

    def start(self, path: Path) -> Path:
        """Close the current file (if any) and record from now on to ``path``.

        Returns:
            The file written.

        Raises:
            TelemetryError: The file cannot be opened (nothing is left open then).
        """
        self.stop()
        telemetry = Telemetry(self.session, TelemetryParams(live="off"), self.track_points)
        try:
            written = telemetry.start_recording(path=path)
        except BaseException:
            telemetry.close()
            raise
        self.telemetry = telemetry
        return written

    def on_step(self) -> None:
        """Call after every control step (frames and sends on the step count)."""
        if self.telemetry is not None:
            self.telemetry.on_step()

    def pump(self, t_s: float) -> None:
        """Take a frame and send what is due at simulated time ``t_s`` [s]."""
        if self.telemetry is not None and self.telemetry.recording:
            self.telemetry.capture()
            self.telemetry.send(t_s)

    def stop(self) -> None:
        """Close the current file (idempotent); errors of the close propagate."""
        telemetry, self.telemetry = self.telemetry, None
        if telemetry is not None:
            telemetry.close()
