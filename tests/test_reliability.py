"""Reliability and security (issue 8): bad input, physics faults, safety stops, loopback.

Every bad input gets a message (a notice in the snapshot) and the simulation keeps stepping
afterwards with a finite state. Headless tests drive :class:`core.session.Session` directly in
simulated time; the browser-side tests use a real ``ViserServer`` with raw websocket clients
(``tests/test_ui_server.py``); the supervised-loop and loopback tests use the product's
full stack (:func:`cocarry.app.web.demo.start_demo`).
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
import viser

from cocarry.app.core import commands as cmd
from cocarry.app.core.runner import SessionRunner
from cocarry.app.core.session import Session, SessionParams
from cocarry.app.core.snapshot import Snapshot
from cocarry.app.tools.screenshot import free_port
from cocarry.app.tools.soak import listening_sockets
from cocarry.app.tools.wsclient import ViserClient, connect, wait_until
from cocarry.app.web.demo import start_demo
from cocarry.app.web.panel import DemoUI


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


@pytest.fixture(scope="module")
def session() -> Session:
    """One partial/ACI session for the tests that leave it as they found it."""
    return Session(_fast())


def _rrd_events(path: Path) -> list[str]:
    """Texts of the ``/events`` log of a recording."""
    from rerun.chunk import RrdReader

    from cocarry.app.telemetry import blueprint as bp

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
    s = Session(_fast(object="rope", controller="admittance"))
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
@pytest.mark.parametrize(("force_n", "max_steps"), [(1e4, 50), (1e5, 50), (1e6, 1), (1e9, 1)])
def test_huge_force_on_the_hand_is_detected_and_reset_within_0_1_s(
    force_n: float, max_steps: int
) -> None:
    """A huge force through the hand (``xfrc_applied``): 1e6 N and more are caught by the
    speed bound in the very step they act (MuJoCo's bad-acceleration warning came 1-4 steps
    later), 1e4-1e5 N within 0.1 s; the session is back home with the object re-grasped."""
    s = Session(_fast())
    s.run(0.2)
    n0 = s.notice_count
    s.data.xfrc_applied[s.world.human.hand_body, :3] = (force_n, 0.0, 0.0)
    for _ in range(max_steps):  # max_steps * 2 ms of simulated time
        s.step()
        if s.auto_resets:
            break
    snap = s.latest()
    assert (snap.auto_resets, snap.resets) == (1, 1)
    notices = _new_notices(s, n0)
    assert any(n.startswith("physics diverged (") and "reset to home" in n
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
    from cocarry.app.telemetry.stream import Telemetry, TelemetryParams

    s = Session(_fast())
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


def test_a_fault_in_every_step_falls_back_to_the_start_settings() -> None:
    """A step that always raises: the first failure resets, the next one (within 1 s)
    rebuilds the control laws from the start settings, which clears the fault here."""
    s = Session(_fast())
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
        assert np.linalg.norm(s.world.human_target - hand) <= ws.max_step_m + 0.01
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
    s = Session(_fast(object="rigid", controller="admittance"))
    sp = s.safety.params
    s.run(0.2)
    n0 = s.notice_count
    pull = np.array([0.5, 0.0, 0.0])  # 0.5 m ahead of the hand at 500 N/m: 250 N (its limit)
    t_stop = None
    for _ in range(round(0.5 / s.control_dt_s)):
        s.submit(cmd.SetHandTarget.of(s.world.human_hand_pos() + pull))
        s.step()
        if s.latest().safety_state == "protective_stop":
            t_stop = s.latest().t_s
            break
    assert t_stop is not None, "no protective stop within 0.5 s"
    snap = s.latest()
    assert snap.f_h_norm > sp.max_force_n
    assert snap.safety_reason.startswith("|F_H|") and "> 150.0 N" in snap.safety_reason
    assert any(n.startswith("protective stop: |F_H|") for n in _new_notices(s, n0))
    for _ in range(round(0.6 / s.control_dt_s)):  # the stop ramps down (<= 0.5 s) and holds
        s.submit(cmd.SetHandTarget.of(s.world.human_hand_pos() + pull))
        s.step()
    base0, ee0 = s.latest().base_pose.copy(), s.latest().p_world_ee.copy()
    for _ in range(round(0.5 / s.control_dt_s)):
        s.submit(cmd.SetHandTarget.of(s.world.human_hand_pos() + pull))
        s.step()
        snap = s.latest()
        assert snap.safety_state == "protective_stop" and not np.any(snap.qdot_cmd)
        assert snap.f_h_norm > sp.max_force_n
    assert np.linalg.norm(snap.base_pose[:2] - base0[:2]) < 2e-3
    assert np.linalg.norm(snap.p_world_ee - ee0) < 0.03  # the servos yield a bit to 240 N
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


# ------------------------------------------------------------------------ from the browser
@dataclasses.dataclass
class Rig:
    """Session + real ViserServer + DemoUI; the test steps and renders (simulated time)."""

    session: Session
    server: viser.ViserServer
    ui: DemoUI

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def client(self) -> ViserClient:
        """A raw websocket client, registered by viser, with the initial state received."""
        return connect(self.server, keep=None)

    def run(self, seconds: float) -> None:
        """Step ``seconds`` of simulated time, rendering every 1/30 s."""
        n = round(seconds / self.session.control_dt_s)
        every = max(1, round(1 / 30 / self.session.control_dt_s))
        for k in range(n):
            self.session.step()
            if k % every == 0:
                self.ui.render_once()
        self.ui.render_once()


@pytest.fixture
def rig() -> Iterator[Rig]:
    session = Session(_fast())
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    ui = DemoUI(server, session)
    try:
        yield Rig(session, server, ui)
    finally:
        ui.close()
        server.stop()


def _step_until(rig: Rig, pred: Any, what: str) -> None:
    """Step (and render) until ``pred()``. viser sets a handle's value first and runs its
    callbacks after, in its own thread: the UI's command may reach the session a bit later."""

    def stepped() -> bool:
        rig.run(0.002)
        return bool(pred())

    wait_until(stepped, what=what)


