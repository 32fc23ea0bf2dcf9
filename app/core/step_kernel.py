r"""The session's per-step bookkeeping as compiled functions (numba, cached on disk).

With ``SessionParams.kernel == "numba"`` :class:`~.session.Session` calls

* :func:`set_points` after the safety monitor: the base's velocity set-points and the arm
  servos' integrated ``q_des`` (anti wind-up, joint range) and ``ctrl``;
* :func:`check_state` after ``mj_step`` (:class:`~.watchdog.DivergenceWatch`): whether the
  state is finite, its largest joint speed and whether MuJoCo counted a new warning;
* :func:`record_row` last (:class:`~.steprecord.StepRecorder`): the step's row of the
  :class:`~.steplog.StepLog`, read straight from ``MjData``'s arrays and the reference.

Each does what the Python path does with a dozen numpy calls (``Session._set_points``,
``DivergenceWatch``'s checks, ``StepRecorder.record``), as loops in one call, with the same
floating-point operations in the same order (``tests/test_step_kernel.py`` compares the
paths). Python keeps what is not arithmetic: the messages, the reset after a divergence, the
log's lock. NaN propagates as through numpy's ``maximum``/``minimum``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "RECORD_INDEX",
    "check_state",
    "record_row",
    "set_points",
    "warm_up",
]

RECORD_INDEX = (
    "site_ee",
    "site_marker_robot",
    "site_marker_human",
    "base_qpos",
    "hand_qpos",
    "target_ctrl",
    "arm_force",
)
"""What :func:`record_row`'s ``index`` holds, in order: three site ids, then the first
address of the base's qpos, the hand's qpos, the human arm's ctrl and its actuator forces."""

