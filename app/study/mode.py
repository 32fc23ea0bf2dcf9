r"""Study mode: the paper's user study (sec. IV-B, IV-D) with real participants in the browser.

:class:`StudyMode` is the protocol as a headless state machine over a running
:class:`~core.session.Session`; :mod:`app.study_ui` is its viser panel. The state machine only
reads snapshots and step-log rows and sends commands, like every other client, so a scripted
participant (tests, :class:`StudyDryRun`) drives exactly the code the browser drives.

Protocol (one participant)
--------------------------
1. ``idle``: the experimenter enters an anonymous participant ID, ``P`` and 2-3 digits
   (``P01``; :data:`ID_PATTERN`). Anything else (a name) is refused: the files never hold a
   name. The ID seeds the participant's order (SHA-256 of ``"<seed>:<ID>"``), so a resumed
   session gets the same order back.
2. ``rules``: the paper's three guidelines (:data:`RULES_MARKDOWN`) and how to drive the hand.
3. Familiarisation (``familiarisation=True``): one free run per controller, in the order the
   participant will meet them, repeated on request ("Another run") until the participant feels
   at ease. Recorded in ``trials.csv`` with ``phase = familiarisation`` (left out of the report).
4. Trials: controllers × ``reps`` (default 2 × 5). ``order="blocked"`` (default): one block
   per controller, the block order drawn per participant, the questionnaires after each block
   (as the issue asks). ``order="interleaved"``: every trial in a random order (as the paper
   did), the questionnaires of every controller at the end. Each trial: the robot and the
   object are reset home (``arming``); the trial starts when the hand leaves the start zone
   (``ready`` → ``running``) and ends when it reaches the end of the path; the panel shows the
   progress along the path, the current interval and whether the object is tilted.
5. Questionnaires (``questionnaire``) per controller: the custom Likert part Q1-Q10
   (:data:`LIKERT_STATEMENTS`, the paper's statements) on a **7-point** scale, 1 = strongly
   disagree … 4 = neither agree nor disagree … 7 = strongly agree (:data:`LIKERT_ANCHORS`),
   and the NASA-TLX: six subscales (:data:`TLX_SUBSCALES`) rated 0-100 in steps of 5 (the
   TLX's 21 gradations; performance: 0 = perfect … 100 = failure), raw TLX = their mean; with
   ``tlx_weighting=True`` also the 15 pairwise comparisons (:data:`TLX_PAIRS`) and the weighted
   TLX = Σ wᵢ rᵢ / 15. Unanswered or off-scale items are rejected with a message that names
   them (:func:`parse_questionnaire`).
6. ``finished``; the next participant starts at 1.

Blinding: controllers appear only as labels ``A``, ``B``, … in the order of first appearance
in the participant's schedule (so the mapping differs between participants); :class:`StudyView`
(what the panel shows) never holds a controller name. The files do.

Path, progress and intervals
----------------------------
The paper's path (:func:`experiment.trial.path_waypoints`, ``path.scaled(scale)``) anchored at
the hand target's home, with the carrying plane at the start height. The hand is compared in
*gizmo coordinates*: the hand position plus its rest offset from the target (the arm sags by
the weight it holds, ≈ 1 cm), so the drawn track, the gizmo and the test agree. The trial
starts at the first step whose hand lies farther than ``start_zone_m`` from the start. A corner
counts as reached when the hand comes within ``reach_m`` of it; the next sub-movement starts
when the hand leaves that zone, so the dwell (judging, realigning) at a corner belongs to the
interval that ends there (as in :mod:`app.experiment`). The trial ends at the step where the
hand reaches the last corner (``t_e``). Rows are labelled with the interval (1-5) of the
sub-movement under way; the metrics are :func:`experiment.trial.trial_metrics` on those rows:
completion time, D_AM (eq. 7, markers at ``t_s``), per-interval mean alpha and ``|F_H|``, and
the effort proxy: the mean force the participant's (simulated) arm exerts on the hand.

Files in ``DIR`` (append-only, crash-safe)
------------------------------------------
* ``trials.csv`` (:data:`TRIAL_COLUMNS`): one row per finished, aborted or familiarisation run.
* ``questionnaires.csv`` (:data:`QUESTIONNAIRE_COLUMNS`): one row per participant and controller.
* ``rrd/<ID>_<phase><n>_<controller>_r<rep>.rrd``: the rerun recording of each run
  (:class:`cocarry.app.telemetry.stream.Telemetry`).

Every row is written with one ``write`` of a whole line, flushed and ``fsync``-ed, and ends in
a CRC-32 of its fields: a line torn by a crash fails its CRC and is skipped when read (the next
append first terminates it). The protocol state is never stored: it is recomputed from the
rows, so after a crash (or a closed browser, which loses nothing: the state lives in the
server) entering the same ID resumes with the first trial that has no valid row: at most the
trial in progress is lost and run again.

``cocarry study-report DIR`` (:class:`StudyReport`) turns the files into the summary (sign tests
on per-participant means, :func:`experiment.batch.summarize`) and the figures of ``cocarry study``
(``fig5_<object>.png``, ``fig6_<object>.png``), plus the questionnaires (Fig. 7 of the paper:
``fig7_questionnaires.png``).
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import hashlib
import io
import itertools
import json
import logging
import math
import os
import re
import sys
import threading
import zlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import tyro

from ...controllers.aci import CONTROLLER_NAMES
from ...scenes.objects import PRESET_NAMES
from ..core import commands as cmd
from ..core.snapshot import Snapshot
from ..core.steplog import COLUMN, StepLog
from ..experiment.trial import trial_metrics
from ..paper.path import (
    INTERVAL_NAMES,
    MOVEMENT_INTERVAL,
    MOVEMENT_NAMES,
    PathParams,
    path_waypoints,
)

__all__ = [
    "ID_PATTERN",
    "INTERVAL_TITLES",
    "LIKERT_ANCHORS",
    "LIKERT_POINTS",
    "LIKERT_STATEMENTS",
    "ORDERS",
    "QUESTIONNAIRE_COLUMNS",
    "RULES_MARKDOWN",
    "STATES",
    "TLX_PAIRS",
    "TLX_STEP",
    "TLX_SUBSCALES",
    "TRIAL_COLUMNS",
    "PathProgress",
    "Questionnaire",
    "QuestionnaireError",
    "ScheduledTrial",
    "StudyDryRun",
    "StudyFileError",
    "StudyMode",
    "StudyModeParams",
    "StudyReport",
    "StudyView",
    "attach_study",
    "blind_text",
    "make_schedule",
    "parse_questionnaire",
    "read_rows",
    "study_summary",
    "validate_participant_id",
]

_LOG = logging.getLogger(__name__)

ID_PATTERN = r"P\d{2,3}"
"""Anonymous participant IDs: ``P`` and 2-3 digits (``P01``, ``P123``), case-insensitive."""

STATES = (
    "idle",
    "rules",
    "arming",
    "ready",
    "running",
    "after_familiarisation",
    "after_trial",
    "questionnaire",
    "finished",
)
"""States of :class:`StudyMode` (see the module docstring)."""

ORDERS = ("blocked", "interleaved")
"""Trial orders: one block per controller (questionnaires after each) or all mixed."""

RULES_MARKDOWN = """\
**Your task.** Together with the robot, carry the object along the green track as drawn:
① lower it and lift it back, then the square: ② pull it away from the robot, ③ move it to
your right, ④ push it towards the robot, ⑤ move it to your left, back to the start.

**Rules** (as in the original study):

1. Keep the object inside the drawn track.
2. If the object is tilted at the end of a sub-movement, do not start the next one: first
   push or pull the object so that the robot moves back into line, then go on.
3. Finish as fast as you can.

