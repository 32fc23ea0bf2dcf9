"""The viser scene and control panel of the live demo.

:class:`DemoUI` is a thin shell around a running session: it reads
:meth:`~core.session.Session.latest` snapshots in its own render thread (default 30 Hz) and
sends :mod:`app.commands` through :meth:`~core.session.Session.submit`; it never touches the
session's ``MjData`` and never runs inside a control step. Everything lives on the server-level
scene and GUI, so every connected browser sees the same simulation and the same panel: a drag
in any one of them moves the hand target (last writer wins) and the others see it move.

Scene
-----
* Ground grid and the paper's track (Fig. 3): an initial down-up movement at the hand's start,
  then a square in the horizontal plane traced by the human's hand, pull (+x, away from the
  robot), right (+y, the human's right: the human faces -x), push, left, drawn on the floor
  with its tolerance band, and as a thin line at carrying height (:class:`TrackSpec`).
* Every visible MuJoCo geom (groups 0-2) of the session's model, as a handful of batched
  meshes (:class:`GeomRenderer`); the object's capsules (bodies ``obj_*``) coloured by alpha,
  rigid-blue (0) to deformable-orange (1), with the value in a label.
* The human hand's translation gizmo (sets the hand *target* with
  :class:`~core.commands.SetHandTarget`), the target's ghost (the ``human_target`` mocap geom)
  and a thin line from it to the actual hand (the arm impedance's stretch), the wrist force
  ``F_H`` as an arrow at the end-effector scaled to ``|F_H|`` and optional arrows for ``v_h``
  (at the hand), ``v_adm`` and ``v_d`` (at the EE).
"""

from __future__ import annotations

import collections
import dataclasses
import html
import importlib.resources
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import mujoco
import numpy as np
import trimesh
import viser
from viser import uplot

from ...controllers.admittance import AdmittanceParams
from ...controllers.reference import ReferenceParams
from ...scenes.human import HumanArmParams
from ...scenes.mocap import MocapParams
from ..core import commands as cmd
from ..core.snapshot import Snapshot

__all__ = [
    "ALPHA_DEFORMABLE_RGB",
    "ALPHA_MID_RGB",
    "ALPHA_RIGID_RGB",
    "CONTROLLER_OPTIONS",
    "OBJECT_OPTIONS",
    "SPEED_OPTIONS",
    "DemoUI",
    "GeomRenderer",
    "SessionLike",
    "TrackSpec",
    "alpha_rgb",
    "help_markdown",
    "track_waypoints",
]

_LOG = logging.getLogger(__name__)

OBJECT_OPTIONS = ("rigid", "partial", "rope")
"""Object presets offered in the dropdown."""
CONTROLLER_OPTIONS = ("aci", "admittance")
"""Controllers offered in the dropdown."""
_X = "\u00d7"  # multiplication sign
SPEED_OPTIONS = {f"0.25{_X}": 0.25, f"0.5{_X}": 0.5, f"1{_X}": 1.0, f"2{_X}": 2.0}
"""Simulation speed selector: label -> simulated seconds per wall second."""
_ALPHA = "\u03b1"

ALPHA_RIGID_RGB = (40, 110, 230)
"""Object colour at alpha = 0 (rigid)."""
ALPHA_DEFORMABLE_RGB = (245, 140, 20)
"""Object colour at alpha = 1 (deformable)."""
ALPHA_MID_RGB = (150, 80, 210)
"""Object colour at alpha = 0.5 (violet)."""

_FORCE_SCALE_M_N = 0.02
"""Length of the F_H arrow per newton [m/N] (10 N -> 0.2 m), clipped at 1 m."""
_VEL_SCALE_M_MS = 1.0
"""Length of the velocity arrows per m/s [m per m/s], clipped at 1 m."""
_PLOT_WINDOW_S = 10.0
"""Time window of the live charts [s of simulated time]."""


class SessionLike(Protocol):
    """What the UI needs from a session: the current model, commands in, snapshots out."""

    @property
    def model(self) -> Any: ...

    def submit(self, command: cmd.Command) -> None: ...

    def latest(self) -> Snapshot: ...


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


def help_markdown() -> str:
    """The help text shown in the panel (``static/help.md``)."""
    try:
        return (importlib.resources.files("cocarry.static") / "help.md").read_text(encoding="utf-8")
    except (FileNotFoundError, ModuleNotFoundError, OSError):  # pragma: no cover - packaging
        return "Drag the gizmo at the human's hand; the robot co-carries the object."


# ---------------------------------------------------------------------------------- track
@dataclasses.dataclass(frozen=True)
class TrackSpec:
    """The paper's path (Fig. 3) as traced by the human's hand.

    Attributes:
        start_m: Where the hand starts and the square closes (the object's human end at home)
            [m], Shape (3,); z is the carrying height.
        side_m: Side of the square [m], > 0.
        depth_m: Depth of the initial down-up movement [m], >= 0.
        tolerance_m: Half-width of the band the object must stay in [m], > 0.
        right_sign: +1 when "right" is +y (the human's right: the human faces -x), -1 for -y.
    """

    start_m: tuple[float, float, float] = (2.05, 0.0, 1.0)
    side_m: float = 1.0
    depth_m: float = 0.3
    tolerance_m: float = 0.1
    right_sign: int = 1

    def __post_init__(self) -> None:
        if not (self.side_m > 0 and self.depth_m >= 0 and self.tolerance_m > 0):
            raise ValueError(
                "TrackSpec needs side_m > 0 [m], depth_m >= 0 [m] and tolerance_m > 0 [m], got "
                f"{self.side_m}, {self.depth_m}, {self.tolerance_m}"
            )
        if not (2 * self.tolerance_m < self.side_m):
            raise ValueError(f"tolerance_m must be < side_m / 2, got {self.tolerance_m}")
        if self.right_sign not in (-1, 1):
            raise ValueError(f"right_sign must be +1 or -1, got {self.right_sign}")


