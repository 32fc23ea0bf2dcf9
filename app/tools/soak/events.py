"""The soak's random events: switches, parameters (a share invalid), reset, tare, pause, speed."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .report import SoakReport

__all__ = ["KINDS", "Events"]

KINDS = (
    "object", "object", "controller", "deformability", "admittance", "reference",
    "tracking", "human", "mocap", "reset", "tare", "pause", "burst", "speed",
)  # fmt: skip
"""The kinds of event, drawn uniformly (an object switch twice as often)."""


class Events:
    """Fires one random event at a time through the demo's GUI.

    After an invalid value the next valid one follows, as from a user who reads the notice.

    Args:
        session: The demo's session (read only: is it paused?).
        ui: The demo's :class:`~cocarry.app.web.panel.DemoUI` (its GUI handles).
        rng: The soak's random generator.
        report: Counts events and invalid ones.
        invalid_fraction: Fraction of parameter events with an invalid value [-].
        set_gui: Sets a GUI handle's value (through a client, or on the server).
    """

    def __init__(
        self,
        session: Any,
        ui: Any,
        rng: np.random.Generator,
        report: SoakReport,
        invalid_fraction: float,
        set_gui: Callable[[Any, Any], None],
    ) -> None:
        self.session = session
        self.ui = ui
        self.rng = rng
        self.report = report
        self.invalid_fraction = invalid_fraction
        self.set_gui = set_gui
        self._fire: dict[str, Callable[[bool], None]] = {
            "object": self._object,
            "controller": self._controller,
            "deformability": self._deformability,
            "admittance": self._admittance,
            "reference": self._reference,
            "tracking": self._tracking,
            "human": self._human,
            "mocap": self._mocap,
            "reset": lambda _bad: self.set_gui(self.ui.reset_button, True),
            "tare": lambda _bad: self.set_gui(self.ui.tare_button, True),
            "pause": lambda _bad: self.set_gui(self.ui.pause_button, True),
            "burst": self._burst,
            "speed": self._speed,
        }

    def fire(self) -> None:
        """One random event (a paused session is resumed first: a paused soak tests nothing)."""
        bad = self.rng.random() < self.invalid_fraction
        kind = KINDS[int(self.rng.integers(len(KINDS)))]
        if self.session.latest().paused:
            kind = "pause"
        self.report.events += 1
        self._fire[kind](bad)

    def _pick(self, bad: bool, valid: Callable[[], float], invalid: tuple[float, ...]) -> float:
        """A value from ``valid()``, or one of ``invalid`` when the event is a bad one."""
        if bad:
            self.report.invalid_events += 1
            return float(invalid[int(self.rng.integers(len(invalid)))])
        return float(valid())

    def _object(self, bad: bool) -> None:
        names = ("rigid", "partial", "rope", "banana") if bad else ("rigid", "partial", "rope")
        name = names[int(self.rng.integers(len(names)))]
        if name == "banana":
            self.report.invalid_events += 1
        self.set_gui(self.ui.object_dropdown, name)

    def _controller(self, bad: bool) -> None:
        name = ("aci", "admittance")[int(self.rng.integers(2))]
        self.set_gui(self.ui.controller_dropdown, name if not bad else "pid")
        self.report.invalid_events += int(bad)

    def _deformability(self, bad: bool) -> None:
        value = self._pick(bad, self.rng.random, (1.5, -0.2, math.nan))
        self.set_gui(self.ui.deformability_slider, value)

    def _admittance(self, bad: bool) -> None:
        rng, ui = self.rng, self.ui
        mass = self._pick(bad, lambda: rng.uniform(0.5, 30.0), (0.0, -6.0, math.nan))
        self.set_gui(ui.mass_slider, mass)
        self.set_gui(ui.damping_slider, float(rng.uniform(5.0, 150.0)))
        if bad:
            self.set_gui(ui.mass_slider, 6.0)

    def _reference(self, bad: bool) -> None:
        rng, ui = self.rng, self.ui
        window = self._pick(bad, lambda: rng.uniform(0.05, 2.0), (0.0, 1e-9, -1.0))
        self.set_gui(ui.window_slider, window)
        self.set_gui(ui.eps_number, float(10 ** rng.uniform(-6, -2)))
        if bad:
            self.set_gui(ui.window_slider, 0.25)

    def _tracking(self, bad: bool) -> None:
        rng, ui = self.rng, self.ui
        gain = self._pick(bad, lambda: rng.uniform(0.1, 5.0), (0.0, 1e6, math.inf))
        self.set_gui(ui.k_trans_slider, gain)
        if bad:
            self.set_gui(ui.k_trans_slider, 1.0)

    def _human(self, bad: bool) -> None:
        rng, ui = self.rng, self.ui
        k = self._pick(bad, lambda: rng.uniform(50.0, 3000.0), (0.0, -500.0, math.nan))
        self.set_gui(ui.arm_stiffness_slider, k)
        if bad:
            self.set_gui(ui.arm_stiffness_slider, 500.0)

    def _mocap(self, bad: bool) -> None:
        rng, ui = self.rng, self.ui
        rate = self._pick(bad, lambda: rng.uniform(10.0, 500.0), (0.0, 1e9))
        self.set_gui(ui.mocap_slider, rate)
        if bad:
            self.set_gui(ui.mocap_slider, 60.0)

    def _burst(self, _bad: bool) -> None:
        """Ten switches within a second."""
        ui = self.ui
        for k in range(10):
            if k % 2:
                self.set_gui(ui.controller_dropdown, ("aci", "admittance")[k % 4 // 2])
            else:
                self.set_gui(ui.object_dropdown, ("rigid", "partial", "rope")[k % 3])
            time.sleep(0.1)

    def _speed(self, _bad: bool) -> None:
        from ...web.panel import SPEED_OPTIONS

        labels = [k for k, v in SPEED_OPTIONS.items() if v >= 0.5]
        self.set_gui(self.ui.speed_dropdown, labels[int(self.rng.integers(len(labels)))])
