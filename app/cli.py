"""The ``cocarry`` command line (tyro): ``demo``, ``trial``, ``study``, ``study-report``,
``bench``, ``soak``.

Every flag comes from a frozen dataclass: the subcommand's own fields plus the nested
:class:`~cocarry.app.core.params.SessionParams` (``--object``, ``--controller`` and
``--session.<group>.<param>`` for every control-law parameter, with the paper's defaults).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import tyro

from .core.params import SessionParams
from .study.protocol import StudyModeParams

__all__ = ["Demo", "main"]


@dataclasses.dataclass(frozen=True)
class Demo:
    """Start the interactive browser demo (viser): drag the human hand, switch objects."""

    host: str = "127.0.0.1"
    """Interface to bind. 127.0.0.1 keeps the demo on this machine; 0.0.0.0 lets anyone on
    the network drive the simulation (:func:`cocarry.app.web.demo.start_demo` prints a warning)."""
    port: int = 8080
    """TCP port of the web server."""
    speed: float = 1.0
    """Simulation speed (simulated seconds per wall second): 0.25, 0.5, 1 or 2."""
    render_hz: float = 30.0
    """Scene update rate sent to the browsers [Hz]."""
    rerun: Literal["off", "spawn", "serve", "connect"] = "serve"
    """Live rerun telemetry: off, spawn (native viewer), serve (rerun's web viewer on
    loopback, linked in the panel) or connect (to ``--rerun-url``)."""
    rerun_url: str | None = None
    """gRPC URL of a running viewer for ``--rerun connect`` (rerun+http://HOST:PORT/proxy)."""
    record: Path | None = None
    """Record the run to this .rrd file from the start (open it with ``rerun FILE.rrd``)."""
    recordings_dir: Path = Path("recordings")
    """Where the panel's Record toggle writes (generated names, never user text)."""
    study: Path | None = None
    """Run the paper's user-study protocol with real participants, writing into this
    directory (trials.csv, questionnaires.csv, one .rrd per trial). The controllers are
    shown only as A/B, so the general rerun telemetry is off in study mode."""
    study_params: StudyModeParams = dataclasses.field(default_factory=StudyModeParams)
    """Study protocol: repetitions, order, object, questionnaire options."""
    session: SessionParams = dataclasses.field(default_factory=SessionParams)
    """Object, controller and every control-law parameter."""

    def run(self) -> int:
        """Run the demo until Ctrl-C (a non-loopback ``host`` gets start_demo's warning)."""
        from .web.demo import run_demo

        if self.study is not None:
            from .study.panel import run_study_demo

            return run_study_demo(
                self.study,
                host=self.host,
                port=self.port,
                params=self.session,
                study=self.study_params,
                render_hz=self.render_hz,
            )
        telemetry = None
        if self.rerun != "off" or self.record is not None:
            from .telemetry.params import TelemetryParams

            telemetry = TelemetryParams(
                live=self.rerun,
                connect_url=self.rerun_url,
                recordings_dir=str(self.recordings_dir),
            )
        return run_demo(
            host=self.host,
            port=self.port,
            params=self.session,
            speed=self.speed,
            render_hz=self.render_hz,
            telemetry=telemetry,
            record=self.record,
        )


def _commands() -> dict[str, Any]:
    """The subcommands by name (imported here, so ``cocarry demo`` loads only what it needs
    before parsing)."""
    from .experiment.batch import Study
    from .experiment.trial import Trial
    from .study.report import StudyReport
    from .tools.bench.command import Bench
    from .tools.soak.command import Soak

    return {
        "demo": Demo,
        "trial": Trial,
        "study": Study,
        "study-report": StudyReport,
        "bench": Bench,
        "soak": Soak,
    }


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run the chosen subcommand; returns the exit status."""
    argv = sys.argv[1:] if argv is None else argv
    commands = _commands()
    options = tuple(Annotated[cls, tyro.conf.subcommand(name)] for name, cls in commands.items())
    union: Any = Union[options]  # noqa: UP007 (a runtime-built union)
    cmd = tyro.cli(union, args=argv, config=(tyro.conf.OmitSubcommandPrefixes,))
    return int(cmd.run())


if __name__ == "__main__":
    sys.exit(main())