def _arrived(rig: Rig, p: Any) -> bool:
    return bool(np.array_equal(np.asarray(rig.ui.gizmo.position), np.asarray(p), equal_nan=True))


def test_bad_gizmo_values_from_a_browser(rig: Rig) -> None:
    """NaN, inf and 1e9 from a client's drag: rejected or clamped with a notice (shown to the
    clients as a notification); the gizmo goes back to the session's target after the drag."""
    client = rig.client()
    s = rig.session
    try:
        client.drag(None, "start")
        for bad, message in (
            ((math.nan, 0.0, 1.0), "rejected SetHandTarget: hand target must be 3 finite"),
            ((math.inf, 0.0, 0.0), "rejected SetHandTarget: hand target must be 3 finite"),
            ((1e9, -1e9, 1e9), "hand target clamped to the workspace"),
        ):
            n0 = s.notice_count
            client.drag(bad)
            wait_until(lambda bad=bad: _arrived(rig, bad), what="the drag update")
            _step_until(rig, lambda m=message, n0=n0: any(n.startswith(m) for n in
                        _new_notices(s, n0)), what=message)  # fmt: skip
            _assert_still_steps(s, 0.05)
        client.drag(None, "end")
        wait_until(lambda: any(m.get("type") == "NotificationShowMessage" and
                          "rejected SetHandTarget" in str(m.get("props", {}).get("body"))
                          for m in client.snapshot()), what="the notification")  # fmt: skip
        target = s.latest().p_world_target

        def gizmo_back() -> bool:
            rig.run(0.01)
            return bool(np.allclose(rig.ui.gizmo.position, s.latest().p_world_target, atol=3e-3))

        wait_until(gizmo_back, what="the gizmo back on the session's target")
        assert np.all(np.isfinite(target)) and rig.ui.frame_errors == 0
    finally:
        client.close()


