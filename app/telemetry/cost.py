"""What telemetry costs next to the control loop: :func:`measure_overhead` (``cocarry bench``).

A headless run of the paper's path, recorded, with the CPU time split between the control
steps and telemetry (its own calls plus rerun's encoder, writer and gRPC threads).
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..core import commands as cmd
from ..core.session import Session
from ..paper.timing import paper_path_target
from .params import TelemetryParams
from .stream import Telemetry

__all__ = ["TelemetryCost", "measure_overhead"]


@dataclasses.dataclass(frozen=True)
class TelemetryCost:
    """What telemetry costs next to the control loop (CPU time, all threads)."""

    sim_s: float
    """Simulated time run [s]."""
    control_cpu_s: float
    """CPU time of the control steps (``Session.step``) [s]."""
    telemetry_cpu_s: float
    """Telemetry's own calls (capture, build, send) plus all the CPU time of the process'
    other threads (rerun's encoders, file sink, gRPC client) and of the file writer's
    process (:mod:`.filewriter`) during the run [s]."""
    file_bytes: int
    scalar_rate_hz: float
    pose_rate_hz: float
    startup_cpu_s: float = 0.0
    """One-off CPU of opening the outputs (static scene, blueprint; all threads), not in
    :attr:`telemetry_cpu_s` (the served viewer's own process is never counted) [s]."""
    close_cpu_s: float = 0.0
    """One-off CPU of :meth:`Telemetry.close` (the last partial period's rows and frames, the
    footer; all threads), not in :attr:`telemetry_cpu_s` [s]: the run's first send goes out
    at once, so the periodic sends of the run are its steady-state share."""

    @property
    def telemetry_ms_per_sim_s(self) -> float:
        """Telemetry CPU per simulated second [ms/s]."""
        return 1e3 * self.telemetry_cpu_s / self.sim_s

    @property
    def control_ms_per_sim_s(self) -> float:
        """Control-loop CPU per simulated second [ms/s]."""
        return 1e3 * self.control_cpu_s / self.sim_s

    @property
    def ratio(self) -> float:
        """Telemetry / control-loop CPU (the budget: <= 0.10)."""
        return self.telemetry_cpu_s / self.control_cpu_s

    def summary(self) -> str:
        """One line for the benchmark's report."""
        return (
            f"telemetry {self.telemetry_ms_per_sim_s:.1f} ms per simulated s vs control loop "
            f"{self.control_ms_per_sim_s:.1f} ms (ratio {100 * self.ratio:.1f} %), scalars "
            f"{self.scalar_rate_hz:.0f} Hz, 3D {self.pose_rate_hz:.0f} Hz, file "
            f"{self.file_bytes / 1e6:.2f} MB for {self.sim_s:.1f} s; once: start-up "
            f"{1e3 * self.startup_cpu_s:.0f} ms, close {1e3 * self.close_cpu_s:.0f} ms"
        )


def _clock_read_s(n: int = 20_000) -> float:
    """CPU time of one ``time.thread_time()`` call [s] (the timing loop's own cost)."""
    t0 = time.thread_time()
    for _ in range(n):
        time.thread_time()
    return (time.thread_time() - t0) / (n + 1)


def _timed_run(session: Any, tel: Telemetry, n: int) -> tuple[float, float, float]:
    """``n`` control steps along the paper's path, each step and each telemetry call timed.

    Returns:
        ``(control, telemetry, background)`` CPU [s]: ``Session.step`` and
        :meth:`Telemetry.on_step` on this thread's clock (the clock reads' own cost taken
        off), and every other thread of the process (rerun's encoders, writer, gRPC client).
    """
    p0 = session.latest().p_world_target
    control = mine = 0.0
    clock = _clock_read_s()
    cpu0, main0 = time.process_time(), time.thread_time()
    for k in range(n):
        if k % 10 == 0:  # the scripted human: neither control nor telemetry
            target = paper_path_target(p0, k * session.control_dt_s)
            session.submit(cmd.SetHandTarget.of(target))
        t0 = time.thread_time()
        session.step()
        t1 = time.thread_time()
        tel.on_step()
        t2 = time.thread_time()
        control += t1 - t0
        mine += t2 - t1
    # Rerun's encoder/writer/network threads: everything the process spent off this thread.
    background = (time.process_time() - cpu0) - (time.thread_time() - main0)
    # Each timed interval also holds one clock read (~0.5-1 us, ~5 % of telemetry's figure).
    return control - n * clock, max(0.0, mine - n * clock), background


def measure_overhead(
    seconds: float = 5.0,
    session: Any = None,
    params: TelemetryParams | None = None,
    path: str | os.PathLike[str] | None = None,
    record: bool = True,
) -> TelemetryCost:
    """Run ``seconds`` of the paper's path headless while recording, and split the CPU time.

    ``Session.step`` and :meth:`Telemetry.on_step` are timed with the stepping thread's CPU
    clock (the cost of the clock reads themselves subtracted from both); telemetry's cost is
    its own calls plus every other thread of the process (rerun's encoders, writer and gRPC
    client; measured as process CPU minus this thread's). The scripted human's commands count
    for neither. That is the steady-state cost (every output sends at once at the start, then
    every period). Opening the outputs (static scene and blueprint, handed to the sinks before
    the run) and the final :meth:`Telemetry.close` (the last partial period, the footer) are
    one-off costs, reported apart (:attr:`TelemetryCost.startup_cpu_s`,
    :attr:`TelemetryCost.close_cpu_s`). With ``params.live`` set, the live output runs too (a
    served viewer is a separate process: not counted).

    Args:
        seconds: Simulated time [s] (after the session's settling).
        session: A session to run (default: a fresh ``Session()``).
        params: Telemetry parameters (default: recording only, no live output).
        path: The ``.rrd`` to write (default: a temporary file, deleted afterwards).
        record: Write a recording (False: only ``params.live``, e.g. ``serve``).
    """
    session = Session() if session is None else session
    params = TelemetryParams() if params is None else params
    tmp = None
    if path is None:
        tmp = tempfile.TemporaryDirectory(prefix="cocarry-telemetry-")
        path = Path(tmp.name) / "overhead.rrd"
    try:
        start0 = time.process_time()
        tel = Telemetry(session, params, track_points=np.zeros((0, 3)))
        if record:
            tel.start_recording(path=path)
        tel.wait_sent()
        startup = time.process_time() - start0
        n = round(seconds / session.control_dt_s)
        writer = getattr(tel, "_writer", None)  # the file writer's own process
        writer0 = writer.cpu_s() if writer is not None else 0.0
        control, mine, background = _timed_run(session, tel, n)
        background += (writer.cpu_s() - writer0) if writer is not None else 0.0
        cpu1 = time.process_time()
        tel.close()
        closing = time.process_time() - cpu1
        size = Path(path).stat().st_size if record else 0
    finally:
        if tmp is not None:
            tmp.cleanup()
    return TelemetryCost(
        sim_s=n * session.control_dt_s,
        control_cpu_s=control,
        telemetry_cpu_s=mine + max(0.0, background),
        close_cpu_s=closing,
        file_bytes=size,
        scalar_rate_hz=tel.scalar_rate_hz,
        pose_rate_hz=tel.pose_rate_hz,
        startup_cpu_s=startup,
    )
