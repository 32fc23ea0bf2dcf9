"""The paper's study with virtual humans: subjects × controllers × repetitions (× objects).

Each trial is :func:`~.trial.run_trial`. Every subject performs its ``controllers × reps``
trials in a seeded random order (:func:`trial_seeds`) and a trial's seed is its place in that
order (``paired_seeds``: the repetition, so both controllers meet exactly the same execution).
Trials run in local processes (``spawn``) or on a Ray cluster (the extra ``cocarry[ray]``).
``OUT`` receives ``trials.csv`` (:data:`BATCH_TRIAL_COLUMNS`), ``summary.json`` and
``summary.md`` (:mod:`.stats`, :mod:`.report`), the figures and, with ``trial_files``, each
trial's files. A trial is *valid* when it finished without a session reset; invalid ones stay in
``trials.csv`` and are left out of the summary. docs/experiment.md has the details.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import dataclasses
import math
import multiprocessing
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.inputs import check_output_dir, prepare_output_dir
from ..core.jsonfile import write_json
from ..core.params import check_controller, check_object
from ..paper.path import INTERVAL_NAMES, PathParams
from .files import TrialResult, write_trial
from .report import summary_markdown, write_figures
from .stats import summarize
from .trial import run_trial
from .virtual_human import HumanBehaviour

__all__ = [
    "BACKENDS",
    "BATCH_TRIAL_COLUMNS",
    "PACKAGE_FOLDERS",
    "Study",
    "TrialSpec",
    "copy_package",
    "run_spec",
    "trial_seeds",
]

BACKENDS = ("local", "ray")
"""Where trials run."""

_SUBJECT_FIELDS = (
    "stature_m",
    "plane_offset_m",
    "peak_speed_m_s",
    "arm_stiffness_n_m",
    "reaction_s",
    "align_tolerance_m",
)

BATCH_TRIAL_COLUMNS: tuple[str, ...] = (
    "object",
    "controller",
    "subject",
    "rep",
    "seed",
    "valid",
    "completion_time_s",
    "alignment_m",
    "effort_proxy_n",
    *(f"alpha_{n}" for n in INTERVAL_NAMES),
    *(f"force_{n}_n" for n in INTERVAL_NAMES),
    *(f"duration_{n}_s" for n in INTERVAL_NAMES),
    *(f"alpha_moving_{n}" for n in INTERVAL_NAMES),
    "realignments",
    "align_timeouts",
    "align_time_s",
    "resets",
    "finished",
    "wall_s",
    *(f"subject_{f}" for f in _SUBJECT_FIELDS),
    "error",
)
"""Columns of the batch study's ``trials.csv``, one row per trial."""


@dataclasses.dataclass(frozen=True)
class TrialSpec:
    """One trial of the study (picklable: sent to worker processes)."""

    object: str
    controller: str
    subject: int
    rep: int
    seed: int
    path: PathParams
    behaviour: HumanBehaviour
    population_seed: int = 0
    trial_dir: str | None = None
    """Where to write the trial's files, None: nowhere."""

    @property
    def label(self) -> str:
        """``<object>_<controller>_s<k>_r<rep>``."""
        return f"{self.object}_{self.controller}_s{self.subject:02d}_r{self.rep}"


def run_spec(spec: TrialSpec) -> dict[str, Any]:
    """Run one trial and return its ``trials.csv`` row (errors become a row, not a raise)."""
    row: dict[str, Any] = {
        "object": spec.object,
        "controller": spec.controller,
        "subject": spec.subject,
        "rep": spec.rep,
        "seed": spec.seed,
    }
    try:
        result = run_trial(
            spec.object,
            spec.controller,
            spec.subject,
            seed=spec.seed,
            path=spec.path,
            behaviour=spec.behaviour,
            population_seed=spec.population_seed,
        )
    except Exception as error:  # a study must survive one broken trial
        row.update({c: math.nan for c in BATCH_TRIAL_COLUMNS if c not in row})
        row.update(valid=0, finished=0, error=f"{type(error).__name__}: {error}")
        return row
    if spec.trial_dir is not None:
        write_trial(result, spec.trial_dir)
    return _result_row(row, result)


def _result_row(row: dict[str, Any], result: TrialResult) -> dict[str, Any]:
    """``row`` (the spec's columns) completed with the trial's metrics, per-interval values,
    diagnostics and subject parameters."""
    m, x = result.metrics, result.extras
    valid = bool(x["finished"]) and x["resets"] == 0
    row.update(
        valid=int(valid),
        completion_time_s=m["completion_time_s"],
        alignment_m=m["alignment_m"],
        effort_proxy_n=m["effort_proxy_n"],
        realignments=x["realignments"],
        align_timeouts=x["align_timeouts"],
        align_time_s=x["align_time_s"],
        resets=x["resets"],
        finished=int(bool(x["finished"])),
        wall_s=x["wall_s"],
        error="",
    )
    for name, iv, a_mov in zip(INTERVAL_NAMES, m["intervals"], x["alpha_moving"], strict=True):
        row[f"alpha_{name}"] = iv["alpha_mean"]
        row[f"force_{name}_n"] = iv["force_mean_n"]
        row[f"duration_{name}_s"] = iv["t_end_s"] - iv["t_start_s"]
        row[f"alpha_moving_{name}"] = a_mov
    for f in _SUBJECT_FIELDS:
        row[f"subject_{f}"] = getattr(result.subject, f)
    return row


