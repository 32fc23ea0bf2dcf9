"""Whole-body controller: Jacobian, damping law, null space, tracking, locomotion, limits, and
agreement with the plain mink formulation."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cocarry.controllers.whole_body import (
    PoseVelocityTask,
    WholeBodyController,
    damping_factor,
    inverse_right_jacobian_so3,
)
from cocarry.controllers.whole_body_mink import PlainMinkWholeBody
from cocarry.controllers.whole_body_params import WholeBodyParams
from cocarry.scenes.robot import ROBOT_SCENE_XML, ArmServo, home_qpos, load_robot_model

DT = 0.002


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load_robot_model()


@pytest.fixture(scope="module")
def q_def(model: mujoco.MjModel) -> np.ndarray:
    return home_qpos(model)


def _ee_pose(model: mujoco.MjModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World position [m] and wxyz quaternion of site ee at q (plain MuJoCo)."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, data.site("ee").xmat)
    return data.site("ee").xpos.copy(), quat


def _geometric_jacobian(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    """World-frame [J_p; J_ω] of site ee from MuJoCo, Shape (6, 9)."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    jacp, jacr = np.zeros((3, 9)), np.zeros((3, 9))
    mujoco.mj_jacSite(model, data, jacp, jacr, data.site("ee").id)
    return np.vstack([jacp, jacr])


def _pose_error_independent(
    model: mujoco.MjModel, q: np.ndarray, p_d: np.ndarray, quat_d: np.ndarray
) -> np.ndarray:
    """[p_d - p; rotvec(R_d Rᵀ)] with scipy (independent of the controller's code)."""
    p, quat = _ee_pose(model, q)
    R = Rotation.from_quat(quat, scalar_first=True)
    R_d = Rotation.from_quat(quat_d, scalar_first=True)
    return np.concatenate([p_d - p, (R_d * R.inv()).as_rotvec()])


def _random_arm_state(rng: np.random.Generator, q_def: np.ndarray, spread: float) -> np.ndarray:
    q = q_def.copy()
    q[:2] = rng.uniform(-2.0, 2.0, 2)
    q[2] = rng.uniform(-np.pi, np.pi)
    q[3:] += rng.uniform(-spread, spread, 6)
    return q


def _random_quat(rng: np.random.Generator, max_angle: float, around: np.ndarray) -> np.ndarray:
    axis = rng.normal(size=3)
    rotvec = axis / np.linalg.norm(axis) * rng.uniform(0.0, max_angle)
    R = Rotation.from_rotvec(rotvec) * Rotation.from_quat(around, scalar_first=True)
    return R.as_quat(scalar_first=True)


# --- parameters ------------------------------------------------------------------------------


