"""What telemetry is told (:class:`TelemetryParams`), what it reports (:class:`TelemetryStats`,
:class:`TelemetryError`) and the live modes it offers (:data:`LIVE_MODES`)."""

from __future__ import annotations

import dataclasses
from typing import Literal

__all__ = [
    "LIVE_MODES",
    "URL_SCHEMES",
    "LiveMode",
    "TelemetryError",
    "TelemetryParams",
    "TelemetryStats",
    "check_url",
]

LIVE_MODES = ("off", "spawn", "serve", "connect")
"""Live streaming modes: nothing, native viewer, loopback web viewer, a running viewer."""

LiveMode = Literal["off", "spawn", "serve", "connect"]

URL_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
"""Schemes of a viewer's gRPC URL (``connect``)."""


class TelemetryError(RuntimeError):
    """An output could not be started, or failed; the message says why and what to do."""


def check_url(url: str) -> str:
    """``url`` if it is a viewer's gRPC proxy URL (``rerun+http://HOST:PORT/proxy``).

    Raises:
        ValueError: Another scheme, or no ``/proxy`` at the end.
    """
    if not url.startswith(URL_SCHEMES) or not url.rstrip("/").endswith("/proxy"):
        raise ValueError(
            f"connect URL must look like rerun+http://HOST:PORT/proxy (schemes "
            f"{', '.join(URL_SCHEMES)}), got {url!r}"
        )
    return url


@dataclasses.dataclass(frozen=True)
class TelemetryParams:
    """How telemetry samples and where it goes.

    Attributes:
        live: Live output at start: ``off``, ``spawn``, ``serve`` or ``connect``.
        connect_url: gRPC URL of a running viewer for ``connect``
            (``rerun+http://HOST:PORT/proxy``); None: rerun's default (127.0.0.1:9876).
        recordings_dir: Directory of generated recordings (created when needed).
        scalar_rate_hz: Rate of the scalar signals [Hz], in [100, 2000] (at most one row per
            control step): the control steps whose number is a multiple of
            ``round(1 / (rate * control_dt))`` (500 Hz: all).
            Rerun stores a row id and both time stamps (32 B) per row and entity, so the file
            size grows with this rate (measured, 30 s of the partial preset with the 3D scene and
            2 s writes: 100 Hz ~6.4 MB per simulated minute, 500 Hz ~17 MB).
        pose_rate_hz: Rate of the 3D frames (links, object, hand, arrows) [Hz], in (0, 120].
        live_period_s: Time between two sends of the always visible plots (alpha, ``F_H``,
            ``v_h``, ``v_adm``, ``v_d``) to the live viewer [s] (wall time in the thread,
            simulated time headless), in [0.02, 2]: their live latency. Each send costs one
            rerun chunk per entity (~0.1 ms of CPU each with rerun's threads, the dominating
            cost), so shorter costs more.
        live_3d_period_s: Time between two sends of the 3D frames and of the other plots
            (the blueprint's tabs: ``x_d``/EE, base, joint velocities, status, RTF, arm force)
            to the live viewer [s], in [live_period_s, 5]: every row and frame is sent, in
            batches; the 3D costs the most per send, and the viser UI is the smooth live 3D
            view.
        file_period_s: Time between two writes to a recording [s], in [0.05, 10]: bigger,
            fewer chunks keep the file small and cheap (~0.1 ms of CPU and ~1.7 kB per chunk,
            one chunk per entity and write); a process killed without its signal handler
            (SIGKILL) loses at most this much.
        application_id: Rerun application id (the viewer keeps one blueprint per id).
        min_free_mb: A recording stops (file kept) when its disk has less free space [MB].
        serve_memory_limit: Memory the served gRPC proxy keeps for late viewers (``512MiB``).
        spawn_port: Port of the native viewer for ``spawn``.
        window_s: Width of the plots' sliding window in the default blueprint [s].
    """

    live: LiveMode = "off"
    connect_url: str | None = None
    recordings_dir: str = "recordings"
    scalar_rate_hz: float = 100.0
    pose_rate_hz: float = 30.0
    live_period_s: float = 0.25
    live_3d_period_s: float = 2.0
    file_period_s: float = 2.0
    application_id: str = "cocarry"
    min_free_mb: float = 64.0
    serve_memory_limit: str = "512MiB"
    spawn_port: int = 9876
    window_s: float = 20.0

    def __post_init__(self) -> None:
        if self.live not in LIVE_MODES:
            raise ValueError(f"unknown live mode {self.live!r}; valid: {', '.join(LIVE_MODES)}")
        if self.connect_url is not None:
            check_url(self.connect_url)
        if not (100.0 <= self.scalar_rate_hz <= 2000.0):
            raise ValueError(f"scalar_rate_hz must be in [100, 2000] Hz, got {self.scalar_rate_hz}")
        if not (0.0 < self.pose_rate_hz <= 120.0):
            raise ValueError(f"pose_rate_hz must be in (0, 120] Hz, got {self.pose_rate_hz}")
        if not (0.02 <= self.live_period_s <= 2.0):
            raise ValueError(f"live_period_s must be in [0.02, 2] s, got {self.live_period_s}")
        if not (self.live_period_s <= self.live_3d_period_s <= 5.0):
            raise ValueError(
                f"live_3d_period_s must be in [live_period_s, 5] s, got {self.live_3d_period_s}"
            )
        if not (0.05 <= self.file_period_s <= 10.0):
            raise ValueError(f"file_period_s must be in [0.05, 10] s, got {self.file_period_s}")
        if not self.recordings_dir:
            raise ValueError("recordings_dir must be a directory path")
        if not (self.min_free_mb >= 0 and self.window_s > 0 and 0 < self.spawn_port < 65536):
            raise ValueError(
                "min_free_mb must be >= 0, window_s > 0 and spawn_port in 1..65535, got "
                f"{self.min_free_mb}, {self.window_s}, {self.spawn_port}"
            )


@dataclasses.dataclass
class TelemetryStats:
    """What telemetry did so far (read from any thread; values are approximate while running)."""

    sends: int = 0
    """Sends to any output."""
    rows: int = 0
    """Scalar rows taken from the step log (after decimation)."""
    frames: int = 0
    """3D frames taken."""
    poses: int = 0
    """Frames whose forward kinematics ran (once per frame, however many outputs send it)."""
    chunks: int = 0
    """Rerun chunks sent (all outputs)."""
    events: int = 0
    """Event-log lines taken."""
    cpu_s: float = 0.0
    """CPU time spent in the calling threads of telemetry (capture + build + send) [s]; the
    encoders/writers inside rerun run in their own threads (see
    :func:`~cocarry.app.telemetry.cost.measure_overhead`)."""
