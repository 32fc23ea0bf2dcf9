"""The session's journal: every command it applied, with the control step it applied it at.

A session is deterministic: the same parameters, the same commands at the same steps give the
same run, bit for bit. So the journal is what a recording needs to be re-run exactly
(``cocarry replay``): :class:`CommandJournal` keeps

- a stream of entries ``(step, command)`` in the order the session applied them, read like the
  step log (:meth:`CommandJournal.since`), and
- the *origin* of the current run: the step of the last reset and the settings then
  (:attr:`CommandJournal.origin`), with every entry since (:meth:`CommandJournal.from_origin`).
  A reset restarts the world and every control law from the settings alone, so a run can be
  re-created from its origin: a fresh session with the start parameters, the origin's settings
  as commands, a reset, then the entries.

``step`` is ``Session.step_count`` when the command was applied, i.e. the command acts on
step ``step + 1``. Commands are written as JSON objects (:func:`command_to_json`) and read
back by :func:`command_from_json`; parameters by :func:`params_to_json` and
:func:`params_from_json`. Both are plain data: a recording never carries code.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import types
import typing
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from . import commands as cmd

__all__ = [
    "COMMAND_TYPES",
    "CommandJournal",
    "JournalEntry",
    "Origin",
    "command_from_json",
    "command_to_json",
    "entries_by_step",
    "params_from_json",
    "params_to_json",
]

COMMAND_TYPES: dict[str, type] = {t.__name__: t for t in typing.get_args(cmd.Command)}
"""Every command type by its name (the JSON ``type``)."""

JournalEntry = tuple[int, cmd.Command]
"""``(step, command)``: the command applied when ``Session.step_count`` was ``step``."""


def params_to_json(value: Any) -> Any:
    """A frozen dataclass (nested ones included) as JSON-ready data; tuples become lists.

    Raises:
        TypeError: A value that is not a dataclass, number, string, bool, None or sequence.
    """
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: params_to_json(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (bool, str)) or value is None:
        return value
    if isinstance(value, (int, float, np.integer, np.floating)):
        number = value.item() if isinstance(value, np.generic) else value
        if isinstance(number, float) and not math.isfinite(number):
            return repr(number)  # JSON has no inf/nan; read back by params_from_json
        return number
    if isinstance(value, (tuple, list, np.ndarray)):
        return [params_to_json(v) for v in value]
    raise TypeError(f"cannot write {type(value).__name__} {value!r} as JSON")


def _strip_annotated(tp: Any) -> Any:
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    return tp


def _decode(tp: Any, value: Any, where: str) -> Any:
    """``value`` (JSON data) as type ``tp`` (a dataclass, union, tuple, number, ...)."""
    tp = _strip_annotated(tp)
    origin = typing.get_origin(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ValueError(f"{where}: expected an object for {tp.__name__}, got {value!r}")
        return params_from_json(tp, value, where)
    if origin in (typing.Union, types.UnionType):
        arms = [_strip_annotated(a) for a in typing.get_args(tp)]
        if isinstance(value, dict):
            arm = next((a for a in arms if dataclasses.is_dataclass(a)), None)
        elif isinstance(value, list):
            arm = next((a for a in arms if typing.get_origin(a) in (tuple, list)), None)
        elif value is None:
            return None
        else:
            arm = next((a for a in arms if a in (float, int, str, bool) and _fits(a, value)), None)
        if arm is None:
            raise ValueError(f"{where}: {value!r} fits none of {tp}")
        return _decode(arm, value, where)
    if origin in (tuple, list):
        if not isinstance(value, list):
            raise ValueError(f"{where}: expected a list, got {value!r}")
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ValueError(f"{where}: expected {len(args)} values, got {len(value)}")
            items = [_decode(a, v, where) for a, v in zip(args, value, strict=True)]
        else:
            arg = args[0] if args else Any
            items = [_decode(arg, v, where) for v in value]
        return tuple(items) if origin is tuple else items
    if tp is float:
        if isinstance(value, str) and value in ("inf", "-inf", "nan"):
            return float(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"{where}: expected a string, got {value!r}")
        return value
    return value  # Any, Literal, ...


def _fits(tp: type, value: Any) -> bool:
    if tp is float:
        return (isinstance(value, (int, float)) and not isinstance(value, bool)) or value in (
            "inf",
            "-inf",
            "nan",
        )
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, tp)


def params_from_json(cls: type, data: dict[str, Any], where: str = "") -> Any:
    """A frozen dataclass ``cls`` from :func:`params_to_json`'s data (fields left out keep
    their defaults; the constructor validates).

    Raises:
        ValueError: An unknown field, a value of the wrong type, or one the constructor
            rejects (the message names the field).
    """
    where = where or cls.__name__
    hints = typing.get_type_hints(cls, include_extras=True)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {', '.join(unknown)}")
    kwargs = {k: _decode(hints[k], v, f"{where}.{k}") for k, v in data.items()}
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{where}: {error}") from error


def command_to_json(command: cmd.Command) -> dict[str, Any]:
    """``{"type": "SetHandTarget", "p_world": [x, y, z]}`` and the like."""
    return {"type": type(command).__name__, **params_to_json(command)}


def command_from_json(data: Any) -> cmd.Command:
    """The command :func:`command_to_json` wrote.

    Raises:
        ValueError: Not a command (the message lists the command types).
    """
    if not isinstance(data, dict) or data.get("type") not in COMMAND_TYPES:
        raise ValueError(f"not a command: {data!r} (types: {', '.join(sorted(COMMAND_TYPES))})")
    fields = {k: v for k, v in data.items() if k != "type"}
    return params_from_json(COMMAND_TYPES[data["type"]], fields)


@dataclasses.dataclass(frozen=True)
class Origin:
    """Where the current run of a session starts: its last reset.

    Attributes:
        step: ``step_count`` at the reset.
        settings: Commands that bring a fresh session (built with the start parameters) to
            the settings the reset restarted from (object, controller, tuning), in order.
    """

    step: int
    settings: tuple[cmd.Command, ...]


class _Run:
    """The entries since the origin, compact: hand targets (most of them) as rows of one
    array (40 bytes each), the other commands in a list, both with their place in order."""

    def __init__(self) -> None:
        self.targets = np.empty((1024, 5))
        """Rows ``(place, step, x, y, z)``."""
        self.n_targets = 0
        self.others: list[tuple[int, int, cmd.Command]] = []
        self.n = 0

    def add(self, step: int, command: cmd.Command) -> None:
        if isinstance(command, cmd.SetHandTarget):
            if self.n_targets == len(self.targets):
                grown = np.empty((2 * len(self.targets), 5))
                grown[: self.n_targets] = self.targets
                self.targets = grown
            self.targets[self.n_targets] = (self.n, step, *command.p_world)
            self.n_targets += 1
        else:
            self.others.append((self.n, step, command))
        self.n += 1

    def clear(self) -> None:
        self.n_targets, self.others, self.n = 0, [], 0

    def entries(self) -> list[JournalEntry]:
        rows = self.targets[: self.n_targets]
        merged: list[tuple[int, int, cmd.Command]] = [
            (int(r[0]), int(r[1]), cmd.SetHandTarget((float(r[2]), float(r[3]), float(r[4]))))
            for r in rows
        ]
        merged += self.others
        merged.sort(key=lambda e: e[0])
        return [(step, c) for _, step, c in merged]


class CommandJournal:
    """The commands a session applied (see the module docstring).

    Args:
        capacity: Entries kept for :meth:`since` readers (older ones are dropped; a reader
            that fell behind learns how many it missed). The recording drains it every
            ``file_period_s`` (2 s); 1024 entries hold 20 s of 50 Hz gizmo updates, and a full
            ring (at most twice that, ≈ 0.8 MB) is what a demo keeps for it.
        max_run_entries: Entries kept since the origin (40 bytes per hand target); a longer
            run without a reset is marked incomplete (:attr:`complete`): it can no longer be
            re-created from its origin.

    Written only by the stepping thread (:meth:`add`, :meth:`rebase`); the readers may be
    called from any thread.
    """

    def __init__(self, capacity: int = 1 << 10, max_run_entries: int = 1_000_000) -> None:
        self.count = 0
        """Entries added so far (the sequence number of the next one)."""
        self._capacity = capacity
        self._ring: list[JournalEntry] = []
        self._ring_first = 0
        """Sequence number of ``_ring[0]``."""
        self._max_run = max_run_entries
        self._run = _Run()
        self._lock = threading.Lock()
        self.origin = Origin(0, ())
        self.complete = True
        """Whether every entry since the origin is kept."""

    def add(self, step: int, command: cmd.Command) -> None:
        """The session applied ``command`` at ``step``."""
        with self._lock:
            self._ring.append((step, command))
            self.count += 1
            if len(self._ring) >= 2 * self._capacity:
                del self._ring[: self._capacity]
                self._ring_first += self._capacity
            if self.complete:
                if self._run.n >= self._max_run:
                    self.complete = False
                    self._run.clear()
                else:
                    self._run.add(step, command)

    def rebase(self, step: int, settings: Iterable[cmd.Command]) -> None:
        """The session was reset at ``step`` from ``settings``: a new run starts here."""
        with self._lock:
            self.origin = Origin(step, tuple(settings))
            self._run.clear()
            self.complete = True

    def since(self, seq: int) -> tuple[list[JournalEntry], int, int]:
        """Entries from sequence number ``seq`` on: ``(entries, next_seq, missed)``."""
        with self._lock:
            start = max(seq, self._ring_first) - self._ring_first
            return self._ring[start:], self.count, max(0, self._ring_first - seq)

    def from_origin(self) -> tuple[Origin, list[JournalEntry]] | None:
        """The origin and every entry since (None: the run outgrew ``max_run_entries``)."""
        with self._lock:
            if not self.complete:
                return None
            return self.origin, self._run.entries()


def entries_by_step(entries: Sequence[JournalEntry]) -> dict[int, list[cmd.Command]]:
    """Entries grouped by their step, in order."""
    out: dict[int, list[cmd.Command]] = {}
    for step, command in entries:
        out.setdefault(step, []).append(command)
    return out
