"""The wrench pipeline's per-step force as a compiled function (numba, cached on disk):
:func:`~.wrench_step.force_step`, the very function the Python path runs, compiled."""

from __future__ import annotations

import numpy as np

from .jit import cached
from .wrench_step import force_step as _force_step

__all__ = ["force_step", "warm_up"]

force_step = cached(_force_step)


def warm_up() -> None:
    """Compile (or load from the cache) :func:`force_step` with the pipeline's types."""
    z3 = np.zeros(3)
    force_step(z3, np.eye(3).ravel(), z3.copy(), z3.copy(), 0.2, 0.0, 0.5, z3.copy())
