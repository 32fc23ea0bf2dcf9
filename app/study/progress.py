"""Progress of the hand along the paper's path, and the interval each step-log row belongs to.

The hand is compared in *gizmo coordinates*: the hand position plus its rest offset from the
target (the arm sags by the weight it holds, about 1 cm), so the drawn track, the gizmo and the
test agree. A run starts at the first step whose hand lies farther than ``start_zone_m`` from
the start (after having been inside it). A corner counts as reached when the hand comes within
``reach_m`` of it; the next sub-movement starts when the hand leaves that zone, so the dwell
(judging, realigning) at a corner belongs to the interval that ends there, as in the
experiment's virtual trials. The run ends at the step where the hand reaches the last corner.
"""

from __future__ import annotations

import numpy as np

from ..paper.path import MOVEMENT_INTERVAL, MOVEMENT_NAMES

__all__ = ["PathProgress"]


class PathProgress:
    """Where a hand is along the path: started, the sub-movement under way, done.

    Args:
        waypoints: Corner points [m], Shape (7, 3)
            (:func:`~cocarry.app.paper.path.path_waypoints`).
        reach_m: A corner is reached within this distance [m].
        start_zone_m: The hand has started once farther than this from the start [m].
    """

    def __init__(self, waypoints: np.ndarray, reach_m: float, start_zone_m: float) -> None:
        pts = np.asarray(waypoints, dtype=float)
        if pts.shape != (len(MOVEMENT_NAMES) + 1, 3):
            raise ValueError(f"waypoints must be Shape (7, 3), got {pts.shape}")
        self.waypoints = pts
        self.reach_m = float(reach_m)
        self.start_zone_m = float(start_zone_m)
        seg = np.diff(pts, axis=0)
        self._len = np.linalg.norm(seg, axis=1)
        self._dir = seg / np.where(self._len > 0, self._len, 1.0)[:, None]
        self._cum = np.concatenate([[0.0], np.cumsum(self._len)])
        self.total_m = float(self._cum[-1])
        self.armed = False
        """Whether the hand has been inside the start zone (a run starts only from there)."""
        self.started = False
        self.index = 0
        """Sub-movement under way (0 … 5, :data:`~cocarry.app.paper.path.MOVEMENT_NAMES`)."""
        self.at_corner = False
        """Whether the hand is within reach of the corner that ends movement :attr:`index`."""
        self.done = False
        self._p = pts[0].copy()

    def update(self, p: np.ndarray) -> int:
        """Take the hand position [m], Shape (3,); returns the row's interval (0 before start).

        Call once per step in order; :attr:`started` and :attr:`done` tell where it stands.
        """
        self._p = np.asarray(p, dtype=float)
        if self.done:
            return 0
        if not self.started:
            if float(np.linalg.norm(self._p - self.waypoints[0])) <= self.start_zone_m:
                self.armed = True
                return 0
            if not self.armed:  # still away from the start (e.g. dragged during the reset)
                return 0
            self.started = True
        corner = self.waypoints[self.index + 1]
        near = float(np.linalg.norm(self._p - corner)) <= self.reach_m
        if not self.at_corner and near:
            self.at_corner = True
            if self.index == len(MOVEMENT_NAMES) - 1:
                self.done = True
                return MOVEMENT_INTERVAL[self.index]
        elif self.at_corner and not near:
            self.index += 1
            self.at_corner = False
        return MOVEMENT_INTERVAL[self.index]

    @property
    def fraction(self) -> float:
        """Progress along the path, 0 … 1."""
        if self.done:
            return 1.0
        if not self.started:
            return 0.0
        i = self.index
        if self.at_corner:
            return float(self._cum[i + 1] / self.total_m)
        along = float(np.dot(self._p - self.waypoints[i], self._dir[i]))
        along = min(max(along, 0.0), float(self._len[i]))
        return float((self._cum[i] + along) / self.total_m)

    @property
    def interval(self) -> int:
        """Interval (1-5) of the sub-movement under way; 0 before the start."""
        return MOVEMENT_INTERVAL[self.index] if self.started else 0

    @property
    def next_corner(self) -> np.ndarray:
        """The corner the hand heads for [m], Shape (3,)."""
        if not self.started:
            return self.waypoints[0].copy()
        i = min(self.index + (1 if not self.at_corner else 2), len(self.waypoints) - 1)
        return self.waypoints[i].copy()
