"""The live half of :class:`~cocarry.app.telemetry.stream.Telemetry`: a native viewer
(``spawn``), rerun's web viewer served on loopback (``serve``, :mod:`.viewer`) or a running
viewer (``connect``), switchable at runtime.

:class:`LiveOutputs` is Telemetry's base class: it owns the live output's stream, mode and
served viewer; Telemetry supplies the static content, the flushing and the event log.
"""

from __future__ import annotations

import abc
import contextlib
import threading
from typing import Any

import rerun_bindings as bindings
from rerun.recording_stream import RecordingStream

from .columns import ScalarEntity
from .outputs import BlueprintSource, Output, close_stream, new_stream
from .params import LIVE_MODES, LiveMode, TelemetryError, TelemetryParams, check_url
from .viewer import ServedViewer

__all__ = ["LiveOutputs"]


class LiveOutputs(abc.ABC):
    """The live output of a telemetry (see the module docstring); every public method may be
    called from any thread (the telemetry's lock)."""

    params: TelemetryParams
    _lock: threading.RLock
    _layout: list[ScalarEntity]
    _blueprint: Any
    _blueprint_source: BlueprintSource
    _live: Output | None
    _live_mode: LiveMode
    _served: ServedViewer | None

    @abc.abstractmethod
    def _send_static(self, rec: RecordingStream) -> None:
        """Send everything static to a new output's stream."""

    @abc.abstractmethod
    def _flush_output(self, out: Output, now_s: float | None = None) -> None:
        """Send what waits for ``out``."""

    @abc.abstractmethod
    def _event_locked(self, text: str, level: str = "INFO", step: int | None = None) -> None:
        """Add a line to the event log (lock held)."""

    @abc.abstractmethod
    def _error(self, text: str) -> None:
        """Report a failure of an output after it started."""

    # ------------------------------------------------------------------ properties
    @property
    def live_mode(self) -> LiveMode:
        """Current live output (``off``, ``spawn``, ``serve``, ``connect``)."""
        return self._live_mode

    @property
    def viewer_url(self) -> str | None:
        """Link to the served web viewer (``serve`` mode, loopback), else None."""
        return self._served.viewer_url if self._served is not None else None

    @property
    def grpc_url(self) -> str | None:
        """gRPC URL of the served proxy (``rerun --connect URL`` opens a native viewer on it)."""
        return self._served.grpc_url if self._served is not None else None

    @property
    def served_pid(self) -> int | None:
        """Process id of the served viewer (``serve`` mode), else None."""
        return self._served.pid if self._served is not None else None

    # ------------------------------------------------------------------ switching
    def set_live(self, mode: str, url: str | None = None) -> str | None:
        """Switch the live output; returns :attr:`viewer_url` (``serve``) or None.

        Args:
            mode: ``off``, ``spawn``, ``serve`` or ``connect``.
            url: For ``connect``: ``rerun+http://HOST:PORT/proxy`` (None: 127.0.0.1:9876).

        Raises:
            TelemetryError: The output could not be started (live is then ``off``).
            ValueError: Unknown mode or malformed URL.
        """
        if mode not in LIVE_MODES:
            raise ValueError(f"unknown live mode {mode!r}; valid: {', '.join(LIVE_MODES)}")
        if url is not None:
            check_url(url)
        with self._lock:
            self._stop_live()
            if mode == "off":
                return None
            rec = new_stream(self.params.application_id)
            try:
                self._connect_live(rec, mode, url)
                self._send_static(rec)
            except Exception as error:
                close_stream(rec)
                self._stop_live()
                if isinstance(error, TelemetryError):
                    raise
                raise TelemetryError(f"cannot start live rerun output {mode!r}: {error}") from error
            self._live = self._live_output(rec)
            self._live_mode = mode  # type: ignore[assignment]
            where = f" ({self.viewer_url})" if self._served is not None else ""
            self._event_locked(f"live output: {mode}{where}")
            return self.viewer_url

    def _connect_live(self, rec: RecordingStream, mode: str, url: str | None) -> None:
        """Point ``rec`` at a native viewer (``spawn``), a served one or ``url`` (``connect``)."""
        if mode == "spawn":
            rec.spawn(port=self.params.spawn_port, default_blueprint=self._blueprint)
        elif mode == "serve":
            self._served = ServedViewer(self.params.serve_memory_limit)
            bindings.connect_grpc(
                self._served.grpc_url, self._blueprint_source.storage(), rec.to_native()
            )
        else:
            bindings.connect_grpc(url, self._blueprint_source.storage(), rec.to_native())

    def _live_output(self, rec: RecordingStream) -> Output:
        """The live output's queues and cadences around an open stream (static data sent)."""
        p = self.params
        return Output(
            "live",
            rec,
            p.live_period_s,
            max(p.live_period_s, p.live_3d_period_s),
            fast=[e for e in self._layout if e.fast],
            slow=[e for e in self._layout if not e.fast],
        )

    def _stop_live(self) -> None:
        out, self._live, self._live_mode = self._live, None, "off"
        if out is not None:
            with contextlib.suppress(Exception):
                self._flush_output(out)
            close_stream(out.rec)
        self._close_served()

    def _fail_live(self, out: Output, error: Exception) -> None:
        """The live output failed while sending: turn it off (nothing flushed) and report."""
        mode = self._live_mode
        self._live, self._live_mode = None, "off"
        close_stream(out.rec, 0.0)
        self._close_served()
        self._error(f"live output {mode} failed and was turned off: {error}")

    def _close_served(self) -> None:
        if self._served is not None:
            self._served.close()
            self._served = None