def trial_seeds(
    subject: int, controllers: Sequence[str], reps: int, population_seed: int = 0
) -> dict[tuple[str, int], int]:
    """Seeds of a subject's trials: their places in a randomized order of (controller, rep).

    The order is ``numpy.random.default_rng([population_seed, subject, 2]).permutation``.
    """
    pairs = [(c, r) for c in controllers for r in range(reps)]
    order = np.random.default_rng([int(population_seed), int(subject), 2]).permutation(len(pairs))
    return {pairs[int(i)]: place for place, i in enumerate(order)}


# ---------------------------------------------------------------------------------- runner
def _progress(done: int, total: int, row: dict[str, Any], t0: float) -> None:
    """Print one progress line for a finished trial: its metrics, elapsed time and ETA."""
    elapsed = time.perf_counter() - t0
    eta = elapsed / done * (total - done) if done else math.nan
    if row.get("error"):
        what = f"FAILED {row['error']}"
    else:
        what = f"t_c {row['completion_time_s']:.1f} s, D_AM {row['alignment_m']:.3f} m" + (
            "" if int(row["valid"]) else " (invalid)"
        )
    print(
        f"[{done:>4}/{total}] {row['object']}/{row['controller']} s{int(row['subject']):02d} "
        f"r{int(row['rep'])}: {what}  | {elapsed / 60:.1f} min, eta {eta / 60:.1f} min",
        file=sys.stderr,
        flush=True,
    )


def _run_local(
    specs: Sequence[TrialSpec], workers: int, report: Callable[[dict[str, Any]], None]
) -> list[dict[str, Any]]:
    """Run the trials here (``workers`` == 1) or in ``workers`` spawned processes."""
    rows: list[dict[str, Any]] = []
    if workers == 1:
        for spec in specs:
            rows.append(run_spec(spec))
            report(rows[-1])
        return rows
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = [pool.submit(run_spec, s) for s in specs]
        for fut in cf.as_completed(futures):
            rows.append(fut.result())
            report(rows[-1])
    return rows


PACKAGE_FOLDERS: tuple[str, ...] = ("app", "controllers", "scenes", "static")
"""The folders of the ``cocarry`` package (``cocarry.app`` is ``app/``, ...)."""


def copy_package(dest: Path) -> Path:
    """Copy the ``cocarry`` package this process runs into ``dest/cocarry`` (for Ray workers).

    The folders come from where this module lives (the checkout of an editable install, or
    ``site-packages/cocarry``); Ray ships a folder under its own name, so workers import
    ``cocarry.app...`` as here.

    Returns:
        The package folder ``dest/cocarry``.
    """
    root = Path(__file__).resolve().parents[2]
    package = Path(dest) / "cocarry"
    for name in PACKAGE_FOLDERS:
        shutil.copytree(
            root / name, package / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc")
        )
    return package


