"""Memory of a long-running process: large blocks go back to the system when freed.

glibc serves a large ``malloc`` (>= 128 KiB) with its own ``mmap``, returned to the system on
``free`` -- until the first such block is freed: then it raises that threshold to the block's
size (up to 32 MiB), and later large blocks come from the heap, where freed ones stay resident
among live small ones. A demo that rebuilds the world (another rope, each rebuild allocating
MjData arenas of several MB for the session and for the telemetry's kinematics) grew by
≈ 1.3 MB per 30 s of recording with object switches that way; with the threshold pinned, by
≈ 0.3 MB (docs/session.md, "Memory"). :func:`pin_mmap_threshold` pins it, as the environment
variable ``MALLOC_MMAP_THRESHOLD_`` would; elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["MMAP_THRESHOLD_BYTES", "pin_mmap_threshold"]

MMAP_THRESHOLD_BYTES = 128 * 1024
"""glibc's own starting threshold [bytes], kept instead of raised."""

_M_MMAP_THRESHOLD = -3
"""``mallopt``'s parameter number (malloc.h)."""


def pin_mmap_threshold(threshold_bytes: int = MMAP_THRESHOLD_BYTES) -> bool:
    """Pin glibc's mmap threshold for this process; True if it was set (Linux with glibc)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, int(threshold_bytes)))
