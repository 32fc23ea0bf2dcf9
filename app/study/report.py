"""The study's report: ``cocarry study-report DIR`` (:mod:`.report_command`) turns the files
into tables and figures (:func:`write_study_report`).

The trials are summarised like ``cocarry study`` (each participant one subject; means ± SE over
participants and sign tests on per-participant means,
:func:`~cocarry.app.experiment.stats.summarize`) into ``summary.json``, ``summary.md``,
``fig5_<object>.png`` and ``fig6_<object>.png``; the questionnaires (mean, SE and sign test per
item) add a section and ``fig7_questionnaires.png`` (the paper's Fig. 7).
"""

from __future__ import annotations

import csv
import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...controllers.aci import CONTROLLER_NAMES
from ..core.inputs import prepare_output_dir
from ..core.jsonfile import write_json
from ..experiment.report import summary_markdown, write_figures
from ..experiment.stats import sign_test, significance_stars, summarize
from .protocol import StudyModeParams
from .questionnaire import LIKERT_POINTS, LIKERT_STATEMENTS, TLX_KEYS
from .rows import (
    METRIC_COLUMNS,
    QUESTIONNAIRE_COLUMNS,
    STUDY_TRIAL_COLUMNS,
    StudyFileError,
    read_rows,
)

__all__ = ["study_summary", "write_study_report"]


def _float(text: str) -> float:
    """A cell as a float; NaN when empty or not a number."""
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def _controllers_in(rows: Sequence[Mapping[str, str]]) -> list[str]:
    """The controllers in ``rows``: known ones in their usual order, then others by name."""
    present = {r["controller"] for r in rows}
    return [c for c in CONTROLLER_NAMES if c in present] + sorted(present - set(CONTROLLER_NAMES))


def _questionnaire_summary(
    rows: Sequence[Mapping[str, str]], controllers: Sequence[str], participants: Sequence[str]
) -> dict[str, Any]:
    """Mean, SE and (two controllers) sign test per questionnaire item over participants."""
    items = [f"q{i}" for i in range(1, len(LIKERT_STATEMENTS) + 1)]
    items += [f"tlx_{k}" for k in TLX_KEYS] + ["tlx_raw", "tlx_weighted"]
    last: dict[tuple[str, str], Mapping[str, str]] = {}
    for r in rows:  # a questionnaire answered twice (resume): the last one counts
        last[(r["participant"], r["controller"])] = r
    out: dict[str, Any] = {"n_rows": len(rows), "items": {}}
    for item in items:
        per = {
            c: np.array(
                [_float(last[(p, c)][item]) if (p, c) in last else math.nan for p in participants]
            )
            for c in controllers
        }
        entry: dict[str, Any] = {}
        for c in controllers:
            v = per[c][np.isfinite(per[c])]
            entry[c] = {
                "mean": float(v.mean()) if len(v) else math.nan,
                "se": float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else math.nan,
                "n": len(v),
            }
        if len(controllers) == 2:
            a, b = controllers
            entry["sign_test"] = {"lower": a, "than": b, **sign_test(per[a], per[b])}
        out["items"][item] = entry
    return out


def _batch_row(r: Mapping[str, str], subject: int) -> dict[str, Any]:
    """A ``trials.csv`` row as a row of ``cocarry study`` (what :func:`summarize` reads)."""
    c: dict[str, Any] = {
        "object": r["object"],
        "controller": r["controller"],
        "subject": subject,
        "rep": int(r["repetition"]),
        "valid": int(r["valid"] == "1"),
        "error": r["note"],
        "realignments": math.nan,  # a virtual human's counters; not observed in people
        "align_timeouts": math.nan,
    }
    for key in METRIC_COLUMNS:
        c[key] = _float(r[key])
    return c


def study_summary(directory: str | os.PathLike[str]) -> dict[str, Any]:
    """The summary of a study directory: :func:`~cocarry.app.experiment.stats.summarize` of
    the trials (each participant one subject, numbered in ID order; ``participants`` maps
    back), plus the questionnaires (mean, SE, sign test per item) and what was skipped.

    Raises:
        StudyFileError: No ``trials.csv`` or files of another version.
    """
    folder = Path(directory)
    trials_path = folder / "trials.csv"
    if not trials_path.exists():
        raise StudyFileError(f"no trials.csv in {str(folder)!r}: is this a study directory?")
    all_rows, skipped = read_rows(trials_path, STUDY_TRIAL_COLUMNS)
    rows = [r for r in all_rows if r["phase"] == "trial"]
    q_rows, q_skipped = read_rows(folder / "questionnaires.csv", QUESTIONNAIRE_COLUMNS)
    participants = sorted({r["participant"] for r in rows} | {r["participant"] for r in q_rows})
    index = {p: k for k, p in enumerate(participants, start=1)}
    controllers = _controllers_in(rows) or list(StudyModeParams().controllers)
    objects = sorted({r["object"] for r in rows}) or [StudyModeParams().object]
    converted = [_batch_row(r, index[r["participant"]]) for r in rows]
    summary = summarize(converted, objects, controllers)
    summary.update(
        participants=participants,
        trials_by_participant={
            p: sum(1 for r in rows if r["participant"] == p and r["valid"] == "1")
            for p in participants
        },
        familiarisation_runs=sum(1 for r in all_rows if r["phase"] == "familiarisation"),
        skipped_lines={"trials.csv": skipped, "questionnaires.csv": q_skipped},
        questionnaires=_questionnaire_summary(q_rows, controllers, participants),
        likert_points=LIKERT_POINTS,
    )
    return summary


