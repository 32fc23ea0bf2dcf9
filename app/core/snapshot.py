"""An immutable picture of the simulation after a control step, for UI and telemetry.

The control loop publishes one :class:`Snapshot` per step; readers (viser UI, rerun
telemetry, tests) only ever see snapshots, never the live ``MjData``. Arrays are copies.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    from .commands import Command
    from .steplog import StepLog

__all__ = ["SessionLike", "Snapshot"]


@dataclasses.dataclass(frozen=True)
class Snapshot:
    """State of the session after step ``step`` (all vectors in the world frame)."""

    t_s: float
    """Simulation time [s]."""
    step: int
    """Control steps since the session started (a sequence timeline)."""
    model_version: int
    """Incremented whenever the MjModel is rebuilt (topology switch); renderers rebuild then."""
    qpos: np.ndarray
    """Full world ``qpos`` [m, rad], Shape (nq,): enough to render every body."""
    mocap_pos: np.ndarray
    """Mocap body positions [m], Shape (nmocap, 3) (the human target ghost)."""
    alpha: float
    """Adaptive index alpha in [0, 1] (0 for the admittance controller)."""
    f_h: np.ndarray
    """Human force ``F_H`` that entered the admittance law [N], Shape (3,)."""
    v_h: np.ndarray
    """Measured human hand velocity (MoCap) [m/s], Shape (3,)."""
    v_adm: np.ndarray
    """Admittance velocity [m/s], Shape (3,)."""
    v_d: np.ndarray
    """Desired end-effector velocity ``v_adm + alpha v_h`` [m/s], Shape (3,)."""
    p_world_d: np.ndarray
    """Desired end-effector position ``x_d`` [m], Shape (3,)."""
    p_world_ee: np.ndarray
    """Actual end-effector position [m], Shape (3,)."""
    p_world_hand: np.ndarray
    """Actual human hand position [m], Shape (3,)."""
    p_world_target: np.ndarray
    """Human hand target (gizmo) [m], Shape (3,)."""
    base_pose: np.ndarray
    """Base ``(x [m], y [m], yaw [rad])``, Shape (3,)."""
    qdot_cmd: np.ndarray
    """Commanded robot joint velocities after safety [m/s, rad/s], Shape (9,)."""
    human_force_n: np.ndarray
    """Force the human's arm exerts on the hand [N], Shape (3,) (effort proxy)."""
    object_name: str
    """Current object preset (or ``custom`` after a deformability change)."""
    deformability: float
    """Continuous deformability in [0, 1] (0 rigid ... 1 rope)."""
    controller: str
    """``aci`` or ``admittance``."""
    qp_ok: bool
    """Whether the whole-body QP solved this step."""
    safety_state: str
    """Safety monitor state (``ok``, ``clamped``, ``protective_stop``, ``qp_failed``)."""
    safety_reason: str
    """Why the safety monitor acted ('' when ok)."""
    paused: bool
    """Whether the simulation is paused."""
    rtf: float
    """Real-time factor of the loop (simulated seconds per wall second), 0 headless."""
    control_rate_hz: float
    """Measured control steps per wall second, 0 headless."""
    resets: int
    """Automatic and manual resets so far."""
    auto_resets: int = 0
    """Of :attr:`resets`, those the session did by itself (divergence, a failed step)."""
    notices: tuple[str, ...] = ()
    """The most recent messages for the user (bad input, switches, parameter changes with old
    and new values, faults), oldest first."""
    notice_count: int = 0
    """Messages so far: a reader shows the last ``notice_count - seen`` of :attr:`notices`."""

    @property
    def f_h_norm(self) -> float:
        """``|F_H|`` [N]."""
        return float(np.linalg.norm(self.f_h))


class SessionLike(Protocol):
    """What the shells need from a session (a :class:`~cocarry.app.core.session.Session`): its
    current model, its step log, commands in and snapshots out. The one definition the UI,
    telemetry and the study type against, so a study's blind proxy stands in for a session."""

    control_dt_s: float
    """Control period [s]."""
    log: StepLog
    """Per-step rows (:mod:`cocarry.app.core.steplog`)."""

    @property
    def model(self) -> Any:
        """The current ``MjModel`` (rebuilt on a topology switch)."""
        ...

    def submit(self, command: Command) -> None:
        """Queue a command; the session applies it before its next step."""
        ...

    def latest(self) -> Snapshot:
        """The snapshot of the last finished step."""
        ...
