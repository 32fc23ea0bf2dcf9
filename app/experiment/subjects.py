"""Seeded virtual subjects: the population they are drawn from and each trial's jitter.

Subject ``k`` of population ``population_seed`` is drawn with
``numpy.random.default_rng([population_seed, k])`` from :class:`SubjectDistribution` (the
paper's participants: stature 172.4 ± 10.1 cm); a repetition jitters its speed and reaction
with ``default_rng([seed, k, 1])`` (:meth:`SubjectParams.for_trial`), never with the
controller, so both controllers meet the same person (a paired design). The distributions are
listed in docs/experiment.md.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["SubjectDistribution", "SubjectParams", "make_subject"]


@dataclasses.dataclass(frozen=True)
class SubjectParams:
    """One virtual participant (drawn from :class:`SubjectDistribution`)."""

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
