"""A participant's counterbalanced schedule and the ordered steps of their protocol.

The order is drawn from SHA-256 of ``"<seed>:<ID>"``, so entering the same ID again (a resumed
session) gets the same order back, and it differs between participants. Controllers get the
blind labels ``A``, ``B``, … in the order of their first trial.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping, Sequence

import numpy as np

from .protocol import StudyModeParams, validate_participant_id

__all__ = ["PlanStep", "ScheduledTrial", "make_schedule", "participant_rng", "protocol_plan"]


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


def participant_rng(participant: str, seed: int) -> np.random.Generator:
    """A generator seeded by SHA-256 of ``"<seed>:<participant>"`` (reproducible per ID)."""
    digest = hashlib.sha256(f"{int(seed)}:{participant}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def make_schedule(participant: str, params: StudyModeParams) -> tuple[ScheduledTrial, ...]:
    """The participant's trials in order (seeded by the ID and ``params.seed``).

    ``blocked``: one block per controller, the block order drawn per participant;
    ``interleaved``: every trial in a random order. Labels ``A``, ``B``, … go to the
    controllers in the order of their first trial.
    """
    pid = validate_participant_id(participant)
    rng = participant_rng(pid, params.seed)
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


PlanStep = tuple[str, ScheduledTrial | str]
"""``("familiarisation" | "trial", ScheduledTrial)`` or ``("questionnaire", controller)``."""


def protocol_plan(
    schedule: Sequence[ScheduledTrial], labels: Mapping[str, str], params: StudyModeParams
) -> list[PlanStep]:
    """Every step of a participant's protocol, in order.

    Familiarisation (one run per controller, by label) first if asked; then the trials, with
    each controller's questionnaire after its block (``blocked``) or all at the end.
    """
    order = list(labels)  # controllers by label A, B, ...
    plan: list[PlanStep] = []
    if params.familiarisation:
        for c in order:
            plan.append(("familiarisation", ScheduledTrial("familiarisation", c, labels[c], 1, 0)))
    if params.order == "blocked":
        for c in order:
            plan += [("trial", st) for st in schedule if st.controller == c]
            plan.append(("questionnaire", c))
    else:
        plan += [("trial", st) for st in schedule]
        plan += [("questionnaire", c) for c in order]
    return plan
