r"""The whole-body controller's primary task (paper eq. 1): the end-effector site's pose error
:math:`e = [p_d - p;\ \log(R_d R^\top)^\vee]` (world frame), its exact task Jacobian (the
inverse right Jacobian of SO(3) on the rotation rows) and the feed-forward, as a mink task
(:class:`PoseVelocityTask`), shared by :class:`~.whole_body.WholeBodyController` and the mink
peer (:mod:`.whole_body_mink`).
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from .so3 import inverse_right_jacobian_into
from .whole_body_params import ROBOT_DOF, WholeBodyParams

__all__ = ["PoseVelocityTask", "inverse_right_jacobian_so3"]

_NV = ROBOT_DOF


def inverse_right_jacobian_so3(phi: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    r"""Inverse right Jacobian of SO(3): :math:`\log(\exp(\varphi)\exp(\delta)) \approx
    \varphi + J_r^{-1}(\varphi)\,\delta`.

    Args:
        phi: Rotation vector [rad], Shape (3,), with :math:`\|\varphi\| \le \pi`.
        out: Optional Shape (3, 3) array to write into.

    Returns:
        :math:`J_r^{-1}(\varphi)`, Shape (3, 3).
    """
    res = np.empty((3, 3)) if out is None else out
    x, y, z = phi.tolist() if isinstance(phi, np.ndarray) else (float(v) for v in phi)
    inverse_right_jacobian_into(x, y, z, res)
    return res


class PoseVelocityTask(mink.Task):
    r"""mink task for the primary term :math:`\|\dot x_{ff} + K e - J\dot q\|^2_{W_1}` (over dt).

    mink minimises :math:`\|\mathrm{cost} \odot (J \Delta q + \mathrm{gain}\cdot
    \mathrm{error})\|^2`. Here ``cost`` = :math:`\sqrt{\mathrm{diag}\,W_1}`, ``gain`` = 1, the
    Jacobian is the task Jacobian :math:`J = -\partial e/\partial q` (world frame, see the module
    docstring), and the "error" mink sees is the negative wanted displacement
    :math:`-dt\,(\dot x_{ff} + K e)` (not a pose error: mink's FrameTask has neither a
    feed-forward nor per-axis gains, and its error is the body-frame SE(3) log). The actual
    pose error :math:`e` is :meth:`pose_error`.

    Call :meth:`set_target` before each solve; :meth:`update` computes everything once into
    buffers (the fast path of :class:`WholeBodyController` reads them).
    """

    k: int = 6

    def __init__(self, model: mujoco.MjModel, params: WholeBodyParams):
        """Build the task for ``params.site_name`` with gains K and weights W1 of ``params``."""
        super().__init__(cost=np.sqrt(np.asarray(params.task_weight)), gain=1.0)
        self.model = model
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, params.site_name)
        if self.site_id < 0:
            raise ValueError(f"model has no site named {params.site_name!r}")
        self.task_gain = np.asarray(params.task_gain, dtype=float)
        self.p_world_d = np.zeros(3)
        self.quat_wxyz_d = np.array([1.0, 0.0, 0.0, 0.0])
        self.twist_d = np.zeros(6)
        self.dt = 1.0
        nv = model.nv
        # Buffers filled by update() (persistent, so views into them stay valid).
        self.jacobian = np.zeros((6, nv))
        """Task Jacobian J = -∂e/∂q, Shape (6, nv)."""
        self.jacp = self.jacobian[:3]
        """World-frame point Jacobian of the site, Shape (3, nv) (a view: rows 0-2 of J)."""
        self.jacr = np.zeros((3, nv))
        """World-frame angular Jacobian of the site, Shape (3, nv)."""
        self.error = np.zeros(6)
        """Pose error e = x_d ⊖ x [m, rad], Shape (6,)."""
        self.xdot_ff = np.zeros(6)
        """Feed-forward [v_d; J_r^{-1}(φ)ᵀ ω_d], Shape (6,)."""
        self._jrinv = np.zeros((3, 3))
        self._jrinv_T = self._jrinv.T
        self._jac_rot = self.jacobian[3:]
        self._err_p = self.error[:3]
        self._err_r = self.error[3:]
        self._ff_v = self.xdot_ff[:3]
        self._ff_w = self.xdot_ff[3:]
        self._tw_v = self.twist_d[:3]
        self._tw_w = self.twist_d[3:]
        self._views_of: mujoco.MjData | None = None
        self._site_xpos = np.zeros(3)
        self._site_xmat = np.zeros(9)
        self._quat = np.zeros(4)
        self._quat_inv = np.zeros(4)
        self._quat_err = np.zeros(4)

    def set_target(
        self, p_world_d: np.ndarray, quat_wxyz_d: np.ndarray, twist_d: np.ndarray, dt: float
    ) -> None:
        """Set x_d, ẋ_d and the step.

        Args:
            p_world_d: Desired site position [m], Shape (3,), world frame.
            quat_wxyz_d: Desired site orientation, unit wxyz quaternion, Shape (4,).
            twist_d: Desired twist [v; ω] [m/s, rad/s], Shape (6,), world frame.
            dt: Step [s], > 0: mink solves for Δq = q̇ dt.
        """
        self.p_world_d[:] = p_world_d
        self.quat_wxyz_d[:] = quat_wxyz_d
        self.twist_d[:] = twist_d
        self.dt = float(dt)

    def update(self, configuration: mink.Configuration) -> None:
        """Fill jacp, jacr, jacobian, error and xdot_ff at the configuration's (updated) state."""
        self.update_from_data(configuration.data)

    def update_from_data(self, data: mujoco.MjData) -> None:
        """:meth:`update` from an MjData of ``model`` after ``mj_kinematics`` + ``mj_comPos``."""
        self.update_error_from_data(data)  # (views of the site pose, made once per data)
        jrinv = inverse_right_jacobian_so3(self._err_r, out=self._jrinv)
        np.dot(jrinv, self.jacr, out=self._jac_rot)
        self._ff_v[:] = self._tw_v
        np.dot(self._jrinv_T, self._tw_w, out=self._ff_w)

    def update_jacobian_from_data(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The site Jacobian (``jacp``, ``jacr``) from ``data`` after ``mj_kinematics`` +
        ``mj_comPos``; returns live views of the site's position [m] Shape (3,) and row-major
        rotation Shape (9,) (what the compiled kernel computes the error from)."""
        if data is not self._views_of:
            self._site_xpos = data.site_xpos[self.site_id]
            self._site_xmat = data.site_xmat[self.site_id]
            self._views_of = data
        mujoco.mj_jacSite(self.model, data, self.jacp, self.jacr, self.site_id)
        return self._site_xpos, self._site_xmat

    def update_error_from_data(self, data: mujoco.MjData) -> None:
        """The MuJoCo part of :meth:`update_from_data`: the site Jacobian and ``error``."""
        self.update_jacobian_from_data(data)
        np.subtract(self.p_world_d, self._site_xpos, out=self._err_p)
        mujoco.mju_mat2Quat(self._quat, self._site_xmat)
        mujoco.mju_negQuat(self._quat_inv, self._quat)
        mujoco.mju_mulQuat(self._quat_err, self.quat_wxyz_d, self._quat_inv)
        mujoco.mju_quat2Vel(self._err_r, self._quat_err, 1.0)

    def pose_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Pose error e = [p_d - p; rotvec(R_d Rᵀ)] [m, rad], Shape (6,), world frame."""
        self.update(configuration)
        return self.error.copy()

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """mink's "error": the negative wanted displacement -dt (ẋ_ff + K e), Shape (6,)."""
        self.update(configuration)
        return -self.dt * (self.xdot_ff + self.task_gain * self.error)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """Task Jacobian J = -∂e/∂q, Shape (6, nv)."""
        self.update(configuration)
        return self.jacobian.copy()
