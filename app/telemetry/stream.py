"""Rerun telemetry of a running session (:class:`Telemetry`): live streaming and ``.rrd`` files.

:class:`Telemetry` never runs inside a control step. It drains the session's step log (one row
per control step, :mod:`~cocarry.app.core.steplog`) in batches and takes
:meth:`~cocarry.app.core.session.Session.latest` snapshots for the 3D scene, either in its own
thread (:meth:`Telemetry.start`, the real-time demo, on wall time) or from the stepping loop
(:meth:`Telemetry.on_step`: trials, tests, the benchmark, on simulated time). A 3D frame every
``1 / pose_rate_hz``; the live viewer gets the always visible plots (alpha, ``F_H``, the
velocities) every ``live_period_s`` and the 3D with the other plots every ``live_3d_period_s``;
a recording is written every ``file_period_s``. Rows and frames are taken once and shared by
the outputs (:mod:`.columns`, :mod:`.kinematics`, :mod:`.outputs`).

Outputs, switchable at runtime: live (:meth:`Telemetry.set_live`, :mod:`.live`: ``spawn`` a
native viewer, ``serve`` rerun's web viewer on loopback (:mod:`.viewer`), ``connect`` to a
running one) and a recording (:meth:`Telemetry.start_recording`, :mod:`.recordings`; a switch
of object or controller keeps the file and is an event; every file carries the session's
command journal for replay, :mod:`.journal_file`). In twin mode a second world goes to every
output under ``/twin`` (:meth:`Telemetry.set_twin`, :mod:`.twin`). Failures never reach the
control loop: a recording that cannot start raises :class:`~.params.TelemetryError`; one that
fails later (its disk full or gone: reported by its writer process at once,
:mod:`.filewriter`) is stopped, what was written kept, the reason in :attr:`Telemetry.errors`,
the log, ``on_error`` and the event log. Entity paths and the layout: :mod:`.blueprint`.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from rerun.recording_stream import RecordingStream

from ..core.memory import ARROW_POOL_ENV, arrow_pool_backend
from ..core.snapshot import SessionLike, Snapshot
from ..core.steplog import COLUMN
from ..paper.path import TRACK_START_M, PathParams, path_waypoints
from . import blueprint as bp
from .columns import Columns, extend, scalar_columns, scalar_layout
from .events import new_notices, send_events
from .filewriter import FileWriter
from .journal_file import JournalRecorder
from .kinematics import Frame, Kinematics, frame_values
from .live import LiveOutputs
from .outputs import BlueprintSource, Output, disconnect, due, new_stream
from .params import LiveMode, TelemetryError, TelemetryParams, TelemetryStats
from .recordings import SINK_STUCK, check_space, close_file_sink, new_recording_file, open_file_sink
from .scene import send_shapes, send_static
from .twin import TwinFeed
from .viewer import ServedViewer

__all__ = ["Telemetry"]

_LOG = logging.getLogger(__name__)

_SPACE_CHECK_S = 2.0
"""Time between two free-space checks of a recording's disk [s, wall]."""


def _warn_unless_system_arrow_pool() -> None:
    """Once per process: a pool other than the system's keeps what rerun's threads free
    (``cocarry.app.core.memory``), so a long demo grows with every recording file."""
    global _POOL_CHECKED
    if _POOL_CHECKED:
        return
    _POOL_CHECKED = True
    backend = arrow_pool_backend()
    if backend != "system":
        _LOG.warning(
            "pyarrow allocates from %s, not the system allocator (pyarrow was loaded before "
            "cocarry.app, or %s says so): a long-running demo grows with each recording file",
            backend,
            ARROW_POOL_ENV,
        )


_POOL_CHECKED = False


