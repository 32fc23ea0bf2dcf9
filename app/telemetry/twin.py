"""The twin world in rerun: a second session's scalars and 3D frames under ``/twin``.

In twin mode (:mod:`cocarry.app.core.twin`) a second session follows the session's hand target
step by step. :class:`TwinFeed` reads it the way :class:`~.stream.Telemetry` reads the session
(its own step log, drained and decimated alike; its own snapshots and forward kinematics, as it
may carry another object, i.e. another model) and writes the same entity tree under
:data:`TWIN_ROOT`: ``/twin/aci/alpha``, ``/twin/aci/f_h``, ``/twin/mj/robot``, ... The
session keeps the root ``/`` (every existing path unchanged).

Steps: a twin stepped by a :class:`~cocarry.app.core.twin.TwinPair` numbers its steps like the
leader; any other twin may count its own, so its rows and frames are put on the session's step
numbers (:class:`StepAlignment`: an offset of 0 for a pair's twin), and both worlds share the
``step`` and ``sim_time`` timelines and their plots overlay sample by sample.
"""

from __future__ import annotations

import collections
import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
from rerun.recording_stream import RecordingStream

from ..core.snapshot import SessionLike, Snapshot
from ..core.steplog import COLUMN
from . import blueprint as bp
from .columns import Columns, ScalarEntity, extend, rgba_u32, scalar_columns
from .events import Event, new_notices
from .kinematics import Frame, Kinematics, frame_values
from .outputs import Output
from .params import TelemetryStats
from .scene import send_shapes, send_world_static

__all__ = ["TWIN_ALPHA_RGB", "TWIN_FORCE_RGB", "TWIN_ROOT", "StepAlignment", "TwinFeed"]

TWIN_ROOT = bp.TWIN_ROOT
"""Entity root of the twin world (the session's tree is under ``/``)."""
TWIN_ALPHA_RGB = (60, 200, 220)
"""Colour of the twin's alpha series (the session's is orange)."""
TWIN_FORCE_RGB = (255, 110, 200)
"""Colour of the twin's ``|F_H|`` series (the session's is white)."""
_ALIGN_WINDOW = 32
"""Step-offset samples kept (one per 3D frame: ~1 s at 30 Hz)."""

Guarded = Callable[[Output, Callable[[RecordingStream], Any]], Any]
"""``guarded(out, action)``: ``action(out.rec)``, a failure closing that output."""


def _lighter(colour: int) -> int:
    """An RGBA u32 mixed halfway with white (the twin's version of a series colour)."""
    rgb = [(colour >> shift) & 255 for shift in (24, 16, 8)]
    return rgba_u32([(c + 255) / 2 for c in rgb])


def twin_layout(layout: list[ScalarEntity], label: str) -> list[ScalarEntity]:
    """The session's scalar entities with the twin's series names (``alpha (twin
    admittance)``) and colours (alpha cyan, ``|F_H|`` pink, the others lighter)."""
    out = []
    for e in layout:
        names = [f"{name} (twin {label})" for name in e.names]
        colours = None if e.colours is None else [_lighter(c) for c in e.colours]
        if e.entity == bp.ALPHA:
            colours = [rgba_u32(TWIN_ALPHA_RGB)]
        elif e.entity == bp.F_H and colours is not None:
            colours[-1] = rgba_u32(TWIN_FORCE_RGB)
        out.append(dataclasses.replace(e, names=names, colours=colours))
    return out


class StepAlignment:
    """The offset from the twin's step numbers to the session's: ``leader - twin`` once both
    finished the same pair step.

    Each sample reads the twin's step *before* the session's. The session steps first in a
    pair step, so a sample is never below the offset, and equals it when no step happened
    between the two reads: the smallest of the last :data:`_ALIGN_WINDOW` samples is the
    offset (headless, where reads fall between pair steps, the first sample is exact; in real
    time one sample of a window suffices). A twin that lost a step (a failed step recovered)
    is followed within a window. Samples before the twin stepped since the feed began are
    left out (a twin not attached yet stands still while the session steps).

    Args:
        twin_step0: The twin's step when the feed began.
    """

    def __init__(self, twin_step0: int) -> None:
        self._step0 = twin_step0
        self._samples: collections.deque[int] = collections.deque(maxlen=_ALIGN_WINDOW)

    def sample(self, twin_step: int, leader_step: int) -> None:
        """One sample: the twin's step, then the session's, read in that order."""
        if twin_step > self._step0:
            self._samples.append(leader_step - twin_step)

    @property
    def offset(self) -> int | None:
        """Session step = twin step + offset; None before the twin stepped."""
        return min(self._samples) if self._samples else None


