"""One row of the :class:`~.steplog.StepLog` per control step, read from a world's ``MjData``.

:class:`StepRecorder` keeps live views of what a row holds (end effector, base, hand, target,
the human arm's force, the markers) and writes the step's row from them, the step's ``F_H``
and reference, either with one numpy ``concatenate`` or with one call of the compiled
:func:`.step_kernel.record_row` (the same values: ``tests/test_step_kernel.py``). Also the
view helpers the session binds ``MjData`` with.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from .steplog import COLUMN, StepLog

__all__ = ["StepRecorder", "contiguous_view", "run_start"]

_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False
_RECORD_LAYOUT = (
    ("step", 1), ("t", 1), ("alpha", 1), ("f_x", 3), ("v_adm_x", 3), ("v_h_x", 3), ("v_d_x", 3),
    ("x_d_x", 3), ("x_ee_x", 3), ("base_x", 3), ("hand_x", 3), ("target_x", 3),
    ("human_f_x", 3), ("marker_robot_x", 3), ("marker_human_x", 3), ("qp_ok", 1),
    ("safety", 1), ("qdot_0", 9),
)  # fmt: skip
"""The order in which a row is written (first channel, size): :meth:`StepRecorder.record`'s
parts and :func:`.step_kernel.record_row`'s writes."""


def _check_record_layout() -> None:
    offset = 0
    for name, size in _RECORD_LAYOUT:
        if COLUMN[name] != offset:
            raise RuntimeError(f"StepRecorder writes {name!r} at {offset}, the log has it at "
                               f"{COLUMN[name]}: update _RECORD_LAYOUT and record_row")  # fmt: skip
        offset += size
    if offset != len(COLUMN):
        raise RuntimeError(f"StepRecorder writes {offset} channels, the log has {len(COLUMN)}")


_check_record_layout()


def as_index(adr: np.ndarray) -> slice | np.ndarray:
    """``adr`` as a slice when it is a contiguous ascending run (a slice gives a view and
    indexes ≈ 5x faster than the index array), else the array itself."""
    a = np.asarray(adr, dtype=int)
    if a.size and np.array_equal(a, np.arange(a[0], a[0] + a.size)):
        return slice(int(a[0]), int(a[0]) + a.size)
    return a


def run_start(adr: np.ndarray, what: str) -> int:
    """The first address of the contiguous run ``adr`` (ValueError naming ``what`` if not)."""
    index = as_index(adr)
    if not isinstance(index, slice):
        raise ValueError(f"{what} must be contiguous in the world model, got {list(adr)}")
    return int(index.start)


def contiguous_view(base: np.ndarray, adr: np.ndarray, what: str) -> np.ndarray:
    """A live view ``base[adr]``; ``adr`` must be a contiguous run (fancy indexing copies)."""
    start = run_start(adr, what)
    return base[start : start + len(adr)]


class StepRecorder:
    """Writes a session's step rows.

    Args:
        log: The log whose :attr:`~.steplog.StepLog.row` is filled and committed.
        data: The world's data (rebuild the recorder with the world).
        ids: The world's index tables (``site_ee``, the markers, ``robot_qpos_adr``).
        human: The world's human arm (``qpos_adr``, ``actuators``).
        qdot: The session's safe command buffer [m/s, rad/s], Shape (9,) (read each step).
        kernel: :mod:`.step_kernel`, or None for the numpy path.
    """

    def __init__(
        self, log: StepLog, data: mujoco.MjData, ids: Any, human: Any, qdot: np.ndarray,
        kernel: Any = None,
    ) -> None:  # fmt: skip
        self._log, self._data, self._qdot, self._kernel = log, data, qdot, kernel
        d = data
        self._x_ee = d.site_xpos[ids.site_ee]
        self._flags = np.zeros(2)  # qp_ok, safety code
        self._parts: list[np.ndarray] = [
            _ZERO3, _ZERO3, _ZERO3, _ZERO3, self._x_ee,  # F_H, v_adm, v_h, v_d, x_d
            self._x_ee,
            contiguous_view(d.qpos, ids.robot_qpos_adr[:3], "the base's qpos"),
            contiguous_view(d.qpos, human.qpos_adr, "the human hand's qpos"),
            contiguous_view(d.ctrl, human.actuators, "the human arm's actuators"),
            contiguous_view(d.actuator_force, human.actuators, "the human arm's actuators"),
            d.site_xpos[ids.site_marker_robot], d.site_xpos[ids.site_marker_human],
            self._flags, qdot,
        ]  # fmt: skip
        self._tail = log.row[3:]
        self._index = np.array(
            [
                ids.site_ee, ids.site_marker_robot, ids.site_marker_human,
                run_start(ids.robot_qpos_adr[:3], "the base's qpos"),
                run_start(human.qpos_adr, "the human hand's qpos"),
                run_start(human.actuators, "the human arm's actuators"),
                run_start(human.actuators, "the human arm's actuators"),
            ],
            dtype=np.int64,
        )  # fmt: skip
        """:data:`.step_kernel.RECORD_INDEX` of this world."""
        self._zero3 = np.zeros(3)  # writable (a read-only array is another numba signature)
        self._site_xpos, self._qpos = d.site_xpos, d.qpos
        self._ctrl, self._actuator_force = d.ctrl, d.actuator_force

    def record(self, step: int, f_h: np.ndarray, ref: Any, qp_ok: bool, safety_code: float) -> None:
        """Write and commit the row of control step ``step``: ``f_h`` [N], Shape (3,); ``ref``
        the collaborative controller's reference (None before the first control step: zeros,
        and x_d = x_ee); the QP's success; the safety state's code."""
        if ref is not None:
            v_adm, v_h, v_d, p_d, alpha = ref.v_adm, ref.v_h, ref.v_d, ref.p_world_d, ref.alpha
        else:
            v_adm = v_h = v_d = self._zero3
            p_d, alpha = self._x_ee, 0.0
        row = self._log.row
        if self._kernel is not None:
            self._kernel.record_row(
                row, step, self._data.time, alpha, f_h, v_adm, v_h, v_d, p_d,
                self._site_xpos, self._qpos, self._ctrl, self._actuator_force, self._index,
                1.0 if qp_ok else 0.0, safety_code, self._qdot,
            )  # fmt: skip
        else:
            # One concatenate of the bound groups into row[3:] (a slice assignment per
            # channel group cost ≈ 20 µs per step, a concatenate of a new tuple ≈ 7 µs).
            parts = self._parts
            parts[0], parts[1], parts[2], parts[3], parts[4] = f_h, v_adm, v_h, v_d, p_d
            flags = self._flags
            flags[0] = qp_ok
            flags[1] = safety_code
            np.concatenate(parts, out=self._tail)
            row[0] = step
            row[1] = self._data.time
            row[2] = alpha
        self._log.commit()
