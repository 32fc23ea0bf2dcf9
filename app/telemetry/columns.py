"""Rerun data as Arrow columns: one chunk per entity and send, and the scalar entities' layout.

Rerun's cost is per chunk (~0.1 ms of CPU here with its encoder/writer threads, ~1.7 kB of
schema in a file), hardly per value: a batch of rows sent as one chunk per entity with the
SDK's lowest-level call (``send_arrow_chunk``) is ~40x cheaper than one ``log`` call per
scalar and ~3x cheaper than one ``send_columns`` call per entity (measured here). So each
vector is one multi-series entity, and :func:`scalar_layout` says which step-log columns
(:data:`~cocarry.app.core.steplog.COLUMN`) feed which entity's series.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import pyarrow as pa
import rerun.archetypes as rra
import rerun_bindings as bindings
from rerun.recording_stream import RecordingStream

from ...scenes.robot import ROBOT_JOINTS
from ..core.steplog import COLUMN
from . import blueprint as bp

__all__ = [
    "ALPHA_DEFORMABLE_RGB",
    "ALPHA_RIGID_RGB",
    "N_EXT",
    "Columns",
    "ScalarEntity",
    "alpha_rgba_u32",
    "extend",
    "rgba_u32",
    "scalar_columns",
    "scalar_layout",
]

ALPHA_RIGID_RGB = (40, 110, 230)
"""The object's colour at alpha 0 (rigid blue), in rerun and in the viser scene."""
ALPHA_DEFORMABLE_RGB = (245, 140, 20)
"""The object's colour at alpha 1 (deformable orange), in rerun and in the viser scene."""


# ------------------------------------------------------------------------------ colours
def rgba_u32(rgb: Sequence[float] | np.ndarray, alpha: float = 1.0) -> int:
    """``rgb`` (0..255 each, clipped) and ``alpha`` (0..1) packed as rerun's RGBA u32."""
    r, g, b = (round(min(255.0, max(0.0, float(c)))) for c in rgb[:3])
    a = round(255 * min(1.0, max(0.0, alpha)))
    return (r << 24) | (g << 16) | (b << 8) | a


_ALPHA_RGB0 = np.array(ALPHA_RIGID_RGB, dtype=float)
_ALPHA_RGB1 = np.array(ALPHA_DEFORMABLE_RGB, dtype=float)


