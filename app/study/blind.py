"""The demo as a participant may see it: a blind session, and the demo panel's blinding.

While a study runs, nothing the browser receives may tell which controller runs. Two parts:

* :class:`BlindSession` stands in for the session the demo panel holds: its snapshots carry
  the blind label (``A``/``B``) as the controller, alpha = 0 (the object keeps one colour) and
  ``v_adm = v_d = 0``, its notices name controllers by their labels, and commands that would
  change the protocol (:data:`BLOCKED_COMMANDS`) are dropped.
* :class:`Blinding` hides and disables every element the demo panel declares as revealing
  (``ui.elements``, :class:`~cocarry.app.web.reveal.Reveals`), gives a controller dropdown
  the single option :data:`BLIND_OPTION` and switches revealing toggles off. It fails closed:
  a GUI element or scene node on the server that the panel did not declare is refused
  (:class:`UndeclaredElementError`), so a new element cannot show the controller unnoticed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np
import viser

from ..core import commands as cmd
from ..core.snapshot import SessionLike, Snapshot
from ..core.steplog import StepLog
from ..web.panel import DemoUI
from ..web.reveal import Element, Elements, Reveals
from .protocol import blind_text

__all__ = [
    "BLIND_OPTION",
    "BLOCKED_COMMANDS",
    "BlindSession",
    "Blinding",
    "UndeclaredElementError",
    "blind_snapshot",
    "undeclared_elements",
]

_LOG = logging.getLogger(__name__)

BLIND_OPTION = "(hidden during the study)"
"""The only option of a controller dropdown while a study is attached."""

BLOCKED_COMMANDS: tuple[type, ...] = (
    cmd.SetController,
    cmd.SetObject,
    cmd.SetDeformability,
    cmd.SetAdmittance,
    cmd.SetReference,
    cmd.SetTrackingGain,
    cmd.SetHumanArm,
    cmd.SetMocap,
    cmd.Reset,
    cmd.Tare,
)
"""Commands from the demo panel that a :class:`BlindSession` drops (the study sets these)."""


def blind_snapshot(snap: Snapshot, labels: Mapping[str, str]) -> Snapshot:
    """A snapshot that does not tell the controller: label, alpha 0, no v_adm/v_d, notices
    with labels instead of names."""
    zero = np.zeros(3)
    return dataclasses.replace(
        snap,
        controller=labels.get(snap.controller, "?"),
        alpha=0.0,
        v_adm=zero,
        v_d=zero.copy(),
        notices=tuple(blind_text(n, labels) for n in snap.notices),
    )


class BlindSession:
    """The session as the demo panel sees it during a study (see the module docstring).

    Args:
        session: The real session.
        labels: Returns the current ``{controller: label}`` mapping.
    """

    def __init__(self, session: SessionLike, labels: Callable[[], Mapping[str, str]]) -> None:
        self.inner = session
        self._labels = labels
        self.dropped = 0
        """Commands dropped so far."""
        self.control_dt_s: float = session.control_dt_s
        """The session's control period [s]."""
        self.log: StepLog = session.log
        """The session's step log, unblinded: for server-side readers (the study's own
        recording); the demo panel draws from :meth:`latest` only."""

    @property
    def model(self) -> Any:
        """The session's current model (for rendering)."""
        return self.inner.model

    def submit(self, command: cmd.Command) -> None:
        """Forward the hand target and pause; drop what would change the protocol."""
        if isinstance(command, BLOCKED_COMMANDS):
            self.dropped += 1
            return
        self.inner.submit(command)

    def latest(self) -> Snapshot:
        """The latest snapshot, blinded."""
        return blind_snapshot(self.inner.latest(), self._labels())


class UndeclaredElementError(RuntimeError):
    """The demo shows an element it did not declare; the study refuses to attach."""


def _gui_handles(gui: viser.GuiApi) -> list[Any]:
    """Every element ``gui`` holds: each container's children, modals, panels and commands.

    viser has no public API that lists a GuiApi's elements, so this reads its private
    registries (viser 1.1: ``_container_handle_from_uuid`` and its containers' ``_children``).
    """
    found: dict[int, Any] = {}
    for container in list(gui._container_handle_from_uuid.values()):
        for child in list(getattr(container, "_children", {}).values()):
            found[id(child)] = child
    for registry in ("_modal_handle_from_uuid", "_panel_handle_from_uuid"):
        for handle in list(getattr(gui, registry, {}).values()):
            found[id(handle)] = handle
    for handle in list(getattr(gui, "_command_handle_from_uuid", {}).values()):
        found[id(handle)] = handle
    return list(found.values())


