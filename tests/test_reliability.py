"""Reliability and security (issue 8): bad input, physics faults, safety stops, loopback.

Every bad input gets a message (a notice in the snapshot) and the simulation keeps stepping
afterwards with a finite state. Headless tests drive :class:`app.session.Session` directly in
simulated time; the browser-side tests use a real ``ViserServer`` with raw websocket clients
(``tests/test_ui_server.py``); the supervised-loop and loopback tests use the product's
full stack (:func:`app.demo.start_demo`).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from app import commands as cmd
from app.runner import SessionRunner
from app.session import Session, SessionParams
from app.snapshot import Snapshot


def _fast(**kw: Any) -> SessionParams:
    """Shorter settling for tests that do not measure forces (the closed loop is the same)."""
    return SessionParams(settle_s=1.0, tare_average_s=0.2, **kw)


# ------------------------------------------------------------------------ helpers
def _new_notices(session: Session, count_before: int) -> list[str]:
    """Messages added since ``notice_count`` was ``count_before`` (all kept ones if more)."""
    snap = session.latest()
    fresh = snap.notice_count - count_before
    return list(snap.notices[-fresh:]) if fresh > 0 else []


def _assert_still_steps(session: Session, seconds: float = 0.1) -> Snapshot:
    """The session advances ``seconds`` of simulated time with a finite state."""
    before = session.latest()
    session.run(seconds)
    after = session.latest()
    assert after.step == before.step + round(seconds / session.control_dt_s)
    assert after.t_s > before.t_s or after.resets > before.resets
    for name in ("qpos", "f_h", "p_world_ee", "p_world_hand", "p_world_target", "qdot_cmd"):
        assert np.all(np.isfinite(getattr(after, name))), name
    return after


def _wait(pred: Any, timeout_s: float = 30.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def _rrd_events(path: Path) -> list[str]:
    """Texts of the ``/events`` log of a recording."""
    from rerun.chunk import RrdReader

    from app import blueprint as bp

    texts: list[str] = []
    for chunk in RrdReader(str(path)).stream().collect().stream().to_chunks():
        if chunk.entity_path == bp.EVENTS:
            batch = chunk.to_record_batch()
            if "TextLog:text" in batch.schema.names:
                for row in batch.column("TextLog:text").to_pylist():
                    texts += row or []
    return texts


def _grip_gap_m(session: Session) -> float:
    """Distance between the object's human end and the hand's grip [m] (0: grasped)."""
    m, d = session.model, session.data
    end = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "obj_end_human")
    grip = session.world.human.grip_site
    return float(np.linalg.norm(d.site_xpos[end] - d.site_xpos[grip]))


# ------------------------------------------------------------------------ object switches
def test_ten_object_and_controller_switches_per_second() -> None:
    """30 switches in 3 s (every 0.1 s: object and controller): no reset, no divergence;
    once the last tare is done the robot holds still and reads no force."""
    s = Session(SessionParams(object="rigid", controller="aci"))
    s.run(0.5)
    ee0 = s.latest().p_world_ee.copy()
    objects, controllers = ("rope", "partial", "rigid"), ("admittance", "aci")
    n0 = s.notice_count
    for k in range(30):
        s.submit(cmd.SetObject(objects[k % 3]))
        s.submit(cmd.SetController(controllers[k % 2]))
        s.run(0.1)
    notices = _new_notices(s, n0)
    assert "object: rigid" in notices and "controller: aci" in notices
    snap = _assert_still_steps(s, 2.0)
    assert snap.resets == 0 and s.world.warnings() == {}
    assert (snap.object_name, snap.controller) == ("rigid", "aci")
    assert "F/T sensor tared" in snap.notices
    assert snap.f_h_norm < 1.0
    assert np.linalg.norm(snap.p_world_ee - ee0) < 0.03


def test_reset_during_a_runtime_tare_does_not_keep_holding_the_robot() -> None:
    """An object switch starts a runtime tare (robot held ~0.8 s); a reset right after tares
    by itself: the old hold must not outlive it (it used to hold until its old deadline,
    which after the reset's clock restart meant seconds of a frozen robot)."""
    s = Session(SessionParams(object="rope", controller="admittance"))
    s.run(2.0)
    s.submit(cmd.SetObject("rigid"))
    s.run(0.1)
    s.submit(cmd.Reset())
    s.run(0.01)
    assert s.latest().resets == 1
    # The robot is controlled again: a pull makes it move within 1 s.
    ee0 = s.latest().p_world_ee.copy()
    target = s.world.human_target + np.array([0.15, 0.0, 0.0])
    s.submit(cmd.SetHandTarget.of(target))
    s.run(1.0)
    assert s.latest().p_world_ee[0] - ee0[0] > 0.02


def test_switching_again_while_taring_restarts_the_tare() -> None:
    """rope, then rigid 0.5 s later (the rope's tare was already collecting): the final tare
    uses rigid samples only, so the robot stays put and reads no force afterwards."""
    s = Session(SessionParams(object="rigid", controller="admittance"))
    s.run(0.5)
    ee0 = s.latest().p_world_ee.copy()
    s.submit(cmd.SetObject("rope"))
    s.run(0.5)
    s.submit(cmd.SetObject("rigid"))
    snap = _assert_still_steps(s, 3.0)
    assert snap.f_h_norm < 0.5
    assert np.linalg.norm(snap.p_world_ee - ee0) < 0.02


# ------------------------------------------------------------------------ physics faults
@pytest.mark.parametrize("force_n", [1e5, 1e6, 1e9])
def test_huge_force_on_the_hand_is_detected_in_one_step_and_reset(force_n: float) -> None:
    """A huge force through the hand (``xfrc_applied``) is caught by the speed bound in the
    very step it acts (MuJoCo's bad-acceleration warning comes 1-4 steps later, or never
    for 1e4 N); the session is back home with the object re-grasped in that same step."""
    s = Session(_fast())
    s.run(0.2)
    n0 = s.notice_count
    s.data.xfrc_applied[s.world.human.hand_body, :3] = (force_n, 0.0, 0.0)
    s.step()  # 2 ms of simulated time: detected and recovered within 0.1 s
    snap = s.latest()
    assert (snap.auto_resets, snap.resets) == (1, 1)
    notices = _new_notices(s, n0)
    assert any(n.startswith("physics diverged (joint speed") and "reset to home" in n
               for n in notices), notices  # fmt: skip
    assert snap.t_s == 0.0  # the home state, settled and tared
    assert not np.any(s.data.xfrc_applied)
    assert _grip_gap_m(s) < 2e-3
    assert np.allclose(snap.p_world_target, s.world.rest_target(), atol=1e-6)
    after = _assert_still_steps(s, 0.5)
    assert after.auto_resets == 1 and float(np.abs(s.data.qvel).max()) < 1.0


def test_a_fault_in_the_model_is_rebuilt_from_the_start_settings() -> None:
    """An absurd (negative) object stiffness diverges at once, and again while the reset
    settles: the world is rebuilt from the start settings and runs normally."""
    s = Session(_fast())
    s.run(0.1)
    joints = [j for j in range(s.model.njnt) if str(s.model.joint(j).name).startswith("obj_j")]
    stiffness = s.model.jnt_stiffness[joints].copy()
    version = s.model_version
    s.model.jnt_stiffness[joints] = -1e7
    n0 = s.notice_count
    s.step()
    notices = _new_notices(s, n0)
    assert any(n.startswith("physics diverged") for n in notices), notices
    assert any("diverged while settling: rebuilt with the start settings" in n for n in notices)
    assert s.latest().auto_resets == 1 and s.model_version == version + 1
    np.testing.assert_array_equal(s.model.jnt_stiffness[joints], stiffness)
    _assert_still_steps(s, 0.5)
    assert s.latest().auto_resets == 1 and s.world.warnings() == {}


def test_a_divergence_again_right_after_a_reset_restores_the_start_settings() -> None:
    """Two faults within 1 s: the second also brings back the start settings (a fault that
    survived the first reset may be in a setting, e.g. a controller parameter)."""
    s = Session(_fast())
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
               for n in _new_notices(s, n0))  # fmt: skip
    assert s.controller.params.admittance.mass_kg == (6.0, 6.0, 6.0)
    assert s.latest().auto_resets == 2
    _assert_still_steps(s, 0.2)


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


