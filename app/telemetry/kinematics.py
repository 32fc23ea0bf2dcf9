"""The 3D scene as rerun columns: forward kinematics of snapshots on a private ``MjData``.

A :class:`Frame` is one snapshot to draw; :class:`Kinematics` turns a batch of frames into the
3D entities' columns (geoms as instance poses per owner, the object's capsules coloured by
alpha, the ``F_H`` and velocity arrows, ``x_d``, the RTF). Poses are computed once per frame,
however many outputs send it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
import rerun.archetypes as rra

from ..core.snapshot import Snapshot
from . import blueprint as bp
from .columns import Columns, alpha_rgba_u32, rgba_u32

__all__ = [
    "FORCE_SCALE_M_N",
    "N_FRAME_VALUES",
    "VEL_SCALE_M_MS",
    "Frame",
    "Kinematics",
    "frame_values",
]

FORCE_SCALE_M_N = 0.02
"""Length of the ``F_H`` arrow per newton [m/N] (the viser arrows' 10 N -> 0.2 m)."""
VEL_SCALE_M_MS = 1.0
"""Length of the velocity arrows per m/s [m per m/s]."""
_ARROW_SCALES = np.array([FORCE_SCALE_M_N, VEL_SCALE_M_MS, VEL_SCALE_M_MS, VEL_SCALE_M_MS])
N_FRAME_VALUES = 23
"""Values of a frame besides the geoms (see :func:`frame_values`)."""

_SHAPES = {
    # kind -> (archetype, position component, rotation component)
    "boxes": ("Boxes3D", "Boxes3D:centers", "Boxes3D:quaternions"),
    "cylinders": ("Cylinders3D", "Cylinders3D:centers", "Cylinders3D:quaternions"),
    "capsules": ("Capsules3D", "Capsules3D:translations", "Capsules3D:quaternions"),
    "spheres": ("Ellipsoids3D", "Ellipsoids3D:centers", "Ellipsoids3D:quaternions"),
}
_KINDS = {
    mujoco.mjtGeom.mjGEOM_BOX: "boxes",
    mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinders",
    mujoco.mjtGeom.mjGEOM_CAPSULE: "capsules",
    mujoco.mjtGeom.mjGEOM_SPHERE: "spheres",
    mujoco.mjtGeom.mjGEOM_ELLIPSOID: "spheres",
}


@dataclasses.dataclass
class Frame:
    """One 3D frame: a snapshot and, once computed (at the first send that needs it, shared by
    every output), the world poses of the drawn geoms."""

    snap: Snapshot
    values: np.ndarray
    """The frame's vectors and scalars (see :func:`frame_values`), Shape (N_FRAME_VALUES,)."""
    pos: np.ndarray | None = None
    """Geom positions (capsules: their start) [m], float32, Shape (n_geoms, 3)."""
    quat: np.ndarray | None = None
    """Geom orientations, xyzw, float32, Shape (n_geoms, 4)."""


def frame_values(snap: Snapshot) -> np.ndarray:
    """What a 3D frame draws besides the geoms, Shape (23,): end-effector [m] (0:3), ``F_H``
    [N] (3:6), ``v_h``, ``v_adm``, ``v_d`` [m/s] (6:15), hand [m] (15:18), ``x_d`` [m]
    (18:21), alpha (21), RTF (22)."""
    out = np.empty(N_FRAME_VALUES)
    out[0:3] = snap.p_world_ee
    out[3:6] = snap.f_h
    out[6:9] = snap.v_h
    out[9:12] = snap.v_adm
    out[12:15] = snap.v_d
    out[15:18] = snap.p_world_hand
    out[18:21] = snap.p_world_d
    out[21] = snap.alpha
    out[22] = snap.rtf
    return out


def _right_mul_matrices(b: np.ndarray) -> np.ndarray:
    """``M[i]`` with ``q (x) b[i] = M[i] @ q`` for wxyz quaternions, Shape (n, 4, 4)."""
    w, x, y, z = np.asarray(b, dtype=float).T
    return np.stack(
        [
            np.stack([w, -x, -y, -z], axis=1),
            np.stack([x, w, z, -y], axis=1),
            np.stack([y, -z, w, x], axis=1),
            np.stack([z, y, -x, w], axis=1),
        ],
        axis=1,
    )


def _arrows(vectors: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """Arrow vectors ``vectors * scales`` clipped to 1 m, non-finite ones zero, Shape (n, 3)."""
    v = np.asarray(vectors, dtype=float) * scales[:, None]
    v[~np.isfinite(v).all(axis=1)] = 0.0
    n = np.linalg.norm(v, axis=1)
    long = n > 1.0
    v[long] /= n[long, None]
    return v


@dataclasses.dataclass
class ShapeGroup:
    """The visible geoms of one owner (robot, human) and one primitive kind.

    All kinds of an owner share its entity (``/mj/robot``: Boxes3D, Cylinders3D and
    Capsules3D side by side), so each owner costs one rerun chunk per send.
    """

    entity: str
    kind: str
    geoms: np.ndarray
    half_len: np.ndarray
    """Capsules: half-length [m] (rerun's capsule starts at its origin, MuJoCo's is centred)."""
    static: Any
    """The archetype with the sizes and colours (logged once, static)."""


class Kinematics:
    """Forward kinematics of a model on a private ``MjData`` (never the session's).

    Every visible geom (group < 3, not a plane, not transparent) is drawn: the object's
    capsules (bodies ``obj_*``) as ``/mj/object``, the others by owner (``human*`` bodies:
    ``/mj/human``, the rest: ``/mj/robot``), one archetype per primitive on the owner's entity:
    sizes and colours static, world poses per frame (instance poses; one entity per owner
    instead of one per link keeps rerun's per-chunk cost down).
    """

    def __init__(self, model: Any) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        m = model
        members, obj_geoms = self._visible_geoms()
        self.groups = [
            self._group(f"{bp.MJ}/{owner}", kind, np.array(ids, dtype=int))
            for (owner, kind), ids in sorted(members.items())
        ]
        self.signature = tuple((g.entity, g.kind, len(g.geoms)) for g in self.groups)
        """Entities, kinds and geom counts: another signature needs other static shapes."""
        self.obj_geoms = np.array(obj_geoms, dtype=int)
        self.obj_half = m.geom_size[self.obj_geoms, 1].copy()
        self.obj_radius = m.geom_size[self.obj_geoms, 0].astype(np.float32)
        self.obj_length = (2.0 * self.obj_half).astype(np.float32)
        self._all = np.concatenate([self.obj_geoms, *[g.geoms for g in self.groups]]).astype(int)
        self._all_body = m.geom_bodyid[self._all].copy()
        self._geom_rmul = _right_mul_matrices(m.geom_quat[self._all])
        self._half_all = np.concatenate([self.obj_half, *[g.half_len for g in self.groups]])

    def _visible_geoms(self) -> tuple[dict[tuple[str, str], list[int]], list[int]]:
        """The drawn geoms: by (owner, kind), and the object's capsules."""
        m = self.model
        members: dict[tuple[str, str], list[int]] = {}
        obj_geoms: list[int] = []
        for g in range(m.ngeom):
            gtype = int(m.geom_type[g])
            if int(m.geom_group[g]) >= 3 or gtype not in _KINDS or self._rgba(g)[3] <= 0.01:
                continue  # collision geoms, planes (the viewer has its own grid), meshes
            body = int(m.geom_bodyid[g])
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body) or ""
            if name.startswith("obj_"):
                if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
                    obj_geoms.append(g)
                continue
            owner = "human" if name.startswith("human") else "robot"
            members.setdefault((owner, _KINDS[gtype]), []).append(g)
        return members, obj_geoms

    def _rgba(self, g: int) -> np.ndarray:
        m = self.model
        matid = int(m.geom_matid[g])
        return np.asarray(m.mat_rgba[matid] if matid >= 0 else m.geom_rgba[g], dtype=float)

    def _group(self, entity: str, kind: str, geoms: np.ndarray) -> ShapeGroup:
        m = self.model
        size = m.geom_size[geoms]
        colours = np.array(
            [rgba_u32(self._rgba(g)[:3] * 255.0, float(self._rgba(g)[3])) for g in geoms],
            dtype=np.uint32,
        )
        half_len = np.zeros(len(geoms))
        if kind == "boxes":
            static: Any = rra.Boxes3D(half_sizes=size[:, :3], colors=colours, fill_mode="solid")
        elif kind == "spheres":
            spheres = m.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_SPHERE
            half = np.where(spheres[:, None], size[:, [0, 0, 0]], size[:, :3])
            static = rra.Ellipsoids3D(half_sizes=half, colors=colours, fill_mode="solid")
        elif kind == "cylinders":
            static = rra.Cylinders3D(
                lengths=2 * size[:, 1], radii=size[:, 0], colors=colours, fill_mode="solid"
            )
        else:
            half_len = size[:, 1].copy()
            static = rra.Capsules3D(
                lengths=2 * size[:, 1], radii=size[:, 0], colors=colours, fill_mode="solid"
            )
        return ShapeGroup(entity, kind, geoms, half_len, static)

    def poses(self, frames: Sequence[Frame]) -> int:
        """Forward kinematics of the frames without poses yet (sets ``pos``/``quat``).

        Returns:
            The number of frames computed.
        """
        todo = [f for f in frames if f.pos is None]
        if not todo:
            return 0
        d, m = self.data, self.model
        K = len(todo)
        # Whole contiguous arrays per frame (cheap copies); the geoms are picked once after.
        xquat = np.empty((K, m.nbody, 4))
        xpos = np.empty((K, m.ngeom, 3))
        xmat = np.empty((K, m.ngeom, 9))
        for k, frame in enumerate(todo):
            snap = frame.snap
            d.qpos[:] = snap.qpos
            if m.nmocap:
                d.mocap_pos[:] = np.asarray(snap.mocap_pos, dtype=float).reshape(m.nmocap, 3)
            mujoco.mj_kinematics(m, d)
            xquat[k] = d.xquat
            xpos[k] = d.geom_xpos
            xmat[k] = d.geom_xmat
        ids = self._all
        # World quaternion of each geom (body (x) geom) as xyzw; capsules start at one end.
        body_quat = xquat[:, self._all_body]
        quat = np.einsum("nij,knj->kni", self._geom_rmul, body_quat)[..., [1, 2, 3, 0]]
        pos = xpos[:, ids] - xmat[:, ids][..., [2, 5, 8]] * self._half_all[None, :, None]
        quat32, pos32 = quat.astype(np.float32), pos.astype(np.float32)
        for k, frame in enumerate(todo):
            frame.pos, frame.quat = pos32[k], quat32[k]
        return K

    def frame_columns(self, frames: Sequence[Frame], cols: Columns) -> int:
        """All 3D entities of the frames as columns (K = len(frames)); poses computed once.

        Returns:
            The number of frames whose poses were computed now (see :meth:`poses`).
        """
        computed = self.poses(frames)
        K, n_obj = len(frames), len(self.obj_geoms)
        v = np.array([f.values for f in frames])  # (K, N_FRAME_VALUES)
        pos32 = np.stack([f.pos for f in frames if f.pos is not None])
        quat32 = np.stack([f.quat for f in frames if f.quat is not None])
        k0 = n_obj
        for group in self.groups:
            n = len(group.geoms)
            pos_c, rot_c = _SHAPES[group.kind][1:]
            cols.vectors(group.entity, pos_c, pos32[:, k0 : k0 + n].reshape(-1, 3), n)
            cols.vectors(group.entity, rot_c, quat32[:, k0 : k0 + n].reshape(-1, 4), n)
            k0 += n
        if n_obj:
            obj = bp.OBJECT
            cols.vectors(obj, "Capsules3D:translations", pos32[:, :n_obj].reshape(-1, 3), n_obj)
            cols.vectors(obj, "Capsules3D:quaternions", quat32[:, :n_obj].reshape(-1, 4), n_obj)
            cols.flat(obj, "Capsules3D:lengths", np.tile(self.obj_length, K), n_obj)
            cols.flat(obj, "Capsules3D:radii", np.tile(self.obj_radius, K), n_obj)
            cols.flat(obj, "Capsules3D:colors", alpha_rgba_u32(v[:, 21]))
        self._vector_columns(v, cols)
        return computed

    @staticmethod
    def _vector_columns(v: np.ndarray, cols: Columns) -> None:
        """The arrows (``F_H`` at the EE, ``v_h`` at the hand, ``v_adm``/``v_d`` at the EE),
        ``x_d`` and the RTF of frames with values ``v``, Shape (K, N_FRAME_VALUES)."""
        K = len(v)
        ee, hand = v[:, 0:3], v[:, 15:18]
        vecs = _arrows(v[:, 3:15].reshape(-1, 3), np.tile(_ARROW_SCALES, K)).reshape(K, 4, 3)
        cols.vectors(bp.F_H_ARROW, "Arrows3D:origins", ee)
        cols.vectors(bp.F_H_ARROW, "Arrows3D:vectors", vecs[:, 0])
        origins = np.stack([hand, ee, ee], axis=1).reshape(-1, 3)
        cols.vectors(bp.VELOCITY_ARROWS, "Arrows3D:origins", origins, 3)
        cols.vectors(bp.VELOCITY_ARROWS, "Arrows3D:vectors", vecs[:, 1:].reshape(-1, 3), 3)
        cols.vectors(bp.X_D_POINT, "Points3D:positions", v[:, 18:21])
        cols.scalars(bp.RTF, v[:, 22])
