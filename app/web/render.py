"""Every visible MuJoCo geom as a handful of viser batched meshes, posed from snapshots.

:class:`GeomRenderer` draws the session's world in the demo's 3D view: one batched mesh per
(unit shape, kind), posed by forward kinematics on the renderer's own ``MjData`` so the
session's data is never touched. Only changed positions, orientations and colours are sent.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import mujoco
import numpy as np
import trimesh
import viser

__all__ = ["GeomRenderer"]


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
        opacity: Draw every batch translucent at this opacity, without shadows (a ghost of
            the world); None: opaque, except the ``ghost`` geoms.
    """

    def __init__(
        self, scene: viser.SceneApi, model: Any, root: str = "/mj", opacity: float | None = None
    ) -> None:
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
            translucent = kind == "ghost" or opacity is not None
            batch.handle = scene.add_batched_meshes_simple(
                f"{root}/{kind}_{shape}",
                verts,
                faces,
                batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
                batched_positions=np.zeros((n, 3)),
                batched_scales=np.asarray(batch.scales, dtype=np.float32),
                batched_colors=np.asarray(batch.colors, dtype=np.uint8),
                batched_opacities=(
                    np.asarray(batch.opacities, dtype=np.float32) if kind == "ghost" else None
                ),
                opacity=(1.0 if opacity is None else opacity) if translucent else None,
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
