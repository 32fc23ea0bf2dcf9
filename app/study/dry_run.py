"""A headless rehearsal of the whole study with scripted participants (no browser).

Each participant is a virtual human of the experiment layer (subject k for the k-th ID) that
moves the hand target through the session API (what the gizmo sends), realigns by the paper's
rule and answers the questionnaires from its own measurements: **not** human opinions. It
writes the same files as a real session, then the report.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import tyro

from ..core import commands as cmd
from ..core.params import SessionParams
from ..core.session import Session
from ..core.steplog import COLUMN
from ..experiment.subjects import SubjectParams, make_subject
from ..experiment.virtual_human import HumanBehaviour, VirtualHuman
from ..paper.path import paper_path
from .mode import StudyMode
from .protocol import StudyModeParams
from .questionnaire import LIKERT_STATEMENTS, TLX_KEYS, TLX_PAIRS, TLX_STEP
from .report_command import StudyReport
from .rows import STUDY_TRIAL_COLUMNS, read_rows
from .schedule import ScheduledTrial, participant_rng

__all__ = ["StudyDryRun"]

_MR = slice(COLUMN["marker_robot_x"], COLUMN["marker_robot_z"] + 1)
_MH = slice(COLUMN["marker_human_x"], COLUMN["marker_human_z"] + 1)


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
        for k in TLX_KEYS
    ]
    pairs = [a if tlx[a] >= tlx[b] else b for a, b in TLX_PAIRS] if weighting else None
    return likert, tlx, pairs


@dataclasses.dataclass(frozen=True)
class StudyDryRun:
    """Rehearse the whole protocol headless with scripted participants (no browser).

    Each participant is a virtual human (subject k for the k-th ID) that moves the hand target
    through the session API (:class:`~cocarry.app.core.commands.SetHandTarget`, what the gizmo
    sends), realigns by the paper's rule, and answers the questionnaires from its own
    measurements (:func:`_scripted_answers`: **not** human opinions). Writes the same files as
    a real session, then the report.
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
        session = Session(SessionParams(object=self.study.object, settle_s=self.settle_s))
        study = StudyMode(session, self.directory, self.study)
        try:
            for k, pid in enumerate(self.participants, start=1):
                self._run_participant(session, study, pid, make_subject(k))
        finally:
            study.close()
        return StudyReport(self.directory).run()

    def _run_participant(
        self, session: Session, study: StudyMode, pid: str, person: SubjectParams
    ) -> None:
        """Press every button of one participant's protocol until it is finished."""
        study.begin(pid)
        study.accept_rules()
        guard = 0
        while study.state != "finished":
            guard += 1
            if guard > 10_000:
                raise RuntimeError("the dry run does not progress")
            if study.state == "questionnaire":
                self._answer_questionnaire(study, pid)
            elif study.state in ("after_trial", "after_familiarisation"):
                study.next()
            else:
                self._run_one(session, study, person)

    def _answer_questionnaire(self, study: StudyMode, pid: str) -> None:
        """Submit the scripted answers about the controller the study asks for."""
        c = study.questionnaire_controller
        rows, _ = read_rows(study.trials_path, STUDY_TRIAL_COLUMNS)
        mine = [
            r for r in rows
            if r["participant"] == pid and r["controller"] == c
            and r["phase"] == "trial" and r["valid"] == "1"
        ]  # fmt: skip
        rng = participant_rng(f"{pid}:{c}", self.study.seed + 1)
        lik, tlx, pairs = _scripted_answers(mine, rng, self.study.tlx_weighting)
        study.submit_questionnaire(lik, tlx, pairs)

    def _run_one(self, session: Session, study: StudyMode, person: SubjectParams) -> None:
        """Arm the run, then let the virtual human carry the object until the study ends it."""
        while study.state == "arming":  # step until the reset is through
            session.step()
            study.poll()
        st = study.current
        assert st is not None and study.state == "ready"
        human = self._human_for(session, person, st)
        dt = session.control_dt_s
        n_max = round((self.study.max_trial_s + 5.0) / dt)
        hold = session.world.human_target.copy()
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

    def _human_for(self, session: Session, person: SubjectParams, st: ScheduledTrial) -> Any:
        """The virtual human of this run (its own seed per repetition and phase), started."""
        person_t = person.for_trial(st.repetition + (0 if st.phase == "trial" else 50))
        start = session.world.human_target.copy()
        behaviour = HumanBehaviour(min_move_s=self.min_move_s)
        human = VirtualHuman(
            paper_path(start, self.study.scaled_path), person_t, behaviour, session.control_dt_s
        )
        row = session.log.since(session.log.count - 1)[0][-1]
        human.start(session.data.time, row[_MR], row[_MH])
        return human


def _chase(target: np.ndarray, study: StudyMode, session: Session) -> np.ndarray:
    """Nudge the target so the hand reaches the corner the study waits for (integral)."""
    prog = study.progress
    if prog is None:
        return target
    hand = session.world.human_hand_pos() + study.gizmo_offset_m
    return np.asarray(target) + 0.5 * session.control_dt_s * (prog.next_corner - hand)
