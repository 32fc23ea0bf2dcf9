"""The recordings of a replay (``cocarry replay``): the one it re-runs (its plan from the
journal, a trial's path labels, its logged steps) and the one ``--record`` writes
(:class:`ReplayRecorder`). :mod:`.replay` is the engine, :mod:`.replay_command` the flags.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from ..core.inputs import InputError
from ..core.session import Session
from ..core.steplog import COLUMN
from .replay import (
    RecordedPath,
    ReplayError,
    ReplayOverrides,
    ReplayPlan,
    ReplayResult,
)
from .trial import INTERVAL_ENTITY, PATH_ENTITY

__all__ = ["ReplayRecorder", "load_path", "load_plan", "logged_steps"]


def load_plan(path: Path, overrides: ReplayOverrides | None = None) -> ReplayPlan:
    """The replay plan of the recording ``path`` (its journal, overrides applied), over the
    steps of its first to its last logged row (:func:`logged_steps`).

    Raises:
        InputError: Not a rerun recording, not one written by cocarry, no journal, an
            incomplete one (why), no logged row or no hand-target set-point (one line).
    """
    from ..telemetry.journal_file import read_journal

    try:
        header, entries = read_journal(path)
        first, last = logged_steps(path)
    except ValueError as error:  # read_journal's one line names the file
        raise InputError(str(error)) from None
    try:
        return ReplayPlan.from_journal(header, entries, first - 1, last, overrides)
    except ReplayError as error:
        raise InputError(f"{str(path)!r}: {error}") from None


def load_path(path: Path) -> RecordedPath | None:
    """The path labels of a trial's recording (:data:`~.trial.PATH_ENTITY` and
    :data:`~.trial.INTERVAL_ENTITY`), or None for a recording without them (a demo or study
    recording, or a trial's cut before it ended: the labels are written at its end).

    Raises:
        InputError: Labels or a header that are damaged or of another version (one line).
    """
    from ..telemetry.labels import read_step_labels

    try:
        header, steps, labels = read_step_labels(path, INTERVAL_ENTITY, PATH_ENTITY)
    except ValueError as error:
        raise InputError(str(error)) from None
    if header is None or not len(steps):
        return None
    try:
        return RecordedPath(header, steps, labels)
    except ReplayError as error:
        raise InputError(f"{str(path)!r}: {error}") from None


def logged_steps(path: Path) -> tuple[int, int]:
    """The steps of the first and the last logged row (alpha) of a recording.

    Raises:
        ValueError: The recording has no logged row (a file cut before its first write).
    """
    from rerun.chunk import RrdReader

    from ..telemetry import blueprint as bp

    lo, hi = None, None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a file cut short (SIGKILL) has no footer
        for chunk in RrdReader(str(path)).stream().filter(content=[bp.ALPHA]).to_chunks():
            if chunk.is_static:
                continue
            steps = chunk.to_record_batch().column(bp.STEP_TIMELINE).to_numpy()
            if len(steps):
                lo = int(steps.min()) if lo is None else min(lo, int(steps.min()))
                hi = int(steps.max()) if hi is None else max(hi, int(steps.max()))
    if lo is None or hi is None:
        raise ValueError(f"{str(path)!r} holds no logged control step (no {bp.ALPHA})")
    return lo, hi


class ReplayRecorder:
    """``--record``: a :class:`~cocarry.app.telemetry.run_recorder.RunRecorder` of the replay
    from the recording's first step on, so the new file covers the same steps; a trial's path
    labels go into it too (:meth:`log_path`), so it replays per interval again."""

    def __init__(self, file: Path, start_rel: int) -> None:
        from ..telemetry import labels  # ImportError: not available
        from ..telemetry.params import TelemetryError
        from ..telemetry.run_recorder import RunRecorder

        self._recorder_cls, self._error_cls, self._labels = RunRecorder, TelemetryError, labels
        self.file, self.start_rel = file, start_rel
        self.recorder: RunRecorder | None = None

    def __call__(self, session: Session) -> None:
        if self.recorder is None and session.step_count >= self.start_rel:
            self.recorder = self._recorder_cls(session)
            try:
                self.recorder.start(self.file)
            except self._error_cls as error:
                raise InputError(f"--record {str(self.file)!r}: {error}") from error
        elif self.recorder is not None:
            self.recorder.on_step()

    def log_path(self, result: ReplayResult) -> None:
        """The recording's path header and each row's interval, on the replay's own steps
        (counted from its origin); call before :meth:`close`. Nothing without labels."""
        telemetry = None if self.recorder is None else self.recorder.telemetry
        if telemetry is None or result.path is None or result.interval is None:
            return
        self._labels.log_json(telemetry, PATH_ENTITY, dict(result.path.header))
        steps = result.rows[:, COLUMN["step"]] - result.plan.origin_step
        self._labels.log_step_labels(telemetry, INTERVAL_ENTITY, steps, result.interval)

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.stop()