def test_params_defaults_are_the_papers() -> None:
    p = WholeBodyParams()
    assert p.task_gain == (1.0, 1.0, 1.0, 0.1, 0.1, 0.1)
    assert p.task_weight == (1000.0, 1000.0, 1000.0, 500.0, 500.0, 500.0)
    assert p.damping_weight == (3.0,) * 9
    assert p.posture_weight == (0.0, 0.0, 0.0) + (1.0,) * 6
    assert p.velocity_limits()["shoulder_pan"] == 2.094
    assert p.velocity_limits()["wrist_3"] == 3.142
    assert p.velocity_limits()["base_x"] == 1.0
    assert p.velocity_limits()["base_yaw"] == 1.5


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"task_gain": (1.0, 1.0)}, "task_gain must be a scalar or 6 values"),
        ({"task_weight": -1.0}, r"task_weight must be finite and in \(0, inf\)"),
        ({"posture_weight": (-1.0,) * 9}, r"posture_weight must be finite and in \[0, inf\)"),
        ({"damping_min": 0.0}, r"damping_min must be finite and in \(0, inf\)"),
        ({"damping_max": 0.01}, "damping_max must be >= damping_min"),
        ({"position_limit_gain": 1.5}, r"position_limit_gain must be in \(0, 1\]"),
        ({"null_space_rcond": 0.0}, r"null_space_rcond must be in \(0, 1\)"),
        ({"max_base_speed_m_s": float("nan")}, "max_base_speed_m_s must be finite"),
        ({"site_name": ""}, "site_name must be a non-empty site name"),
    ],
)
def test_params_validation(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        WholeBodyParams(**kwargs)


def test_constructor_and_input_validation(model: mujoco.MjModel, q_def: np.ndarray) -> None:
    with pytest.raises(ValueError, match="q_def must be finite with Shape"):
        WholeBodyController(model, q_def[:6])
    toy = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="expected the robot-only model"):
        WholeBodyController(toy, q_def)
    with pytest.raises(ValueError, match="no site named"):
        WholeBodyController(model, q_def, WholeBodyParams(site_name="nope"))
    scene = mujoco.MjModel.from_xml_path(str(ROBOT_SCENE_XML))
    bad = q_def.copy()
    bad[5] = 4.0  # elbow range is ±π
    with pytest.raises(ValueError, match="within the model's joint ranges"):
        WholeBodyController(scene, bad)
    ctrl = WholeBodyController(model, q_def)
    p, quat = _ee_pose(model, q_def)
    with pytest.raises(ValueError, match="q must have Shape"):
        ctrl.compute(q_def[:8], p, quat, np.zeros(6), DT)
    with pytest.raises(ValueError, match="twist_d must have Shape"):
        ctrl.compute(q_def, p, quat, np.zeros(5), DT)
    with pytest.raises(ValueError, match="dt must be finite"):
        ctrl.compute(q_def, p, quat, np.zeros(6), 0.0)
    with pytest.raises(ValueError, match="non-zero wxyz quaternion"):
        ctrl.compute(q_def, p, np.zeros(4), np.zeros(6), DT)


# --- kinematics of the task ------------------------------------------------------------------


def test_inverse_right_jacobian_so3_is_the_log_derivative() -> None:
    """log(exp(φ) exp(δ)) ≈ φ + J_r⁻¹(φ) δ, by central differences, for |φ| up to 3 rad."""
    rng = np.random.default_rng(1)
    h = 1e-6
    for angle in (0.0, 1e-5, 0.5, 2.0, 3.0):
        axis = rng.normal(size=3)
        phi = axis / np.linalg.norm(axis) * angle
        R = Rotation.from_rotvec(phi)
        fd = np.zeros((3, 3))
        for i in range(3):
            d = np.zeros(3)
            d[i] = h
            plus = (R * Rotation.from_rotvec(d)).as_rotvec()
            minus = (R * Rotation.from_rotvec(-d)).as_rotvec()
            fd[:, i] = (plus - minus) / (2 * h)
        np.testing.assert_allclose(inverse_right_jacobian_so3(phi), fd, atol=1e-7)


def test_pose_error_is_world_position_and_rotation_vector(
    model: mujoco.MjModel, q_def: np.ndarray
) -> None:
    rng = np.random.default_rng(2)
    ctrl = WholeBodyController(model, q_def)
    for _ in range(20):
        q = _random_arm_state(rng, q_def, 1.0)
        p, quat = _ee_pose(model, q)
        p_d = p + rng.normal(0.0, 0.3, 3)
        quat_d = _random_quat(rng, 3.0, quat)
        result = ctrl.compute(q, p_d, quat_d, np.zeros(6), DT)
        expected = _pose_error_independent(model, q, p_d, quat_d)
        np.testing.assert_allclose(result.task_error, expected, atol=1e-9)


