"""Rerun telemetry of a running :class:`~core.session.Session`: live streaming and ``.rrd`` files.

:class:`Telemetry` never runs inside a control step. It drains the session's
:class:`~cocarry.app.core.steplog.StepLog` (one row per control step) in batches and takes
:meth:`~cocarry.app.core.session.Session.latest` snapshots for the 3D scene, either

* in its own thread (:meth:`Telemetry.start`, for the real-time demo), on wall time; or
* headless, from the stepping loop (:meth:`Telemetry.on_step`, for trials, tests and
  :func:`measure_overhead`), on simulated time:

a 3D frame every ``1 / pose_rate_hz``; the live viewer gets the always visible plots
(alpha, ``F_H``, the velocities) every ``live_period_s`` (0.25 s: the live latency) and the 3D
frames with the other plots every ``live_3d_period_s`` (2 s); a recording is written every
``file_period_s`` (2 s). Each send turns the rows and frames waiting for that output into
Arrow columns, one rerun chunk per entity (the SDK's ``send_arrow_chunk``). Rows and frames are
taken once and shared by the outputs (derived columns and forward kinematics computed once).
Rerun's cost is per chunk (~0.1 ms of CPU here with its encoder/writer threads, and ~1.7 kB of
schema in a file), hardly per value: this is ~40x cheaper than one ``log`` call per scalar and
~3x cheaper than one ``send_columns`` call per entity (measured here), vectors are one
multi-series entity each, the 3D scene is a handful of entities with instance poses, and a
recording written every 2 s stays small. One stream with both sinks (``set_sinks``) was
measured too: a second sink costs nearly what a second stream does (each sink encodes every
chunk) and the file would get the live cadence's many small chunks, so each output keeps its
own stream and cadence.

Outputs (any combination, switchable at runtime):

* live (:meth:`Telemetry.set_live`): ``spawn`` (native viewer), ``serve`` (rerun's web viewer
  and gRPC proxy in a ``rerun --serve-web --bind 127.0.0.1`` subprocess: loopback only, the
  link is :attr:`Telemetry.viewer_url`), ``connect`` (a running viewer's gRPC URL);
* a recording (:meth:`Telemetry.start_recording`): a ``.rrd`` file, named
  ``<UTC timestamp>_<object>_<controller>.rrd`` under the recordings directory. A switch of
  object or controller keeps the same file and appears in the event log. Each output is its
  own rerun recording (own recording id) with the static scene and the default blueprint.

Failures never reach the control loop: a recording that cannot be created raises
:class:`TelemetryError` with the reason; one that fails later (write error, disk almost full)
is stopped, the file is kept, and the reason goes to :attr:`Telemetry.errors`, the log, the
``on_error`` callback and the event log. :func:`install_signal_flush` makes Ctrl-C and SIGTERM
close the files properly (the app calls it; importing this module installs nothing).

Entity paths, timelines and the layout: :mod:`app.blueprint`.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import dataclasses
import datetime
import logging
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
import uuid
import weakref
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal, Protocol

import mujoco
import numpy as np
import pyarrow as pa
import rerun.archetypes as rra
import rerun_bindings as bindings
from rerun._send_columns import TimeColumn
from rerun.recording_stream import RecordingStream
from rerun_bindings import ChunkBatcherConfig

from ...scenes.robot import ROBOT_JOINTS
from ..core import commands as cmd
from ..core.snapshot import Snapshot
from ..core.steplog import COLUMN, StepLog
from . import blueprint as bp

__all__ = [
    "LIVE_MODES",
    "Telemetry",
    "TelemetryCost",
    "TelemetryError",
    "TelemetryParams",
    "TelemetryStats",
    "install_signal_flush",
    "measure_overhead",
    "paper_path_target",
    "recording_name",
]

_LOG = logging.getLogger(__name__)

LIVE_MODES = ("off", "spawn", "serve", "connect")
"""Live streaming modes: nothing, native viewer, loopback web viewer, a running viewer."""

LiveMode = Literal["off", "spawn", "serve", "connect"]

_INDEX = [bp.STEP_TIMELINE, bp.TIME_TIMELINE]
_FORCE_SCALE_M_N = 0.02  # same as the viser arrows: 10 N -> 0.2 m
_VEL_SCALE_M_MS = 1.0
_ALPHA_RIGID_RGB = (40, 110, 230)  # the viser UI's object colours at alpha 0 / 1
_ALPHA_DEFORMABLE_RGB = (245, 140, 20)
_URL_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
_BATCHER_TICK_S = 1.0


_DISCONNECT_TIMEOUT_S = 5.0


def _disconnect(rec: RecordingStream, timeout_s: float = _DISCONNECT_TIMEOUT_S) -> bool:
    """``rec.disconnect()`` with a deadline; False if it did not return in ``timeout_s``.

    rerun's disconnect flushes the old sink and can wait forever for a file writer that died
    (seen after a flush had reported an ENOSPC-dead writer); a stuck stream is abandoned to a
    daemon thread instead of hanging the demo's shutdown.
    """

    def run() -> None:
        with contextlib.suppress(Exception):
            rec.disconnect()

    thread = threading.Thread(target=run, name="cocarry-rerun-disconnect", daemon=True)
    thread.start()
    thread.join(timeout_s)
    return not thread.is_alive()


class _BlueprintSource:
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


class TelemetryError(RuntimeError):
    """An output could not be started, or failed; the message says why and what to do."""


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
            _check_url(self.connect_url)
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
    encoders/writers inside rerun run in their own threads (see :func:`measure_overhead`)."""


@dataclasses.dataclass(frozen=True)
class _ScalarEntity:
    """One scalar entity (multi-series) and where its series come from."""

    entity: str
    cols: list[int]
    """Columns of the extended step-log row (see :func:`_extend`), one per series."""
    names: list[str]
    colours: list[int] | None
    """RGBA as u32, one per series; None: the viewer's."""
    fast: bool
    """Sent to the live viewer every ``live_period_s`` (the always visible plots of the
    default blueprint: alpha, ``F_H``, the velocities); the others go with the 3D frames."""


@dataclasses.dataclass
class _Frame:
    """One 3D frame: a snapshot and, once computed (at the first send that needs it, shared by
    every output), the world poses of the drawn geoms."""

    snap: Snapshot
    values: np.ndarray
    """The frame's vectors and scalars (see :func:`_frame_values`), Shape (_N_FRAME_VALUES,)."""
    pos: np.ndarray | None = None
    """Geom positions (capsules: their start) [m], float32, Shape (n_geoms, 3)."""
    quat: np.ndarray | None = None
    """Geom orientations, xyzw, float32, Shape (n_geoms, 4)."""


@dataclasses.dataclass
class _Output:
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
    fast: list[_ScalarEntity]
    slow: list[_ScalarEntity]
    due_s: float = -math.inf
    frames_due_s: float = -math.inf
    rows: list[np.ndarray] = dataclasses.field(default_factory=list)
    """Extended step-log rows for ``fast``, Shape (n, _N_EXT) each."""
    slow_rows: list[np.ndarray] = dataclasses.field(default_factory=list)
    """The same row blocks, for ``slow`` (empty when ``slow`` is)."""
    frames: list[_Frame] = dataclasses.field(default_factory=list)
    """The 3D frames to send (forward kinematics runs at send time)."""
    events: list[tuple[int, str, str]] = dataclasses.field(default_factory=list)


