"""The demo panel's *Twin world* folder: twin mode on and off at runtime, the twin's own
controls, its ghost and the live scoreboard.

:class:`TwinPanel` drives a :class:`~cocarry.app.core.twin.TwinPair` (the pair the demo's
runner steps): its toggle builds the twin (``TwinSpec.build``, which settles and tares a new
world: about a second) in a worker thread, so neither the event loop nor the command lane
waits, then attaches it; off detaches it. *Differs in* chooses the twin's one difference (the
other controller, a controller, an object preset or a deformability); choosing another while
on builds a new twin. *Twin object*, *Twin deformability* and *Twin controller* drive the
twin (the demo's own controls keep driving the leader). Every command goes through the
server's :class:`~cocarry.app.web.ordered.CommandLane`, in the clients' order.

Every element is declared :attr:`~cocarry.app.web.reveal.Reveals.CONTROLLER` (the twin's
label names a controller or an object). While a study holds the panel (its blind session
stands in for the leader) twin mode is refused and nothing here is updated, so nothing that
names a controller reaches the browser.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
from collections.abc import Callable
from functools import partial
from typing import Any

import viser

from ...controllers.aci import CONTROLLER_NAMES
from ...scenes.objects import PRESET_NAMES
from ..core import commands as cmd
from ..core.params import SessionParams
from ..core.session import Session
from ..core.snapshot import Snapshot
from ..core.twin import TwinPair, TwinSpec
from ..paper.live_score import LiveScore
from .ghost import PLACEMENTS, Ghost
from .ordered import CommandLane
from .reveal import Elements, Reveals
from .scoreboard import ScoreWindow

__all__ = ["DIFFERS_OPTIONS", "OTHER_CONTROLLER", "TwinPanel", "spec_option", "world_labels"]

_LOG = logging.getLogger(__name__)

OTHER_CONTROLLER = "other controller"
"""The *Differs in* option of the default twin (ACI <-> admittance)."""
DIFFERS_OPTIONS: tuple[str, ...] = (
    OTHER_CONTROLLER,
    *CONTROLLER_NAMES,
    *PRESET_NAMES,
    *(f"d = {d:.2f}" for d in (0.0, 0.25, 0.5, 0.75, 1.0)),
)
"""What the twin may differ in, as the panel offers it (``d = x``: a deformability)."""
_SCORE_PERIOD_S = 0.5
"""Wall time between two scoreboard updates [s]."""


def spec_option(spec: TwinSpec | None) -> str:
    """The *Differs in* option that stands for ``spec`` (None: the other controller)."""
    return OTHER_CONTROLLER if spec is None else spec.label


def _option_text(option: str) -> str | None:
    """``TwinSpec.parse``'s text for a *Differs in* option."""
    if option == OTHER_CONTROLLER:
        return None
    return option.removeprefix("d = ")


def world_labels(leader: Snapshot, twin: Snapshot | None) -> tuple[str, ...]:
    """Each world's name for the charts: ``("aci/partial",)`` or, with a twin,
    ``("aci/partial", "twin admittance/partial")`` (with ``d=`` where the deformabilities
    differ)."""

    def name(snap: Snapshot, other: Snapshot | None) -> str:
        text = f"{snap.controller}/{snap.object_name}"
        if other is not None and abs(snap.deformability - other.deformability) > 1e-3:
            text += f" d={snap.deformability:.2f}"
        return text

    if twin is None:
        return (name(leader, None),)
    return name(leader, twin), f"twin {name(twin, leader)}"


def leader_params_now(leader: Session) -> SessionParams:
    """The leader's parameters with the object and controller it runs now (a twin built from
    them differs from the leader as it is, not as it started)."""
    snap = leader.latest()
    params = leader.params
    if snap.object_name in PRESET_NAMES:
        params = dataclasses.replace(params, object=snap.object_name)
    if snap.controller in CONTROLLER_NAMES:
        params = dataclasses.replace(params, controller=snap.controller)
    return params


