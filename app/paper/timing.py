"""A scripted hand along the paper's path: each movement's duration and the pause after it.

The headless telemetry run, the benchmark and the tests drive the human's hand target with
:func:`paper_path_target`: down-up (``depth_m``, 2 s each), then the square's pull (+x),
right (+y), push and left (``side_m``, 3.5 s each), 1.5 s pauses after all but the first,
minimum-jerk segments (:func:`~cocarry.app.paper.path.min_jerk`); 29 s in all. (The virtual
human of the experiment sets its own pace; see :mod:`cocarry.app.experiment`.)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .path import PathParams, min_jerk, path_waypoints

__all__ = ["MOVEMENT_TIMING_S", "PATH_DURATION_S", "paper_path_target"]

MOVEMENT_TIMING_S: tuple[tuple[float, float], ...] = (
    (2.0, 0.0),
    (2.0, 1.5),
    (3.5, 1.5),
    (3.5, 1.5),
    (3.5, 1.5),
    (3.5, 1.5),
)
"""(duration, pause after) of each movement of :data:`~cocarry.app.paper.path.MOVEMENT_NAMES`
[s]."""
PATH_DURATION_S = sum(d + p for d, p in MOVEMENT_TIMING_S)
"""The whole scripted path, pauses included [s] (29)."""


def paper_path_target(
    p0: Sequence[float] | np.ndarray, t_s: float, side_m: float = 1.0, depth_m: float = 0.3
) -> np.ndarray:
    """Hand target of the paper's path at time ``t_s`` [s] from the start ``p0`` [m], Shape (3,).

    The corners are :func:`~cocarry.app.paper.path.path_waypoints` (``depth_m`` deep, ``side_m``
    square) on the start's height; before 0 s the target is ``p0``, after
    :data:`PATH_DURATION_S` it is back at ``p0``.
    """
    pts = path_waypoints(p0, PathParams(depth_m=depth_m, side_m=side_m))
    t = float(t_s)
    for i, (duration, pause) in enumerate(MOVEMENT_TIMING_S):
        if t < duration:
            return pts[i] + (pts[i + 1] - pts[i]) * min_jerk(t / duration)
        t -= duration
        if t < pause:
            return pts[i + 1].copy()
        t -= pause
    return pts[-1].copy()