def _scene_nodes(scene: viser.SceneApi) -> dict[str, Any]:
    """Every scene node the server holds, by name (viser 1.1's private node registry)."""
    return dict(scene._handle_from_node_name)


def _describe(handle: Any) -> str:
    for prop in ("label", "content", "text", "name"):
        value = getattr(handle, prop, None)
        if isinstance(value, str) and value:
            return f"{type(handle).__name__} {value[:60]!r}"
    return type(handle).__name__


def undeclared_elements(
    server: viser.ViserServer,
    elements: Elements,
    own: Iterable[Any] = (),
    own_scene_prefix: str = "/study",
) -> list[str]:
    """What the server shows that neither ``elements`` declares nor the study owns.

    Args:
        server: The demo's server.
        elements: The demo panel's declarations.
        own: The study panel's own GUI handles (by identity).
        own_scene_prefix: Scene nodes under this name belong to the study panel.

    Returns:
        One description per undeclared GUI element or scene node ('' list: all declared).
    """
    declared = {id(e.handle) for e in elements} | {id(h) for h in own}
    out = [_describe(h) for h in _gui_handles(server.gui) if id(h) not in declared]
    for name, node in _scene_nodes(server.scene).items():
        if id(node) not in declared and not (
            name == own_scene_prefix or name.startswith(own_scene_prefix + "/")
        ):
            out.append(f"scene node {name!r}")
    return out


@dataclasses.dataclass
class _Saved:
    element: Element
    visible: bool
    disabled: bool | None


class Blinding:
    """Hides what the demo panel declares as revealing; :meth:`undo` shows it again.

    Args:
        server: The demo's server.
        ui: The demo's panel (:class:`~cocarry.app.web.panel.DemoUI`): ``ui.elements`` and
            ``ui.session``, which is swapped for a :class:`BlindSession`.
        labels: Returns the current ``{controller: label}`` mapping.

    Raises:
        UndeclaredElementError: The server holds an element ``ui.elements`` does not declare.
    """

    def __init__(
        self, server: viser.ViserServer, ui: DemoUI, labels: Callable[[], Mapping[str, str]]
    ) -> None:
        self.ui = ui
        elements: Elements = ui.elements
        missing = undeclared_elements(server, elements)
        if missing:
            raise UndeclaredElementError(
                "the study cannot blind the demo: it shows elements that are not declared in "
                f"its panel's registry (web/reveal.py): {', '.join(missing)}"
            )
        self._saved: list[_Saved] = []
        self._options: list[tuple[viser.GuiDropdownHandle, tuple[str, ...]]] = []
        self.real_session: SessionLike = ui.session
        ui.session = BlindSession(self.real_session, labels)
        for element in elements.revealing():
            self._hide(element)

    def _hide(self, element: Element) -> None:
        """Hide and disable one element; a controller dropdown keeps one neutral option."""
        handle = element.handle
        disabled = getattr(handle, "disabled", None) if hasattr(handle, "disabled") else None
        self._saved.append(_Saved(element, bool(handle.visible), disabled))
        handle.visible = False
        if disabled is not None:
            with contextlib.suppress(AssertionError, AttributeError):  # button groups
                handle.disabled = True
        if isinstance(handle, viser.GuiDropdownHandle) and element.reveals is Reveals.CONTROLLER:
            self._options.append((handle, tuple(handle.options)))
            handle.options = (BLIND_OPTION,)  # its value follows: no controller name left
        if isinstance(handle, viser.GuiCheckboxHandle):
            handle.value = False  # a revealing toggle (the arrows) stays off while hidden

    def undo(self) -> None:
        """Restore the options, visibility and state of every hidden element and the session."""
        for dropdown, options in self._options:
            dropdown.options = options  # fires a SetController the blind session drops
        self._options.clear()
        for saved in reversed(self._saved):
            handle = saved.element.handle
            try:
                handle.visible = saved.visible
                if saved.disabled is not None:
                    handle.disabled = saved.disabled
            except Exception:  # a handle removed meanwhile
                _LOG.debug("could not restore %s", saved.element.name, exc_info=True)
        self._saved.clear()
        self.ui.session = self.real_session
