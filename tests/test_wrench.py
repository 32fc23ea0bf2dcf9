"""Tests of the F/T preprocessing (sign, tare, gravity compensation, filter, dead-band)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from cocarry.controllers.wrench import (
    GRAVITY_M_S2,
    WrenchParams,
    WrenchPipeline,
    apply_deadband,
    lowpass_coefficient,
)

G_WORLD = np.array([0.0, 0.0, -GRAVITY_M_S2])


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniformly random rotation matrix, Shape (3, 3)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1.0
    return q


def sensor_reading(
    R_world_site: np.ndarray,
    hand_mass_kg: float,
    hand_com_site_m: np.ndarray,
    force_obj_on_hand_world: np.ndarray,
    torque_obj_on_hand_world: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """What MuJoCo's force/torque sensors report in static equilibrium of the hand.

    The flange force/torque on the hand (about the site origin) balances gravity and what the
    object applies: f_flange + m g + F_obj = 0, tau_flange + c x m g + tau_obj = 0.
    """
    c_world = R_world_site @ hand_com_site_m
    f_world = -hand_mass_kg * G_WORLD - force_obj_on_hand_world
    tau_world = -np.cross(c_world, hand_mass_kg * G_WORLD) - torque_obj_on_hand_world
    return R_world_site.T @ f_world, R_world_site.T @ tau_world


def run(pipe: WrenchPipeline, f: np.ndarray, R: np.ndarray, tau=None, n: int = 400):
    out = np.zeros(3)
    for _ in range(n):
        out = pipe.update(f, R, tau)
    return out


def test_sign_and_tare_recover_the_human_force() -> None:
    rng = np.random.default_rng(0)
    m, com = 1.2, np.array([0.01, -0.02, 0.08])
    params = WrenchParams(hand_mass_kg=m, hand_com_site_m=(0.01, -0.02, 0.08))
    weight_share = np.array([0.0, 0.0, -5.6])  # object's weight share hanging on the hand
    for _ in range(20):
        R = random_rotation(rng)
        pipe = WrenchPipeline(params, dt=0.002)
        f, tau = sensor_reading(R, m, com, weight_share, np.zeros(3))
        pipe.tare(f, R, tau)
        F_h = rng.normal(scale=10.0, size=3)
        f, tau = sensor_reading(R, m, com, weight_share + F_h, np.zeros(3))
        out = run(pipe, f, R, tau)
        norm = np.linalg.norm(F_h)
        expected = F_h * (norm - params.deadband_n) / norm
        np.testing.assert_allclose(out, expected, rtol=1e-9, atol=1e-12)
        # Pulling the object away from the robot must read as a force in that direction.
        assert float(out @ F_h) > 0.0


def test_flipped_sign_would_be_detected() -> None:
    """The human pulls along +x: F_H must be +x (a flipped sign is positive feedback)."""
    R = np.eye(3)
    pipe = WrenchPipeline(WrenchParams(deadband_n=0.0), dt=0.002)
    f0, _ = sensor_reading(R, 0.0, np.zeros(3), np.zeros(3), np.zeros(3))
    pipe.tare(f0, R)
    f, _ = sensor_reading(R, 0.0, np.zeros(3), np.array([10.0, 0.0, 0.0]), np.zeros(3))
    assert f[0] == pytest.approx(-10.0)  # the raw sensor reads the opposite sign
    out = run(pipe, f, R)
    np.testing.assert_allclose(out, [10.0, 0.0, 0.0], rtol=1e-9)


def test_tare_maps_the_current_reading_to_exactly_zero() -> None:
    rng = np.random.default_rng(1)
    pipe = WrenchPipeline(WrenchParams(hand_mass_kg=0.7), dt=0.002)
    R = random_rotation(rng)
    f = rng.normal(scale=20.0, size=3)
    tau = rng.normal(scale=2.0, size=3)
    untared = run(pipe, f, R, tau, n=50)
    assert np.linalg.norm(untared) > 1.0  # weights show before the tare
    assert not pipe.is_tared
    pipe.tare(f, R, tau)
    assert pipe.is_tared
    np.testing.assert_array_equal(pipe.update(f, R, tau), np.zeros(3))
    np.testing.assert_allclose(pipe.torque_world_nm, np.zeros(3), atol=1e-15)


def test_tare_averages_samples() -> None:
    rng = np.random.default_rng(2)
    m = 0.9
    pipe = WrenchPipeline(WrenchParams(hand_mass_kg=m), dt=0.002)
    R = random_rotation(rng)
    samples = [rng.normal(scale=5.0, size=3) for _ in range(25)]
    pipe.tare_begin()
    for f in samples:
        pipe.add_tare_sample(f, R)
    assert pipe.tare_end() == 25
    expected = np.mean([R @ f + m * G_WORLD for f in samples], axis=0)
    np.testing.assert_allclose(pipe.force_bias_world_n, expected, rtol=1e-12, atol=1e-12)


def test_tare_call_order_is_checked() -> None:
    pipe = WrenchPipeline()
    with pytest.raises(RuntimeError, match="tare_begin"):
        pipe.add_tare_sample(np.zeros(3), np.eye(3))
    with pytest.raises(RuntimeError, match="tare_begin"):
        pipe.tare_end()
    pipe.tare_begin()
    with pytest.raises(RuntimeError, match="add_tare_sample"):
        pipe.tare_end()


def test_reorienting_the_hand_creates_no_fake_wrench() -> None:
    rng = np.random.default_rng(3)
    m, com = 1.5, np.array([0.02, 0.01, 0.10])
    compensated = WrenchPipeline(
        WrenchParams(hand_mass_kg=m, hand_com_site_m=(0.02, 0.01, 0.10)), dt=0.002
    )
    uncompensated = WrenchPipeline(WrenchParams(), dt=0.002)
    R0 = random_rotation(rng)
    f0, tau0 = sensor_reading(R0, m, com, np.zeros(3), np.zeros(3))
    compensated.tare(f0, R0, tau0)
    uncompensated.tare(f0, R0, tau0)
    worst_uncompensated_torque = 0.0
    for _ in range(10):
        R = random_rotation(rng)
        f, tau = sensor_reading(R, m, com, np.zeros(3), np.zeros(3))
        np.testing.assert_allclose(run(compensated, f, R, tau), np.zeros(3), atol=1e-9)
        np.testing.assert_allclose(compensated.torque_world_nm, np.zeros(3), atol=1e-9)
        # The hand's weight is constant in the world, so forces are fine even uncompensated ...
        np.testing.assert_allclose(run(uncompensated, f, R, tau), np.zeros(3), atol=1e-9)
        worst_uncompensated_torque = max(
            worst_uncompensated_torque, float(np.linalg.norm(uncompensated.torque_world_nm))
        )
    # ... but its gravity torque about the sensor changes with orientation.
    assert worst_uncompensated_torque > 0.5


def test_lowpass_step_response_is_the_exact_exponential() -> None:
    dt, fc = 0.002, 10.0
    pipe = WrenchPipeline(WrenchParams(cutoff_hz=fc, deadband_n=0.0), dt=dt)
    pipe.tare(np.zeros(3), np.eye(3))
    step = np.array([3.0, -4.0, 12.0])
    f_site = -step  # the sensor reads minus the human force (R = I, no bias)
    for k in range(1, 500):
        out = pipe.update(f_site, np.eye(3))
        expected = step * -math.expm1(-2.0 * math.pi * fc * k * dt)
        np.testing.assert_allclose(out, expected, rtol=1e-9)


def test_lowpass_coefficient_values() -> None:
    assert lowpass_coefficient(math.inf, 0.002) == 1.0
    # ros2 admittance_controller's 0.05 per sample at 500 Hz is ~4.08 Hz.
    fc_ros = -math.log(1.0 - 0.05) / (2.0 * math.pi * 0.002)
    assert lowpass_coefficient(fc_ros, 0.002) == pytest.approx(0.05, rel=1e-12)
    assert fc_ros == pytest.approx(4.08, abs=0.01)
    assert lowpass_coefficient(20.0, 0.002) == pytest.approx(0.2222, abs=1e-4)
    with pytest.raises(ValueError, match="cutoff_hz"):
        lowpass_coefficient(0.0, 0.002)
    with pytest.raises(ValueError, match="dt"):
        lowpass_coefficient(5.0, 0.0)


def test_no_filter_passes_through_and_accepts_flat_rotations() -> None:
    rng = np.random.default_rng(5)
    R = random_rotation(rng)
    pipe = WrenchPipeline(WrenchParams(cutoff_hz=math.inf, deadband_n=0.0), dt=0.002)
    f = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(pipe.update(f, R.ravel()), -(R @ f), rtol=1e-12)
    np.testing.assert_allclose(pipe.update([1, 2, 3], R), -(R @ f), rtol=1e-12)


def test_deadband_is_continuous_and_keeps_direction() -> None:
    rng = np.random.default_rng(4)
    delta = 0.5
    for _ in range(200):
        x = rng.normal(size=3) * rng.uniform(0.0, 2.0)
        y = apply_deadband(x, delta)
        nx = np.linalg.norm(x)
        if nx <= delta:
            np.testing.assert_array_equal(y, np.zeros(3))
        else:
            assert np.linalg.norm(y) == pytest.approx(nx - delta, rel=1e-12)
            np.testing.assert_allclose(np.cross(x, y), np.zeros(3), atol=1e-12)
            assert float(x @ y) > 0.0
        # 1-Lipschitz: no step anywhere, in particular at the band edge.
        x2 = x + rng.normal(scale=1e-3, size=3)
        assert np.linalg.norm(apply_deadband(x2, delta) - y) <= np.linalg.norm(x2 - x) * (1 + 1e-9)
    edge = np.array([0.0, delta * (1 + 1e-12), 0.0])
    assert np.linalg.norm(apply_deadband(edge, delta)) < 1e-11


def test_set_params_keeps_the_bias() -> None:
    pipe = WrenchPipeline(dt=0.002)
    pipe.tare(np.array([0.0, 0.0, 10.0]), np.eye(3))
    bias = pipe.force_bias_world_n
    pipe.set_params(WrenchParams(cutoff_hz=5.0))
    np.testing.assert_array_equal(pipe.force_bias_world_n, bias)
    assert pipe.filter_coefficient == pytest.approx(lowpass_coefficient(5.0, 0.002))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"cutoff_hz": 0.0}, "cutoff_hz"),
        ({"cutoff_hz": -1.0}, "cutoff_hz"),
        ({"deadband_n": -0.1}, "deadband_n"),
        ({"torque_deadband_nm": math.nan}, "torque_deadband_nm"),
        ({"hand_mass_kg": -1.0}, "hand_mass_kg"),
        ({"hand_com_site_m": (0.0, 0.0)}, "hand_com_site_m"),
    ],
)
def test_params_are_validated(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        WrenchParams(**kwargs)


def test_both_kernels_give_the_same_force_bit_for_bit() -> None:
    """The per-step force compiled and as Python: random readings and rotations, a hand
    weight, readings inside and outside the dead-band, a (3, 3) rotation too."""
    rng = np.random.default_rng(5)
    params = WrenchParams(hand_mass_kg=0.8, deadband_n=1.0)
    pipes = [WrenchPipeline(params, 0.002, kernel=k) for k in ("numba", "python")]
    for pipe in pipes:
        pipe.tare(np.array([0.0, 0.0, -9.0]), np.eye(3))
    for k in range(2000):
        q = rng.normal(size=4)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, q / np.linalg.norm(q))
        f = rng.normal(0.0, 3.0 if k % 3 else 0.2, 3)
        a, b = (p.update(f, R if k % 5 else R.reshape(3, 3)) for p in pipes)
        np.testing.assert_array_equal(a, b)
    assert np.any(a != 0.0)
