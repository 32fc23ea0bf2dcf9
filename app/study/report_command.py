"""``cocarry study-report DIR``: the flags of the study's report, checked before anything is
read; :meth:`StudyReport.run` imports the report itself (:mod:`.report`: the statistics and the
figures) when it runs.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import tyro

from ..core.inputs import check_input_dir, check_output_dir

__all__ = ["StudyReport"]


@dataclasses.dataclass(frozen=True)
class StudyReport:
    """Summarise a study directory (``cocarry demo --study DIR``) like ``cocarry study``.

    Writes ``summary.json``, ``summary.md``, ``fig5_<object>.png``, ``fig6_<object>.png`` and
    ``fig7_questionnaires.png`` into ``out`` (default: the study directory).
    """

    directory: tyro.conf.Positional[Path]
    """The study directory (holds trials.csv and questionnaires.csv)."""
    out: Path | None = None
    """Where to write the report; None: the study directory."""

    def __post_init__(self) -> None:
        check_input_dir(self.directory, "DIRECTORY")
        check_output_dir(self.directory if self.out is None else self.out, "--out")

    def run(self) -> int:
        """Write the report and print the tables; exit status 0, 1 without a valid trial,
        2 when the directory is not a study directory or its files cannot be read.

        Raises:
            InputError: ``out`` cannot be written.
        """
        from .report import write_study_report

        return write_study_report(self.directory, self.out)