def _run_ray(
    specs: Sequence[TrialSpec], address: str | None, report: Callable[[dict[str, Any]], None]
) -> list[dict[str, Any]]:
    """Run the trials as Ray tasks, shipping this ``cocarry`` package to the workers.

    Raises:
        RuntimeError: Ray is not installed (it is the optional extra ``cocarry[ray]``).
    """
    try:
        import ray  # type: ignore[import-not-found]
    except ImportError as error:
        raise RuntimeError(
            f"the ray backend needs Ray, the optional extra: pip install 'cocarry[ray]' ({error})"
        ) from error
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="cocarry-ray-") as tmp:
        modules = [str(copy_package(Path(tmp)))]
        ray.init(address=address, runtime_env={"py_modules": modules}, ignore_reinit_error=True)
        remote = ray.remote(run_spec)
        pending = [remote.remote(s) for s in specs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                rows.append(ray.get(ref))
                report(rows[-1])
    return rows


def _write_trials_csv(rows: Iterable[dict[str, Any]], path: Path) -> None:
    """Write ``trials.csv``: exactly :data:`BATCH_TRIAL_COLUMNS`, missing values empty."""
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(BATCH_TRIAL_COLUMNS), extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({c: r.get(c, "") for c in BATCH_TRIAL_COLUMNS})


@dataclasses.dataclass(frozen=True)
class Study:
    """Run the paper's study (subjects × controllers × repetitions) with virtual humans."""

    out: Path = Path("study")
    """Output folder (trials.csv, summary.json, summary.md, figures)."""
    objects: tuple[str, ...] = ("partial",)
    """Object presets (rigid, partial, rope)."""
    controllers: tuple[str, ...] = ("aci", "admittance")
    """Controllers; with two, the sign tests compare the first against the second."""
    subjects: int = 12
    """Number of virtual subjects (ids 1..N)."""
    reps: int = 5
    """Repetitions per subject and controller."""
    workers: int = 0
    """Parallel processes for the local backend; 0: all cores."""
    backend: str = "local"
    """``local`` (process pool) or ``ray``."""
    address: str | None = None
    """Ray cluster address (``ray.init(address=...)``); None: a local Ray."""
    population_seed: int = 0
    """Seed of the subject population."""
    scale: float = 1.0
    """Scale of the path (depth, side, band); < 1 for a quick study."""
    trial_files: bool = False
    """Also write each trial's metrics.json, timeseries.csv and human.csv."""
    paired_seeds: bool = False
    """Seed = repetition for every controller (common random numbers) instead of each
    trial's place in the subject's randomized order."""
    path: PathParams = dataclasses.field(default_factory=PathParams)
    behaviour: HumanBehaviour = dataclasses.field(default_factory=HumanBehaviour)

    def __post_init__(self) -> None:
        for o in self.objects:
            check_object(o)
        if not self.objects:
            raise ValueError("objects must name at least one preset")
        if not self.controllers or len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers must be distinct and non-empty, got {self.controllers}")
        for c in self.controllers:
            check_controller(c)
        for flag, value, low in (
            ("--subjects", self.subjects, 1),
            ("--reps", self.reps, 1),
            ("--workers", self.workers, 0),
        ):
            if value < low:
                raise ValueError(f"{flag} must be >= {low}, got {value}")
        if self.backend not in BACKENDS:
            raise ValueError(f"unknown backend {self.backend!r}; valid: {', '.join(BACKENDS)}")
        if not (math.isfinite(self.scale) and 0 < self.scale <= 3):
            raise ValueError(f"--scale must be in (0, 3], got {self.scale}")
        if self.population_seed < 0:
            raise ValueError(f"--population-seed must be >= 0, got {self.population_seed}")
        check_output_dir(self.out, "--out")

    def specs(self) -> list[TrialSpec]:
        """Every trial, rep-major (early results cover every subject)."""
        path = self.path.scaled(self.scale)
        out = []
        seeds = {
            k: trial_seeds(k, self.controllers, self.reps, self.population_seed)
            for k in range(1, self.subjects + 1)
        }
        for rep in range(self.reps):
            for k in range(1, self.subjects + 1):
                for obj in self.objects:
                    for c in self.controllers:
                        seed = rep if self.paired_seeds else seeds[k][(c, rep)]
                        spec = TrialSpec(
                            obj, c, k, rep, seed, path, self.behaviour, self.population_seed
                        )
                        if self.trial_files:
                            folder = self.out / "trials" / spec.label
                            spec = dataclasses.replace(spec, trial_dir=str(folder))
                        out.append(spec)
        return out

    def run(self) -> int:
        """Run every trial, write the outputs, print the tables; returns the exit status."""
        out = prepare_output_dir(self.out, "--out")
        specs = self.specs()
        workers = self.workers or os.cpu_count() or 1
        t0 = time.perf_counter()
        where = f"{workers} local processes" if self.backend == "local" else "ray"
        print(f"cocarry study: {len(specs)} trials on {where}", file=sys.stderr, flush=True)
        try:
            rows = self._run_specs(specs, workers, t0)
        except RuntimeError as error:
            print(f"cocarry study: {error}", file=sys.stderr)
            return 2
        wall = time.perf_counter() - t0
        _sort_as_specs(rows, specs)
        _write_trials_csv(rows, out / "trials.csv")
        summary = summarize(rows, self.objects, self.controllers)
        summary.update(self._settings(wall, workers))
        write_json(out / "summary.json", summary)
        text = summary_markdown(summary) + f"\nWall time {wall / 60:.1f} min ({where}).\n"
        (out / "summary.md").write_text(text)
        write_figures(summary, out)
        print(text)
        return 0 if summary["n_valid"] == summary["n_trials"] else 1

    def _run_specs(self, specs: list[TrialSpec], workers: int, t0: float) -> list[dict[str, Any]]:
        """Every trial's row, in the order they finish, on the chosen backend (with progress)."""
        done = [0]

        def report(row: dict[str, Any]) -> None:
            done[0] += 1
            _progress(done[0], len(specs), row, t0)

        if self.backend == "ray":
            return _run_ray(specs, self.address, report)
        return _run_local(specs, min(workers, len(specs)), report)

    def _settings(self, wall_s: float, workers: int) -> dict[str, Any]:
        """What ``summary.json`` records of the run besides the statistics."""
        return {
            "wall_s": wall_s,
            "workers": workers if self.backend == "local" else None,
            "backend": self.backend,
            "reps": self.reps,
            "path": dataclasses.asdict(self.path.scaled(self.scale)),
            "behaviour": dataclasses.asdict(self.behaviour),
            "population_seed": self.population_seed,
            "paired_seeds": self.paired_seeds,
        }


def _sort_as_specs(rows: list[dict[str, Any]], specs: Sequence[TrialSpec]) -> None:
    """Sort ``rows`` in place into the order of ``specs`` (rep-major)."""
    order = {s.label: i for i, s in enumerate(specs)}
    rows.sort(
        key=lambda r: order.get(
            f"{r['object']}_{r['controller']}_s{int(r['subject']):02d}_r{int(r['rep'])}", 0
        )
    )