**How.** Drag the arrows of the gizmo at the hand. The trial starts when the hand leaves the
start and ends when it comes back there at the end of the square. You will meet two robot
behaviours, called **A** and **B**; after each you answer a short questionnaire.
"""
"""The rules shown before the first trial (the paper's guidelines, sec. IV-B)."""

LIKERT_STATEMENTS: tuple[str, ...] = (
    "I felt safe during the cooperation with the robot.",
    "The robot understood my intention easily.",
    "It was easy to keep the object inside the track.",
    "The robot made the co-carry comfortable for me.",
    "The robot's actions were harmless.",
    "I was confident with the robot during the task.",
    "I would choose the robot as an assistant to accomplish the task.",
    "The robot was helping me during the task.",
    "The robot was reliable during the task.",
    "The performance of the controller in different directions of the co-carrying task was "
    "quite similar.",
)
"""The paper's custom questionnaire, Q1-Q10 (sec. IV-D)."""

LIKERT_POINTS = 7
"""Points of the Likert scale (1 … 7)."""
LIKERT_ANCHORS: tuple[str, ...] = (
    "strongly disagree",
    "disagree",
    "somewhat disagree",
    "neither agree nor disagree",
    "somewhat agree",
    "agree",
    "strongly agree",
)
"""Meaning of each point 1 … 7."""

TLX_SUBSCALES: tuple[tuple[str, str, str], ...] = (
    (
        "mental",
        "Mental demand",
        "How mentally demanding was the task? (0 very low … 100 very high)",
    ),
    (
        "physical",
        "Physical demand",
        "How physically demanding was the task? (0 very low … 100 very high)",
    ),
    (
        "temporal",
        "Temporal demand",
        "How hurried or rushed was the pace of the task? (0 very low … 100 very high)",
    ),
    (
        "performance",
        "Performance",
        "How successful were you in accomplishing what you were asked to do? "
        "(0 perfect … 100 failure)",
    ),
    (
        "effort",
        "Effort",
        "How hard did you have to work to accomplish your level of performance? "
        "(0 very low … 100 very high)",
    ),
    (
        "frustration",
        "Frustration",
        "How insecure, discouraged, irritated, stressed and annoyed were you? "
        "(0 very low … 100 very high)",
    ),
)
"""NASA-TLX subscales: key, title, question (Hart & Staveland 1988)."""
TLX_STEP = 5
"""Ratings are 0, 5, …, 100 (21 gradations)."""
TLX_PAIRS: tuple[tuple[int, int], ...] = tuple(itertools.combinations(range(6), 2))
"""The 15 pairwise comparisons of the optional weighting step (indices into TLX_SUBSCALES)."""

INTERVAL_TITLES: tuple[str, ...] = (
    "lowering and lifting",
    "pulling",
    "moving sideways to the right",
    "pushing",
    "moving sideways to the left",
)
"""Interval k's name in the paper (Fig. 4), for the panel."""

_TLX_KEYS = tuple(k for k, _, _ in TLX_SUBSCALES)

_METRIC_COLUMNS: tuple[str, ...] = (
    "completion_time_s",
    "alignment_m",
    "effort_proxy_n",
    *(f"alpha_{n}" for n in INTERVAL_NAMES),
    *(f"force_{n}_n" for n in INTERVAL_NAMES),
    *(f"duration_{n}_s" for n in INTERVAL_NAMES),
    *(f"alpha_moving_{n}" for n in INTERVAL_NAMES),
)
TRIAL_COLUMNS: tuple[str, ...] = (
    "participant",
    "phase",
    "trial_index",
    "label",
    "controller",
    "repetition",
    "object",
    "valid",
    "note",
    *_METRIC_COLUMNS,
    "protective_stops",
    "path_scale",
    "rrd",
    "written_utc",
    "crc",
)
"""Columns of ``trials.csv``: ``phase`` is ``trial`` or ``familiarisation``; ``trial_index`` the
position in the participant's schedule (1-based; 0 for familiarisation); ``repetition`` 1-based
per controller; ``valid`` 1 for a finished trial, 0 for an aborted one (``note`` says why);
completion time [s], D_AM [m], effort proxy [N] (mean force of the participant's arm on the
hand), per interval mean alpha, mean ``|F_H|`` [N], duration [s] and alpha while the hand moves
faster than 5 cm/s; ``protective_stops`` the safety stops during the trial; ``rrd`` the
recording (relative to DIR); ``crc`` the CRC-32 of the other fields."""

QUESTIONNAIRE_COLUMNS: tuple[str, ...] = (
    "participant",
    "label",
    "controller",
    *(f"q{i}" for i in range(1, len(LIKERT_STATEMENTS) + 1)),
    *(f"tlx_{k}" for k in _TLX_KEYS),
    "tlx_raw",
    *(f"w_{k}" for k in _TLX_KEYS),
    "tlx_weighted",
    "written_utc",
    "crc",
)
"""Columns of ``questionnaires.csv``: Likert 1-7 (``q1`` … ``q10``), TLX ratings 0-100, the raw
TLX, the pairwise weights (0-5, summing to 15; empty without the weighting step), the weighted
TLX, and the CRC-32 of the other fields."""


# ------------------------------------------------------------------------------ parameters
@dataclasses.dataclass(frozen=True)
class StudyModeParams:
    """How the study runs (the defaults are the paper's protocol).

    Attributes:
        controllers: Controllers compared (distinct; 2 for the sign tests).
        reps: Repetitions per controller, >= 1 (paper: 5).
        object: Object carried (``rigid``, ``partial``, ``rope``; paper: partial).
        order: ``blocked`` (one block per controller, questionnaires after each) or
            ``interleaved`` (all trials mixed, questionnaires at the end).
        familiarisation: Offer a familiarisation run per controller before the trials.
        scale: Scale of the path (depth, side, band), in (0, 3]; < 1 for quick tests.
        path: Path geometry before scaling (paper: 0.3 m down-up, 1 m square, 0.1 m band).
        start_zone_m: Radius of the start zone [m]; None: a quarter of the scaled band.
        reach_m: Radius within which a corner counts as reached [m]; None: half the scaled
            band. Must be below half the shortest sub-movement.
        tilt_tolerance_m: The panel warns "tilted" when the D_AM vector is longer [m].
        max_trial_s: A trial still running after this long is aborted [s of sim time].
        tlx_weighting: Ask the 15 pairwise comparisons of the NASA-TLX too.
        record_rrd: Write one rerun ``.rrd`` per run (needs rerun).
        seed: Study seed, combined with the participant ID for the order.
    """

    controllers: tuple[str, ...] = ("aci", "admittance")
    reps: int = 5
    object: str = "partial"
    order: str = "blocked"
    familiarisation: bool = True
    scale: float = 1.0
    path: PathParams = dataclasses.field(default_factory=PathParams)
    start_zone_m: float | None = None
    reach_m: float | None = None
    tilt_tolerance_m: float = 0.05
    max_trial_s: float = 300.0
    tlx_weighting: bool = False
    record_rrd: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.controllers or len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers must be distinct and non-empty, got {self.controllers}")
        for c in self.controllers:
            if c not in CONTROLLER_NAMES:
                raise ValueError(
                    f"unknown controller {c!r}; valid controllers: {', '.join(CONTROLLER_NAMES)}"
                )
        if len(self.controllers) > 26:
            raise ValueError("at most 26 controllers (labels A-Z)")
        if not (isinstance(self.reps, int) and 1 <= self.reps <= 100):
            raise ValueError(f"reps must be an integer in [1, 100], got {self.reps!r}")
        if self.object not in PRESET_NAMES:
            raise ValueError(
                f"unknown object {self.object!r}; valid objects: {', '.join(PRESET_NAMES)}"
            )
        if self.order not in ORDERS:
            raise ValueError(f"unknown order {self.order!r}; valid orders: {', '.join(ORDERS)}")
        if not (math.isfinite(self.scale) and 0 < self.scale <= 3):
            raise ValueError(f"scale must be in (0, 3], got {self.scale}")
        path = self.scaled_path
        shortest = min(path.depth_m if path.depth_m > 0 else math.inf, path.side_m)
        if not (0 < self.reach <= shortest / 2):
            raise ValueError(
                f"reach_m must be in (0, {shortest / 2:.4g}] m (half the shortest sub-movement), "
                f"got {self.reach}"
            )
        if not (0 < self.start_zone < shortest):
            raise ValueError(
                f"start_zone_m must be in (0, {shortest:.4g}) m (the shortest sub-movement), "
                f"got {self.start_zone}"
            )
        if not (math.isfinite(self.tilt_tolerance_m) and self.tilt_tolerance_m > 0):
            raise ValueError(f"tilt_tolerance_m must be > 0 [m], got {self.tilt_tolerance_m}")
        if not (math.isfinite(self.max_trial_s) and self.max_trial_s > 0):
            raise ValueError(f"max_trial_s must be > 0 [s], got {self.max_trial_s}")

    @property
    def scaled_path(self) -> PathParams:
        """The path actually used (``path`` scaled by ``scale``)."""
        return self.path.scaled(self.scale)

    @property
    def reach(self) -> float:
        """Corner reach radius [m] (``reach_m`` or half the scaled band)."""
        return self.reach_m if self.reach_m is not None else self.scaled_path.band_m / 2

    @property
    def start_zone(self) -> float:
        """Start-zone radius [m] (``start_zone_m`` or a quarter of the scaled band)."""
        return self.start_zone_m if self.start_zone_m is not None else self.scaled_path.band_m / 4


_NAMES_RE = re.compile(
    "(?<![a-z])(" + "|".join(sorted(CONTROLLER_NAMES, key=len, reverse=True)) + ")(?![a-z])",
    re.IGNORECASE,
)  # whole words only: "facing" keeps its "aci"


def blind_text(text: str, labels: Mapping[str, str]) -> str:
    """``text`` with every controller name replaced by its blind label (``?`` if unknown)."""
    return _NAMES_RE.sub(lambda m: labels.get(m.group(0).lower(), "?"), text)


# ------------------------------------------------------------------------------ participants
def validate_participant_id(text: str) -> str:
    """The participant ID normalised (upper case), or ValueError with a message.

    Only anonymous IDs are accepted (:data:`ID_PATTERN`): never a name.
    """
    pid = str(text).strip().upper()
    if not re.fullmatch(ID_PATTERN, pid):
        shown = str(text).strip()[:40]
        raise ValueError(
            f"participant ID {shown!r} is not an anonymous ID: use P and 2-3 digits, e.g. P01 "
            "(never a name)"
        )
    return pid


@dataclasses.dataclass(frozen=True)
class ScheduledTrial:
    """One run of a participant's protocol."""

    phase: str
    """``trial`` or ``familiarisation``."""
    controller: str
    label: str
    """Blind label (``A``, ``B``, …)."""
    repetition: int
    """1-based repetition of this controller (within the phase)."""
    index: int
    """1-based position among the participant's trials (0 for familiarisation)."""


def _participant_rng(participant: str, seed: int) -> np.random.Generator:
    digest = hashlib.sha256(f"{int(seed)}:{participant}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def make_schedule(participant: str, params: StudyModeParams) -> tuple[ScheduledTrial, ...]:
    """The participant's trials in order (seeded by the ID and ``params.seed``).

    Labels ``A``, ``B``, … go to the controllers in the order of their first trial.
    """
    pid = validate_participant_id(participant)
    rng = _participant_rng(pid, params.seed)
    if params.order == "blocked":
        order = [params.controllers[i] for i in rng.permutation(len(params.controllers))]
        sequence = [c for c in order for _ in range(params.reps)]
    else:
        pool = [c for c in params.controllers for _ in range(params.reps)]
        sequence = [pool[i] for i in rng.permutation(len(pool))]
    labels: dict[str, str] = {}
    for c in sequence:
        labels.setdefault(c, chr(ord("A") + len(labels)))
    reps: dict[str, int] = {}
    out = []
    for i, c in enumerate(sequence, start=1):
        reps[c] = reps.get(c, 0) + 1
        out.append(ScheduledTrial("trial", c, labels[c], reps[c], i))
    return tuple(out)


# ------------------------------------------------------------------------------ questionnaires
class QuestionnaireError(ValueError):
    """Questionnaire input that cannot be accepted; the message names every problem."""


@dataclasses.dataclass(frozen=True)
class Questionnaire:
    """One participant's answers about one controller.

    Attributes:
        likert: Q1 … Q10, each 1 … 7.
        tlx: The six TLX ratings (order of :data:`TLX_SUBSCALES`), each 0 … 100.
        weights: Pairwise-comparison tallies per subscale (0 … 5, sum 15), or None.
    """

    likert: tuple[int, ...]
    tlx: tuple[int, ...]
    weights: tuple[int, ...] | None = None

    @property
    def tlx_raw(self) -> float:
        """Raw TLX: the mean of the six ratings (0 … 100)."""
        return float(np.mean(self.tlx))

    @property
    def tlx_weighted(self) -> float | None:
        """Weighted TLX ``Σ wᵢ rᵢ / 15``, or None without weights."""
        if self.weights is None:
            return None
        return float(sum(w * r for w, r in zip(self.weights, self.tlx, strict=True)) / 15.0)


def _as_int(value: object) -> int | None:
    """An answer as an integer: ints, integral floats, or text starting with an integer."""
    if value is None or isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return int(value) if math.isfinite(value) and value == int(value) else None
    m = re.match(r"\s*(-?\d+)(?:\s|$|[^\d.])", str(value) + " ")
    return int(m.group(1)) if m else None


def _blank(value: object) -> bool:
    return value is None or str(value).strip() in ("", "—", "-")


def parse_questionnaire(
    likert: Sequence[object],
    tlx: Sequence[object],
    pairs: Sequence[object] | None = None,
) -> Questionnaire:
    """Validate the answers (as the panel collects them) into a :class:`Questionnaire`.

    Args:
        likert: 10 answers: integers 1 … 7, or the panel's option text (``"5 somewhat agree"``);
            blank (None, ``""``, ``"—"``) means not answered.
        tlx: 6 ratings 0 … 100 in steps of :data:`TLX_STEP` (ints or text).
        pairs: None (no weighting) or 15 choices, one per :data:`TLX_PAIRS` entry: the chosen
            subscale's key or title, or its index.

    Raises:
        QuestionnaireError: Something is missing or off the scale; the message lists it all.
    """
    problems: list[str] = []
    missing: list[str] = []  # reported together: "not answered: Q2, Q5"
    n_q = len(LIKERT_STATEMENTS)
    if len(likert) != n_q:
        problems.append(f"expected {n_q} Likert answers, got {len(likert)}")
    scores: list[int] = []
    for i, value in enumerate(list(likert)[:n_q], start=1):
        if _blank(value):
            missing.append(f"Q{i}")
            continue
        v = _as_int(value)
        if v is None or not 1 <= v <= LIKERT_POINTS:
            problems.append(f"Q{i}: {value!r} is not on the {LIKERT_POINTS}-point scale (1-7)")
            continue
        scores.append(v)
    if len(tlx) != len(TLX_SUBSCALES):
        problems.append(f"expected {len(TLX_SUBSCALES)} NASA-TLX ratings, got {len(tlx)}")
    ratings: list[int] = []
    unrated: list[str] = []
    for (_, title, _), value in zip(TLX_SUBSCALES, list(tlx), strict=False):
        if _blank(value):
            unrated.append(title)
            continue
        v = _as_int(value)
        if v is None or not 0 <= v <= 100 or v % TLX_STEP:
            problems.append(f"TLX {title}: {value!r} is not a rating 0-100 in steps of {TLX_STEP}")
            continue
        ratings.append(v)
    weights: tuple[int, ...] | None = None
    if pairs is not None:
        if len(pairs) != len(TLX_PAIRS):
            problems.append(f"expected {len(TLX_PAIRS)} TLX pair choices, got {len(pairs)}")
        tally = [0] * len(TLX_SUBSCALES)
        unchosen: list[str] = []
        for n, ((a, b), value) in enumerate(zip(TLX_PAIRS, list(pairs), strict=False), start=1):
            names = f"{TLX_SUBSCALES[a][1]} vs {TLX_SUBSCALES[b][1]}"
            if _blank(value):
                unchosen.append(str(n))
                continue
            chosen = _pair_choice(value, a, b)
            if chosen is None:
                problems.append(f"TLX pair {n} ({names}): {value!r} is neither of the two")
                continue
            tally[chosen] += 1
        weights = tuple(tally)
        if unchosen:
            problems.insert(0, f"TLX pairs not chosen: {', '.join(unchosen)}")
    if unrated:
        problems.insert(0, f"TLX not rated: {', '.join(unrated)}")
    if missing:
        problems.insert(0, f"not answered: {', '.join(missing)}")
    if problems:
        raise QuestionnaireError("; ".join(problems))
    return Questionnaire(likert=tuple(scores), tlx=tuple(ratings), weights=weights)


def _pair_choice(value: object, a: int, b: int) -> int | None:
    if isinstance(value, int) and not isinstance(value, bool):
        return value if value in (a, b) else None
    text = str(value).strip().lower()
    for k in (a, b):
        key, title, _ = TLX_SUBSCALES[k]
        if text in (key, title.lower()):
            return k
    return None


# ------------------------------------------------------------------------------ files
class StudyFileError(RuntimeError):
    """A study file that cannot be used (other columns, unwritable); the message says why."""


def _crc(fields: Sequence[str]) -> str:
    return f"{zlib.crc32(chr(31).join(fields).encode('utf-8')):08x}"


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        return "nan" if not math.isfinite(value) else f"{value:.10g}"
    return str(value)


def append_row(path: Path, columns: Sequence[str], row: Mapping[str, object]) -> None:
    """Append one row (header first if the file is new), flushed and fsync-ed.

    The last column must be ``crc``: it is computed here. A torn last line (no newline) is
    terminated first, so it stays one unreadable line instead of corrupting this one.

    Raises:
        StudyFileError: The file has other columns, or cannot be written.
    """
    fields = [_cell(row.get(c, "")) for c in columns[:-1]]
    fields.append(_crc(fields))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    try:
        size = path.stat().st_size if path.exists() else 0
        prefix = ""
        if size == 0:
            writer.writerow(columns)
        else:
            _check_header(path, columns)
            with path.open("rb") as f:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    prefix = "\n"
        writer.writerow(fields)
        data = (prefix + buf.getvalue()).encode("utf-8")
        with path.open("ab") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except OSError as error:
        raise StudyFileError(f"cannot write {str(path)!r}: {error.strerror or error}") from error


def _check_header(path: Path, columns: Sequence[str]) -> None:
    with path.open(newline="", encoding="utf-8") as f:
        header = next(csv.reader(f), None)
    if header != list(columns):
        raise StudyFileError(
            f"{str(path)!r} has other columns than this version writes; use a new study "
            "directory (or move the old files away)"
        )


def read_rows(path: Path, columns: Sequence[str]) -> tuple[list[dict[str, str]], int]:
    """The intact rows of an append-only study file.

    Returns:
        ``(rows, skipped)``: rows as ``{column: text}`` (without ``crc``), and the number of
        lines skipped (torn by a crash: wrong field count or CRC). A missing file is empty.

    Raises:
        StudyFileError: The file has other columns.
    """
    if not path.exists() or path.stat().st_size == 0:
        return [], 0
    _check_header(path, columns)
    rows, skipped = [], 0
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        next(reader, None)
        for fields in reader:
            if not fields:
                continue
            if len(fields) != len(columns) or _crc(fields[:-1]) != fields[-1]:
                skipped += 1
                continue
            rows.append(dict(zip(columns[:-1], fields[:-1], strict=True)))
    return rows, skipped


def _utc_now() -> str:
    return datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


# ------------------------------------------------------------------------------ progress
class PathProgress:
    """Where a hand is along the path (see the module docstring).

    Args:
        waypoints: Corner points [m], Shape (7, 3) (:func:`experiment.trial.path_waypoints`).
        reach_m: A corner is reached within this distance [m].
        start_zone_m: The hand has started once farther than this from the start [m].
    """

    def __init__(self, waypoints: np.ndarray, reach_m: float, start_zone_m: float) -> None:
        pts = np.asarray(waypoints, dtype=float)
        if pts.shape != (len(MOVEMENT_NAMES) + 1, 3):
            raise ValueError(f"waypoints must be Shape (7, 3), got {pts.shape}")
        self.waypoints = pts
        self.reach_m = float(reach_m)
        self.start_zone_m = float(start_zone_m)
        seg = np.diff(pts, axis=0)
        self._len = np.linalg.norm(seg, axis=1)
        self._dir = seg / np.where(self._len > 0, self._len, 1.0)[:, None]
        self._cum = np.concatenate([[0.0], np.cumsum(self._len)])
        self.total_m = float(self._cum[-1])
        self.armed = False
        """Whether the hand has been inside the start zone (a run starts only from there)."""
        self.started = False
        self.index = 0
        """Sub-movement under way (0 … 5, :data:`cocarry.app.experiment.trial.MOVEMENT_NAMES`)."""
        self.at_corner = False
        """Whether the hand is within reach of the corner that ends movement :attr:`index`."""
        self.done = False
        self._p = pts[0].copy()

    def update(self, p: np.ndarray) -> int:
        """Take the hand position [m], Shape (3,); returns the row's interval (0 before start).

        Call once per step in order; :attr:`started` and :attr:`done` tell where it stands.
        """
        self._p = np.asarray(p, dtype=float)
        if self.done:
            return 0
        if not self.started:
            if float(np.linalg.norm(self._p - self.waypoints[0])) <= self.start_zone_m:
                self.armed = True
                return 0
            if not self.armed:  # still away from the start (e.g. dragged during the reset)
                return 0
            self.started = True
        corner = self.waypoints[self.index + 1]
        near = float(np.linalg.norm(self._p - corner)) <= self.reach_m
        if not self.at_corner and near:
            self.at_corner = True
            if self.index == len(MOVEMENT_NAMES) - 1:
                self.done = True
                return MOVEMENT_INTERVAL[self.index]
        elif self.at_corner and not near:
            self.index += 1
            self.at_corner = False
        return MOVEMENT_INTERVAL[self.index]

    @property
    def fraction(self) -> float:
        """Progress along the path, 0 … 1."""
        if self.done:
            return 1.0
        if not self.started:
            return 0.0
        i = self.index
        if self.at_corner:
            return float(self._cum[i + 1] / self.total_m)
        along = float(np.dot(self._p - self.waypoints[i], self._dir[i]))
        along = min(max(along, 0.0), float(self._len[i]))
        return float((self._cum[i] + along) / self.total_m)

    @property
    def interval(self) -> int:
        """Interval (1-5) of the sub-movement under way; 0 before the start."""
        return MOVEMENT_INTERVAL[self.index] if self.started else 0

    @property
    def next_corner(self) -> np.ndarray:
        """The corner the hand heads for [m], Shape (3,)."""
        if not self.started:
            return self.waypoints[0].copy()
        i = min(self.index + (1 if not self.at_corner else 2), len(self.waypoints) - 1)
        return self.waypoints[i].copy()


# ------------------------------------------------------------------------------ the view
@dataclasses.dataclass(frozen=True)
class StudyView:
    """What the panel shows (never a controller name: blind labels only)."""

    state: str
    participant: str | None
    label: str | None
    """Blind label of the controller of the current run / questionnaire."""
    phase: str | None
    """``familiarisation`` or ``trial`` while a run is under way."""
    trial_number: int
    """1-based index of the current trial in the schedule (0: none)."""
    n_trials: int
    trials_done: int
    repetition: int
    progress: float
    """Progress along the path, 0 … 1."""
    movement: str | None
    interval: int
    interval_title: str
    tilt_m: float
    """Length of the D_AM vector now [m] (NaN outside a trial)."""
    tilted: bool
    elapsed_s: float
    """Time since the trial started [s of sim time]."""
    message: str
    """Markdown: what to do now."""
    error: str
    """The last refused input ('' if none)."""
    waypoints: tuple[tuple[float, float, float], ...]
    """Corners of the path in gizmo coordinates [m] (empty before the first arming)."""
    segment: int
    """Sub-movement under way (0 … 5), -1 outside a run."""
    next_corner: tuple[float, float, float] | None
    start_zone_m: float
    tlx_weighting: bool


# ------------------------------------------------------------------------------ the machine
class SessionLike(Protocol):
    """What the study needs from a session (an :class:`cocarry.app.core.session.Session`)."""

    control_dt_s: float
    log: StepLog

    @property
    def model(self) -> Any: ...

    def submit(self, command: cmd.Command) -> None: ...

    def latest(self) -> Snapshot: ...


_C = COLUMN
_HAND = slice(_C["hand_x"], _C["hand_z"] + 1)
_MR = slice(_C["marker_robot_x"], _C["marker_robot_z"] + 1)
_MH = slice(_C["marker_human_x"], _C["marker_human_z"] + 1)
_VH = slice(_C["v_h_x"], _C["v_h_z"] + 1)


class _Recorder:
    """One rerun recording per run, driven from :meth:`StudyMode.poll` (on sim time).

    Each run gets a fresh :class:`telemetry.stream.Telemetry` (it starts reading the step log
    where the log is now, so a file holds its run only) that is closed with the file.
    """

    def __init__(self, session: SessionLike, track: np.ndarray) -> None:
        self.session = session
        self.track = track
        self.telemetry: Any = None
        self.error = ""

    def start(self, path: Path) -> Path | None:
        self.stop()
        try:
            from ..telemetry.stream import Telemetry, TelemetryParams

            self.telemetry = Telemetry(
                self.session, TelemetryParams(live="off"), track_points=self.track
            )
            return self.telemetry.start_recording(path=path)
        except Exception as error:  # rerun missing, disk full: the study goes on without
            _LOG.warning("study: no recording %s: %s", path, error)
            self.error = f"no recording for this run ({type(error).__name__}; see the log)"
            self.stop()
            return None

    def pump(self, t_s: float) -> None:
        if self.telemetry is not None and self.telemetry.recording:
            self.telemetry.capture()
            self.telemetry.send(t_s)

    def stop(self) -> None:
        telemetry, self.telemetry = self.telemetry, None
        if telemetry is not None:
            try:
                telemetry.close()
            except Exception as error:
                _LOG.warning("study: recording not closed cleanly: %s", error)
                self.error = "the last recording was not closed cleanly (see the log)"

    def close(self) -> None:
        self.stop()


class StudyMode:
    """The study protocol over a session (see the module docstring).

    Args:
        session: The running session (any thread steps it; this reads snapshots and rows).
        directory: Where the files go (created).
        params: Protocol parameters.

    Call :meth:`poll` regularly (the panel's thread does, ~20 Hz; scripted runs after every few
    steps): it follows the hand, starts and ends trials and writes the rows. Every public
    method is thread-safe (one lock).
    """

    def __init__(
        self,
        session: SessionLike,
        directory: str | os.PathLike[str],
        params: StudyModeParams | None = None,
    ) -> None:
        self.session = session
        self.directory = Path(directory)
        self.params = StudyModeParams() if params is None else params
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise StudyFileError(
                f"cannot create the study directory {str(self.directory)!r}: {error}"
            ) from error
        self.trials_path = self.directory / "trials.csv"
        self.questionnaires_path = self.directory / "questionnaires.csv"
        read_rows(self.trials_path, TRIAL_COLUMNS)  # refuse a directory of another version now
        read_rows(self.questionnaires_path, QUESTIONNAIRE_COLUMNS)
        self._lock = threading.RLock()
        self.state = "idle"
        self.participant: str | None = None
        self.schedule: tuple[ScheduledTrial, ...] = ()
        self.labels: dict[str, str] = {}
        self.current: ScheduledTrial | None = None
        self.questionnaire_controller: str | None = None
        self.error = ""
        self.info = ""
        self._recorder: _Recorder | None = None
        self._rrd: Path | None = None
        self._waypoints = np.zeros((0, 3))
        self._progress: PathProgress | None = None
        self._offset = np.zeros(3)
        self._rest_offset: np.ndarray | None = None
        self._resets0 = 0
        self._seq = 0
        self._pre_row: np.ndarray | None = None
        self._rows: list[np.ndarray] = []
        self._labels: list[int] = []
        self._t_start = math.nan
        self._t_last = math.nan
        self._start_markers = np.zeros(3)
        self._tilt = math.nan
        self._stops = 0
        self._last_safety = 0.0
        self._rows_cache: list[dict[str, str]] | None = None
        self.on_row: Callable[[str, dict[str, Any]], None] | None = None
        """Called with (``"trial"`` or ``"questionnaire"``, row) after each row is written."""

    @property
    def progress(self) -> PathProgress | None:
        """The path progress of the run being armed or under way (None otherwise)."""
        return self._progress

    @property
    def gizmo_offset_m(self) -> np.ndarray:
        """Rest offset of the hand target from the hand [m], Shape (3,): hand + offset is the
        hand in gizmo coordinates (what :class:`PathProgress` is fed)."""
        return self._offset.copy()

    # ------------------------------------------------------------------ participants
    def begin(self, participant_id: str) -> None:
        """Start (or resume) a participant; ValueError for an ID that is not anonymous."""
        with self._lock:
            if self.state not in ("idle", "finished"):
                raise ValueError(
                    f"participant {self.participant} is still in the study: end that session first"
                )
            pid = validate_participant_id(participant_id)
            self._rows_cache = None  # another process may have written meanwhile
            self.participant = pid
            self.schedule = make_schedule(pid, self.params)
            self.labels = {}
            for st in self.schedule:
                self.labels.setdefault(st.controller, st.label)
            done = len(self._done_trials())
            self.info = (
                f"resuming {pid}: {done} of {len(self.schedule)} trials done"
                if done or self._phase_rows("familiarisation")
                else ""
            )
            self.error = ""
            self.state = "rules"

    def accept_rules(self) -> None:
        """The participant has read the rules: go to the first pending run."""
        with self._lock:
            self._expect("rules")
            self._advance()

    def end_participant(self) -> None:
        """Leave the current participant (a run in progress is dropped, nothing written)."""
        with self._lock:
            self._stop_recording()
            self.state = "idle"
            self.participant = None
            self.schedule = ()
            self.current = None
            self.questionnaire_controller = None
            self._progress = None
            self.error = self.info = ""

    def next(self) -> None:
        """After a run: go on (after familiarisation: on to the next pending step)."""
        with self._lock:
            self._expect("after_trial", "after_familiarisation")
            self._advance()

    def again(self) -> None:
        """After a familiarisation run: another one with the same controller."""
        with self._lock:
            self._expect("after_familiarisation")
            assert self.current is not None
            st = self.current
            self._arm(dataclasses.replace(st, repetition=st.repetition + 1))

    def abort_trial(self, note: str = "aborted by the experimenter") -> None:
        """Abort the run under way (a started trial is written with ``valid = 0``); redo it."""
        with self._lock:
            self._expect("arming", "ready", "running")
            assert self.current is not None
            if self.state == "running":
                self._write_trial(None, note)
            self._stop_recording()
            self._arm(self.current)

    def submit_questionnaire(
        self,
        likert: Sequence[object],
        tlx: Sequence[object],
        pairs: Sequence[object] | None = None,
    ) -> Questionnaire:
        """Validate and store the questionnaire of the current controller, then go on.

        Raises:
            QuestionnaireError: Invalid input (nothing is stored; the message says what).
            ValueError: No questionnaire is due.
        """
        with self._lock:
            self._expect("questionnaire")
            if self.params.tlx_weighting and pairs is None:
                self.error = "the 15 NASA-TLX pair choices are missing"
                raise QuestionnaireError(self.error)
            try:
                q = parse_questionnaire(likert, tlx, pairs if self.params.tlx_weighting else None)
            except QuestionnaireError as error:
                self.error = str(error)
                raise
            c = self.questionnaire_controller
            assert c is not None and self.participant is not None
            row: dict[str, Any] = {
                "participant": self.participant,
                "label": self.labels[c],
                "controller": c,
                "tlx_raw": q.tlx_raw,
                "tlx_weighted": q.tlx_weighted,
                "written_utc": _utc_now(),
            }
            row.update({f"q{i}": v for i, v in enumerate(q.likert, start=1)})
            row.update({f"tlx_{k}": v for k, v in zip(_TLX_KEYS, q.tlx, strict=True)})
            if q.weights is not None:
                row.update({f"w_{k}": v for k, v in zip(_TLX_KEYS, q.weights, strict=True)})
            append_row(self.questionnaires_path, QUESTIONNAIRE_COLUMNS, row)
            if self.on_row is not None:
                self.on_row("questionnaire", row)
            self.error = ""
            self._advance()
            return q

    # ------------------------------------------------------------------ bookkeeping
    def _expect(self, *states: str) -> None:
        if self.state not in states:
            raise ValueError(
                f"not possible now (state {self.state!r}; needs {' or '.join(states)})"
            )

    def _trial_rows(self) -> list[dict[str, str]]:
        if self._rows_cache is None:
            self._rows_cache, _ = read_rows(self.trials_path, TRIAL_COLUMNS)
        return self._rows_cache

    def _phase_rows(self, phase: str) -> list[dict[str, str]]:
        return [
            r
            for r in self._trial_rows()
            if r["participant"] == self.participant and r["phase"] == phase
        ]

    def _done_trials(self) -> set[tuple[str, int]]:
        return {
            (r["controller"], int(r["repetition"]))
            for r in self._phase_rows("trial")
            if r["valid"] == "1"
        }

    def _done_questionnaires(self) -> set[str]:
        rows, _ = read_rows(self.questionnaires_path, QUESTIONNAIRE_COLUMNS)
        return {r["controller"] for r in rows if r["participant"] == self.participant}

    def _plan(self) -> list[tuple[str, Any]]:
        """Every step of the participant's protocol, in order."""
        order = list(self.labels)  # controllers by label A, B, ...
        plan: list[tuple[str, Any]] = []
        if self.params.familiarisation:
            for c in order:
                plan.append(
                    ("familiarisation", ScheduledTrial("familiarisation", c, self.labels[c], 1, 0))
                )
        if self.params.order == "blocked":
            for c in order:
                plan += [("trial", st) for st in self.schedule if st.controller == c]
                plan.append(("questionnaire", c))
        else:
            plan += [("trial", st) for st in self.schedule]
            plan += [("questionnaire", c) for c in order]
        return plan

    def _advance(self) -> None:
        done_trials = self._done_trials()
        fam_rows = self._phase_rows("familiarisation")
        fam_done = {r["controller"] for r in fam_rows if r["valid"] == "1"}
        if self._phase_rows("trial"):
            fam_done |= set(self.labels)  # trials have begun: no familiarisation on resume
        q_done = self._done_questionnaires()
        for kind, item in self._plan():
            if kind == "familiarisation" and item.controller not in fam_done:
                n = sum(1 for r in fam_rows if r["controller"] == item.controller)
                self._arm(dataclasses.replace(item, repetition=n + 1))
                return
            if kind == "trial" and (item.controller, item.repetition) not in done_trials:
                self._arm(item)
                return
            if kind == "questionnaire" and item not in q_done:
                self.state = "questionnaire"
                self.questionnaire_controller = item
                self.current = None
                self._progress = None
                return
        self.state = "finished"
        self.current = None
        self.questionnaire_controller = None
        self._progress = None

    def _arm(self, st: ScheduledTrial) -> None:
        """Reset the robot and object home with the run's controller; wait for the reset."""
        snap = self.session.latest()
        self._resets0 = snap.resets
        self.session.submit(cmd.SetController(st.controller))
        if snap.object_name != self.params.object:
            self.session.submit(cmd.SetObject(self.params.object))
        self.session.submit(cmd.Reset())
        self.current = st
        self.questionnaire_controller = None
        self._progress = None
        self._rows, self._labels = [], []
        self._pre_row = None
        self._tilt = math.nan
        self.state = "arming"

    def _on_armed(self, snap: Snapshot) -> None:
        p = self.params
        target = np.asarray(snap.p_world_target, dtype=float)
        world = getattr(self.session, "world", None)
        home = getattr(world, "human_target_home", None)
        home = target if home is None else np.asarray(home, dtype=float)
        if float(np.linalg.norm(target - home)) < 1e-6 or self._rest_offset is None:
            # The hand at rest under its target: its sag (the weight it holds) is the offset.
            self._rest_offset = target - np.asarray(snap.p_world_hand, dtype=float)
        # else someone dragged between the reset and this poll: keep the last rest offset
        self._offset = self._rest_offset.copy()
        self._waypoints = path_waypoints(home, p.scaled_path)
        self._progress = PathProgress(self._waypoints, p.reach, p.start_zone)
        self._resets0 = snap.resets
        self._seq = self.session.log.count
        self._stops, self._last_safety = 0, 0.0
        self.state = "ready"
        if p.record_rrd:
            self._start_recording()

    def _rrd_name(self, st: ScheduledTrial) -> Path:
        assert self.participant is not None
        tag = "t" if st.phase == "trial" else "fam"
        n = st.index if st.phase == "trial" else st.repetition
        base = f"{self.participant}_{tag}{n:02d}_{st.controller}_r{st.repetition}"
        folder = self.directory / "rrd"
        path, k = folder / f"{base}.rrd", 1
        while path.exists():  # a run redone after a crash or an abort: keep the old file
            path, k = folder / f"{base}_{k}.rrd", k + 1
        return path

    def _start_recording(self) -> None:
        assert self.current is not None
        if self._recorder is None:
            self._recorder = _Recorder(self.session, self._waypoints)
        self._rrd = self._recorder.start(self._rrd_name(self.current))
        if self._rrd is None:
            self.info = self._recorder.error

    def _stop_recording(self) -> None:
        if self._recorder is not None and self._rrd is not None:
            self._recorder.stop()
        self._rrd = None

    def close(self) -> None:
        """Close the recording (the run in progress is not written)."""
        with self._lock:
            self._stop_recording()
            if self._recorder is not None:
                self._recorder.close()
                self._recorder = None

    # ------------------------------------------------------------------ following the hand
    def poll(self) -> None:
        """Follow the session: arm, start, label and finish runs (any thread)."""
        with self._lock:
            if self.state not in ("arming", "ready", "running"):
                return
            snap = self.session.latest()
            if self.state == "arming":
                if snap.resets > self._resets0:
                    self._on_armed(snap)
                return
            if snap.resets != self._resets0:
                assert self.current is not None
                self.abort_trial("the session reset (physics fault or reset)")
                return
            rows, self._seq = self.session.log.since(self._seq)
            if self._recorder is not None and self._rrd is not None:
                self._recorder.pump(snap.t_s)
            if len(rows):
                self._take(rows)

    def _take(self, rows: np.ndarray) -> None:
        prog = self._progress
        assert prog is not None and self.current is not None
        for row in rows:
            p = row[_HAND] + self._offset
            label = prog.update(p)
            if self.state == "ready":
                if not prog.started:
                    self._pre_row = row
                    continue
                self.state = "running"
                pre = self._pre_row if self._pre_row is not None else row
                self._rows, self._labels = [pre], [0]
                self._t_start = float(pre[_C["t"]])
                self._start_markers = pre[_MR] - pre[_MH]
            self._rows.append(row)
            self._labels.append(label)
            self._t_last = float(row[_C["t"]])
            safety = float(row[_C["safety"]])
            if safety >= 2.0 > self._last_safety:
                self._stops += 1
            self._last_safety = safety
            if prog.done:
                self._finish()
                return
            if self._t_last - self._t_start > self.params.max_trial_s:
                self.abort_trial(f"not finished within {self.params.max_trial_s:g} s")
                return
        if self._rows:
            last = self._rows[-1]
            self._tilt = float(np.linalg.norm(last[_MR] - last[_MH] - self._start_markers))

    def _finish(self) -> None:
        st = self.current
        assert st is not None
        self._write_trial(np.stack(self._rows), "")
        self._stop_recording()
        self.state = "after_familiarisation" if st.phase == "familiarisation" else "after_trial"
        self._progress = self._progress  # keep the last view (done)

    def _write_trial(self, rows: np.ndarray | None, note: str) -> None:
        st = self.current
        assert st is not None and self.participant is not None
        row: dict[str, Any] = {
            "participant": self.participant,
            "phase": st.phase,
            "trial_index": st.index,
            "label": st.label,
            "controller": st.controller,
            "repetition": st.repetition,
            "object": self.params.object,
            "valid": 0,
            "note": note,
            "protective_stops": self._stops,
            "path_scale": self.params.scale,
            "rrd": str(self._rrd.relative_to(self.directory)) if self._rrd is not None else "",
            "written_utc": _utc_now(),
        }
        row.update({key: math.nan for key in _METRIC_COLUMNS})
        if rows is not None:
            lab = np.asarray(self._labels)
            m = trial_metrics(
                rows[:, _C["t"]],
                lab,
                rows[:, _C["alpha"]],
                rows[:, _C["f_x"] : _C["f_z"] + 1],
                rows[:, _C["human_f_x"] : _C["human_f_z"] + 1],
                rows[:, _MR],
                rows[:, _MH],
                self.session.control_dt_s,
            )
            moving = np.linalg.norm(rows[:, _VH], axis=1) > 0.05
            row.update(
                valid=1,
                completion_time_s=m["completion_time_s"],
                alignment_m=m["alignment_m"],
                effort_proxy_n=m["effort_proxy_n"],
            )
            for k, (name, iv) in enumerate(zip(INTERVAL_NAMES, m["intervals"], strict=True), 1):
                row[f"alpha_{name}"] = iv["alpha_mean"]
                row[f"force_{name}_n"] = iv["force_mean_n"]
                row[f"duration_{name}_s"] = iv["t_end_s"] - iv["t_start_s"]
                sel = (lab == k) & moving
                row[f"alpha_moving_{name}"] = (
                    float(rows[sel, _C["alpha"]].mean()) if sel.any() else math.nan
                )
        self._rows_cache = None
        append_row(self.trials_path, TRIAL_COLUMNS, row)
        if self.on_row is not None:
            self.on_row("trial", row)

    # ------------------------------------------------------------------ what the panel shows
    def view(self) -> StudyView:
        """The current state for the panel (blind: labels only)."""
        with self._lock:
            st = self.current
            prog = self._progress
            running = self.state == "running"
            interval = prog.interval if prog is not None else 0
            label = (
                st.label
                if st is not None
                else (self.labels.get(self.questionnaire_controller or "", None))
            )
            done = len(self._done_trials()) if self.participant else 0
            elapsed = self._t_last - self._t_start if running else 0.0
            tilted = (
                running
                and math.isfinite(self._tilt)
                and (self._tilt > self.params.tilt_tolerance_m)
            )
            return StudyView(
                state=self.state,
                participant=self.participant,
                label=label,
                phase=st.phase if st is not None else None,
                trial_number=st.index if st is not None else 0,
                n_trials=len(self.schedule),
                trials_done=done,
                repetition=st.repetition if st is not None else 0,
                progress=prog.fraction if prog is not None else 0.0,
                movement=MOVEMENT_NAMES[prog.index] if prog is not None and prog.started else None,
                interval=interval,
                interval_title=INTERVAL_TITLES[interval - 1] if interval else "",
                tilt_m=self._tilt if running else math.nan,
                tilted=bool(tilted),
                elapsed_s=float(elapsed) if math.isfinite(elapsed) else 0.0,
                message=self._message(st, label, done, interval, bool(tilted)),
                error=blind_text(self.error, self.labels),
                waypoints=tuple((float(a), float(b), float(c)) for a, b, c in self._waypoints),
                segment=prog.index if prog is not None and prog.started else -1,
                next_corner=(
                    tuple(float(v) for v in prog.next_corner)  # type: ignore[arg-type]
                    if prog is not None
                    else None
                ),
                start_zone_m=self.params.start_zone,
                tlx_weighting=self.params.tlx_weighting,
            )

    def _message(
        self, st: ScheduledTrial | None, label: str | None, done: int, interval: int, tilted: bool
    ) -> str:
        n = len(self.schedule)
        s = self.state
        what = ""
        if st is not None:
            what = (
                f"familiarisation with robot **{label}** (run {st.repetition})"
                if st.phase == "familiarisation"
                else f"trial **{st.index} of {n}** · robot **{label}**"
            )
        if s == "idle":
            text = "Enter the participant's anonymous ID (P01, P02, …; **never a name**)."
        elif s == "rules":
            text = f"Participant **{self.participant}**: read the rules, then press *Start*."
        elif s == "arming":
            text = f"{what}: the robot goes home…"
        elif s == "ready" and self._progress is not None and not self._progress.armed:
            text = f"{what}: bring the hand back to the start (the green ball)."
        elif s == "ready":
            text = f"{what}: **ready**. Move the hand along the track to start."
        elif s == "running":
            text = f"{what}: interval **{interval}** ({INTERVAL_TITLES[interval - 1]})."
            if tilted:
                text += "  \n⚠ The object is **tilted**: realign the robot before the next part."
        elif s == "after_familiarisation":
            text = (
                f"Familiarisation with robot **{label}** done. Another run, or *Continue* when "
                "you feel at ease."
            )
        elif s == "after_trial":
            text = f"Trial {st.index if st else '?'} of {n} done ({done} of {n} in all). "
            text += "Press *Next trial* when ready."
        elif s == "questionnaire":
            text = f"Questionnaire about robot **{label}**: answer every item, then *Submit*."
        else:
            text = f"Participant **{self.participant}** has finished. Thank you!"
        if self.info:
            text += f"  \n_{self.info}_"
        return blind_text(text, self.labels)


def attach_study(
    demo: Any, directory: str | os.PathLike[str], params: StudyModeParams | None = None
) -> Any:
    """Put the study panel on a running :class:`cocarry.app.web.demo.Demo`; returns the
    :class:`cocarry.app.study.panel.StudyPanel` (started; ``.close()`` detaches it)."""
    from .panel import attach_study as _attach

    return _attach(demo, directory, params)


# ------------------------------------------------------------------------------ the report
def _float(text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def _controllers_in(rows: Sequence[Mapping[str, str]]) -> list[str]:
    present = {r["controller"] for r in rows}
    return [c for c in CONTROLLER_NAMES if c in present] + sorted(present - set(CONTROLLER_NAMES))


def _questionnaire_summary(
    rows: Sequence[Mapping[str, str]], controllers: Sequence[str], participants: Sequence[str]
) -> dict[str, Any]:
    from ..experiment.batch import sign_test

    items = [f"q{i}" for i in range(1, len(LIKERT_STATEMENTS) + 1)]
    items += [f"tlx_{k}" for k in _TLX_KEYS] + ["tlx_raw", "tlx_weighted"]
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


def study_summary(directory: str | os.PathLike[str]) -> dict[str, Any]:
    """The summary of a study directory: :func:`experiment.batch.summarize` of the trials (each
    participant one subject, numbered in ID order; ``participants`` maps back), plus the
    questionnaires (mean, SE, sign test per item) and what was skipped.

    Raises:
        StudyFileError: No ``trials.csv`` or files of another version.
    """
    from ..experiment.batch import summarize

    folder = Path(directory)
    trials_path = folder / "trials.csv"
    if not trials_path.exists():
        raise StudyFileError(f"no trials.csv in {str(folder)!r}: is this a study directory?")
    all_rows, skipped = read_rows(trials_path, TRIAL_COLUMNS)
    rows = [r for r in all_rows if r["phase"] == "trial"]
    q_rows, q_skipped = read_rows(folder / "questionnaires.csv", QUESTIONNAIRE_COLUMNS)
    participants = sorted({r["participant"] for r in rows} | {r["participant"] for r in q_rows})
    index = {p: k for k, p in enumerate(participants, start=1)}
    controllers = _controllers_in(rows) or list(StudyModeParams().controllers)
    objects = sorted({r["object"] for r in rows}) or [StudyModeParams().object]
    converted = []
    for r in rows:
        c: dict[str, Any] = {
            "object": r["object"],
            "controller": r["controller"],
            "subject": index[r["participant"]],
            "rep": int(r["repetition"]),
            "valid": int(r["valid"] == "1"),
            "error": r["note"],
            "realignments": math.nan,  # a virtual human's counters; not observed in people
            "align_timeouts": math.nan,
        }
        for key in _METRIC_COLUMNS:
            c[key] = _float(r[key])
        converted.append(c)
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


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def _stars(p: float) -> str:
    if not math.isfinite(p):
        return ""
    return "***" if p < 0.001 else "**" if p < 0.01 else "*" if p < 0.05 else "n.s."


def _questionnaire_markdown(summary: dict[str, Any]) -> str:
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
        cells = []
        for c in ctrls:
            e = entry[c]
            if not math.isfinite(e["mean"]):
                cells.append("-")
            elif math.isfinite(e["se"]):
                cells.append(f"{e['mean']:.2f} ± {e['se']:.2f}")
            else:
                cells.append(f"{e['mean']:.2f}")
        st = entry.get("sign_test")
        p_text = (
            f"{st['p']:.2g} {_stars(st['p'])} ({st['n_lower']}/{st['n_lower'] + st['n_higher']})"
            if st
            else "-"
        )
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
        ("(b) NASA-TLX (0-100)", [f"tlx_{k}" for k in _TLX_KEYS] + ["tlx_raw"], (0, 118)),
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
                text = _stars(q[i]["sign_test"]["p"])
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

    def run(self) -> int:
        """Write the report and print the tables; exit status 0, 1 without a valid trial,
        2 when the directory is not a study directory."""
        from ..experiment.batch import summary_markdown, write_figures

        try:
            summary = study_summary(self.directory)
        except StudyFileError as error:
            print(f"cocarry study-report: {error}", file=sys.stderr)
            return 2
        out = Path(self.directory if self.out is None else self.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2) + "\n")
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
        (out / "summary.md").write_text(text)
        if summary["n_valid"]:
            write_figures(summary, out)
        _questionnaire_figure(summary, out)
        print(text)
        return 0 if summary["n_valid"] else 1


# ------------------------------------------------------------------------------ dry run
def _scripted_answers(
    rows: Sequence[Mapping[str, Any]], rng: np.random.Generator, weighting: bool
) -> tuple[list[int], list[int], list[int] | None]:
    """Questionnaire answers of a scripted participant, from its own block's measurements.

    Not opinions: ``good = 1 - D_AM / 8 cm`` (clipped to [0, 1]) sets every Likert item to
    ``round(1 + 6 good)`` ± 1 (seeded); TLX mental, performance and frustration are
    ``100 (1 - good)``, physical and effort the effort proxy over 15 N, temporal the completion
    time over 60 s (×100), each ± 5 and rounded to the 5-step scale.
    """
    d = float(np.nanmean([float(r["alignment_m"]) for r in rows])) if rows else 0.05
    e = float(np.nanmean([float(r["effort_proxy_n"]) for r in rows])) if rows else 7.5
    tc = float(np.nanmean([float(r["completion_time_s"]) for r in rows])) if rows else 30.0
    good = min(1.0, max(0.0, 1.0 - d / 0.08))
    likert = [
        int(min(7, max(1, round(1 + 6 * good) + int(rng.integers(-1, 2)))))
        for _ in LIKERT_STATEMENTS
    ]
    base = {
        "mental": 100 * (1 - good),
        "physical": 100 * e / 15,
        "temporal": 100 * tc / 60,
        "performance": 100 * (1 - good),
        "effort": 100 * e / 15,
        "frustration": 100 * (1 - good),
    }
    tlx = [
        int(min(100, max(0, TLX_STEP * round((base[k] + rng.normal(0, 5)) / TLX_STEP))))
        for k in _TLX_KEYS
    ]
    pairs = [a if tlx[a] >= tlx[b] else b for a, b in TLX_PAIRS] if weighting else None
    return likert, tlx, pairs


@dataclasses.dataclass(frozen=True)
class StudyDryRun:
    """Rehearse the whole protocol headless with scripted participants (no browser).

    Each participant is a virtual human of :mod:`app.experiment` (subject k for the k-th ID)
    that moves the hand target through the session API (:class:`~core.commands.SetHandTarget`,
    what the gizmo sends), realigns by the paper's rule, and answers the questionnaires from
    its own measurements (:func:`_scripted_answers`: **not** human opinions). Writes the same
    files as a real session, then the report.
    """

    directory: tyro.conf.Positional[Path]
    participants: tuple[str, ...] = ("P01", "P02")
    """Anonymous IDs of the scripted participants (the k-th is virtual subject k)."""
    study: StudyModeParams = dataclasses.field(default_factory=StudyModeParams)
    settle_s: float = 5.0
    """Session settling before each tare [s] (shorter for quick rehearsals)."""
    min_move_s: float = 0.8
    """Shortest sub-movement of the virtual humans [s]."""
    poll_every: int = 10
    """Control steps between two polls of the study (as the panel's ~20 Hz thread)."""

    def run(self) -> int:
        """Run every participant, then :class:`StudyReport`; returns its exit status."""
        from ..core.session import Session, SessionParams
        from ..experiment.trial import HumanBehaviour, VirtualHuman, make_subject
        from ..paper.path import paper_path

        session = Session(SessionParams(object=self.study.object, settle_s=self.settle_s))
        study = StudyMode(session, self.directory, self.study)
        behaviour = HumanBehaviour(min_move_s=self.min_move_s)
        dt = session.control_dt_s
        try:
            for k, pid in enumerate(self.participants, start=1):
                person = make_subject(k)
                study.begin(pid)
                study.accept_rules()
                guard = 0
                while study.state != "finished":
                    guard += 1
                    if guard > 10_000:
                        raise RuntimeError("the dry run does not progress")
                    if study.state == "questionnaire":
                        c = study.questionnaire_controller
                        rows, _ = read_rows(study.trials_path, TRIAL_COLUMNS)
                        mine = [
                            r for r in rows
                            if r["participant"] == pid and r["controller"] == c
                            and r["phase"] == "trial" and r["valid"] == "1"
                        ]  # fmt: skip
                        rng = _participant_rng(f"{pid}:{c}", self.study.seed + 1)
                        lik, tlx, pairs = _scripted_answers(mine, rng, self.study.tlx_weighting)
                        study.submit_questionnaire(lik, tlx, pairs)
                        continue
                    if study.state in ("after_trial", "after_familiarisation"):
                        study.next()
                        continue
                    # arming -> ready: step until the reset is through
                    while study.state == "arming":
                        session.step()
                        study.poll()
                    st = study.current
                    assert st is not None and study.state == "ready"
                    person_t = person.for_trial(st.repetition + (0 if st.phase == "trial" else 50))
                    start = session.world.human_target.copy()
                    human = VirtualHuman(paper_path(start, self.study.scaled_path), person_t,
                                         behaviour, dt)  # fmt: skip
                    row = session.log.since(session.log.count - 1)[0][-1]
                    human.start(session.data.time, row[_MR], row[_MH])
                    n_max = round((self.study.max_trial_s + 5.0) / dt)
                    hold = start
                    for n in range(n_max):
                        if study.state not in ("ready", "running"):
                            break
                        if not human.done:
                            hold = human.update(session.data.time)
                        else:  # the task is over for the human: home in on the last corner
                            hold = _chase(hold, study, session)
                        session.submit(cmd.SetHandTarget.of(hold))
                        session.step()
                        row = session.log.since(session.log.count - 1)[0][-1]
                        human.observe(row[_MR], row[_MH])
                        if n % self.poll_every == 0:
                            study.poll()
                    study.poll()
        finally:
            study.close()
        return StudyReport(self.directory).run()


def _chase(target: np.ndarray, study: StudyMode, session: Any) -> np.ndarray:
    """Nudge the target so the hand reaches the corner the study waits for (integral)."""
    prog = study.progress
    if prog is None:
        return target
    hand = session.world.human_hand_pos() + study.gizmo_offset_m
    return np.asarray(target) + 0.5 * session.control_dt_s * (prog.next_corner - hand)
