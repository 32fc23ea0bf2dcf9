"""One rerun output (live or file): its recording stream, cadences and queues.

Each output is its own rerun recording (own recording id, own stream) with its own cadence;
the files one after the other are sinks of one stream (``Telemetry._file_stream``). One
stream with both sinks (``set_sinks``) was measured too: a second sink costs nearly what a
second stream does (each sink encodes every chunk) and the file would get the live cadence's
many small chunks. Every output opens with the same default blueprint
(:class:`BlueprintSource`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
import uuid
from typing import Any

import numpy as np
import rerun_bindings as bindings
from rerun.recording_stream import RecordingStream
from rerun_bindings import ChunkBatcherConfig

from .columns import ScalarEntity
from .kinematics import Frame

__all__ = ["BlueprintSource", "Output", "close_stream", "disconnect", "due", "new_stream"]

_BATCHER_TICK_S = 1.0
_DISCONNECT_TIMEOUT_S = 5.0


def new_stream(application_id: str) -> RecordingStream:
    """A fresh recording stream (new recording id) for one output, not connected yet.

    Telemetry sends ready-made chunks, which rerun passes on at once; its batcher only holds
    the few ``log`` calls (static shapes, names). The gRPC default (LOW_LATENCY, a tick every
    8 ms) cost ~2.5 ms of CPU per wall second while idle; a 1 s tick ~0.3.
    """
    return RecordingStream(
        application_id,
        recording_id=uuid.uuid4(),
        batcher_config=ChunkBatcherConfig(flush_tick=_BATCHER_TICK_S),
    )


def disconnect(rec: RecordingStream, timeout_s: float = _DISCONNECT_TIMEOUT_S) -> bool:
    """``rec.disconnect()`` with a deadline; False if it did not return in ``timeout_s``.

    rerun's disconnect flushes the old sink and can wait forever for a file writer that died
    (e.g. of a full disk); a stuck stream is abandoned to a daemon thread instead of hanging
    the demo's shutdown.
    """

    def run() -> None:
        with contextlib.suppress(Exception):
            rec.disconnect()

    thread = threading.Thread(target=run, name="cocarry-rerun-disconnect", daemon=True)
    thread.start()
    thread.join(timeout_s)
    return not thread.is_alive()


def close_stream(rec: RecordingStream, timeout_s: float = 2.0) -> None:
    """Flush ``rec`` (at most ``timeout_s`` [s]) and disconnect it; never raises."""
    with contextlib.suppress(Exception):
        rec.flush(timeout_sec=timeout_s)
    disconnect(rec)


class BlueprintSource:
    """The default blueprint from one rerun blueprint stream for the telemetry's lifetime.

    rerun 0.41's ``save(default_blueprint=...)``, ``connect_grpc`` and ``spawn`` build a new
    blueprint stream per call and never return ≈ 0.95 MB of native memory per stream
    (≈ 1 MB per file rotation in an all-day demo). Re-logging the same blueprint into a
    fresh memory sink of one stream writes the same chunks into every output. Uses rerun's
    private ``_log_to_stream``/``_from_native`` (as ``create_in_memory_blueprint`` does):
    rerun-sdk is pinned, and a test checks every rotated file carries the blueprint.
    """

    def __init__(self, application_id: str, blueprint: Any) -> None:
        self._blueprint = blueprint.to_blueprint()
        self._stream = RecordingStream._from_native(
            bindings.new_blueprint(
                application_id=application_id,
                make_default=False,
                make_thread_default=False,
                default_enabled=True,
            )
        )
        self._stream.set_time("blueprint", sequence=0)

    def storage(self) -> Any:
        """A memory sink holding the whole blueprint, for one output."""
        storage = self._stream.memory_recording().storage
        self._blueprint._log_to_stream(self._stream)
        self._stream.flush()
        return storage


@dataclasses.dataclass
class Output:
    """One rerun output (live or file) and what is waiting to be sent to it.

    The scalar entities of ``fast`` go out every ``period_s``; the other scalars (``slow``)
    and the 3D frames every ``frames_period_s``. Row blocks and frames are shared objects:
    every output queues the same arrays (computed once), never copies.
    """

    name: str
    rec: RecordingStream
    period_s: float
    frames_period_s: float
    """The 3D frames go out less often than the scalars (all of them, in bigger batches)."""
    fast: list[ScalarEntity]
    slow: list[ScalarEntity]
    due_s: float = -math.inf
    frames_due_s: float = -math.inf
    rows: list[np.ndarray] = dataclasses.field(default_factory=list)
    """Extended step-log rows for ``fast``, Shape (n, N_EXT) each."""
    slow_rows: list[np.ndarray] = dataclasses.field(default_factory=list)
    """The same row blocks, for ``slow`` (empty when ``slow`` is)."""
    frames: list[Frame] = dataclasses.field(default_factory=list)
    """The 3D frames to send (forward kinematics runs at send time)."""
    events: list[tuple[int, str, str]] = dataclasses.field(default_factory=list)
    """Event-log lines to send: (step, text, level)."""
    twin_rows: list[np.ndarray] = dataclasses.field(default_factory=list)
    """The twin world's rows (steps on the session's numbering), as ``rows``
    (:mod:`.twin`)."""
    twin_slow_rows: list[np.ndarray] = dataclasses.field(default_factory=list)
    twin_frames: list[Frame] = dataclasses.field(default_factory=list)

    def clear_twin(self) -> None:
        """Drop what waits of the twin world (it was detached)."""
        self.twin_rows, self.twin_slow_rows, self.twin_frames = [], [], []


def due(now_s: float, due_s: float, period_s: float) -> bool:
    """Whether ``now_s`` reached ``due_s`` (or the clock changed: due more than a period away)."""
    return now_s >= due_s or due_s - now_s > period_s
