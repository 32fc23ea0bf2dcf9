"""The session's command journal in every recording, so a recording can be re-run
(``cocarry replay``), and :func:`read_journal`, which reads it back.

A file holds (text as :class:`rerun.archetypes.TextDocument`, ``text/plain``, JSON):

- :data:`REPLAY` (static, at the start of the file): the header ``{"format":
  "cocarry-replay", "version": 1, "params": <SessionParams>, "origin_step": <int>,
  "settings": [<command>, ...], "prefix": [[step, <command>], ...], "complete": <bool>}``
  with ``"why"`` when not complete. ``params`` is the session's start parameters
  (:func:`~cocarry.app.core.journal.params_to_json`), ``origin_step`` and ``settings`` the
  current run's origin (its last reset and the settings it restarted from, as commands),
  ``prefix`` every journal entry since the origin that came before the file's own.
- :data:`COMMANDS` (temporal, on the ``step`` and ``sim_time`` timelines): every entry from
  the file's start on, full resolution, one row per journal step that has entries: a JSON
  array of commands in the order applied (:func:`~cocarry.app.core.journal.command_to_json`).
  A command at step ``s`` was applied when ``Session.step_count`` was ``s``: it acts on the
  control step whose log row has step ``s + 1``.
- :data:`REPLAY_GAP` (static, only if entries were lost because the writer fell behind the
  journal): ``{"missed": n, "after_step": s0, "before_step": s1}`` for the first loss (the
  lost entries lie between those steps); such a file cannot be re-run.

``prefix`` + the rows of :data:`COMMANDS` are every entry since the origin, each once: a fresh
session built with ``params``, given ``settings`` and a ``Reset``, then the entries at their
steps (relative to ``origin_step``) re-creates the run bit for bit (``tests/test_journal.py``).
"""

from __future__ import annotations

import json
import math
import os
import warnings
from typing import Any

import numpy as np
import rerun.archetypes as rra
from rerun._send_columns import TimeColumn
from rerun.chunk import RrdReader
from rerun.recording_stream import RecordingStream

from ..core import commands as cmd
from ..core.journal import (
    CommandJournal,
    JournalEntry,
    command_from_json,
    command_to_json,
    params_to_json,
)
from . import blueprint as bp

__all__ = [
    "COMMANDS",
    "FORMAT",
    "REPLAY",
    "REPLAY_GAP",
    "VERSION",
    "JournalRecorder",
    "command_text",
    "read_journal",
    "replay_header",
]

REPLAY = "/session/replay"
"""Static: the replay header (JSON, see the module docstring)."""
COMMANDS = "/session/commands"
"""Temporal: the applied commands, one JSON array per journal step that has any."""
REPLAY_GAP = "/session/replay_gap"
"""Static, only after a loss: the first run of entries the file misses (JSON)."""
FORMAT = "cocarry-replay"
VERSION = 1
_MEDIA = "text/plain"
_CONSISTENT_READS = 100
"""Tries to read the journal's origin, entries and count unchanged by the stepping thread."""


def replay_header(journal: CommandJournal, params: Any) -> tuple[dict[str, Any], int]:
    """The header of a file that starts now, and the journal sequence number its rows start at.

    The origin, its entries and the count are read until the stepping thread changed none of
    them meanwhile, so ``prefix`` and the rows from that sequence number on are each entry
    since the origin exactly once.
    """
    count, origin, run = journal.count, journal.origin, journal.from_origin()
    for _ in range(_CONSISTENT_READS):
        if journal.count == count and journal.origin is origin:
            break
        count, origin, run = journal.count, journal.origin, journal.from_origin()
    header: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "params": params_to_json(params),
        "origin_step": origin.step,
        "settings": [command_to_json(c) for c in origin.settings],
        "prefix": [] if run is None else [[s, command_to_json(c)] for s, c in run[1]],
        "complete": run is not None,
    }
    if run is None:
        header["why"] = (
            "the run since the last reset outgrew the journal (too many commands without a "
            "reset); reset the session to record a replayable run"
        )
    return header, count


