r"""The paper's experiment (sec. IV–V) in simulation: path, virtual human, metrics, one trial.

Path (:func:`paper_path`, Fig. 3 of the paper)
----------------------------------------------
Six sub-movements of the human's hand, grouped into the paper's five intervals:

=========  ===========  =====================================================================
interval   movements    what the human's hand does (start = where it holds the object at rest)
=========  ===========  =====================================================================
1          down, up     ``lower_lift``: lower by ``depth_m`` (0.3 m), then lift to the
                        subject's carrying plane (start height + the subject's offset)
2          pull         away from the robot along the object, +x, by ``side_m`` (1.0 m)
3          right        +y by ``side_m`` (``right_sign`` = +1: the human faces the robot, -x,
                        so the human's right hand side is +y)
4          push         toward the robot, -x, by ``side_m``
5          left         -y by ``side_m``, back above the start
=========  ===========  =====================================================================

The square lies on the horizontal carrying plane; the object must stay within ``band_m``
(0.1 m) of the track. :func:`paper_path` returns the movements as data (start, end, interval)
and :func:`path_waypoints` the corner polyline, so the demo draws the same track.

Virtual human (:class:`VirtualHuman`)
-------------------------------------
A scripted person who only *sees* (the two marker sites, with a reaction delay) and *moves
its hand target*; the hand follows the target through the session's arm impedance (the
subject's stiffness, set with ``SetHumanArm``), so every force comes from physics:

1. Each sub-movement is one minimum-jerk movement of the target from where it is to the
   movement's end, of duration ``T = max(min_move_s, 1.875 D / v_peak)`` (``D`` the
   movement's length, ``v_peak`` the subject's peak hand speed; 1.875 is the peak of the
   minimum-jerk velocity profile). The first one starts at ``t_s``.
2. At the end of each sub-movement the human takes its reaction time to judge the object
   (it perceives the markers ``reaction_s`` late). If the object is *misaligned* — the D_AM
   vector ``m = (r_rm - r_hm) - (r_srm - r_shm)`` (robot marker relative to the human marker,
   against their offset at ``t_s``, eq. 7) is longer than the subject's tolerance — it may
   not start the next one (the paper's rule). It then *deforms the object to transmit a
   force*: it moves its target away from the movement's end by an offset ``u`` that grows in
   the direction the robot must move,

   .. math:: \dot u = \mathrm{sat}_{v_{max}}\!\left(-k\, e\right), \quad \|u\| \le u_{max},
             \quad e = r_{rm} - r_{hm,ref} - (r_{srm} - r_{shm}),

   where ``r_hm_ref`` is its own marker when the alignment began (so ``e`` is the robot's
   error against where the human *meant* to be, not against the hand it is displacing on
   purpose). Once ``|e|`` (perceived late) is below ``release`` × tolerance it takes the
   deformation back (a minimum-jerk return of the target onto the track: the hand must stay
   in the band) and judges again; the robot is not pulled back by that, the force keeps its
   sign while the deformation relaxes. After ``align_timeout_s`` of realigning at one corner
   it gives up and goes on from where its hand is.
3. After the last sub-movement has been judged (and aligned) the task is complete (``t_e``).

:class:`PathPlayer` connects a :class:`VirtualHuman` to a session (pre-roll with the
subject's arm and a re-tare, then the task); :func:`run_trial` steps a fresh session with it,
and the demo can poll one from its own thread ("Play the paper's path").

It never knows which controller runs or which object it carries: identical subjects,
behaviour parameters and seeds are used for every controller and object, and what differs
between trials (how long it aligns, how far it deforms the object) comes from what the
robot does. No parameter depends on the interval or the object. It keeps the object on the
track by keeping its own hand on the track and by realigning the robot end between
sub-movements; it does not slow down within a sub-movement ("as fast as it can").

Subjects (:func:`make_subject`)
-------------------------------
Twelve (any number of) seeded virtual subjects, drawn independently from
:class:`SubjectDistribution` with ``numpy.random.default_rng([population_seed, k])``:

* stature ~ N(1.724, 0.101²) m, clipped to [1.50, 1.95] (the paper's participants:
  172.4 ± 10.1 cm); the carrying plane lies ``0.4 (stature - 1.724)`` above the start height
  (σ ≈ 4 cm), clipped to ±0.08 m;
* peak hand speed ~ lognormal, median 0.45 m/s, σ_log 0.15, clipped to [0.30, 0.65] m/s;
* arm stiffness ~ lognormal, median 500 N/m, σ_log 0.25, clipped to [300, 900] N/m, with
  damping ``2 ζ sqrt(k m)`` for ζ = 0.9 and the 1 kg hand (40 N·s/m at 500 N/m);
* reaction delay ~ N(0.25, 0.05²) s, clipped to [0.15, 0.40] s;
* alignment tolerance ~ N(0.05, 0.01²) m, clipped to [0.03, 0.08] m.

Repetitions differ by the trial seed only (``default_rng([seed, k, 1])``): speed × exp(N(0,
0.05²)), reaction delay × exp(N(0, 0.10²)). The seed never depends on the controller, so the
two controllers meet the same person doing the same thing (a paired design).

Metrics (:func:`trial_metrics`, per trial)
------------------------------------------
Every control step is one row; row ``i`` stands for the step that ended at ``t_i``, i.e. the
span ``(t_i - dt, t_i]``. Interval ``k`` (1..5) is the set of rows labelled ``k``: from the
start of its first sub-movement to the start of the next interval's (its judging and
realignment included); interval 5 ends at ``t_e``. Rows before ``t_s`` and after ``t_e`` are
labelled 0.

* completion time ``t_c = t_e - t_s`` [s] (rows labelled 1..5 times ``dt``);
* per interval: ``t_start_s = t_first - dt``, ``t_end_s = t_last``, mean alpha (the weight
  the controller used: 0 for the admittance baseline), mean ``|F_H|`` [N] (the force that
  entered the admittance law);
* alignment ``D_AM`` [m], eq. 7, from sites ``marker_robot``/``marker_human`` (5 cm in from
  each grasp), start positions at ``t_s``, the integral as a sum over the rows (sample and
  hold at the control rate, :func:`alignment_dam`);
* effort proxy [N]: mean ``|f|`` of the force the human's arm impedance exerts on the hand
  over ``[t_s, t_e]``. **It stands in for the paper's EMG** (there are no muscles here): it
  includes holding the object's share of weight at the human end (≈ 5 N for the 1 kg
  objects) and every push/pull needed to move and realign the robot.

Files (:func:`write_trial`): ``metrics.json`` (exactly :data:`METRIC_KEYS`, intervals with
:data:`INTERVAL_KEYS`), ``timeseries.csv`` (exactly :data:`TIMESERIES_COLUMNS`) and
``human.csv`` (:data:`HUMAN_COLUMNS`: hand, target, arm force and marker sites, so D_AM and the
effort proxy can be recomputed from files too; :func:`metrics_from_files`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import tyro

from ...controllers.aci import CONTROLLER_NAMES
from ...scenes.objects import PRESET_NAMES
from ..core.commands import SetHandTarget, SetHumanArm, Tare
from ..core.session import Session, SessionParams
from ..core.steplog import CHANNELS, COLUMN
from ..paper.path import (
    INTERVAL_NAMES,
    Movement,
    PathParams,
    min_jerk,
    paper_path,
    path_waypoints,
)

__all__ = [
    "HUMAN_COLUMNS",
    "INTERVAL_KEYS",
    "METRIC_KEYS",
    "PARAM_KEYS",
    "TIMESERIES_COLUMNS",
    "HumanBehaviour",
    "PathPlayer",
    "SubjectDistribution",
    "SubjectParams",
    "Trial",
    "TrialResult",
    "VirtualHuman",
    "alignment_dam",
    "make_subject",
    "metrics_from_files",
    "read_csv",
    "run_trial",
    "trial_metrics",
    "write_trial",
]

TIMESERIES_COLUMNS: tuple[str, ...] = (
    "t", "interval", "alpha", "f_x", "f_y", "f_z", "v_adm_x", "v_adm_y", "v_adm_z",
    "v_h_x", "v_h_y", "v_h_z", "v_d_x", "v_d_y", "v_d_z", "x_d_x", "x_d_y", "x_d_z",
    "x_ee_x", "x_ee_y", "x_ee_z", "base_x", "base_y", "base_yaw",
)  # fmt: skip
"""Columns of ``timeseries.csv`` (issue 6), one row per control step."""
HUMAN_COLUMNS: tuple[str, ...] = (
    "t", "interval", "hand_x", "hand_y", "hand_z", "target_x", "target_y", "target_z",
    "human_f_x", "human_f_y", "human_f_z", "marker_robot_x", "marker_robot_y",
    "marker_robot_z", "marker_human_x", "marker_human_y", "marker_human_z",
)  # fmt: skip
"""Columns of ``human.csv`` (what D_AM and the effort proxy need), one row per control step."""
METRIC_KEYS: tuple[str, ...] = (
    "object", "controller", "subject", "seed", "completion_time_s", "alignment_m",
    "effort_proxy_n", "intervals", "params",
)  # fmt: skip
"""Keys of ``metrics.json``."""
INTERVAL_KEYS: tuple[str, ...] = ("name", "t_start_s", "t_end_s", "alpha_mean", "force_mean_n")
"""Keys of each entry of ``metrics.json["intervals"]``."""
PARAM_KEYS: tuple[str, ...] = ("dt_s", "mass_kg", "damping_ns_m", "window_s", "eps_m")
"""Keys of ``metrics.json["params"]`` (the controller's parameters)."""


# -------------------------------------------------------------------------------- subjects
@dataclasses.dataclass(frozen=True)
class SubjectParams:
    """One virtual participant (see the module docstring for the distributions)."""

    subject: int
    """Subject id (>= 1)."""
    stature_m: float
    """Body height [m] (sets the carrying plane)."""
    plane_offset_m: float
    """Height of the carrying plane above the path's start height [m]."""
    peak_speed_m_s: float
    """Peak hand speed of a sub-movement [m/s]."""
    arm_stiffness_n_m: float
    """Arm impedance stiffness [N/m] (``SetHumanArm``)."""
    arm_damping_ns_m: float
    """Arm impedance damping [N·s/m]."""
    reaction_s: float
    """Reaction delay: perception lag and the pause before judging a sub-movement [s]."""
    align_tolerance_m: float
    """Misalignment the subject accepts before starting the next sub-movement [m]."""

    def __post_init__(self) -> None:
        if not self.subject >= 1:
            raise ValueError(f"subject must be >= 1, got {self.subject}")
        positive = (
            "stature_m",
            "peak_speed_m_s",
            "arm_stiffness_n_m",
            "reaction_s",
            "align_tolerance_m",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not (math.isfinite(self.arm_damping_ns_m) and self.arm_damping_ns_m >= 0):
            raise ValueError(f"arm_damping_ns_m must be >= 0, got {self.arm_damping_ns_m}")
        if not abs(self.plane_offset_m) <= 0.3:
            raise ValueError(f"plane_offset_m must be in [-0.3, 0.3] m, got {self.plane_offset_m}")

    def for_trial(self, seed: int) -> SubjectParams:
        """The subject on the day of trial ``seed``: speed and reaction jittered (seeded)."""
        rng = np.random.default_rng([int(seed), int(self.subject), 1])
        speed = self.peak_speed_m_s * math.exp(0.05 * float(rng.standard_normal()))
        reaction = self.reaction_s * math.exp(0.10 * float(rng.standard_normal()))
        return dataclasses.replace(self, peak_speed_m_s=speed, reaction_s=reaction)


@dataclasses.dataclass(frozen=True)
class SubjectDistribution:
    """Population the virtual subjects are drawn from (units as in :class:`SubjectParams`)."""

    stature_mean_m: float = 1.724
    stature_sd_m: float = 0.101
    stature_range_m: tuple[float, float] = (1.50, 1.95)
    plane_per_stature: float = 0.4
    """Carrying-plane offset per metre of stature above the mean [-]."""
    plane_offset_max_m: float = 0.08
    speed_median_m_s: float = 0.45
    speed_sigma_log: float = 0.15
    speed_range_m_s: tuple[float, float] = (0.30, 0.65)
    stiffness_median_n_m: float = 500.0
    stiffness_sigma_log: float = 0.25
    stiffness_range_n_m: tuple[float, float] = (300.0, 900.0)
    damping_ratio: float = 0.9
    hand_mass_kg: float = 1.0
    reaction_mean_s: float = 0.25
    reaction_sd_s: float = 0.05
    reaction_range_s: tuple[float, float] = (0.15, 0.40)
    tolerance_mean_m: float = 0.05
    tolerance_sd_m: float = 0.01
    tolerance_range_m: tuple[float, float] = (0.03, 0.08)

    def draw(self, k: int, population_seed: int = 0) -> SubjectParams:
        """Subject ``k`` (>= 1), drawn with ``default_rng([population_seed, k])``."""
        if not k >= 1:
            raise ValueError(f"subject id must be >= 1, got {k}")
        rng = np.random.default_rng([int(population_seed), int(k)])
        z = rng.standard_normal(5)
        stature = float(np.clip(self.stature_mean_m + self.stature_sd_m * z[0],
                                *self.stature_range_m))  # fmt: skip
        offset = float(
            np.clip(
                self.plane_per_stature * (stature - self.stature_mean_m),
                -self.plane_offset_max_m,
                self.plane_offset_max_m,
            )
        )
        speed = float(np.clip(self.speed_median_m_s * math.exp(self.speed_sigma_log * z[1]),
                              *self.speed_range_m_s))  # fmt: skip
        k_arm = float(
            np.clip(
                self.stiffness_median_n_m * math.exp(self.stiffness_sigma_log * z[2]),
                *self.stiffness_range_n_m,
            )
        )
        c_arm = 2.0 * self.damping_ratio * math.sqrt(k_arm * self.hand_mass_kg)
        reaction = float(np.clip(self.reaction_mean_s + self.reaction_sd_s * z[3],
                                 *self.reaction_range_s))  # fmt: skip
        tol = float(np.clip(self.tolerance_mean_m + self.tolerance_sd_m * z[4],
                            *self.tolerance_range_m))  # fmt: skip
        return SubjectParams(
            subject=int(k),
            stature_m=stature,
            plane_offset_m=offset,
            peak_speed_m_s=speed,
            arm_stiffness_n_m=k_arm,
            arm_damping_ns_m=c_arm,
            reaction_s=reaction,
            align_tolerance_m=tol,
        )


def make_subject(
    k: int, population_seed: int = 0, distribution: SubjectDistribution | None = None
) -> SubjectParams:
    """Virtual subject ``k`` (>= 1) of the population ``population_seed``."""
    return (SubjectDistribution() if distribution is None else distribution).draw(
        k, population_seed
    )


# --------------------------------------------------------------------------- virtual human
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
    """The scripted participant (see the module docstring).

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
        self._obs.append(np.concatenate([marker_robot, marker_human]))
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
        b = self.behaviour
        if self.phase in ("move", "relax"):
            s = (t - self._t_phase + self.dt) / self._duration
            self._target = self._from + min_jerk(s) * (self._goal - self._from)
            if s >= 1.0:
                self.phase = "judge"
                self._t_phase = t + self.dt
        elif self.phase == "judge" and (
            t + self.dt - self._t_phase >= self.subject.reaction_s - 1e-12
        ):
            misaligned = np.linalg.norm(self.misalignment()) > self.subject.align_tolerance_m
            if misaligned and self._corner_align_s < b.align_timeout_s:
                self.phase = "align"
                self._t_phase = t
                self.realignments += 1
                self._u = self._target - self._end()
                self._ref_human = self._perceived()[1].copy()
            else:
                self._next(t)
                return self.update(t) if self.phase == "move" else self._target.copy()
        if self.phase == "align":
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
                return self.update(t) if self.phase == "move" else self._target.copy()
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
        return self._target.copy()


# --------------------------------------------------------------------------------- metrics
def alignment_dam(
    marker_robot: np.ndarray,
    marker_human: np.ndarray,
    start_robot: np.ndarray,
    start_human: np.ndarray,
) -> float:
    r"""Alignment D_AM (eq. 7) over uniformly sampled rows [m].

    .. math:: D_{AM} = \frac{1}{t_e - t_s}\int_{t_s}^{t_e}
              \|r_{crm} - r_{chm} - (r_{srm} - r_{shm})\|\,dt

    with the integral as a sum over the rows, each held over one step (so ``D_AM`` is the
    mean of the norm over the rows of ``(t_s, t_e]``).

    Args:
        marker_robot: Robot marker ``r_crm`` per row [m], Shape (n, 3), n >= 1.
        marker_human: Human marker ``r_chm`` per row [m], Shape (n, 3).
        start_robot: ``r_srm`` at ``t_s`` [m], Shape (3,).
        start_human: ``r_shm`` at ``t_s`` [m], Shape (3,).
    """
    rm = np.asarray(marker_robot, dtype=float)
    hm = np.asarray(marker_human, dtype=float)
    if rm.ndim != 2 or rm.shape[1] != 3 or rm.shape != hm.shape or len(rm) == 0:
        raise ValueError(f"markers must be Shape (n >= 1, 3) each, got {rm.shape}, {hm.shape}")
    d = rm - hm - (np.asarray(start_robot, float) - np.asarray(start_human, float))
    return float(np.linalg.norm(d, axis=1).mean())


def trial_metrics(
    t: np.ndarray,
    interval: np.ndarray,
    alpha: np.ndarray,
    f_h: np.ndarray,
    human_f: np.ndarray,
    marker_robot: np.ndarray,
    marker_human: np.ndarray,
    dt: float,
) -> dict[str, Any]:
    """Completion time, D_AM, effort proxy and the per-interval means from per-step rows.

    Args:
        t: Time at the end of each step [s], Shape (n,).
        interval: Interval label per row (0 before/after, 1..5), Shape (n,).
        alpha: Weight of v_h used, Shape (n,).
        f_h: ``F_H`` that entered the admittance [N], Shape (n, 3).
        human_f: Force of the human arm on the hand [N], Shape (n, 3).
        marker_robot: Robot marker [m], Shape (n, 3).
        marker_human: Human marker [m], Shape (n, 3).
        dt: Control period [s].

    Returns:
        ``completion_time_s``, ``alignment_m``, ``effort_proxy_n`` and ``intervals`` (one
        dict per interval with :data:`INTERVAL_KEYS`; NaN means for an empty interval).

    Raises:
        ValueError: No row belongs to an interval.
    """
    lab = np.asarray(interval).astype(int)
    task = np.flatnonzero(lab > 0)
    if len(task) == 0:
        raise ValueError("no row belongs to an interval (the task never started)")
    first = int(task[0])
    # r_s: the markers at t_s, i.e. the row before the first task row (or the first row).
    s = first - 1 if first > 0 else first
    alignment = alignment_dam(
        marker_robot[task], marker_human[task], marker_robot[s], marker_human[s]
    )
    effort = float(np.linalg.norm(human_f[task], axis=1).mean())
    f_norm = np.linalg.norm(f_h, axis=1)
    intervals = []
    for k, name in enumerate(INTERVAL_NAMES, start=1):
        idx = np.flatnonzero(lab == k)
        if len(idx) == 0:
            intervals.append(
                {
                    "name": name,
                    "t_start_s": math.nan,
                    "t_end_s": math.nan,
                    "alpha_mean": math.nan,
                    "force_mean_n": math.nan,
                }
            )
            continue
        intervals.append(
            {
                "name": name,
                "t_start_s": float(t[idx[0]] - dt),
                "t_end_s": float(t[idx[-1]]),
                "alpha_mean": float(alpha[idx].mean()),
                "force_mean_n": float(f_norm[idx].mean()),
            }
        )
    return {
        "completion_time_s": float(len(task) * dt),
        "alignment_m": alignment,
        "effort_proxy_n": effort,
        "intervals": intervals,
    }


# ----------------------------------------------------------------------------------- trial
@dataclasses.dataclass
class TrialResult:
    """Everything a trial produced.

    Attributes:
        metrics: The ``metrics.json`` content (keys :data:`METRIC_KEYS`).
        rows: Step-log rows of the whole trial (columns :data:`cocarry.app.core.steplog.CHANNELS`),
            Shape (n, len(CHANNELS)).
        interval: Interval label per row, Shape (n,).
        subject: The subject as it performed (jittered for the trial seed).
        extras: Diagnostics not in ``metrics.json``: realignments, timeouts, time spent
            realigning [s], alpha while the hand moves faster than 5 cm/s per interval,
            session resets, whether the task finished, wall time [s].
    """

    metrics: dict[str, Any]
    rows: np.ndarray
    interval: np.ndarray
    subject: SubjectParams
    extras: dict[str, Any]


def _scalar_or_list(values: Sequence[float]) -> float | list[float]:
    vals = [float(v) for v in values]
    return vals[0] if all(v == vals[0] for v in vals) else vals


def _controller_params(session: Session) -> dict[str, Any]:
    cp = session.controller.params
    adm = cp.admittance
    mass = adm.mass_kg if isinstance(adm.mass_kg, tuple) else (adm.mass_kg,) * 3
    damp = adm.damping_ns_m if isinstance(adm.damping_ns_m, tuple) else (adm.damping_ns_m,) * 3
    return {
        "dt_s": float(session.control_dt_s),
        "mass_kg": _scalar_or_list(mass),
        "damping_ns_m": _scalar_or_list(damp),
        "window_s": float(cp.reference.window_s),
        "eps_m": float(cp.reference.eps_m),
    }


_C = COLUMN
_MR = slice(_C["marker_robot_x"], _C["marker_robot_z"] + 1)
_MH = slice(_C["marker_human_x"], _C["marker_human_z"] + 1)


def _moving_alpha(rows: np.ndarray, lab: np.ndarray, speed_m_s: float = 0.05) -> list[float]:
    v_h = np.linalg.norm(rows[:, _C["v_h_x"] : _C["v_h_z"] + 1], axis=1)
    out = []
    for k in range(1, len(INTERVAL_NAMES) + 1):
        sel = (lab == k) & (v_h > speed_m_s)
        out.append(float(rows[sel, _C["alpha"]].mean()) if sel.any() else math.nan)
    return out


def _metrics_of_rows(rows: np.ndarray, lab: np.ndarray, dt: float) -> dict[str, Any]:
    return trial_metrics(
        rows[:, _C["t"]],
        lab,
        rows[:, _C["alpha"]],
        rows[:, _C["f_x"] : _C["f_z"] + 1],
        rows[:, _C["human_f_x"] : _C["human_f_z"] + 1],
        rows[:, _MR],
        rows[:, _MH],
        dt,
    )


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
        self._label_blocks: list[np.ndarray] = []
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
        human = self.human
        if len(rows):
            if self.keep_rows:
                self._blocks.append(rows)
                self._label_blocks.append(np.full(len(rows), self._label, dtype=np.int8))
            if human.phase != "ready":
                for r in rows:
                    human.observe(r[_MR], r[_MH])
            t_next = float(rows[-1, _C["t"]])
        elif self._t_begin is None:
            t_next = s.latest().t_s
        else:
            return
        if self._t_begin is None:
            self._t_begin = t_next
            if self.set_arm:
                s.submit(SetHumanArm(self.subject.arm_stiffness_n_m, self.subject.arm_damping_ns_m))
                s.submit(Tare())
        if self._stopped or human.done:
            self._label = 0
        elif human.phase == "ready":
            if len(rows) and t_next - self._t_begin >= self.preroll_s - 1e-9:
                last = rows[-1]
                human.start(t_next, last[_MR], last[_MH])
                self._target = human.update(t_next)
                self._label = human.interval
        else:
            self._target = human.update(t_next)
            self._label = human.interval
        s.submit(SetHandTarget.of(self._target))

    def rows(self) -> np.ndarray:
        """Every row read so far, Shape (n, len(CHANNELS))."""
        if not self._blocks:
            return np.zeros((0, len(CHANNELS)))
        return np.concatenate(self._blocks)

    def labels(self) -> np.ndarray:
        """Interval label of each row read so far, Shape (n,)."""
        if not self._label_blocks:
            return np.zeros(0, dtype=np.int8)
        return np.concatenate(self._label_blocks)


def run_trial(
    object: str = "partial",
    controller: str = "aci",
    subject: int = 1,
    seed: int = 0,
    path: PathParams | None = None,
    behaviour: HumanBehaviour | None = None,
    population_seed: int = 0,
    session_params: SessionParams | None = None,
    on_step: Callable[[Session], None] | None = None,
    preroll_s: float = 1.0,
    postroll_s: float = 0.5,
) -> TrialResult:
    """Run one headless trial: a fresh session, the virtual human, the metrics.

    Args:
        object: Object preset (``rigid``, ``partial``, ``rope``).
        controller: ``aci`` or ``admittance``.
        subject: Subject id (>= 1), drawn with :func:`make_subject`.
        seed: Trial seed (the repetition; jitters the subject, never the controller).
        path: Path geometry (default :class:`PathParams`).
        behaviour: Human behaviour (default :class:`HumanBehaviour`).
        population_seed: Seed of the subject population.
        session_params: Session parameters; ``object`` and ``controller`` are replaced.
        on_step: Called after every control step (telemetry).
        preroll_s: Time before ``t_s`` [s] (the subject's arm is set and the F/T sensor
            re-tared, holding the robot 0.8 s), >= 0.9 s with the default session.
        postroll_s: Time recorded after ``t_e`` [s], >= 0.

    Returns:
        The :class:`TrialResult`.
    """
    if object not in PRESET_NAMES:
        raise ValueError(f"unknown object {object!r}; valid objects: {', '.join(PRESET_NAMES)}")
    if controller not in CONTROLLER_NAMES:
        raise ValueError(
            f"unknown controller {controller!r}; valid controllers: {', '.join(CONTROLLER_NAMES)}"
        )
    wall0 = time.perf_counter()
    behaviour = HumanBehaviour() if behaviour is None else behaviour
    sp = SessionParams() if session_params is None else session_params
    sp = dataclasses.replace(sp, object=object, controller=controller)
    if preroll_s < sp.retare_settle_s + sp.tare_average_s + 0.1:
        raise ValueError(
            f"preroll_s must be >= {sp.retare_settle_s + sp.tare_average_s + 0.1:.2f} s "
            f"(re-tare after the arm change), got {preroll_s}"
        )
    person = make_subject(subject, population_seed).for_trial(seed)
    session = Session(sp)
    dt = session.control_dt_s
    resets0 = session.resets
    player = PathPlayer(session, person, path, behaviour, preroll_s=preroll_s)
    player.poll()  # submits the arm, the tare and the first target
    for _ in range(round((preroll_s + behaviour.max_trial_s) / dt) + 1):
        session.step()
        if on_step is not None:
            on_step(session)
        player.poll()
        if player.human.done:
            break
    finished = player.human.done
    player.stop()
    for _ in range(round(postroll_s / dt)):
        session.step()
        if on_step is not None:
            on_step(session)
        player.poll()
    human = player.human
    rows, lab = player.rows(), player.labels()
    metrics = {
        "object": object,
        "controller": controller,
        "subject": int(subject),
        "seed": int(seed),
        **_metrics_of_rows(rows, lab, dt),
        "params": _controller_params(session),
    }
    extras = {
        "realignments": human.realignments,
        "align_timeouts": human.timeouts,
        "align_time_s": human.align_time_s,
        "alpha_moving": _moving_alpha(rows, lab),
        "resets": session.resets - resets0,
        "finished": finished,
        "wall_s": time.perf_counter() - wall0,
        "notices": list(session.latest().notices),
    }
    return TrialResult(metrics=metrics, rows=rows, interval=lab, subject=person, extras=extras)


# ----------------------------------------------------------------------------------- files
def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def _write_csv(path: Path, columns: Sequence[str], data: np.ndarray) -> None:
    fmt = ["%d" if c == "interval" else "%.10g" for c in columns]
    np.savetxt(path, data, fmt=fmt, delimiter=",", header=",".join(columns), comments="")


def write_trial(result: TrialResult, out: str | Path) -> list[Path]:
    """Write ``metrics.json``, ``timeseries.csv`` and ``human.csv`` into ``out`` (created).

    Returns:
        The paths written.
    """
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    rows, lab = result.rows, result.interval.astype(float)

    def table(columns: Sequence[str]) -> np.ndarray:
        return np.column_stack([lab if c == "interval" else rows[:, _C[c]] for c in columns])

    paths = [folder / "metrics.json", folder / "timeseries.csv", folder / "human.csv"]
    metrics = {k: result.metrics[k] for k in METRIC_KEYS}
    paths[0].write_text(json.dumps(_json_safe(metrics), indent=2) + "\n")
    _write_csv(paths[1], TIMESERIES_COLUMNS, table(TIMESERIES_COLUMNS))
    _write_csv(paths[2], HUMAN_COLUMNS, table(HUMAN_COLUMNS))
    return paths


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """A trial CSV as ``{column: values}`` (header line, comma separated)."""
    p = Path(path)
    with p.open() as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(header)}


def metrics_from_files(out: str | Path) -> dict[str, Any]:
    """Recompute the metrics of a trial folder from its CSV files (``dt_s`` from metrics.json).

    Returns:
        ``completion_time_s``, ``alignment_m``, ``effort_proxy_n``, ``intervals``.
    """
    folder = Path(out)
    dt = float(json.loads((folder / "metrics.json").read_text())["params"]["dt_s"])
    ts = read_csv(folder / "timeseries.csv")
    hu = read_csv(folder / "human.csv")

    def vec(d: dict[str, np.ndarray], name: str) -> np.ndarray:
        return np.column_stack([d[f"{name}_{a}"] for a in "xyz"])

    return trial_metrics(
        ts["t"],
        ts["interval"],
        ts["alpha"],
        vec(ts, "f"),
        vec(hu, "human_f"),
        vec(hu, "marker_robot"),
        vec(hu, "marker_human"),
        dt,
    )


# ------------------------------------------------------------------------------------- CLI
def _summary_line(result: TrialResult) -> str:
    m = result.metrics
    alphas = " ".join(f"{iv['alpha_mean']:.2f}" for iv in m["intervals"])
    forces = " ".join(f"{iv['force_mean_n']:.1f}" for iv in m["intervals"])
    return (
        f"{m['object']}/{m['controller']} subject {m['subject']} seed {m['seed']}: "
        f"t_c {m['completion_time_s']:.1f} s, D_AM {m['alignment_m']:.3f} m, "
        f"effort {m['effort_proxy_n']:.1f} N, alpha [{alphas}], |F_H| [{forces}] N, "
        f"realignments {result.extras['realignments']} "
        f"(timeouts {result.extras['align_timeouts']}), wall {result.extras['wall_s']:.1f} s"
    )


class _Recorder:
    """``--record``: a rerun recording of the trial (:mod:`app.telemetry`), started at the
    first step (the session is built inside :func:`run_trial`)."""

    def __init__(self, file: Path, path: PathParams, plane_offset_m: float) -> None:
        from ..telemetry.stream import (
            Telemetry,
            TelemetryError,
        )  # ImportError: not available

        self._telemetry_cls, self._error_cls = Telemetry, TelemetryError
        self.file, self.path, self.plane_offset_m = file, path, plane_offset_m
        self.telemetry: Any = None

    def __call__(self, session: Session) -> None:
        if self.telemetry is None:
            start = session.world.human_target
            track = path_waypoints(start, self.path, float(start[2]) + self.plane_offset_m)
            try:
                self.telemetry = self._telemetry_cls(session, track_points=track)
                self.telemetry.start_recording(path=self.file)
            except self._error_cls as error:
                raise RuntimeError(f"cannot record to {self.file}: {error}") from error
        self.telemetry.on_step(session)

    def close(self) -> None:
        if self.telemetry is not None:
            self.telemetry.close()


@dataclasses.dataclass(frozen=True)
class Trial:
    """Run one headless trial of the paper's experiment with a virtual human.

    Writes ``OUT/metrics.json``, ``OUT/timeseries.csv`` and ``OUT/human.csv``.
    """

    object: Annotated[str, tyro.conf.arg(metavar="{rigid,partial,rope}")] = "partial"
    """Carried object preset."""
    controller: Annotated[str, tyro.conf.arg(metavar="{aci,admittance}")] = "aci"
    """Collaborative controller."""
    subject: int = 1
    """Virtual subject id (>= 1)."""
    seed: int = 0
    """Trial seed (the repetition)."""
    out: Path = Path("trial")
    """Output folder."""
    record: Path | None = None
    """Also record the trial to this rerun ``.rrd`` file."""
    scale: float = 1.0
    """Scale of the path (depth, side, band); < 1 for a quick trial."""
    population_seed: int = 0
    """Seed of the subject population."""
    path: PathParams = dataclasses.field(default_factory=PathParams)
    behaviour: HumanBehaviour = dataclasses.field(default_factory=HumanBehaviour)

    def __post_init__(self) -> None:
        if self.object not in PRESET_NAMES:
            raise ValueError(
                f"unknown object {self.object!r}; valid objects: {', '.join(PRESET_NAMES)}"
            )
        if self.controller not in CONTROLLER_NAMES:
            raise ValueError(
                f"unknown controller {self.controller!r}; "
                f"valid controllers: {', '.join(CONTROLLER_NAMES)}"
            )
        if self.subject < 1:
            raise ValueError(f"subject must be >= 1, got {self.subject}")
        if not (math.isfinite(self.scale) and 0 < self.scale <= 3):
            raise ValueError(f"scale must be in (0, 3], got {self.scale}")
        if self.record is not None and Path(self.record).suffix != ".rrd":
            raise ValueError(f"--record needs a .rrd file, got {str(self.record)!r}")

    def _plane_offset_m(self) -> float:
        return make_subject(self.subject, self.population_seed).for_trial(self.seed).plane_offset_m

    def run(self) -> int:
        """Run, write the files, print a summary line; returns the exit status."""
        path = self.path.scaled(self.scale)
        recorder: _Recorder | None = None
        if self.record is not None:
            try:
                recorder = _Recorder(Path(self.record), path, self._plane_offset_m())
            except ImportError as error:
                print(f"cocarry trial: --record is not available ({error})", file=sys.stderr)
                return 2
        try:
            result = run_trial(
                self.object,
                self.controller,
                self.subject,
                self.seed,
                path=path,
                behaviour=self.behaviour,
                population_seed=self.population_seed,
                on_step=recorder,
            )
        finally:
            if recorder is not None:
                recorder.close()
        write_trial(result, self.out)
        print(_summary_line(result), file=sys.stderr)
        if result.extras["resets"] or not result.extras["finished"]:
            print(
                f"cocarry trial: warning: {result.extras['resets']} session reset(s), "
                f"finished={result.extras['finished']}",
                file=sys.stderr,
            )
            return 1
        return 0
