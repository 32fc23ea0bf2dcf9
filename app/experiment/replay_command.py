"""``cocarry replay FILE.rrd``: the flags of a replay, checked before anything is simulated;
:meth:`Replay.run` re-runs the recording headless from its journal and writes the files of
``cocarry trial``, per interval for a trial's recording (:mod:`.replay` is the engine,
:mod:`.replay_recordings` reads the recording and writes ``--record``; both are imported when
the replay runs; docs/replay.md says what it guarantees).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import tyro

from ..core.inputs import (
    check_output_dir,
    check_output_file,
    prepare_output_dir,
    prepare_output_file,
)

if TYPE_CHECKING:
    from .replay import ReplayOverrides, ReplayResult

__all__ = ["Replay", "check_recording_file"]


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
        """The flags as :class:`~.replay.ReplayOverrides` (ValueError names the flag)."""
        from .replay import ReplayOverrides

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
        from .replay import replay, replay_metrics, write_replay
        from .replay_recordings import ReplayRecorder, load_path, load_plan

        plan = load_plan(Path(self.file), self.overrides())
        path = load_path(Path(self.file))
        if self.record is not None:
            prepare_output_file(self.record, "--record")
        prepare_output_dir(self.out, "--out")
        recorder = None
        if self.record is not None:
            try:
                recorder = ReplayRecorder(Path(self.record), plan.start_step - plan.origin_step)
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
