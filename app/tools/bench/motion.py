"""The scripted carrying motion every section drives its sessions with."""

from __future__ import annotations

import math

import numpy as np

from ...core import commands as cmd
from ...core.params import SessionParams
from ...core.session import Session

__all__ = ["GIZMO_EVERY", "drive", "hand_target", "new_session"]

GIZMO_EVERY = 25
"""Control steps between two hand-target commands (20 Hz, the viser gizmo's rate)."""


def hand_target(p0: np.ndarray, t_s: float) -> np.ndarray:
    """A carrying motion for the benchmark [m], Shape (3,): pull/push 0.25 m at 0.25 Hz, sideways
    0.15 m at 0.125 Hz, lift/lower 0.05 m at 0.5 Hz around ``p0`` (peak ≈ 0.4 m/s)."""
    w = 2.0 * math.pi
    return p0 + np.array(
        [
            0.25 * math.sin(w * 0.25 * t_s),
            0.15 * math.sin(w * 0.125 * t_s),
            0.05 * math.sin(w * 0.5 * t_s),
        ]
    )


def drive(session: Session, p0: np.ndarray, k: int) -> None:
    """Before control step ``k``: every :data:`GIZMO_EVERY` steps, send the hand target."""
    if k % GIZMO_EVERY == 0:
        session.submit(cmd.SetHandTarget.of(hand_target(p0, k * session.control_dt_s)))


def new_session(preset: str, settle_s: float) -> Session:
    """A headless session with object ``preset``, settled for ``settle_s`` [s] before its tare."""
    return Session(SessionParams(object=preset, settle_s=settle_s))