def test_task_jacobian_matches_finite_differences(model: mujoco.MjModel, q_def: np.ndarray) -> None:
    """J = -∂e/∂q (world position error and rotation vector of R_d Rᵀ, orientation errors up
    to 3 rad) against central differences of the independently computed error, perturbing q
    with mj_integratePos, at 20 random configurations."""
    rng = np.random.default_rng(3)
    task = PoseVelocityTask(model, WholeBodyParams())
    import mink

    cfg = mink.Configuration(model)
    h = 1e-6
    for _ in range(20):
        q = _random_arm_state(rng, q_def, 1.5)
        p, quat = _ee_pose(model, q)
        p_d = p + rng.normal(0.0, 0.5, 3)
        quat_d = _random_quat(rng, 3.0, quat)
        task.set_target(p_d, quat_d, np.zeros(6), DT)
        cfg.update(q)
        J = task.compute_jacobian(cfg)
        fd = np.zeros((6, 9))
        for i in range(9):
            v = np.zeros(9)
            v[i] = 1.0
            qp, qm = q.copy(), q.copy()
            mujoco.mj_integratePos(model, qp, v, h)
            mujoco.mj_integratePos(model, qm, v, -h)
            e_p = _pose_error_independent(model, qp, p_d, quat_d)
            e_m = _pose_error_independent(model, qm, p_d, quat_d)
            fd[:, i] = -(e_p - e_m) / (2 * h)
        np.testing.assert_allclose(J, fd, atol=2e-6)
        # At zero orientation error the task Jacobian is MuJoCo's geometric Jacobian.
        task.set_target(p, quat, np.zeros(6), DT)
        np.testing.assert_allclose(
            task.compute_jacobian(cfg), _geometric_jacobian(model, q), atol=1e-9
        )


def test_mink_frame_jacobian_is_body_frame(model: mujoco.MjModel, q_def: np.ndarray) -> None:
    """Why the task uses mj_jacSite: mink's get_frame_jacobian is the body-frame Jacobian
    diag(Rᵀ, Rᵀ) [J_p; J_ω], not the world-frame one the world-frame pose error needs."""
    import mink

    rng = np.random.default_rng(10)
    cfg = mink.Configuration(model)
    for _ in range(5):
        q = _random_arm_state(rng, q_def, 1.0)
        cfg.update(q)
        R = cfg.data.site("ee").xmat.reshape(3, 3)
        J_world = _geometric_jacobian(model, q)
        J_body = cfg.get_frame_jacobian("ee", "site")
        np.testing.assert_allclose(J_body[:3], R.T @ J_world[:3], atol=1e-12)
        np.testing.assert_allclose(J_body[3:], R.T @ J_world[3:], atol=1e-12)
        assert np.abs(J_body - J_world).max() > 1e-2


def test_manipulability_and_damping_law(model: mujoco.MjModel, q_def: np.ndarray) -> None:
    params = WholeBodyParams()
    ctrl = WholeBodyController(model, q_def, params)
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = _random_arm_state(rng, q_def, np.pi)
        p, quat = _ee_pose(model, q)
        result = ctrl.compute(q, p, quat, np.zeros(6), DT)
        J_a = _geometric_jacobian(model, q)[:, 3:]
        assert result.manipulability == pytest.approx(
            np.sqrt(np.linalg.det(J_a @ J_a.T)), rel=1e-6, abs=1e-12
        )
        assert result.damping == damping_factor(result.manipulability, params)
    home = ctrl.compute(q_def, *_ee_pose(model, q_def), np.zeros(6), DT)
    assert home.manipulability == pytest.approx(0.0948, abs=1e-3)
    assert home.damping == params.damping_min  # home is well above w_0
    w0 = params.manipulability_threshold
    assert damping_factor(0.0, params) == params.damping_max
    assert damping_factor(w0, params) == params.damping_min
    ws = np.linspace(0.0, 2 * w0, 101)
    ks = np.array([damping_factor(float(w), params) for w in ws])
    assert np.all(np.diff(ks) <= 0.0)  # k grows as w falls
    assert damping_factor(w0 * (1 - 1e-9), params) == pytest.approx(params.damping_min)


# --- control law -----------------------------------------------------------------------------


