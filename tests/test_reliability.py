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


@pytest.fixture(scope="module")
def session() -> Session:
    """One partial/ACI session for the tests that leave it as they found it."""
    return Session(_fast())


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


# ------------------------------------------------------------------------ bad values (API)
BAD_PARAMETERS = [
    (cmd.SetAdmittance(0.0, 30.0), "mass_kg must be finite and in (0, inf) [kg], got 0.0"),
    (cmd.SetAdmittance(6.0, 0.0), "damping_ns_m must be finite and in (0, inf) [N·s/m]"),
    (cmd.SetAdmittance(float("nan"), 30.0), "mass_kg must be finite and in (0, inf)"),
    (cmd.SetReference(0.0, 1e-4), "window_s must be in [0.004, 10] [s]"),
    (cmd.SetReference(1e-9, 1e-4), "window_s must be in [0.004, 10] [s]"),
    (cmd.SetReference(0.25, 0.0), "eps_m must be in (0, 1] [m], got 0.0"),
    (cmd.SetReference(0.25, -1.0), "eps_m must be in (0, 1] [m], got -1.0"),
    (cmd.SetTrackingGain(0.0, 0.1), "task_gain must be finite and in (0, inf)"),
    (cmd.SetTrackingGain(1e6, 0.1), "tracking gains must be in (0, 500] [1/s]"),
    (cmd.SetHumanArm(0.0, 40.0), "stiffness_n_m must be > 0"),
    (cmd.SetHumanArm(500.0, -1.0), "damping_ns_m must be >= 0"),
    (cmd.SetMocap(0.0), "rate_hz must be in [1, 2000] Hz"),
    (cmd.SetDeformability(1.5), "deformability must be in [0, 1], got 1.5"),
    (cmd.SetObject("banana"), "valid presets: rigid, partial, rope"),
    (cmd.SetController("pid"), "valid names: 'aci', 'admittance'"),
    (cmd.SetPaused("no"), "paused must be True or False"),  # type: ignore[arg-type]
]


@pytest.mark.parametrize(
    ("command", "message"),
    BAD_PARAMETERS,
    ids=[f"{type(c).__name__}-{i}" for i, (c, _) in enumerate(BAD_PARAMETERS)],
)
def test_invalid_parameters_are_rejected_and_the_old_values_kept(
    session: Session, command: cmd.Command, message: str
) -> None:
    """M -> 0, D -> 0, W_l -> 0, eps <= 0, absurd gains, unknown names: a notice that says the
    valid range, nothing changed, the simulation steps on."""
    before = (session.controller.params, session.wbc.params, session.world.human_params,
              session.mocap.params)  # fmt: skip
    name, ctrl = session.latest().object_name, session.latest().controller
    n0 = session.notice_count
    session.submit(command)
    snap = _assert_still_steps(session, 0.05)
    notices = _new_notices(session, n0)
    assert any(n.startswith(f"rejected {type(command).__name__}: ") and message in n
               for n in notices), notices  # fmt: skip
    assert session.controller.params == before[0] and session.wbc.params == before[1]
    assert session.world.human_params == before[2] and session.mocap.params == before[3]
    assert (snap.object_name, snap.controller, snap.paused) == (name, ctrl, False)


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ((float("nan"), 0.0, 1.0), "rejected SetHandTarget: hand target must be 3 finite numbers"),
        ((float("inf"), 0.0, 0.0), "rejected SetHandTarget: hand target must be 3 finite numbers"),
        ((1e9, -1e9, 1e9), "hand target clamped to the workspace"),
        ((40.0, 0.0, 1.0), "hand target clamped to the workspace"),
        ((2.0, 0.0, -5.0), "hand target clamped to the workspace"),
    ],
)
def test_bad_hand_targets_are_rejected_or_clamped(
    session: Session, bad: tuple[float, float, float], message: str
) -> None:
    session.run(1.0)  # clamp notices are rate limited to one per second of simulated time
    hand = session.world.human_hand_pos()
    n0 = session.notice_count
    session.submit(cmd.SetHandTarget(bad))
    session.step()
    assert any(n.startswith(message) for n in _new_notices(session, n0))
    target = session.latest().p_world_target
    ws = session.params.workspace
    assert np.all(target >= np.array(ws.lower) - 1e-9) and np.all(target <= np.array(ws.upper))
    assert np.linalg.norm(target - hand) <= ws.max_step_m + 1e-9
    _assert_still_steps(session, 0.1)
    session.submit(cmd.SetHandTarget.of(session.world.rest_target()))
    session.run(0.5)


def test_clamp_notices_do_not_flood(session: Session) -> None:
    """A drag that stays outside the workspace for 1 s gets one notice, not 500."""
    session.run(1.0)
    n0 = session.notice_count
    for _ in range(500):
        session.submit(cmd.SetHandTarget((40.0, 0.0, 1.0)))
        session.step()
    clamps = [n for n in _new_notices(session, n0) if "clamped" in n]
    assert 1 <= len(clamps) <= 2
    session.submit(cmd.SetHandTarget.of(session.world.rest_target()))
    session.run(2.0)