SLIDER_EXTREMES = [
    ("mass_slider", 0.0, "rejected SetAdmittance: mass_kg must be finite and in (0, inf)"),
    ("damping_slider", 0.0, "rejected SetAdmittance: damping_ns_m must be finite and in"),
    ("mass_slider", -1e9, "rejected SetAdmittance: mass_kg must be finite and in (0, inf)"),
    ("window_slider", 0.0, "rejected SetReference: window_s must be in [0.004, 10] [s]"),
    ("window_slider", 1e9, "rejected SetReference: window_s must be in (0, 10] [s]"),
    ("eps_number", 0.0, "rejected SetReference: eps_m must be in (0, 1] [m]"),
    ("eps_number", -1.0, "rejected SetReference: eps_m must be in (0, 1] [m]"),
    ("k_trans_slider", 1e6, "rejected SetTrackingGain: tracking gains must be in (0, 500]"),
    ("arm_stiffness_slider", 0.0, "rejected SetHumanArm: stiffness_n_m must be > 0"),
    ("mocap_slider", 1e9, "rejected SetMocap: mocap rate_hz must be in [1, 2000] Hz"),
    ("deformability_slider", math.nan, "rejected SetDeformability: deformability must be in"),
]


def test_slider_extremes_and_invalid_combinations_from_a_browser(rig: Rig) -> None:
    """A client sets sliders far outside their ranges (viser does not clamp what a client
    sends): every one is rejected with the valid range, the session keeps its old values and
    steps; a valid value afterwards is taken."""
    s, ui = rig.session, rig.ui
    client = rig.client()
    try:
        params0 = (s.controller.params, s.wbc.params, s.world.human_params, s.mocap.params)
        for name, value, message in SLIDER_EXTREMES:
            handle = getattr(ui, name)
            n0 = s.notice_count
            client.set_gui(handle, value)
            wait_until(lambda h=handle, v=value: _same(h.value, v), what=f"{name} = {value}")
            _step_until(rig, lambda m=message, n0=n0: any(n.startswith(m) for n in
                        _new_notices(s, n0)), what=f"{message} ({name} = {value})")  # fmt: skip
            assert (s.controller.params, s.wbc.params, s.world.human_params,
                    s.mocap.params) == params0  # fmt: skip
            default = {"mass_slider": 6.0, "damping_slider": 30.0, "window_slider": 0.25,
                       "eps_number": 1e-4, "k_trans_slider": 1.0, "arm_stiffness_slider": 500.0,
                       "mocap_slider": 60.0, "deformability_slider": 0.5}[name]  # fmt: skip
            handle.value = default  # as the user puts it back (the panel does not snap back)
            rig.run(0.02)
        _assert_still_steps(s, 0.2)
        client.set_gui(ui.mass_slider, 12.0)
        _step_until(rig, lambda: s.controller.params.admittance.mass_kg == (12.0, 12.0, 12.0),
                    what="a valid mass taken")  # fmt: skip
        assert rig.ui.frame_errors == 0
    finally:
        client.close()


def _same(a: Any, b: Any) -> bool:
    return bool(a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)))


def test_ten_switches_per_second_from_a_browser(rig: Rig) -> None:
    """Object and controller dropdowns flipped every 0.1 s by a client for 2 s: the UI
    rebuilds the scene as needed, never fails a frame, and ends on the last choice."""
    s, ui = rig.session, rig.ui
    client = rig.client()
    try:
        for k in range(20):
            obj = ("rope", "rigid", "partial")[k % 3]
            ctrl = ("admittance", "aci")[k % 2]
            client.set_gui(ui.object_dropdown, obj)
            client.set_gui(ui.controller_dropdown, ctrl)
            # viser sets the values, then runs the callbacks in its thread pool (in any
            # order): each switch reaches the session before the next one is sent.
            _step_until(rig, lambda o=obj, c=ctrl: (s.latest().object_name,
                        s.latest().controller) == (o, c), what=f"switch {k}")  # fmt: skip
            assert (ui.object_dropdown.value, ui.controller_dropdown.value) == (obj, ctrl)
            rig.run(0.1)
        _step_until(rig, lambda: (s.latest().object_name, s.latest().controller)
                    == ("rigid", "aci"), what="the last switch applied")  # fmt: skip
        rig.run(0.5)
        snap = s.latest()
        assert (snap.object_name, snap.controller) == ("rigid", "aci")
        assert snap.auto_resets == 0 and rig.ui.frame_errors == 0
        assert rig.ui.renderer.model is s.model  # the scene shows the current model
        _assert_still_steps(s, 0.1)
    finally:
        client.close()


