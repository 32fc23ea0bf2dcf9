"""Who does a control law's per-step arithmetic: compiled functions (numba) or numpy calls.

Every law with a compiled kernel takes ``kernel`` (one of :data:`KERNELS`) in its constructor;
the session passes its one switch (``SessionParams.kernel``) to all of them. Both give the same
results to round-off (each kernel's tests compare them), so ``python`` stays the readable
reference and the way to step without numba's start-up.
"""

from __future__ import annotations

__all__ = ["KERNELS", "check_kernel"]

KERNELS = ("numba", "python")
"""``numba``: compiled and cached on disk (the default); ``python``: numpy calls."""


def check_kernel(kernel: str) -> None:
    """Raise ValueError, listing the choices, unless ``kernel`` is one of :data:`KERNELS`."""
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {', '.join(KERNELS)}, got {kernel!r}")
