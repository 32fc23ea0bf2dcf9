"""``cocarry trial``: the flags of one headless trial of the paper's experiment, checked
before anything is simulated; :meth:`Trial.run` imports the trial itself (:mod:`.trial`: the
session, the QP, the virtual human) when it runs, so the command line builds without them.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import tyro

from ..core.inputs import (
    check_output_dir,
    check_output_file,
    prepare_output_dir,
    prepare_output_file,
)
from ..core.params import check_controller, check_object
from ..paper.path import PathParams
from .subjects import make_subject
from .virtual_human import HumanBehaviour

if TYPE_CHECKING:
    from .files import TrialResult

__all__ = ["Trial"]


@dataclasses.dataclass(frozen=True)
class Trial:
    """Run one headless trial of the paper's experiment with a virtual human.

    Writes ``OUT/metrics.json``, ``OUT/timeseries.csv`` and ``OUT/human.csv``.
    """

    object: Annotated[str, tyro.conf.arg(metavar="{rigid,partial,rope}")] = "partial"
    """Carried object preset."""
    controller: Annotated[str, tyro.conf.arg(metavar="{aci,admittance}")] = "aci"
    """Collaborative controller."""
    subject: int = 1
    """Virtual subject id (>= 1)."""
    seed: int = 0
    """Trial seed (the repetition)."""
    out: Path = Path("trial")
    """Output folder."""
    record: Path | None = None
    """Also record the trial to this rerun ``.rrd`` file."""
    scale: float = 1.0
    """Scale of the path (depth, side, band); < 1 for a quick trial."""
    population_seed: int = 0
    """Seed of the subject population."""
    path: PathParams = dataclasses.field(default_factory=PathParams)
    behaviour: HumanBehaviour = dataclasses.field(default_factory=HumanBehaviour)

    def __post_init__(self) -> None:
        check_object(self.object)
        check_controller(self.controller)
        if self.subject < 1:
            raise ValueError(f"--subject must be >= 1, got {self.subject}")
        for flag, value in (("--seed", self.seed), ("--population-seed", self.population_seed)):
            if value < 0:
                raise ValueError(f"{flag} must be >= 0, got {value}")
        if not (math.isfinite(self.scale) and 0 < self.scale <= 3):
            raise ValueError(f"--scale must be in (0, 3], got {self.scale}")
        check_output_dir(self.out, "--out")
        if self.record is not None:
            check_output_file(self.record, "--record", suffix=".rrd")

    def _plane_offset_m(self) -> float:
        return make_subject(self.subject, self.population_seed).for_trial(self.seed).plane_offset_m

    def run(self) -> int:
        """Run, write the files, print a summary line; returns the exit status.

        Raises:
            InputError: ``out`` or ``record`` cannot be written (checked before the trial).
        """
        if self.record is not None:
            prepare_output_file(self.record, "--record")
        prepare_output_dir(self.out, "--out")
        from .files import write_trial
        from .trial import TrialRecorder, run_trial

        path = self.path.scaled(self.scale)
        recorder: TrialRecorder | None = None
        if self.record is not None:
            try:
                recorder = TrialRecorder(
                    Path(self.record),
                    path,
                    self._plane_offset_m(),
                    self.subject,
                    self.seed,
                    self.population_seed,
                )
            except ImportError as error:
                print(f"cocarry trial: --record is not available ({error})", file=sys.stderr)
                return 2
        try:
            result = run_trial(
                self.object,
                self.controller,
                self.subject,
                self.seed,
                path=path,
                behaviour=self.behaviour,
                population_seed=self.population_seed,
                on_step=recorder,
            )
            if recorder is not None:
                recorder.log_intervals(result)
        finally:
            if recorder is not None:
                recorder.close()
        write_trial(result, self.out)
        print(_summary_line(result), file=sys.stderr)
        if result.extras["resets"] or not result.extras["finished"]:
            print(
                f"cocarry trial: warning: {result.extras['resets']} session reset(s), "
                f"finished={result.extras['finished']}",
                file=sys.stderr,
            )
            return 1
        return 0


def _summary_line(result: TrialResult) -> str:
    """The one line ``cocarry trial`` prints: metrics per trial and per interval, diagnostics."""
    m = result.metrics
    alphas = " ".join(f"{iv['alpha_mean']:.2f}" for iv in m["intervals"])
    forces = " ".join(f"{iv['force_mean_n']:.1f}" for iv in m["intervals"])
    return (
        f"{m['object']}/{m['controller']} subject {m['subject']} seed {m['seed']}: "
        f"t_c {m['completion_time_s']:.1f} s, D_AM {m['alignment_m']:.3f} m, "
        f"effort {m['effort_proxy_n']:.1f} N, alpha [{alphas}], |F_H| [{forces}] N, "
        f"realignments {result.extras['realignments']} "
        f"(timeouts {result.extras['align_timeouts']}), wall {result.extras['wall_s']:.1f} s"
    )
