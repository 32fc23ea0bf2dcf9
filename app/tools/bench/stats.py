"""Timing statistics of the report: a *stats* entry is ``{"median_us", "p95_us", "n"}``."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["median", "median_of", "stats"]


def stats(samples_s: list[float] | np.ndarray) -> dict[str, float]:
    """``{"median_us", "p95_us", "n"}`` of durations given in seconds (NaN and 0 when empty)."""
    a = np.asarray(samples_s, dtype=float)
    if a.size == 0:
        return {"median_us": math.nan, "p95_us": math.nan, "n": 0}
    return {
        "median_us": float(np.median(a) * 1e6),
        "p95_us": float(np.percentile(a, 95) * 1e6),
        "n": int(a.size),
    }


def median_of(values: list[float]) -> float:
    """The median of plain numbers."""
    return float(np.median(values))


def median(entry: dict[str, float] | None) -> float:
    """The median of a stats entry [us]; NaN for a missing one."""
    return math.nan if entry is None else float(entry["median_us"])
