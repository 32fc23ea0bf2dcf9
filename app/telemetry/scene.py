"""What every output gets once, as static data: the view, the series' names and colours, the
geoms' shapes, the arrows' and points' style and the paper's track (world frame, z up)."""

from __future__ import annotations

import numpy as np
import rerun.archetypes as rra
from rerun.recording_stream import RecordingStream

from . import blueprint as bp
from .columns import ScalarEntity
from .kinematics import Kinematics

__all__ = ["FORCE_RGB", "send_shapes", "send_static", "send_world_static"]

FORCE_RGB = (220, 30, 30)
"""Colour of the ``F_H`` arrow."""
_TRACK_RGB = (90, 160, 90)
_CENTRELINE_RGB = (40, 110, 40)
_CENTRELINE_Z_M = 0.005
"""Height of the track's square drawn on the floor [m]."""


def send_shapes(rec: RecordingStream, kin: Kinematics, root: str = "") -> None:
    """The sizes and colours of the robot's and the human's geoms (per-frame poses aside),
    under ``root`` (``""``: the session's tree, ``/twin``: the twin world's)."""
    for group in kin.groups:
        rec.log(root + group.entity, group.static, static=True)


def send_static(
    rec: RecordingStream,
    layout: list[ScalarEntity],
    kin: Kinematics | None,
    track: np.ndarray | None,
) -> None:
    """Everything static of one output.

    Args:
        rec: The output's stream.
        layout: The scalar entities (series names and colours).
        kin: The current model's geoms; None: no shapes yet (sent when the model is known).
        track: The paper's path [m], Shape (n, 3); None or fewer than 2 points: no track.
    """
    rec.log("/", rra.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    send_world_static(rec, layout, kin)
    if track is not None and len(track) >= 2:
        _send_track(rec, np.asarray(track, dtype=float))


def send_world_static(
    rec: RecordingStream,
    layout: list[ScalarEntity],
    kin: Kinematics | None,
    root: str = "",
    rtf_name: str = "RTF",
) -> None:
    """The static content of one world's tree under ``root``: series names and colours, geom
    shapes (``kin``; None: later), the object's, arrows' and ``x_d``'s style."""
    for e in layout:
        colors = None if e.colours is None else np.array(e.colours, dtype=np.uint32)
        rec.log(root + e.entity, rra.SeriesLines(names=e.names, colors=colors), static=True)
    rec.log(root + bp.RTF, rra.SeriesLines(names=[rtf_name]), static=True)
    if kin is not None:
        send_shapes(rec, kin, root)
    rec.log(root + bp.OBJECT, rra.Capsules3D.from_fields(fill_mode="solid"), static=True)
    rec.log(
        root + bp.F_H_ARROW,
        rra.Arrows3D.from_fields(colors=[FORCE_RGB], radii=[0.012]),
        static=True,
    )
    rec.log(
        root + bp.VELOCITY_ARROWS,
        rra.Arrows3D.from_fields(
            colors=[bp.VELOCITY_RGB[v] for v in bp.VELOCITIES], radii=[0.007],
            labels=list(bp.VELOCITIES), show_labels=False,
        ),
        static=True,
    )  # fmt: skip
    rec.log(
        root + bp.X_D_POINT,
        rra.Points3D.from_fields(colors=[(250, 250, 250)], radii=[0.015]),
        static=True,
    )


def _send_track(rec: RecordingStream, pts: np.ndarray) -> None:
    """The path as the hand traces it, and its square (from the third point on) on the floor."""
    floor = pts[2:].copy() if len(pts) > 3 else pts.copy()
    floor[:, 2] = _CENTRELINE_Z_M
    rec.log(
        f"{bp.TRACK}/path",
        rra.LineStrips3D([pts], colors=[_TRACK_RGB], radii=[0.004]),
        static=True,
    )
    rec.log(
        f"{bp.TRACK}/centreline",
        rra.LineStrips3D([floor], colors=[_CENTRELINE_RGB], radii=[0.008]),
        static=True,
    )