class TwinFeed:
    """What :class:`~.stream.Telemetry` reads of the twin world and queues for its outputs.

    Args:
        session: The twin session (its step log, snapshots and model).
        label: How the twin is named in series names and events (``admittance``).
        layout: The session's scalar entities (:func:`~.columns.scalar_layout`).
        scalar_every: Decimation of the scalar rows (the session's): steps ``% every == 0``.
        dt_ns: Control period [ns].
        stats: The telemetry's counters (rows, frames and poses of the twin count too).

    Called under the telemetry's lock only.
    """

    def __init__(
        self,
        session: SessionLike,
        label: str,
        layout: list[ScalarEntity],
        scalar_every: int,
        dt_ns: int,
        stats: TelemetryStats,
    ) -> None:
        self.session = session
        self.label = label
        self.layout = twin_layout(layout, label)
        self._every = scalar_every
        self._dt_ns = dt_ns
        self._stats = stats
        self._seq = session.log.count
        snap = session.latest()
        self.align = StepAlignment(snap.step)
        self._seen_notices = snap.notice_count
        self._last_frame_step = -1
        self.kin: Kinematics | None = None
        self._kin_version = -1
        self._kinematics(snap, [], lambda out, action: None)

    # ------------------------------------------------------------------ static content
    def send_static(self, rec: RecordingStream) -> None:
        """The twin tree's static content (series names, shapes, styles) to one output."""
        send_world_static(rec, self.layout, self.kin, TWIN_ROOT, f"RTF (twin {self.label})")

    def _kinematics(
        self, snap: Snapshot, outputs: list[Output], guarded: Guarded
    ) -> Kinematics | None:
        """The twin model's forward kinematics (rebuilt when its model changed: queued frames
        of the old model sent first, new shapes when the geoms differ); None mid-swap."""
        if self.kin is not None and snap.model_version == self._kin_version:
            return self.kin
        model = self.session.model
        if model.nq != len(snap.qpos):  # the model is being swapped right now: next time
            return None
        old, kin = self.kin, Kinematics(model)
        for out in outputs:
            if out.twin_frames and old is not None:
                frames, out.twin_frames = out.twin_frames, []
                guarded(out, self._frame_columns(frames, old).send)
        self.kin, self._kin_version = kin, snap.model_version
        if old is None or old.signature != kin.signature:
            for out in outputs:
                guarded(out, lambda rec: send_shapes(rec, kin, TWIN_ROOT))
        return kin

    # ------------------------------------------------------------------ sampling
    def capture(
        self, snap: Snapshot, leader_step: int, outputs: list[Output], guarded: Guarded
    ) -> list[Event]:
        """One twin snapshot (read just before the session's, at ``leader_step``): a step
        offset sample, a 3D frame for every output, and the twin's new notices as events."""
        self.align.sample(snap.step, leader_step)
        events, self._seen_notices = new_notices(
            snap, self._seen_notices, leader_step, f"twin {self.label}: "
        )
        offset = self.align.offset
        if offset is None or not outputs or snap.step == self._last_frame_step:
            return events
        if self._kinematics(snap, outputs, guarded) is None:
            return events
        frame = Frame(dataclasses.replace(snap, step=snap.step + offset), frame_values(snap))
        for out in outputs:
            out.twin_frames.append(frame)
        self._last_frame_step = snap.step
        self._stats.frames += 1
        return events

    def collect(self, outputs: list[Output]) -> None:
        """Move the twin log's new rows (on the session's steps, decimated) to the outputs'
        queues; held in the log until the step offset is known."""
        offset = self.align.offset
        if offset is None and outputs:
            return
        rows, self._seq = self.session.log.since(self._seq)
        if offset is None or not len(rows) or not outputs:
            return
        step = COLUMN["step"]
        rows[:, step] += offset
        if self._every > 1:
            rows = rows[rows[:, step].astype(np.int64) % self._every == 0]
        if len(rows):
            ext = extend(rows)
            for out in outputs:
                out.twin_rows.append(ext)
                if out.slow:
                    out.twin_slow_rows.append(ext)
            self._stats.rows += len(rows)

    # ------------------------------------------------------------------ sending
    def batches(self, out: Output, slow_due: bool) -> list[Columns]:
        """The twin's columns waiting for ``out`` (slow plots and 3D only when ``slow_due``)."""
        batches: list[Columns] = []
        if out.twin_rows:
            blocks, out.twin_rows = out.twin_rows, []
            batches.append(scalar_columns(blocks, out.fast, self._dt_ns, TWIN_ROOT))
        if slow_due:
            if out.twin_slow_rows:
                blocks, out.twin_slow_rows = out.twin_slow_rows, []
                batches.append(scalar_columns(blocks, out.slow, self._dt_ns, TWIN_ROOT))
            if out.twin_frames and self.kin is not None:
                frames, out.twin_frames = out.twin_frames, []
                batches.append(self._frame_columns(frames, self.kin))
        return batches

    def _frame_columns(self, frames: list[Frame], kin: Kinematics) -> Columns:
        steps = np.array([f.snap.step for f in frames], dtype=np.int64)
        cols = Columns(steps, self._dt_ns, TWIN_ROOT)
        self._stats.poses += kin.frame_columns(frames, cols)
        return cols
