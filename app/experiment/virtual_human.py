"""The scripted participant: sees the markers late, moves its hand target, realigns the object.

:class:`VirtualHuman` plays the sub-movements of the paper's path as minimum-jerk movements of
its hand target. After each one it judges, with its reaction delay, the D_AM vector (eq. 7);
when the object is misaligned it deforms the object to transmit a force (a saturated offset of
its target that grows in the direction the robot must move), takes the deformation back once
the robot has followed and judges again. It never knows the controller or the object; the
rule and its equations are in docs/experiment.md.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from ..paper.path import Movement, min_jerk
from .subjects import SubjectParams

__all__ = ["HumanBehaviour", "VirtualHuman"]


@dataclasses.dataclass(frozen=True)
class HumanBehaviour:
    """How every virtual human moves and realigns (the same for all subjects and objects).

    Attributes:
        min_move_s: Shortest sub-movement [s], > 0.
        align_gain_1_s: Growth rate of the deformation offset per metre of robot error
            ``k`` [1/s], > 0.
        align_max_speed_m_s: Largest speed of the target while deforming ``v_max`` [m/s].
        align_max_offset_m: Largest deformation offset ``u_max`` [m].
        align_release: Realignment ends when the error is below this fraction of the
            subject's tolerance, in (0, 1].
        align_timeout_s: The human gives up realigning after this long [s].
        max_trial_s: Safety net: a trial that has not finished after this long ends [s].
    """

    min_move_s: float = 0.8
    align_gain_1_s: float = 1.5
    align_max_speed_m_s: float = 0.15
    align_max_offset_m: float = 0.25
    align_release: float = 0.6
    align_timeout_s: float = 6.0
    max_trial_s: float = 240.0

    def __post_init__(self) -> None:
        for name in (
            "min_move_s",
            "align_gain_1_s",
            "align_max_speed_m_s",
            "align_max_offset_m",
            "align_timeout_s",
            "max_trial_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not 0.0 < self.align_release <= 1.0:
            raise ValueError(f"align_release must be in (0, 1], got {self.align_release}")


class VirtualHuman:
    """The scripted participant (its rule: docs/experiment.md).

    Drive it with :meth:`update` once per control step, before the step; it returns the hand
    target for that step. It perceives through :meth:`observe` (marker positions after each
    step), with its reaction delay.

    Args:
        movements: The sub-movements (:func:`paper_path`).
        subject: The subject (already jittered for the trial).
        behaviour: Behaviour parameters.
        dt: Control period [s].
    """

    def __init__(
        self,
        movements: Sequence[Movement],
        subject: SubjectParams,
        behaviour: HumanBehaviour | None = None,
        dt: float = 0.002,
    ) -> None:
        if not movements:
            raise ValueError("the path needs at least one movement")
        self.movements = tuple(movements)
        self.subject = subject
        self.behaviour = HumanBehaviour() if behaviour is None else behaviour
        self.dt = float(dt)
        self._delay_n = max(1, round(subject.reaction_s / self.dt))
        self._obs: list[np.ndarray] = []  # perceived (robot marker, human marker), Shape (6,)
        self.phase = "ready"
        """``ready``, ``move``, ``judge``, ``align``, ``relax`` or ``done``."""
        self.index = 0
        """Current movement index."""
        self.realignments = 0
        """Sub-movements after which the object had to be realigned."""
        self.timeouts = 0
        """Realignments given up after ``align_timeout_s``."""
        self.align_time_s = 0.0
        """Total time spent realigning [s]."""
        self.t_start = math.nan
        self.t_end = math.nan
        self._target = np.asarray(movements[0].start, dtype=float).copy()
        self._from = self._target.copy()
        self._goal = self._target.copy()
        self._corner_align_s = 0.0
        self._t_phase = 0.0
        self._duration = 0.0
        self._u = np.zeros(3)
        self._ref_human = np.zeros(3)
        self._offset0 = np.zeros(3)

    # ----------------------------------------------------------------- perception
    def observe(self, marker_robot: np.ndarray, marker_human: np.ndarray) -> None:
        """Marker positions [m], Shape (3,) each, after a step (perceived ``reaction_s`` late)."""
        self.observe_markers(np.concatenate([marker_robot, marker_human]))

    def observe_markers(self, markers: np.ndarray) -> None:
        """:meth:`observe` with both markers in one array [m], Shape (6,), robot's first (kept
        as it is: pass an array nobody changes, e.g. a step log row's slice)."""
        self._obs.append(markers)
        if len(self._obs) > self._delay_n + 2:
            del self._obs[0]

    def _perceived(self) -> tuple[np.ndarray, np.ndarray]:
        # Until the buffer holds a full delay, the oldest observation is the latest known.
        o = self._obs[-1 - self._delay_n] if len(self._obs) > self._delay_n else self._obs[0]
        return o[:3], o[3:]

    def misalignment(self) -> np.ndarray:
        """Perceived D_AM vector ``(r_rm - r_hm) - (r_srm - r_shm)`` [m], Shape (3,)."""
        rm, hm = self._perceived()
        return rm - hm - self._offset0

    # ----------------------------------------------------------------- behaviour
    @property
    def interval(self) -> int:
        """The interval (1..5) the current step belongs to; 0 before the start and when done."""
        if self.phase in ("ready", "done"):
            return 0
        return self.movements[self.index].interval

    @property
    def done(self) -> bool:
        """Whether the task is complete."""
        return self.phase == "done"

    def start(self, t: float, marker_robot: np.ndarray, marker_human: np.ndarray) -> None:
        """Begin the task at ``t`` [s] with the start markers (``r_srm``, ``r_shm``) [m]."""
        self._offset0 = np.asarray(marker_robot, float) - np.asarray(marker_human, float)
        self._obs = [np.concatenate([marker_robot, marker_human])]
        self.t_start = t
        self.index = 0
        self._begin_move(t)

    def _glide_duration(self, distance_m: float) -> float:
        return max(self.behaviour.min_move_s, 1.875 * distance_m / self.subject.peak_speed_m_s)

    def _end(self) -> np.ndarray:
        return np.asarray(self.movements[self.index].end, dtype=float)

    def _glide(self, t: float, phase: str, goal: np.ndarray, duration_s: float) -> None:
        """Start a minimum-jerk glide of the target from where it is to ``goal``."""
        self.phase = phase
        self._t_phase = t
        self._from = self._target.copy()
        self._goal = goal
        self._duration = duration_s

    def _begin_move(self, t: float) -> None:
        self._corner_align_s = 0.0
        self._glide(
            t, "move", self._end(), self._glide_duration(self.movements[self.index].length_m)
        )

    def _next(self, t: float) -> None:
        if self.index + 1 >= len(self.movements):
            self.phase = "done"
            self.t_end = t
            return
        self.index += 1
        self._begin_move(t)

    def update(self, t: float) -> np.ndarray:
        """The hand target for the step starting at ``t`` [s], Shape (3,) (a new array)."""
        if self.phase in ("move", "relax"):
            self._glide_step(t)
        elif self.phase == "judge" and self._reaction_elapsed(t) and not self._judge(t):
            return self._after_next(t)
        if self.phase == "align":
            return self._align_step(t)
        return self._target.copy()

    def _after_next(self, t: float) -> np.ndarray:
        """The target once :meth:`_next` ran at ``t``: the new movement's first step, if any."""
        return self.update(t) if self.phase == "move" else self._target.copy()

    def _glide_step(self, t: float) -> None:
        """Advance the minimum-jerk glide; at its end the subject starts judging."""
        s = (t - self._t_phase + self.dt) / self._duration
        self._target = self._from + min_jerk(s) * (self._goal - self._from)
        if s >= 1.0:
            self.phase = "judge"
            self._t_phase = t + self.dt

    def _reaction_elapsed(self, t: float) -> bool:
        """Whether the subject's reaction time has passed since judging began."""
        return t + self.dt - self._t_phase >= self.subject.reaction_s - 1e-12

    def _judge(self, t: float) -> bool:
        """Judge the object: begin realigning (True) or go on with the next movement (False)."""
        misaligned = np.linalg.norm(self.misalignment()) > self.subject.align_tolerance_m
        if misaligned and self._corner_align_s < self.behaviour.align_timeout_s:
            self.phase = "align"
            self._t_phase = t
            self.realignments += 1
            self._u = self._target - self._end()
            self._ref_human = self._perceived()[1].copy()
            return True
        self._next(t)
        return False

    def _align_step(self, t: float) -> np.ndarray:
        """One step of realigning: relax once aligned, give up after the timeout, else deform."""
        b = self.behaviour
        rm, _ = self._perceived()
        e = rm - self._ref_human - self._offset0
        spent = t - self._t_phase
        if float(np.linalg.norm(e)) < b.align_release * self.subject.align_tolerance_m:
            # Aligned: take the deformation back (onto the track), then judge again.
            self._corner_align_s += spent
            self.align_time_s += spent
            distance = float(np.linalg.norm(self._u))
            self._glide(t, "relax", self._end(), self._glide_duration(distance))
            return self.update(t)
        if self._corner_align_s + spent >= b.align_timeout_s:
            # Gives up: goes on with the next sub-movement from where the hand is.
            self.timeouts += 1
            self.align_time_s += spent
            self._next(t)
            return self._after_next(t)
        self._deform(e)
        return self._target.copy()

    def _deform(self, e: np.ndarray) -> None:
        """Grow the deformation offset ``u`` against the robot's error ``e`` [m], Shape (3,):
        ``du/dt = -k e`` saturated at ``v_max``, ``|u| <= u_max``."""
        b = self.behaviour
        du = -b.align_gain_1_s * e * self.dt
        step_max = b.align_max_speed_m_s * self.dt
        n = float(np.linalg.norm(du))
        if n > step_max:
            du *= step_max / n
        u = self._u + du
        nu = float(np.linalg.norm(u))
        if nu > b.align_max_offset_m:
            u *= b.align_max_offset_m / nu
        self._u = u
        self._target = self._end() + u