def test_target_reached_at_q_def_gives_zero_velocity(
    model: mujoco.MjModel, q_def: np.ndarray
) -> None:
    ctrl = WholeBodyController(model, q_def)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = q_def.copy()
        q[:3] = rng.uniform([-3, -3, -np.pi], [3, 3, np.pi])
        p, quat = _ee_pose(model, q)
        result = ctrl.compute(q, p, quat, np.zeros(6), DT)
        assert result.ok
        assert np.max(np.abs(result.qdot)) < 1e-9
        assert np.max(np.abs(result.task_error)) < 1e-9


def test_primary_task_is_the_papers_least_squares(model: mujoco.MjModel, q_def: np.ndarray) -> None:
    """With no bound active, q̇_1 = (Jᵀ W1 J + k² W2)⁻¹ Jᵀ W1 (ẋ_ff + K e) (paper eq. 1)."""
    params = WholeBodyParams()
    ctrl = WholeBodyController(model, q_def, params)
    task = PoseVelocityTask(model, params)
    import mink

    cfg = mink.Configuration(model)
    rng = np.random.default_rng(6)
    W1, W2 = np.diag(params.task_weight), np.diag(params.damping_weight)
    K = np.array(params.task_gain)
    for _ in range(20):
        q = _random_arm_state(rng, q_def, 0.5)
        p, quat = _ee_pose(model, q)
        p_d = p + rng.normal(0.0, 0.01, 3)
        quat_d = _random_quat(rng, 0.05, quat)
        twist = rng.normal(0.0, 0.1, 6)
        result = ctrl.compute(q, p_d, quat_d, twist, DT)
        task.set_target(p_d, quat_d, twist, DT)
        cfg.update(q)
        task.update(cfg)
        J, e, ff = task.jacobian, task.error, task.xdot_ff
        k = result.damping
        expected = np.linalg.solve(J.T @ W1 @ J + k**2 * W2, J.T @ W1 @ (ff + K * e))
        assert np.max(np.abs(expected)) < 1.0  # no bound active
        np.testing.assert_allclose(result.qdot_task, expected, atol=1e-9)


def test_null_space_term_leaves_ee_velocity_unchanged(
    model: mujoco.MjModel, q_def: np.ndarray
) -> None:
    ctrl = WholeBodyController(model, q_def)
    rng = np.random.default_rng(7)
    moved = 0
    for _ in range(50):
        q = _random_arm_state(rng, q_def, 0.8)
        p, quat = _ee_pose(model, q)
        p_d = p + rng.normal(0.0, 0.05, 3)
        result = ctrl.compute(q, p_d, quat, rng.normal(0.0, 0.2, 6), DT)
        assert result.ok
        J = _geometric_jacobian(model, q)
        scale = max(1.0, float(np.linalg.norm(result.qdot_null)))
        assert np.linalg.norm(J @ result.qdot_null) < 1e-10 * scale
        np.testing.assert_allclose(J @ result.qdot, J @ result.qdot_task, atol=1e-10)
        moved += np.linalg.norm(result.qdot_null) > 1e-3
    assert moved >= 40  # the posture term actually acts


def _run_kinematic(
    ctrl: WholeBodyController,
    q0: np.ndarray,
    target,
    steps: int,
    dt: float = DT,
) -> tuple[np.ndarray, list]:
    """Integrate q with the returned q̇; target(t) -> (p_d, quat_d, twist_d)."""
    q = q0.copy()
    results = []
    for i in range(steps):
        p_d, quat_d, twist = target(i * dt)
        result = ctrl.compute(q, p_d, quat_d, twist, dt)
        assert result.ok
        mujoco.mj_integratePos(ctrl.model, q, result.qdot, dt)
        results.append(result)
    return q, results


