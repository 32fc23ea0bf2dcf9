"""``cocarry replay FILE.rrd``: re-run a recording headless from its journal and write the
files of ``cocarry trial``, per interval for a trial's recording (:mod:`.replay` is the engine;
docs/replay.md what it guarantees).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Annotated, Any

import tyro

from ..core.inputs import (
    InputError,
    check_output_dir,
    check_output_file,
    prepare_output_dir,
    prepare_output_file,
)
from ..core.session import Session
from ..core.steplog import COLUMN
from .replay import (
    RecordedPath,
    ReplayError,
    ReplayOverrides,
    ReplayPlan,
    ReplayResult,
    replay,
    replay_metrics,
    write_replay,
)
from .trial import INTERVAL_ENTITY, PATH_ENTITY

__all__ = ["Replay", "check_recording_file", "load_path", "load_plan", "logged_steps"]


def check_recording_file(path: Path, flag: str = "FILE") -> None:
    """Raise ValueError unless ``path`` is an existing, readable ``.rrd`` file."""
    if not path.exists():
        raise ValueError(f"{flag} {str(path)!r} does not exist")
    if not path.is_file():
        raise ValueError(f"{flag} {str(path)!r} is not a file")
    if path.suffix != ".rrd":
        raise ValueError(f"{flag} needs a rerun .rrd recording, got {str(path)!r}")
    if not os.access(path, os.R_OK):
        raise ValueError(f"{flag} {str(path)!r} is not readable")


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


class _Recorder:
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


def _figures(metrics: dict[str, Any]) -> str:
    """alpha and |F_H| per interval (``[a b c d e]``) or of the whole run."""
    intervals = metrics["intervals"]
    if len(intervals) == 1 and intervals[0]["name"] == "run":
        run = intervals[0]
        return f"alpha {run['alpha_mean']:.2f}, |F_H| {run['force_mean_n']:.1f} N (whole run)"
    alphas = " ".join(f"{iv['alpha_mean']:.2f}" for iv in intervals)
    forces = " ".join(f"{iv['force_mean_n']:.1f}" for iv in intervals)
    return f"alpha [{alphas}], |F_H| [{forces}] N (per interval)"


def _summary_line(file: Path, result: ReplayResult, metrics: dict[str, Any], wall_s: float) -> str:
    """The one line ``cocarry replay`` prints."""
    plan, session = result.plan, result.session
    o = plan.overrides
    changed = [f"--{k} {v}" for k, v in dataclasses.asdict(o).items() if v is not None]
    return (
        f"replay {file.name} ({', '.join(changed) or 'as recorded'}): "
        f"{metrics['object']}/{metrics['controller']}, steps {plan.start_step + 1}-"
        f"{plan.last_step} ({len(result.rows) * session.control_dt_s:.1f} s, "
        f"{plan.start_step - plan.origin_step} re-created before the file), "
        f"t_c {metrics['completion_time_s']:.1f} s, "
        f"D_AM {metrics['alignment_m']:.3f} m, effort {metrics['effort_proxy_n']:.1f} N, "
        f"{_figures(metrics)}, "
        f"automatic resets {session.auto_resets}, wall {wall_s:.1f} s"
    )


@dataclasses.dataclass(frozen=True)
class Replay:
    """Re-run a recorded session (.rrd) headless, under its own or another controller,
    object or deformability. Writes ``OUT/metrics.json``, ``OUT/timeseries.csv`` and
    ``OUT/human.csv`` (the files of ``cocarry trial``: per interval for a trial's recording,
    else whole-run figures; docs/replay.md).
    """

    file: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="FILE.rrd")]
    """A recording written by cocarry (demo, study or trial)."""
    out: Path
    """Output folder."""
    controller: Annotated[str | None, tyro.conf.arg(metavar="{aci,admittance}")] = None
    """Replay under this controller (None: as recorded)."""
    object: Annotated[str | None, tyro.conf.arg(metavar="{rigid,partial,rope}")] = None
    """Replay carrying this object preset (None: as recorded)."""
    deformability: float | None = None
    """Replay with the object at this deformability in [0, 1] (None: as recorded)."""
    record: Path | None = None
    """Also record the replay to this rerun ``.rrd`` file (itself replayable)."""

    def __post_init__(self) -> None:
        check_recording_file(Path(self.file))
        self.overrides()
        check_output_dir(self.out, "--out")
        if self.record is not None:
            check_output_file(self.record, "--record", suffix=".rrd")
            if Path(self.record).resolve() == Path(self.file).resolve():
                raise ValueError(f"--record {str(self.record)!r} is the recording replayed")

    def overrides(self) -> ReplayOverrides:
        """The flags as :class:`ReplayOverrides` (ValueError names the flag)."""
        try:
            return ReplayOverrides(self.controller, self.object, self.deformability)
        except ValueError as error:
            flag = next(
                f for f in ("--controller", "--object", "--deformability") if f[2:] in str(error)
            )
            raise ValueError(f"{flag}: {error}") from None

    def run(self) -> int:
        """Replay, write the files, print a summary line; returns the exit status.

        Raises:
            InputError: The recording cannot be replayed, or ``out``/``record`` cannot be
                written (both checked before the replay).
        """
        plan = load_plan(Path(self.file), self.overrides())
        path = load_path(Path(self.file))
        if self.record is not None:
            prepare_output_file(self.record, "--record")
        prepare_output_dir(self.out, "--out")
        recorder = None
        if self.record is not None:
            try:
                recorder = _Recorder(Path(self.record), plan.start_step - plan.origin_step)
            except ImportError as error:
                print(f"cocarry replay: --record is not available ({error})", file=sys.stderr)
                return 2
        wall0 = time.perf_counter()
        try:
            result = replay(plan, on_start=recorder, on_step=recorder, path=path)
            if recorder is not None:
                recorder.log_path(result)
        finally:
            if recorder is not None:
                recorder.close()
        metrics = replay_metrics(result)
        write_replay(result, self.out, metrics)
        print(
            _summary_line(Path(self.file), result, metrics, time.perf_counter() - wall0),
            file=sys.stderr,
        )
        return 0
