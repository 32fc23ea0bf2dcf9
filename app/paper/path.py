"""The paper's path (Fig. 3), defined once: its geometry, its corner points, its movements.

Six sub-movements of the human's hand, grouped into the paper's five intervals:

=========  ===========  =====================================================================
interval   movements    what the human's hand does (start = where it holds the object at rest)
=========  ===========  =====================================================================
1          down, up     ``lower_lift``: lower by ``depth_m`` (0.3 m), then lift to the
                        carrying plane
2          pull         away from the robot along the object, +x, by ``side_m`` (1.0 m)
3          right        +y by ``side_m`` (``right_sign`` = +1: the human faces the robot, -x,
                        so the human's right hand side is +y)
4          push         toward the robot, -x, by ``side_m``
5          left         -y by ``side_m``, back above the start
=========  ===========  =====================================================================

The square lies on the horizontal carrying plane; the object must stay within ``band_m``
(0.1 m) of the track. The virtual human, the demo's track overlay and rerun's track all read
this module.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "INTERVAL_NAMES",
    "MOVEMENT_INTERVAL",
    "MOVEMENT_NAMES",
    "TRACK_START_M",
    "Movement",
    "PathParams",
    "min_jerk",
    "paper_path",
    "path_waypoints",
]

INTERVAL_NAMES: tuple[str, ...] = ("lower_lift", "pull", "right", "push", "left")
"""The paper's five intervals, in order (interval k is ``INTERVAL_NAMES[k - 1]``)."""
MOVEMENT_NAMES: tuple[str, ...] = ("down", "up", "pull", "right", "push", "left")
"""The six sub-movements of the path."""
TRACK_START_M: tuple[float, float, float] = (2.05, 0.0, 1.0)
"""Where the demo's track starts and its square closes [m], Shape (3,): the human end of the
object at the home keyframe; z is the carrying height."""
MOVEMENT_INTERVAL: tuple[int, ...] = (1, 1, 2, 3, 4, 5)
"""The interval (1..5) of each sub-movement."""


@dataclasses.dataclass(frozen=True)
class PathParams:
    """Geometry of the paper's path (Fig. 3).

    Attributes:
        depth_m: Depth of the lowering in interval 1 [m], in [0, 1]. Default 0.3.
        side_m: Side of the square on the carrying plane [m], in (0, 3]. Default 1.0.
        band_m: Half-width of the track band the object must stay in [m], in (0, side_m / 2).
        right_sign: +1: "right" is +y (the human faces the robot, -x); -1: -y.
    """

    depth_m: float = 0.3
    side_m: float = 1.0
    band_m: float = 0.1
    right_sign: int = 1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.depth_m) and 0.0 <= self.depth_m <= 1.0):
            raise ValueError(f"depth_m must be in [0, 1] [m], got {self.depth_m}")
        if not (math.isfinite(self.side_m) and 0.0 < self.side_m <= 3.0):
            raise ValueError(f"side_m must be in (0, 3] [m], got {self.side_m}")
        if not (math.isfinite(self.band_m) and 0.0 < self.band_m < self.side_m / 2):
            raise ValueError(f"band_m must be in (0, side_m / 2) [m], got {self.band_m}")
        if self.right_sign not in (-1, 1):
            raise ValueError(f"right_sign must be +1 or -1, got {self.right_sign}")

    def scaled(self, factor: float) -> PathParams:
        """The same path with depth, side and band multiplied by ``factor`` (> 0)."""
        if not (math.isfinite(factor) and factor > 0):
            raise ValueError(f"scale factor must be > 0, got {factor}")
        return dataclasses.replace(
            self,
            depth_m=self.depth_m * factor,
            side_m=self.side_m * factor,
            band_m=self.band_m * factor,
        )


@dataclasses.dataclass(frozen=True)
class Movement:
    """One sub-movement of the hand: straight from ``start`` to ``end`` [m] (world frame)."""

    name: str
    """One of :data:`MOVEMENT_NAMES`."""
    interval: int
    """The paper's interval (1..5) it belongs to."""
    start: tuple[float, float, float]
    end: tuple[float, float, float]

    @property
    def length_m(self) -> float:
        """Straight-line length [m]."""
        return float(np.linalg.norm(np.subtract(self.end, self.start)))


def path_waypoints(
    start_m: Sequence[float] | np.ndarray,
    params: PathParams | None = None,
    plane_height_m: float | None = None,
) -> np.ndarray:
    """Corner points of the path [m], Shape (7, 3).

    Args:
        start_m: Where the hand holds the object at rest (the path's start) [m], Shape (3,).
        params: Path geometry (default :class:`PathParams`).
        plane_height_m: Height of the carrying plane [m]; None: the start's height.

    Returns:
        start, bottom of the lowering, start of the square (lifted to the plane), then the
        square's corners after pull, right, push, left (the last is above the start).
        ``points[i] -> points[i + 1]`` is movement ``MOVEMENT_NAMES[i]``.
    """
    p = PathParams() if params is None else params
    p0 = np.asarray(start_m, dtype=float).reshape(3)
    z = float(p0[2]) if plane_height_m is None else float(plane_height_m)
    bottom = p0 - np.array([0.0, 0.0, p.depth_m])
    s0 = np.array([p0[0], p0[1], z])
    pull = s0 + np.array([p.side_m, 0.0, 0.0])
    right = pull + np.array([0.0, p.right_sign * p.side_m, 0.0])
    push = right - np.array([p.side_m, 0.0, 0.0])
    return np.stack([p0, bottom, s0, pull, right, push, s0.copy()])


def paper_path(
    start_m: Sequence[float] | np.ndarray,
    params: PathParams | None = None,
    plane_height_m: float | None = None,
) -> tuple[Movement, ...]:
    """The six sub-movements (see :func:`path_waypoints` for the arguments)."""
    pts = path_waypoints(start_m, params, plane_height_m)
    out = []
    for i, (name, interval) in enumerate(zip(MOVEMENT_NAMES, MOVEMENT_INTERVAL, strict=True)):
        a, b = pts[i], pts[i + 1]
        out.append(
            Movement(
                name=name,
                interval=interval,
                start=(float(a[0]), float(a[1]), float(a[2])),
                end=(float(b[0]), float(b[1]), float(b[2])),
            )
        )
    return tuple(out)


def min_jerk(s: float) -> float:
    """Minimum-jerk position profile ``10 s³ - 15 s⁴ + 6 s⁵`` of the phase ``s`` (clipped)."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