def alpha_rgba_u32(alphas: np.ndarray) -> np.ndarray:
    """The object's colour for each alpha (rigid blue 0 ... deformable orange 1), opaque,
    Shape (n,) uint32; non-finite alphas count as 0."""
    a = np.nan_to_num(np.asarray(alphas, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
    a = np.clip(a, 0.0, 1.0)[:, None]
    rgb = np.clip(np.round(_ALPHA_RGB0 + a * (_ALPHA_RGB1 - _ALPHA_RGB0)), 0, 255)
    rgb = rgb.astype(np.uint32)
    return (rgb[:, 0] << 24) | (rgb[:, 1] << 16) | (rgb[:, 2] << 8) | np.uint32(255)


# ------------------------------------------------------------------------ arrow columns
_DESCRIPTORS: dict[str, tuple[Any, pa.ListType]] = {}


def _descriptor(component: str) -> tuple[Any, pa.ListType]:
    """Rerun's descriptor and Arrow (list) type of the component ``Archetype:field``."""
    if not _DESCRIPTORS:
        zero3, quat = [[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0, 1.0]]
        templates = (
            rra.Scalars.columns(scalars=[0.0]),
            rra.Capsules3D.columns(
                lengths=[1.0], radii=[1.0], translations=zero3, quaternions=quat, colors=[0]
            ),
            rra.Arrows3D.columns(origins=zero3, vectors=zero3),
            rra.Boxes3D.columns(centers=zero3, quaternions=quat),
            rra.Cylinders3D.columns(centers=zero3, quaternions=quat),
            rra.Ellipsoids3D.columns(centers=zero3, quaternions=quat),
            rra.Points3D.columns(positions=zero3),
        )
        for columns in templates:
            for column in columns:
                descriptor = column.component_descriptor()
                _DESCRIPTORS[str(descriptor)] = (descriptor, column.as_arrow_array().type)
    return _DESCRIPTORS[component]


class Columns:
    """Columns of any number of entities over the same rows (control steps).

    Each entity becomes one rerun chunk, sent with the SDK's lowest-level call
    (``send_arrow_chunk``: Arrow arrays in, no per-field metadata to parse; measured ~35 %
    cheaper than a record batch through ``rerun.chunk.Chunk``). Every component column
    holds one value or ``per_row`` values per row.
    """

    def __init__(self, steps: np.ndarray, dt_ns: int, root: str = "") -> None:
        steps = np.asarray(steps, dtype=np.int64)
        self.n = len(steps)
        self.root = root
        """Prefix of every entity path (``/twin``: the twin world's tree, :mod:`.twin`)."""
        self.timelines = {
            bp.STEP_TIMELINE: pa.array(steps),
            bp.TIME_TIMELINE: pa.array((steps * dt_ns).astype("m8[ns]")),  # 3x faster
        }
        self.entities: dict[str, dict[Any, pa.Array]] = {}
        self._offsets: dict[int, pa.Array] = {}

    def _add(self, entity: str, component: str, inner: pa.Array, per_row: int | None) -> None:
        descriptor, list_type = _descriptor(component)
        k = 1 if per_row is None else per_row
        offsets = self._offsets.get(k)
        if offsets is None:
            offsets = self._offsets[k] = pa.array(np.arange(0, self.n * k + 1, k, dtype=np.int32))
        array = pa.ListArray.from_arrays(offsets, inner, type=list_type)
        self.entities.setdefault(self.root + entity, {})[descriptor] = array

    def scalars(self, entity: str, values: np.ndarray) -> None:
        """``values`` Shape (n,) (one series) or (n, k) (k series)."""
        v = np.asarray(values, dtype=np.float64)
        self._add(
            entity, "Scalars:scalars", pa.array(v.ravel()), None if v.ndim == 1 else v.shape[1]
        )

    def vectors(
        self, entity: str, component: str, values: np.ndarray, per_row: int | None = None
    ) -> None:
        """Fixed-size float32 vectors (3 or 4), Shape (n * per_row, size): one or ``per_row``."""
        _, list_type = _descriptor(component)
        flat = pa.array(np.asarray(values, dtype=np.float32).ravel())
        inner = pa.FixedSizeListArray.from_arrays(flat, type=list_type.value_type)
        self._add(entity, component, inner, per_row)

    def flat(
        self, entity: str, component: str, values: np.ndarray, per_row: int | None = None
    ) -> None:
        """Scalar components (float32 lengths/radii, uint32 colours): one or ``per_row``."""
        _, list_type = _descriptor(component)
        value_type = list_type.value_type
        # Cast in numpy first: pyarrow's own cast (e.g. float64 -> float32) is ~10x slower.
        flat = np.asarray(values, dtype=value_type.to_pandas_dtype())
        self._add(entity, component, pa.array(flat, type=value_type), per_row)

    def send(self, rec: RecordingStream) -> int:
        """Send one chunk per entity to ``rec``; returns the number of chunks."""
        if self.n == 0:
            return 0
        native = rec.to_native()
        for entity, components in self.entities.items():
            bindings.send_arrow_chunk(
                entity, timelines=self.timelines, components=components, recording=native
            )
        return len(self.entities)


# ------------------------------------------------------------------------- scalar layout
_C = COLUMN
_N_CH = len(COLUMN)
_F_NORM = _N_CH  # derived columns appended after the step log's channels
_BASE_SPEED = _N_CH + 1
N_EXT = _N_CH + 2
"""Columns of an extended step-log row: the channels, then ``|F_H|`` and the base speed."""


@dataclasses.dataclass(frozen=True)
class ScalarEntity:
    """One scalar entity (multi-series) and where its series come from."""

    entity: str
    cols: list[int]
    """Columns of the extended step-log row (see :func:`extend`), one per series."""
    names: list[str]
    colours: list[int] | None
    """RGBA as u32, one per series; None: the viewer's."""
    fast: bool
    """Sent to the live viewer every ``live_period_s`` (the always visible plots of the
    default blueprint: alpha, ``F_H``, the velocities); the others go with the 3D frames."""


_RED, _GREEN, _BLUE, _WHITE = (
    rgba_u32((230, 60, 60)),
    rgba_u32((60, 190, 90)),
    rgba_u32((70, 130, 240)),
    rgba_u32((225, 225, 225)),
)
_FAST_ENTITIES = (bp.ALPHA, bp.F_H, *(bp.velocity_entity(v) for v in bp.VELOCITIES))


def _shade(rgb: tuple[int, int, int], f: float) -> tuple[int, int, int]:
    r, g, b = (round(c * f) for c in rgb)
    return (r, g, b)


def scalar_layout() -> list[ScalarEntity]:
    """Every scalar entity: columns of the extended row, series names, colours, live tier."""
    xyz = ["x", "y", "z"]
    rgb3 = [_RED, _GREEN, _BLUE]
    out: list[tuple[str, list[int], list[str], list[int] | None]] = [
        (bp.ALPHA, [_C["alpha"]], ["alpha"], [rgba_u32(ALPHA_DEFORMABLE_RGB)]),
        (
            bp.F_H,
            [_C["f_x"], _C["f_y"], _C["f_z"], _F_NORM],
            ["F_H x", "F_H y", "F_H z", "|F_H|"],
            [*rgb3, _WHITE],
        ),
    ]
    for v in bp.VELOCITIES:
        out.append(
            (
                bp.velocity_entity(v),
                [_C[f"{v}_{axis}"] for axis in bp.AXES],
                [f"{v} {axis}" for axis in bp.AXES],
                [rgba_u32(_shade(bp.VELOCITY_RGB[v], f)) for f in (1.0, 0.75, 0.5)],
            )
        )
    dark3 = [rgba_u32((150, 40, 40)), rgba_u32((40, 120, 60)), rgba_u32((40, 80, 160))]
    out += [
        (bp.X_D, [_C[f"x_d_{a}"] for a in xyz], [f"x_d {a}" for a in xyz], rgb3),
        (bp.X_EE, [_C[f"x_ee_{a}"] for a in xyz], [f"x_ee {a}" for a in xyz], dark3),
        (
            bp.BASE,
            [_C["base_x"], _C["base_y"], _C["base_yaw"], _BASE_SPEED],
            ["x [m]", "y [m]", "yaw [rad]", "speed (cmd) [m/s]"],
            [*rgb3, _WHITE],
        ),
        (bp.QDOT, [_C[f"qdot_{i}"] for i in range(9)], [f"qdot {j}" for j in ROBOT_JOINTS], None),
        (
            bp.STATUS,
            [_C["qp_ok"], _C["safety"]],
            ["QP ok (1)", "safety (0 ok, 1 clamped, 2 stop, 3 QP failed)"],
            [_GREEN, _RED],
        ),
        (bp.F_ARM, [_C[f"human_f_{a}"] for a in xyz], [f"f_arm {a}" for a in xyz], rgb3),
    ]
    return [ScalarEntity(e, c, n, rgb, e in _FAST_ENTITIES) for e, c, n, rgb in out]


def extend(rows: np.ndarray) -> np.ndarray:
    """Step-log rows with the derived columns appended, Shape (n, N_EXT)."""
    ext = np.empty((len(rows), N_EXT))
    ext[:, :_N_CH] = rows
    ext[:, _F_NORM] = np.linalg.norm(rows[:, _C["f_x"] : _C["f_z"] + 1], axis=1)
    ext[:, _BASE_SPEED] = np.hypot(rows[:, _C["qdot_0"]], rows[:, _C["qdot_1"]])
    return ext


def scalar_columns(
    blocks: list[np.ndarray], layout: list[ScalarEntity], dt_ns: int, root: str = ""
) -> Columns:
    """Columns of ``layout``'s entities over the extended rows ``blocks`` (in order).

    Args:
        blocks: Extended step-log rows (:func:`extend`), Shape (n_i, N_EXT) each.
        layout: The entities to fill (a subset of :func:`scalar_layout`).
        dt_ns: Control period [ns] (the ``sim_time`` timeline is ``step * dt_ns``).
        root: Prefix of the entity paths (``""``: the session's, ``/twin``: the twin's).
    """
    ext = np.concatenate(blocks) if len(blocks) > 1 else blocks[0]
    cols = Columns(ext[:, _C["step"]].astype(np.int64), dt_ns, root)
    for e in layout:
        cols.scalars(e.entity, ext[:, e.cols[0]] if len(e.cols) == 1 else ext[:, e.cols])
    return cols
