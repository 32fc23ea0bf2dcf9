"""The panel's read-outs of the running session: the status line, live charts, render rate.

:func:`status_markdown` is the block above the controls (real-time factor, control and render
rates, safety state, t, alpha, ``|F_H|``), laid out so that it never wraps;
:func:`add_live_charts` adds the alpha and ``|F_H|`` charts (one series per world:
:func:`chart_series`) and :class:`ChartBuffers` keeps their last :data:`PLOT_WINDOW_S` of
simulated time; :class:`RenderStats` measures the render
thread.
"""

from __future__ import annotations

import collections
import dataclasses
import html
import math
from collections.abc import Sequence

import numpy as np
import viser
from viser import uplot

from ..core.snapshot import Snapshot
from .reveal import Elements, Reveals

__all__ = [
    "PLOT_WINDOW_S",
    "ChartBuffers",
    "RenderStats",
    "add_live_charts",
    "chart_series",
    "fixed_height_markdown",
    "status_markdown",
]

PLOT_WINDOW_S = 10.0
"""Time window of the live charts [s of simulated time]."""
_ALPHA = "\u03b1"


def _window() -> collections.deque[float]:
    return collections.deque(maxlen=300)


@dataclasses.dataclass
class RenderStats:
    """The render thread's last 300 frames: wall cost [s], CPU time [s] and end stamps [s]."""

    frames: int = 0
    costs_s: collections.deque[float] = dataclasses.field(default_factory=_window)
    stamps: collections.deque[float] = dataclasses.field(default_factory=_window)
    cpu_s: collections.deque[float] = dataclasses.field(default_factory=_window)

    def record(self, cost_s: float, cpu_s: float, end_s: float) -> None:
        """Count one frame that took ``cost_s`` wall and ``cpu_s`` CPU seconds."""
        self.frames += 1
        self.costs_s.append(cost_s)
        self.cpu_s.append(cpu_s)
        self.stamps.append(end_s)

    def summary(self) -> dict[str, float]:
        """``frames``, ``rate_hz``, ``cost_mean_ms``, ``cost_p95_ms`` and ``cpu_mean_ms``.

        ``cost_*_ms`` is wall time per frame (includes waiting for the session's lock, the
        GIL and the CPU); ``cpu_mean_ms`` is the render thread's own CPU time per frame.
        """
        cpu = np.asarray(self.cpu_s, dtype=float)
        costs = np.asarray(self.costs_s, dtype=float)
        stamps = np.asarray(self.stamps, dtype=float)
        rate = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 2 else 0.0
        return {
            "frames": float(self.frames),
            "rate_hz": float(rate),
            "cost_mean_ms": float(costs.mean() * 1e3) if costs.size else 0.0,
            "cost_p95_ms": float(np.percentile(costs, 95) * 1e3) if costs.size else 0.0,
            "cpu_mean_ms": float(cpu.mean() * 1e3) if cpu.size else 0.0,
        }


