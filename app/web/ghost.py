"""The twin world drawn as a translucent ghost in the demo's 3D view.

:class:`Ghost` draws a second :class:`~cocarry.app.web.render.GeomRenderer` (robot, object,
human hand) under its own scene root ``/twin``, every batch at :data:`GHOST_OPACITY` and
without shadows, with a label naming the twin. Overlaid, the ghost sits where the twin world
is; offset, the root frame moves it :data:`SIDE_OFFSET_M` along the world's y axis (sideways
to the carrying direction) so both robots are visible. It is rebuilt when the twin's
``model_version`` or the pair's ``version`` changes and removed when no twin is attached.
Every node is declared in the panel's :class:`~cocarry.app.web.reveal.Elements` as
:attr:`~cocarry.app.web.reveal.Reveals.CONTROLLER` (the twin's label names a controller or an
object, and the study must never show a second world).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import viser

from ..core.snapshot import Snapshot
from .overlays import alpha_rgb, as_xyz
from .render import GeomRenderer
from .reveal import Elements, Reveals

__all__ = ["GHOST_OPACITY", "GHOST_ROOT", "PLACEMENTS", "SIDE_OFFSET_M", "Ghost"]

GHOST_ROOT = "/twin"
"""Scene root of the ghost."""
GHOST_OPACITY = 0.4
"""Opacity of every ghost mesh [0-1]."""
SIDE_OFFSET_M = (0.0, 1.6, 0.0)
"""Where an offset ghost is drawn relative to its world [m], Shape (3,): beside the leader,
clear of the object's sideways moves (the track's square is 0.5 m wide)."""
PLACEMENTS = ("offset sideways", "overlaid")
"""Ghost placements offered in the panel."""


class Ghost:
    """The twin world's geoms under :data:`GHOST_ROOT` (call :meth:`sync` each frame).

    Args:
        scene: The demo's scene.
        elements: The panel's registry; every node is declared there while it exists.
    """

    def __init__(self, scene: viser.SceneApi, elements: Elements) -> None:
        self._scene = scene
        self._elements = elements
        self.renderer: GeomRenderer | None = None
        self._root: Any = None
        self._group: Any = None
        self._label: Any = None
        self._key: tuple[int, int, int] | None = None  # (id(twin), pair version, model version)
        self.offset_m = np.zeros(3)
        self.builds = 0
        """How often the ghost was (re)built."""

    @property
    def shown(self) -> bool:
        """Whether a ghost is drawn."""
        return self.renderer is not None

    def sync(
        self, twin: Any, pair_version: int, snap: Snapshot | None, offset: bool, label: str
    ) -> None:
        """Draw ``twin`` at ``snap`` (rebuilt if it changed), or remove the ghost.

        Args:
            twin: The twin session (``model`` and ``latest()``), or None: no ghost.
            pair_version: The pair's :attr:`~cocarry.app.core.twin.TwinPair.version`.
            snap: The twin's snapshot to show (None: remove).
            offset: Offset sideways by :data:`SIDE_OFFSET_M` (else overlaid).
            label: The ghost's label, e.g. ``twin: admittance, partial``.
        """
        if twin is None or snap is None:
            self.remove()
            return
        key = (id(twin), pair_version, snap.model_version)
        if key != self._key:
            model = twin.model
            if model.nq != snap.qpos.shape[0]:
                return  # the model was rebuilt again meanwhile: wait for a matching snapshot
            self.remove()
            self._build(model)
            self._key = key
        renderer = self.renderer
        if renderer is None or snap.qpos.shape[0] != renderer.model.nq:
            return
        alpha = float(snap.alpha) if math.isfinite(snap.alpha) else 0.0
        renderer.update(snap.qpos, snap.mocap_pos, alpha_rgb(alpha))
        self._place(np.asarray(SIDE_OFFSET_M if offset else (0.0, 0.0, 0.0), dtype=float))
        self._show_label(snap, label)

    def _build(self, model: Any) -> None:
        scene, add = self._scene, self._elements.add
        self._root = add(
            "twin/root", scene.add_frame(GHOST_ROOT, show_axes=False), reveals=Reveals.CONTROLLER
        )
        self.offset_m = np.zeros(3)
        self._group = add(
            "twin/group_mj",
            scene.add_frame(f"{GHOST_ROOT}/mj", show_axes=False),
            reveals=Reveals.CONTROLLER,
        )
        self.renderer = GeomRenderer(scene, model, root=f"{GHOST_ROOT}/mj", opacity=GHOST_OPACITY)
        for batch in self.renderer.batches.values():
            if batch.handle is None:
                continue
            add(f"twin/mj/{batch.kind}_{batch.shape}", batch.handle, reveals=Reveals.CONTROLLER)
        self._label = add(
            "twin/label",
            scene.add_label(f"{GHOST_ROOT}/label", "twin", position=(1.5, 0.0, 1.5)),
            reveals=Reveals.CONTROLLER,
        )
        self.builds += 1

    def _place(self, offset_m: np.ndarray) -> None:
        if self._root is not None and not np.array_equal(offset_m, self.offset_m):
            self._root.position = as_xyz(offset_m)
            self.offset_m = offset_m

    def _show_label(self, snap: Snapshot, label: str) -> None:
        if self._label is None:
            return
        text = f"{label} · \u03b1 = {snap.alpha:.2f}"
        if self._label.text != text:
            self._label.text = text
        renderer = self.renderer
        mid = None if renderer is None else renderer.object_midpoint()
        where = np.asarray(snap.p_world_ee, float) if mid is None else mid
        position = as_xyz(where + np.array([0.0, 0.0, 0.4]))
        if np.all(np.isfinite(position)):
            self._label.position = position

    def remove(self) -> None:
        """Remove every node of the ghost and forget their declarations (idempotent)."""
        if self.renderer is not None:
            for batch in self.renderer.batches.values():
                self._elements.discard(f"twin/mj/{batch.kind}_{batch.shape}")
            self.renderer.remove()
            self.renderer = None
        for name, attr in (
            ("twin/label", "_label"),
            ("twin/group_mj", "_group"),
            ("twin/root", "_root"),
        ):
            handle = getattr(self, attr)
            if handle is not None:
                handle.remove()
            setattr(self, attr, None)
            self._elements.discard(name)
        self._key = None