def track_waypoints(spec: TrackSpec) -> tuple[np.ndarray, tuple[str, ...]]:
    """Corner points of the path and the names of the movements between them.

    Returns:
        ``(points, names)``: points [m], Shape (7, 3): start, bottom of the down-up, start,
        then the square's corners (pull, right, push, left); ``names[i]`` is the movement
        from ``points[i]`` to ``points[i + 1]`` (``down``, ``up``, ``pull``, ``right``,
        ``push``, ``left``).
    """
    p0 = np.asarray(spec.start_m, dtype=float)
    down = p0 - np.array([0.0, 0.0, spec.depth_m])
    pull = p0 + np.array([spec.side_m, 0.0, 0.0])
    right = pull + np.array([0.0, spec.right_sign * spec.side_m, 0.0])
    push = right - np.array([spec.side_m, 0.0, 0.0])
    points = np.stack([p0, down, p0, pull, right, push, p0])
    return points, ("down", "up", "pull", "right", "push", "left")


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


def _add_track(scene: viser.SceneApi, spec: TrackSpec) -> None:
    points, names = track_waypoints(spec)
    square = points[2:]
    lo, hi = square[:, :2].min(axis=0), square[:, :2].max(axis=0)
    vertices, faces = _square_ring(lo, hi, 2 * spec.tolerance_m, 0.003)
    scene.add_mesh_simple(
        "/track/band",
        vertices,
        faces,
        color=(120, 200, 120),
        opacity=0.45,
        side="double",
        cast_shadow=False,
        receive_shadow=False,
    )
    floor = square.copy()
    floor[:, 2] = 0.005
    segments = np.stack([floor[:-1], floor[1:]], axis=1)
    scene.add_line_segments("/track/centreline", segments, colors=(40, 110, 40), thickness=0.012)
    # The path at carrying height, and the down-up movement at the start.
    air = np.stack([points[:-1], points[1:]], axis=1)
    scene.add_line_segments("/track/path", air, colors=(90, 160, 90), thickness=0.006)
    for i, name in enumerate(names):
        if name == "down":
            continue
        a, b = points[i], points[i + 1]
        if name == "up":
            label = "① down-up"
            where = np.array([a[0] - 0.1, a[1] - 0.25 * spec.right_sign, 0.02])
        else:
            num = {"pull": "②", "right": "③", "push": "④", "left": "⑤"}[name]
            label, where = f"{num} {name}", (a + b) / 2
            where = np.array([where[0], where[1], 0.02])
        scene.add_label(f"/track/label_{name}", label, position=where, font_screen_scale=0.8)


# ---------------------------------------------------------------------------------- geoms
def _unit_meshes() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    cylinder = trimesh.creation.cylinder(radius=1.0, height=2.0, sections=28)
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    return {
        name: (np.asarray(m.vertices, dtype=np.float32), np.asarray(m.faces, dtype=np.uint32))
        for name, m in (("box", box), ("cylinder", cylinder), ("sphere", sphere))
    }


@dataclasses.dataclass
class _Batch:
    """Instances of one unit mesh: which geom each belongs to and its fixed local shape."""

    shape: str
    kind: str  # "solid", "ghost" or "object"
    geom_ids: list[int] = dataclasses.field(default_factory=list)
    offsets_z: list[float] = dataclasses.field(default_factory=list)
    scales: list[tuple[float, float, float]] = dataclasses.field(default_factory=list)
    colors: list[tuple[int, int, int]] = dataclasses.field(default_factory=list)
    opacities: list[float] = dataclasses.field(default_factory=list)
    handle: Any = None
    last_positions: np.ndarray | None = None
    last_wxyzs: np.ndarray | None = None
    last_rgb: tuple[int, int, int] | None = None

    @property
    def rotation_invariant(self) -> bool:
        """Uniformly scaled spheres: orientation updates change nothing on screen."""
        return self.shape == "sphere" and all(sx == sy == sz for sx, sy, sz in self.scales)


