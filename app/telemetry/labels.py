"""Per-step labels in a recording: an integer label for every control step (e.g. the interval
of the paper's path a trial's step belongs to) and a static JSON header that says what the
labels mean.

Telemetry does not know what a label means: the caller names both entities and writes the
header. In the file:

- the labels (:func:`log_step_labels`): a scalar entity on the ``step`` and ``sim_time``
  timelines holding the label at the first and the last step of every run of equal labels.
  The viewer draws them as steps, and every step's label can be read back exactly: it is the
  label of the last sample at or before the step, and ``outside`` before the first sample or
  after the last one (:func:`labels_at`).
- the header (:func:`log_json`): a static :class:`rerun.archetypes.TextDocument`
  (``text/plain``) holding a JSON object.

Both go onto a :class:`~.stream.Telemetry`'s current recording
(:meth:`~.stream.Telemetry.send_to_recording`); :func:`read_step_labels` reads them back. This
module imports rerun only when it writes or reads a file.
"""

from __future__ import annotations

import json
import os
import warnings
from typing import Any

import numpy as np

__all__ = ["label_runs", "labels_at", "log_json", "log_step_labels", "read_step_labels"]

_MEDIA = "text/plain"
_SCALARS = "Scalars:scalars"
_TEXT = "TextDocument:text"