class Telemetry(LiveOutputs):
    """Streams and records a session to rerun (see the module docstring).

    Args:
        session: The session (reads :attr:`log`, :meth:`latest`, :attr:`model`).
        params: Telemetry parameters; ``params.live`` is started at once.
        track_points: Polyline of the paper's path [m], Shape (n, 3); None: the path's corners
            (:func:`~cocarry.app.paper.path.path_waypoints`) from :data:`TRACK_START_M`.
        on_error: Called (from the telemetry thread) with a message when an output fails
            after it started (e.g. the UI shows it as a notification).

    Raises:
        TelemetryError: ``params.live`` could not be started.

    Thread safety: every public method may be called from any thread (one lock); none of
    them is ever called by the control loop, except :meth:`on_step` in headless runs.
    """

    def __init__(
        self,
        session: SessionLike,
        params: TelemetryParams | None = None,
        track_points: np.ndarray | None = None,
        on_error: Callable[[str], None] | None = None,
    ) -> None:
        _warn_unless_system_arrow_pool()
        self.session = session
        self.params = TelemetryParams() if params is None else params
        p = self.params
        self.on_error = on_error
        self.stats = TelemetryStats()
        self.errors: list[str] = []
        """Failures of outputs after they started, oldest first."""
        self._dt = float(session.control_dt_s)
        self._dt_ns = round(self._dt * 1e9)
        self._scalar_every = max(1, round(1.0 / (p.scalar_rate_hz * self._dt)))
        self._pose_every = max(1, round(1.0 / (p.pose_rate_hz * self._dt)))
        self._track = (
            path_waypoints(TRACK_START_M, PathParams())
            if track_points is None
            else np.asarray(track_points)
        )
        self._layout = scalar_layout()
        self._blueprint = bp.default_blueprint(p.window_s)
        self._blueprint_source = BlueprintSource(p.application_id, self._blueprint)
        self._lock = threading.RLock()
        self._seq = session.log.count
        self._twin: TwinFeed | None = None
        self._journal: JournalRecorder | None = None
        """The current recording's command journal (:mod:`.journal_file`), or None."""
        self._kin: Kinematics | None = None
        self._kin_version = -1
        self._live: Output | None = None
        self._live_mode: LiveMode = "off"
        self._served: ServedViewer | None = None
        self._file_rec: RecordingStream | None = None
        """Every recording's rerun stream, made at the first one (:meth:`_file_stream`)."""
        self._file: Output | None = None
        self._file_path: Path | None = None
        self._writer: FileWriter | None = None
        self.write_fault_at_s: float | None = None
        """When the last recording's file writer failed (``CLOCK_MONOTONIC`` [s]), or None."""
        self._next_space_check = 0.0
        self._steps_seen = 0
        self._last_frame_step = -1
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._closed = False
        snap = session.latest()
        self._snap = snap
        self._seen_notices = snap.notice_count
        self._last_paused = bool(snap.paused)
        if p.live != "off":
            self.set_live(p.live, p.connect_url)

    # ------------------------------------------------------------------ properties
    @property
    def recording(self) -> bool:
        """Whether a recording is being written."""
        return self._file is not None

    @property
    def recording_path(self) -> Path | None:
        """The file being written, or None."""
        return self._file_path

    @property
    def recordings_dir(self) -> Path:
        """Where generated recordings go."""
        return Path(self.params.recordings_dir)

    @property
    def scalar_rate_hz(self) -> float:
        """Rate of the scalar rows actually taken (every n-th control step) [Hz]."""
        return 1.0 / (self._scalar_every * self._dt)

    @property
    def pose_rate_hz(self) -> float:
        """Rate of the 3D frames actually taken headless (every n-th control step) [Hz]."""
        return 1.0 / (self._pose_every * self._dt)

    def _outputs(self) -> list[Output]:
        return [o for o in (self._live, self._file) if o is not None]

    # ------------------------------------------------------------------ static content
    def _kinematics(self, snap: Snapshot) -> Kinematics | None:
        """The forward kinematics of ``snap``'s model (rebuilt when the model changed); None
        while the model is being swapped."""
        if self._kin is None or snap.model_version != self._kin_version:
            model = self.session.model
            if model.nq != len(snap.qpos):  # the model is being swapped right now: next time
                return None
            for out in self._outputs():  # frames of the old model go out first
                if out.frames:
                    self._flush_output(out)
            old, kin = self._kin, Kinematics(model)
            self._kin, self._kin_version = kin, snap.model_version
            if old is not None and old.signature != kin.signature:
                for out in self._outputs():  # other robot/human geoms: new static shapes
                    self._guarded(out, lambda rec: send_shapes(rec, kin))
        return self._kin

    def _send_static(self, rec: RecordingStream) -> None:
        send_static(rec, self._layout, self._kinematics(self._snap), self._track)
        if self._twin is not None:
            self._twin.send_static(rec)

    # ------------------------------------------------------------------ twin world
    def set_twin(self, twin: SessionLike | None, label: str = "twin") -> None:
        """Stream and record a second world beside the session, or stop (None); any thread.

        From now on every output (live and file) also gets ``twin``'s scalars (its own step
        log, drained and decimated like the session's) and 3D frames (its own forward
        kinematics: it may carry another object) under the entity root ``/twin/``; the
        session keeps the root ``/`` (every path as without a twin). The twin's rows and
        frames are put on the session's step numbers (:class:`~.twin.StepAlignment`), so
        both share the timelines; the default blueprint overlays their alpha and ``|F_H|``.
        Its static content goes to every output now and to each one started while it is
        attached. Attaching and detaching are events (``twin world attached: admittance``);
        a new twin replaces the old one; None sends what waits of the old twin first.

        Args:
            twin: The twin session, stepped with the session (e.g. by
                :class:`~cocarry.app.core.twin.TwinPair`); None detaches.
            label: How series names and events name it (``TwinSpec.label``).

        Raises:
            ValueError: The twin's control period is not the session's.
        """
        if twin is not None and float(twin.control_dt_s) != self._dt:
            raise ValueError(
                f"the twin's control period ({twin.control_dt_s} s) must be the session's "
                f"({self._dt} s)"
            )
        with self._lock:
            old, outputs = self._twin, self._outputs()
            if old is not None:
                self._collect()
                for out in outputs:
                    self._flush_output(out)
                    out.clear_twin()
                self._twin = None
                self._event_locked(f"twin world detached: {old.label}")
            if twin is None:
                return
            feed = TwinFeed(twin, label, self._layout, self._scalar_every, self._dt_ns, self.stats)
            self._twin = feed
            for out in outputs:
                self._guarded(out, feed.send_static)
            self._event_locked(f"twin world attached: {label}")

    # ------------------------------------------------------------------ recording
    def start_recording(
        self,
        directory: str | os.PathLike[str] | None = None,
        path: str | os.PathLike[str] | None = None,
    ) -> Path:
        """Start writing a ``.rrd`` file; returns its path (the current one if already recording).

        Args:
            directory: Where to put a generated name (default :attr:`recordings_dir`). The UI
                passes nothing: names are always generated, never user text.
            path: An explicit file (CLI ``--record FILE.rrd``, tests); overrides ``directory``.

        Raises:
            TelemetryError: The directory/file cannot be created or written, or the disk is
                almost full; nothing else changes (the simulation goes on).
        """
        with self._lock:
            if self._file is not None and self._file_path is not None:
                return self._file_path
            snap = self._snap
            target = new_recording_file(
                self.params.recordings_dir if directory is None else directory,
                path,
                snap.object_name,
                snap.controller,
                self.params.min_free_mb,
            )
            rec, writer = self._file_stream(), None
            try:
                writer = open_file_sink(rec, target, self._blueprint_source.storage())
                rec.send_recording_name(target.stem)
                self._send_static(rec)
                journal = JournalRecorder.start(self.session)
                if journal is not None:
                    journal.send_header(rec)
            except Exception as error:
                if not disconnect(rec):
                    self._file_rec = None
                if writer is not None:
                    writer.close()
                raise TelemetryError(
                    f"cannot write the recording {str(target)!r}: {error}"
                ) from error
            period = self.params.file_period_s
            self._file = Output("file", rec, period, period, fast=self._layout, slow=[])
            self._file_path, self._writer, self._journal = target, writer, journal
            self._next_space_check = time.monotonic() + _SPACE_CHECK_S
            self._event_locked(
                f"recording started: {target.name} (object {snap.object_name}, "
                f"controller {snap.controller})"
            )
            return target

    def _file_stream(self) -> RecordingStream:
        """The recordings' one stream; a new file is a new sink of it.

        rerun 0.41 keeps native memory for every stream it made, ≈ 0.9 kB per chunk the
        stream carried, after the stream is gone: a stream per 10-minute file grew the
        process by ≈ 1.6 MB per file, one stream with a new file sink per file stays flat.
        So all files of one telemetry are one rerun recording (one recording id, each file
        with its own name): the files of a rotation line up on one timeline when opened
        together. A stream whose sink could not be shut down is replaced.
        """
        if self._file_rec is None:
            self._file_rec = new_stream(self.params.application_id)
        return self._file_rec

    def stop_recording(self) -> Path | None:
        """Send what is pending, close the file (flushed, with its footer); returns its path."""
        with self._lock:
            if self._file is None:
                return None
            self._collect()
            self._event_locked("recording stopped")
            self._flush_output(self._file)
            return self._close_file()

    def send_to_recording(self, action: Callable[[RecordingStream], Any]) -> bool:
        """``action(rec)`` on the recording's stream (:mod:`.labels`); False: no file open, or
        the write failed (the file is then stopped and the fault reported)."""
        with self._lock:
            if self._file is not None:
                self._guarded(self._file, action)
            return self._file is not None

    def _close_file(self) -> Path | None:
        out, path, writer = self._file, self._file_path, self._writer
        self._file, self._file_path, self._writer, self._journal = None, None, None, None
        if out is not None and writer is not None:
            problems = close_file_sink(out.rec, writer)
            if SINK_STUCK in problems:
                self._file_rec = None
            for problem in problems:
                self._error(f"recording {path}: {problem}")
        return path

    def _fail_file(self, why: str, flush: bool = False, kept: bool = True) -> None:
        """Stop the recording after a fault (``flush``: pending data first; ``kept``: file left)."""
        path, out = self._file_path, self._file
        if flush and out is not None:
            self._collect()
            out.events.append((self._snap.step, f"recording stopped: {why}", "ERROR"))
            self._flush_output(out)
        self._close_file()
        tail = f"the file so far is kept: {path}" if kept else f"the file is gone: {path}"
        self._error(f"recording stopped ({why}); {tail}")

    def _check_file(self) -> None:
        """Stop the recording at once when its writer failed (disk full, file or directory
        removed: what was written stays readable), or, checked every few seconds, when its
        disk fills up (pending data written first)."""
        fault = self._writer.poll() if self._writer is not None else None
        if fault is not None:
            self.write_fault_at_s = fault.at_s
            self._fail_file(fault.message, kept=fault.file_kept)
        elif self._file is not None and time.monotonic() >= self._next_space_check:
            self._next_space_check = time.monotonic() + _SPACE_CHECK_S
            try:
                folder = self._file_path.parent if self._file_path else Path(".")
                check_space(folder, self.params.min_free_mb)
            except TelemetryError as error:
                self._fail_file(str(error), flush=True)

    # ------------------------------------------------------------------ events
    def event(self, text: str, level: str = "INFO") -> None:
        """Add a line to the event log (``/events``), e.g. a parameter change from the UI."""
        with self._lock:
            self._event_locked(str(text), level)

    def _event_locked(self, text: str, level: str = "INFO", step: int | None = None) -> None:
        item = (self._snap.step if step is None else step, text, level)
        for out in self._outputs():
            out.events.append(item)
        self.stats.events += 1

    def _error(self, text: str) -> None:
        _LOG.warning("telemetry: %s", text)
        self.errors.append(text)
        self._event_locked(text, "ERROR")
        if self.on_error is not None:
            try:
                self.on_error(text)
            except Exception:
                _LOG.exception("telemetry on_error callback failed")

    def _scan_snapshot(self, snap: Snapshot) -> None:
        """The session's new notices (coalesced parameter changes included) and pause/resume
        as events."""
        events, self._seen_notices = new_notices(snap, self._seen_notices)
        for step, text, level in events:
            self._event_locked(text, level, step)
        paused = bool(snap.paused)
        if paused != self._last_paused:
            self._event_locked("paused" if paused else "resumed", "INFO", snap.step)
            self._last_paused = paused

    # ------------------------------------------------------------------ sampling and sending
    def capture(self, snap: Snapshot | None = None) -> None:
        """Take one 3D frame and the new events from a snapshot (default ``session.latest()``)."""
        t0 = time.thread_time()
        with self._lock:
            twin = self._twin  # read before the session: see TwinFeed's StepAlignment
            twin_snap = twin.session.latest() if twin is not None else None
            snap = self.session.latest() if snap is None else snap
            self._snap = snap
            self._scan_snapshot(snap)
            outputs = self._outputs()
            if twin is not None and twin_snap is not None:
                for step, text, level in twin.capture(twin_snap, snap.step, outputs, self._guarded):
                    self._event_locked(text, level, step)
            if (
                snap.step != self._last_frame_step
                and outputs
                and self._kinematics(snap) is not None
            ):
                frame = Frame(snap, frame_values(snap))
                for out in outputs:
                    out.frames.append(frame)
                self._last_frame_step = snap.step
                self.stats.frames += 1
        self.stats.cpu_s += time.thread_time() - t0

    def _collect(self) -> None:
        """Move the step log's new rows (decimated) to every output's queue."""
        rows, self._seq = self.session.log.since(self._seq)
        outputs = self._outputs()
        if self._twin is not None:
            self._twin.collect(outputs)
        if not len(rows) or not outputs:
            return
        steps = rows[:, COLUMN["step"]].astype(np.int64)
        if self._scalar_every > 1:
            rows = rows[steps % self._scalar_every == 0]
        if len(rows):
            ext = extend(rows)  # once, shared by every output
            for out in outputs:
                out.rows.append(ext)
                if out.slow:
                    out.slow_rows.append(ext)
            self.stats.rows += len(rows)

    def send(self, now_s: float | None = None) -> int:
        """Drain the step log and send to every output that is due (all when ``now_s`` is None).

        Args:
            now_s: The clock the periods are measured on (wall or simulated time) [s].

        Returns:
            The number of outputs sent to.
        """
        t0 = time.thread_time()
        with self._lock:
            self._check_file()
            ready = [
                out
                for out in self._outputs()
                if now_s is None or due(now_s, out.due_s, out.period_s)
            ]
            if not ready:
                return 0
            self._collect()
            for out in ready:
                if out is not self._live and out is not self._file:
                    continue  # closed just now (a failure)
                if now_s is not None:
                    out.due_s = now_s + out.period_s
                self._flush_output(out, now_s)
        self.stats.cpu_s += time.thread_time() - t0
        return len(ready)

    def flush(self) -> None:
        """Send everything pending to every output now (does not close anything)."""
        self.send(None)

    def wait_sent(self, timeout_s: float = 5.0) -> None:
        """:meth:`flush`, then block until rerun handed it all to the sinks (file, gRPC)."""
        self.flush()
        with self._lock:
            for out in self._outputs():
                self._guarded(out, lambda rec: rec.flush(timeout_sec=timeout_s))

    def _flush_output(self, out: Output, now_s: float | None = None) -> None:
        """Send what waits for ``out`` (the 3D frames only when they are due at ``now_s``)."""
        batches: list[Columns] = []
        if out.rows:
            blocks, out.rows = out.rows, []
            batches.append(scalar_columns(blocks, out.fast, self._dt_ns))
        slow_due = now_s is None or due(now_s, out.frames_due_s, out.frames_period_s)
        waiting = out.frames or out.slow_rows or out.twin_frames or out.twin_slow_rows
        slow_due = slow_due and bool(waiting)
        if slow_due:
            if now_s is not None:
                out.frames_due_s = now_s + out.frames_period_s
            if out.slow_rows:
                blocks, out.slow_rows = out.slow_rows, []
                batches.append(scalar_columns(blocks, out.slow, self._dt_ns))
            frames, out.frames = out.frames, []
            if frames and self._kin is not None:
                batches.append(self._frame_columns(frames, self._kin))
        if self._twin is not None:
            batches += self._twin.batches(out, slow_due)
        for cols in batches:
            self.stats.chunks += self._guarded(out, cols.send) or 0
        journal = self._journal
        if out is self._file and journal is not None:
            lost = self._guarded(out, lambda rec: journal.send(rec, self._dt_ns))
            if lost:
                self._event_locked(lost, "ERROR")
        if out.events:
            events, out.events = out.events, []
            self._guarded(out, lambda rec: send_events(rec, events, self._dt_ns))
        self.stats.sends += 1

    def _frame_columns(self, frames: list[Frame], kin: Kinematics) -> Columns:
        steps = np.array([f.snap.step for f in frames], dtype=np.int64)
        cols = Columns(steps, self._dt_ns)
        self.stats.poses += kin.frame_columns(frames, cols)
        return cols

    def _guarded(self, out: Output, action: Callable[[RecordingStream], Any]) -> Any:
        """``action(out.rec)``; on failure the output is closed and the reason reported."""
        try:
            return action(out.rec)
        except Exception as error:
            if out is self._file:
                self._fail_file(f"write failed: {error}")
            elif out is self._live:
                self._fail_live(out, error)
            return None

    # ------------------------------------------------------------------ drivers
    def on_step(self, session: Any = None) -> None:
        """Headless driver: call after every :meth:`Session.step` (``session.run(s, on_step=)``).

        Takes a 3D frame every ``1 / pose_rate_hz`` and sends to each output every period,
        both in *simulated* time.
        """
        del session
        self._steps_seen += 1
        if self._steps_seen % self._pose_every == 0:
            self.capture()
            self.send(self._steps_seen * self._dt)

    def start(self) -> None:
        """Run :meth:`capture`/:meth:`send` in a daemon thread (real-time demo); idempotent."""
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="cocarry-telemetry", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        period = 1.0 / self.params.pose_rate_hz
        while not self._stop.wait(period):
            try:
                self.capture()
                self.send(time.monotonic())
            except Exception as error:  # never let the thread die silently
                _LOG.exception("telemetry step failed")
                self.errors.append(f"telemetry step failed: {error}")
                time.sleep(0.5)

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the thread (outputs stay open; see :meth:`close`)."""
        self._stop.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout_s)
        self._thread = None

    def close(self, read_session: bool = True) -> Path | None:
        """Stop the thread, send what is pending, close the recording and the live output.

        Args:
            read_session: Take the last snapshot and step-log rows first. A signal handler
                passes False: the interrupted main thread may hold the session's locks.

        Idempotent; returns the path of the recording that was closed, if any.
        """
        self.stop()
        with self._lock:
            if self._closed:
                return None
            self._closed = True
            path = None
            try:
                if read_session:
                    self.capture()
                    self._collect()
                for out in self._outputs():
                    self._flush_output(out)
            except Exception:
                _LOG.exception("telemetry: final send failed")
            if self._file is not None:
                self._event_locked("recording stopped")
                self._flush_output(self._file)
                path = self._close_file()
            self._stop_live()
            if self._file_rec is not None:
                disconnect(self._file_rec)
            return path

    def __enter__(self) -> Telemetry:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
