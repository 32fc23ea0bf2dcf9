"""Large freed blocks go back to the system once glibc's mmap threshold is pinned."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

_PROBE = r"""
import sys
import numpy as np
import psutil
from cocarry.app.core.memory import pin_mmap_threshold
pinned = pin_mmap_threshold() if sys.argv[1] == "pin" else False
proc = psutil.Process()
big = np.ones(1 << 19)  # 4 MiB, mmapped; freeing it raises an unpinned threshold to 4 MiB
del big
rss0 = proc.memory_info().rss
keep = []
for _ in range(30):  # 4 MiB blocks, each followed by a small live one
    block = np.ones(1 << 19)
    keep.append(bytearray(1024))
    del block
print(pinned, (proc.memory_info().rss - rss0) / 2**20)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_freed_large_blocks_leave_no_resident_memory() -> None:
    def probe(mode: str) -> tuple[str, float]:
        out = subprocess.run(
            [sys.executable, "-c", _PROBE, mode], capture_output=True, text=True, check=True
        ).stdout.split()
        return out[0], float(out[1])

    pinned, growth_pinned = probe("pin")
    _, growth_default = probe("default")
    assert pinned == "True"
    assert growth_pinned < 2.0, growth_pinned  # [MiB]
    assert growth_default > growth_pinned, (growth_default, growth_pinned)


_ARROW_PROBE = r"""
import logging, sys
if sys.argv[2] == "late":
    import pyarrow
import cocarry.app
import pyarrow as pa
from cocarry.app.core.params import SessionParams
from cocarry.app.core.session import Session
from cocarry.app.telemetry.params import TelemetryParams
from cocarry.app.telemetry.stream import Telemetry
logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
session = Session(SessionParams(settle_s=0.05, tare_average_s=0.02))
pools = {"system": pa.system_memory_pool(), "mimalloc": pa.mimalloc_memory_pool()}
with Telemetry(session, TelemetryParams(live="off", file_period_s=0.1)) as tel:
    before = {k: p.total_bytes_allocated() for k, p in pools.items()}
    tel.start_recording(path=sys.argv[1])
    session.run(0.5, on_step=tel.on_step)
    tel.stop_recording()
print(pa.default_memory_pool().backend_name,
      *(pools[k].total_bytes_allocated() - before[k] for k in ("system", "mimalloc")))
"""


def _arrow_probe(rrd: Path, when: str) -> tuple[str, int, int, str]:
    env = {k: v for k, v in os.environ.items() if k != "ARROW_DEFAULT_MEMORY_POOL"}
    done = subprocess.run(
        [sys.executable, "-c", _ARROW_PROBE, str(rrd), when],
        capture_output=True,
        text=True,
        check=True,
        env={**env, "MUJOCO_GL": env.get("MUJOCO_GL", "egl")},
    )
    backend, system_b, mimalloc_b = done.stdout.split()
    return backend, int(system_b), int(mimalloc_b), done.stderr


def test_recordings_allocate_arrow_buffers_from_the_system_pool(tmp_path: Path) -> None:
    """rerun's batches are pyarrow arrays freed by rerun's own threads: they come from the
    system allocator, whose arenas take such frees back (docs/session.md), not from pyarrow's
    bundled mimalloc, which kept ≈ 1.6 MB per recording file in the soak. A process that
    loaded pyarrow before ``cocarry.app`` is told so."""
    backend, system_b, mimalloc_b, err = _arrow_probe(tmp_path / "early.rrd", "early")
    assert (backend, mimalloc_b) == ("system", 0), (backend, system_b, mimalloc_b)
    assert system_b > 100_000, system_b  # [bytes] the recording's arrays
    assert "pyarrow allocates from" not in err
    backend, system_b, mimalloc_b, err = _arrow_probe(tmp_path / "late.rrd", "late")
    assert backend == "mimalloc" and mimalloc_b > 100_000, (backend, system_b, mimalloc_b)
    assert "pyarrow allocates from mimalloc, not the system allocator" in err


_ARENA_PROBE = r"""
import ctypes, ctypes.util, sys, threading
from cocarry.app.core.memory import limit_malloc_arenas
capped = limit_malloc_arenas(2) if sys.argv[1] == "cap" else False
libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
libc.malloc.restype = ctypes.c_void_p
barrier = threading.Barrier(8)
def work():
    barrier.wait()  # all eight allocate at once: each would get its own arena
    blocks = [libc.malloc(256) for _ in range(2000)]
    barrier.wait()
threads = [threading.Thread(target=work) for _ in range(8)]
for t in threads: t.start()
for t in threads: t.join()
libc.open_memstream.restype = ctypes.c_void_p
buf, size = ctypes.c_char_p(), ctypes.c_size_t()
stream = libc.open_memstream(ctypes.byref(buf), ctypes.byref(size))
libc.malloc_info(0, ctypes.c_void_p(stream))
libc.fclose(ctypes.c_void_p(stream))
print(capped, buf.value.decode().count("<heap nr="))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_threads_share_at_most_the_capped_number_of_arenas() -> None:
    def probe(mode: str) -> tuple[str, int]:
        out = subprocess.run(
            [sys.executable, "-c", _ARENA_PROBE, mode], capture_output=True, text=True, check=True
        ).stdout.split()
        return out[0], int(out[1])

    capped, heaps_capped = probe("cap")
    _, heaps_default = probe("default")
    assert capped == "True"
    assert heaps_capped <= 2, heaps_capped
    assert heaps_default > 2, heaps_default
