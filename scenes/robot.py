"""The Kairos-like robot: file paths, names, UR16e DH table and a robot-only model loader.

The MJCF lives in ``scenes/kairos/kairos.xml`` (robot only) and ``scenes/kairos/scene.xml``
(robot, floor, lights). Every arm link body sits in its standard-DH frame, so the model's
forward kinematics equal the UR16e DH model (``tests/test_robot.py`` checks it).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np

__all__ = [
    "ARM_JOINTS",
    "BASE_JOINTS",
    "KAIROS_DIR",
    "ROBOT_JOINTS",
    "ROBOT_SCENE_XML",
    "ROBOT_XML",
    "UR16E_DH",
    "ArmServo",
    "DhRow",
    "home_qpos",
    "load_robot_model",
    "ur16e_dh_fk",
]

KAIROS_DIR = Path(__file__).resolve().parent / "kairos"
ROBOT_XML = KAIROS_DIR / "kairos.xml"
"""Robot-only MJCF (no floor): what the whole-body QP uses."""
ROBOT_SCENE_XML = KAIROS_DIR / "scene.xml"
"""Robot with floor and lights."""

BASE_JOINTS = ("base_x", "base_y", "base_yaw")
"""Planar base joints: slides along world x, y [m] and yaw about z [rad]."""
ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
"""UR16e joints [rad]."""
ROBOT_JOINTS = BASE_JOINTS + ARM_JOINTS
"""All 9 robot DoFs in qpos/qvel order (m = n_b + n_a = 3 + 6)."""


@dataclasses.dataclass(frozen=True)
class DhRow:
    """One row of a standard Denavit-Hartenberg table: ``T = Rz(theta) Tz(d) Tx(a) Rx(alpha)``."""

    d_m: float
    a_m: float
    alpha_rad: float


UR16E_DH = (
    DhRow(0.1807, 0.0, np.pi / 2),
    DhRow(0.0, -0.4784, 0.0),
    DhRow(0.0, -0.36, 0.0),
    DhRow(0.17415, 0.0, np.pi / 2),
    DhRow(0.11985, 0.0, -np.pi / 2),
    DhRow(0.11655, 0.0, 0.0),
)
"""Universal Robots' published DH parameters of the UR16e (arm base frame to flange)."""


def ur16e_dh_fk(q: np.ndarray) -> np.ndarray:
    """Flange pose in the arm base frame from the DH table.

    Args:
        q: Arm joint angles [rad], Shape (6,).

    Returns:
        Homogeneous transform ``T_base_flange``, Shape (4, 4).
    """
    T = np.eye(4)
    for theta, row in zip(np.asarray(q, dtype=float), UR16E_DH, strict=True):
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = np.cos(row.alpha_rad), np.sin(row.alpha_rad)
        T = T @ np.array(
            [
                [ct, -st * ca, st * sa, row.a_m * ct],
                [st, ct * ca, -ct * sa, row.a_m * st],
                [0.0, sa, ca, row.d_m],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return T


@dataclasses.dataclass(frozen=True)
class ArmServo:
    """How to drive the arm's position servos with a joint-velocity command (UR ``servoj``).

    MuJoCo's ``<position kp kv>`` applies ``kp (ctrl - q) - kv qdot``. Integrating
    ``q_des += qdot_des dt`` and sending ``ctrl = q_des + (kv / kp) qdot_des`` gives
    ``kp (q_des - q) + kv (qdot_des - qdot)``: the joint follows the commanded velocity
    without lag.
    """

    kp: np.ndarray
    """Servo stiffness per arm joint [N·m/rad], Shape (6,)."""
    kv: np.ndarray
    """Servo damping per arm joint [N·m·s/rad], Shape (6,)."""

    @staticmethod
    def from_model(model: mujoco.MjModel) -> ArmServo:
        """Read kp, kv of the arm actuators (named like the joints) from ``model``."""
        kp, kv = np.zeros(6), np.zeros(6)
        for i, name in enumerate(ARM_JOINTS):
            aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            kp[i] = model.actuator_gainprm[aid, 0]
            kv[i] = -model.actuator_biasprm[aid, 2]
        return ArmServo(kp=kp, kv=kv)

    def ctrl(self, q_des: np.ndarray, qdot_des: np.ndarray) -> np.ndarray:
        """Servo set-points [rad] for desired arm positions and velocities, Shape (6,)."""
        return q_des + (self.kv / self.kp) * qdot_des


def load_robot_model() -> mujoco.MjModel:
    """Compile the robot-only model (9 DoF, no floor, no object): the whole-body QP's model."""
    return mujoco.MjModel.from_xml_path(str(ROBOT_XML))


def home_qpos(model: mujoco.MjModel | None = None) -> np.ndarray:
    """The robot's ``home`` keyframe (carrying posture, ``q_def``) [m, rad], Shape (9,)."""
    m = load_robot_model() if model is None else model
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
    if key < 0:
        raise ValueError("model has no 'home' keyframe")
    return m.key_qpos[key, : len(ROBOT_JOINTS)].copy()
