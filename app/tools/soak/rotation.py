"""The soak's rerun recording: a new file every few minutes, each loaded back at the end."""

from __future__ import annotations

import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .process import rss_mb
from .recordings import verify_recording
from .report import SoakReport

__all__ = ["Recordings"]


class Recordings:
    """The telemetry of one soak, its files and their rotation.

    Args:
        report: Receives telemetry errors, the count of started files and their checks.
        say: Prints a progress line.
    """

    def __init__(self, report: SoakReport, say: Callable[[str], None]) -> None:
        self.report = report
        self.say = say
        self.telemetry: Any = None
        """The :class:`~cocarry.app.telemetry.stream.Telemetry`, None when not recording."""
        self.tmp_dir: str | None = None
        """The temporary folder of the files when no folder was given."""
        self.paths: list[Path] = []
        """Every closed file."""
        self.rotate_s = 0.0
        self.next_rotation = float("inf")
        """When the next file starts (``time.monotonic`` [s])."""
        self.measuring = False
        """Whether every rotation adds the RSS between two files to
        ``report.rotation_rss_mb`` (from the end of the warm-up on)."""

    def start(self, session: Any, record: bool, folder: str, rotate_minutes: float) -> None:
        """Start telemetry into ``folder`` ('' = a temporary one) and its first file."""
        r = self.report
        if not record:
            r.recording_note = "not recording (--no-record)"
            return
        try:
            from ...telemetry.params import TelemetryParams
            from ...telemetry.stream import Telemetry
        except ImportError as error:  # pragma: no cover - telemetry is part of the app
            r.recording_note = f"telemetry not available ({error}): not recording"
            return
        if not folder:
            self.tmp_dir = tempfile.mkdtemp(prefix="cocarry-soak-")
            folder = self.tmp_dir
        self.telemetry = Telemetry(
            session, TelemetryParams(recordings_dir=folder), on_error=self.telemetry_error
        )
        self.new_file()
        self.telemetry.start()
        self.rotate_s = 60.0 * rotate_minutes
        self.next_rotation = time.monotonic() + self.rotate_s

    def telemetry_error(self, text: str) -> None:
        """Count an error of the telemetry (a lost or broken file)."""
        self.report.telemetry_errors += 1
        self.report.note_error(f"telemetry: {text}")

    def new_file(self) -> None:
        """Close the current file (if any) and start the next one."""
        tel = self.telemetry
        if tel is None:
            return
        path = tel.stop_recording()
        if path is not None:
            self.paths.append(Path(path))
        self._sample()
        new = tel.start_recording()
        self.report.recordings_started += 1
        self.say(f"recording {new}")

    def rotate_if_due(self, now: float) -> None:
        """Start the next file when ``rotate_minutes`` have passed (``now``: monotonic [s])."""
        if self.telemetry is not None and now >= self.next_rotation:
            self.new_file()
            self.next_rotation = now + self.rotate_s

    def close(self) -> None:
        """Close the last file (sampled as at every rotation), then the telemetry."""
        if self.telemetry is None:
            return
        try:
            path = self.telemetry.stop_recording()
            if path is not None:
                self.paths.append(Path(path))
            self._sample()  # the same moment as a rotation's: file closed, stream still open
            self.telemetry.close()
        except Exception as error:
            self.telemetry_error(f"close failed: {error}")

    def _sample(self) -> None:
        """The RSS with no file open into the report, once the warm-up is over: what a file
        leaves behind for good shows here, not the memory an open file holds until closed."""
        if self.measuring:
            self.report.rotation_rss_mb.append(rss_mb())

    def verify(self) -> None:
        """Load every file into the report; remove the temporary folder if all loaded."""
        r = self.report
        r.recordings = [verify_recording(p) for p in self.paths]
        if self.tmp_dir is not None and all(c.ok for c in r.recordings):
            shutil.rmtree(self.tmp_dir, ignore_errors=True)
        elif self.tmp_dir is not None:
            r.recording_note = f"kept for inspection in {self.tmp_dir}"
