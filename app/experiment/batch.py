"""The paper's study with virtual humans: subjects × controllers × repetitions (× objects).

Each trial is :func:`experiment.trial.run_trial`. As in the paper, every subject performs its
``controllers × reps`` trials in a randomized order (:func:`trial_seeds`, seeded per
subject), and a trial's seed is its place in that order: each trial is an independent
execution (the subject's speed and reaction jitter afresh), as a person never repeats a
movement exactly. The order itself has no effect (virtual humans do not learn). With
``paired_seeds`` the seed is the repetition instead, so both controllers meet exactly the
same execution (common random numbers: a sign test then flags even tiny systematic
differences). Every object uses the same seeds. Trials run in parallel
processes (``concurrent.futures.ProcessPoolExecutor`` with ``spawn``, default all cores) or
on a Ray cluster (``backend="ray"``; Ray is the optional extra ``cocarry[ray]``).

Outputs in ``OUT``:

* ``trials.csv``: one row per trial (:data:`TRIAL_COLUMNS`): the metrics, per-interval
  alpha, force and duration, the diagnostics (realignments, alpha while the hand moves,
  session resets) and the subject's parameters;
* ``summary.json``: per object, metric and interval: mean and standard error over subjects
  of the per-subject means (the paper averages over participants), and for two controllers
  the sign test: per subject the difference of the means over the repetitions, ties
  dropped, ``scipy.stats.binomtest(n_lower, n_lower + n_higher, 0.5)`` two-sided (the
  paper's sign test on 12 subjects: p < 0.001 needs 12 of 12);
* ``summary.md``: the same as tables;
* ``fig5_<object>.png`` (alpha per interval; force per interval per controller with the
  sign test's stars) and ``fig6_<object>.png`` (completion time, alignment D_AM, effort
  proxy per controller with stars), shaped like the paper's Fig. 5 and Fig. 6;
* with ``trial_files``: ``trials/<object>_<controller>_s<k>_r<rep>/`` with each trial's
  ``metrics.json``, ``timeseries.csv`` and ``human.csv``.

A trial counts as *valid* when the task finished and the session never reset (physics
divergence); invalid trials stay in ``trials.csv`` (``valid`` = 0) and are left out of the
summary, which says how many there were.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import dataclasses
import json
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import binomtest

from ...controllers.aci import CONTROLLER_NAMES
from ...scenes.objects import PRESET_NAMES
from ..paper.path import INTERVAL_NAMES, PathParams
from .trial import HumanBehaviour, run_trial, write_trial

__all__ = [
    "BACKENDS",
    "METRICS",
    "TRIAL_COLUMNS",
    "Study",
    "TrialSpec",
    "run_spec",
    "sign_test",
    "summarize",
    "trial_seeds",
]

BACKENDS = ("local", "ray")
"""Where trials run."""

METRICS: tuple[tuple[str, str, str], ...] = (
    ("completion_time_s", "Completion time", "t_c [s]"),
    ("alignment_m", "Alignment", "D_AM [m]"),
    ("effort_proxy_n", "Effort proxy (stands in for EMG)", "mean |f_human| [N]"),
)
"""Whole-trial metrics: key, title, axis label."""

_SUBJECT_FIELDS = (
    "stature_m",
    "plane_offset_m",
    "peak_speed_m_s",
    "arm_stiffness_n_m",
    "reaction_s",
    "align_tolerance_m",
)

TRIAL_COLUMNS: tuple[str, ...] = (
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
"""Columns of ``trials.csv``."""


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
        row.update({c: math.nan for c in TRIAL_COLUMNS if c not in row})
        row.update(valid=0, finished=0, error=f"{type(error).__name__}: {error}")
        return row
    if spec.trial_dir is not None:
        write_trial(result, spec.trial_dir)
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


# ------------------------------------------------------------------------------ statistics
def sign_test(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> dict[str, Any]:
    """Two-sided sign test of paired values ``a`` vs ``b`` (NaN pairs and ties dropped).

    Returns:
        ``n_lower`` (pairs with a < b), ``n_higher``, ``n_ties`` and ``p`` (scipy's exact
        binomial test with p = 0.5; 1.0 when no pair differs).
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    d = x[ok] - y[ok]
    lower, higher = int((d < 0).sum()), int((d > 0).sum())
    n = lower + higher
    p = float(binomtest(lower, n, 0.5, alternative="two-sided").pvalue) if n > 0 else 1.0
    return {"n_lower": lower, "n_higher": higher, "n_ties": int(ok.sum()) - n, "p": p}