def test_switching_the_object_mid_drag(rig: Rig) -> None:
    """A drag goes on across an object switch (partial-to-rope mass change: re-tare with the
    robot held): the target keeps following the drag, the gizmo is never taken away from the
    dragging client."""
    s, ui = rig.session, rig.ui
    client = rig.client()
    try:
        start = s.latest().p_world_target.copy()
        client.drag(None, "start")
        for k in range(1, 21):
            p = start + np.array([0.01 * k, 0.005 * k, 0.0])
            client.drag(p)
            wait_until(lambda p=p: _arrived(rig, p), what="the drag update")
            if k == 10:
                client.set_gui(ui.object_dropdown, "rope")  # lighter: re-tared, robot held
                _step_until(rig, lambda: s.latest().object_name == "rope", what="the switch")
            _step_until(rig, lambda p=p: np.allclose(s.latest().p_world_target, p, atol=1e-9),
                        what=f"drag update {k} applied")  # fmt: skip
            rig.run(0.05)
            assert np.allclose(s.latest().p_world_target, p, atol=1e-9), k
            assert np.allclose(ui.gizmo.position, p, atol=1e-9)  # not yanked back
        client.drag(None, "end")
        rig.run(0.2)
        snap = s.latest()
        assert snap.object_name == "rope" and "F/T sensor tared" in snap.notices
        assert ui.renderer.model is s.model and ui.frame_errors == 0
        assert snap.auto_resets == 0
    finally:
        client.close()


@pytest.mark.parametrize("how", ["close", "drop"])
def test_a_client_leaving_mid_drag(rig: Rig, how: str) -> None:
    """A client starts a drag and leaves (politely or by cutting the connection): the drag
    lock is released, the gizmo follows the session again, the simulation goes on."""
    s, ui = rig.session, rig.ui
    client = rig.client()
    start = s.latest().p_world_target.copy()
    client.drag(None, "start")
    p = start + np.array([0.05, 0.0, 0.0])
    client.drag(p)
    wait_until(lambda: _arrived(rig, p), what="the drag update")
    _step_until(rig, lambda: bool(ui._dragging), what="the UI to see the drag")
    getattr(client, how)()
    wait_until(lambda: not rig.server.get_clients(), what="the server to drop the client")
    # viser unlists the client first, then synthesizes its drag end (the UI's gizmo callback
    # is a coroutine, awaited on viser's event loop in message order) and runs the disconnect
    # callbacks on its thread pool: the release follows shortly after, and well before the
    # 3 s stale-drag fallback of the render loop could hide a missing handler.
    wait_until(lambda: not ui._dragging, timeout_s=2.0, what="the drag lock to be released")
    goal = start + np.array([0.0, 0.08, 0.0])
    s.submit(cmd.SetHandTarget.of(goal))  # e.g. another client or a reset

    def gizmo_follows() -> bool:
        rig.run(0.01)
        return bool(np.allclose(ui.gizmo.position, goal, atol=3e-3))

    wait_until(gizmo_follows, what="the gizmo to follow the session again")
    _assert_still_steps(s, 0.1)
    assert ui.frame_errors == 0


