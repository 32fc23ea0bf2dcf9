"""Plays the paper's path with a virtual human on a live session: a trial, or the demo's button.

:class:`PathPlayer` reads the session's new step-log rows, lets the :class:`VirtualHuman`
perceive them and submits its next hand target. A pre-roll first applies the subject's arm
impedance and re-tares the F/T sensor; each row is labelled with the interval it belongs to
(0 outside the task), as the metrics need.
"""

from __future__ import annotations

import numpy as np

from ..core.commands import SetHandTarget, SetHumanArm, Tare
from ..core.session import Session
from ..core.steplog import CHANNELS, COLUMN
from ..paper.path import PathParams, paper_path, path_waypoints
from .subjects import SubjectParams
from .virtual_human import HumanBehaviour, VirtualHuman

__all__ = ["PathPlayer"]

_C = COLUMN
_MR = slice(_C["marker_robot_x"], _C["marker_robot_z"] + 1)
_MH = slice(_C["marker_human_x"], _C["marker_human_z"] + 1)
_MARKERS = slice(_MR.start, _MH.stop)
"""Both markers, robot's then human's (adjacent channels)."""
if _MR.stop != _MH.start:
    raise RuntimeError("the step log's marker channels must be adjacent (robot's, human's)")


class PathPlayer:
    """Plays the paper's path with a virtual human on a session (a trial, or the demo's button).

    Call :meth:`poll` once before the first step and after every :meth:`Session.step` (a
    trial), or at any rate from another thread while a runner steps the session (the demo:
    the hand target then updates at the poll rate). Each poll reads the new step-log rows
    (the human perceives every one of them), and submits the next hand target. Only the
    session's public API is used: ``submit``, ``log`` and ``world.human_target`` (at start).

    Phases: a pre-roll of ``preroll_s`` at the start (the subject's arm is applied with
    ``SetHumanArm`` and the F/T sensor re-tared: the robot holds still 0.8 s), then the task
    (:class:`VirtualHuman`), then holding the last target after :meth:`stop` or once done.

    Args:
        session: The session (its hand target at construction is the path's start).
        subject: The subject (already jittered for the trial).
        path: Path geometry (default :class:`PathParams`).
        behaviour: Human behaviour (default :class:`HumanBehaviour`).
        preroll_s: Time before the task starts [s].
        set_arm: Apply the subject's arm impedance and re-tare (True for trials).
        keep_rows: Keep every row read (for the trial's metrics and files).
    """

    def __init__(
        self,
        session: Session,
        subject: SubjectParams,
        path: PathParams | None = None,
        behaviour: HumanBehaviour | None = None,
        preroll_s: float = 1.0,
        set_arm: bool = True,
        keep_rows: bool = True,
    ) -> None:
        self.session = session
        self.subject = subject
        self.start_m = session.world.human_target.copy()
        z_plane = float(self.start_m[2]) + subject.plane_offset_m
        self.path = PathParams() if path is None else path
        self.movements = paper_path(self.start_m, self.path, plane_height_m=z_plane)
        self.human = VirtualHuman(self.movements, subject, behaviour, session.control_dt_s)
        self.preroll_s = float(preroll_s)
        self.set_arm = set_arm
        self.keep_rows = keep_rows
        self._seq = session.log.count
        self._blocks: list[np.ndarray] = []
        self._labels: list[int] = []  # one per row read
        self._label = 0
        self._target = self.start_m.copy()
        self._t_begin: float | None = None
        self._stopped = False

    def waypoints(self) -> np.ndarray:
        """The track's corner polyline [m], Shape (7, 3) (for drawing)."""
        return path_waypoints(self.start_m, self.path, float(self.movements[2].start[2]))

    def stop(self) -> None:
        """Stop the task where it is; the hand then holds its target."""
        self._stopped = True
        self._label = 0

    def poll(self) -> None:
        """Read the new rows, let the human perceive them, submit the next hand target."""
        s = self.session
        rows, self._seq = s.log.since(self._seq)
        if len(rows):
            self._perceive(rows)
            t_next = float(rows[-1, _C["t"]])
        elif self._t_begin is None:
            t_next = s.latest().t_s
        else:
            return
        if self._t_begin is None:
            self._begin_preroll(t_next)
        self._advance(t_next, rows)
        s.submit(SetHandTarget.of(self._target))

    def _perceive(self, rows: np.ndarray) -> None:
        """Keep the new rows with the current label; the human sees them once the task runs."""
        if self.keep_rows:
            self._blocks.append(rows)
            self._labels += [self._label] * len(rows)
        if self.human.phase != "ready":
            for r in rows:
                self.human.observe_markers(r[_MARKERS])

    def _begin_preroll(self, t_s: float) -> None:
        """At the first poll: apply the subject's arm impedance and re-tare (``set_arm``)."""
        self._t_begin = t_s
        if self.set_arm:
            arm = SetHumanArm(self.subject.arm_stiffness_n_m, self.subject.arm_damping_ns_m)
            self.session.submit(arm)
            self.session.submit(Tare())

    def _advance(self, t_next: float, rows: np.ndarray) -> None:
        """Start the task once the pre-roll is over, else step the human; label what follows."""
        human = self.human
        if self._stopped or human.done:
            self._label = 0
        elif human.phase == "ready":
            t_begin = t_next if self._t_begin is None else self._t_begin
            if len(rows) and t_next - t_begin >= self.preroll_s - 1e-9:
                last = rows[-1]
                human.start(t_next, last[_MR], last[_MH])
                self._target = human.update(t_next)
                self._label = human.interval
        else:
            self._target = human.update(t_next)
            self._label = human.interval

    def rows(self) -> np.ndarray:
        """Every row read so far, Shape (n, len(CHANNELS))."""
        if not self._blocks:
            return np.zeros((0, len(CHANNELS)))
        return np.concatenate(self._blocks)

    def labels(self) -> np.ndarray:
        """Interval label of each row read so far, Shape (n,)."""
        return np.array(self._labels, dtype=np.int8)
