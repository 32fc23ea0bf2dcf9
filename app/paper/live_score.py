"""The live scoreboard of twin mode: mean ``|F_H|``, robot lag and alignment over a window.

Pure functions of step-log rows (:data:`cocarry.app.core.steplog.CHANNELS`), so the same
figures can be computed from a trial's rows, a replay's or the demo's live log:

* ``force_mean_n``: mean ``|F_H|`` [N], the force the human feels through the object;
* ``lag_m``: the *robot lag* [m], the mean distance between where the robot's end effector
  is and where it would be if it were rigidly attached to the human's hand at the offset of
  the reference row: ``mean_i |x_ee_i - (hand_i + (x_ee_ref - hand_ref))|``. A robot that
  follows the hand perfectly (as the two ends of a rigid rod would) has lag 0; one that stays
  put while the hand moves 0.3 m has lag 0.3 m;
* ``alignment_m``: D_AM (the paper's eq. 7, :func:`~cocarry.app.paper.metrics.alignment_dam`)
  of the object's markers over the window, with the reference row's markers as the start
  markers.

The reference row is the first row of the current run (the home pose after a reset), so
both worlds of twin mode are measured against the same pose.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..core.steplog import COLUMN
from .metrics import alignment_dam

__all__ = ["LIVE_WINDOW_S", "LiveScore", "live_score", "robot_lag_m", "window_rows"]

LIVE_WINDOW_S = 10.0
"""Default window of the live scoreboard [s of simulated time]."""

_C = COLUMN
_F = slice(_C["f_x"], _C["f_z"] + 1)
_EE = slice(_C["x_ee_x"], _C["x_ee_z"] + 1)
_HAND = slice(_C["hand_x"], _C["hand_z"] + 1)
_MARKER_ROBOT = slice(_C["marker_robot_x"], _C["marker_robot_z"] + 1)
_MARKER_HUMAN = slice(_C["marker_human_x"], _C["marker_human_z"] + 1)


@dataclasses.dataclass(frozen=True)
class LiveScore:
    """One world's figures over a window (NaN when the window holds no row).

    Attributes:
        force_mean_n: Mean ``|F_H|`` [N].
        lag_m: Mean robot lag [m] (see the module docstring).
        alignment_m: D_AM-style alignment [m].
        duration_s: Simulated time the window covers [s].
    """

    force_mean_n: float
    lag_m: float
    alignment_m: float
    duration_s: float

    def cells(self) -> tuple[str, str, str]:
        """``("3.1", "0.042", "0.018")``: force [N], lag [m], alignment [m] (``?`` for a
        figure not known yet)."""

        def fmt(value: float, digits: int) -> str:
            return f"{value:.{digits}f}" if math.isfinite(value) else "?"

        return fmt(self.force_mean_n, 1), fmt(self.lag_m, 3), fmt(self.alignment_m, 3)

    def text(self) -> str:
        """``|F_H| 3.1 N · lag 0.042 m · D_AM 0.018 m``."""
        force, lag, alignment = self.cells()
        return f"|F_H| {force} N · lag {lag} m · D_AM {alignment} m"


def robot_lag_m(
    p_world_ee: np.ndarray, p_world_hand: np.ndarray, offset_ee_hand: np.ndarray
) -> float:
    """Mean distance [m] between the end effector and the hand plus a rigid offset.

    Args:
        p_world_ee: End-effector position per row [m], Shape (n >= 1, 3).
        p_world_hand: Hand position per row [m], Shape (n, 3).
        offset_ee_hand: ``x_ee - hand`` of the rigid attachment [m], Shape (3,).

    Raises:
        ValueError: Shapes that do not match.
    """
    ee = np.asarray(p_world_ee, dtype=float)
    hand = np.asarray(p_world_hand, dtype=float)
    if ee.ndim != 2 or ee.shape[1] != 3 or ee.shape != hand.shape or len(ee) == 0:
        raise ValueError(f"positions must be Shape (n >= 1, 3) each, got {ee.shape}, {hand.shape}")
    gap = ee - hand - np.asarray(offset_ee_hand, dtype=float).reshape(3)
    return float(np.linalg.norm(gap, axis=1).mean())


def window_rows(rows: np.ndarray, window_s: float = LIVE_WINDOW_S) -> np.ndarray:
    """The rows of the last ``window_s`` [s] of simulated time (by the ``t`` column), i.e.
    those with ``t > t_last - window_s``; ``rows`` Shape (n, len(CHANNELS))."""
    if window_s <= 0 or not math.isfinite(window_s):
        raise ValueError(f"window_s must be a positive number of seconds, got {window_s}")
    if len(rows) == 0:
        return rows
    t = rows[:, _C["t"]]
    return rows[t > t[-1] - window_s]


def live_score(
    rows: np.ndarray, reference: np.ndarray, window_s: float = LIVE_WINDOW_S
) -> LiveScore:
    """The figures of the last ``window_s`` [s] of ``rows`` against the ``reference`` row.

    Args:
        rows: Step-log rows, oldest first, Shape (n, len(CHANNELS)); n may be 0.
        reference: The row whose EE-hand offset and markers stand for the rigid grasp (the
            first row of the run), Shape (len(CHANNELS),).
        window_s: Window length [s].
    """
    last = window_rows(np.asarray(rows, dtype=float), window_s)
    if len(last) == 0:
        return LiveScore(math.nan, math.nan, math.nan, 0.0)
    ref = np.asarray(reference, dtype=float)
    force = float(np.linalg.norm(last[:, _F], axis=1).mean())
    lag = robot_lag_m(last[:, _EE], last[:, _HAND], ref[_EE] - ref[_HAND])
    alignment = alignment_dam(
        last[:, _MARKER_ROBOT], last[:, _MARKER_HUMAN], ref[_MARKER_ROBOT], ref[_MARKER_HUMAN]
    )
    t = last[:, _C["t"]]
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    return LiveScore(force, lag, alignment, float(t[-1] - t[0] + dt))
