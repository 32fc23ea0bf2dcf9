"""Start-up cost of the command line: ``cocarry --help`` and ``cocarry trial --help`` against a
bare ``python -c "import mujoco, numpy"`` (the floor any cocarry process pays).

Each is a fresh subprocess of this interpreter (``sys.executable``), timed from outside (wall
time, output discarded), the three run in turn and the order reversed every round, so a change
of the machine's load hits all of them alike. The CLI is the ``cocarry`` console script of this
interpreter's environment when there is one, else ``python -m cocarry.app.cli``.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from .stats import median_of

__all__ = ["BARE_IMPORT", "bench_startup", "cli_command"]

BARE_IMPORT = "import mujoco, numpy"
"""The baseline: what every cocarry process imports anyway."""


def cli_command(*args: str) -> list[str]:
    """The command line that runs ``cocarry ARGS`` with this interpreter: the environment's
    console script (``<bin>/cocarry``) when it exists, else ``-m cocarry.app.cli``."""
    script = Path(sys.executable).parent / "cocarry"
    if script.is_file():
        return [sys.executable, str(script), *args]
    return [sys.executable, "-m", "cocarry.app.cli", *args]


def wall_time_s(argv: list[str]) -> float:
    """Wall time [s] of one run of ``argv`` (stdout and stderr discarded).

    Raises:
        RuntimeError: It exited with a non-zero status.
    """
    t0 = time.perf_counter()
    done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        tail = done.stderr.decode(errors="replace").strip().splitlines()[-1:]
        raise RuntimeError(f"{' '.join(argv)} exited with {done.returncode}: {tail}")
    return wall


def bench_startup(repeats: int) -> dict[str, Any]:
    """Median wall times [s] of ``repeats`` runs each of ``cocarry --help``, ``cocarry trial
    --help`` and the bare import, and the ratio the issue bounds.

    Returns:
        ``cli_help_s``, ``trial_help_s``, ``bare_import_s`` (medians [s]),
        ``cli_help_over_bare_import`` and ``trial_help_over_bare_import`` [-], ``n``
        (runs each), ``samples`` (every run [s], by key) and ``cli`` (the command line).
    """
    if repeats < 1:
        raise ValueError(f"startup repeats must be >= 1, got {repeats}")
    commands = {
        "bare_import_s": [sys.executable, "-c", BARE_IMPORT],
        "cli_help_s": cli_command("--help"),
        "trial_help_s": cli_command("trial", "--help"),
    }
    samples: dict[str, list[float]] = {key: [] for key in commands}
    for k in range(repeats):
        order = list(commands) if k % 2 == 0 else list(reversed(commands))
        for key in order:
            samples[key].append(wall_time_s(commands[key]))
    out: dict[str, Any] = {key: median_of(values) for key, values in samples.items()}
    bare = out["bare_import_s"]
    out["cli_help_over_bare_import"] = out["cli_help_s"] / bare
    out["trial_help_over_bare_import"] = out["trial_help_s"] / bare
    out["n"] = repeats
    out["samples"] = samples
    out["cli"] = " ".join(commands["cli_help_s"])
    return out
