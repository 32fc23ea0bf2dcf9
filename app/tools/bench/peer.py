"""The peer pipeline: mink's examples' control step, the yardstick of the full cycle's cost."""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from ....controllers.whole_body_params import WholeBodyParams

__all__ = ["MinkExamplePeer"]


class MinkExamplePeer:
    """mink's examples' control step on the robot-only model: ``FrameTask`` on the ``ee`` site,
    ``PostureTask`` to the home posture, ``ConfigurationLimit`` + ``VelocityLimit``,
    ``mink.solve_ik(..., "daqp", damping=1e-3)``, ``Configuration.integrate_inplace``.

    Args:
        model: Robot-only model (the one the whole-body controller uses).
        q_def: Posture target [m, rad], Shape (9,).
        params: Supplies the velocity limits and the position-limit gain.
    """

    def __init__(
        self, model: mujoco.MjModel, q_def: np.ndarray, params: WholeBodyParams | None = None
    ) -> None:
        p = WholeBodyParams() if params is None else params
        self.configuration = mink.Configuration(model, q_def)
        self.ee_task = mink.FrameTask(
            "ee", "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-6
        )
        self.posture_task = mink.PostureTask(model, cost=1e-2)
        self.posture_task.set_target(np.asarray(q_def, dtype=float))
        self.tasks = [self.ee_task, self.posture_task]
        self.limits = [
            mink.ConfigurationLimit(model, gain=p.position_limit_gain),
            mink.VelocityLimit(model, p.velocity_limits()),
        ]

    def step(
        self, q: np.ndarray, p_world_d: np.ndarray, quat_wxyz_d: np.ndarray, dt: float
    ) -> np.ndarray:
        """One step to the pose target; returns q̇ [m/s, rad/s], Shape (9,)."""
        cfg = self.configuration
        cfg.update(q)
        target = mink.SE3.from_rotation_and_translation(mink.SO3(quat_wxyz_d), p_world_d)
        self.ee_task.set_target(target)
        vel = mink.solve_ik(cfg, self.tasks, dt, "daqp", damping=1e-3, limits=self.limits)
        cfg.integrate_inplace(vel, dt)
        return vel
