"""Viser render cost per frame with 0, 1 and 3 connected websocket clients."""

from __future__ import annotations

import contextlib
import io
import time
from typing import Any

from ...core.session import Session
from .clients import raw_clients
from .config import BenchConfig
from .motion import drive
from .stats import stats

__all__ = ["CLIENT_COUNTS", "bench_render"]

CLIENT_COUNTS = (0, 1, 3)
"""Connected clients of each measurement."""


def bench_render(session: Session, cfg: BenchConfig) -> dict[str, Any]:
    """Per-frame cost of :meth:`~cocarry.app.web.panel.DemoUI.render_once`, paced at the UI's
    render rate, the session stepping between frames.

    Returns:
        ``clients_<n>`` per :data:`CLIENT_COUNTS`: the stats of ``render_once`` plus
        ``cpu_per_frame_us`` (process CPU of all threads per frame, the steps subtracted).
    """
    try:
        import viser

        from ...web.panel import DemoUI
    except ImportError as error:  # pragma: no cover - the UI is part of the app
        return {"error": f"viser UI not importable: {error}"}
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner even if not verbose
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    result: dict[str, Any] = {}
    try:
        ui = DemoUI(server, session)
        p0 = session.world.human_hand_pos()
        period = 1.0 / ui.render_hz
        steps_per_frame = max(1, round(period / session.control_dt_s))
        k = session.step_count
        for n_clients in CLIENT_COUNTS:
            with raw_clients(server, n_clients):
                walls: list[float] = []
                step_cpu = 0.0
                cpu0 = time.process_time()
                next_t = time.perf_counter()
                for _ in range(cfg.render_frames):
                    c0 = time.thread_time()
                    for _ in range(steps_per_frame):
                        drive(session, p0, k)
                        session.step()
                        k += 1
                    step_cpu += time.thread_time() - c0
                    t0 = time.perf_counter()
                    ui.render_once()
                    walls.append(time.perf_counter() - t0)
                    next_t += period
                    time.sleep(max(0.0, next_t - time.perf_counter()))
                cpu = time.process_time() - cpu0 - step_cpu
            entry = stats(walls)
            entry["cpu_per_frame_us"] = float(1e6 * cpu / cfg.render_frames)
            result[f"clients_{n_clients}"] = entry
        ui.close()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
    return result