def _mean_se_text(e: Mapping[str, Any]) -> str:
    """``mean ± se`` of one table cell (``-`` without a value, no ± with one participant)."""
    if not math.isfinite(e["mean"]):
        return "-"
    if math.isfinite(e["se"]):
        return f"{e['mean']:.2f} ± {e['se']:.2f}"
    return f"{e['mean']:.2f}"


def _questionnaire_markdown(summary: dict[str, Any]) -> str:
    """The questionnaire section of ``summary.md``: one row per item, one column per controller."""
    q = summary["questionnaires"]
    ctrls = summary["controllers"]
    lines = [
        "## Questionnaires",
        "",
        f"Likert Q1-Q10 on a {LIKERT_POINTS}-point scale (1 strongly disagree ... 7 strongly "
        "agree); NASA-TLX 0-100 (performance: 0 perfect ... 100 failure). Mean ± SE over "
        "participants; sign test per item.",
        "",
        "| item | " + " | ".join(ctrls) + " | p (n lower / n) |",
        "|" + "---|" * (len(ctrls) + 2),
    ]
    for item, entry in q["items"].items():
        cells = [_mean_se_text(entry[c]) for c in ctrls]
        st = entry.get("sign_test")
        p_text = "-"
        if st:
            stars = significance_stars(st["p"])
            p_text = f"{st['p']:.2g} {stars} ({st['n_lower']}/{st['n_lower'] + st['n_higher']})"
        lines.append(f"| {item} | " + " | ".join(cells) + f" | {p_text} |")
    return "\n".join(lines) + "\n"


def _questionnaire_figure(summary: dict[str, Any], out: Path) -> Path:
    """``fig7_questionnaires.png``: (a) Likert Q1-Q10, (b) NASA-TLX, per controller, stars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    q = summary["questionnaires"]["items"]
    ctrls = summary["controllers"]
    colours = {"aci": "#2b7bba", "admittance": "#d95f02"}
    groups = (
        ("(a) custom questionnaire (1-7)", [f"q{i}" for i in range(1, 11)], (0, 8.2)),
        ("(b) NASA-TLX (0-100)", [f"tlx_{k}" for k in TLX_KEYS] + ["tlx_raw"], (0, 118)),
    )
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8), gridspec_kw={"width_ratios": [10, 7]})
    for ax, (title, items, ylim) in zip(axes, groups, strict=True):
        x = np.arange(len(items))
        width = 0.8 / max(1, len(ctrls))
        for j, c in enumerate(ctrls):
            means = [q[i][c]["mean"] for i in items]
            ses = np.nan_to_num([q[i][c]["se"] for i in items])
            ax.bar(x + (j - (len(ctrls) - 1) / 2) * width, means, width, yerr=ses, capsize=2,
                   label=c, color=colours.get(c))  # fmt: skip
        if len(ctrls) == 2:
            for k, i in enumerate(items):
                top = max(
                    float(np.nan_to_num(q[i][c]["mean"] + np.nan_to_num(q[i][c]["se"])))
                    for c in ctrls
                )
                text = significance_stars(q[i]["sign_test"]["p"])
                ax.text(float(x[k]), top + 0.02 * ylim[1], text, ha="center", fontsize=8)
        names = [i.removeprefix("tlx_").replace("q", "Q") for i in items]
        tlx = items[0].startswith("tlx_")
        ax.set_xticks(x, names, rotation=25 if tlx else 0, ha="right" if tlx else "center")
        ax.set_ylim(*ylim)
        ax.set_title(title, fontsize=10)
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="upper right", ncol=len(ctrls), frameon=False, fontsize=8)
    n = len(summary.get("participants", []))
    fig.suptitle(f"Questionnaires (mean ± SE over {n} participants)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    path = out / "fig7_questionnaires.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_study_report(directory: Path, out: Path | None = None) -> int:
    """Write the report of the study ``directory`` into ``out`` (None: the directory) and
    print its tables: ``summary.json``, ``summary.md``, ``fig5_<object>.png``,
    ``fig6_<object>.png`` and ``fig7_questionnaires.png``.

    Returns:
        The exit status: 0, 1 without a valid trial, 2 when the directory is not a study
        directory or its files cannot be read (one line on stderr).

    Raises:
        InputError: ``out`` cannot be written.
    """
    try:
        summary = study_summary(directory)
    except StudyFileError as error:
        print(f"cocarry study-report: {error}", file=sys.stderr)
        return 2
    except (UnicodeDecodeError, csv.Error) as error:  # e.g. a binary file named trials.csv
        print(
            f"cocarry study-report: the files in {str(directory)!r} are not CSV text ({error})",
            file=sys.stderr,
        )
        return 2
    folder = prepare_output_dir(directory if out is None else out, "--out")
    write_json(folder / "summary.json", summary)
    names = ", ".join(f"{k} = {p}" for k, p in enumerate(summary["participants"], start=1))
    text = (
        "# Study report\n\n"
        f"Participants (subject numbers): {names or 'none'}.\n\n"
        + summary_markdown(summary)
        + "\n"
        + _questionnaire_markdown(summary)
    )
    skipped = summary["skipped_lines"]
    if any(skipped.values()):
        text += f"\nSkipped torn lines: {skipped}.\n"
    (folder / "summary.md").write_text(text)
    if summary["n_valid"]:
        write_figures(summary, folder)
    _questionnaire_figure(summary, folder)
    print(text)
    return 0 if summary["n_valid"] else 1
