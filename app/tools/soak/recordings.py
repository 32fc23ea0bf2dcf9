"""Loading a rerun recording back completely: does the file hold the control steps?"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

__all__ = ["RecordingCheck", "verify_recording"]


@dataclasses.dataclass(frozen=True)
class RecordingCheck:
    """Whether a ``.rrd`` file loads, and what it holds."""

    path: str
    ok: bool
    size_bytes: int = 0
    chunks: int = 0
    entities: int = 0
    steps: int = 0
    """Distinct control steps with an alpha sample."""
    error: str = ""


def verify_recording(path: str | os.PathLike[str]) -> RecordingCheck:
    """Load a recording completely (every chunk) and check that it has the alpha series.

    Args:
        path: The ``.rrd`` file.

    Returns:
        The check; ``ok`` is False with ``error`` set when it does not load.
    """
    import warnings

    from rerun.chunk import RrdReader

    from ...telemetry import blueprint as bp

    p = Path(path)
    size = p.stat().st_size if p.exists() else 0
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer" warns for files cut short
            store = RrdReader(str(p)).stream().collect()
        chunks = list(store.stream().to_chunks())
        entities = {c.entity_path for c in chunks}
        steps: set[int] = set()
        for c in chunks:
            if c.entity_path == bp.ALPHA and not c.is_static:
                batch = c.to_record_batch()
                if bp.STEP_TIMELINE in batch.schema.names:
                    steps.update(batch.column(bp.STEP_TIMELINE).to_pylist())
    except Exception as error:
        return RecordingCheck(str(p), False, size, error=f"{type(error).__name__}: {error}")
    ok = bool(chunks) and bool(steps)
    return RecordingCheck(
        str(p),
        ok,
        size,
        len(chunks),
        len(entities),
        len(steps),
        "" if ok else "no alpha samples in the file",
    )