@pytest.mark.parametrize(
    "direction", [(1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.6, -0.6, 0.0)]
)
def test_ramp_tracking_kinematic(
    model: mujoco.MjModel, q_def: np.ndarray, direction: tuple[float, float, float]
) -> None:
    """0.5 m/s ramp for 4 s, q integrated at dt = 2 ms: steady-state error (last 1 s) < 1 cm.

    Measured: ≤ 7e-6 m in all four directions (the feed-forward leaves only the damping
    bias and the Euler step)."""
    ctrl = WholeBodyController(model, q_def)
    p0, quat0 = _ee_pose(model, q_def)
    v = 0.5 * np.asarray(direction) / np.linalg.norm(direction)
    twist = np.concatenate([v, np.zeros(3)])

    def target(t: float):
        return p0 + v * t, quat0, twist

    _, results = _run_kinematic(ctrl, q_def, target, 2000)
    errors = np.array([np.linalg.norm(r.task_error[:3]) for r in results[-500:]])
    assert errors.max() < 1e-3
    angles = np.array([np.linalg.norm(r.task_error[3:]) for r in results])
    assert angles.max() < 1e-2


def test_ramp_tracking_in_mujoco_with_arm_servo(q_def: np.ndarray) -> None:
    """The same 0.5 m/s +x ramp closed in MuJoCo (scene.xml, velocity actuators on the base,
    ArmServo on the arm, 2 ms): steady-state error over the last second < 1 cm (measured
    1.3 mm; the base travels ≈ 1.98 m of the 2 m)."""
    scene = mujoco.MjModel.from_xml_path(str(ROBOT_SCENE_XML))
    data = mujoco.MjData(scene)
    robot = load_robot_model()
    ctrl = WholeBodyController(robot, q_def)
    servo = ArmServo.from_model(scene)
    data.qpos[:9] = q_def
    data.ctrl[:] = 0.0
    data.ctrl[3:9] = q_def[3:]
    mujoco.mj_forward(scene, data)
    p0, quat0 = _ee_pose(robot, q_def)
    v = np.array([0.5, 0.0, 0.0])
    twist = np.concatenate([v, np.zeros(3)])
    q_des = q_def[3:].copy()
    dt = scene.opt.timestep
    errors = []
    for i in range(2000):
        t = i * dt
        result = ctrl.compute(data.qpos[:9], p0 + v * t, quat0, twist, dt)
        assert result.ok
        data.ctrl[:3] = result.qdot[:3]
        q_des += result.qdot[3:] * dt
        data.ctrl[3:9] = servo.ctrl(q_des, result.qdot[3:])
        mujoco.mj_step(scene, data)
        p_now = data.site("ee").xpos
        errors.append(np.linalg.norm(p0 + v * (t + dt) - p_now))
    assert not data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
    assert max(errors[-500:]) < 0.01
    assert data.qpos[0] > 1.0  # the base carried most of the 2 m


def test_target_two_metres_ahead_makes_the_base_travel(
    model: mujoco.MjModel, q_def: np.ndarray
) -> None:
    """A step target 2 m ahead (+x): after 8 s the base has travelled >= 1.8 m and the arm is
    within 0.1 rad of q_def (locomotion: W3 has no base weight). Measured at 8 s: base
    ≈ 1.98 m, arm ≈ 0.05 rad, ee error < 1 mm."""
    ctrl = WholeBodyController(model, q_def)
    p0, quat0 = _ee_pose(model, q_def)
    goal = p0 + np.array([2.0, 0.0, 0.0])
    q, results = _run_kinematic(ctrl, q_def, lambda t: (goal, quat0, np.zeros(6)), 4000)
    assert q[0] >= 1.8
    assert np.max(np.abs(q[3:] - q_def[3:])) < 0.1
    assert np.linalg.norm(results[-1].task_error[:3]) < 0.01
    assert max(abs(r.qdot[0]) for r in results) <= 1.0 + 1e-9


