"""The demo as a user runs it: real-time runner, 30 Hz render, websocket clients, rerun; in one
world with one client and a recording (:func:`bench_interactive`), with three clients and
rerun serving its web viewer and recording (:func:`bench_interactive_crowd`), or in twin mode
(:func:`bench_interactive_twin`)."""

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
from ...core.twin import TwinSpec
from ..wsclient import wait_until
from .clients import raw_clients
from .config import BenchConfig
from .motion import hand_target

__all__ = ["bench_interactive", "bench_interactive_crowd", "bench_interactive_twin", "run_demo"]


def bench_interactive(cfg: BenchConfig) -> dict[str, Any]:
    """The demo in one world for ``cfg.interactive_s`` of wall time (see :func:`run_demo`)."""
    return run_demo(cfg, twin=False)


def bench_interactive_crowd(cfg: BenchConfig) -> dict[str, Any]:
    """The demo in one world with three clients, rerun serving its web viewer and recording,
    for ``cfg.interactive_s`` of wall time (see :func:`run_demo`)."""
    return run_demo(cfg, twin=False, clients=3, serve=True)


def bench_interactive_twin(cfg: BenchConfig) -> dict[str, Any]:
    """The demo in twin mode (leader ACI, twin admittance: ``--twin``'s default) for
    ``cfg.interactive_s`` of wall time, the recording holding both worlds (see
    :func:`run_demo`)."""
    return run_demo(cfg, twin=True)


def run_demo(cfg: BenchConfig, twin: bool, clients: int = 1, serve: bool = False) -> dict[str, Any]:
    """Run the demo (runner at 500 Hz, render thread with the ghost in twin mode, ``clients``
    raw websocket clients, telemetry recording every world and, with ``serve``, serving
    rerun's web viewer too) for ``cfg.interactive_s`` of wall time, the hand following the
    scripted motion at the gizmo's 20 Hz.

    The runner is stopped for an instant at both ends of the measured window, so the step
    counts of both worlds are read between two control periods (exact, not off by one).

    Returns:
        ``wall_s``; ``steps`` (control steps of the leader); ``rtf`` (simulated / wall time);
        ``control_rate_hz`` (control steps per wall second: each steps every world);
        ``render_hz``; ``cpu_cores``: CPU time / wall time of this process (all its threads:
        runner, render, viser's event loop, telemetry, rerun's encoder and sink threads) plus
        the recording's file writer child process; the websocket client's process (the
        browser's stand-in) is not counted; ``writer_cpu_cores`` (that child's share);
        ``deadline_misses`` of the runner. In twin mode also ``twin`` (its label),
        ``twin_steps`` (rows the twin logged: its real steps, equal to ``steps``) and
        ``twin_errors`` (failed twin steps, each recovered in the twin). Always ``clients``
        and ``serve``.
    """
    from ...telemetry.params import TelemetryParams
    from ...telemetry.stream import Telemetry
    from ...web.demo import start_demo

    params = SessionParams(settle_s=cfg.settle_s)
    spec = TwinSpec.parse(None, params) if twin else None
    with contextlib.redirect_stdout(io.StringIO()):
        demo = start_demo(port=0, params=params, twin=spec)
    tmp = tempfile.TemporaryDirectory(prefix="cocarry-bench-")
    try:
        pair, leader = demo.pair, demo.session
        wait_until(lambda: spec is None or pair.twin is not None, 30.0, "the twin to attach")
        live = TelemetryParams(live="serve") if serve else None
        tel = Telemetry(leader, live, track_points=np.zeros((0, 3)))
        if spec is not None:
            tel.set_twin(pair.twin, spec.label)
        tel.start_recording(path=Path(tmp.name) / "bench.rrd")
        tel.start()
        writer = getattr(tel, "_writer", None)  # the recording's file writer process
        with raw_clients(demo.server, clients):
            p0 = leader.latest().p_world_target
            demo.runner.stop()
            worlds = pair.sessions()
            steps0 = [s.log.count for s in worlds]
            frames0 = demo.ui.render_stats()["frames"]
            misses0 = demo.runner.deadline_misses
            writer0 = writer.cpu_s() if writer is not None else 0.0
            wall0, cpu0 = time.perf_counter(), time.process_time()
            demo.runner.start()
            while (wall := time.perf_counter() - wall0) < cfg.interactive_s:
                leader.submit(cmd.SetHandTarget.of(hand_target(p0, wall)))
                time.sleep(0.05)  # the gizmo's 20 Hz
            demo.runner.stop()
            wall = time.perf_counter() - wall0
            cpu = time.process_time() - cpu0
            writer_cpu = writer.cpu_s() - writer0 if writer is not None else 0.0
            steps = [s.log.count - n0 for s, n0 in zip(worlds, steps0, strict=True)]
            frames = demo.ui.render_stats()["frames"] - frames0
            misses = demo.runner.deadline_misses - misses0
        tel.close()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            demo.stop()
        tmp.cleanup()
    result: dict[str, Any] = {
        "wall_s": wall,
        "steps": steps[0],
        "rtf": steps[0] * leader.control_dt_s / wall,
        "control_rate_hz": steps[0] / wall,
        "render_hz": frames / wall,
        "cpu_cores": (cpu + writer_cpu) / wall,
        "writer_cpu_cores": writer_cpu / wall,
        "deadline_misses": int(misses),
        "clients": clients,
        "serve": serve,
    }
    if spec is not None:
        result.update(
            twin=spec.label,
            twin_steps=steps[1] if len(steps) > 1 else 0,
            twin_errors=int(pair.twin_errors),
        )
    return result
