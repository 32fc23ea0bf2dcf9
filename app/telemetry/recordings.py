"""Where recordings go: generated ``.rrd`` names, their directory, the disk's free space, and
the sink that writes one (:func:`open_file_sink`, through :mod:`.filewriter`).

A generated name is ``<UTC timestamp>_<object>_<controller>.rrd`` with object and controller
reduced to ``[a-z0-9-]``, so no user text can steer the path; an existing file is never
overwritten (``_1``, ``_2``, ... are appended).
"""

from __future__ import annotations

import datetime
import os
import re
import shutil
from pathlib import Path
from typing import Any

import rerun_bindings as bindings
from rerun.recording_stream import RecordingStream

from .filewriter import FileWriter
from .outputs import disconnect
from .params import TelemetryError

__all__ = [
    "SINK_STUCK",
    "check_space",
    "close_file_sink",
    "new_recording_file",
    "open_file_sink",
    "recording_name",
]


SINK_STUCK = "rerun's file sink did not shut down; abandoned"
"""The problem :func:`close_file_sink` reports when the stream is stuck (replace it)."""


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


def check_space(folder: Path, min_free_mb: float) -> None:
    """Raise :class:`TelemetryError` when ``folder``'s disk has less than ``min_free_mb`` [MB]."""
    try:
        free_mb = shutil.disk_usage(folder).free / 1e6
    except OSError as error:
        raise TelemetryError(f"cannot check free space in {str(folder)!r}: {error}") from error
    if free_mb < min_free_mb:
        raise TelemetryError(
            f"disk almost full: {free_mb:.0f} MB free in {str(folder)!r} "
            f"(recordings need >= {min_free_mb:.0f} MB)"
        )


def new_recording_file(
    directory: str | os.PathLike[str],
    path: str | os.PathLike[str] | None,
    object_name: str,
    controller: str,
    min_free_mb: float,
) -> Path:
    """Create the (empty) file a recording will be written to; returns its path.

    Args:
        directory: Where a generated name goes (created when needed).
        path: An explicit ``.rrd`` file instead (overwritten); None: a generated name.
        object_name: Object preset, for the generated name.
        controller: Controller, for the generated name.
        min_free_mb: The disk must have at least this much free space [MB].

    Raises:
        TelemetryError: Not ``.rrd``, the directory or the file cannot be created, or the disk
            is almost full.
    """
    if path is not None:
        target = Path(path)
        if target.suffix != ".rrd":
            raise TelemetryError(f"recording file must end in .rrd, got {str(target)!r}")
        folder = target.parent
    else:
        folder = Path(directory)
        target = folder / recording_name(object_name, controller)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise TelemetryError(
            f"cannot create the recordings directory {str(folder)!r}: {error.strerror or error}"
        ) from error
    if path is None:
        stem, k = target.stem, 1
        while target.exists():
            target = folder / f"{stem}_{k}.rrd"
            k += 1
    check_space(folder, min_free_mb)
    try:
        with open(target, "wb"):
            pass
    except OSError as error:
        raise TelemetryError(
            f"cannot write the recording {str(target)!r}: {error.strerror or error}"
        ) from error
    return target


def open_file_sink(rec: RecordingStream, target: Path, blueprint: Any) -> FileWriter:
    """Point ``rec`` at ``target`` through a :class:`~.filewriter.FileWriter` child process.

    Args:
        rec: The file output's stream (not connected yet).
        target: The ``.rrd`` file.
        blueprint: The default blueprint's memory sink (:class:`~.outputs.BlueprintSource`).

    Raises:
        OSError, RuntimeError: The child or rerun's sink could not be started (nothing is
            left running then).
    """
    writer = FileWriter(target)
    try:
        bindings.save(path=writer.sink_path, default_blueprint=blueprint, recording=rec.to_native())
    except BaseException:
        writer.close(1.0)
        raise
    writer.attached()
    return writer


def close_file_sink(rec: RecordingStream, writer: FileWriter) -> list[str]:
    """Flush and disconnect a file output's stream, then let its writer finish (never
    raises); returns what went wrong, if anything (e.g. the footer did not fit)."""
    problems = []
    writer.poll()  # a dead child: its pipe is drained from now on, so the flush cannot block
    try:
        rec.flush(timeout_sec=10.0)
    except Exception as error:
        problems.append(f"flush failed: {error}")
    if not disconnect(rec):
        problems.append(SINK_STUCK)
    fault = writer.close()
    if fault is not None:
        problems.append(fault.message)
    return problems
