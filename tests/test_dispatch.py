"""The command table: every command type has exactly one handler, typed for it; dispatch is
by type; handlers validate and report through the session's notices."""

from __future__ import annotations

import dataclasses
import typing
from typing import Any

import numpy as np
import pytest

from cocarry.app.core import commands as cmd
from cocarry.app.core.dispatch import HANDLERS, apply_command

COMMAND_TYPES = typing.get_args(cmd.Command)


def test_every_command_type_has_a_handler_and_every_handler_a_command() -> None:
    assert set(HANDLERS) == set(COMMAND_TYPES)
    assert len(COMMAND_TYPES) == len(HANDLERS) == 13


def test_every_command_class_in_the_module_is_a_command() -> None:
    """A new command dataclass that is not in the ``Command`` union would have no handler."""
    classes = {
        v
        for v in vars(cmd).values()
        if isinstance(v, type) and dataclasses.is_dataclass(v) and v.__module__ == cmd.__name__
    }
    assert classes == set(COMMAND_TYPES)
    assert {t.__name__ for t in COMMAND_TYPES} == set(cmd.__all__) - {"Command"}


@pytest.mark.parametrize("command_type", COMMAND_TYPES, ids=lambda t: t.__name__)
def test_each_handler_takes_its_own_command_type(command_type: type) -> None:
    hints = typing.get_type_hints(HANDLERS[command_type])
    assert hints["c"] is command_type


class _Target:
    """A stand-in session for the handlers that need no world."""

    control_dt_s = 0.002

    def __init__(self) -> None:
        self._paused = False
        self.calls: list[tuple[Any, ...]] = []

    def notice(self, text: str) -> None:
        self.calls.append(("notice", text))

    def reset(self, count: bool = True) -> None:
        self.calls.append(("reset", count))

    def _changed(self, label: str, old: Any, new: Any, unit: str) -> None:
        self.calls.append(("changed", label, old, new, unit))

    def _set_target(self, p: np.ndarray) -> None:
        self.calls.append(("target", p.tolist()))

    def _begin_retare(self) -> None:
        self.calls.append(("retare",))


def _apply(target: _Target, command: Any) -> None:
    apply_command(target, command)  # type: ignore[arg-type]  # a partial stand-in


def test_commands_reach_their_handlers() -> None:
    t = _Target()
    _apply(t, cmd.SetHandTarget.of([1, 2, 3]))
    _apply(t, cmd.SetPaused(True))
    _apply(t, cmd.NoteChange("simulation: speed", 1.0, 0.5, "\u00d7"))
    _apply(t, cmd.Tare())
    _apply(t, cmd.Reset())
    assert t._paused is True
    assert t.calls == [
        ("target", [1.0, 2.0, 3.0]),
        ("changed", "simulation: speed", 1.0, 0.5, "\u00d7"),
        ("retare",),
        ("reset", True),
        ("notice", "reset"),
    ]


def test_bad_values_and_unknown_commands_raise_for_the_rejected_notice() -> None:
    t = _Target()
    with pytest.raises(TypeError, match="paused must be True or False"):
        _apply(t, cmd.SetPaused(1))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="label must be a non-empty string"):
        _apply(t, cmd.NoteChange(" ", 1.0, 2.0))
    with pytest.raises(TypeError, match="unknown command"):
        _apply(t, object())

    @dataclasses.dataclass(frozen=True)
    class Subclass(cmd.Tare):
        pass

    with pytest.raises(TypeError, match="unknown command"):  # looked up by exact type
        _apply(t, Subclass())
    assert t.calls == [] and t._paused is False
