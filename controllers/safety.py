r"""Safety monitor between the whole-body QP and the actuators (paper IV-B: "mobile base
velocities and the arm forces were constantly monitored and limited").

Per control step, on the whole-body joint velocity command
:math:`\dot q = [\dot x_b, \dot y_b, \dot\theta_b, \dot q_1 \dots \dot q_6]`:

* **Clamp:** the whole vector is scaled by one factor so every limit holds (base planar speed
  norm, yaw rate, each arm joint); the direction is kept, so the end-effector keeps the path the
  QP asked for, only slower (per-joint clipping would bend it).
* **Controlled stop:** when :math:`|F_H|` exceeds ``max_force_n`` (or is not finite), the QP
  fails or the command is not finite, the output ramps to zero, direction kept, each group's
  change bounded by its ``stop_decel_* · dt`` (≤ 0.5 s with the defaults).
* **Recovery with hysteresis:** released once :math:`|F_H|` < ``release_force_n`` with the QP
  succeeding for ``release_hold_s`` without interruption; the output then ramps back up to the
  clamped command ("recovering") with the same bounds.

Every output lies within the limits: outputs are convex combinations of clamped commands and
zero, and the limit sets are convex. The clamp factor and the proofs: ``docs/control.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
import numpy.typing as npt

from .clamp import clamp_scale
from .kernels import check_kernel

__all__ = [
    "UR16E_MAX_JOINT_SPEED_RAD_S",
    "SafetyMonitor",
    "SafetyOutput",
    "SafetyParams",
    "SafetyState",
]

UR16E_MAX_JOINT_SPEED_RAD_S: tuple[float, float, float, float, float, float] = (
    2.094,
    2.094,
    3.142,
    3.142,
    3.142,
    3.142,
)
"""UR16e joint speed limits [rad/s]: shoulder_pan, shoulder_lift 120°/s; elbow, wrists 180°/s."""

SafetyState = Literal["ok", "clamped", "protective_stop", "qp_failed", "recovering"]
"""``ok``: passed through; ``clamped``: scaled to the limits; ``protective_stop``: stopping or
stopped for force; ``qp_failed``: stopping or stopped because the QP failed or its command was
not finite; ``recovering``: ramping back up to the command after a released stop."""

_STOP_STATES = ("protective_stop", "qp_failed")
_PASSING_STATES = ("ok", "clamped")
_ZERO9 = np.zeros(9)
_ZERO9.flags.writeable = False


def _six(value: float | tuple[float, ...], name: str, unit: str) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(6, float(arr))
    if arr.shape != (6,) or not (np.all(np.isfinite(arr)) and np.all(arr > 0.0)):
        raise ValueError(f"{name} must be a scalar or 6 values in (0, inf) [{unit}], got {value!r}")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class SafetyParams:
    """Limits of the safety monitor.

    Attributes:
        max_force_n: |F_H| above which a protective stop starts [N], in (0, inf). Default 150.
        release_force_n: |F_H| below which a stop may be released [N], in [0, max_force_n)
            (hysteresis). Default 75 N: far above the ≈ 20 N of normal co-carrying, well below
            the trip level.
        release_hold_s: How long the release condition must hold without interruption [s],
            in [0, 60]. Default 1.0 s.
        max_base_speed_m_s: Planar base speed limit ||(ẋ_b, ẏ_b)|| [m/s], > 0. Default 1.0.
        max_base_yaw_rate_rad_s: Base yaw rate limit [rad/s], > 0. Default 1.5.
        max_joint_speed_rad_s: Arm joint speed limits [rad/s], 6 values (or a scalar) > 0.
            Default UR16e: (2.094, 2.094, 3.142, 3.142, 3.142, 3.142).
        stop_decel_base_m_s2: Bound on the planar base deceleration during a stop and
            acceleration while recovering [m/s²], > 0. Default 2.0 (1 m/s stops in 0.5 s).
        stop_decel_yaw_rad_s2: Same for the base yaw [rad/s²], > 0. Default 3.0.
        stop_decel_joint_rad_s2: Same per arm joint [rad/s²], 6 values (or a scalar) > 0.
            Default 10 (a wrist at 3.14 rad/s stops in 0.31 s).
    """

    max_force_n: float = 150.0
    release_force_n: float = 75.0
    release_hold_s: float = 1.0
    max_base_speed_m_s: float = 1.0
    max_base_yaw_rate_rad_s: float = 1.5
    max_joint_speed_rad_s: tuple[float, ...] | float = UR16E_MAX_JOINT_SPEED_RAD_S
    stop_decel_base_m_s2: float = 2.0
    stop_decel_yaw_rad_s2: float = 3.0
    stop_decel_joint_rad_s2: tuple[float, ...] | float = 10.0

    def __post_init__(self) -> None:
        positive = (
            ("max_force_n", "N"),
            ("max_base_speed_m_s", "m/s"),
            ("max_base_yaw_rate_rad_s", "rad/s"),
            ("stop_decel_base_m_s2", "m/s²"),
            ("stop_decel_yaw_rad_s2", "rad/s²"),
        )
        for name, unit in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be in (0, inf) [{unit}], got {value}")
        if not (math.isfinite(self.release_force_n) and self.release_force_n >= 0.0):
            raise ValueError(
                f"release_force_n must be in [0, max_force_n) [N], got {self.release_force_n}"
            )
        if not self.release_force_n < self.max_force_n:
            raise ValueError(
                f"release_force_n must be in [0, max_force_n = {self.max_force_n}) [N] "
                f"(hysteresis), got {self.release_force_n}"
            )
        if not (math.isfinite(self.release_hold_s) and 0.0 <= self.release_hold_s <= 60.0):
            raise ValueError(f"release_hold_s must be in [0, 60] [s], got {self.release_hold_s}")
        object.__setattr__(
            self,
            "max_joint_speed_rad_s",
            _six(self.max_joint_speed_rad_s, "max_joint_speed_rad_s", "rad/s"),
        )
        object.__setattr__(
            self,
            "stop_decel_joint_rad_s2",
            _six(self.stop_decel_joint_rad_s2, "stop_decel_joint_rad_s2", "rad/s²"),
        )


class SafetyOutput(NamedTuple):
    """Result of one :meth:`SafetyMonitor.filter` call.

    Attributes:
        qdot: Safe whole-body velocity [base_x, base_y, base_yaw, 6 arm] (m/s, rad/s),
            Shape (9,) (a new array).
        state: See :data:`SafetyState`.
        reason: Why the state is not ``ok`` (empty when ``ok``).
    """

    qdot: np.ndarray
    state: SafetyState
    reason: str


class SafetyMonitor:
    """Clamps, stops and recovers the whole-body velocity command (see the module docstring).

    Args:
        params: Limits.
    """

    def __init__(self, params: SafetyParams | None = None, kernel: str = "numba") -> None:
        check_kernel(kernel)
        self.kernel = kernel
        """``numba``: the step with nothing to stop or release (``ok``/``clamped``, no trip)
        runs in :func:`.safety_kernel.pass_command`; ``python``: all in Python."""
        self._params = SafetyParams() if params is None else params
        self._out = np.zeros(9)
        self._spare = np.zeros(9)  # filter_into's out for filter (which returns a copy)
        self._state: SafetyState = "ok"
        self._reason = ""
        self._clear_s = 0.0
        self._set_limits()

    def _set_limits(self) -> None:
        p = self._params
        self._qmax = np.array(p.max_joint_speed_rad_s, dtype=float)
        self._amax = np.array(p.stop_decel_joint_rad_s2, dtype=float)
        self._limits = np.array(
            [p.max_base_speed_m_s, p.max_base_yaw_rate_rad_s, *p.max_joint_speed_rad_s]  # type: ignore[misc]
        )
        """What :func:`clamp_scale` reads: base speed [m/s], yaw rate [rad/s], 6 joints [rad/s]."""

    @property
    def params(self) -> SafetyParams:
        """Current limits."""
        return self._params

    @property
    def state(self) -> SafetyState:
        """State after the last call."""
        return self._state

    @property
    def qdot(self) -> np.ndarray:
        """Last output, Shape (9,) (a copy)."""
        return self._out.copy()

    @property
    def is_stopped(self) -> bool:
        """Whether a stop is active and the output has reached zero."""
        return self._state in _STOP_STATES and not np.any(self._out)

    def set_params(self, params: SafetyParams) -> None:
        """Change the limits at runtime (the state machine and last output are kept).

        Args:
            params: New limits.
        """
        self._params = params
        self._set_limits()

    def reset(self) -> None:
        """Back to ``ok`` with a zero last output (e.g. when a session restarts)."""
        self._out.fill(0.0)
        self._state = "ok"
        self._reason = ""
        self._clear_s = 0.0

    # ------------------------------------------------------------------ helpers
    def _clamp(self, cmd: np.ndarray) -> tuple[np.ndarray, str]:
        """Uniformly scaled command within all speed limits, and why it was scaled."""
        s, which, speed = clamp_scale(cmd, self._limits)
        if s < 1.0:
            return cmd * s, self._clamp_reason(s, which, speed)
        return cmd, ""

    def _clamp_reason(self, s: float, which: int, speed: float) -> str:
        """Why :func:`clamp_scale` scaled the command by ``s`` (``which`` limit, at ``speed``)."""
        p = self._params
        if which == 1:
            why = f"base speed {speed:.3g} m/s > {p.max_base_speed_m_s:.3g} m/s"
        elif which == 2:
            why = f"base yaw rate {speed:.3g} rad/s > {p.max_base_yaw_rate_rad_s:.3g} rad/s"
        else:
            j = which - 3
            why = f"arm joint {j + 1} speed {speed:.3g} rad/s > {self._qmax[j]:.4g}"
        return f"{why}: command scaled by {s:.3f}"

    def _approach(self, target: np.ndarray, dt: float) -> bool:
        """Move the output towards ``target`` along the segment, per-group rate bounded.

        Returns:
            Whether the target was reached.
        """
        p = self._params
        diff = target - self._out
        f = 1.0
        db = math.hypot(diff[0], diff[1])
        if db > 0.0:
            f = min(f, p.stop_decel_base_m_s2 * dt / db)
        dy = abs(diff[2])
        if dy > 0.0:
            f = min(f, p.stop_decel_yaw_rad_s2 * dt / dy)
        dj = np.abs(diff[3:])
        moving = dj > 0.0
        if np.any(moving):
            f = min(f, float(np.min(self._amax[moving] * dt / dj[moving])))
        if f >= 1.0:
            self._out[:] = target
            return True
        self._out += f * diff
        return False

    # ------------------------------------------------------------------ per step
    def filter(
        self, qdot_cmd: npt.ArrayLike, force_norm_n: float, qp_ok: bool, dt: float
    ) -> SafetyOutput:
        """Make one whole-body velocity command safe.

        Args:
            qdot_cmd: Command from the QP [base_x, base_y, base_yaw, 6 arm] (m/s, rad/s),
                Shape (9,).
            force_norm_n: |F_H|, the human force magnitude [N] (after tare).
            qp_ok: Whether the QP solved this step.
            dt: Control period [s], > 0.

        Returns:
            The safe command, the state and the reason.
        """
        state = self.filter_into(qdot_cmd, force_norm_n, qp_ok, dt, self._spare)
        return SafetyOutput(self._out.copy(), state, self._reason)

    def filter_into(
        self, qdot_cmd: npt.ArrayLike, force_norm_n: float, qp_ok: bool, dt: float, out: np.ndarray
    ) -> SafetyState:
        """:meth:`filter` writing the safe command into ``out`` (Shape (9,), float) instead of
        a new array: the per-step call of a control loop. The reason is :attr:`reason`.

        Returns:
            The state (see :data:`SafetyState`).
        """
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 [s], got {dt}")
        cmd = np.asarray(qdot_cmd, dtype=float)
        if cmd.shape != (9,):
            raise ValueError(f"qdot_cmd must have shape (9,), got {cmd.shape}")
        p = self._params
        force = float(force_norm_n)
        if self.kernel == "numba" and self._state in _PASSING_STATES:
            step = _KERNEL[0] if _KERNEL else _load_kernel()
            passed, s, which, speed = step(
                cmd, force, qp_ok, self._limits, p.max_force_n, self._out
            )
            if passed:
                self._state = "clamped" if s < 1.0 else "ok"
                self._reason = self._clamp_reason(s, which, speed) if s < 1.0 else ""
                out[:] = self._out
                return self._state
        c = cmd.tolist()
        # A sum of floats is finite iff all are (short of an overflow past 1e308: not a sane
        # command either).
        cmd_ok = math.isfinite(sum(c))

        trip: SafetyState | None = None
        if not math.isfinite(force):
            trip, why = "protective_stop", f"force reading not finite ({force})"
        elif force > p.max_force_n:
            trip, why = "protective_stop", f"|F_H| {force:.1f} N > {p.max_force_n:.1f} N"
        elif not qp_ok:
            trip, why = "qp_failed", "whole-body QP failed"
        elif not cmd_ok:
            trip, why = "qp_failed", "joint velocity command not finite"
        else:
            why = ""
        if trip is not None:
            if self._state not in _STOP_STATES or trip == "protective_stop":
                self._state = trip
                self._reason = why
            self._clear_s = 0.0

        if self._state in _STOP_STATES:
            if trip is None and force < p.release_force_n:
                self._clear_s += dt
            else:
                self._clear_s = 0.0
            # (1e-9 s slack so that e.g. 500 steps of 2 ms count as 1 s despite rounding)
            if trip is not None or self._clear_s < p.release_hold_s - 1e-9:
                self._approach(_ZERO9, dt)
                out[:] = self._out
                return self._state
            self._state = "recovering"
            self._reason = f"released after {self._clear_s:.2f} s below {p.release_force_n} N"

        target, clamp_why = self._clamp(cmd)
        if self._state == "recovering":
            if not self._approach(target, dt):
                out[:] = self._out
                return self._state
        else:
            self._out[:] = target
        self._state = "clamped" if clamp_why else "ok"
        self._reason = clamp_why
        out[:] = self._out
        return self._state

    @property
    def reason(self) -> str:
        """Why the state after the last call is not ``ok`` (empty when ``ok``)."""
        return self._reason


_KERNEL: list[Any] = []
""":func:`.safety_kernel.pass_command` once loaded (:func:`_load_kernel`)."""


def _load_kernel() -> Any:
    """Import the compiled step on first use (numba loads LLVM), keep it in :data:`_KERNEL`."""
    from .safety_kernel import pass_command

    _KERNEL.append(pass_command)
    return pass_command