def test_many_clients_at_once_on_the_running_demo() -> None:
    """Twelve clients connect at once to the full stack (real-time loop, render thread): all
    get the scene, the loop keeps stepping, and when they all leave the server is empty."""
    demo = start_demo(host="127.0.0.1", port=free_port(), params=_fast())
    clients: list[ViserClient] = []
    failed: list[str] = []

    def join() -> None:  # all at once: no waiting for one another's registration
        try:
            clients.append(ViserClient(demo.port))
        except Exception as error:
            failed.append(f"{type(error).__name__}: {error}")

    try:
        threads = [threading.Thread(target=join) for _ in range(12)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        assert len(clients) == 12 and not failed, failed
        wait_until(lambda: len(demo.server.get_clients()) == 12, what="12 registered clients")
        step0 = demo.session.latest().step

        def all_updated() -> bool:
            return all(
                any(m.get("type") == "SceneNodeUpdateMessage" and str(m.get("name", ""))
                    .startswith("/mj/") for m in c.snapshot()) for c in clients
            )  # fmt: skip

        wait_until(all_updated, timeout_s=60, what="scene updates on every client")
        wait_until(lambda: demo.session.latest().step > step0 + 250, what="the loop to go on")
        for c in clients[::2]:
            c.close()
        for c in clients[1::2]:
            c.drop()
        wait_until(lambda: not demo.server.get_clients(), what="all clients gone")
        step1 = demo.session.latest().step
        wait_until(lambda: demo.session.latest().step > step1 + 100, what="the loop to go on")
        assert demo.runner.errors == 0 and demo.ui.frame_errors == 0 and demo.runner.running
    finally:
        for c in clients:
            c.close()
        demo.stop()


def test_automatic_resets_are_counted_in_the_status_line(rig: Rig) -> None:
    s, ui = rig.session, rig.ui
    rig.run(0.1)
    ui._last_status_wall = -math.inf
    ui.render_once()
    assert "auto-resets" not in ui.status.content
    s.data.xfrc_applied[s.world.human.hand_body, :3] = (1e6, 0.0, 0.0)
    rig.run(0.05)
    ui._last_status_wall = -math.inf
    ui.render_once()
    assert "**auto-resets** 1" in ui.status.content
    assert any(n.startswith("physics diverged") for n in s.latest().notices)


# ------------------------------------------------------------------------ recordings
def _tiny_tmpfs(tmp_path: Path) -> Iterator[Path]:
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)],
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mnt / "full.rrd"
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


@pytest.fixture
def tiny_disk_file(tmp_path: Path) -> Iterator[Path]:
    """A ``.rrd`` path on a 256 kB tmpfs (needs mount rights): full after ~2 s of recording."""
    yield from _tiny_tmpfs(tmp_path)


@pytest.fixture(params=["tmpfs", "dev_full"])
def full_disk_file(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Path]:
    """A ``.rrd`` path on a disk that fills up: a 256 kB tmpfs or a link to ``/dev/full``
    (every write fails with ENOSPC, already the file's header)."""
    if request.param == "tmpfs":
        yield from _tiny_tmpfs(tmp_path)
        return
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    link = tmp_path / "full.rrd"
    link.symlink_to("/dev/full")
    yield link


def _record_on(session: Session, path: Path) -> tuple[Any, list[str], int]:
    """Record ``path`` for 3 s of simulation; returns the telemetry, the errors (including a
    refused start) and how many of them came before the telemetry was closed."""
    from cocarry.app.telemetry.stream import Telemetry, TelemetryError, TelemetryParams

    errors: list[str] = []
    # min_free_mb = 0: only the real write failure can stop it (the free-space check is
    # tested in tests/test_telemetry.py).
    tel = Telemetry(session, TelemetryParams(file_period_s=0.1, min_free_mb=0.0),
                    on_error=errors.append)  # fmt: skip
    try:
        assert tel.start_recording(path=path) == path
    except TelemetryError as error:  # refused at once: also an error, the session goes on
        errors.append(str(error))
    session.run(3.0, on_step=tel.on_step)
    before_close = len(errors)
    tel.close()
    return tel, errors, before_close


def test_a_full_disk_gives_an_error_and_the_simulation_keeps_running(
    full_disk_file: Path,
) -> None:
    """ENOSPC for real (no mock): at the start (/dev/full) or once the tmpfs is full; the
    error names the file and says why; the simulation steps on."""
    s = Session(_fast())
    _, errors, _ = _record_on(s, full_disk_file)
    _assert_still_steps(s, 0.2)
    assert errors, "the failed recording was never reported"
    assert str(full_disk_file) in errors[0]
    if "No space left" not in errors[0]:
        assert "File-writer thread shut down" in errors[0]  # rerun's words for it