class GeomRenderer:
    """Every visible geom of an ``MjModel`` as a few viser batched meshes, posed from qpos.

    Boxes, spheres, ellipsoids and cylinders are scaled unit meshes; a capsule is a cylinder
    and two spheres; meshes use the model's vertices. Geoms in group >= 3 (collision), fully
    transparent geoms and planes (the UI draws its own ground) are skipped. Instances are
    grouped by kind: opaque ``solid`` geoms, translucent ``ghost`` geoms (e.g. the hand target)
    and the carried ``object`` (bodies whose name starts with ``obj_``), whose colour follows
    alpha. The renderer owns an ``MjData`` of its own: :meth:`update` runs ``mj_kinematics``
    on a copy of the snapshot state, never on the session's data.

    Args:
        scene: The viser scene to draw into.
        model: The model to render (read only).
        root: Scene-tree path under which the batches are created.
    """

    def __init__(self, scene: viser.SceneApi, model: Any, root: str = "/mj") -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.root = root
        self._scene = scene
        self._units = _unit_meshes()
        self.batches: dict[tuple[str, str], _Batch] = {}
        self.object_geoms: list[int] = []
        for g in range(model.ngeom):
            self._add_geom(g)
        for (shape, kind), batch in self.batches.items():
            if not batch.geom_ids:
                continue
            verts, faces = self._mesh_of(shape)
            n = len(batch.geom_ids)
            translucent = kind == "ghost"
            batch.handle = scene.add_batched_meshes_simple(
                f"{root}/{kind}_{shape}",
                verts,
                faces,
                batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
                batched_positions=np.zeros((n, 3)),
                batched_scales=np.asarray(batch.scales, dtype=np.float32),
                batched_colors=np.asarray(batch.colors, dtype=np.uint8),
                batched_opacities=(
                    np.asarray(batch.opacities, dtype=np.float32) if translucent else None
                ),
                opacity=1.0 if translucent else None,
                flat_shading=shape == "box",
                cast_shadow=not translucent,
                lod="off",
            )

    def _mesh_of(self, shape: str) -> tuple[np.ndarray, np.ndarray]:
        if shape in self._units:
            return self._units[shape]
        mesh_id = int(shape.removeprefix("mesh"))
        m = self.model
        v0, nv = m.mesh_vertadr[mesh_id], m.mesh_vertnum[mesh_id]
        f0, nf = m.mesh_faceadr[mesh_id], m.mesh_facenum[mesh_id]
        verts = np.asarray(m.mesh_vert[v0 : v0 + nv], dtype=np.float32)
        faces = np.asarray(m.mesh_face[f0 : f0 + nf], dtype=np.uint32)
        return verts, faces

    def _add_geom(self, g: int) -> None:
        m = self.model
        gtype = int(m.geom_type[g])
        if int(m.geom_group[g]) >= 3 or gtype == mujoco.mjtGeom.mjGEOM_PLANE:
            return
        matid = int(m.geom_matid[g])
        rgba = np.asarray(m.mat_rgba[matid] if matid >= 0 else m.geom_rgba[g], dtype=float)
        if rgba[3] <= 0.01:
            return
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])) or ""
        is_object = body.startswith("obj_")
        kind = "object" if is_object else ("ghost" if rgba[3] < 0.99 else "solid")
        rgb = (int(rgba[0] * 255), int(rgba[1] * 255), int(rgba[2] * 255))
        s = np.asarray(m.geom_size[g], dtype=float)
        parts: list[tuple[str, float, tuple[float, float, float]]] = []
        if gtype == mujoco.mjtGeom.mjGEOM_BOX:
            parts.append(("box", 0.0, (s[0], s[1], s[2])))
        elif gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
            parts.append(("sphere", 0.0, (s[0], s[0], s[0])))
        elif gtype == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            parts.append(("sphere", 0.0, (s[0], s[1], s[2])))
        elif gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
            parts.append(("cylinder", 0.0, (s[0], s[0], s[1])))
        elif gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
            parts.append(("cylinder", 0.0, (s[0], s[0], s[1])))
            parts.append(("sphere", s[1], (s[0], s[0], s[0])))
            parts.append(("sphere", -s[1], (s[0], s[0], s[0])))
        elif gtype == mujoco.mjtGeom.mjGEOM_MESH and int(m.geom_dataid[g]) >= 0:
            parts.append((f"mesh{int(m.geom_dataid[g])}", 0.0, (1.0, 1.0, 1.0)))
        else:
            return  # hfield, sdf, ...: not drawn
        if is_object:
            self.object_geoms.append(g)
        for shape, offset_z, scale in parts:
            batch = self.batches.setdefault((shape, kind), _Batch(shape, kind))
            batch.geom_ids.append(g)
            batch.offsets_z.append(float(offset_z))
            batch.scales.append(scale)
            batch.colors.append(rgb)
            batch.opacities.append(float(rgba[3]))

    @property
    def instance_count(self) -> int:
        """Number of mesh instances drawn."""
        return sum(len(b.geom_ids) for b in self.batches.values())

    @property
    def node_count(self) -> int:
        """Number of viser scene nodes (batched meshes) used."""
        return sum(1 for b in self.batches.values() if b.handle is not None)

    def pose(self, qpos: np.ndarray, mocap_pos: np.ndarray) -> None:
        """Forward kinematics of ``qpos`` [m, rad] (nq,) and ``mocap_pos`` [m] (nmocap, 3)."""
        d = self.data
        d.qpos[:] = qpos
        if self.model.nmocap:
            d.mocap_pos[:] = np.asarray(mocap_pos, dtype=float).reshape(self.model.nmocap, 3)
        mujoco.mj_kinematics(self.model, d)

    def object_midpoint(self) -> np.ndarray | None:
        """Mean position of the object's geoms after :meth:`pose` [m], Shape (3,)."""
        if not self.object_geoms:
            return None
        return self.data.geom_xpos[self.object_geoms].mean(axis=0)

    def update(
        self, qpos: np.ndarray, mocap_pos: np.ndarray, object_rgb: tuple[int, int, int] | None
    ) -> None:
        """Pose every batch from ``qpos``/``mocap_pos``; recolour the object to ``object_rgb``.

        Only properties that changed are sent to the clients.
        """
        self.pose(qpos, mocap_pos)
        d = self.data
        xmat = d.geom_xmat.reshape(-1, 3, 3)
        quats = np.empty((self.model.ngeom, 4))
        for g in range(self.model.ngeom):
            mujoco.mju_mat2Quat(quats[g], d.geom_xmat[g])
        for batch in self.batches.values():
            if batch.handle is None:
                continue
            ids = np.asarray(batch.geom_ids)
            pos = d.geom_xpos[ids] + xmat[ids, :, 2] * np.asarray(batch.offsets_z)[:, None]
            wxyz = quats[ids]
            pos32, wxyz32 = pos.astype(np.float32), wxyz.astype(np.float32)
            if batch.last_positions is None or not np.array_equal(pos32, batch.last_positions):
                batch.handle.batched_positions = pos32
                batch.last_positions = pos32
            if batch.last_wxyzs is not None and batch.rotation_invariant:
                pass  # uniform spheres look the same in any orientation: save the message
            elif batch.last_wxyzs is None or not np.array_equal(wxyz32, batch.last_wxyzs):
                batch.handle.batched_wxyzs = wxyz32
                batch.last_wxyzs = wxyz32
            if batch.kind == "object" and object_rgb is not None and object_rgb != batch.last_rgb:
                batch.handle.batched_colors = np.tile(
                    np.asarray(object_rgb, dtype=np.uint8), (len(ids), 1)
                )
                batch.last_rgb = object_rgb

    def remove(self) -> None:
        """Remove every batch from the scene."""
        for batch in self.batches.values():
            if batch.handle is not None:
                batch.handle.remove()
                batch.handle = None


