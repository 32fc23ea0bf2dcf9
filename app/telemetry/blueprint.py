"""The rerun entity tree of a cocarry session and the default viewer layout shipped with it.

Entity paths mirror the viser scene (``/mj``, ``/track``, ``/arrows``) and scalar entities end
in the paper's symbols, so a user finds a signal by its notation (each constant below says
what its entity holds, with units). Each vector is one multi-series entity (one rerun chunk
per send, the dominating cost); the blueprint's per-axis plots overlay one series of each
velocity (``SeriesLines.visible_series`` overrides). The 3D entities are in the world frame.

Timelines: ``sim_time`` (duration: simulated time since the session started,
``step * control_dt_s``, monotonic across resets) and ``step`` (sequence: control step).

Twin mode (:mod:`.twin`): a second world's tree is the same under :data:`TWIN_ROOT`
(``/twin/aci/alpha``, ``/twin/mj/robot``, ...) on the session's steps; the alpha and ``F_H``
plots overlay both worlds, a tab shows the twin's 3D scene. Without a twin they show the
session alone. The command journal (replay) is under ``/session`` (:mod:`.journal_file`).
"""

from __future__ import annotations

from typing import Any

import rerun.blueprint as rrb
from rerun.archetypes import SeriesLines
from rerun.encodings import EntityPathLike

__all__ = [
    "ALPHA",
    "ARROWS",
    "AXES",
    "BASE",
    "EVENTS",
    "F_ARM",
    "F_H",
    "F_H_ARROW",
    "MJ",
    "OBJECT",
    "QDOT",
    "RTF",
    "STATUS",
    "STEP_TIMELINE",
    "TIME_TIMELINE",
    "TRACK",
    "TWIN_ROOT",
    "VELOCITIES",
    "VELOCITY_ARROWS",
    "VELOCITY_RGB",
    "X_D",
    "X_D_POINT",
    "X_EE",
    "default_blueprint",
    "velocity_entity",
]

TIME_TIMELINE = "sim_time"
"""Duration timeline: simulated time since the session started [s] (monotonic)."""
STEP_TIMELINE = "step"
"""Sequence timeline: control step."""

ALPHA = "/aci/alpha"
"""Adaptive index alpha (eq. 5), in [0, 1]."""
F_H = "/aci/f_h"
"""Human force ``F_H`` [N]: series x, y, z and the norm."""
X_D = "/aci/x_d"
"""Desired end-effector position ``x_d`` [m]: series x, y, z."""
VELOCITIES = ("v_h", "v_adm", "v_d")
"""The three velocities of the ACI (eq. 6: ``v_d = v_adm + alpha v_h``), each an entity
``/aci/<name>`` (:func:`velocity_entity`) with series x, y, z [m/s]."""
AXES = ("x", "y", "z")
X_EE = "/robot/x_ee"
"""Actual end-effector position [m]: series x, y, z."""
BASE = "/robot/base"
"""Base pose x [m], y [m], yaw [rad] and the commanded planar speed [m/s]."""
QDOT = "/robot/qdot"
"""The 9 commanded joint velocities after safety, by joint name [m/s, rad/s]."""
STATUS = "/robot/status"
"""QP ok (0/1); safety (0 ok, 1 clamped, 2 protective stop, 3 QP failed)."""
F_ARM = "/human/f_arm"
"""The force the human's arm applies to the hand [N]: series x, y, z."""
RTF = "/loop/rtf"
"""Real-time factor of the control loop (0 headless)."""
EVENTS = "/events"
"""Text log: object/controller/parameter switches, reset, tare, protective stops."""
MJ = "/mj"
"""The MuJoCo scene: ``/mj/robot`` (Boxes3D, Cylinders3D, Capsules3D) and ``/mj/human``
(Boxes3D, Capsules3D, Ellipsoids3D: hand and target ghost), every visible link geom, sizes
and colours static, poses per frame."""
OBJECT = "/mj/object"
"""The carried object's capsules, per frame: it deforms, its colour follows alpha and its
segment count changes with the preset."""
X_D_POINT = "/mj/x_d"
"""Desired end-effector position, as a point."""
ARROWS = "/arrows"
F_H_ARROW = "/arrows/f_h"
"""``F_H`` at the end-effector, 0.02 m/N."""
VELOCITY_ARROWS = "/arrows/velocities"
"""``v_h`` at the hand, ``v_adm`` and ``v_d`` at the end-effector, 1 m per m/s, the plots'
colours."""
TRACK = "/track"
"""The paper's path: ``/track/path`` (as the hand traces it) and ``/track/centreline`` (its
square on the floor)."""


TWIN_ROOT = "/twin"
"""Root of the twin world's tree (twin mode): the session's paths below it, e.g.
``/twin/aci/alpha``, ``/twin/mj/robot``; the session's own root is ``/``."""


VELOCITY_RGB = {"v_h": (30, 160, 60), "v_adm": (160, 90, 230), "v_d": (235, 190, 40)}
"""Colours of the velocities, in the per-axis plots and the 3D arrows alike."""


