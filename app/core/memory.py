"""Memory of a long-running process: large blocks go back to the system when freed.

glibc serves a large ``malloc`` (>= 128 KiB) with its own ``mmap``, returned to the system on
``free`` -- until the first such block is freed: then it raises that threshold to the block's
size (up to 32 MiB), and later large blocks come from the heap, where freed ones stay resident
among live small ones. A demo that rebuilds the world (another rope, each rebuild allocating
MjData arenas of several MB for the session and for the telemetry's kinematics) grew by
≈ 1.3 MB per 30 s of recording with object switches that way; with the threshold pinned, by
≈ 0.3 MB (docs/session.md, "Memory"). :func:`pin_mmap_threshold` pins it, as the environment
variable ``MALLOC_MMAP_THRESHOLD_`` would; elsewhere than glibc it does nothing.

glibc also gives threads their own arenas (up to 8 per core), each keeping its free chunks
among live ones; a demo's many threads (the web server's pool, websockets, the runner,
telemetry, rerun's) fragment several of them. :func:`limit_malloc_arenas` caps their number,
as ``MALLOC_ARENA_MAX`` would, for the threads started after it.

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
    "limit_malloc_arenas",
    "pin_mmap_threshold",
    "prefer_system_arrow_pool",
]

ARROW_POOL_ENV = "ARROW_DEFAULT_MEMORY_POOL"
"""The environment variable pyarrow reads its default pool from when it loads."""

MMAP_THRESHOLD_BYTES = 128 * 1024
"""glibc's own starting threshold [bytes], kept instead of raised."""

_M_MMAP_THRESHOLD = -3
_M_ARENA_MAX = -8
"""``mallopt``'s parameter numbers (malloc.h)."""

MALLOC_ARENAS = 2
"""Arenas the demo's threads share (:func:`limit_malloc_arenas`)."""


def pin_mmap_threshold(threshold_bytes: int = MMAP_THRESHOLD_BYTES) -> bool:
    """Pin glibc's mmap threshold for this process; True if it was set (Linux with glibc)."""
    return _mallopt(_M_MMAP_THRESHOLD, int(threshold_bytes))


def limit_malloc_arenas(arenas: int = MALLOC_ARENAS) -> bool:
    """Cap glibc's arenas for threads started from now on; True if set (Linux with glibc)."""
    return _mallopt(_M_ARENA_MAX, int(arenas))


def _mallopt(parameter: int, value: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(parameter, value))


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
