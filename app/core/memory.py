"""Memory of a long-running process: large blocks go back to the system when freed.

glibc serves a large ``malloc`` (>= 128 KiB) with its own ``mmap``, returned to the system on
``free`` -- until the first such block is freed: then it raises that threshold to the block's
size (up to 32 MiB), and later large blocks come from the heap, where freed ones stay resident
among live small ones. A demo that rebuilds the world (another rope, each rebuild allocating
MjData arenas of several MB for the session and for the telemetry's kinematics) grew by
≈ 1.3 MB per 30 s of recording with object switches that way; with the threshold pinned, by
≈ 0.3 MB (docs/session.md, "Memory"). :func:`pin_mmap_threshold` pins it, as the environment
variable ``MALLOC_MMAP_THRESHOLD_`` would; elsewhere than glibc it does nothing.

rerun's Python SDK builds what telemetry logs as pyarrow arrays, which rerun's own threads free
once written. pyarrow's default pool is its bundled mimalloc, which kept that memory: a soak
grew by ≈ 1.6 MB per recording file (30-s files, 8 min; with the system allocator 0.4 MB).
pyarrow chooses its C++ default pool once, when it loads, from ``ARROW_DEFAULT_MEMORY_POOL``
(``pyarrow.set_memory_pool`` reaches only pyarrow's Python-level calls, not rerun's), so
:func:`prefer_system_arrow_pool` sets that variable when ``cocarry.app`` is imported.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

__all__ = [
    "ARROW_POOL_ENV",
    "MMAP_THRESHOLD_BYTES",
    "arrow_pool_backend",
    "pin_mmap_threshold",
    "prefer_system_arrow_pool",
]

ARROW_POOL_ENV = "ARROW_DEFAULT_MEMORY_POOL"
"""The environment variable pyarrow reads its default pool from when it loads."""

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


def prefer_system_arrow_pool() -> bool:
    """Ask for the system allocator as pyarrow's pool unless the user chose one; True if
    pyarrow is not loaded yet (later, the choice has been made and this changes nothing)."""
    os.environ.setdefault(ARROW_POOL_ENV, "system")
    return "pyarrow" not in sys.modules


def arrow_pool_backend() -> str:
    """The backend of pyarrow's default pool (``system``, ``mimalloc`` or ``jemalloc``);
    imports pyarrow."""
    import pyarrow as pa

    return pa.default_memory_pool().backend_name