def test_limits_never_exceeded_over_random_targets(
    model: mujoco.MjModel, q_def: np.ndarray
) -> None:
    """Seeded random targets (near and 3 m away, orientations up to 1.5 rad) for 20 s on a
    model whose arm ranges are narrowed to q_def ± 0.4 rad: every step keeps q within range
    and |q̇| within the velocity limits; both kinds of limit are reached."""
    narrow = load_robot_model()
    narrow.jnt_range[3:] = np.stack([q_def[3:] - 0.4, q_def[3:] + 0.4], axis=1)
    params = WholeBodyParams()
    ctrl = WholeBodyController(narrow, q_def, params)
    vmax = np.array([params.velocity_limits()[narrow.joint(j).name] for j in range(9)])
    lower, upper = narrow.jnt_range[3:, 0], narrow.jnt_range[3:, 1]
    rng = np.random.default_rng(8)
    p0, quat0 = _ee_pose(narrow, q_def)
    q = q_def.copy()
    near_pos_limit = at_vel_limit = 0
    for _segment in range(40):
        far = rng.random() < 0.3
        p_d = q[:3] * [1, 1, 0] + p0 + rng.normal(0.0, 3.0 if far else 0.4, 3)
        quat_d = _random_quat(rng, 1.5, quat0)
        twist = rng.normal(0.0, 0.3, 6)
        for _ in range(250):
            result = ctrl.compute(q, p_d, quat_d, twist, DT)
            assert result.ok
            assert np.all(np.abs(result.qdot) <= vmax * (1 + 1e-9))
            q = q + result.qdot * DT
            assert np.all(q[3:] >= lower - 1e-12) and np.all(q[3:] <= upper + 1e-12)
            near_pos_limit += bool(np.any(np.minimum(q[3:] - lower, upper - q[3:]) < 1e-3))
            at_vel_limit += bool(np.any(np.abs(result.qdot) >= vmax * (1 - 1e-6)))
    assert near_pos_limit > 100
    assert at_vel_limit > 100


def test_infeasible_bounds_report_not_ok(model: mujoco.MjModel, q_def: np.ndarray) -> None:
    """q well outside its range: the box is empty, ok is False and q̇ is zero."""
    ctrl = WholeBodyController(model, q_def)
    plain = PlainMinkWholeBody(model, q_def)
    q = q_def.copy()
    q[5] = np.pi + 0.2  # elbow range ±π
    p, quat = _ee_pose(model, q_def)
    for c in (ctrl, plain):
        result = c.compute(q, p, quat, np.zeros(6), DT)
        assert not result.ok
        assert not np.any(result.qdot)


def test_matches_plain_mink_formulation(model: mujoco.MjModel, q_def: np.ndarray) -> None:
    """The cached fast path returns the same q̇ (1e-8) as mink tasks + mink.solve_ik +
    np.linalg.pinv on 200 random states, including active bounds, scaled null space and a
    damping above its floor."""
    narrow = load_robot_model()
    narrow.jnt_range[3:] = np.stack([q_def[3:] - 0.6, q_def[3:] + 0.6], axis=1)
    rng = np.random.default_rng(9)
    vmax = np.array(list(WholeBodyParams().velocity_limits().values()))
    stats = {"active": 0, "scaled": 0, "damped": 0}
    for m in (model, narrow):
        fast = WholeBodyController(m, q_def)
        plain = PlainMinkWholeBody(m, q_def)
        for _ in range(100):
            q = _random_arm_state(rng, q_def, 0.6 if m is narrow else 2.0)
            p, quat = _ee_pose(m, q)
            p_d = p + rng.normal(0.0, rng.choice([0.01, 0.3, 2.0]), 3)
            quat_d = _random_quat(rng, rng.choice([0.1, 2.0]), quat)
            twist = rng.normal(0.0, 0.5, 6)
            dt = float(rng.choice([0.001, DT, 0.01]))
            a = fast.compute(q, p_d, quat_d, twist, dt)
            b = plain.compute(q, p_d, quat_d, twist, dt)
            assert a.ok and b.ok
            np.testing.assert_allclose(a.qdot_task, b.qdot_task, rtol=0, atol=1e-8)
            np.testing.assert_allclose(a.qdot, b.qdot, rtol=0, atol=1e-8)
            np.testing.assert_allclose(a.task_error, b.task_error, rtol=0, atol=1e-12)
            # The fast path takes w from a Cholesky of J_a J_aᵀ (squared condition number), the
            # plain one from det(J_a): a few digits apart only where w ≪ w_0 (k saturated).
            assert a.manipulability == pytest.approx(b.manipulability, rel=1e-6, abs=1e-12)
            stats["active"] += bool(np.any(np.abs(a.qdot_task) > 0.999 * vmax))
            stats["scaled"] += a.null_scale < 1.0
            stats["damped"] += a.damping > WholeBodyParams().damping_min
    assert min(stats.values()) >= 5, stats