class TwinPanel:
    """The *Twin world* folder of the demo panel, bound to ``pair``.

    Args:
        server: The demo's server.
        elements: The panel's registry.
        add_folder: The panel's folder factory ``add_folder(label, reveals, **kwargs)``.
        guard: The panel's callback wrapper (message order, not for its own updates).
        set_programmatically: Sets a handle's value without running the panel's callback.
        pair: The pair the runner steps.
        spec: The twin attached at start (its option is shown, the toggle on), or None.
        blinded: Whether a study holds the panel now (twin mode refused, nothing shown).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        elements: Elements,
        add_folder: Callable[..., viser.GuiFolderHandle],
        guard: Callable[[Callable[[Any], None]], Callable[[Any], Any]],
        set_programmatically: Callable[[Any, Any], None],
        pair: TwinPair,
        spec: TwinSpec | None,
        blinded: Callable[[], bool],
    ) -> None:
        self.server = server
        self.pair = pair
        self._blinded = blinded
        self._set_programmatically = set_programmatically
        self._lane = CommandLane.of(server)
        self._lock = threading.Lock()
        self._generation = 0  # bumped by every build and every off: a stale build is dropped
        self.building = False
        self.build_error = ""
        self.builds = 0
        """Twins built and attached by the panel."""
        self.ghost = Ghost(server.scene, elements)
        self._scores = (ScoreWindow(), ScoreWindow())
        self._last_score_wall = -math.inf
        self._shown: tuple[Any, ...] | None = None
        self._listeners: list[Callable[[Session | None, str], None]] = []
        self._told_version = -1  # the pair version the listeners were last told about
        self._build_folder(elements, add_folder, guard, spec)

    # ------------------------------------------------------------------ the folder
    def _build_folder(
        self,
        elements: Elements,
        add_folder: Callable[..., viser.GuiFolderHandle],
        guard: Callable[[Callable[[Any], None]], Callable[[Any], Any]],
        spec: TwinSpec | None,
    ) -> None:
        gui, hidden = self.server.gui, Reveals.CONTROLLER

        def add(name: str, handle: Any) -> Any:
            return elements.add(f"twin/{name}", handle, reveals=hidden)

        option = spec_option(spec)
        options = DIFFERS_OPTIONS if option in DIFFERS_OPTIONS else (*DIFFERS_OPTIONS, option)
        with add_folder("Twin world", hidden, expand_by_default=spec is not None):
            self.toggle = add(
                "toggle",
                gui.add_checkbox(
                    "Twin world",
                    spec is not None,
                    hint="a second world on the same hand target, drawn as a ghost",
                ),
            )
            self.differs_dropdown = add(
                "differs_dropdown", gui.add_dropdown("Differs in", options, initial_value=option)
            )
            self.placement_dropdown = add(
                "placement_dropdown",
                gui.add_dropdown("Ghost", PLACEMENTS, initial_value=PLACEMENTS[0]),
            )
            self.scoreboard = add("scoreboard", gui.add_markdown(self._board_text([])))
            self.object_dropdown = add(
                "object_dropdown",
                gui.add_dropdown("Twin object", PRESET_NAMES, initial_value="partial"),
            )
            self.deformability_slider = add(
                "deformability_slider",
                gui.add_slider("Twin deformability", 0.0, 1.0, 0.01, 0.5),
            )
            self.controller_dropdown = add(
                "controller_dropdown",
                gui.add_dropdown("Twin controller", CONTROLLER_NAMES, initial_value="aci"),
            )
        self._enable_twin_controls(False)
        self.toggle.on_update(guard(self._on_toggle))
        self.differs_dropdown.on_update(guard(self._on_differs))
        self.object_dropdown.on_update(
            guard(lambda _e: self.send(cmd.SetObject(str(self.object_dropdown.value))))
        )
        self.deformability_slider.on_update(
            guard(
                lambda _e: self.send(cmd.SetDeformability(float(self.deformability_slider.value)))
            )
        )
        self.controller_dropdown.on_update(
            guard(lambda _e: self.send(cmd.SetController(str(self.controller_dropdown.value))))
        )

    def _enable_twin_controls(self, on: bool) -> None:
        for handle in (self.object_dropdown, self.deformability_slider, self.controller_dropdown):
            if handle.disabled == on:
                handle.disabled = not on

    # ------------------------------------------------------------------ commands
    def send(self, command: cmd.Command) -> None:
        """Submit ``command`` to the twin attached when its turn comes in the lane (dropped
        when there is none)."""
        self._lane.run(partial(self._submit_twin, command))

    def _submit_twin(self, command: cmd.Command) -> None:
        twin = self.pair.twin
        if twin is not None and not self._blinded():
            twin.submit(command)

    def reset(self) -> None:
        """The panel's Reset: the twin too."""
        self.send(cmd.Reset())

    def _on_toggle(self, _event: Any) -> None:
        self._lane.run(partial(self._switch, bool(self.toggle.value), self.differs_value()))

    def _on_differs(self, _event: Any) -> None:
        option = self.differs_value()
        self._lane.run(partial(self._switch, bool(self.toggle.value), option))

    def differs_value(self) -> str:
        """The *Differs in* option chosen now."""
        return str(self.differs_dropdown.value)

    def _switch(self, on: bool, option: str) -> None:
        """Twin mode on (a new twin differing in ``option``) or off (in the lane's order)."""
        if not on:
            with self._lock:
                self._generation += 1
                self.building = False
            self.pair.detach()
            return
        if self._blinded():
            self.build_error = "twin mode is off while a study runs"
            self._set_programmatically(self.toggle, False)
            return
        leader = self.pair.leader
        params = leader_params_now(leader)
        try:
            spec = TwinSpec.parse(_option_text(option), params)
        except ValueError as error:
            self.build_error = str(error)
            return
        with self._lock:
            self._generation += 1
            generation = self._generation
            self.building, self.build_error = True, ""
        threading.Thread(
            target=self._build,
            args=(spec, params, leader.latest().deformability, generation),
            name="cocarry-twin-build",
            daemon=True,
        ).start()

    def _build(self, spec: TwinSpec, params: SessionParams, d_leader: float, gen: int) -> None:
        """Build the twin (worker thread) and attach it, unless switched off or rebuilt
        meanwhile. Differing in its controller, it gets the leader's deformability too."""
        try:
            twin = spec.build(params)
            same_object = spec.kind == "controller"
            if same_object and abs(twin.latest().deformability - d_leader) > 1e-6:
                twin.submit(cmd.SetDeformability(float(d_leader)))
        except Exception as error:  # a bad setting or a world that failed to settle
            _LOG.exception("building the twin failed")
            with self._lock:
                if gen == self._generation:
                    self.building, self.build_error = False, f"{type(error).__name__}: {error}"
            return
        with self._lock:
            if gen != self._generation:
                return
            self.pair.attach(twin, spec)
            self.building = False
            self.builds += 1

    def on_twin_change(self, listener: Callable[[Session | None, str], None]) -> None:
        """Call ``listener(twin or None, spec label)`` from the render thread at the next frame
        and whenever the pair attaches or detaches a twin (e.g. ``Telemetry.set_twin``)."""
        self._listeners.append(listener)
        self._told_version = -1

    def _tell_listeners(self) -> None:
        version = self.pair.version
        if version == self._told_version or not self._listeners:
            return
        self._told_version = version
        twin, spec = self.pair.twin, self.pair.spec
        label = "twin" if spec is None else spec.label
        for listener in self._listeners:
            try:
                listener(None if self._blinded() else twin, label)
            except Exception:  # a listener's failure must not stop the frame
                _LOG.exception("twin change listener failed")

    # ------------------------------------------------------------------ each frame
    def render(self) -> Snapshot | None:
        """Pose the ghost from the twin's latest snapshot (in the panel's atomic frame);
        returns that snapshot, None without a twin (or while a study holds the panel)."""
        self._tell_listeners()
        twin = None if self._blinded() else self.pair.twin
        snap = None if twin is None else twin.latest()
        label = "twin" if snap is None else f"twin: {snap.controller}, {snap.object_name}"
        offset = self.placement_dropdown.value == PLACEMENTS[0]
        self.ghost.sync(twin, self.pair.version, snap, offset, label)
        return snap

    def after_frame(self, leader: Snapshot, twin: Snapshot | None, now: float) -> None:
        """Show the twin's state in its controls and, every 0.5 s, the scoreboard."""
        if self._blinded():  # a study: the scoreboard names no controller
            blank = self._board_text([])
            if self.scoreboard.content != blank:
                self.scoreboard.content = blank
            return
        self._sync_controls(twin)
        if now - self._last_score_wall < _SCORE_PERIOD_S:
            return
        self._last_score_wall = now
        labels = world_labels(leader, twin)
        rows = [(labels[0], self._scores[0].update(self.pair.leader.log))]
        twin_session = self.pair.twin
        if twin is not None and twin_session is not None:
            rows.append((labels[1], self._scores[1].update(twin_session.log)))
        text = self._board_text(rows)
        if self.scoreboard.content != text:
            self.scoreboard.content = text

    def _board_text(self, rows: list[tuple[str, LiveScore]]) -> str:
        """The scoreboard: a line on the twin's state (building, an error, faults) if any,
        then a table with one row per world."""
        state = ""
        if self.building:
            state = "building the twin…"
        elif self.build_error:
            state = f"⚠ {self.build_error}"
        elif self.pair.twin_errors:
            state = f"⚠ twin faults: {self.pair.twin_errors} (each reset in the twin)"
        table = [
            "| last 10 s | \\|F_H\\| [N] | lag [m] | D_AM [m] |",
            "|:--|--:|--:|--:|",
            *(f"| {label} | {' | '.join(score.cells())} |" for label, score in rows),
        ]
        return (f"{state}\n\n" if state else "") + "\n".join(table)

    def _sync_controls(self, twin: Snapshot | None) -> None:
        """Edge-triggered: the twin's object, deformability and controller in its controls."""
        shown = None if twin is None else (twin.object_name, twin.deformability, twin.controller)
        if shown == self._shown:
            return
        self._shown = shown
        self._enable_twin_controls(twin is not None)
        if twin is None:
            return
        if twin.object_name in PRESET_NAMES and self.object_dropdown.value != twin.object_name:
            self._set_programmatically(self.object_dropdown, twin.object_name)
        d = twin.deformability
        if 0.0 <= d <= 1.0 and abs(float(self.deformability_slider.value) - d) > 1e-6:
            self._set_programmatically(self.deformability_slider, float(d))
        controller = twin.controller
        if controller in CONTROLLER_NAMES and self.controller_dropdown.value != controller:
            self._set_programmatically(self.controller_dropdown, controller)

    def close(self) -> None:
        """Stop building (a build in flight is dropped) and remove the ghost."""
        with self._lock:
            self._generation += 1
            self.building = False
        self.ghost.remove()
