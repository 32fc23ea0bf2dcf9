"""A preallocated per-step record of the closed loop, for telemetry and trial files.

Every control step appends one row of floats (the channels in :data:`CHANNELS`) to a ring
buffer, without allocating. Readers (rerun telemetry, the trial writer, tests) take the rows
they have not seen yet with :meth:`StepLog.since`, as one NumPy block, so they can log whole
columns at once (``rr.send_columns``) instead of one call per scalar.
"""

from __future__ import annotations

import threading

import numpy as np

__all__ = ["CHANNELS", "COLUMN", "StepLog"]

CHANNELS: tuple[str, ...] = (
    "step",
    "t",
    "alpha",
    "f_x",
    "f_y",
    "f_z",
    "v_adm_x",
    "v_adm_y",
    "v_adm_z",
    "v_h_x",
    "v_h_y",
    "v_h_z",
    "v_d_x",
    "v_d_y",
    "v_d_z",
    "x_d_x",
    "x_d_y",
    "x_d_z",
    "x_ee_x",
    "x_ee_y",
    "x_ee_z",
    "base_x",
    "base_y",
    "base_yaw",
    "hand_x",
    "hand_y",
    "hand_z",
    "target_x",
    "target_y",
    "target_z",
    "human_f_x",
    "human_f_y",
    "human_f_z",
    "marker_robot_x",
    "marker_robot_y",
    "marker_robot_z",
    "marker_human_x",
    "marker_human_y",
    "marker_human_z",
    "qp_ok",
    "safety",
    "qdot_0",
    "qdot_1",
    "qdot_2",
    "qdot_3",
    "qdot_4",
    "qdot_5",
    "qdot_6",
    "qdot_7",
    "qdot_8",
)
"""Column names; units: t [s], f [N], v [m/s], x/base/hand/target/markers [m], yaw [rad],
qdot [m/s, rad/s]; ``qp_ok`` 0/1; ``safety`` 0 ok, 1 clamped, 2 protective stop, 3 QP failed."""

COLUMN = {name: i for i, name in enumerate(CHANNELS)}
"""Column index of each channel."""


class StepLog:
    """Ring buffer of per-step rows.

    Args:
        capacity: Rows kept [steps]; older rows are overwritten (30 s at 500 Hz by default).
    """

    def __init__(self, capacity: int = 15_000) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self._buf = np.zeros((capacity, len(CHANNELS)))
        self._capacity = capacity
        self._count = 0  # rows ever written
        self._lock = threading.Lock()
        self.row = np.zeros(len(CHANNELS))
        """The row being filled for the current step; :meth:`commit` appends it."""

    @property
    def count(self) -> int:
        """Rows written since creation (monotonic, also the next row's sequence number)."""
        return self._count

    def commit(self) -> None:
        """Append :attr:`row`."""
        with self._lock:
            self._buf[self._count % self._capacity] = self.row
            self._count += 1

    def since(self, seq: int) -> tuple[np.ndarray, int]:
        """Rows with sequence number ``>= seq`` still in the buffer.

        Returns:
            ``(rows, next_seq)``: rows Shape (n, len(CHANNELS)) (a copy) and the sequence
            number to ask for next time. Rows overwritten before being read are skipped.
        """
        with self._lock:
            end = self._count
            start = max(seq, end - self._capacity, 0)
            n = end - start
            if n <= 0:
                return np.zeros((0, len(CHANNELS))), end
            first = start % self._capacity
            if first + n <= self._capacity:  # no wrap: one slice (a copy)
                return self._buf[first : first + n].copy(), end
            idx = np.arange(start, end) % self._capacity
            return self._buf[idx], end