@pytest.mark.xfail(
    strict=True,
    reason="app/telemetry.py learns that rerun's file writer died (ENOSPC) only at close: "
    "rerun logs the error itself and keeps accepting data; a flush after each file send "
    "reports it at once, but then rerun 0.41's disconnect and its atexit shutdown wait "
    "forever for the dead writer (the process never exits), so that check is not used",
)
def test_a_disk_filling_up_is_reported_while_recording(tiny_disk_file: Path) -> None:
    s = Session(_fast())
    tel, _, before_close = _record_on(s, tiny_disk_file)
    assert before_close >= 1 and not tel.recording


def test_the_panel_takes_no_text_from_users(rig: Rig) -> None:
    """Nothing in the panel is a free text field, so no path (recording or other) can come
    from user text; recordings get generated names (``telemetry.stream.recording_name``)."""
    client = rig.client()  # returns once the whole initial state is in
    try:
        kinds = {str(m["type"]) for m in client.snapshot() if str(m["type"]).startswith("Gui")}
    finally:
        client.close()
    assert "GuiSliderMessage" in kinds  # the panel is there
    assert not {k for k in kinds if "Text" in k or "Upload" in k}, kinds


# ------------------------------------------------------------------------ security
def test_demo_binds_loopback_by_default() -> None:
    """The listening sockets of a started demo (from /proc/net/tcp): 127.0.0.1 only."""
    before = set(listening_sockets())
    demo = start_demo(port=free_port(), params=_fast())
    try:
        new = set(listening_sockets()) - before
        assert (("127.0.0.1", demo.port)) in new, new
        assert all(ip in ("127.0.0.1", "::1") for ip, _ in new), new
        assert demo.url.startswith("http://127.0.0.1:")
    finally:
        demo.stop()


def test_binding_all_interfaces_prints_a_warning(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--host 0.0.0.0`` warns that anyone on the network can drive the simulation. (Checked
    without opening the port: the session build is stubbed to stop right after the warning.)"""
    import io

    import cocarry.app.cli
    import cocarry.app.web.demo

    class _StopError(Exception):
        pass

    def no_session(*_a: Any, **_k: Any) -> Any:
        raise _StopError

    monkeypatch.setattr(cocarry.app.web.demo, "Session", no_session)
    out = io.StringIO()
    with pytest.raises(_StopError):
        start_demo(host="0.0.0.0", port=free_port(), out=out)
    text = " ".join(out.getvalue().split())
    assert "WARNING: binding '0.0.0.0'" in text and "drive the simulation" in text
    out = io.StringIO()
    with pytest.raises(_StopError):
        start_demo(host="127.0.0.1", port=free_port(), out=out)
    assert out.getvalue() == ""
    # The CLI flag: ``cocarry demo --host 0.0.0.0`` (stopped at the same place).
    with pytest.raises(_StopError):
        cocarry.app.cli.main(["demo", "--host", "0.0.0.0", "--port", str(free_port())])
    err = " ".join(capsys.readouterr().err.split())
    assert "WARNING: binding" in err and "0.0.0.0" in err and "drive the simulation" in err


def test_target_jumps_are_followed_at_a_hand_speed_not_in_one_step() -> None:
    """Random 1 m jumps of the gizmo at 20 Hz (clamped to 0.6 m from the hand) for 5 s on the
    rope: the target moves at <= 3 m/s, and the rope, which diverged 6 times in 10 s when the
    jumps were applied at once, stays finite without an automatic reset."""
    s = Session(_fast(object="rope"))
    rng = np.random.default_rng(1)
    v_max = s.params.workspace.max_speed_m_s
    prev = s.world.human_target
    for k in range(2500):
        if k % 25 == 0:
            s.submit(cmd.SetHandTarget.of(s.world.human_hand_pos() + rng.normal(size=3)))
        s.step()
        now = s.world.human_target
        assert np.linalg.norm(now - prev) <= v_max * s.control_dt_s + 1e-12
        prev = now
    snap = s.latest()
    assert snap.auto_resets == 0, [n for n in snap.notices if "diverged" in n]
    assert np.all(np.isfinite(snap.qpos)) and float(np.abs(s.data.qvel).max()) < 200.0