def label_runs(steps: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The samples that stand for per-step labels: the first and the last step of every run of
    equal labels.

    Args:
        steps: Control steps, strictly increasing, Shape (n,).
        labels: Integer label of each step, Shape (n,).

    Returns:
        ``(sample_steps, sample_labels)``, int64, Shape (m,) each, m <= n; :func:`labels_at` of
        them gives ``labels`` back at every step of ``steps``.

    Raises:
        ValueError: Shapes differ, steps not strictly increasing, or labels not integers.
    """
    s = np.asarray(steps)
    v = np.asarray(labels)
    if s.ndim != 1 or s.shape != v.shape:
        raise ValueError(f"steps and labels must be Shape (n,) each, got {s.shape}, {v.shape}")
    if not (np.all(np.isfinite(s)) and np.all(s == np.round(s))) or np.any(np.diff(s) <= 0):
        raise ValueError("steps must be integers, strictly increasing")
    if not (np.all(np.isfinite(v)) and np.all(v == np.round(v))):
        raise ValueError("labels must be integers")
    s, v = s.astype(np.int64), v.astype(np.int64)
    if len(s) == 0:
        return s, v
    change = v[1:] != v[:-1]
    keep = np.ones(len(s), dtype=bool)
    keep[1:-1] = change[:-1] | change[1:]  # a run's last step or the next run's first
    return s[keep], v[keep]


def labels_at(
    sample_steps: np.ndarray, sample_labels: np.ndarray, steps: np.ndarray, outside: int = 0
) -> np.ndarray:
    """The label of each of ``steps`` from the samples of :func:`label_runs`.

    Args:
        sample_steps: Steps of the samples, strictly increasing, Shape (m,).
        sample_labels: Their labels, Shape (m,).
        steps: Control steps to label, Shape (n,).
        outside: Label of a step before the first sample or after the last.

    Returns:
        The labels, int64, Shape (n,).
    """
    at = np.asarray(sample_steps, dtype=np.int64)
    values = np.asarray(sample_labels, dtype=np.int64)
    q = np.asarray(steps, dtype=np.int64)
    out = np.full(q.shape, outside, dtype=np.int64)
    if len(at) == 0:
        return out
    inside = (q >= at[0]) & (q <= at[-1])
    out[inside] = values[np.searchsorted(at, q[inside], side="right") - 1]
    return out


def log_step_labels(telemetry: Any, entity: str, steps: np.ndarray, labels: np.ndarray) -> bool:
    """Write the label of every step onto ``telemetry``'s current recording (see the module
    docstring; one chunk). Any time while the file is open: rerun orders by the timelines.

    Args:
        telemetry: A :class:`~.stream.Telemetry` (its session's control period sets
            ``sim_time``).
        entity: The scalar entity, e.g. ``/paper/interval``.
        steps: Control steps, strictly increasing, Shape (n,).
        labels: Integer label of each step, Shape (n,).

    Returns:
        Whether it was written (False: no recording open, or the write failed: the recording
        is then stopped and the fault reported by the telemetry).

    Raises:
        ValueError: See :func:`label_runs`.
    """
    from .columns import Columns

    at, values = label_runs(steps, labels)
    dt_ns = round(float(telemetry.session.control_dt_s) * 1e9)
    cols = Columns(at, dt_ns)
    cols.scalars(entity, values.astype(np.float64))
    return bool(telemetry.send_to_recording(cols.send))


def log_json(telemetry: Any, entity: str, value: dict[str, Any]) -> bool:
    """Write ``value`` as a static JSON header onto ``telemetry``'s current recording.

    Returns:
        Whether it was written (as :func:`log_step_labels`).
    """
    import rerun.archetypes as rra

    text = json.dumps(value, separators=(",", ":"))
    document = rra.TextDocument(text, media_type=_MEDIA)
    return bool(telemetry.send_to_recording(lambda rec: rec.log(entity, document, static=True)))


def read_step_labels(
    path: str | os.PathLike[str], entity: str, header_entity: str
) -> tuple[dict[str, Any] | None, np.ndarray, np.ndarray]:
    """The header and the label samples of a recording (one pass over the two entities).

    Args:
        path: A ``.rrd`` file.
        entity: The labels' scalar entity.
        header_entity: The header's entity.

    Returns:
        ``(header, sample_steps, sample_labels)``: the header (None if the file has none), the
        samples by step (int64, Shape (m,) each; empty if none) for :func:`labels_at`.

    Raises:
        ValueError: One line: not a rerun recording, a header that is not a JSON object, or
            labels that are not integers.
    """
    from rerun.chunk import RrdReader

    from . import blueprint as bp

    name = os.fspath(path)
    header: dict[str, Any] | None = None
    steps: list[int] = []
    values: list[Any] = []
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a file cut short (SIGKILL) has no footer
            stream = RrdReader(name).stream().filter(content=[entity, header_entity])
            for chunk in stream.to_chunks():
                batch = chunk.to_record_batch()
                if chunk.entity_path == header_entity and chunk.is_static:
                    header = _json_object(batch.column(_TEXT).to_pylist()[-1], name, header_entity)
                elif chunk.entity_path == entity and not chunk.is_static:
                    steps += batch.column(bp.STEP_TIMELINE).to_pylist()
                    values += batch.column(_SCALARS).to_pylist()
    except (RuntimeError, OSError) as error:
        first = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ValueError(f"{name} is not a rerun recording (.rrd): {first}") from None
    return header, *_samples(steps, values, name, entity)


def _samples(
    steps: list[int], values: list[Any], name: str, entity: str
) -> tuple[np.ndarray, np.ndarray]:
    """Samples sorted by step, each step once, labels checked to be integers."""
    flat = [v[0] if isinstance(v, list) and len(v) == 1 else v for v in values]
    try:
        v = np.array(flat, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: {entity} holds values that are not labels") from None
    if v.ndim != 1 or not (np.all(np.isfinite(v)) and np.all(v == np.round(v))):
        raise ValueError(f"{name}: {entity} holds values that are not integer labels")
    s = np.array(steps, dtype=np.int64)
    order = np.argsort(s, kind="stable")
    s, v = s[order], v[order].astype(np.int64)
    last = np.ones(len(s), dtype=bool)
    last[:-1] = s[1:] != s[:-1]  # a step written twice: its last value
    return s[last], v[last]


def _json_object(value: Any, name: str, entity: str) -> dict[str, Any]:
    text = value[0] if isinstance(value, list) else value
    try:
        data = json.loads(text)
    except (TypeError, json.JSONDecodeError) as error:
        raise ValueError(f"{name}: {entity} is not JSON: {error}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{name}: {entity} is not a JSON object")
    return data
