"""The compiled step bookkeeping (:mod:`cocarry.app.core.step_kernel`) does what the numpy
path does: set-points, divergence checks and step-log rows alike, per call and over a
closed-loop run of the session."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from conftest import FastParams

from cocarry.app.core import commands as cmd
from cocarry.app.core import step_kernel
from cocarry.app.core.session import Session
from cocarry.app.core.steplog import CHANNELS
from cocarry.app.core.watchdog import DivergenceWatch
from cocarry.scenes.world import World


def _session(fast_params: FastParams, kernel: str, **overrides: object) -> Session:
    return Session(fast_params(object="partial", kernel=kernel, **overrides))


def test_a_session_logs_the_same_rows_with_either_kernel(fast_params: FastParams) -> None:
    """1500 steps of a carrying motion, the hand target sent at 20 Hz: every channel of every
    row within 1e-9 (the whole-body kernel's round-off), the servo set-points too."""
    sessions = {k: _session(fast_params, k) for k in ("numba", "python")}
    assert sessions["numba"]._kernel is step_kernel and sessions["python"]._kernel is None
    for name, s in sessions.items():
        p0 = s.world.human_target.copy()
        for k in range(1500):
            if k % 25 == 0:
                t = k * s.control_dt_s
                offset = [0.15 * math.sin(math.pi * t), 0.08 * math.sin(0.5 * math.pi * t), 0.0]
                s.submit(cmd.SetHandTarget.of(p0 + np.array(offset)))
            s.step()
        assert s.auto_resets == 0, name
    a, _ = sessions["numba"].log.since(0)
    b, _ = sessions["python"].log.since(0)
    assert a.shape == b.shape == (1500, len(CHANNELS))
    worst = np.abs(a - b).max(axis=0)
    assert worst.max() <= 1e-9, dict(zip(CHANNELS, worst.tolist(), strict=True))
    assert np.ptp(a[:, CHANNELS.index("v_h_x")]) > 0.05, "the hand did not move"
    np.testing.assert_allclose(sessions["numba"]._q_des, sessions["python"]._q_des, atol=1e-9)


def test_a_step_before_any_control_records_the_robot_itself(fast_params: FastParams) -> None:
    """Paused-then-taring steps have no reference yet: both paths log zeros and x_d = x_ee."""
    rows = []
    for kernel in ("numba", "python"):
        s = _session(fast_params, kernel)
        s._ref = None
        s._f_h = np.zeros(3)
        s._record()
        rows.append(s.log.row.copy())
    np.testing.assert_array_equal(rows[0], rows[1])


@pytest.mark.parametrize("seed", range(3))
def test_set_points_match_the_numpy_path(fast_params: FastParams, seed: int) -> None:
    """Random commands, some beyond the anti wind-up and the joint range, one NaN: the same
    ``q_des`` and ``ctrl`` bit for bit."""
    out = []
    for kernel in ("numba", "python"):
        s = _session(fast_params, kernel)
        r = np.random.default_rng(seed)
        for _ in range(200):
            qdot = r.normal(0.0, 30.0, 9)
            s._set_points(qdot, 0.002)
        nan = np.full(9, 0.1)
        nan[5] = math.nan
        s._set_points(nan, 0.002)
        out.append((s._q_des.copy(), s.data.ctrl.copy()))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
    assert math.isnan(out[0][0][2]) and not np.isnan(out[0][0][[0, 1, 3, 4, 5]]).any()


@pytest.mark.parametrize(
    "case", ["rest", "fast", "nan_qvel", "inf_qpos", "warning", "limit_exactly"]
)
def test_divergence_checks_match_the_numpy_path(case: str) -> None:
    """Each way a state can be bad (and two good ones): the same verdict and message."""
    world = World("rigid")
    d = world.data
    compiled = DivergenceWatch(d, speed_limit=10.0, compiled=True)
    numpy_path = DivergenceWatch(d, speed_limit=10.0)
    d.qvel[:] = 0.01
    if case == "fast":
        d.qvel[4] = -25.0
    elif case == "nan_qvel":
        d.qvel[2] = math.nan
    elif case == "inf_qpos":
        d.qpos[1] = math.inf
    elif case == "warning":
        d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number += 1
    elif case == "limit_exactly":
        d.qvel[:] = 0.0
        d.qvel[0] = 10.0
    why = compiled.diverged()
    assert why == numpy_path.diverged()
    assert (why is None) == (case in ("rest", "limit_exactly")), why
    assert (
        compiled._checks()[0]
        == step_kernel.check_state(d.qpos, d.qvel, d.warning.number, compiled._warn0_array, 10.0)[0]
    )


def test_warm_up_compiles_the_signatures_a_session_uses(fast_params: FastParams) -> None:
    """What the bench's start-up times: after :func:`warm_up`, a session's steps (control,
    a runtime tare, a divergence check) compile nothing more."""
    step_kernel.warm_up()
    functions = (step_kernel.set_points, step_kernel.check_state, step_kernel.record_row)
    before = [len(f.signatures) for f in functions]  # type: ignore[attr-defined]
    assert all(n >= 1 for n in before)
    s = _session(fast_params, "numba")
    s.run(0.05)
    s.submit(cmd.Tare())
    s.run(0.05)
    assert [len(f.signatures) for f in functions] == before  # type: ignore[attr-defined]
