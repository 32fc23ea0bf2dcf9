"""The questionnaires after each controller: the paper's Likert items and the NASA-TLX.

The custom part Q1-Q10 (:data:`LIKERT_STATEMENTS`, sec. IV-D) is rated on a 7-point scale
(:data:`LIKERT_ANCHORS`); the NASA-TLX has six subscales rated 0-100 in steps of 5 (raw TLX =
their mean) and, optionally, the 15 pairwise comparisons that weight them (weighted TLX =
Σ wᵢ rᵢ / 15). :func:`parse_questionnaire` turns the panel's answers into a
:class:`Questionnaire` or refuses them with a message that names every problem.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from collections.abc import Sequence

import numpy as np

__all__ = [
    "LIKERT_ANCHORS",
    "LIKERT_POINTS",
    "LIKERT_STATEMENTS",
    "TLX_KEYS",
    "TLX_PAIRS",
    "TLX_STEP",
    "TLX_SUBSCALES",
    "Questionnaire",
    "QuestionnaireError",
    "parse_questionnaire",
]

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
TLX_KEYS: tuple[str, ...] = tuple(k for k, _, _ in TLX_SUBSCALES)
"""The subscales' keys (``mental`` … ``frustration``), as in the file's column names."""
TLX_STEP = 5
"""Ratings are 0, 5, …, 100 (21 gradations)."""
TLX_PAIRS: tuple[tuple[int, int], ...] = tuple(itertools.combinations(range(6), 2))
"""The 15 pairwise comparisons of the optional weighting step (indices into TLX_SUBSCALES)."""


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
    scores, missing = _parse_likert(likert, problems)
    ratings, unrated = _parse_tlx(tlx, problems)
    weights: tuple[int, ...] | None = None
    if pairs is not None:
        weights, unchosen = _parse_pairs(pairs, problems)
        if unchosen:
            problems.insert(0, f"TLX pairs not chosen: {', '.join(unchosen)}")
    # what is missing comes first, reported together: "not answered: Q2, Q5"
    if unrated:
        problems.insert(0, f"TLX not rated: {', '.join(unrated)}")
    if missing:
        problems.insert(0, f"not answered: {', '.join(missing)}")
    if problems:
        raise QuestionnaireError("; ".join(problems))
    return Questionnaire(likert=tuple(scores), tlx=tuple(ratings), weights=weights)


def _parse_likert(likert: Sequence[object], problems: list[str]) -> tuple[list[int], list[str]]:
    """The Likert scores and the items left blank; off-scale answers go to ``problems``."""
    n_q = len(LIKERT_STATEMENTS)
    if len(likert) != n_q:
        problems.append(f"expected {n_q} Likert answers, got {len(likert)}")
    scores: list[int] = []
    missing: list[str] = []
    for i, value in enumerate(list(likert)[:n_q], start=1):
        if _blank(value):
            missing.append(f"Q{i}")
            continue
        v = _as_int(value)
        if v is None or not 1 <= v <= LIKERT_POINTS:
            problems.append(f"Q{i}: {value!r} is not on the {LIKERT_POINTS}-point scale (1-7)")
            continue
        scores.append(v)
    return scores, missing


def _parse_tlx(tlx: Sequence[object], problems: list[str]) -> tuple[list[int], list[str]]:
    """The TLX ratings and the subscales left blank; off-scale ratings go to ``problems``."""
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
    return ratings, unrated


def _parse_pairs(pairs: Sequence[object], problems: list[str]) -> tuple[tuple[int, ...], list[str]]:
    """The tally of the pairwise choices per subscale and the pairs left blank (1-based)."""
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
    return tuple(tally), unchosen


def _pair_choice(value: object, a: int, b: int) -> int | None:
    """The subscale index ``value`` names (index, key or title), if it is ``a`` or ``b``."""
    if isinstance(value, int) and not isinstance(value, bool):
        return value if value in (a, b) else None
    text = str(value).strip().lower()
    for k in (a, b):
        key, title, _ = TLX_SUBSCALES[k]
        if text in (key, title.lower()):
            return k
    return None