def _due(now_s: float, due_s: float, period_s: float) -> bool:
    """Whether ``now_s`` reached ``due_s`` (or the clock changed: due more than a period away)."""
    return now_s >= due_s or due_s - now_s > period_s


class SessionLike(Protocol):
    """What telemetry reads from a session (an :class:`cocarry.app.core.session.Session`)."""

    control_dt_s: float
    log: StepLog

    @property
    def model(self) -> Any: ...

    def latest(self) -> Snapshot: ...


# ------------------------------------------------------------------------------ helpers
def _check_url(url: str) -> str:
    if not url.startswith(_URL_SCHEMES) or not url.rstrip("/").endswith("/proxy"):
        raise ValueError(
            f"connect URL must look like rerun+http://HOST:PORT/proxy (schemes "
            f"{', '.join(_URL_SCHEMES)}), got {url!r}"
        )
    return url


def _safe_name(text: str) -> str:
    """``text`` reduced to ``[a-z0-9-]`` (file-name safe), ``x`` when nothing is left."""
    out = re.sub(r"[^a-z0-9-]+", "-", text.lower()).strip("-")
    return out[:32] or "x"


def recording_name(object_name: str, controller: str, when: datetime.datetime | None = None) -> str:
    """The generated file name ``<UTC timestamp>_<object>_<controller>.rrd``.

    Object and controller are reduced to ``[a-z0-9-]``, so no user text can steer the path.
    """
    when = datetime.datetime.now(datetime.UTC) if when is None else when
    stamp = when.astimezone(datetime.UTC).strftime("%Y%m%dT%H%M%SZ")
    return f"{stamp}_{_safe_name(object_name)}_{_safe_name(controller)}.rrd"


def _rgba_u32(rgb: Sequence[float] | np.ndarray, alpha: float = 1.0) -> int:
    r, g, b = (round(min(255.0, max(0.0, float(c)))) for c in rgb[:3])
    a = round(255 * min(1.0, max(0.0, alpha)))
    return (r << 24) | (g << 16) | (b << 8) | a


_ALPHA_RGB0 = np.array(_ALPHA_RIGID_RGB, dtype=float)
_ALPHA_RGB1 = np.array(_ALPHA_DEFORMABLE_RGB, dtype=float)


