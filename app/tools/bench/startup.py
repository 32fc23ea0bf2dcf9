"""Start-up cost of the command line: ``cocarry --help`` and ``cocarry trial --help`` against a
bare ``python -c "import mujoco, numpy"`` (the floor any cocarry process pays); and the
whole-body kernel's compile (numba, :mod:`cocarry.controllers.whole_body_kernel`) in a process
with an empty cache and with the cache it left (``NUMBA_CACHE_DIR``, a temporary folder).

Each is a fresh subprocess of this interpreter (``sys.executable``), timed from outside (wall
time, output discarded), the three run in turn and the order reversed every round, so a change
of the machine's load hits all of them alike. The CLI is the ``cocarry`` console script of this
interpreter's environment when there is one, else ``python -m cocarry.app.cli``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from .stats import median_of

__all__ = ["BARE_IMPORT", "bench_startup", "cli_command"]

BARE_IMPORT = "import mujoco, numpy"
"""The baseline: what every cocarry process imports anyway."""

KERNEL_WARM_UP = (
    "from cocarry.controllers import aci_kernel, safety_kernel, whole_body_kernel, "
    "wrench_kernel; from cocarry.app.core import step_kernel; "
    "wrench_kernel.warm_up(); aci_kernel.warm_up(); whole_body_kernel.warm_up(); "
    "safety_kernel.warm_up(); step_kernel.warm_up()"
)
"""Compiles (empty cache) or loads (cached) every compiled function of the step: the wrench
pipeline's, the collaborative controller's, the whole-body QP's, the safety monitor's and the
session's bookkeeping."""


def cli_command(*args: str) -> list[str]:
    """The command line that runs ``cocarry ARGS`` with this interpreter: the environment's
    console script (``<bin>/cocarry``) when it exists, else ``-m cocarry.app.cli``."""
    script = Path(sys.executable).parent / "cocarry"
    if script.is_file():
        return [sys.executable, str(script), *args]
    return [sys.executable, "-m", "cocarry.app.cli", *args]


def wall_time_s(argv: list[str], env: dict[str, str] | None = None) -> float:
    """Wall time [s] of one run of ``argv`` (stdout and stderr discarded; ``env``: the
    child's environment, default this one's).

    Raises:
        RuntimeError: It exited with a non-zero status.
    """
    t0 = time.perf_counter()
    done = subprocess.run(
        argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False, env=env
    )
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
        (runs each), ``samples`` (every run [s], by key), ``cli`` (the command line), and
        :func:`bench_kernel_compile`'s ``kernel_compile_s`` and ``kernel_cached_s`` [s].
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
    out.update(bench_kernel_compile(repeats))
    return out


def bench_kernel_compile(repeats: int) -> dict[str, float]:
    """Wall time [s] of a process that warms the whole-body kernel up with an empty numba
    cache (``kernel_compile_s``: the first run on a machine) and the median of ``repeats``
    with that cache filled (``kernel_cached_s``: every later process); and the memory the
    kernel adds to a process (``kernel_rss_mb``: peak RSS of a cached warm-up minus that of the
    bare import [MB]; numba brings LLVM)."""
    argv = [sys.executable, "-c", KERNEL_WARM_UP]
    with tempfile.TemporaryDirectory(prefix="cocarry-numba-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        cold = wall_time_s(argv, env)
        cached = median_of([wall_time_s(argv, env) for _ in range(repeats)])
        rss = peak_rss_mb(KERNEL_WARM_UP, env) - peak_rss_mb(BARE_IMPORT, env)
    return {"kernel_compile_s": cold, "kernel_cached_s": cached, "kernel_rss_mb": rss}


def peak_rss_mb(code: str, env: dict[str, str]) -> float:
    """Peak RSS [MB] of a fresh interpreter that runs ``code`` (``ru_maxrss``, Linux: kB)."""
    probe = f"{code}\nimport resource\nprint(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)"
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, env=env
    )
    return int(done.stdout.split()[-1]) / 1024.0
