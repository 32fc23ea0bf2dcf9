"""The safety monitor's speed clamp (paper IV-B): one factor that scales the whole-body command
within every speed limit, keeping its direction (docs/control.md, section 6).

A plain function over arrays, so the Python path runs it as it is and
:mod:`.safety_kernel` compiles it.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["clamp_scale"]


def clamp_scale(c: np.ndarray, limits: np.ndarray) -> tuple[float, int, float]:
    """The one factor s <= 1 that brings the command ``c`` (Shape (9,), finite) within every
    speed limit (``limits``: base speed [m/s], yaw rate [rad/s], 6 joints [rad/s]), the limit
    that set it (0 none, 1 base speed, 2 yaw rate, 3 + j arm joint j; the last one that
    bound, the first joint on a tie) and that limit's speed in ``c``."""
    s, which, speed = 1.0, 0, 0.0
    vb = math.sqrt(c[0] * c[0] + c[1] * c[1])  # (not hypot: numba's and CPython's differ by an ulp)
    if vb > limits[0]:
        s, which, speed = limits[0] / vb, 1, vb
    wb = abs(c[2])
    if wb * s > limits[1]:
        s, which, speed = limits[1] / wb, 2, wb
    r_max, j_max = -1.0, 0
    for j in range(6):
        r = abs(c[3 + j]) / limits[2 + j]
        if r > r_max:
            r_max, j_max = r, j
    if r_max * s > 1.0:
        s, which, speed = 1.0 / r_max, 3 + j_max, abs(c[3 + j_max])
    return s, which, speed