def _alpha_rgba_u32(alphas: np.ndarray) -> np.ndarray:
    """:func:`_alpha_rgba` of many alphas at once, Shape (n,) uint32."""
    a = np.nan_to_num(np.asarray(alphas, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
    a = np.clip(a, 0.0, 1.0)[:, None]
    rgb = np.clip(np.round(_ALPHA_RGB0 + a * (_ALPHA_RGB1 - _ALPHA_RGB0)), 0, 255)
    rgb = rgb.astype(np.uint32)
    return (rgb[:, 0] << 24) | (rgb[:, 1] << 16) | (rgb[:, 2] << 8) | np.uint32(255)


def _right_mul_matrices(b: np.ndarray) -> np.ndarray:
    """``M[i]`` with ``q (x) b[i] = M[i] @ q`` for wxyz quaternions, Shape (n, 4, 4)."""
    w, x, y, z = np.asarray(b, dtype=float).T
    return np.stack(
        [
            np.stack([w, -x, -y, -z], axis=1),
            np.stack([x, w, z, -y], axis=1),
            np.stack([y, -z, w, x], axis=1),
            np.stack([z, y, -x, w], axis=1),
        ],
        axis=1,
    )


def _arrows(vectors: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """Arrow vectors ``vectors * scales`` clipped to 1 m, non-finite ones zero, Shape (n, 3)."""
    v = np.asarray(vectors, dtype=float) * scales[:, None]
    v[~np.isfinite(v).all(axis=1)] = 0.0
    n = np.linalg.norm(v, axis=1)
    long = n > 1.0
    v[long] /= n[long, None]
    return v


# ------------------------------------------------------------------- arrow columns
_DESCRIPTORS: dict[str, tuple[Any, pa.ListType]] = {}


def _descriptor(component: str) -> tuple[Any, pa.ListType]:
    """Rerun's descriptor and Arrow (list) type of the component ``Archetype:field``."""
    if not _DESCRIPTORS:
        zero3, quat = [[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0, 1.0]]
        templates = (
            rra.Scalars.columns(scalars=[0.0]),
            rra.Capsules3D.columns(
                lengths=[1.0], radii=[1.0], translations=zero3, quaternions=quat, colors=[0]
            ),
            rra.Arrows3D.columns(origins=zero3, vectors=zero3),
            rra.Boxes3D.columns(centers=zero3, quaternions=quat),
            rra.Cylinders3D.columns(centers=zero3, quaternions=quat),
            rra.Ellipsoids3D.columns(centers=zero3, quaternions=quat),
            rra.Points3D.columns(positions=zero3),
        )
        for columns in templates:
            for column in columns:
                descriptor = column.component_descriptor()
                _DESCRIPTORS[str(descriptor)] = (descriptor, column.as_arrow_array().type)
    return _DESCRIPTORS[component]


class _Columns:
    """Columns of any number of entities over the same rows (control steps).

    Each entity becomes one rerun chunk, sent with the SDK's lowest-level call
    (``send_arrow_chunk``: Arrow arrays in, no per-field metadata to parse; measured ~35 %
    cheaper than a record batch through ``rerun.chunk.Chunk``). Every component column
    holds one value or ``per_row`` values per row.
    """

    def __init__(self, steps: np.ndarray, dt_ns: int) -> None:
        steps = np.asarray(steps, dtype=np.int64)
        self.n = len(steps)
        self.timelines = {
            bp.STEP_TIMELINE: pa.array(steps),
            bp.TIME_TIMELINE: pa.array((steps * dt_ns).astype("m8[ns]")),  # 3x faster
        }
        self.entities: dict[str, dict[Any, pa.Array]] = {}
        self._offsets: dict[int, pa.Array] = {}

    def _add(self, entity: str, component: str, inner: pa.Array, per_row: int | None) -> None:
        descriptor, list_type = _descriptor(component)
        k = 1 if per_row is None else per_row
        offsets = self._offsets.get(k)
        if offsets is None:
            offsets = self._offsets[k] = pa.array(np.arange(0, self.n * k + 1, k, dtype=np.int32))
        array = pa.ListArray.from_arrays(offsets, inner, type=list_type)
        self.entities.setdefault(entity, {})[descriptor] = array

    def scalars(self, entity: str, values: np.ndarray) -> None:
        """``values`` Shape (n,) (one series) or (n, k) (k series)."""
        v = np.asarray(values, dtype=np.float64)
        self._add(
            entity, "Scalars:scalars", pa.array(v.ravel()), None if v.ndim == 1 else v.shape[1]
        )

    def vectors(
        self, entity: str, component: str, values: np.ndarray, per_row: int | None = None
    ) -> None:
        """Fixed-size float32 vectors (3 or 4), Shape (n * per_row, size): one or ``per_row``."""
        _, list_type = _descriptor(component)
        flat = pa.array(np.asarray(values, dtype=np.float32).ravel())
        inner = pa.FixedSizeListArray.from_arrays(flat, type=list_type.value_type)
        self._add(entity, component, inner, per_row)

    def flat(
        self, entity: str, component: str, values: np.ndarray, per_row: int | None = None
    ) -> None:
        """Scalar components (float32 lengths/radii, uint32 colours): one or ``per_row``."""
        _, list_type = _descriptor(component)
        value_type = list_type.value_type
        # Cast in numpy first: pyarrow's own cast (e.g. float64 -> float32) is ~10x slower.
        flat = np.asarray(values, dtype=value_type.to_pandas_dtype())
        self._add(entity, component, pa.array(flat, type=value_type), per_row)

    def send(self, rec: RecordingStream) -> int:
        """Send one chunk per entity to ``rec``; returns the number of chunks."""
        if self.n == 0:
            return 0
        native = rec.to_native()
        for entity, components in self.entities.items():
            bindings.send_arrow_chunk(
                entity, timelines=self.timelines, components=components, recording=native
            )
        return len(self.entities)


# ----------------------------------------------------------------------- scalar layout
_C = COLUMN
_N_CH = len(COLUMN)
_F_NORM = _N_CH  # derived columns appended after the step log's channels
_BASE_SPEED = _N_CH + 1

_RED, _GREEN, _BLUE, _WHITE = (
    _rgba_u32((230, 60, 60)),
    _rgba_u32((60, 190, 90)),
    _rgba_u32((70, 130, 240)),
    _rgba_u32((225, 225, 225)),
)
_VEL_RGB = bp.VELOCITY_RGB
"""Colours of the velocities, in the plots and the 3D arrows alike."""
_FORCE_RGB = (220, 30, 30)


def _shade(rgb: tuple[int, int, int], f: float) -> tuple[int, int, int]:
    r, g, b = (round(c * f) for c in rgb)
    return (r, g, b)


_FAST_ENTITIES = (bp.ALPHA, bp.F_H, *(bp.velocity_entity(v) for v in bp.VELOCITIES))


def _scalar_layout() -> list[_ScalarEntity]:
    """Every scalar entity: columns of the extended row, series names, colours, live tier."""
    xyz = ["x", "y", "z"]
    rgb3 = [_RED, _GREEN, _BLUE]
    out: list[tuple[str, list[int], list[str], list[int] | None]] = [
        (bp.ALPHA, [_C["alpha"]], ["alpha"], [_rgba_u32(_ALPHA_DEFORMABLE_RGB)]),
        (
            bp.F_H,
            [_C["f_x"], _C["f_y"], _C["f_z"], _F_NORM],
            ["F_H x", "F_H y", "F_H z", "|F_H|"],
            [*rgb3, _WHITE],
        ),
    ]
    for v in bp.VELOCITIES:
        out.append(
            (
                bp.velocity_entity(v),
                [_C[f"{v}_{axis}"] for axis in bp.AXES],
                [f"{v} {axis}" for axis in bp.AXES],
                [_rgba_u32(_shade(_VEL_RGB[v], f)) for f in (1.0, 0.75, 0.5)],
            )
        )
    dark3 = [_rgba_u32((150, 40, 40)), _rgba_u32((40, 120, 60)), _rgba_u32((40, 80, 160))]
    out += [
        (bp.X_D, [_C[f"x_d_{a}"] for a in xyz], [f"x_d {a}" for a in xyz], rgb3),
        (bp.X_EE, [_C[f"x_ee_{a}"] for a in xyz], [f"x_ee {a}" for a in xyz], dark3),
        (
            bp.BASE,
            [_C["base_x"], _C["base_y"], _C["base_yaw"], _BASE_SPEED],
            ["x [m]", "y [m]", "yaw [rad]", "speed (cmd) [m/s]"],
            [*rgb3, _WHITE],
        ),
        (bp.QDOT, [_C[f"qdot_{i}"] for i in range(9)], [f"qdot {j}" for j in ROBOT_JOINTS], None),
        (
            bp.STATUS,
            [_C["qp_ok"], _C["safety"]],
            ["QP ok (1)", "safety (0 ok, 1 clamped, 2 stop, 3 QP failed)"],
            [_GREEN, _RED],
        ),
        (bp.F_ARM, [_C[f"human_f_{a}"] for a in xyz], [f"f_arm {a}" for a in xyz], rgb3),
    ]
    return [_ScalarEntity(e, c, n, rgb, e in _FAST_ENTITIES) for e, c, n, rgb in out]


_N_EXT = _N_CH + 2
"""Columns of an extended step-log row: the channels, then ``|F_H|`` and the base speed."""


def _extend(rows: np.ndarray) -> np.ndarray:
    """Step-log rows with the derived columns appended, Shape (n, _N_EXT)."""
    ext = np.empty((len(rows), _N_EXT))
    ext[:, :_N_CH] = rows
    ext[:, _F_NORM] = np.linalg.norm(rows[:, _C["f_x"] : _C["f_z"] + 1], axis=1)
    ext[:, _BASE_SPEED] = np.hypot(rows[:, _C["qdot_0"]], rows[:, _C["qdot_1"]])
    return ext


# -------------------------------------------------------------------------- kinematics
_SHAPES = {
    # kind -> (archetype, position component, rotation component)
    "boxes": ("Boxes3D", "Boxes3D:centers", "Boxes3D:quaternions"),
    "cylinders": ("Cylinders3D", "Cylinders3D:centers", "Cylinders3D:quaternions"),
    "capsules": ("Capsules3D", "Capsules3D:translations", "Capsules3D:quaternions"),
    "spheres": ("Ellipsoids3D", "Ellipsoids3D:centers", "Ellipsoids3D:quaternions"),
}


@dataclasses.dataclass
class _ShapeGroup:
    """The visible geoms of one owner (robot, human) and one primitive kind.

    All kinds of an owner share its entity (``/mj/robot``: Boxes3D, Cylinders3D and
    Capsules3D side by side), so each owner costs one rerun chunk per send.
    """

    entity: str
    kind: str
    geoms: np.ndarray
    half_len: np.ndarray
    """Capsules: half-length [m] (rerun's capsule starts at its origin, MuJoCo's is centred)."""
    static: Any
    """The archetype with the sizes and colours (logged once, static)."""


class _Kinematics:
    """Forward kinematics of a model on a private ``MjData`` (never the session's).

    Every visible geom (group < 3, not a plane, not transparent) is drawn: the object's
    capsules (bodies ``obj_*``) as ``/mj/object``, the others by owner (``human*`` bodies:
    ``/mj/human``, the rest: ``/mj/robot``), one archetype per primitive on the owner's entity:
    sizes and colours static, world poses per frame (instance poses; one entity per owner
    instead of one per link keeps rerun's per-chunk cost down).
    """

    def __init__(self, model: Any) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        m = model
        kinds = {
            mujoco.mjtGeom.mjGEOM_BOX: "boxes",
            mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinders",
            mujoco.mjtGeom.mjGEOM_CAPSULE: "capsules",
            mujoco.mjtGeom.mjGEOM_SPHERE: "spheres",
            mujoco.mjtGeom.mjGEOM_ELLIPSOID: "spheres",
        }
        members: dict[tuple[str, str], list[int]] = {}
        obj_geoms: list[int] = []
        for g in range(m.ngeom):
            gtype = int(m.geom_type[g])
            if int(m.geom_group[g]) >= 3 or gtype not in kinds or self._rgba(g)[3] <= 0.01:
                continue  # collision geoms, planes (the viewer has its own grid), meshes
            body = int(m.geom_bodyid[g])
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body) or ""
            if name.startswith("obj_"):
                if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
                    obj_geoms.append(g)
                continue
            owner = "human" if name.startswith("human") else "robot"
            members.setdefault((owner, kinds[gtype]), []).append(g)
        self.groups = [
            self._group(f"{bp.MJ}/{owner}", kind, np.array(ids, dtype=int))
            for (owner, kind), ids in sorted(members.items())
        ]
        self.signature = tuple((g.entity, g.kind, len(g.geoms)) for g in self.groups)
        self.obj_geoms = np.array(obj_geoms, dtype=int)
        self.obj_half = m.geom_size[self.obj_geoms, 1].copy()
        self.obj_radius = m.geom_size[self.obj_geoms, 0].astype(np.float32)
        self.obj_length = (2.0 * self.obj_half).astype(np.float32)
        self._all = np.concatenate([self.obj_geoms, *[g.geoms for g in self.groups]]).astype(int)
        self._all_body = m.geom_bodyid[self._all].copy()
        self._geom_rmul = _right_mul_matrices(m.geom_quat[self._all])
        self._half_all = np.concatenate([self.obj_half, *[g.half_len for g in self.groups]])

    def _rgba(self, g: int) -> np.ndarray:
        m = self.model
        matid = int(m.geom_matid[g])
        return np.asarray(m.mat_rgba[matid] if matid >= 0 else m.geom_rgba[g], dtype=float)

    def _group(self, entity: str, kind: str, geoms: np.ndarray) -> _ShapeGroup:
        m = self.model
        size = m.geom_size[geoms]
        colours = np.array(
            [_rgba_u32(self._rgba(g)[:3] * 255.0, float(self._rgba(g)[3])) for g in geoms],
            dtype=np.uint32,
        )
        half_len = np.zeros(len(geoms))
        if kind == "boxes":
            static: Any = rra.Boxes3D(half_sizes=size[:, :3], colors=colours, fill_mode="solid")
        elif kind == "spheres":
            spheres = m.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_SPHERE
            half = np.where(spheres[:, None], size[:, [0, 0, 0]], size[:, :3])
            static = rra.Ellipsoids3D(half_sizes=half, colors=colours, fill_mode="solid")
        elif kind == "cylinders":
            static = rra.Cylinders3D(
                lengths=2 * size[:, 1], radii=size[:, 0], colors=colours, fill_mode="solid"
            )
        else:
            half_len = size[:, 1].copy()
            static = rra.Capsules3D(
                lengths=2 * size[:, 1], radii=size[:, 0], colors=colours, fill_mode="solid"
            )
        return _ShapeGroup(entity, kind, geoms, half_len, static)

    def poses(self, frames: Sequence[_Frame]) -> int:
        """Forward kinematics of the frames without poses yet (sets ``pos``/``quat``).

        Returns:
            The number of frames computed.
        """
        todo = [f for f in frames if f.pos is None]
        if not todo:
            return 0
        d, m = self.data, self.model
        K = len(todo)
        # Whole contiguous arrays per frame (cheap copies); the geoms are picked once after.
        xquat = np.empty((K, m.nbody, 4))
        xpos = np.empty((K, m.ngeom, 3))
        xmat = np.empty((K, m.ngeom, 9))
        for k, frame in enumerate(todo):
            snap = frame.snap
            d.qpos[:] = snap.qpos
            if m.nmocap:
                d.mocap_pos[:] = np.asarray(snap.mocap_pos, dtype=float).reshape(m.nmocap, 3)
            mujoco.mj_kinematics(m, d)
            xquat[k] = d.xquat
            xpos[k] = d.geom_xpos
            xmat[k] = d.geom_xmat
        ids = self._all
        # World quaternion of each geom (body (x) geom) as xyzw; capsules start at one end.
        body_quat = xquat[:, self._all_body]
        quat = np.einsum("nij,knj->kni", self._geom_rmul, body_quat)[..., [1, 2, 3, 0]]
        pos = xpos[:, ids] - xmat[:, ids][..., [2, 5, 8]] * self._half_all[None, :, None]
        quat32, pos32 = quat.astype(np.float32), pos.astype(np.float32)
        for k, frame in enumerate(todo):
            frame.pos, frame.quat = pos32[k], quat32[k]
        return K

    def frame_columns(self, frames: Sequence[_Frame], cols: _Columns) -> int:
        """All 3D entities of the frames as columns (K = len(frames)); poses computed once.

        Returns:
            The number of frames whose poses were computed now (see :meth:`poses`).
        """
        computed = self.poses(frames)
        K, n_obj = len(frames), len(self.obj_geoms)
        v = np.array([f.values for f in frames])  # (K, _N_FRAME_VALUES)
        pos32 = np.stack([f.pos for f in frames if f.pos is not None])
        quat32 = np.stack([f.quat for f in frames if f.quat is not None])
        k0 = n_obj
        for group in self.groups:
            n = len(group.geoms)
            pos_c, rot_c = _SHAPES[group.kind][1:]
            cols.vectors(group.entity, pos_c, pos32[:, k0 : k0 + n].reshape(-1, 3), n)
            cols.vectors(group.entity, rot_c, quat32[:, k0 : k0 + n].reshape(-1, 4), n)
            k0 += n
        if n_obj:
            obj = bp.OBJECT
            cols.vectors(obj, "Capsules3D:translations", pos32[:, :n_obj].reshape(-1, 3), n_obj)
            cols.vectors(obj, "Capsules3D:quaternions", quat32[:, :n_obj].reshape(-1, 4), n_obj)
            cols.flat(obj, "Capsules3D:lengths", np.tile(self.obj_length, K), n_obj)
            cols.flat(obj, "Capsules3D:radii", np.tile(self.obj_radius, K), n_obj)
            cols.flat(obj, "Capsules3D:colors", _alpha_rgba_u32(v[:, 21]))
        ee, hand = v[:, 0:3], v[:, 15:18]
        vecs = _arrows(v[:, 3:15].reshape(-1, 3), np.tile(_ARROW_SCALES, K)).reshape(K, 4, 3)
        cols.vectors(bp.F_H_ARROW, "Arrows3D:origins", ee)
        cols.vectors(bp.F_H_ARROW, "Arrows3D:vectors", vecs[:, 0])
        origins = np.stack([hand, ee, ee], axis=1).reshape(-1, 3)
        cols.vectors(bp.VELOCITY_ARROWS, "Arrows3D:origins", origins, 3)
        cols.vectors(bp.VELOCITY_ARROWS, "Arrows3D:vectors", vecs[:, 1:].reshape(-1, 3), 3)
        cols.vectors(bp.X_D_POINT, "Points3D:positions", v[:, 18:21])
        cols.scalars(bp.RTF, v[:, 22])
        return computed


_ARROW_SCALES = np.array([_FORCE_SCALE_M_N, _VEL_SCALE_M_MS, _VEL_SCALE_M_MS, _VEL_SCALE_M_MS])
_N_FRAME_VALUES = 23


def _frame_values(snap: Snapshot) -> np.ndarray:
    """What a 3D frame draws besides the geoms, Shape (23,): end-effector [m] (0:3), ``F_H``
    [N] (3:6), ``v_h``, ``v_adm``, ``v_d`` [m/s] (6:15), hand [m] (15:18), ``x_d`` [m]
    (18:21), alpha (21), RTF (22)."""
    out = np.empty(_N_FRAME_VALUES)
    out[0:3] = snap.p_world_ee
    out[3:6] = snap.f_h
    out[6:9] = snap.v_h
    out[9:12] = snap.v_adm
    out[12:15] = snap.v_d
    out[15:18] = snap.p_world_hand
    out[18:21] = snap.p_world_d
    out[21] = snap.alpha
    out[22] = snap.rtf
    return out


def _default_track() -> np.ndarray | None:
    """The UI's track waypoints (``app.ui``), or None when the UI cannot be imported."""
    try:
        from ..web.panel import TrackSpec, track_waypoints
    except Exception:  # the UI (viser) is optional for telemetry
        return None
    points, _ = track_waypoints(TrackSpec())
    return np.asarray(points, dtype=float)


# --------------------------------------------------------------------- served viewer
def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rerun_cli() -> str:
    env = os.environ.get("RERUN_CLI_PATH")
    if env:
        return env
    import rerun_cli

    exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform == "win32" else "rerun")
    if exe.is_file():
        return str(exe)
    found = shutil.which("rerun")
    if found is None:
        raise TelemetryError("the rerun CLI is missing: reinstall rerun-sdk")
    return found


_WATCHDOG_SH = """
"$@" &
child=$!
echo "$child"
read -r _ignored
kill "$child" 2>/dev/null
wait "$child"
"""
"""Runs the viewer and kills it when stdin reaches EOF: when this process closes the pipe or
dies in any way (even SIGKILL), so no viewer server outlives the app."""


class _ServedViewer:
    """``rerun --serve-web`` bound to 127.0.0.1: web viewer (HTTP) + gRPC proxy, loopback only.

    The SDK's own ``serve_grpc``/``serve_web_viewer`` listen on every interface (0.0.0.0);
    the CLI takes ``--bind``, so the viewer runs in a subprocess, under a tiny ``sh`` watchdog
    that ends it when this process goes away.
    """

    def __init__(self, memory_limit: str, timeout_s: float = 20.0) -> None:
        self.grpc_port, self.web_port = _free_port(), _free_port()
        args = [
            _rerun_cli(), "--serve-web", "--bind", "127.0.0.1",
            "--port", str(self.grpc_port), "--web-viewer-port", str(self.web_port),
            "--server-memory-limit", memory_limit,
        ]  # fmt: skip
        env = dict(os.environ, RERUN_ANALYTICS="false")
        sh = shutil.which("sh")
        # Not a POSIX system (no sh): no watchdog.
        cmd_line = args if sh is None else [sh, "-c", _WATCHDOG_SH, "sh", *args]
        self.proc = subprocess.Popen(
            cmd_line,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
        )
        self._pid = self.proc.pid
        if sh is not None and self.proc.stdout is not None:
            first = self.proc.stdout.readline().decode(errors="replace").strip()
            if first.isdigit():
                self._pid = int(first)
        for stream in (self.proc.stdout, self.proc.stderr):  # never block the viewer on a pipe
            if stream is not None:
                threading.Thread(target=self._drain, args=(stream,), daemon=True).start()
        deadline = time.monotonic() + timeout_s
        pending = {self.grpc_port, self.web_port}
        while pending:
            if self.proc.poll() is not None:
                raise TelemetryError(
                    f"the rerun web viewer exited at start (status {self.proc.returncode}); "
                    "run `rerun --serve-web --bind 127.0.0.1` to see why"
                )
            if time.monotonic() > deadline:
                self.close()
                raise TelemetryError(f"the rerun web viewer did not listen within {timeout_s} s")
            for port in list(pending):
                with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
                    probe.settimeout(0.2)
                    if probe.connect_ex(("127.0.0.1", port)) == 0:
                        pending.discard(port)
            time.sleep(0.05)
        self.grpc_url = f"rerun+http://127.0.0.1:{self.grpc_port}/proxy"
        quoted = urllib.parse.quote(self.grpc_url, safe="")
        self.viewer_url = f"http://127.0.0.1:{self.web_port}/?url={quoted}"

    @staticmethod
    def _drain(stream: Any) -> None:
        try:
            for line in stream:
                _LOG.debug("rerun viewer: %s", line.decode(errors="replace").rstrip())
        except (OSError, ValueError):
            pass

    @property
    def pid(self) -> int:
        """Process id of the viewer itself (not of its watchdog)."""
        return self._pid

    def close(self) -> None:
        if self.proc.stdin is not None:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()  # EOF: the watchdog ends the viewer
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(OSError):
                os.kill(self._pid, signal.SIGKILL)
            self.proc.kill()
            self.proc.wait(timeout=5)


# ------------------------------------------------------------------------------ telemetry
class Telemetry:
    """Streams and records a session to rerun (see the module docstring).

    Args:
        session: The session (reads :attr:`log`, :meth:`latest`, :attr:`model`).
        params: Telemetry parameters; ``params.live`` is started at once.
        track_points: Polyline of the paper's path [m], Shape (n, 3); None: the UI's default
            track (:func:`cocarry.app.web.panel.track_waypoints`) when the UI is importable.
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
        self._track = _default_track() if track_points is None else np.asarray(track_points)
        self._layout = _scalar_layout()
        self._blueprint = bp.default_blueprint(p.window_s)
        self._blueprint_source = _BlueprintSource(p.application_id, self._blueprint)
        self._lock = threading.RLock()
        self._seq = session.log.count
        self._kin: _Kinematics | None = None
        self._kin_version = -1
        self._live: _Output | None = None
        self._live_mode: LiveMode = "off"
        self._served: _ServedViewer | None = None
        self._file: _Output | None = None
        self._file_path: Path | None = None
        self._next_space_check = 0.0
        self._steps_seen = 0
        self._last_frame_step = -1
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._closed = False
        snap = session.latest()
        self._snap = snap
        self._seen_notices = snap.notice_count
        self._last_state = self._state_of(snap)
        if p.live != "off":
            self.set_live(p.live, p.connect_url)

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

    def _outputs(self) -> list[_Output]:
        return [o for o in (self._live, self._file) if o is not None]

    # ------------------------------------------------------------------ static content
    def _kinematics(self, snap: Snapshot) -> _Kinematics | None:
        if self._kin is None or snap.model_version != self._kin_version:
            model = self.session.model
            if model.nq != len(snap.qpos):  # the model is being swapped right now: next time
                return None
            for out in self._outputs():  # frames of the old model go out first
                if out.frames:
                    self._flush_output(out)
            old = self._kin
            self._kin = _Kinematics(model)
            self._kin_version = snap.model_version
            if old is not None and old.signature != self._kin.signature:
                for out in self._outputs():  # other robot/human geoms: new static shapes
                    self._guarded(out, self._send_shapes)
        return self._kin

    def _send_shapes(self, rec: RecordingStream) -> None:
        kin = self._kin
        if kin is not None:
            for group in kin.groups:
                rec.log(group.entity, group.static, static=True)

    def _send_static(self, rec: RecordingStream) -> None:
        rec.log("/", rra.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for e in self._layout:
            colors = None if e.colours is None else np.array(e.colours, dtype=np.uint32)
            rec.log(e.entity, rra.SeriesLines(names=e.names, colors=colors), static=True)
        rec.log(bp.RTF, rra.SeriesLines(names=["RTF"]), static=True)
        if self._kinematics(self._snap) is not None:
            self._send_shapes(rec)
        rec.log(bp.OBJECT, rra.Capsules3D.from_fields(fill_mode="solid"), static=True)
        rec.log(
            bp.F_H_ARROW, rra.Arrows3D.from_fields(colors=[_FORCE_RGB], radii=[0.012]),
            static=True,
        )  # fmt: skip
        rec.log(
            bp.VELOCITY_ARROWS,
            rra.Arrows3D.from_fields(
                colors=[_VEL_RGB[v] for v in bp.VELOCITIES], radii=[0.007],
                labels=list(bp.VELOCITIES), show_labels=False,
            ),
            static=True,
        )  # fmt: skip
        rec.log(
            bp.X_D_POINT,
            rra.Points3D.from_fields(colors=[(250, 250, 250)], radii=[0.015]),
            static=True,
        )
        if self._track is not None and len(self._track) >= 2:
            pts = np.asarray(self._track, dtype=float)
            floor = pts[2:].copy() if len(pts) > 3 else pts.copy()
            floor[:, 2] = 0.005
            rec.log(
                f"{bp.TRACK}/path",
                rra.LineStrips3D([pts], colors=[(90, 160, 90)], radii=[0.004]),
                static=True,
            )
            rec.log(
                f"{bp.TRACK}/centreline",
                rra.LineStrips3D([floor], colors=[(40, 110, 40)], radii=[0.008]),
                static=True,
            )

    def _new_stream(self) -> RecordingStream:
        # Telemetry sends ready-made chunks, which rerun passes on at once; its batcher only
        # holds the few ``log`` calls (static shapes, names). The gRPC default (LOW_LATENCY,
        # a tick every 8 ms) cost ~2.5 ms of CPU per wall second while idle; a 1 s tick ~0.3.
        return RecordingStream(
            self.params.application_id,
            recording_id=uuid.uuid4(),
            batcher_config=ChunkBatcherConfig(flush_tick=_BATCHER_TICK_S),
        )

    # ------------------------------------------------------------------ live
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
            _check_url(url)
        with self._lock:
            self._stop_live()
            if mode == "off":
                return None
            rec = self._new_stream()
            try:
                if mode == "spawn":
                    rec.spawn(port=self.params.spawn_port, default_blueprint=self._blueprint)
                elif mode == "serve":
                    self._served = _ServedViewer(self.params.serve_memory_limit)
                    bindings.connect_grpc(
                        self._served.grpc_url, self._blueprint_source.storage(), rec.to_native()
                    )
                else:
                    bindings.connect_grpc(url, self._blueprint_source.storage(), rec.to_native())
                self._send_static(rec)
            except Exception as error:
                self._close_stream(rec)
                self._stop_live()
                if isinstance(error, TelemetryError):
                    raise
                raise TelemetryError(f"cannot start live rerun output {mode!r}: {error}") from error
            self._live = self._live_output(rec)
            self._live_mode = mode  # type: ignore[assignment]
            where = f" ({self.viewer_url})" if self._served is not None else ""
            self._event_locked(f"live output: {mode}{where}")
            return self.viewer_url

    def _live_output(self, rec: RecordingStream) -> _Output:
        """The live output's queues and cadences around an open stream (static data sent)."""
        p = self.params
        return _Output(
            "live",
            rec,
            p.live_period_s,
            max(p.live_period_s, p.live_3d_period_s),
            fast=[e for e in self._layout if e.fast],
            slow=[e for e in self._layout if not e.fast],
        )

    @staticmethod
    def _close_stream(rec: RecordingStream, timeout_s: float = 2.0) -> None:
        with contextlib.suppress(Exception):
            rec.flush(timeout_sec=timeout_s)
        _disconnect(rec)

    def _stop_live(self) -> None:
        out, self._live, self._live_mode = self._live, None, "off"
        if out is not None:
            with contextlib.suppress(Exception):
                self._flush_output(out)
            self._close_stream(out.rec)
        if self._served is not None:
            self._served.close()
            self._served = None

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
            if path is not None:
                target = Path(path)
                if target.suffix != ".rrd":
                    raise TelemetryError(f"recording file must end in .rrd, got {str(target)!r}")
                folder = target.parent
            else:
                folder = Path(self.params.recordings_dir if directory is None else directory)
                target = folder / recording_name(snap.object_name, snap.controller)
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as error:
                raise TelemetryError(
                    f"cannot create the recordings directory {str(folder)!r}: "
                    f"{error.strerror or error}"
                ) from error
            if path is None:
                stem, k = target.stem, 1
                while target.exists():
                    target = folder / f"{stem}_{k}.rrd"
                    k += 1
            self._check_space(folder)
            try:
                with open(target, "wb"):
                    pass
            except OSError as error:
                raise TelemetryError(
                    f"cannot write the recording {str(target)!r}: {error.strerror or error}"
                ) from error
            rec = self._new_stream()
            try:
                bindings.save(
                    path=str(target),
                    default_blueprint=self._blueprint_source.storage(),
                    recording=rec.to_native(),
                )
                rec.send_recording_name(target.stem)
                self._send_static(rec)
            except Exception as error:
                self._close_stream(rec)
                raise TelemetryError(
                    f"cannot write the recording {str(target)!r}: {error}"
                ) from error
            period = self.params.file_period_s
            self._file = _Output("file", rec, period, period, fast=self._layout, slow=[])
            self._file_path = target
            self._next_space_check = time.monotonic() + 2.0
            self._event_locked(
                f"recording started: {target.name} (object {snap.object_name}, "
                f"controller {snap.controller})"
            )
            return target

    def _check_space(self, folder: Path) -> None:
        try:
            free_mb = shutil.disk_usage(folder).free / 1e6
        except OSError as error:
            raise TelemetryError(f"cannot check free space in {str(folder)!r}: {error}") from error
        if free_mb < self.params.min_free_mb:
            raise TelemetryError(
                f"disk almost full: {free_mb:.0f} MB free in {str(folder)!r} "
                f"(recordings need >= {self.params.min_free_mb:.0f} MB)"
            )

    def stop_recording(self) -> Path | None:
        """Send what is pending, close the file (flushed, with its footer); returns its path."""
        with self._lock:
            if self._file is None:
                return None
            self._collect()
            self._event_locked("recording stopped")
            self._flush_output(self._file)
            return self._close_file()

    def _close_file(self) -> Path | None:
        out, path = self._file, self._file_path
        self._file, self._file_path = None, None
        if out is not None:
            try:
                out.rec.flush(timeout_sec=10.0)
            except Exception as error:
                self._error(f"recording {path}: flush failed: {error}")
            if not _disconnect(out.rec):
                self._error(f"recording {path}: rerun's file writer did not shut down; abandoned")
        return path

    def _fail_file(self, why: str, flush: bool = False) -> None:
        """Stop the recording after a failure (``flush``: what is pending is written first)."""
        path, out = self._file_path, self._file
        if flush and out is not None:
            self._collect()
            out.events.append((self._snap.step, f"recording stopped: {why}", "ERROR"))
            self._flush_output(out)
        self._close_file()
        self._error(f"recording stopped ({why}); the file so far is kept: {path}")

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

    @staticmethod
    def _state_of(snap: Snapshot) -> bool:
        """What telemetry turns into events itself: pause. Parameter changes (deformability
        included) arrive as the session's coalesced notices."""
        return bool(snap.paused)

    def _scan_snapshot(self, snap: Snapshot) -> None:
        new = snap.notice_count - self._seen_notices
        if new > 0:
            kept = len(snap.notices)
            if new > kept:
                self._event_locked(f"({new - kept} earlier messages missed)", "WARN", snap.step)
            for text in snap.notices[-min(new, kept) :] if kept else ():
                low = text.lower()
                level = (
                    "ERROR" if ("protective stop" in low or "diverged" in low or "failed" in low)
                    else "WARN" if ("rejected" in low or "clamped" in low) else "INFO"
                )  # fmt: skip
                self._event_locked(text, level, snap.step)
            self._seen_notices = snap.notice_count
        paused = self._state_of(snap)
        if paused != self._last_state:
            self._event_locked("paused" if paused else "resumed", "INFO", snap.step)
            self._last_state = paused

    # ------------------------------------------------------------------ sampling and sending
    def capture(self, snap: Snapshot | None = None) -> None:
        """Take one 3D frame and the new events from a snapshot (default ``session.latest()``)."""
        t0 = time.thread_time()
        with self._lock:
            snap = self.session.latest() if snap is None else snap
            self._snap = snap
            self._scan_snapshot(snap)
            outputs = self._outputs()
            if (
                snap.step != self._last_frame_step
                and outputs
                and self._kinematics(snap) is not None
            ):
                frame = _Frame(snap, _frame_values(snap))
                for out in outputs:
                    out.frames.append(frame)
                self._last_frame_step = snap.step
                self.stats.frames += 1
        self.stats.cpu_s += time.thread_time() - t0

    def _collect(self) -> None:
        """Move the step log's new rows (decimated) to every output's queue."""
        rows, self._seq = self.session.log.since(self._seq)
        outputs = self._outputs()
        if not len(rows) or not outputs:
            return
        steps = rows[:, _C["step"]].astype(np.int64)
        if self._scalar_every > 1:
            rows = rows[steps % self._scalar_every == 0]
        if len(rows):
            ext = _extend(rows)  # once, shared by every output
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
            due = [
                out
                for out in self._outputs()
                if now_s is None or _due(now_s, out.due_s, out.period_s)
            ]
            if not due:
                return 0
            self._collect()
            if self._file is not None and time.monotonic() >= self._next_space_check:
                self._next_space_check = time.monotonic() + 2.0
                try:
                    self._check_space(self._file_path.parent if self._file_path else Path("."))
                except TelemetryError as error:
                    self._fail_file(str(error), flush=True)
            for out in due:
                if out is not self._live and out is not self._file:
                    continue  # closed just now (a failure)
                if now_s is not None:
                    out.due_s = now_s + out.period_s
                self._flush_output(out, now_s)
        self.stats.cpu_s += time.thread_time() - t0
        return len(due)

    def flush(self) -> None:
        """Send everything pending to every output now (does not close anything)."""
        self.send(None)

    def wait_sent(self, timeout_s: float = 5.0) -> None:
        """:meth:`flush`, then block until rerun handed it all to the sinks (file, gRPC)."""
        self.flush()
        with self._lock:
            for out in self._outputs():
                self._guarded(out, lambda rec: rec.flush(timeout_sec=timeout_s))

    def _flush_output(self, out: _Output, now_s: float | None = None) -> None:
        """Send what waits for ``out`` (the 3D frames only when they are due at ``now_s``)."""
        batches: list[_Columns] = []
        if out.rows:
            blocks, out.rows = out.rows, []
            batches.append(self._scalar_columns(blocks, out.fast))
        slow_due = now_s is None or _due(now_s, out.frames_due_s, out.frames_period_s)
        if slow_due and (out.frames or out.slow_rows):
            if now_s is not None:
                out.frames_due_s = now_s + out.frames_period_s
            if out.slow_rows:
                blocks, out.slow_rows = out.slow_rows, []
                batches.append(self._scalar_columns(blocks, out.slow))
            frames, out.frames = out.frames, []
            if frames and self._kin is not None:
                batches.append(self._frame_columns(frames, self._kin))
        for cols in batches:
            self.stats.chunks += self._guarded(out, cols.send) or 0
        if out.events:
            events, out.events = out.events, []
            self._guarded(out, lambda rec: self._send_events(rec, events))
        self.stats.sends += 1

    def _send_events(self, rec: RecordingStream, events: list[tuple[int, str, str]]) -> None:
        steps = np.array([e[0] for e in events], dtype=np.int64)
        rec.send_columns(
            bp.EVENTS,
            indexes=[
                TimeColumn(bp.STEP_TIMELINE, sequence=steps),
                TimeColumn(bp.TIME_TIMELINE, duration=(steps * self._dt_ns).astype("m8[ns]")),
            ],
            columns=rra.TextLog.columns(text=[e[1] for e in events], level=[e[2] for e in events]),
        )

    def _guarded(self, out: _Output, action: Callable[[RecordingStream], Any]) -> Any:
        """``action(out.rec)``; on failure the output is closed and the reason reported."""
        try:
            return action(out.rec)
        except Exception as error:
            if out is self._file:
                self._fail_file(f"write failed: {error}")
            elif out is self._live:
                mode = self._live_mode
                self._live, self._live_mode = None, "off"
                self._close_stream(out.rec, 0.0)
                if self._served is not None:
                    self._served.close()
                    self._served = None
                self._error(f"live output {mode} failed and was turned off: {error}")
            return None

    def _scalar_columns(self, blocks: list[np.ndarray], layout: list[_ScalarEntity]) -> _Columns:
        """Columns of ``layout``'s entities over the extended rows ``blocks`` (in order)."""
        ext = np.concatenate(blocks) if len(blocks) > 1 else blocks[0]
        cols = _Columns(ext[:, _C["step"]].astype(np.int64), self._dt_ns)
        for e in layout:
            cols.scalars(e.entity, ext[:, e.cols[0]] if len(e.cols) == 1 else ext[:, e.cols])
        return cols

    def _frame_columns(self, frames: list[_Frame], kin: _Kinematics) -> _Columns:
        steps = np.array([f.snap.step for f in frames], dtype=np.int64)
        cols = _Columns(steps, self._dt_ns)
        self.stats.poses += kin.frame_columns(frames, cols)
        return cols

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
            return path

    def __enter__(self) -> Telemetry:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ------------------------------------------------------------------------------ signals
def install_signal_flush(
    telemetry: Telemetry, signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)
) -> None:
    """Close ``telemetry`` (files flushed, footers written) on Ctrl-C/SIGTERM and at exit.

    Call from the main thread of the app (signal handlers can only be set there). The handler
    closes the outputs without touching the session (the interrupted main thread may be in
    the middle of a step, holding its locks: rows of the last ``1 / pose_rate_hz`` are not
    sent), then runs the previous handler: Ctrl-C still raises ``KeyboardInterrupt``; a
    default SIGTERM still terminates the process with that signal. At a normal exit the
    telemetry is closed with a last read of the session.
    """
    ref = weakref.ref(telemetry)

    def _close(read_session: bool) -> None:
        tel = ref()
        if tel is not None:
            try:
                tel.close(read_session=read_session)
            except Exception:
                _LOG.exception("telemetry: close failed")

    atexit.register(_close, True)
    for signum in signals:
        previous = signal.getsignal(signum)

        def handler(num: int, frame: Any, previous: Any = previous) -> None:
            _close(False)
            if callable(previous):
                previous(num, frame)
            elif previous == signal.SIG_IGN:
                return
            else:  # default action: die of the same signal, as the caller expects
                signal.signal(num, signal.SIG_DFL)
                os.kill(os.getpid(), num)

        signal.signal(signum, handler)


