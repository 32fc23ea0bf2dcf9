"""Tests of the exact-ZOH admittance M v' + D v = F."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cocarry.controllers.admittance import Admittance, AdmittanceParams


def analytic(F: np.ndarray, M: np.ndarray, D: np.ndarray, v0: np.ndarray, t: float) -> np.ndarray:
    """Solution of M v' + D v = F (constant F) from v(0) = v0."""
    return F / D + (v0 - F / D) * np.exp(-D * t / M)


def test_step_response_matches_the_analytic_solution_at_every_sample() -> None:
    M = np.array([6.0, 2.0, 10.0])
    D = np.array([30.0, 50.0, 5.0])
    F = np.array([12.0, -7.0, 0.3])
    dt = 0.002
    adm = Admittance(AdmittanceParams(mass_kg=tuple(M), damping_ns_m=tuple(D)), dt=dt)
    for k in range(1, 3001):
        v = adm.update(F)
        expected = F / D * (1.0 - np.exp(-D * k * dt / M))
        np.testing.assert_allclose(v, expected, rtol=1e-9, atol=0.0)
    for _ in range(25000):  # 56 s: beyond 20 time constants of the slowest axis (2 s)
        adm.update(F)
    np.testing.assert_allclose(adm.v, F / D, rtol=1e-9)  # steady state F / D


def test_paper_defaults_and_time_constant() -> None:
    p = AdmittanceParams()
    assert p.mass_kg == (6.0, 6.0, 6.0)
    assert p.damping_ns_m == (30.0, 30.0, 30.0)
    assert p.time_constant_s == pytest.approx((0.2, 0.2, 0.2))


def test_free_decay_from_an_initial_velocity() -> None:
    adm = Admittance(dt=0.002)
    v0 = np.array([0.3, -0.1, 0.05])
    adm.reset(v0)
    for k in range(1, 500):
        v = adm.update(np.zeros(3))
        np.testing.assert_allclose(v, v0 * math.exp(-30.0 / 6.0 * k * 0.002), rtol=1e-9)
    adm.reset()
    np.testing.assert_array_equal(adm.v, np.zeros(3))


def test_parameter_change_mid_run_does_not_jump() -> None:
    dt = 0.002
    F = np.array([10.0, 5.0, -3.0])
    adm = Admittance(AdmittanceParams(), dt=dt)
    for _ in range(100):
        v_before = adm.update(F)
    new = AdmittanceParams(mass_kg=2.0, damping_ns_m=(10.0, 60.0, 20.0))
    adm.set_params(new)
    np.testing.assert_array_equal(adm.v, v_before)  # state untouched
    M = np.array(new.mass_kg)
    D = np.array(new.damping_ns_m)
    v = v_before
    for k in range(1, 1000):
        v_prev = v
        v = adm.update(F)
        np.testing.assert_allclose(v, analytic(F, M, D, v_before, k * dt), rtol=1e-9)
        # One sample moves v by at most |F/D - v| (1 - e^{-D dt/M}): no step in the output.
        bound = np.abs(F / D - v_prev) * -np.expm1(-D * dt / M)
        assert np.all(np.abs(v - v_prev) <= bound * (1 + 1e-12) + 1e-15)


def test_variable_dt_is_exact_for_a_held_force() -> None:
    F = np.array([4.0, -2.0, 1.0])
    one = Admittance(dt=0.002)
    two = Admittance(dt=0.002)
    for _ in range(50):
        v_one = one.update(F)
        two.update(F, dt=0.001)
        v_two = two.update(F, dt=0.001)
        np.testing.assert_allclose(v_two, v_one, rtol=1e-12)
    # dt=None returns to the nominal period.
    np.testing.assert_allclose(two.update(F), one.update(F), rtol=1e-12)


def test_returned_velocity_is_not_an_alias_of_the_state() -> None:
    adm = Admittance()
    v = adm.update(np.ones(3))
    v[:] = 100.0
    assert np.all(adm.v < 1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mass_kg": 0.0}, "mass_kg"),
        ({"mass_kg": (1.0, -1.0, 1.0)}, "mass_kg"),
        ({"damping_ns_m": (1.0, 2.0)}, "damping_ns_m"),
        ({"damping_ns_m": math.inf}, "damping_ns_m"),
    ],
)
def test_params_are_validated(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        AdmittanceParams(**kwargs)


def test_scalars_are_broadcast_and_bad_inputs_rejected() -> None:
    p = AdmittanceParams(mass_kg=3, damping_ns_m=12.5)
    assert p.mass_kg == (3.0, 3.0, 3.0)
    assert p.damping_ns_m == (12.5, 12.5, 12.5)
    with pytest.raises(ValueError, match="dt"):
        Admittance(p, dt=0.0)
    with pytest.raises(ValueError, match="v0"):
        Admittance(p).reset([1.0, 2.0])
