"""Large freed blocks go back to the system once glibc's mmap threshold is pinned."""

from __future__ import annotations

import subprocess
import sys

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