# ------------------------------------------------------------------------ dragged too far
@pytest.mark.parametrize("obj", ["rigid", "rope"])
def test_a_hand_dragged_far_away_is_clamped_and_the_object_holds(obj: str) -> None:
    """The gizmo pulled 5 m away (then 3 m up and sideways) at every step for 3 s: each target
    is clamped to 0.6 m from the hand, the arm pulls with at most its 250 N per axis, the robot
    stops (force limit) and the object neither tears off the hand nor explodes."""
    s = Session(_fast(object=obj))
    n0 = s.notice_count
    gap = 0.0
    ws = s.params.workspace
    for k in range(1500):
        hand = s.world.human_hand_pos()
        far = np.array([5.0, 0.0, 0.0]) if k < 1000 else np.array([0.0, 3.0, 3.0])
        s.submit(cmd.SetHandTarget.of(hand + far))
        s.step()
        assert np.linalg.norm(s.world.human_target - hand) <= ws.max_step_m + 1e-9
        assert np.all(np.abs(s.world.human_arm_force()) <= s.world.human_params.max_force_n + 1e-6)
        gap = max(gap, _grip_gap_m(s))
    snap = s.latest()
    assert snap.auto_resets == 0 and s.world.warnings() == {}
    assert gap < 0.03, f"the grip opened by {gap:.3f} m"
    notices = _new_notices(s, n0)
    assert any(n.startswith("hand target clamped to the workspace") for n in notices)
    assert any(n.startswith("protective stop: |F_H|") for n in notices), notices
    assert np.all(np.isfinite(snap.qpos)) and float(np.abs(s.data.qvel).max()) < 50.0
    s.submit(cmd.SetHandTarget.of(s.world.human_hand_pos()))
    _assert_still_steps(s, 0.5)


# ------------------------------------------------------------------------ safety
def test_protective_stop_triggers_above_the_limit_and_releases_below_it() -> None:
    """Closed loop, rigid object: a pull above 150 N stops the robot (it holds, the snapshot
    says why); |F_H| between the release level (75 N) and the limit keeps it stopped; below
    75 N for 1 s it releases, says so, and the robot follows a normal pull again."""
    s = Session(SessionParams(object="rigid", controller="admittance"))
    sp = s.safety.params
    s.run(0.2)
    n0 = s.notice_count
    hand = s.world.human_hand_pos()
    s.submit(cmd.SetHandTarget.of(hand + np.array([0.5, 0.0, 0.0])))  # 500 N/m: 250 N (limit)
    t_stop = None
    for _ in range(round(0.2 / s.control_dt_s)):
        s.step()
        if s.latest().safety_state == "protective_stop":
            t_stop = s.latest().t_s
            break
    assert t_stop is not None, "no protective stop within 0.2 s"
    snap = s.latest()
    assert snap.f_h_norm > sp.max_force_n
    assert snap.safety_reason.startswith("|F_H|") and "> 150.0 N" in snap.safety_reason
    assert any(n.startswith("protective stop: |F_H|") for n in _new_notices(s, n0))
    s.run(0.6)  # the stop ramps the command down (<= 0.5 s) and holds
    base0, ee0 = s.latest().base_pose.copy(), s.latest().p_world_ee.copy()
    for _ in range(round(0.5 / s.control_dt_s)):
        s.step()
        snap = s.latest()
        assert snap.safety_state == "protective_stop" and not np.any(snap.qdot_cmd)
        assert snap.f_h_norm > sp.max_force_n
    assert np.linalg.norm(snap.base_pose[:2] - base0[:2]) < 2e-3
    assert np.linalg.norm(snap.p_world_ee - ee0) < 5e-3
    # Between release and trip level (hysteresis): stays stopped.
    s.submit(cmd.SetHandTarget.of(s.world.human_hand_pos() + np.array([0.22, 0.0, 0.0])))
    s.run(0.5)
    forces = []
    for _ in range(round(1.5 / s.control_dt_s)):
        s.step()
        forces.append(s.latest().f_h_norm)
        assert s.latest().safety_state == "protective_stop"
    assert sp.release_force_n < min(forces) and max(forces) < sp.max_force_n
    # Let go: below 75 N for release_hold_s, then released.
    n1 = s.notice_count
    s.submit(cmd.SetHandTarget.of(s.world.human_hand_pos()))
    t_below = None
    for _ in range(round(3.0 / s.control_dt_s)):
        s.step()
        snap = s.latest()
        if t_below is None and snap.f_h_norm < sp.release_force_n:
            t_below = snap.t_s
        if snap.safety_state not in ("protective_stop", "qp_failed"):
            break
    assert t_below is not None and snap.safety_state in ("ok", "clamped", "recovering")
    assert snap.t_s - t_below >= sp.release_hold_s - s.control_dt_s - 1e-9  # 500 steps below
    released = [n for n in _new_notices(s, n1) if n.startswith("protective stop released")]
    assert released == [
        "protective stop released (|F_H| below 75 N for 1 s); the robot moves again"
    ]
    s.run(0.5)
    ee1 = s.latest().p_world_ee.copy()
    s.submit(cmd.SetHandTarget.of(s.world.human_hand_pos() + np.array([0.05, 0.0, 0.0])))
    s.run(1.0)
    assert s.latest().safety_state in ("ok", "clamped")
    assert s.latest().p_world_ee[0] - ee1[0] > 0.02  # it follows again