class JournalRecorder:
    """The journal of one recording file: its header, then every new entry at each write.

    Args:
        journal: The session's journal.
        header: :func:`replay_header`'s header.
        seq: The journal sequence number the file's rows start at.
    """

    def __init__(self, journal: CommandJournal, header: dict[str, Any], seq: int) -> None:
        self.journal = journal
        self.header = header
        self._seq = seq
        self._last_step = int(header["origin_step"])
        self.gap: dict[str, int] | None = None
        """The first loss of entries (see :data:`REPLAY_GAP`), or None."""

    @staticmethod
    def start(session: Any) -> JournalRecorder | None:
        """The recorder of a file that starts now; None for a session without ``journal`` and
        ``params`` (a test double): such a file carries no journal."""
        journal, params = getattr(session, "journal", None), getattr(session, "params", None)
        if not isinstance(journal, CommandJournal) or params is None:
            return None
        header, seq = replay_header(journal, params)
        return JournalRecorder(journal, header, seq)

    def send_header(self, rec: RecordingStream) -> None:
        """The static header (once per file, at its start)."""
        text = json.dumps(self.header, separators=(",", ":"))
        rec.log(REPLAY, rra.TextDocument(text, media_type=_MEDIA), static=True)

    def send(self, rec: RecordingStream, dt_ns: int) -> str | None:
        """Every entry since the last call as :data:`COMMANDS` rows.

        Returns:
            A message when entries were lost (the writer fell behind the journal's ring):
            the first loss is also written as :data:`REPLAY_GAP`.
        """
        entries, self._seq, missed = self.journal.since(self._seq)
        lost = None
        if missed:
            first = entries[0][0] if entries else self._last_step
            lost = f"replay journal: {missed} commands lost after step {self._last_step}"
            if self.gap is None:
                self.gap = {"missed": missed, "after_step": self._last_step, "before_step": first}
                text = json.dumps(self.gap)
                rec.log(REPLAY_GAP, rra.TextDocument(text, media_type=_MEDIA), static=True)
                lost += "; this recording cannot be replayed"
        if entries:
            self._last_step = entries[-1][0]
            _send_rows(rec, entries, dt_ns)
        return lost


def command_text(command: cmd.Command) -> str:
    """``command`` as compact JSON text: ``json.dumps(command_to_json(command))`` with
    ``separators=(",", ":")``, written directly for a finite hand target (most entries: ~10x
    cheaper, no dict per entry)."""
    if type(command) is cmd.SetHandTarget:
        x, y, z = (float(v) for v in command.p_world)
        if math.isfinite(x + y + z):
            return f'{{"type":"SetHandTarget","p_world":[{x!r},{y!r},{z!r}]}}'
    return json.dumps(command_to_json(command), separators=(",", ":"))


def _send_rows(rec: RecordingStream, entries: list[JournalEntry], dt_ns: int) -> None:
    """One :data:`COMMANDS` row per step of ``entries`` (in order), as one chunk."""
    steps: list[int] = []
    rows: list[list[str]] = []
    for step, command in entries:
        if not steps or steps[-1] != step:
            steps.append(step)
            rows.append([])
        rows[-1].append(command_text(command))
    texts = ["[" + ",".join(row) + "]" for row in rows]
    at = np.array(steps, dtype=np.int64)
    rec.send_columns(
        COMMANDS,
        indexes=[
            TimeColumn(bp.STEP_TIMELINE, sequence=at),
            TimeColumn(bp.TIME_TIMELINE, duration=(at * dt_ns).astype("m8[ns]")),
        ],
        columns=rra.TextDocument.columns(text=texts, media_type=[_MEDIA] * len(texts)),
    )


# ---------------------------------------------------------------------------- reading
def _texts(batch: Any) -> list[str]:
    """The ``TextDocument:text`` values of a record batch (one per row)."""
    column = batch.column("TextDocument:text").to_pylist()
    return [v[0] if isinstance(v, list) else v for v in column]