class ChartBuffers:
    """alpha and ``|F_H|`` [N] per simulated step, over the last :data:`PLOT_WINDOW_S`, for
    the leader and, in twin mode, the twin world (sampled with the leader's time)."""

    def __init__(self) -> None:
        self.t_s: collections.deque[float] = collections.deque()
        self.alpha: collections.deque[float] = collections.deque()
        self.force_n: collections.deque[float] = collections.deque()
        self.twin_alpha: collections.deque[float] = collections.deque()
        self.twin_force_n: collections.deque[float] = collections.deque()
        self.has_twin = False
        """Whether the buffered rows hold the twin's values (all of them or none)."""

    def add(self, snap: Snapshot, alpha: float, twin: Snapshot | None = None) -> None:
        """Append ``snap``'s values (and ``twin``'s); a reset (time going back) or a twin
        that comes or goes starts the window over, so every row holds the same series."""
        with_twin = twin is not None
        if (self.t_s and snap.t_s < self.t_s[-1]) or with_twin != self.has_twin:
            self.clear()
            self.has_twin = with_twin
        self.t_s.append(snap.t_s)
        self.alpha.append(alpha)
        self.force_n.append(_finite(snap.f_h_norm))
        if twin is not None:
            self.twin_alpha.append(_finite(twin.alpha))
            self.twin_force_n.append(_finite(twin.f_h_norm))
        while self.t_s and self.t_s[0] < snap.t_s - PLOT_WINDOW_S:
            for column in self._columns():
                if column:
                    column.popleft()

    def _columns(self) -> tuple[collections.deque[float], ...]:
        return (self.t_s, self.alpha, self.force_n, self.twin_alpha, self.twin_force_n)

    def clear(self) -> None:
        """Forget every value."""
        for column in self._columns():
            column.clear()

    def __len__(self) -> int:
        return len(self.t_s)

    def series(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(t [s], alpha, |F_H| [N])`` of the leader, each Shape (n,)."""
        t = np.asarray(self.t_s, dtype=float)
        alpha = np.asarray(self.alpha, dtype=float)
        return t, alpha, np.asarray(self.force_n, dtype=float)

    def chart_data(self) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        """The alpha chart's and the force chart's data: ``(t, leader)`` or, with a twin,
        ``(t, leader, twin)``, each array Shape (n,)."""
        t, alpha, force = self.series()
        if not self.has_twin:
            return (t, alpha), (t, force)
        twin_alpha = np.asarray(self.twin_alpha, dtype=float)
        twin_force = np.asarray(self.twin_force_n, dtype=float)
        return (t, alpha, twin_alpha), (t, force, twin_force)


def _finite(value: float) -> float:
    return float(value) if math.isfinite(value) else 0.0


_ALPHA_STROKES = ("#f58c14", "#1e78dc")
_FORCE_STROKES = ("#dc1e1e", "#6a3dc8")


def chart_series(
    labels: Sequence[str],
) -> tuple[tuple[uplot.Series, ...], tuple[uplot.Series, ...]]:
    """The alpha and force charts' series for one world or two (``labels``: each world's
    name, e.g. ``("aci, partial", "admittance, partial")``; one label: the plain charts)."""
    if len(labels) not in (1, 2):
        raise ValueError(f"the charts show one world or two, got {len(labels)} labels")
    time = uplot.Series(label="t [s]")
    if len(labels) == 1:
        return (
            (time, uplot.Series(label="alpha", stroke=_ALPHA_STROKES[0], width=2)),
            (time, uplot.Series(label="|F_H| [N]", stroke=_FORCE_STROKES[0], width=2)),
        )
    alpha = tuple(
        uplot.Series(label=f"alpha {label}", stroke=stroke, width=2, dash=dash)
        for label, stroke, dash in zip(labels, _ALPHA_STROKES, ((), (6.0, 4.0)), strict=True)
    )
    force = tuple(
        uplot.Series(label=f"|F_H| {label} [N]", stroke=stroke, width=2, dash=dash)
        for label, stroke, dash in zip(labels, _FORCE_STROKES, ((), (6.0, 4.0)), strict=True)
    )
    return (time, *alpha), (time, *force)


def add_live_charts(
    gui: viser.GuiApi, elements: Elements
) -> tuple[viser.GuiUplotHandle, viser.GuiUplotHandle]:
    """The alpha and ``|F_H|`` [N] charts, empty, declared as control state; returns both
    (:func:`chart_series` gives their series for one world or two)."""
    empty = (np.zeros(0), np.zeros(0))
    alpha_series, force_series = chart_series(("",))
    alpha_plot = gui.add_uplot(
        data=empty,
        series=alpha_series,
        scales={"x": uplot.Scale(time=False), "y": uplot.Scale(range=(0.0, 1.0))},
        title="alpha (0 rigid … 1 deformable)",
        aspect=2.2,
    )
    force_plot = gui.add_uplot(
        data=empty,
        series=force_series,
        scales={"x": uplot.Scale(time=False), "y": uplot.Scale(auto=True)},
        title="|F_H| [N]",
        aspect=2.2,
    )
    state = Reveals.CONTROL_STATE
    return (
        elements.add("alpha_plot", alpha_plot, reveals=state),
        elements.add("force_plot", force_plot, reveals=state),
    )


def status_markdown(snap: Snapshot, render_rate_hz: float, requested_speed: float) -> str:
    """The status block for ``snap``; the RTF is flagged below 90 % of ``requested_speed``."""
    safety = snap.safety_state
    if safety != "ok" and snap.safety_reason:
        safety = f"⚠ **{safety}**: {snap.safety_reason}"
    elif safety != "ok":
        safety = f"⚠ **{safety}**"
    rtf_text = f"{snap.rtf:.2f}"
    if snap.rtf and snap.rtf < 0.9 * requested_speed:
        rtf_text = f"⚠ {rtf_text} (slower than requested)"
    lines = [
        f"**RTF** {rtf_text} · **control** {snap.control_rate_hz:.0f} Hz · "
        f"**render** {render_rate_hz:.0f} Hz",
        f"**safety** {safety}" + (" · **PAUSED**" if snap.paused else ""),
        f"t = {snap.t_s:.1f} s · {_ALPHA} = {snap.alpha:.2f} · |F_H| = {snap.f_h_norm:.1f} N",
    ]
    auto = int(getattr(snap, "auto_resets", 0))
    if auto:  # divergences and failed steps the session recovered from by itself
        lines[1] += f" · ⚠ **auto-resets** {auto}"
    return fixed_height_markdown(lines)


def fixed_height_markdown(lines: Sequence[str]) -> str:
    """Markdown of ``lines`` that never wraps: one row per line, whatever their lengths.

    The status block sits above the panel's controls and changes four times a second; if a
    line wrapped (e.g. when the RTF warning comes and goes), every control below it would jump
    by a row under the user's pointer (and under playwright's clicks, which then hit the row
    around the dropdown instead). Too long a line is clipped; the full text is the tooltip.
    """
    tooltip = html.escape(" | ".join(line.replace("**", "") for line in lines), quote=True)
    body = "  \n".join(lines)
    return (
        f'<div title="{tooltip}" style="white-space: nowrap; overflow: hidden">\n\n{body}\n\n</div>'
    )
