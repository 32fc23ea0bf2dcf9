"""The demo as a user runs it: real-time runner, 30 Hz render, one client, a rerun recording."""

from __future__ import annotations

import contextlib
import io
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ...core import commands as cmd
from ...core.params import SessionParams
from .clients import raw_clients
from .config import BenchConfig
from .motion import hand_target

__all__ = ["bench_interactive"]


def bench_interactive(cfg: BenchConfig) -> dict[str, Any]:
    """Run the demo (runner, render thread, one websocket client, telemetry recording) for
    ``cfg.interactive_s`` of wall time, the hand following the scripted motion at 20 Hz.

    Returns:
        ``rtf`` (simulated / wall time), ``render_hz``, ``cpu_cores`` (process CPU / wall
        time), ``deadline_misses`` of the runner, ``wall_s``.
    """
    from ...telemetry.stream import Telemetry
    from ...web.demo import start_demo

    with contextlib.redirect_stdout(io.StringIO()):
        demo = start_demo(port=0, params=SessionParams(settle_s=cfg.settle_s))
    tmp = tempfile.TemporaryDirectory(prefix="cocarry-bench-")
    try:
        tel = Telemetry(demo.session, track_points=np.zeros((0, 3)))
        tel.start_recording(path=Path(tmp.name) / "bench.rrd")
        tel.start()
        with raw_clients(demo.server, 1):
            p0 = demo.session.latest().p_world_target
            frames0 = demo.ui.render_stats()["frames"]
            t_sim0, wall0, cpu0 = (
                demo.session.latest().t_s,
                time.perf_counter(),
                time.process_time(),
            )
            misses0 = demo.runner.deadline_misses
            while (wall := time.perf_counter() - wall0) < cfg.interactive_s:
                target = hand_target(p0, wall)
                demo.session.submit(cmd.SetHandTarget.of(target))
                time.sleep(0.05)  # the gizmo's 20 Hz
            wall = time.perf_counter() - wall0
            cpu = time.process_time() - cpu0
            sim = demo.session.latest().t_s - t_sim0
            frames = demo.ui.render_stats()["frames"] - frames0
            misses = demo.runner.deadline_misses - misses0
        tel.close()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            demo.stop()
        tmp.cleanup()
    return {
        "wall_s": wall,
        "rtf": sim / wall,
        "render_hz": frames / wall,
        "cpu_cores": cpu / wall,
        "deadline_misses": int(misses),
    }