def test_result_fields_are_copies(model: mujoco.MjModel, q_def: np.ndarray) -> None:
    ctrl = WholeBodyController(model, q_def)
    p, quat = _ee_pose(model, q_def)
    first = ctrl.compute(q_def, p + np.array([0.1, 0, 0]), quat, np.zeros(6), DT)
    saved = dataclasses.replace(first, qdot=first.qdot.copy(), task_error=first.task_error.copy())
    ctrl.compute(q_def, p - np.array([0.1, 0, 0]), quat, np.zeros(6), DT)
    np.testing.assert_array_equal(first.qdot, saved.qdot)
    np.testing.assert_array_equal(first.task_error, saved.task_error)


def test_set_tracking_gain_changes_k(model: mujoco.MjModel, q_def: np.ndarray) -> None:
    """K = diag(k_t·1_3, k_r·1_3) at runtime; invalid gains are rejected and change nothing."""
    ctrl = WholeBodyController(model, q_def)
    p, quat = _ee_pose(model, q_def)
    p_d = p + np.array([0.002, 0.0, 0.0])
    before = ctrl.compute(q_def, p_d, quat, np.zeros(6), DT)
    ctrl.set_tracking_gain(2.0, 0.5)
    assert ctrl.params.task_gain == (2.0, 2.0, 2.0, 0.5, 0.5, 0.5)
    after = ctrl.compute(q_def, p_d, quat, np.zeros(6), DT)
    np.testing.assert_allclose(after.qdot_task, 2.0 * before.qdot_task, rtol=1e-6, atol=1e-12)
    with pytest.raises(ValueError, match="task_gain must be finite"):
        ctrl.set_tracking_gain(-1.0, 0.1)
    assert ctrl.params.task_gain == (2.0, 2.0, 2.0, 0.5, 0.5, 0.5)


def test_null_space_at_a_singular_configuration(model: mujoco.MjModel, q_def: np.ndarray) -> None:
    """Arm stretched straight up (shoulder_lift = -π/2, elbow = 0): the whole-body J loses the
    vertical direction (σ_min/σ_max ≈ 4e-10, rank 5 at rcond 1e-9). The null-space part still
    has J q̇_null ≈ 0, the damping is at its maximum, and the result equals the plain mink one."""
    q = q_def.copy()
    q[4], q[5] = -np.pi / 2, 0.0
    J = _geometric_jacobian(model, q)
    sv = np.linalg.svd(J, compute_uv=False)
    assert sv[-1] / sv[0] < 1e-9
    p, quat = _ee_pose(model, q)
    params = WholeBodyParams()
    ctrl = WholeBodyController(model, q_def, params)
    plain = PlainMinkWholeBody(model, q_def, params)
    for p_d in (p, p + np.array([0.05, 0.02, -0.03])):
        a = ctrl.compute(q, p_d, quat, np.zeros(6), DT)
        b = plain.compute(q, p_d, quat, np.zeros(6), DT)
        assert a.ok and b.ok
        assert a.damping == pytest.approx(params.damping_max, rel=1e-6)
        assert np.linalg.norm(a.qdot_null) > 1e-3
        assert np.linalg.norm(J @ a.qdot_null) < 1e-10
        np.testing.assert_allclose(a.qdot, b.qdot, rtol=0, atol=1e-8)
