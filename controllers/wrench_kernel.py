"""The wrench pipeline's per-step force as a compiled function (numba, cached on disk):
:func:`~.wrench_step.force_step`, the very function the Python path runs, compiled."""

from __future__ import annotations

import numpy as np

from .jit import cached, leaf
from .wrench_step import force_step as _force_step

__all__ = ["force_step", "warm_up"]

_leaf = leaf(_force_step)


def _compiled_force_step(
    f_site: np.ndarray,
    R_world_site: np.ndarray,
    f0: np.ndarray,
    f_filt: np.ndarray,
    a: float,
    weight_n: float,
    deadband_n: float,
    out: np.ndarray,
) -> None:
    """:func:`~.wrench_step.force_step` (the compiled entry point)."""
    _leaf(f_site, R_world_site, f0, f_filt, a, weight_n, deadband_n, out)


force_step = cached(_compiled_force_step, (_force_step,))


def warm_up() -> None:
    """Compile (or load from the cache) :func:`force_step` with the pipeline's types."""
    z3 = np.zeros(3)
    force_step(z3, np.eye(3).ravel(), z3.copy(), z3.copy(), 0.2, 0.0, 0.5, z3.copy())
