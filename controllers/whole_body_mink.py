"""The whole-body controller built the straightforward way, with mink's tasks and ``solve_ik``:
the cross-check of :class:`~.whole_body.WholeBodyController` and the benchmark peer."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import numpy.typing as npt

from .pose_task import PoseVelocityTask
from .whole_body import (
    WholeBodyResult,
    arm_manipulability,
    check_robot_model,
    damping_factor,
    validate_inputs,
)
from .whole_body_params import ROBOT_DOF, WholeBodyParams

__all__ = ["PlainMinkWholeBody"]

_NV = ROBOT_DOF


class PlainMinkWholeBody:
    """The same controller built the straightforward way: mink tasks + ``mink.solve_ik``.

    The primary task is :class:`PoseVelocityTask` plus mink's ``DampingTask`` with
    ``cost = k √diag(W2)``, the limits mink's ``ConfigurationLimit`` and ``VelocityLimit``,
    solved by ``mink.solve_ik(..., solver="daqp", damping=0)``. The manipulability comes from
    mink's body-frame Jacobian (the determinant is frame-invariant). The null space uses
    ``np.linalg.pinv`` and the scaling the stacked ``G Δq <= h`` of the limits. It is the
    cross-check of :class:`WholeBodyController` (same q̇ to round-off) and the benchmark peer.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        q_def: npt.ArrayLike,
        params: WholeBodyParams | None = None,
    ):
        """Same arguments as :class:`WholeBodyController`."""
        self.params = WholeBodyParams() if params is None else params
        self.model = model
        self.q_def = check_robot_model(model, q_def)
        self.configuration = mink.Configuration(model, self.q_def)
        self.pose_task = PoseVelocityTask(model, self.params)
        self.damping_task = mink.DampingTask(model, cost=np.sqrt(self.params.damping_weight))
        self.limits: list[mink.Limit] = [
            mink.ConfigurationLimit(model, gain=self.params.position_limit_gain),
            mink.VelocityLimit(model, self.params.velocity_limits()),
        ]

    def compute(
        self,
        q: npt.ArrayLike,
        p_world_d: npt.ArrayLike,
        quat_wxyz_d: npt.ArrayLike,
        twist_d: npt.ArrayLike,
        dt: float,
    ) -> WholeBodyResult:
        """Same contract as :meth:`WholeBodyController.compute`."""
        q_arr, p_d, quat_d, tw, dt = validate_inputs(q, p_world_d, quat_wxyz_d, twist_d, dt)
        cfg = self.configuration
        cfg.update(q_arr)
        self.pose_task.set_target(p_d, quat_d, tw, dt)
        error = self.pose_task.pose_error(cfg)

        J_body = cfg.get_frame_jacobian(self.params.site_name, "site")
        w = arm_manipulability(J_body[:3], J_body[3:])
        k = damping_factor(w, self.params)
        self.damping_task.set_cost(k * np.sqrt(np.asarray(self.params.damping_weight)))

        zeros = np.zeros(_NV)
        try:
            qdot_task = mink.solve_ik(
                cfg,
                [self.pose_task, self.damping_task],
                dt,
                solver="daqp",
                damping=0.0,
                limits=self.limits,
                primal_tol=self.params.qp_primal_tol,
            )
        except mink.NoSolutionFound:
            return WholeBodyResult(zeros, False, w, k, error, zeros.copy(), zeros.copy(), 0.0)

        # Clip to the box of the limits (removes the solver's primal tolerance).
        G, h = self._stacked_limits(dt)
        for row, bound in zip(G, h, strict=True):
            i = int(np.flatnonzero(row)[0])
            if row[i] > 0:
                qdot_task[i] = min(qdot_task[i], bound / (row[i] * dt))
            else:
                qdot_task[i] = max(qdot_task[i], bound / (row[i] * dt))

        W3 = np.diag(self.params.posture_weight)
        qdot0 = 2.0 * self.params.posture_gain * W3 @ (self.q_def - q_arr)
        J = self.pose_task.compute_jacobian(cfg)
        N = np.eye(_NV) - np.linalg.pinv(J, rtol=self.params.null_space_rcond) @ J
        n = N @ qdot0

        # Largest s in [0, 1] with G (q̇_1 + s n) dt <= h over all limit rows.
        Gn = G @ n * dt
        slack = np.maximum(h - G @ qdot_task * dt, 0.0)
        grow = Gn > 0.0
        s = float(min(1.0, np.min(slack[grow] / Gn[grow]))) if np.any(grow) else 1.0
        qdot_null = s * n
        return WholeBodyResult(qdot_task + qdot_null, True, w, k, error, qdot_task, qdot_null, s)

    def _stacked_limits(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """All limits as one ``G Δq <= h`` (rows of ±unit vectors here)."""
        G_rows, h_rows = [], []
        for limit in self.limits:
            c = limit.compute_qp_inequalities(self.configuration, dt)
            if c.G is not None and c.h is not None:
                G_rows.append(c.G)
                h_rows.append(c.h)
        return np.vstack(G_rows), np.concatenate(h_rows)