# ------------------------------------------------------------------------ measurement
_PAPER_TIMING_S = ((2.0, 0.0), (2.0, 1.5), (3.5, 1.5), (3.5, 1.5), (3.5, 1.5), (3.5, 1.5))
"""(duration, pause after) of each movement of :func:`paper_path_target` [s]."""


def paper_path_target(
    p0: np.ndarray, t_s: float, side_m: float = 1.0, depth_m: float = 0.3
) -> np.ndarray:
    """Hand target of the paper's path at time ``t_s`` [s] from the start ``p0`` [m], Shape (3,).

    The path is :func:`cocarry.app.experiment.trial.path_waypoints` (its single definition): down-up
    (``depth_m``, 2 s each), then the square pull (+x), right (+y), push, left (``side_m``,
    3.5 s each) with 1.5 s pauses; minimum-jerk segments. Ends at ``p0`` after 29 s.
    """
    from ..paper.path import PathParams, min_jerk, path_waypoints

    pts = path_waypoints(p0, PathParams(depth_m=depth_m, side_m=side_m))
    t = float(t_s)
    for i, (duration, pause) in enumerate(_PAPER_TIMING_S):
        if t < duration:
            return pts[i] + (pts[i + 1] - pts[i]) * min_jerk(t / duration)
        t -= duration
        if t < pause:
            return pts[i + 1].copy()
        t -= pause
    return pts[-1].copy()