def velocity_entity(name: str) -> str:
    """Entity of a velocity (series x, y, z), e.g. ``/aci/v_h``."""
    if name not in VELOCITIES:
        raise ValueError(f"unknown velocity {name!r}; valid: {', '.join(VELOCITIES)}")
    return f"/aci/{name}"


def _axis_plot(axis: str, time_ranges: list[rrb.VisibleTimeRange]) -> rrb.TimeSeriesView:
    """``v_h``, ``v_adm`` and ``v_d`` along one axis: one series of each entity shown."""
    k = AXES.index(axis)
    visible = [i == k for i in range(len(AXES))]
    overrides: dict[EntityPathLike, Any] = {
        velocity_entity(v): SeriesLines(
            names=[f"{v} {a}" for a in AXES],  # distinct names: the legend keys on them
            colors=[VELOCITY_RGB[v]] * len(AXES),
            visible_series=visible,
        ).visualizer()
        for v in VELOCITIES
    }
    return rrb.TimeSeriesView(
        name=f"v {axis} [m/s]",
        origin="/aci",
        contents=[velocity_entity(v) for v in VELOCITIES],
        overrides=overrides,
        time_ranges=time_ranges,
    )


def _norm_only() -> Any:
    """Of a force entity's series (x, y, z, norm), show only the norm."""
    return SeriesLines(visible_series=[False, False, False, True]).visualizer()


def _window(seconds: float) -> list[rrb.VisibleTimeRange]:
    """A sliding window of ``seconds`` ending at the time cursor (both timelines)."""
    steps = round(seconds / 0.002)
    return [
        rrb.VisibleTimeRange(
            TIME_TIMELINE,
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-seconds),
            end=rrb.TimeRangeBoundary.cursor_relative(),
        ),
        rrb.VisibleTimeRange(
            STEP_TIMELINE,
            start=rrb.TimeRangeBoundary.cursor_relative(seq=-steps),
            end=rrb.TimeRangeBoundary.cursor_relative(),
        ),
    ]


def default_blueprint(window_s: float = 20.0) -> rrb.Blueprint:
    """The layout shipped with the app.

    Left: the 3D scene above the event log. Right: alpha, ``F_H``, one plot per axis with
    ``v_h``, ``v_adm`` and ``v_d`` overlaid, and tabs with the tracking (``x_d`` vs the
    end-effector), the base, the joint velocities, the loop status, the arm force and the
    twin's 3D scene. The alpha plot holds both worlds' alpha, the ``F_H`` plot the twin's
    ``|F_H|`` too (twin mode; without a twin: the session's alone).

    Args:
        window_s: Width of the plots' sliding time window, ending at the cursor [s], > 0.
    """
    if not window_s > 0:
        raise ValueError(f"window_s must be > 0 s, got {window_s}")
    win = _window(window_s)
    velocity_plots = [_axis_plot(axis, win) for axis in AXES]
    details = rrb.Tabs(
        rrb.TimeSeriesView(name="x_d vs EE [m]", origin="/", contents=[X_D, X_EE], time_ranges=win),
        rrb.TimeSeriesView(name="base", origin=BASE, time_ranges=win),
        rrb.TimeSeriesView(name="joint velocities", origin=QDOT, time_ranges=win),
        rrb.TimeSeriesView(
            name="QP / safety / RTF", origin="/", contents=[STATUS, RTF], time_ranges=win
        ),
        rrb.TimeSeriesView(name="human arm force [N]", origin=F_ARM, time_ranges=win),
        rrb.Spatial3DView(
            name="twin scene",
            origin="/",
            contents=[f"{TWIN_ROOT}{MJ}/**", f"{TWIN_ROOT}{ARROWS}/**", f"{TRACK}/**"],
        ),
    )
    scene = rrb.Spatial3DView(
        name="scene",
        origin="/",
        contents=[f"{MJ}/**", f"{ARROWS}/**", f"{TRACK}/**"],
    )
    plots = rrb.Vertical(
        rrb.TimeSeriesView(
            name="alpha",
            origin="/",
            contents=[ALPHA, TWIN_ROOT + ALPHA],
            axis_y=rrb.ScalarAxis(range=(0.0, 1.0), zoom_lock=True),
            time_ranges=win,
        ),
        rrb.TimeSeriesView(
            name="F_H [N]",
            origin="/",
            contents=[F_H, TWIN_ROOT + F_H],
            overrides={TWIN_ROOT + F_H: _norm_only()},  # the twin's |F_H| beside all of ours
            time_ranges=win,
        ),
        *velocity_plots,
        details,
        row_shares=[1, 1, 1, 1, 1, 1.4],
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                scene,
                rrb.TextLogView(name="events", origin=EVENTS),
                row_shares=[3, 1],
            ),
            plots,
            column_shares=[1.1, 1],
        ),
        rrb.TimePanel(timeline=TIME_TIMELINE),
        collapse_panels=False,
    )
