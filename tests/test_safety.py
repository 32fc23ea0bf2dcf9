"""Tests of the safety monitor: uniform clamping, controlled stop, hysteresis, recovery."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cocarry.controllers.safety import (
    UR16E_MAX_JOINT_SPEED_RAD_S,
    SafetyMonitor,
    SafetyOutput,
    SafetyParams,
)

DT = 0.002
P = SafetyParams()
QMAX = np.array(UR16E_MAX_JOINT_SPEED_RAD_S)
AJ = np.array(P.stop_decel_joint_rad_s2)
REL = 1e-9  # rounding slack on limits


def within_limits(q: np.ndarray, p: SafetyParams = P) -> bool:
    return bool(
        math.hypot(q[0], q[1]) <= p.max_base_speed_m_s * (1 + REL)
        and abs(q[2]) <= p.max_base_yaw_rate_rad_s * (1 + REL)
        and np.all(np.abs(q[3:]) <= np.array(p.max_joint_speed_rad_s) * (1 + REL))
    )


def step_within_rate(prev: np.ndarray, new: np.ndarray, dt: float, p: SafetyParams = P) -> bool:
    d = new - prev
    slack = 1 + 1e-9
    return bool(
        math.hypot(d[0], d[1]) <= p.stop_decel_base_m_s2 * dt * slack + 1e-15
        and abs(d[2]) <= p.stop_decel_yaw_rad_s2 * dt * slack + 1e-15
        and np.all(np.abs(d[3:]) <= np.array(p.stop_decel_joint_rad_s2) * dt * slack + 1e-15)
    )


def cruise() -> np.ndarray:
    """A command inside all limits, with every component non-zero."""
    return np.array([0.6, -0.3, 0.8, 1.0, -1.5, 2.0, -0.5, 0.7, 2.5])


def test_commands_within_limits_pass_through() -> None:
    mon = SafetyMonitor()
    out = mon.filter(cruise(), 10.0, True, DT)
    assert isinstance(out, SafetyOutput)
    assert out.state == "ok" and out.reason == ""
    np.testing.assert_array_equal(out.qdot, cruise())


def test_clamp_scales_the_whole_vector_uniformly() -> None:
    rng = np.random.default_rng(30)
    mon = SafetyMonitor()
    n_clamped = 0
    for _ in range(2000):
        cmd = rng.normal(size=9) * rng.choice([0.1, 1.0, 5.0])
        out = mon.filter(cmd, 5.0, True, DT)
        assert within_limits(out.qdot)
        # Same direction: out = s cmd with 0 < s <= 1.
        s = float(out.qdot @ cmd) / float(cmd @ cmd)
        assert 0.0 < s <= 1.0 + 1e-12
        np.testing.assert_allclose(out.qdot, s * cmd, rtol=1e-12, atol=1e-15)
        if s < 1.0:
            n_clamped += 1
            assert out.state == "clamped" and "scaled" in out.reason
            # Uniform scaling is tight: some limit is exactly active.
            tight = max(
                math.hypot(out.qdot[0], out.qdot[1]) / P.max_base_speed_m_s,
                abs(out.qdot[2]) / P.max_base_yaw_rate_rad_s,
                float(np.max(np.abs(out.qdot[3:]) / QMAX)),
            )
            assert tight == pytest.approx(1.0, rel=1e-12)
        else:
            assert out.state == "ok"
    assert n_clamped > 200
    # The base limit is on the planar norm, not per axis.
    out = mon.filter(np.array([0.8, 0.8, 0, 0, 0, 0, 0, 0, 0]), 0.0, True, DT)
    assert out.state == "clamped"
    assert math.hypot(out.qdot[0], out.qdot[1]) == pytest.approx(1.0, rel=1e-12)


def run_force_profile(mon: SafetyMonitor, forces: list[float]) -> list[SafetyOutput]:
    return [mon.filter(cruise(), f, True, DT) for f in forces]


def test_stop_triggers_above_the_limit_and_releases_only_after_the_hold() -> None:
    mon = SafetyMonitor()
    assert run_force_profile(mon, [150.0])[-1].state == "ok"  # at the limit: no trip
    outs = run_force_profile(mon, [150.5])
    assert outs[-1].state == "protective_stop" and "150.5" in outs[-1].reason
    # Above the release level the stop holds however long it lasts.
    outs = run_force_profile(mon, [120.0] * 1000)
    assert all(o.state == "protective_stop" for o in outs)
    assert mon.is_stopped
    np.testing.assert_array_equal(outs[-1].qdot, np.zeros(9))
    # Below the release level for 0.5 s, then one sample above it: the hold restarts.
    outs = run_force_profile(mon, [70.0] * 250 + [80.0])
    assert all(o.state == "protective_stop" for o in outs)
    hold_steps = round(P.release_hold_s / DT)  # 500
    outs = run_force_profile(mon, [70.0] * (hold_steps - 1))
    assert all(o.state == "protective_stop" for o in outs)
    np.testing.assert_array_equal(outs[-1].qdot, np.zeros(9))
    out = run_force_profile(mon, [70.0])[-1]
    assert out.state == "recovering" and "released" in out.reason
    assert np.any(out.qdot)


def test_stop_is_monotone_with_bounded_deceleration() -> None:
    mon = SafetyMonitor()
    v0 = mon.filter(cruise(), 0.0, True, DT).qdot
    rng = np.random.default_rng(31)
    prev = v0
    outs = []
    for _ in range(400):
        # Commands during the stop are ignored, whatever they are.
        out = mon.filter(rng.normal(size=9) * 3.0, 200.0, True, DT)
        assert out.state == "protective_stop"
        assert np.all(np.abs(out.qdot) <= np.abs(prev))  # every component shrinks
        assert step_within_rate(prev, out.qdot, DT)
        np.testing.assert_allclose(np.cross(out.qdot[:3], v0[:3]), 0.0, atol=1e-12)
        s = float(out.qdot @ v0) / float(v0 @ v0)
        np.testing.assert_allclose(out.qdot, s * v0, rtol=1e-12, atol=1e-15)
        outs.append(out.qdot)
        prev = out.qdot
    # Stop time: the slowest group at its deceleration bound.
    t_stop = max(
        math.hypot(v0[0], v0[1]) / P.stop_decel_base_m_s2,
        abs(v0[2]) / P.stop_decel_yaw_rad_s2,
        float(np.max(np.abs(v0[3:]) / AJ)),
    )
    first_zero = next(i for i, q in enumerate(outs) if not np.any(q))
    assert first_zero == math.ceil(t_stop / DT - 1e-9) - 1
    assert all(not np.any(q) for q in outs[first_zero:])
    # It is a ramp, not an instant jump.
    assert first_zero > 50


def test_qp_failure_stops_and_recovers_after_the_hold() -> None:
    mon = SafetyMonitor()
    mon.filter(cruise(), 0.0, True, DT)
    out = mon.filter(cruise(), 0.0, False, DT)
    assert out.state == "qp_failed" and "QP" in out.reason
    assert step_within_rate(cruise(), out.qdot, DT)
    # A non-finite command is a QP failure too; the output stays finite.
    out = mon.filter(np.full(9, np.nan), 0.0, True, DT)
    assert out.state == "qp_failed" and np.all(np.isfinite(out.qdot))
    # A force trip during a QP stop takes precedence.
    out = mon.filter(cruise(), 300.0, False, DT)
    assert out.state == "protective_stop"
    outs = [mon.filter(cruise(), 0.0, True, DT) for _ in range(500)]
    assert outs[-2].state == "protective_stop" and outs[-1].state == "recovering"


def test_non_finite_force_trips() -> None:
    mon = SafetyMonitor()
    out = mon.filter(cruise(), math.nan, True, DT)
    assert out.state == "protective_stop" and "not finite" in out.reason


def test_recovery_ramps_up_with_bounded_acceleration_then_passes_through() -> None:
    mon = SafetyMonitor(SafetyParams(release_hold_s=0.0))
    mon.filter(cruise(), 0.0, True, DT)
    for _ in range(400):
        mon.filter(cruise(), 200.0, True, DT)
    assert mon.is_stopped
    prev = mon.qdot
    target = 2.0 * cruise()  # beyond the limits: recovery heads for the clamped command
    states = []
    for _ in range(400):
        out = mon.filter(target, 0.0, True, DT)
        assert step_within_rate(prev, out.qdot, DT)
        assert within_limits(out.qdot)
        states.append(out.state)
        prev = out.qdot
    assert states[0] == "recovering" and states[-1] == "clamped"
    n_rec = states.count("recovering")
    assert states[:n_rec] == ["recovering"] * n_rec  # recovers once, then stays
    expected = SafetyMonitor().filter(target, 0.0, True, DT).qdot
    np.testing.assert_allclose(prev, expected, rtol=1e-12)


def test_limits_never_exceeded_on_random_inputs() -> None:
    rng = np.random.default_rng(32)
    params = SafetyParams(release_hold_s=0.05)
    mon = SafetyMonitor(params)
    prev = mon.qdot
    seen: set[str] = set()
    for _ in range(20000):
        cmd = rng.normal(size=9) * rng.choice([0.2, 1.0, 4.0])
        if rng.random() < 0.002:
            cmd[rng.integers(9)] = np.inf
        force = float(rng.choice([10.0, 80.0, 200.0], p=[0.95, 0.03, 0.02]))
        qp_ok = bool(rng.random() > 0.002)
        dt = float(rng.uniform(0.001, 0.004))
        out = mon.filter(cmd, force, qp_ok, dt)
        seen.add(out.state)
        assert np.all(np.isfinite(out.qdot))
        assert within_limits(out.qdot, params)
        if out.state in ("protective_stop", "qp_failed", "recovering"):
            assert step_within_rate(prev, out.qdot, dt, params)
        prev = out.qdot
    assert seen == {"ok", "clamped", "protective_stop", "qp_failed", "recovering"}


def test_reset_and_set_params() -> None:
    mon = SafetyMonitor()
    mon.filter(cruise(), 500.0, True, DT)
    mon.reset()
    assert mon.state == "ok"
    np.testing.assert_array_equal(mon.qdot, np.zeros(9))
    mon.set_params(SafetyParams(max_base_speed_m_s=0.1))
    out = mon.filter(cruise(), 0.0, True, DT)
    assert out.state == "clamped"
    assert math.hypot(out.qdot[0], out.qdot[1]) == pytest.approx(0.1, rel=1e-12)
    with pytest.raises(ValueError, match="shape"):
        mon.filter(np.zeros(6), 0.0, True, DT)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"max_force_n": 0.0}, "max_force_n"),
        ({"release_force_n": 150.0}, "hysteresis"),
        ({"release_force_n": -1.0}, "release_force_n"),
        ({"release_hold_s": -1.0}, "release_hold_s"),
        ({"max_base_speed_m_s": math.inf}, "max_base_speed_m_s"),
        ({"max_joint_speed_rad_s": (1.0, 2.0)}, "max_joint_speed_rad_s"),
        ({"stop_decel_joint_rad_s2": 0.0}, "stop_decel_joint_rad_s2"),
        ({"stop_decel_yaw_rad_s2": -3.0}, "stop_decel_yaw_rad_s2"),
    ],
)
def test_params_are_validated(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SafetyParams(**kwargs)


def test_ur16e_defaults() -> None:
    assert P.max_joint_speed_rad_s == pytest.approx(
        tuple(math.radians(d) for d in (120, 120, 180, 180, 180, 180)), abs=1e-3
    )
    assert P.max_force_n == 150.0 and P.release_force_n < P.max_force_n


@pytest.mark.parametrize("seed", range(3))
def test_both_kernels_make_the_same_commands_states_and_reasons(seed: int) -> None:
    """Random commands (some beyond each limit), forces that trip and release, failed QPs and
    non-finite commands: the compiled usual step and the Python path agree bit for bit, in
    the output, the state and the reason, every step."""
    rng = np.random.default_rng(seed)
    monitors = [SafetyMonitor(kernel="numba"), SafetyMonitor(kernel="python")]
    states = set()
    for k in range(3000):
        cmd = rng.normal(0.0, [0.6, 0.6, 1.0, 1.5, 1.5, 2.0, 2.0, 2.0, 2.0])
        force = 200.0 if 1000 <= k < 1050 else abs(rng.normal(20.0, 10.0))
        qp_ok = not (2000 <= k < 2010)
        if k == 2500:
            cmd[4] = math.nan
        outs = []
        for m in monitors:
            out = np.zeros(9)
            state = m.filter_into(cmd, force, qp_ok, 0.002, out)
            outs.append((out, state, m.reason))
        (a, state_a, why_a), (b, state_b, why_b) = outs
        np.testing.assert_array_equal(a, b)
        assert (state_a, why_a) == (state_b, why_b), k
        states.add(state_a)
    assert states == {"ok", "clamped", "protective_stop", "qp_failed", "recovering"}