@dataclasses.dataclass(frozen=True)
class TelemetryCost:
    """What telemetry costs next to the control loop (CPU time, all threads)."""

    sim_s: float
    """Simulated time run [s]."""
    control_cpu_s: float
    """CPU time of the control steps (``Session.step``) [s]."""
    telemetry_cpu_s: float
    """Telemetry's own calls (capture, build, send) plus all the CPU time of the process'
    other threads (rerun's encoders, file writer, gRPC client) during the run [s]."""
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
        """Telemetry / control-loop CPU (the issue's budget: <= 0.10)."""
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
    served viewer is a separate process: not counted). For ``cocarry bench``.

    Args:
        seconds: Simulated time [s] (after the session's settling).
        session: A session to run (default: a fresh ``Session()``).
        params: Telemetry parameters (default: recording only, no live output).
        path: The ``.rrd`` to write (default: a temporary file, deleted afterwards).
        record: Write a recording (False: only ``params.live``, e.g. ``serve``).
    """
    import tempfile

    if session is None:
        from ..core.session import Session

        session = Session()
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
        p0 = session.latest().p_world_target
        n = round(seconds / session.control_dt_s)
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
        cpu1 = time.process_time()
        background = (cpu1 - cpu0) - (time.thread_time() - main0)
        # Each timed interval also holds one clock read (~0.5-1 us, ~5 % of telemetry's figure).
        control, mine = control - n * clock, max(0.0, mine - n * clock)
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
        scalar_rate_hz=1.0 / (tel._scalar_every * session.control_dt_s),
        pose_rate_hz=1.0 / (tel._pose_every * session.control_dt_s),
        startup_cpu_s=startup,
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m app.telemetry``: record a headless run of the paper's path, or measure cost."""
    from ..core.session import Session, SessionParams

    parser = argparse.ArgumentParser(prog="python -m app.telemetry", description=main.__doc__)
    parser.add_argument("--object", default="partial", choices=("rigid", "partial", "rope"))
    parser.add_argument("--controller", default="aci", choices=("aci", "admittance"))
    parser.add_argument("--seconds", type=float, default=29.0, help="simulated time [s]")
    parser.add_argument("--record", default="recordings", help="directory, or a FILE.rrd")
    parser.add_argument("--live", default="off", choices=LIVE_MODES)
    parser.add_argument("--connect-url", default=None)
    parser.add_argument("--bench", action="store_true", help="measure the overhead instead")
    args = parser.parse_args(argv)
    session = Session(SessionParams(object=args.object, controller=args.controller))
    if args.bench:
        print(measure_overhead(args.seconds, session).summary())
        return 0
    tel = Telemetry(session, TelemetryParams(live=args.live, connect_url=args.connect_url))
    install_signal_flush(tel)
    record = Path(args.record)
    path = (
        tel.start_recording(path=record) if record.suffix == ".rrd" else tel.start_recording(record)
    )
    if tel.viewer_url:
        print(f"live viewer: {tel.viewer_url}")
    print(f"recording {path}")
    p0 = session.latest().p_world_target
    for k in range(round(args.seconds / session.control_dt_s)):
        if k % 10 == 0:
            session.submit(cmd.SetHandTarget.of(paper_path_target(p0, k * session.control_dt_s)))
        session.step()
        tel.on_step()
    tel.close()
    print(f"wrote {path}; open it with: rerun {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
