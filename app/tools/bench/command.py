"""The ``Bench`` command (``cocarry bench``): run, print the table, optionally write JSON."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from ...core.inputs import check_output_file, prepare_output_file
from ...core.jsonfile import write_json
from .config import BenchConfig
from .report import format_report

__all__ = ["Bench", "main"]


@dataclasses.dataclass(frozen=True)
class Bench:
    """Measure the cost of physics, QP, ACI and the full control cycle (``cocarry bench``)."""

    json: Path | None = None
    """Also write the report as JSON to this file."""
    quick: bool = False
    """Few repetitions (< 20 s): a smoke run, not a measurement to quote."""

    def __post_init__(self) -> None:
        if self.json is not None:
            check_output_file(self.json, "--json")

    def run(self) -> int:
        """Run, print the table (and write the JSON, NaN and inf as null); returns 0.

        Raises:
            InputError: ``json`` cannot be written (checked before the run).
        """
        from .run import run_bench  # the sessions, the QP, viser and rerun: only when it runs

        if self.json is not None:
            prepare_output_file(self.json, "--json")
        cfg = BenchConfig.quick() if self.quick else BenchConfig.full()
        report = run_bench(cfg, log=lambda text: print(f"... {text}", file=sys.stderr, flush=True))
        print(format_report(report), flush=True)
        if self.json is not None:
            write_json(Path(self.json), report)
        return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m cocarry.app.tools.bench [--json FILE] [--quick]``."""
    import tyro

    return tyro.cli(Bench, args=argv).run()
