"""A soak with a memory breakdown every ``--every-s`` seconds (docs/session.md, "What still
grows"): RSS; glibc's system and free bytes over all arenas (``malloc_info``); pymalloc's
arenas and bytes in blocks (``sys._debugmallocstats``); resident memory of this process'
mappings by kind (``/proc/self/smaps``). Linux with glibc only.

    MUJOCO_GL=egl .venv/bin/python docs/soak_memory.py --minutes 24 --seed 1
    MUJOCO_GL=egl .venv/bin/python docs/soak_memory.py --minutes 24 --seed 1 --no-record
"""

from __future__ import annotations

import argparse
import ctypes
import os
import re
import sys
import tempfile
import threading
import time

from cocarry.app.tools.soak.command import Soak
from cocarry.app.tools.soak.process import rss_mb

_LIBC = ctypes.CDLL("libc.so.6")
_LIBC.fopen.restype = ctypes.c_void_p
_LIBC.fopen.argtypes = [ctypes.c_char_p, ctypes.c_char_p]
_LIBC.fclose.argtypes = [ctypes.c_void_p]
_LIBC.malloc_info.argtypes = [ctypes.c_int, ctypes.c_void_p]
_MB = 2.0**20


def glibc_mb() -> tuple[float, float, float]:
    """glibc's bytes from the system, free but kept, and mmapped, over all arenas [MB]."""
    with tempfile.NamedTemporaryFile("r", suffix=".xml") as out:
        f = _LIBC.fopen(out.name.encode(), b"w")
        _LIBC.malloc_info(0, f)
        _LIBC.fclose(f)
        xml = out.read()
    totals = xml[xml.rfind("</heap>") :]  # the last block sums every arena
    system = re.search(r'<system type="current" size="(\d+)"', totals)
    free = re.findall(r'<total type="(?:fast|rest)" count="\d+" size="(\d+)"', totals)
    mmap = re.search(r'<total type="mmap" count="\d+" size="(\d+)"', totals)
    return (
        int(system.group(1)) / _MB if system else float("nan"),
        sum(int(x) for x in free) / _MB,
        int(mmap.group(1)) / _MB if mmap else float("nan"),
    )


def pymalloc() -> tuple[int, float]:
    """pymalloc's arenas in use and the bytes in its allocated blocks [MB]."""
    read, write = os.pipe()
    saved = os.dup(2)
    os.dup2(write, 2)  # _debugmallocstats writes to the C stderr
    try:
        sys._debugmallocstats()
    finally:
        os.dup2(saved, 2)
        os.close(write)
    text = os.read(read, 1 << 20).decode()
    os.close(read)

    def number(label: str) -> int:
        found = re.search(label + r"\s+=\s+([\d,]+)", text)
        return int(found.group(1).replace(",", "")) if found else -1

    return number("arenas allocated current"), number("bytes in allocated blocks") / _MB


def mapping_kind(name: str, size_kb: int) -> str:
    """What an anonymous mapping of ``size_kb`` most likely is, or its file's name."""
    if name == "[heap]":
        return "glibc main heap"
    if name:
        return "files and others"
    if size_kb >= 1 << 20:
        return "1 GiB (rerun's mimalloc arenas)"
    if size_kb in (1024, 1028):
        return "1 MiB (pymalloc arenas)"
    if size_kb in (8192, 8196):
        return "8 MiB (thread stacks)"
    return "other anonymous (glibc arenas, mmapped blocks)"


def resident_by_kind() -> dict[str, float]:
    """Resident memory of this process' mappings by :func:`mapping_kind` [MB]."""
    out: dict[str, float] = {}
    kind = None
    with open("/proc/self/smaps", encoding="ascii", errors="replace") as f:
        for line in f:
            parts = line.split()
            if "-" in parts[0] and not parts[0].endswith(":"):
                start, end = (int(x, 16) for x in parts[0].split("-"))
                kind = mapping_kind(parts[5] if len(parts) > 5 else "", (end - start) >> 10)
            elif parts[0] == "Rss:" and kind is not None:
                out[kind] = out.get(kind, 0.0) + int(parts[1]) / 1024.0
    return out


def sample_forever(every_s: float, t0: float) -> None:
    """Print one breakdown line every ``every_s`` [s]."""
    while True:
        time.sleep(every_s)
        system, free, mmapped = glibc_mb()
        arenas, in_blocks = pymalloc()
        kinds = ", ".join(f"{k} {v:.1f}" for k, v in sorted(resident_by_kind().items()))
        print(
            f"[memory {time.monotonic() - t0:6.0f} s] RSS {rss_mb():.1f} | glibc system "
            f"{system:.1f} free {free:.1f} mmap {mmapped:.1f} | pymalloc arenas {arenas} "
            f"blocks {in_blocks:.1f} | resident MB: {kinds}",
            flush=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description="A soak with a memory breakdown.")
    parser.add_argument("--minutes", type=float, default=24.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--clients", type=int, default=2)
    parser.add_argument("--rotate-minutes", type=float, default=5.0)
    parser.add_argument("--every-s", type=float, default=120.0)
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    t0 = time.monotonic()
    threading.Thread(target=sample_forever, args=(args.every_s, t0), daemon=True).start()
    soak = Soak(
        minutes=args.minutes,
        clients=args.clients,
        seed=args.seed,
        rotate_minutes=args.rotate_minutes,
        record=not args.no_record,
    )
    print(soak.execute(out=sys.stdout).summary())


if __name__ == "__main__":
    main()
