"""Recovery from faults: physics divergence (huge forces, a broken model, a fault right after
a reset) and exceptions in the real-time loop (:class:`SessionRunner`): said in a notice, reset
to home, and back to the start settings when a fault repeats within 1 s."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import FastParams, assert_still_steps, grip_gap_m, new_notices
from rerun.chunk import RrdReader

from cocarry.app.core import commands as cmd
from cocarry.app.core.runner import SessionRunner
from cocarry.app.core.session import Session
from cocarry.app.telemetry import blueprint as bp
from cocarry.app.telemetry.stream import Telemetry, TelemetryParams
from cocarry.app.tools.wsclient import wait_until


def _rrd_events(path: Path) -> list[str]:
    """Texts of the ``/events`` log of a recording."""
    texts: list[str] = []
    for chunk in RrdReader(str(path)).stream().collect().stream().to_chunks():
        if chunk.entity_path == bp.EVENTS:
            batch = chunk.to_record_batch()
            if "TextLog:text" in batch.schema.names:
                for row in batch.column("TextLog:text").to_pylist():
                    texts += row or []
    return texts


# ------------------------------------------------------------------------ physics faults
@pytest.mark.parametrize(("force_n", "max_steps"), [(1e4, 50), (1e5, 50), (1e6, 1), (1e9, 1)])
def test_huge_force_on_the_hand_is_detected_and_reset_within_0_1_s(
    force_n: float, max_steps: int, fast_params: FastParams
) -> None:
    """A huge force through the hand (``xfrc_applied``): 1e6 N and more are caught by the
    speed bound in the very step they act (MuJoCo's bad-acceleration warning came 1-4 steps
    later), 1e4-1e5 N within 0.1 s; the session is back home with the object re-grasped."""
    s = Session(fast_params())
    s.run(0.2)
    n0 = s.notice_count
    s.data.xfrc_applied[s.world.human.hand_body, :3] = (force_n, 0.0, 0.0)
    for _ in range(max_steps):  # max_steps * 2 ms of simulated time
        s.step()
        if s.auto_resets:
            break
    snap = s.latest()
    assert (snap.auto_resets, snap.resets) == (1, 1)
    notices = new_notices(s, n0)
    assert any(n.startswith("physics diverged (") and "reset to home" in n
               for n in notices), notices  # fmt: skip
    assert snap.t_s == 0.0  # the home state, settled and tared
    assert not np.any(s.data.xfrc_applied)
    assert grip_gap_m(s) < 2e-3
    assert np.allclose(snap.p_world_target, s.world.rest_target(), atol=1e-6)
    after = assert_still_steps(s, 0.5)
    assert after.auto_resets == 1 and float(np.abs(s.data.qvel).max()) < 1.0


def test_a_fault_in_the_model_is_rebuilt_from_the_start_settings(fast_params: FastParams) -> None:
    """An absurd (negative) object stiffness diverges at once, and again while the reset
    settles: the world is rebuilt from the start settings and runs normally."""
    s = Session(fast_params())
    s.run(0.1)
    joints = [j for j in range(s.model.njnt) if str(s.model.joint(j).name).startswith("obj_j")]
    stiffness = s.model.jnt_stiffness[joints].copy()
    version = s.model_version
    s.model.jnt_stiffness[joints] = -1e7
    n0 = s.notice_count
    s.step()
    notices = new_notices(s, n0)
    assert any(n.startswith("physics diverged") for n in notices), notices
    assert any("diverged while settling: rebuilt with the start settings" in n for n in notices)
    assert s.latest().auto_resets == 1 and s.model_version == version + 1
    np.testing.assert_array_equal(s.model.jnt_stiffness[joints], stiffness)
    assert_still_steps(s, 0.5)
    assert s.latest().auto_resets == 1 and s.world.warnings() == {}


def test_a_divergence_again_right_after_a_reset_restores_the_start_settings(
    fast_params: FastParams,
) -> None:
    """Two faults within 1 s: the second also brings back the start settings (a fault that
    survived the first reset may be in a setting, e.g. a controller parameter)."""
    s = Session(fast_params())
    s.submit(cmd.SetAdmittance(12.0, 60.0))
    s.run(0.05)
    hand = s.world.human.hand_body
    s.data.xfrc_applied[hand, :3] = (1e6, 0.0, 0.0)
    s.step()
    assert s.controller.params.admittance.mass_kg == (12.0, 12.0, 12.0)  # a reset keeps it
    s.run(0.1)
    n0 = s.notice_count
    s.data.xfrc_applied[hand, :3] = (1e6, 0.0, 0.0)
    s.step()
    assert any("again within 1 s of a reset: back to the start settings" in n
               for n in new_notices(s, n0))  # fmt: skip
    assert s.controller.params.admittance.mass_kg == (6.0, 6.0, 6.0)
    assert s.latest().auto_resets == 2
    assert_still_steps(s, 0.2)


# ------------------------------------------------------------------------ supervised loop
class _Fault:
    """Wraps ``session.wbc.compute``: raises ``times`` times, then calls through."""

    def __init__(self, session: Session, times: int) -> None:
        self.inner = session.wbc.compute
        self.left = times
        self.raised = 0

    def __call__(self, *args: Any, **kw: Any) -> Any:
        if self.left > 0:
            self.left -= 1
            self.raised += 1
            raise RuntimeError("injected fault")
        return self.inner(*args, **kw)


def test_an_exception_in_a_step_is_caught_reset_and_the_loop_goes_on(
    tmp_path: Path, fast_params: FastParams
) -> None:
    """The real-time :class:`SessionRunner` with a fault injected into one step: counted,
    said (notice and the recording's event log), the session reset, the thread lives on."""
    s = Session(fast_params())
    tel = Telemetry(s, TelemetryParams(file_period_s=0.1))
    path = tel.start_recording(path=tmp_path / "fault.rrd")
    runner = SessionRunner(s, speed=1.0)
    runner.start()
    tel.start()
    try:
        wait_until(lambda: s.latest().step > 100, what="the loop to run")
        fault = _Fault(s, times=1)
        s.wbc.compute = fault  # type: ignore[method-assign]
        wait_until(lambda: runner.errors == 1, what="the fault")
        after = s.latest().step
        wait_until(lambda: s.latest().step > after + 100, what="the loop to go on")
        assert runner.running and runner.errors == 1 and fault.raised == 1
        assert runner.last_error == "RuntimeError: injected fault"
        snap = s.latest()
        assert snap.auto_resets == 1 and snap.resets == 1
        text = "control step failed (RuntimeError: injected fault); reset to home"
        assert text in snap.notices
        assert np.all(np.isfinite(snap.qpos))
    finally:
        runner.stop()
        tel.close()
    assert text in _rrd_events(path)


def test_a_fault_in_every_step_falls_back_to_the_start_settings(fast_params: FastParams) -> None:
    """A step that always raises: the first failure resets, the next one (within 1 s)
    rebuilds the control laws from the start settings, which clears the fault here."""
    s = Session(fast_params())
    runner = SessionRunner(s, speed=1.0)
    runner.start()
    try:
        wait_until(lambda: s.latest().step > 50, what="the loop to run")
        s.wbc.compute = _Fault(s, times=10**9)  # type: ignore[method-assign]
        wait_until(lambda: runner.errors >= 2, what="two failures")
        errors = runner.errors
        after = s.latest().step
        wait_until(lambda: s.latest().step > after + 100, what="the loop to go on")
        assert runner.errors == errors == 2 and runner.running
        assert any("back to the start settings" in n for n in s.latest().notices)
    finally:
        runner.stop()
