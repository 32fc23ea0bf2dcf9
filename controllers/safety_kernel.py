"""The safety monitor's usual step as one compiled function (numba, cached on disk).

:meth:`~.safety.SafetyMonitor.filter_into` with ``kernel="numba"``, in the states that pass
the command on (``ok``, ``clamped``), calls :func:`pass_command`: the trip tests and the
uniform clamp (:func:`~.clamp.clamp_scale`, the very function the Python path runs). A step
that trips (force, QP, a non-finite command) changes nothing here and goes on in Python, as
do the stop, the release and the recovery.
"""

from __future__ import annotations

import math

import numpy as np

from .clamp import clamp_scale
from .jit import cached, leaf

__all__ = ["pass_command", "warm_up"]

_clamp_scale = leaf(clamp_scale)


def _pass_command(
    cmd: np.ndarray,
    force_norm_n: float,
    qp_ok: bool,
    limits: np.ndarray,
    max_force_n: float,
    out: np.ndarray,
) -> tuple[bool, float, int, float]:
    """The command, clamped to the speed limits, into ``out`` (Shape (9,)) unless the step
    trips a stop.

    Returns:
        ``(passed, s, which, speed)``: ``passed`` False (``out`` untouched) when |F_H| is not
        finite or above ``max_force_n`` [N], the QP failed or the command is not finite; else
        :func:`~.clamp.clamp_scale`'s factor, limit and speed.
    """
    total = 0.0
    for i in range(9):
        total += cmd[i]
    tripped = not math.isfinite(force_norm_n) or force_norm_n > max_force_n
    if tripped or not qp_ok or not math.isfinite(total):
        return False, 1.0, 0, 0.0
    s, which, speed = _clamp_scale(cmd, limits)
    if s < 1.0:
        for i in range(9):
            out[i] = cmd[i] * s
    else:
        for i in range(9):
            out[i] = cmd[i]
    return True, s, which, speed


pass_command = cached(_pass_command, (clamp_scale,))


def warm_up() -> None:
    """Compile (or load from the cache) :func:`pass_command` with the monitor's types."""
    pass_command(np.zeros(9), 0.0, True, np.ones(8), 150.0, np.zeros(9))
