"""What the study panel shows: :class:`StudyView` and the line that tells what to do now.

The view is blind by construction: it holds the controller's label (``A``, ``B``, …), never its
name, and every text in it passes :func:`~cocarry.app.study.protocol.blind_text`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from .protocol import INTERVAL_TITLES, blind_text

__all__ = ["StudyView", "status_message"]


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


def status_message(
    v: StudyView, away_from_start: bool, info: str, labels: Mapping[str, str]
) -> str:
    """Markdown for the panel: what the participant or experimenter does next (blind).

    Args:
        v: The view (its ``message`` is ignored).
        away_from_start: A run waits for the hand, which has not been at the start yet.
        info: A note to append in italics ('' for none).
        labels: ``{controller: label}``; any controller name left in the text becomes its label.
    """
    text = _state_text(v, away_from_start)
    if info:
        text += f"  \n_{info}_"
    return blind_text(text, labels)


def _run_text(v: StudyView) -> str:
    """The run under way: ``trial **3 of 10** · robot **A**`` or the familiarisation run."""
    if v.phase is None:
        return ""
    if v.phase == "familiarisation":
        return f"familiarisation with robot **{v.label}** (run {v.repetition})"
    return f"trial **{v.trial_number} of {v.n_trials}** · robot **{v.label}**"


def _state_text(v: StudyView, away_from_start: bool) -> str:
    s, what, n = v.state, _run_text(v), v.n_trials
    if s == "idle":
        return "Enter the participant's anonymous ID (P01, P02, …; **never a name**)."
    if s == "rules":
        return f"Participant **{v.participant}**: read the rules, then press *Start*."
    if s == "arming":
        return f"{what}: the robot goes home…"
    if s == "ready" and away_from_start:
        return f"{what}: bring the hand back to the start (the green ball)."
    if s == "ready":
        return f"{what}: **ready**. Move the hand along the track to start."
    if s == "running":
        text = f"{what}: interval **{v.interval}** ({INTERVAL_TITLES[v.interval - 1]})."
        if v.tilted:
            text += "  \n⚠ The object is **tilted**: realign the robot before the next part."
        return text
    if s == "after_familiarisation":
        return (
            f"Familiarisation with robot **{v.label}** done. Another run, or *Continue* when "
            "you feel at ease."
        )
    if s == "after_trial":
        number = v.trial_number if v.phase is not None else "?"
        return (
            f"Trial {number} of {n} done ({v.trials_done} of {n} in all). "
            "Press *Next trial* when ready."
        )
    if s == "questionnaire":
        return f"Questionnaire about robot **{v.label}**: answer every item, then *Submit*."
    return f"Participant **{v.participant}** has finished. Thank you!"
