"""The robot model: DH kinematics, limits, rest behaviour, F/T at rest."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from cocarry.scenes.robot import (
    ARM_JOINTS,
    ROBOT_JOINTS,
    ROBOT_SCENE_XML,
    ArmServo,
    home_qpos,
    load_robot_model,
    ur16e_dh_fk,
)


def _site_pose(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = data.site(name).xmat.reshape(3, 3)
    T[:3, 3] = data.site(name).xpos
    return T


def _body_pose(data: mujoco.MjData, name: str) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = data.body(name).xmat.reshape(3, 3)
    T[:3, 3] = data.body(name).xpos
    return T


def test_joint_order_and_dofs() -> None:
    model = load_robot_model()
    assert model.nq == model.nv == model.nu == 9
    assert tuple(model.joint(i).name for i in range(model.njnt)) == ROBOT_JOINTS
    assert tuple(model.actuator(i).name for i in range(model.nu)) == ROBOT_JOINTS


def test_forward_kinematics_matches_ur16e_dh() -> None:
    """FK of the model equals the DH model at 20 random configurations within 1 mm."""
    model = load_robot_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(20):
        data.qpos[:] = 0.0
        data.qpos[:3] = rng.uniform([-2, -2, -np.pi], [2, 2, np.pi])
        data.qpos[3:] = rng.uniform(-np.pi, np.pi, size=6)
        mujoco.mj_kinematics(model, data)
        T_world_armbase = _body_pose(data, "ur_base")
        T_expected = T_world_armbase @ ur16e_dh_fk(data.qpos[3:])
        T_model = _site_pose(model, data, "flange")
        assert np.linalg.norm(T_model[:3, 3] - T_expected[:3, 3]) < 1e-3
        # Orientation too (angle of the relative rotation below 1 mrad).
        R_rel = T_model[:3, :3].T @ T_expected[:3, :3]
        angle = np.arccos(np.clip((np.trace(R_rel) - 1) / 2, -1, 1))
        assert angle < 1e-3


def test_dh_zero_config_reach() -> None:
    """At q = 0 the UR16e is stretched: flange at (a2 + a3, -(d4 + d6)... ) in DH terms."""
    T = ur16e_dh_fk(np.zeros(6))
    np.testing.assert_allclose(
        T[:3, 3], [-0.4784 - 0.36, -(0.17415 + 0.11655), 0.1807 - 0.11985], atol=1e-12
    )


def test_limits_and_speeds_are_ur16e() -> None:
    model = load_robot_model()
    for name in ARM_JOINTS:
        lo, hi = model.joint(name).range
        expected = np.pi if name == "elbow" else 2 * np.pi
        assert lo == pytest.approx(-expected, abs=1e-3)
        assert hi == pytest.approx(expected, abs=1e-3)
    for name, limit in (("base_x", 1.0), ("base_y", 1.0), ("base_yaw", 1.5)):
        np.testing.assert_allclose(model.actuator(name).ctrlrange, [-limit, limit])


def test_home_posture_is_a_carrying_posture() -> None:
    model = load_robot_model()
    data = mujoco.MjData(model)
    data.qpos[:] = home_qpos(model)
    mujoco.mj_kinematics(model, data)
    p = data.site("ee").xpos
    assert 0.9 <= p[2] <= 1.1, "the hand is where a standing human would carry"
    np.testing.assert_allclose(data.site("grasp").xmat.reshape(3, 3), np.eye(3), atol=1e-5)


def test_rest_holds_still_and_ft_reads_hand_weight() -> None:
    """Zero commanded velocity holds still; the F/T sensor reads the hand's weight."""
    model = mujoco.MjModel.from_xml_path(str(ROBOT_SCENE_XML))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    servo = ArmServo.from_model(model)
    q_des = data.qpos[3:9].copy()
    p0 = data.site("ee").xpos.copy()
    mujoco.mj_forward(model, data)
    p0 = data.site("ee").xpos.copy()
    for _ in range(2500):  # 5 s
        data.ctrl[:3] = 0.0
        data.ctrl[3:] = servo.ctrl(q_des, np.zeros(6))
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning)
    assert np.linalg.norm(data.site("ee").xpos - p0) < 1e-3
    hand_mass = model.body_subtreemass[model.body("hand").id]
    R = data.site("ft_site").xmat.reshape(3, 3)
    f_world = R @ data.sensor("ft_force").data
    weight = hand_mass * 9.81
    np.testing.assert_allclose(f_world, [0, 0, weight], rtol=0, atol=0.01 * weight)


def test_velocity_command_is_followed_without_lag() -> None:
    """Integrating a commanded joint velocity through the servo interface follows it."""
    model = mujoco.MjModel.from_xml_path(str(ROBOT_SCENE_XML))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    servo = ArmServo.from_model(model)
    q_des = data.qpos[3:9].copy()
    qdot_des = np.array([0.3, -0.2, 0.25, 0.4, -0.4, 0.5])
    dt = model.opt.timestep
    for _ in range(500):  # 1 s
        q_des = q_des + qdot_des * dt
        data.ctrl[3:] = servo.ctrl(q_des, qdot_des)
        data.ctrl[:3] = [0.2, -0.1, 0.3]
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.qvel[3:9], qdot_des, atol=0.02)
    np.testing.assert_allclose(data.qpos[3:9], q_des, atol=0.01)
    np.testing.assert_allclose(data.qvel[:3], [0.2, -0.1, 0.3], atol=0.01)
