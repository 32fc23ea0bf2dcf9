"""The MoCap sensor model: rate, hold, latency, differentiation, noise, validation."""

from __future__ import annotations

import numpy as np
import pytest

from cocarry.scenes.mocap import MocapParams, MocapSensor

DT = 0.002


def _run(params: MocapParams, v_true: np.ndarray, seconds: float = 1.0):
    sensor = MocapSensor(params)
    sensor.reset(np.zeros(3))
    out_p, out_v, changes = [], [], 0
    last = None
    for k in range(round(seconds / DT)):
        t = k * DT
        p, v = sensor.update(t, v_true * t)
        if last is None or not np.array_equal(p, last):
            changes += 1
        last = p.copy()
        out_p.append(p.copy())
        out_v.append(v.copy())
    return np.array(out_p), np.array(out_v), changes


def test_samples_at_rate_and_holds_between() -> None:
    _, _, changes = _run(MocapParams(rate_hz=60.0), np.array([0.3, 0.0, 0.0]), seconds=1.0)
    assert 59 <= changes <= 61


def test_constant_velocity_is_measured_exactly_without_noise() -> None:
    v = np.array([0.3, -0.2, 0.1])
    _, vs, _ = _run(MocapParams(rate_hz=60.0), v)
    np.testing.assert_allclose(vs[100:], np.tile(v, (len(vs) - 100, 1)), atol=1e-9)


def test_latency_delays_position() -> None:
    v = np.array([0.5, 0.0, 0.0])
    ps, _, _ = _run(MocapParams(rate_hz=500.0, latency_s=0.1), v)
    # At t = 0.8 s the measurement shows the position of t = 0.7 s.
    k = int(0.8 / DT)
    assert ps[k, 0] == pytest.approx(0.5 * 0.7, abs=1e-9)


def test_noise_is_seeded_and_has_the_requested_spread() -> None:
    a, _, _ = _run(MocapParams(rate_hz=500.0, noise_m=0.002, seed=3), np.zeros(3))
    b, _, _ = _run(MocapParams(rate_hz=500.0, noise_m=0.002, seed=3), np.zeros(3))
    np.testing.assert_array_equal(a, b)
    assert np.std(a) == pytest.approx(0.002, rel=0.15)


@pytest.mark.parametrize(
    "kwargs",
    [{"rate_hz": 0.0}, {"rate_hz": float("nan")}, {"latency_s": -0.1}, {"noise_m": 1.0}],
)
def test_invalid_parameters_are_rejected(kwargs) -> None:
    with pytest.raises(ValueError, match="mocap"):
        MocapParams(**kwargs)
