"""Parameters of the whole-body controller (:mod:`.whole_body`): gains, weights and limits
with the paper's defaults (sec. IV-C), validated on construction.

Apart from :mod:`.whole_body`, so that the session's parameters (and the command line built
from them) import without mink and its QP solvers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .safety import UR16E_MAX_JOINT_SPEED_RAD_S

__all__ = ["ARM_JOINT_NAMES", "ROBOT_DOF", "WholeBodyParams"]

ROBOT_DOF = 9
"""Degrees of freedom of the robot (qpos = qvel order): ``base_x``, ``base_y``, ``base_yaw``,
then the six arm joints."""
ARM_JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
"""The UR16e's joints, base to wrist."""


def _as_tuple(
    value: float | Sequence[float], n: int, name: str, unit: str, *, allow_zero: bool
) -> tuple[float, ...]:
    """``value`` as ``n`` floats [unit] (a scalar broadcast), each > 0 (>= 0 with
    ``allow_zero``); ValueError names the parameter otherwise."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or {n} values [{unit}], got {value!r}")
    ok = np.all(arr >= 0.0) if allow_zero else np.all(arr > 0.0)
    if not (np.all(np.isfinite(arr)) and ok):
        interval = "[0, inf)" if allow_zero else "(0, inf)"
        raise ValueError(f"{name} must be finite and in {interval} [{unit}], got {value!r}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class WholeBodyParams:
    """Gains, weights and limits of the whole-body controller (paper IV-C defaults).

    Vectors may be given as a scalar (broadcast) or as a sequence; they are stored as tuples.

    Attributes:
        task_gain: Diagonal of K [1/s], > 0, Shape (6,) (x, y, z, rx, ry, rz).
            Default (1, 1, 1, 0.1, 0.1, 0.1).
        task_weight: Diagonal of W1 [-], > 0, Shape (6,). Default 100 · (10, 10, 10, 5, 5, 5).
        damping_weight: Diagonal of W2 [-], > 0, Shape (9,). Default 3 · 1_9.
        posture_weight: Diagonal of W3 [-], >= 0, Shape (9,). Default (0, 0, 0, 1, 1, 1, 1, 1, 1):
            no posture on the base, so the base follows the arm.
        posture_gain: gamma in ``q̇_0 = -gamma ∇‖q_def - q‖²_W3 = 2 gamma W3 (q_def - q)`` [1/s],
            >= 0. Default 0.5 (the arm returns to q_def with a 1 s time constant when free).
        manipulability_threshold: w_0 below which the damping grows [-], > 0. Default 0.04.
        damping_max: k_max, the damping factor at w = 0 [-], >= damping_min. Default 1.0.
        damping_min: k_min, the damping floor for w >= w_0 [-], > 0 (keeps the QP Hessian
            positive definite). Default 0.05.
        max_base_speed_m_s: |q̇| bound of base_x and base_y each [m/s], > 0. Default 1.0
            (a per-joint box, as mink's VelocityLimit: the planar speed can reach √2 × this).
        max_base_yaw_rate_rad_s: |q̇| bound of base_yaw [rad/s], > 0. Default 1.5.
        max_arm_speed_rad_s: |q̇| bounds of the 6 arm joints [rad/s], > 0, Shape (6,).
            Default UR16e: (2.094, 2.094, 3.142, 3.142, 3.142, 3.142).
        position_limit_gain: mink ConfigurationLimit gain in (0, 1]: the fraction of the distance
            to a joint's range that one step may cover. Default 0.95.
        null_space_rcond: Singular values of J at most this × the largest count as zero when
            building the null-space projector, in (0, 1). Default 1e-9.
        qp_primal_tol: daqp's primal feasibility tolerance on Δq [m, rad], in (0, 1e-6].
            Default 1e-12 (daqp's own 1e-6 lets a bound that is ~0 at a joint limit be crossed
            by up to 1e-6 / dt); the solution is also clipped to the box.
        site_name: The end-effector site the primary task controls. Default "ee".
    """

    task_gain: tuple[float, ...] | float = (1.0, 1.0, 1.0, 0.1, 0.1, 0.1)
    task_weight: tuple[float, ...] | float = (1000.0, 1000.0, 1000.0, 500.0, 500.0, 500.0)
    damping_weight: tuple[float, ...] | float = 3.0
    posture_weight: tuple[float, ...] | float = (0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    posture_gain: float = 0.5
    manipulability_threshold: float = 0.04
    damping_max: float = 1.0
    damping_min: float = 0.05
    max_base_speed_m_s: float = 1.0
    max_base_yaw_rate_rad_s: float = 1.5
    max_arm_speed_rad_s: tuple[float, ...] | float = UR16E_MAX_JOINT_SPEED_RAD_S
    position_limit_gain: float = 0.95
    null_space_rcond: float = 1e-9
    qp_primal_tol: float = 1e-12
    site_name: str = "ee"

    def __post_init__(self) -> None:
        def put(name: str, n: int, unit: str, allow_zero: bool = False) -> None:
            value = _as_tuple(getattr(self, name), n, name, unit, allow_zero=allow_zero)
            object.__setattr__(self, name, value)

        put("task_gain", 6, "1/s")
        put("task_weight", 6, "-")
        put("damping_weight", ROBOT_DOF, "-")
        put("posture_weight", ROBOT_DOF, "-", allow_zero=True)
        put("max_arm_speed_rad_s", 6, "rad/s")

        def positive(name: str, unit: str, allow_zero: bool = False) -> None:
            value = float(getattr(self, name))
            good = value >= 0.0 if allow_zero else value > 0.0
            if not (math.isfinite(value) and good):
                interval = "[0, inf)" if allow_zero else "(0, inf)"
                raise ValueError(f"{name} must be finite and in {interval} [{unit}], got {value}")
            object.__setattr__(self, name, value)

        positive("posture_gain", "1/s", allow_zero=True)
        positive("manipulability_threshold", "-")
        positive("damping_min", "-")
        positive("damping_max", "-")
        positive("max_base_speed_m_s", "m/s")
        positive("max_base_yaw_rate_rad_s", "rad/s")
        if self.damping_max < self.damping_min:
            raise ValueError(
                f"damping_max must be >= damping_min (= {self.damping_min}), got {self.damping_max}"
            )
        if not 0.0 < self.position_limit_gain <= 1.0:
            raise ValueError(
                f"position_limit_gain must be in (0, 1], got {self.position_limit_gain}"
            )
        if not 0.0 < self.null_space_rcond < 1.0:
            raise ValueError(f"null_space_rcond must be in (0, 1), got {self.null_space_rcond}")
        if not 0.0 < self.qp_primal_tol <= 1e-6:
            raise ValueError(f"qp_primal_tol must be in (0, 1e-6], got {self.qp_primal_tol}")
        if not isinstance(self.site_name, str) or not self.site_name:
            raise ValueError(f"site_name must be a non-empty site name, got {self.site_name!r}")

    def velocity_limits(self) -> dict[str, float]:
        """Joint name → |q̇| bound [m/s or rad/s], in the form mink's ``VelocityLimit`` takes."""
        limits = {
            "base_x": self.max_base_speed_m_s,
            "base_y": self.max_base_speed_m_s,
            "base_yaw": self.max_base_yaw_rate_rad_s,
        }
        arm_speeds = self.max_arm_speed_rad_s
        assert isinstance(arm_speeds, tuple)  # normalised in __post_init__
        for name, speed in zip(ARM_JOINT_NAMES, arm_speeds, strict=True):
            limits[name] = float(speed)
        return limits
