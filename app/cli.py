"""The ``cocarry`` command line (tyro): ``demo``, ``trial``, ``study``, ``bench``."""

from __future__ import annotations

import dataclasses
import sys
from typing import Annotated

import tyro

__all__ = ["main"]


@dataclasses.dataclass(frozen=True)
class Demo:
    """Start the interactive browser demo (viser)."""

    host: str = "127.0.0.1"
    """Interface to bind; 127.0.0.1 keeps the demo on this machine."""
    port: int = 8080
    """TCP port of the web server."""


@dataclasses.dataclass(frozen=True)
class Trial:
    """Run one headless trial of the paper's experiment with a virtual human."""


@dataclasses.dataclass(frozen=True)
class Study:
    """Run the paper's study (subjects x controllers x repetitions) with virtual humans."""


@dataclasses.dataclass(frozen=True)
class Bench:
    """Measure the cost of physics, QP, ACI and the full control cycle."""


Command = (
    Annotated[Demo, tyro.conf.subcommand("demo")]
    | Annotated[Trial, tyro.conf.subcommand("trial")]
    | Annotated[Study, tyro.conf.subcommand("study")]
    | Annotated[Bench, tyro.conf.subcommand("bench")]
)


def _not_implemented(name: str) -> int:
    print(f"cocarry {name}: not implemented yet", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run the chosen subcommand; returns the exit status."""
    cmd = tyro.cli(Command, args=argv)  # type: ignore[arg-type]
    name = type(cmd).__name__.lower()
    return _not_implemented(name)


if __name__ == "__main__":
    sys.exit(main())