_ANTI_WINDUP_RAD = 0.1
"""How far an arm servo's set-point may run ahead of its joint [rad]."""


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _maximum(a: float, b: float) -> float:
    """``np.maximum`` of two floats (NaN if either is)."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _minimum(a: float, b: float) -> float:
    """``np.minimum`` of two floats (NaN if either is)."""
    if a != a or b != b:
        return a + b
    return a if a <= b else b


@njit(cache=True, nogil=True, error_model="numpy")
def set_points(
    qdot: np.ndarray,
    dt: float,
    q_arm: np.ndarray,
    q_des: np.ndarray,
    arm_lo: np.ndarray,
    arm_hi: np.ndarray,
    kv_kp: np.ndarray,
    base_ctrl: np.ndarray,
    arm_ctrl: np.ndarray,
) -> None:
    r"""Actuator set-points for the whole-body command over one control period.

    Args:
        qdot: Safe whole-body command [m/s, rad/s], Shape (9,).
        dt: Control period [s].
        q_arm: The arm's joint positions [rad], Shape (6,) (a view of ``qpos``).
        q_des: The servos' set-points [rad], Shape (6,); advanced in place:
            :math:`q_{des} \leftarrow \mathrm{clip}(q_{des} + \dot q\,dt,\ q \pm 0.1,\ range)`.
        arm_lo, arm_hi: The arm joints' range [rad], Shape (6,) each.
        kv_kp: The servos' ``kv / kp`` [s], Shape (6,).
        base_ctrl: Written: the base's velocity set-points ``qdot[:3]`` (a view of ``ctrl``).
        arm_ctrl: Written: :math:`q_{des} + (k_v / k_p)\,\dot q` (a view of ``ctrl``).
    """
    for i in range(3):
        base_ctrl[i] = qdot[i]
    for j in range(6):
        qd = qdot[3 + j]
        x = q_des[j] + qd * dt
        x = _maximum(x, q_arm[j] - _ANTI_WINDUP_RAD)
        x = _minimum(x, q_arm[j] + _ANTI_WINDUP_RAD)
        x = _maximum(x, arm_lo[j])
        x = _minimum(x, arm_hi[j])
        q_des[j] = x
        arm_ctrl[j] = x + kv_kp[j] * qd


@njit(cache=True, nogil=True, error_model="numpy")
def check_state(
    qpos: np.ndarray,
    qvel: np.ndarray,
    warn_number: np.ndarray,
    warn0: np.ndarray,
    speed_limit: float,
) -> tuple[bool, float, bool]:
    r"""The divergence checks of one control period.

    Args:
        qpos, qvel: The whole state [m, rad], [m/s, rad/s].
        warn_number: MuJoCo's warning counters (``data.warning.number``), int.
        warn0: The counters at the last rebase, same shape.
        speed_limit: Bound on every :math:`|\dot q_i|` [m/s, rad/s].

    Returns:
        ``(finite, vmax, new_warning)``: whether :math:`q \cdot q` is finite; an upper bound
        of :math:`\max_i |\dot q_i|` (:math:`\sqrt{\dot q \cdot \dot q}` while that is within
        the limit, else the maximum itself); whether a counter grew.
    """
    v2 = 0.0
    for i in range(qvel.size):
        v2 += qvel[i] * qvel[i]
    if v2 <= speed_limit * speed_limit:
        vmax = math.sqrt(v2)
    else:
        vmax = 0.0
        for i in range(qvel.size):
            a = abs(qvel[i])
            if a != a:
                vmax = a
                break
            if a > vmax:
                vmax = a
    q2 = 0.0
    for i in range(qpos.size):
        q2 += qpos[i] * qpos[i]
    new_warning = False
    for i in range(warn_number.size):
        if warn_number[i] > warn0[i]:
            new_warning = True
    return math.isfinite(q2), vmax, new_warning


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _put(row: np.ndarray, o: int, src: np.ndarray, start: int, n: int) -> int:
    for i in range(n):
        row[o + i] = src[start + i]
    return o + n


@njit(cache=True, nogil=True, error_model="numpy")
def record_row(
    row: np.ndarray,
    step: int,
    t: float,
    alpha: float,
    f_h: np.ndarray,
    v_adm: np.ndarray,
    v_h: np.ndarray,
    v_d: np.ndarray,
    p_world_d: np.ndarray,
    site_xpos: np.ndarray,
    qpos: np.ndarray,
    ctrl: np.ndarray,
    actuator_force: np.ndarray,
    index: np.ndarray,
    qp_ok: float,
    safety_code: float,
    qdot: np.ndarray,
) -> None:
    """The step's row of the step log, in ``steplog.CHANNELS`` order (the layout
    :mod:`.steprecord` checks at import).

    Args:
        row: Written, Shape (len(CHANNELS),).
        step, t, alpha: Step number, time [s], alpha [-].
        f_h, v_adm, v_h, v_d, p_world_d: The step's F_H [N] and reference [m/s, m], Shape (3,).
        site_xpos, qpos, ctrl, actuator_force: ``MjData``'s arrays (site_xpos Shape (nsite, 3)).
        index: :data:`RECORD_INDEX`, int, Shape (7,).
        qp_ok, safety_code: 1/0 and the safety state's code.
        qdot: The safe whole-body command [m/s, rad/s], Shape (9,).
    """
    row[0] = step
    row[1] = t
    row[2] = alpha
    o = _put(row, 3, f_h, 0, 3)
    o = _put(row, o, v_adm, 0, 3)
    o = _put(row, o, v_h, 0, 3)
    o = _put(row, o, v_d, 0, 3)
    o = _put(row, o, p_world_d, 0, 3)
    x_ee = site_xpos[index[0]]
    o = _put(row, o, x_ee, 0, 3)
    o = _put(row, o, qpos, index[3], 3)
    o = _put(row, o, qpos, index[4], 3)
    o = _put(row, o, ctrl, index[5], 3)
    o = _put(row, o, actuator_force, index[6], 3)
    o = _put(row, o, site_xpos[index[1]], 0, 3)
    o = _put(row, o, site_xpos[index[2]], 0, 3)
    row[o] = qp_ok
    row[o + 1] = safety_code
    _put(row, o + 2, qdot, 0, 9)


def warm_up() -> None:
    """Compile (or load from the cache) every function on a small problem."""
    z3, z6, z9 = np.zeros(3), np.zeros(6), np.zeros(9)
    set_points(z9, 0.002, z6, np.zeros(6), -np.ones(6), np.ones(6), z6, z3.copy(), z6.copy())
    warn = np.zeros(16, dtype=np.int32)[::2]  # data.warning.number is a strided view
    check_state(z9, z9, warn, warn.copy(), 1.0)
    index = np.zeros(len(RECORD_INDEX), dtype=np.int64)
    record_row(
        np.zeros(50), 0, 0.0, 0.0, z3, z3, z3, z3, z3, np.zeros((1, 3)), z9, z9, z9, index,
        1.0, 0.0, z9,
    )  # fmt: skip