def _stars(p: float) -> str:
    if not math.isfinite(p):
        return ""
    return "***" if p < 0.001 else "**" if p < 0.01 else "*" if p < 0.05 else "n.s."


def _mean_se(values: np.ndarray) -> dict[str, Any]:
    v = values[np.isfinite(values)]
    n = len(v)
    mean = float(v.mean()) if n else math.nan
    se = float(v.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return {"mean": mean, "se": se, "n": n}


def _per_subject(
    rows: Sequence[dict[str, Any]], obj: str, controller: str, key: str, subjects: Sequence[int]
) -> np.ndarray:
    out = []
    for k in subjects:
        vals = [
            float(r[key])
            for r in rows
            if r["object"] == obj and r["controller"] == controller and int(r["subject"]) == k
        ]
        vals = [v for v in vals if math.isfinite(v)]
        out.append(float(np.mean(vals)) if vals else math.nan)
    return np.array(out)


def _compare(
    rows: Sequence[dict[str, Any]],
    obj: str,
    controllers: Sequence[str],
    key: str,
    subjects: Sequence[int],
) -> dict[str, Any]:
    per = {c: _per_subject(rows, obj, c, key, subjects) for c in controllers}
    entry: dict[str, Any] = {c: _mean_se(per[c]) for c in controllers}
    if len(controllers) == 2:
        a, b = controllers
        entry["sign_test"] = {"lower": a, "than": b, **sign_test(per[a], per[b])}
    return entry


def summarize(
    rows: Sequence[dict[str, Any]],
    objects: Sequence[str],
    controllers: Sequence[str],
) -> dict[str, Any]:
    """Means, standard errors and sign tests of the valid trials (see the module docstring)."""
    valid = [r for r in rows if int(r.get("valid", 0)) == 1]
    subjects = sorted({int(r["subject"]) for r in rows})
    out: dict[str, Any] = {
        "controllers": list(controllers),
        "subjects": subjects,
        "n_trials": len(rows),
        "n_valid": len(valid),
        "invalid": [
            {k: r[k] for k in ("object", "controller", "subject", "rep", "error")}
            for r in rows
            if int(r.get("valid", 0)) != 1
        ],
        "objects": {},
    }
    for obj in objects:
        o: dict[str, Any] = {
            key: _compare(valid, obj, controllers, key, subjects) for key, _, _ in METRICS
        }
        o["intervals"] = {
            name: {
                "alpha": _compare(valid, obj, controllers, f"alpha_{name}", subjects),
                "alpha_moving": _compare(valid, obj, controllers, f"alpha_moving_{name}", subjects),
                "force_n": _compare(valid, obj, controllers, f"force_{name}_n", subjects),
                "duration_s": _compare(valid, obj, controllers, f"duration_{name}_s", subjects),
            }
            for name in INTERVAL_NAMES
        }
        o["realignments"] = _compare(valid, obj, controllers, "realignments", subjects)
        o["align_timeouts"] = _compare(valid, obj, controllers, "align_timeouts", subjects)
        out["objects"][obj] = o
    return out


def _fmt(entry: dict[str, Any], digits: int) -> str:
    m, se = entry["mean"], entry["se"]
    if not math.isfinite(m):
        return "-"
    return f"{m:.{digits}f} ± {se:.{digits}f}" if math.isfinite(se) else f"{m:.{digits}f}"


def _p_text(entry: dict[str, Any]) -> str:
    st = entry.get("sign_test")
    if st is None:
        return "-"
    return f"{st['p']:.2g} {_stars(st['p'])} ({st['n_lower']}/{st['n_lower'] + st['n_higher']})"


def summary_markdown(summary: dict[str, Any]) -> str:
    """The summary as Markdown tables (mean ± SE over subjects; sign-test p and stars)."""
    ctrls = summary["controllers"]
    lines = [
        f"{summary['n_valid']} valid of {summary['n_trials']} trials, "
        f"{len(summary['subjects'])} subjects.",
        "",
    ]
    p_head = f"p ({ctrls[0]} < {ctrls[1]}: n lower / n)" if len(ctrls) == 2 else "p"
    for obj, o in summary["objects"].items():
        lines += [f"## {obj}", ""]
        head = ["interval"]
        for c in ctrls:
            head += [f"alpha {c}", f"alpha moving {c}"]
        head += [f"|F_H| {c} [N]" for c in ctrls] + [f"|F_H| {p_head}"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for name, iv in o["intervals"].items():
            cells = [name]
            for c in ctrls:
                cells += [_fmt(iv["alpha"][c], 2), _fmt(iv["alpha_moving"][c], 2)]
            cells += [_fmt(iv["force_n"][c], 2) for c in ctrls] + [_p_text(iv["force_n"])]
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", "| metric | " + " | ".join(ctrls) + f" | {p_head} |"]
        lines.append("|" + "---|" * (len(ctrls) + 2))
        for key, title, _ in (*METRICS, ("realignments", "Realignments", "")):
            digits = 3 if key == "alignment_m" else 2
            cells = [f"{title} ({key})"] + [_fmt(o[key][c], digits) for c in ctrls]
            lines.append("| " + " | ".join([*cells, _p_text(o[key])]) + " |")
        lines.append("")
    return "\n".join(lines)


# --------------------------------------------------------------------------------- figures
def _bar_stars(ax: Any, x: float, top: float, p: float) -> None:
    text = _stars(p)
    if text:
        ax.text(x, top, text, ha="center", va="bottom", fontsize=9)


def write_figures(summary: dict[str, Any], out: Path) -> list[Path]:
    """``fig5_<object>.png`` and ``fig6_<object>.png`` for every object (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ctrls = summary["controllers"]
    colours = {"aci": "#2b7bba", "admittance": "#d95f02"}
    paths = []
    x = np.arange(len(INTERVAL_NAMES))
    for obj, o in summary["objects"].items():
        ivs = [o["intervals"][n] for n in INTERVAL_NAMES]
        fig, (ax_a, ax_f) = plt.subplots(1, 2, figsize=(10, 3.8))
        a_ctrl = "aci" if "aci" in ctrls else ctrls[0]
        a_mean = [iv["alpha"][a_ctrl]["mean"] for iv in ivs]
        a_se = [iv["alpha"][a_ctrl]["se"] for iv in ivs]
        ax_a.bar(x, a_mean, yerr=np.nan_to_num(a_se), color=colours.get(a_ctrl, "grey"),
                 capsize=3)  # fmt: skip
        ax_a.set_xticks(x, [f"{i + 1}\n{n}" for i, n in enumerate(INTERVAL_NAMES)])
        ax_a.set_ylim(0, 1.05)
        ax_a.set_ylabel("alpha [-]")
        ax_a.set_title(f"(a) adaptive index alpha ({a_ctrl}, {obj})")
        width = 0.8 / len(ctrls)
        for j, c in enumerate(ctrls):
            means = [iv["force_n"][c]["mean"] for iv in ivs]
            ses = np.nan_to_num([iv["force_n"][c]["se"] for iv in ivs])
            ax_f.bar(x + (j - (len(ctrls) - 1) / 2) * width, means, width, yerr=ses,
                     label=c, color=colours.get(c), capsize=3)  # fmt: skip
        if len(ctrls) == 2:
            for i, iv in enumerate(ivs):
                top = max(
                    iv["force_n"][c]["mean"] + np.nan_to_num(iv["force_n"][c]["se"]) for c in ctrls
                )
                _bar_stars(ax_f, float(x[i]), float(np.nan_to_num(top)) * 1.03,
                           iv["force_n"]["sign_test"]["p"])  # fmt: skip
        ax_f.set_xticks(x, [f"{i + 1}\n{n}" for i, n in enumerate(INTERVAL_NAMES)])
        ax_f.set_ylabel("mean |F_H| [N]")
        ax_f.set_title("(b) force amplitude at the end-effector")
        ax_f.set_ylim(0, ax_f.get_ylim()[1] * 1.2)
        ax_f.legend(frameon=False, loc="upper left", ncols=len(ctrls))
        fig.tight_layout()
        p5 = out / f"fig5_{obj}.png"
        fig.savefig(p5, dpi=120)
        plt.close(fig)

        fig, axes = plt.subplots(1, len(METRICS), figsize=(10, 3.5))
        for ax, (key, title, label) in zip(axes, METRICS, strict=True):
            means = [o[key][c]["mean"] for c in ctrls]
            ses = np.nan_to_num([o[key][c]["se"] for c in ctrls])
            ax.bar(range(len(ctrls)), means, yerr=ses, capsize=4,
                   color=[colours.get(c, "grey") for c in ctrls])  # fmt: skip
            ax.set_xticks(range(len(ctrls)), ctrls)
            ax.set_title(title, fontsize=10)
            ax.set_ylabel(label)
            if len(ctrls) == 2:
                top = float(np.nan_to_num(max(m + s for m, s in zip(means, ses, strict=True))))
                _bar_stars(ax, 0.5, top * 1.03, o[key]["sign_test"]["p"])
                ax.set_ylim(0, top * 1.18 if top > 0 else 1)
        fig.suptitle(f"Performance metrics ({obj}; mean ± SE over subjects)", fontsize=10)
        fig.tight_layout()
        p6 = out / f"fig6_{obj}.png"
        fig.savefig(p6, dpi=120)
        plt.close(fig)
        paths += [p5, p6]
    return paths


# ---------------------------------------------------------------------------------- runner
def _progress(done: int, total: int, row: dict[str, Any], t0: float) -> None:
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


def _run_ray(
    specs: Sequence[TrialSpec], address: str | None, report: Callable[[dict[str, Any]], None]
) -> list[dict[str, Any]]:
    try:
        import ray  # type: ignore[import-not-found]
    except ImportError as error:
        raise RuntimeError(
            f"the ray backend needs Ray, the optional extra: pip install 'cocarry[ray]' ({error})"
        ) from error
    root = Path(__file__).resolve().parent.parent
    modules = [str(root / name) for name in ("app", "controllers", "scenes")]
    ray.init(address=address, runtime_env={"py_modules": modules}, ignore_reinit_error=True)
    remote = ray.remote(run_spec)
    pending = [remote.remote(s) for s in specs]
    rows: list[dict[str, Any]] = []
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            rows.append(ray.get(ref))
            report(rows[-1])
    return rows


def _write_trials_csv(rows: Iterable[dict[str, Any]], path: Path) -> None:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(TRIAL_COLUMNS), extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({c: r.get(c, "") for c in TRIAL_COLUMNS})


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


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
            if o not in PRESET_NAMES:
                raise ValueError(f"unknown object {o!r}; valid objects: {', '.join(PRESET_NAMES)}")
        if not self.objects:
            raise ValueError("objects must name at least one preset")
        if not self.controllers or len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers must be distinct and non-empty, got {self.controllers}")
        for c in self.controllers:
            if c not in CONTROLLER_NAMES:
                raise ValueError(
                    f"unknown controller {c!r}; valid controllers: {', '.join(CONTROLLER_NAMES)}"
                )
        if not (self.subjects >= 1 and self.reps >= 1 and self.workers >= 0):
            raise ValueError(
                f"need subjects >= 1, reps >= 1, workers >= 0; got {self.subjects}, "
                f"{self.reps}, {self.workers}"
            )
        if self.backend not in BACKENDS:
            raise ValueError(f"unknown backend {self.backend!r}; valid: {', '.join(BACKENDS)}")
        if not (math.isfinite(self.scale) and 0 < self.scale <= 3):
            raise ValueError(f"scale must be in (0, 3], got {self.scale}")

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
        out = Path(self.out)
        out.mkdir(parents=True, exist_ok=True)
        specs = self.specs()
        workers = self.workers or os.cpu_count() or 1
        t0 = time.perf_counter()
        done = [0]

        def report(row: dict[str, Any]) -> None:
            done[0] += 1
            _progress(done[0], len(specs), row, t0)

        where = f"{workers} local processes" if self.backend == "local" else "ray"
        print(f"cocarry study: {len(specs)} trials on {where}", file=sys.stderr, flush=True)
        try:
            if self.backend == "ray":
                rows = _run_ray(specs, self.address, report)
            else:
                rows = _run_local(specs, min(workers, len(specs)), report)
        except RuntimeError as error:
            print(f"cocarry study: {error}", file=sys.stderr)
            return 2
        wall = time.perf_counter() - t0
        order = {s.label: i for i, s in enumerate(specs)}
        rows.sort(
            key=lambda r: order.get(
                f"{r['object']}_{r['controller']}_s{int(r['subject']):02d}_r{int(r['rep'])}", 0
            )
        )
        _write_trials_csv(rows, out / "trials.csv")
        summary = summarize(rows, self.objects, self.controllers)
        summary.update(
            wall_s=wall,
            workers=workers if self.backend == "local" else None,
            backend=self.backend,
            reps=self.reps,
            path=dataclasses.asdict(self.path.scaled(self.scale)),
            behaviour=dataclasses.asdict(self.behaviour),
            population_seed=self.population_seed,
            paired_seeds=self.paired_seeds,
        )
        (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2) + "\n")
        text = summary_markdown(summary) + f"\nWall time {wall / 60:.1f} min ({where}).\n"
        (out / "summary.md").write_text(text)
        write_figures(summary, out)
        print(text)
        return 0 if summary["n_valid"] == summary["n_trials"] else 1