def read_journal(
    path: str | os.PathLike[str], require_complete: bool = True
) -> tuple[dict[str, Any], list[tuple[int, cmd.Command]]]:
    """The replay header and every journal entry since the run's origin from a recording.

    Args:
        path: A ``.rrd`` file written by cocarry's telemetry.
        require_complete: Raise when the file cannot be re-run (``complete`` false: the
            journal outgrew its run, or entries were lost while recording).

    Returns:
        ``(header, entries)``: the header as written (see the module docstring; after a loss
        ``complete`` is false, ``why`` says so and ``gap`` holds :data:`REPLAY_GAP`), and
        ``prefix`` followed by the file's rows, decoded: ``(step, command)`` in order.

    Raises:
        ValueError: One line: not a rerun recording, not a cocarry recording, no journal, a
            newer format, a damaged header or command, or (``require_complete``) not
            replayable.
    """
    name = os.fspath(path)
    header, gap, rows, cocarry = _read_session_entities(name)
    if header is None:
        if cocarry:
            raise ValueError(
                f"{name} has no {REPLAY}: not recorded by cocarry 0.1 with journals, or "
                "recorded before journals"
            )
        raise ValueError(f"{name} is not a cocarry recording (no {REPLAY}, no {bp.ALPHA})")
    if header.get("format") != FORMAT or not isinstance(header.get("version"), int):
        raise ValueError(f"{name}: {REPLAY} is not a {FORMAT} header")
    if header["version"] > VERSION:
        raise ValueError(
            f"{name}: replay format version {header['version']} is newer than this cocarry's "
            f"({VERSION})"
        )
    if gap is not None:
        header["complete"] = False
        header["gap"] = gap
        header["why"] = (
            f"{gap.get('missed')} commands were lost while recording (after step "
            f"{gap.get('after_step')})"
        )
    if require_complete and not header.get("complete"):
        raise ValueError(f"{name} cannot be replayed: {header.get('why', 'incomplete journal')}")
    try:
        entries = [(int(s), command_from_json(c)) for s, c in header.get("prefix", [])]
        for step, text in sorted(rows, key=lambda r: r[0]):
            entries += [(step, command_from_json(c)) for c in json.loads(text)]
    except (ValueError, TypeError) as error:
        raise ValueError(f"{name}: damaged journal: {error}") from None
    return header, entries


def _read_session_entities(
    name: str,
) -> tuple[dict[str, Any] | None, dict[str, Any] | None, list[tuple[int, str]], bool]:
    """``(header, gap, command rows (step, JSON), has cocarry's alpha)`` of a file."""
    header = gap = None
    rows: list[tuple[int, str]] = []
    cocarry = False
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a file cut short (SIGKILL) has no footer
            stream = RrdReader(name).stream()
            chunks = stream.filter(content=["/session/**", bp.ALPHA]).to_chunks()
            for chunk in chunks:
                entity = chunk.entity_path
                if entity == bp.ALPHA:
                    cocarry = True
                    continue
                batch = chunk.to_record_batch()
                if entity == REPLAY and chunk.is_static:
                    header = _json_object(_texts(batch)[-1], name, REPLAY)
                elif entity == REPLAY_GAP and chunk.is_static:
                    gap = _json_object(_texts(batch)[-1], name, REPLAY_GAP)
                elif entity == COMMANDS and not chunk.is_static:
                    steps = batch.column(bp.STEP_TIMELINE).to_pylist()
                    rows += zip((int(s) for s in steps), _texts(batch), strict=True)
    except ValueError as error:
        if "not found" in str(error):
            raise ValueError(f"{name}: no such recording") from None
        raise
    except (RuntimeError, OSError) as error:
        first = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ValueError(f"{name} is not a rerun recording (.rrd): {first}") from None
    return header, gap, rows, cocarry or header is not None


def _json_object(text: str, name: str, entity: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"{name}: {entity} is not JSON: {error}") from None
    if not isinstance(value, dict):
        raise ValueError(f"{name}: {entity} is not a JSON object")
    return value