# ---------------------------------------------------------------------------------- the UI
@dataclasses.dataclass
class _RenderStats:
    frames: int = 0
    costs_s: collections.deque[float] = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=300)
    )
    stamps: collections.deque[float] = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=300)
    )
    cpu_s: collections.deque[float] = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=300)
    )


def _xyz(p: Any) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in np.asarray(p, dtype=float).reshape(3))
    return (x, y, z)


def _fixed_height_markdown(lines: Sequence[str]) -> str:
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


def _arrow(start: np.ndarray, vec: np.ndarray, scale: float, min_len_m: float) -> np.ndarray:
    """(1, 2, 3) start/end points of an arrow of ``vec * scale`` (clipped to 1 m)."""
    v = np.asarray(vec, dtype=float) * scale
    if not np.all(np.isfinite(v)):
        v = np.zeros(3)
    n = float(np.linalg.norm(v))
    if n > 1.0:
        v = v / n
    if n < min_len_m:
        v = np.array([0.0, 0.0, 1e-4])
    return np.stack([start, start + v])[None].astype(np.float32)


class DemoUI:
    """The viser scene + panel of the demo, rendering ``session`` snapshots in a thread.

    Args:
        server: A running viser server (the UI uses its server-level scene and GUI, shared by
            all clients).
        session: Model, :meth:`submit` and :meth:`latest` (an :class:`core.session.Session`).
        set_speed: Called with the speed factor chosen in the panel (e.g.
            :meth:`cocarry.app.core.runner.SessionRunner.set_speed`); None hides the selector.
        render_hz: Render-loop rate [Hz], in [1, 120].
        track: The path drawn on the floor.
        speed: The runner's speed factor at start (shown in the selector).

    Call :meth:`start` to start the render thread and :meth:`close` to stop it.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        session: SessionLike,
        set_speed: Callable[[float], None] | None = None,
        render_hz: float = 30.0,
        track: TrackSpec | None = None,
        speed: float = 1.0,
    ) -> None:
        if not (1.0 <= render_hz <= 120.0):
            raise ValueError(f"render_hz must be in [1, 120] Hz, got {render_hz}")
        self.server = server
        self.session = session
        self.render_hz = float(render_hz)
        self.track = TrackSpec() if track is None else track
        self._set_speed = set_speed
        self._speed0 = float(speed)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._tls = threading.local()
        self._lock = threading.Lock()  # guards renderer (re)builds against a concurrent frame
        self.stats = _RenderStats()
        self.frame_errors = 0
        self._dragging: dict[int, float] = {}  # client id -> wall time of its last drag message
        self._last_user_target_t = -math.inf
        self._seen_notices = 0  # set from the first snapshot below
        self._plot_t: collections.deque[float] = collections.deque()
        self._plot_alpha: collections.deque[float] = collections.deque()
        self._plot_force: collections.deque[float] = collections.deque()
        self._last_plot_wall = 0.0
        self._last_status_wall = 0.0
        self._last_step = -1
        self._snap_object: str | None = None
        self._snap_deformability: float | None = None
        self._snap_controller: str | None = None
        self._snap_paused: bool | None = None
        self.last_snapshot: Snapshot = session.latest()
        self.folders: dict[str, viser.GuiFolderHandle] = {}
        """The panel's folders by label (``"Admittance"``, ``"Help"``, ...), e.g. for a shell
        that hides some of them (the study panel)."""

        snap = self.last_snapshot
        self._model_version = snap.model_version
        self._seen_notices = snap.notice_count
        self._build_scene(snap)
        self._build_panel(snap)
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)

    # ------------------------------------------------------------------ scene
    def _build_scene(self, snap: Snapshot) -> None:
        scene = self.server.scene
        scene.set_up_direction("+z")
        scene.add_grid(
            "/ground",
            width=10.0,
            height=8.0,
            cell_size=0.25,
            section_size=1.0,
            position=(1.5, 0.5, 0.0),
            plane_color=(235, 235, 228),
            plane_opacity=1.0,
        )
        _add_track(scene, self.track)
        self.renderer = GeomRenderer(scene, self.session.model)
        self.renderer.update(snap.qpos, snap.mocap_pos, alpha_rgb(snap.alpha))
        self.gizmo = scene.add_transform_controls(
            "/human/gizmo",
            scale=0.3,
            disable_rotations=True,
            depth_test=False,
            position=_xyz(snap.p_world_target),
        )
        self.gizmo.on_update(self._on_gizmo_event)
        self.offset_line = scene.add_line_segments(
            "/human/target_to_hand",
            np.stack([snap.p_world_target, snap.p_world_hand])[None].astype(np.float32),
            colors=(50, 120, 220),
            thickness=0.006,
        )
        self.force_arrow = scene.add_arrows(
            "/arrows/f_h",
            _arrow(snap.p_world_ee, snap.f_h, _FORCE_SCALE_M_N, 0.01),
            colors=(220, 30, 30),
            shaft_radius=0.012,
            head_radius=0.03,
            head_length=0.06,
        )
        self.vel_arrows = {
            name: scene.add_arrows(
                f"/arrows/{name}",
                _arrow(np.zeros(3), np.zeros(3), 1.0, 0.01),
                colors=color,
                shaft_radius=0.007,
                head_radius=0.018,
                head_length=0.04,
                visible=False,
            )
            for name, color in (
                ("v_h", (30, 160, 60)),
                ("v_adm", (140, 60, 200)),
                ("v_d", (20, 20, 20)),
            )
        }
        self.alpha_label = scene.add_label(
            "/labels/alpha", "alpha", position=(1.5, 0.0, 1.25), anchor="bottom-center"
        )
        self.force_label = scene.add_label(
            "/labels/f_h", "|F_H|", position=(0.95, 0.0, 1.2), font_screen_scale=0.8
        )
        self.server.initial_camera.fov = math.radians(50.0)
        self.server.initial_camera.position = (2.6, -2.9, 2.3)
        self.server.initial_camera.look_at = (1.9, 0.4, 0.5)

    def _rebuild_renderer(self) -> None:
        model = self.session.model
        with self._lock:
            self.renderer.remove()
            self.renderer = GeomRenderer(self.server.scene, model)

    # ------------------------------------------------------------------ panel
    def _add_folder(self, label: str, **kwargs: Any) -> viser.GuiFolderHandle:
        """A folder on the panel, kept in :attr:`folders`."""
        folder = self.server.gui.add_folder(label, **kwargs)
        self.folders[label] = folder
        return folder

    def _build_panel(self, snap: Snapshot) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="medium", show_logo=False, show_share_button=False)
        self.status = gui.add_markdown("**starting…**")

        with self._add_folder("Object & controller"):
            obj = snap.object_name if snap.object_name in OBJECT_OPTIONS else "partial"
            self.object_dropdown = gui.add_dropdown(
                "Object", OBJECT_OPTIONS, initial_value=obj, hint="rigid / partial / rope preset"
            )
            d0 = snap.deformability if 0.0 <= snap.deformability <= 1.0 else 0.5
            self.deformability_slider = gui.add_slider(
                "Deformability d [0-1]",
                min=0.0,
                max=1.0,
                step=0.01,
                initial_value=float(d0),
                hint="0 rigid · 0.5 partial · 1 rope (continuous)",
            )
            ctrl = snap.controller if snap.controller in CONTROLLER_OPTIONS else "aci"
            self.controller_dropdown = gui.add_dropdown(
                "Controller", CONTROLLER_OPTIONS, initial_value=ctrl
            )
        self.object_dropdown.on_update(self._guard(self._on_object))
        self.deformability_slider.on_update(self._guard(self._on_deformability))
        self.controller_dropdown.on_update(self._guard(self._on_controller))

        with self._add_folder("Simulation"):
            self.reset_button = gui.add_button("Reset", icon=viser.Icon.REFRESH)
            self.pause_button = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
            self.tare_button = gui.add_button("Tare F/T", icon=viser.Icon.SCALE)
            labels = list(SPEED_OPTIONS)
            initial = next((k for k, v in SPEED_OPTIONS.items() if v == self._speed0), f"1{_X}")
            self.speed_dropdown = gui.add_dropdown(
                "Sim speed",
                labels,
                initial_value=initial,
                visible=self._set_speed is not None,
                hint="simulated seconds per wall second (slow motion)",
            )
            self.arrows_checkbox = gui.add_checkbox("Show v_h, v_adm, v_d arrows", False)
        self.reset_button.on_click(self._guard(lambda _e: self.session.submit(cmd.Reset())))
        self.pause_button.on_click(self._guard(self._on_pause))
        self.tare_button.on_click(self._guard(lambda _e: self.session.submit(cmd.Tare())))
        self.speed_dropdown.on_update(self._guard(self._on_speed))

        adm, ref, arm, mocap = (
            AdmittanceParams(),
            ReferenceParams(),
            HumanArmParams(),
            MocapParams(),
        )
        m0 = adm.mass_kg[0] if isinstance(adm.mass_kg, tuple) else float(adm.mass_kg)
        dmp0 = adm.damping_ns_m[0] if isinstance(adm.damping_ns_m, tuple) else adm.damping_ns_m
        with self._add_folder("Admittance", expand_by_default=False):
            self.mass_slider = gui.add_slider("M [kg]", 0.5, 30.0, 0.5, float(m0))
            self.damping_slider = gui.add_slider("D [N·s/m]", 5.0, 150.0, 1.0, float(dmp0))
        with self._add_folder("Reference generator", expand_by_default=False):
            self.window_slider = gui.add_slider("W_l [s]", 0.05, 2.0, 0.05, ref.window_s)
            self.eps_number = gui.add_number(
                "eps [m]", ref.eps_m, min=1e-6, max=1.0, step=1e-5, hint="regulariser of eq. 4"
            )
        with self._add_folder("Whole-body tracking", expand_by_default=False):
            self.k_trans_slider = gui.add_slider("K translation [1/s]", 0.1, 5.0, 0.1, 1.0)
            self.k_rot_slider = gui.add_slider("K rotation [1/s]", 0.01, 2.0, 0.01, 0.1)
        with self._add_folder("Human", expand_by_default=False):
            self.arm_stiffness_slider = gui.add_slider(
                "Arm stiffness [N/m]", 50.0, 3000.0, 10.0, arm.stiffness_n_m
            )
            self.arm_damping_slider = gui.add_slider(
                "Arm damping [N·s/m]", 2.0, 200.0, 1.0, arm.damping_ns_m
            )
            self.mocap_slider = gui.add_slider("MoCap rate [Hz]", 10.0, 500.0, 1.0, mocap.rate_hz)
        admittance = self._guard(
            lambda _e: self.session.submit(
                cmd.SetAdmittance(float(self.mass_slider.value), float(self.damping_slider.value))
            )
        )
        self.mass_slider.on_update(admittance)
        self.damping_slider.on_update(admittance)
        reference = self._guard(
            lambda _e: self.session.submit(
                cmd.SetReference(float(self.window_slider.value), float(self.eps_number.value))
            )
        )
        self.window_slider.on_update(reference)
        self.eps_number.on_update(reference)
        tracking = self._guard(
            lambda _e: self.session.submit(
                cmd.SetTrackingGain(
                    float(self.k_trans_slider.value), float(self.k_rot_slider.value)
                )
            )
        )
        self.k_trans_slider.on_update(tracking)
        self.k_rot_slider.on_update(tracking)
        human = self._guard(
            lambda _e: self.session.submit(
                cmd.SetHumanArm(
                    float(self.arm_stiffness_slider.value), float(self.arm_damping_slider.value)
                )
            )
        )
        self.arm_stiffness_slider.on_update(human)
        self.arm_damping_slider.on_update(human)
        self.mocap_slider.on_update(
            self._guard(
                lambda _e: self.session.submit(cmd.SetMocap(float(self.mocap_slider.value)))
            )
        )

        with self._add_folder("Live charts (last 10 s)"):
            empty = (np.zeros(0), np.zeros(0))
            self.alpha_plot = gui.add_uplot(
                data=empty,
                series=(
                    uplot.Series(label="t [s]"),
                    uplot.Series(label="alpha", stroke="#f58c14", width=2),
                ),
                scales={"x": uplot.Scale(time=False), "y": uplot.Scale(range=(0.0, 1.0))},
                title="alpha (0 rigid … 1 deformable)",
                aspect=2.2,
            )
            self.force_plot = gui.add_uplot(
                data=empty,
                series=(
                    uplot.Series(label="t [s]"),
                    uplot.Series(label="|F_H| [N]", stroke="#dc1e1e", width=2),
                ),
                scales={"x": uplot.Scale(time=False), "y": uplot.Scale(auto=True)},
                title="|F_H| [N]",
                aspect=2.2,
            )
        with self._add_folder("Help", expand_by_default=False):
            gui.add_markdown(help_markdown())

    # ------------------------------------------------------------------ callbacks
    def _guard(self, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        """Wrap a GUI callback: skip our own programmatic updates, never raise into viser."""

        def wrapped(event: Any) -> None:
            if getattr(self._tls, "programmatic", False):
                return
            try:
                fn(event)
            except Exception:  # a bad value must not kill viser's callback thread
                _LOG.exception("GUI callback failed")

        return wrapped

    def _set_programmatically(self, handle: Any, value: Any) -> None:
        self._tls.programmatic = True
        try:
            handle.value = value
        finally:
            self._tls.programmatic = False

    def _on_object(self, _event: Any) -> None:
        self.session.submit(cmd.SetObject(str(self.object_dropdown.value)))

    def _on_deformability(self, _event: Any) -> None:
        self.session.submit(cmd.SetDeformability(float(self.deformability_slider.value)))

    def _on_controller(self, _event: Any) -> None:
        self.session.submit(cmd.SetController(str(self.controller_dropdown.value)))

    def _on_pause(self, _event: Any) -> None:
        self.session.submit(cmd.SetPaused(not self.last_snapshot.paused))

    def _on_speed(self, _event: Any) -> None:
        factor = SPEED_OPTIONS.get(str(self.speed_dropdown.value))
        if factor is not None and self._set_speed is not None:
            self._set_speed(factor)

    async def _on_gizmo_event(self, event: Any) -> None:
        """Drag start/update/end from any client: forward the target, track who drags.

        A coroutine on purpose: viser awaits it on its event loop, in the order the messages
        (and, for a client that leaves mid-drag, the synthesized end) arrive. A plain ``def``
        runs in viser's thread pool, where an update's callback can run after the end's and
        re-lock the gizmo until the 3 s stale-drag fallback. Nothing here awaits.
        """
        try:
            now = time.monotonic()
            phase = getattr(event, "phase", "update")
            cid = getattr(event, "client_id", None)
            if phase == "end":
                if cid is not None:
                    self._dragging.pop(int(cid), None)
                self._last_user_target_t = now
                return
            if cid is not None and getattr(event, "client", None) is not None:
                # (an update that arrives from a client already unlisted does not lock)
                self._dragging[int(cid)] = now
            if phase == "start":
                return
            self._last_user_target_t = now
            self.session.submit(cmd.SetHandTarget.of(np.asarray(self.gizmo.position, float)))
        except Exception:  # the session validates values; here we only never crash
            _LOG.exception("gizmo update failed")

    def _on_connect(self, client: viser.ClientHandle) -> None:
        pass

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        self._dragging.pop(int(client.client_id), None)

    # ------------------------------------------------------------------ render loop
    def start(self) -> None:
        """Start the render thread (idempotent)."""
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="cocarry-render", daemon=True)
        self._thread.start()

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the render thread and wait for it."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._thread = None

    def _loop(self) -> None:
        period = 1.0 / self.render_hz
        next_t = time.perf_counter()
        while not self._stop.is_set():
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                self.render_once()
            except Exception:  # keep rendering; the next snapshot may be fine
                self.frame_errors += 1
                if self.frame_errors < 5 or self.frame_errors % 100 == 0:
                    _LOG.exception("render frame failed (%d so far)", self.frame_errors)
            t1 = time.perf_counter()
            self.stats.frames += 1
            self.stats.costs_s.append(t1 - t0)
            self.stats.cpu_s.append(time.thread_time() - c0)
            self.stats.stamps.append(t1)
            next_t += period
            if next_t < t1 - period:  # far behind: do not try to catch up
                next_t = t1
            self._stop.wait(max(0.0, next_t - time.perf_counter()))

    def render_stats(self) -> dict[str, float]:
        """Render rate [Hz] and cost per frame over the last 300 frames.

        ``cost_*_ms`` is wall time per frame (includes waiting for the session's lock, the
        GIL and the CPU); ``cpu_mean_ms`` is the render thread's own CPU time per frame.
        """
        cpu = np.asarray(self.stats.cpu_s, dtype=float)
        costs = np.asarray(self.stats.costs_s, dtype=float)
        stamps = np.asarray(self.stats.stamps, dtype=float)
        rate = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 2 else 0.0
        return {
            "frames": float(self.stats.frames),
            "rate_hz": float(rate),
            "cost_mean_ms": float(costs.mean() * 1e3) if costs.size else 0.0,
            "cost_p95_ms": float(np.percentile(costs, 95) * 1e3) if costs.size else 0.0,
            "cpu_mean_ms": float(cpu.mean() * 1e3) if cpu.size else 0.0,
        }

    def render_once(self) -> None:
        """Render the latest snapshot once (the render thread calls this at ``render_hz``)."""
        snap = self.session.latest()
        self.last_snapshot = snap
        now = time.monotonic()
        if snap.model_version != self._model_version:
            if self.session.model.nq != snap.qpos.shape[0]:
                return  # the model was rebuilt again meanwhile: wait for a matching snapshot
            self._rebuild_renderer()
            self._model_version = snap.model_version
        if snap.qpos.shape[0] != self.renderer.model.nq:
            return
        alpha = float(snap.alpha) if math.isfinite(snap.alpha) else 0.0
        with self._lock, self.server.atomic():
            self.renderer.update(snap.qpos, snap.mocap_pos, alpha_rgb(alpha))
            self._update_overlays(snap, alpha)
            self._sync_gizmo(snap, now)
        self._sync_panel(snap)
        self._update_plots(snap, alpha, now)
        self._update_status(snap, now)
        self._show_notices(snap)

    def _update_overlays(self, snap: Snapshot, alpha: float) -> None:
        ee = np.asarray(snap.p_world_ee, dtype=float)
        f = snap.f_h_norm
        show_force = math.isfinite(f) and f * _FORCE_SCALE_M_N >= 0.01
        if self.force_arrow.visible != show_force:
            self.force_arrow.visible = show_force
        if show_force:
            self.force_arrow.points = _arrow(ee, snap.f_h, _FORCE_SCALE_M_N, 0.01)
        self.force_label.text = f"|F_H| = {f:.1f} N" if math.isfinite(f) else "|F_H| = ?"
        self.force_label.position = _xyz(ee + np.array([0.0, 0.0, 0.15]))
        target, hand = np.asarray(snap.p_world_target), np.asarray(snap.p_world_hand)
        if np.all(np.isfinite(target)) and np.all(np.isfinite(hand)):
            self.offset_line.points = np.stack([target, hand])[None].astype(np.float32)
        mid = self.renderer.object_midpoint()
        if mid is None:
            mid = (ee + np.asarray(snap.p_world_hand, dtype=float)) / 2
        self.alpha_label.text = f"{_ALPHA} = {alpha:.2f} ({snap.object_name}, {snap.controller})"
        self.alpha_label.position = _xyz(mid + np.array([0.0, 0.0, 0.25]))
        show = bool(self.arrows_checkbox.value)
        starts = {"v_h": np.asarray(snap.p_world_hand, float), "v_adm": ee, "v_d": ee}
        vecs = {"v_h": snap.v_h, "v_adm": snap.v_adm, "v_d": snap.v_d}
        for name, handle in self.vel_arrows.items():
            if handle.visible != show:
                handle.visible = show
            if show:
                handle.points = _arrow(starts[name], vecs[name], _VEL_SCALE_M_MS, 0.01)

    def _sync_gizmo(self, snap: Snapshot, now: float) -> None:
        """Move the gizmo to the session's target unless someone is dragging it."""
        for cid, t in list(self._dragging.items()):
            if now - t > 3.0:  # a client that vanished mid-drag must not freeze the gizmo
                self._dragging.pop(cid, None)
        if self._dragging or now - self._last_user_target_t < 0.5:
            return
        target = np.asarray(snap.p_world_target, dtype=float)
        if not np.all(np.isfinite(target)):
            return
        if float(np.linalg.norm(target - np.asarray(self.gizmo.position))) > 2e-3:
            self.gizmo.position = _xyz(target)

    def _sync_panel(self, snap: Snapshot) -> None:
        """Edge-triggered: when the session's state changes, show it in the panel."""
        if snap.object_name != self._snap_object:
            self._snap_object = snap.object_name
            if (
                snap.object_name in OBJECT_OPTIONS
                and self.object_dropdown.value != snap.object_name
            ):
                self._set_programmatically(self.object_dropdown, snap.object_name)
        d = snap.deformability
        if d != self._snap_deformability:
            self._snap_deformability = d
            if 0.0 <= d <= 1.0 and abs(float(self.deformability_slider.value) - d) > 1e-6:
                self._set_programmatically(self.deformability_slider, float(d))
        if snap.controller != self._snap_controller:
            self._snap_controller = snap.controller
            if (
                snap.controller in CONTROLLER_OPTIONS
                and self.controller_dropdown.value != snap.controller
            ):
                self._set_programmatically(self.controller_dropdown, snap.controller)
        if snap.paused != self._snap_paused:
            self._snap_paused = snap.paused
            self.pause_button.label = "Resume" if snap.paused else "Pause"
            self.pause_button.icon = (
                viser.Icon.PLAYER_PLAY if snap.paused else viser.Icon.PLAYER_PAUSE
            )

    def _update_plots(self, snap: Snapshot, alpha: float, now: float) -> None:
        if snap.step != self._last_step:
            if self._plot_t and snap.t_s < self._plot_t[-1]:  # reset: time restarted
                self._plot_t.clear()
                self._plot_alpha.clear()
                self._plot_force.clear()
            self._last_step = snap.step
            f = snap.f_h_norm
            self._plot_t.append(snap.t_s)
            self._plot_alpha.append(alpha)
            self._plot_force.append(f if math.isfinite(f) else 0.0)
            while self._plot_t and self._plot_t[0] < snap.t_s - _PLOT_WINDOW_S:
                self._plot_t.popleft()
                self._plot_alpha.popleft()
                self._plot_force.popleft()
        if now - self._last_plot_wall < 0.1 or not self._plot_t:
            return
        self._last_plot_wall = now
        t = np.asarray(self._plot_t, dtype=float)
        self.alpha_plot.data = (t, np.asarray(self._plot_alpha, dtype=float))
        self.force_plot.data = (t, np.asarray(self._plot_force, dtype=float))

    def _update_status(self, snap: Snapshot, now: float) -> None:
        if now - self._last_status_wall < 0.25:
            return
        self._last_status_wall = now
        st = self.render_stats()
        safety = snap.safety_state
        if safety != "ok" and snap.safety_reason:
            safety = f"⚠ **{safety}**: {snap.safety_reason}"
        elif safety != "ok":
            safety = f"⚠ **{safety}**"
        rtf_text = f"{snap.rtf:.2f}"
        if snap.rtf and snap.rtf < 0.9 * self._speed_factor():
            rtf_text = f"⚠ {rtf_text} (slower than requested)"
        lines = [
            f"**RTF** {rtf_text} · **control** {snap.control_rate_hz:.0f} Hz · "
            f"**render** {st['rate_hz']:.0f} Hz",
            f"**safety** {safety}" + (" · **PAUSED**" if snap.paused else ""),
            f"t = {snap.t_s:.1f} s · {_ALPHA} = {snap.alpha:.2f} · |F_H| = {snap.f_h_norm:.1f} N",
        ]
        auto = int(getattr(snap, "auto_resets", 0))
        if auto:  # divergences and failed steps the session recovered from by itself
            lines[1] += f" · ⚠ **auto-resets** {auto}"
        text = _fixed_height_markdown(lines)
        if self.status.content != text:
            self.status.content = text

    def _speed_factor(self) -> float:
        return SPEED_OPTIONS.get(str(self.speed_dropdown.value), 1.0)

    def _show_notices(self, snap: Snapshot) -> None:
        count = int(getattr(snap, "notice_count", 0))
        if count <= self._seen_notices:
            self._seen_notices = min(self._seen_notices, count)
            return
        fresh: Sequence[str] = snap.notices[-(count - self._seen_notices) :]
        self._seen_notices = count
        for text in fresh[-3:]:
            for client in self.server.get_clients().values():
                try:
                    client.add_notification("cocarry", text, auto_close_seconds=5.0)
                except Exception:  # a client that just left
                    _LOG.debug("notification to a leaving client failed", exc_info=True)
