"""What each element of the demo's panel and scene reveals, declared where it is built.

A participant in the study must not learn which controller runs. Every GUI handle and scene
node that :class:`~cocarry.app.web.panel.DemoUI` creates goes through :meth:`Elements.add`
with a :class:`Reveals` tag (there is no default), and the study shows only the elements
tagged :attr:`Reveals.NOTHING`: blinding follows from the declarations, not from attribute
names, and an element built without a declaration is caught by the study's tests.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Iterator
from typing import Any, TypeVar

__all__ = ["Element", "Elements", "Reveals"]

H = TypeVar("H")


class Reveals(enum.Enum):
    """What a participant could infer from an element."""

    NOTHING = "nothing"
    """Safe to show in a study (the pause button, the hand gizmo, the world)."""
    CONTROLLER = "controller"
    """Names or selects the controller (its dropdown, notices that name it)."""
    CONTROL_STATE = "control_state"
    """Shows a quantity that differs by controller: alpha, v_adm, v_d, their plots and arrows."""
    TUNING = "tuning"
    """A control-law or object parameter (M, D, W_l, eps, K, arm, MoCap, deformability)."""
    PROTOCOL = "protocol"
    """Would change what the study fixes: object, reset, tare, speed."""


@dataclasses.dataclass(frozen=True)
class Element:
    """One declared element: a viser GUI handle or scene node and what it reveals."""

    name: str
    """Unique within its :class:`Elements` (for messages and tests, never for lookup)."""
    handle: Any
    reveals: Reveals


class Elements:
    """The registry of a panel's elements, in the order they were built."""

    def __init__(self) -> None:
        self._elements: dict[str, Element] = {}

    def add(self, name: str, handle: H, *, reveals: Reveals) -> H:
        """Declare ``handle`` and return it (``x = elements.add("x", gui.add_...(), ...)``)."""
        if not isinstance(reveals, Reveals):
            raise TypeError(f"reveals must be a Reveals member, got {reveals!r}")
        if name in self._elements:
            raise ValueError(f"element {name!r} is declared twice")
        self._elements[name] = Element(name, handle, reveals)
        return handle

    def discard(self, name: str) -> None:
        """Forget an element whose handle was removed (a rebuilt scene node re-adds itself)."""
        self._elements.pop(name, None)

    def __iter__(self) -> Iterator[Element]:
        return iter(tuple(self._elements.values()))

    def __len__(self) -> int:
        return len(self._elements)

    def revealing(self) -> tuple[Element, ...]:
        """Every element a participant must not see (``reveals`` other than NOTHING)."""
        return tuple(e for e in self if e.reveals is not Reveals.NOTHING)

    def safe(self) -> tuple[Element, ...]:
        """Every element declared :attr:`Reveals.NOTHING`."""
        return tuple(e for e in self if e.reveals is Reveals.NOTHING)

    def declares(self, handle: Any) -> bool:
        """Whether ``handle`` (by identity) is declared."""
        return any(e.handle is handle for e in self)
