"""What the demo draws on top of the MuJoCo geoms: ground, track, force and velocity arrows.

* The ground grid and the paper's track (Fig. 3, :mod:`cocarry.app.paper.path`): the square
  on the floor with its band (half-width ``band_m``) and centreline, the whole path (the
  down-up movement, then pull, right, push, left) as a thin line at carrying height, and a
  numbered label per interval.
* :class:`Overlays`: the line from the hand target to the hand (the arm impedance's stretch),
  the wrist force ``F_H`` as an arrow at the end-effector, optional arrows for ``v_h`` (at
  the hand), ``v_adm`` and ``v_d`` (at the EE), and labels with alpha and ``|F_H|``.
* :func:`alpha_rgb`: the object's colour scale, rigid-blue (alpha 0) to deformable-orange (1).

Every node is declared in the panel's :class:`~cocarry.app.web.reveal.Elements`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import viser

from ..core.snapshot import Snapshot
from ..paper.path import MOVEMENT_NAMES, TRACK_START_M, PathParams, path_waypoints
from ..telemetry.columns import ALPHA_DEFORMABLE_RGB, ALPHA_RIGID_RGB
from .reveal import Elements, Reveals

__all__ = [
    "ALPHA_DEFORMABLE_RGB",
    "ALPHA_MID_RGB",
    "ALPHA_RIGID_RGB",
    "Overlays",
    "add_ground",
    "add_group",
    "add_track",
    "alpha_rgb",
    "arrow_points",
    "as_xyz",
]

ALPHA_MID_RGB = (150, 80, 210)
"""Object colour at alpha = 0.5 (violet)."""


_FORCE_SCALE_M_N = 0.02
"""Length of the F_H arrow per newton [m/N] (10 N -> 0.2 m), clipped at 1 m."""
_VEL_SCALE_M_MS = 1.0
"""Length of the velocity arrows per m/s [m per m/s], clipped at 1 m."""
_ALPHA = "\u03b1"
_INTERVAL_MARKS = {"pull": "②", "right": "③", "push": "④", "left": "⑤"}


def alpha_rgb(alpha: float) -> tuple[int, int, int]:
    """Object colour for ``alpha`` in [0, 1]: rigid-blue (0) to deformable-orange (1).

    Two linear segments through a violet midpoint (:data:`ALPHA_MID_RGB`), so an intermediate
    alpha reads as a mix rather than as grey (a straight blue-orange blend is grey at 0.5).
    Non-finite values give the rigid colour; values outside [0, 1] are clipped.
    """
    a = float(alpha) if math.isfinite(alpha) else 0.0
    a = min(1.0, max(0.0, a))
    if a <= 0.5:
        c0, c1, u = ALPHA_RIGID_RGB, ALPHA_MID_RGB, 2.0 * a
    else:
        c0, c1, u = ALPHA_MID_RGB, ALPHA_DEFORMABLE_RGB, 2.0 * a - 1.0
    r, g, b = (round(x0 + u * (x1 - x0)) for x0, x1 in zip(c0, c1, strict=True))
    return (r, g, b)


def as_xyz(p: Any) -> tuple[float, float, float]:
    """A point [m] as a plain ``(x, y, z)`` tuple (what viser's positions take)."""
    x, y, z = (float(v) for v in np.asarray(p, dtype=float).reshape(3))
    return (x, y, z)


def arrow_points(start: np.ndarray, vec: np.ndarray, scale: float, min_len_m: float) -> np.ndarray:
    """Start/end points of an arrow of ``vec * scale`` (clipped to 1 m) [m], Shape (1, 2, 3).

    A non-finite ``vec`` draws nothing; one shorter than ``min_len_m`` becomes a stub.
    """
    v = np.asarray(vec, dtype=float) * scale
    if not np.all(np.isfinite(v)):
        v = np.zeros(3)
    n = float(np.linalg.norm(v))
    if n > 1.0:
        v = v / n
    if n < min_len_m:
        v = np.array([0.0, 0.0, 1e-4])
    return np.stack([start, start + v])[None].astype(np.float32)


# ---------------------------------------------------------------------------------- world
def add_group(scene: viser.SceneApi, elements: Elements, name: str) -> None:
    """The frame ``name`` that groups nodes below it, declared (viser would add it implicitly,
    undeclared, with the first child)."""
    frame = scene.add_frame(name, show_axes=False)
    elements.add(f"group{name}", frame, reveals=Reveals.NOTHING)


def add_ground(scene: viser.SceneApi, elements: Elements) -> None:
    """The floor grid under the workspace."""
    ground = scene.add_grid(
        "/ground",
        width=10.0,
        height=8.0,
        cell_size=0.25,
        section_size=1.0,
        position=(1.5, 0.5, 0.0),
        plane_color=(235, 235, 228),
        plane_opacity=1.0,
    )
    elements.add("ground", ground, reveals=Reveals.NOTHING)


def _square_ring(
    lo: np.ndarray, hi: np.ndarray, width: float, z: float
) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of a square ring of ``width`` centred on the rectangle ``lo``..``hi`` (xy)."""
    o_lo, o_hi = lo - width / 2, hi + width / 2
    i_lo, i_hi = lo + width / 2, hi - width / 2
    corners = [
        (o_lo[0], o_lo[1]),
        (o_hi[0], o_lo[1]),
        (o_hi[0], o_hi[1]),
        (o_lo[0], o_hi[1]),
        (i_lo[0], i_lo[1]),
        (i_hi[0], i_lo[1]),
        (i_hi[0], i_hi[1]),
        (i_lo[0], i_hi[1]),
    ]
    vertices = np.array([(x, y, z) for x, y in corners], dtype=np.float32)
    faces = []
    for k in range(4):
        a, b = k, (k + 1) % 4
        faces += [(a, b, 4 + b), (a, 4 + b, 4 + a)]
    return vertices, np.array(faces, dtype=np.uint32)


def add_track(
    scene: viser.SceneApi,
    elements: Elements,
    path: PathParams | None = None,
    start_m: tuple[float, float, float] = TRACK_START_M,
) -> np.ndarray:
    """Draw the paper's path starting at ``start_m`` [m]; returns its corners [m], Shape (7, 3)."""
    p = PathParams() if path is None else path
    points = path_waypoints(start_m, p)
    add_group(scene, elements, "/track")
    _add_floor_square(scene, elements, points[2:], p.band_m)
    air = np.stack([points[:-1], points[1:]], axis=1)
    line = scene.add_line_segments("/track/path", air, colors=(90, 160, 90), thickness=0.006)
    elements.add("track/path", line, reveals=Reveals.NOTHING)
    _add_interval_labels(scene, elements, points, p.right_sign)
    return points


def _add_floor_square(
    scene: viser.SceneApi, elements: Elements, square: np.ndarray, band_m: float
) -> None:
    """The square's band (half-width ``band_m`` [m]) and centreline, just above the floor."""
    lo, hi = square[:, :2].min(axis=0), square[:, :2].max(axis=0)
    vertices, faces = _square_ring(lo, hi, 2 * band_m, 0.003)
    band = scene.add_mesh_simple(
        "/track/band",
        vertices,
        faces,
        color=(120, 200, 120),
        opacity=0.45,
        side="double",
        cast_shadow=False,
        receive_shadow=False,
    )
    elements.add("track/band", band, reveals=Reveals.NOTHING)
    floor = square.copy()
    floor[:, 2] = 0.005
    segments = np.stack([floor[:-1], floor[1:]], axis=1)
    centreline = scene.add_line_segments(
        "/track/centreline", segments, colors=(40, 110, 40), thickness=0.012
    )
    elements.add("track/centreline", centreline, reveals=Reveals.NOTHING)


def _add_interval_labels(
    scene: viser.SceneApi, elements: Elements, points: np.ndarray, right_sign: int
) -> None:
    """One floor label per interval: ① beside the down-up movement, ②-⑤ mid-side."""
    for i, name in enumerate(MOVEMENT_NAMES):
        if name == "down":
            continue
        a, b = points[i], points[i + 1]
        if name == "up":
            label = "① down-up"
            where = np.array([a[0] - 0.1, a[1] - 0.25 * right_sign, 0.02])
        else:
            label, where = f"{_INTERVAL_MARKS[name]} {name}", (a + b) / 2
            where = np.array([where[0], where[1], 0.02])
        handle = scene.add_label(
            f"/track/label_{name}", label, position=where, font_screen_scale=0.8
        )
        elements.add(f"track/label_{name}", handle, reveals=Reveals.NOTHING)


# ---------------------------------------------------------------------------------- overlays
@dataclasses.dataclass
class Overlays:
    """Scene nodes that follow the snapshot: target line, arrows and labels."""

    offset_line: viser.LineSegmentsHandle
    force_arrow: viser.ArrowsHandle
    vel_arrows: dict[str, viser.ArrowsHandle]
    """``v_h``, ``v_adm`` and ``v_d``, hidden unless the panel's toggle is on."""
    alpha_label: viser.LabelHandle
    force_label: viser.LabelHandle

    @classmethod
    def build(cls, scene: viser.SceneApi, snap: Snapshot, elements: Elements) -> Overlays:
        """Create the nodes at ``snap``'s state and declare them in ``elements`` (the group
        ``/human`` of the target line is the caller's, with the hand's gizmo)."""
        add = elements.add
        offset_line = scene.add_line_segments(
            "/human/target_to_hand",
            np.stack([snap.p_world_target, snap.p_world_hand])[None].astype(np.float32),
            colors=(50, 120, 220),
            thickness=0.006,
        )
        add_group(scene, elements, "/arrows")
        force_arrow = scene.add_arrows(
            "/arrows/f_h",
            arrow_points(snap.p_world_ee, snap.f_h, _FORCE_SCALE_M_N, 0.01),
            colors=(220, 30, 30),
            shaft_radius=0.012,
            head_radius=0.03,
            head_length=0.06,
        )
        vel_arrows = {
            name: add(
                f"arrow_{name}",
                scene.add_arrows(
                    f"/arrows/{name}",
                    arrow_points(np.zeros(3), np.zeros(3), 1.0, 0.01),
                    colors=color,
                    shaft_radius=0.007,
                    head_radius=0.018,
                    head_length=0.04,
                    visible=False,
                ),
                reveals=Reveals.CONTROL_STATE,
            )
            for name, color in (
                ("v_h", (30, 160, 60)),
                ("v_adm", (140, 60, 200)),
                ("v_d", (20, 20, 20)),
            )
        }
        add_group(scene, elements, "/labels")
        alpha_label = scene.add_label(
            "/labels/alpha", "alpha", position=(1.5, 0.0, 1.25), anchor="bottom-center"
        )
        force_label = scene.add_label(
            "/labels/f_h", "|F_H|", position=(0.95, 0.0, 1.2), font_screen_scale=0.8
        )
        return cls(
            offset_line=add("offset_line", offset_line, reveals=Reveals.NOTHING),
            force_arrow=add("force_arrow", force_arrow, reveals=Reveals.NOTHING),
            vel_arrows=vel_arrows,
            alpha_label=add("alpha_label", alpha_label, reveals=Reveals.CONTROL_STATE),
            force_label=add("force_label", force_label, reveals=Reveals.NOTHING),
        )

    def update(
        self, snap: Snapshot, alpha: float, object_mid_m: np.ndarray | None, show_velocities: bool
    ) -> None:
        """Pose every node from ``snap``.

        Args:
            snap: The snapshot to show.
            alpha: The alpha to print (finite).
            object_mid_m: Where the object is [m], Shape (3,), for the alpha label; None:
                halfway between the EE and the hand.
            show_velocities: Whether the ``v_h``/``v_adm``/``v_d`` arrows are shown.
        """
        ee = np.asarray(snap.p_world_ee, dtype=float)
        self._update_force(snap, ee)
        target, hand = np.asarray(snap.p_world_target), np.asarray(snap.p_world_hand)
        if np.all(np.isfinite(target)) and np.all(np.isfinite(hand)):
            self.offset_line.points = np.stack([target, hand])[None].astype(np.float32)
        mid = object_mid_m
        if mid is None:
            mid = (ee + np.asarray(snap.p_world_hand, dtype=float)) / 2
        self.alpha_label.text = f"{_ALPHA} = {alpha:.2f} ({snap.object_name}, {snap.controller})"
        self.alpha_label.position = as_xyz(mid + np.array([0.0, 0.0, 0.25]))
        self._update_velocities(snap, ee, show_velocities)

    def _update_force(self, snap: Snapshot, ee: np.ndarray) -> None:
        """The F_H arrow (hidden below 0.5 N) and its label above the EE."""
        f = snap.f_h_norm
        show_force = math.isfinite(f) and f * _FORCE_SCALE_M_N >= 0.01
        if self.force_arrow.visible != show_force:
            self.force_arrow.visible = show_force
        if show_force:
            self.force_arrow.points = arrow_points(ee, snap.f_h, _FORCE_SCALE_M_N, 0.01)
        self.force_label.text = f"|F_H| = {f:.1f} N" if math.isfinite(f) else "|F_H| = ?"
        self.force_label.position = as_xyz(ee + np.array([0.0, 0.0, 0.15]))

    def _update_velocities(self, snap: Snapshot, ee: np.ndarray, show: bool) -> None:
        starts = {"v_h": np.asarray(snap.p_world_hand, float), "v_adm": ee, "v_d": ee}
        vecs = {"v_h": snap.v_h, "v_adm": snap.v_adm, "v_d": snap.v_d}
        for name, handle in self.vel_arrows.items():
            if handle.visible != show:
                handle.visible = show
            if show:
                handle.points = arrow_points(starts[name], vecs[name], _VEL_SCALE_M_MS, 0.01)