def test_an_exception_in_a_step_is_caught_reset_and_the_loop_goes_on(tmp_path: Path) -> None:
    """The real-time :class:`SessionRunner` with a fault injected into one step: counted,
    said (notice and the recording's event log), the session reset, the thread lives on."""
    from app.telemetry import Telemetry, TelemetryParams

    s = Session(_fast())
    tel = Telemetry(s, TelemetryParams(file_period_s=0.1))
    path = tel.start_recording(path=tmp_path / "fault.rrd")
    runner = SessionRunner(s, speed=1.0)
    runner.start()
    tel.start()
    try:
        _wait(lambda: s.latest().step > 100, what="the loop to run")
        fault = _Fault(s, times=1)
        s.wbc.compute = fault  # type: ignore[method-assign]
        _wait(lambda: runner.errors == 1, what="the fault")
        after = s.latest().step
        _wait(lambda: s.latest().step > after + 100, what="the loop to go on")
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


def test_a_fault_in_every_step_falls_back_to_the_start_settings() -> None:
    """A step that always raises: the first failure resets, the next one (within 1 s)
    rebuilds the control laws from the start settings, which clears the fault here."""
    s = Session(_fast())
    runner = SessionRunner(s, speed=1.0)
    runner.start()
    try:
        _wait(lambda: s.latest().step > 50, what="the loop to run")
        s.wbc.compute = _Fault(s, times=10**9)  # type: ignore[method-assign]
        _wait(lambda: runner.errors >= 2, what="two failures")
        errors = runner.errors
        after = s.latest().step
        _wait(lambda: s.latest().step > after + 100, what="the loop to go on")
        assert runner.errors == errors == 2 and runner.running
        assert any("back to the start settings" in n for n in s.latest().notices)
    finally:
        runner.stop()
