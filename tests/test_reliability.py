"""Reliability and security (issue 8): bad input, physics faults, safety stops, loopback.

Every bad input gets a message (a notice in the snapshot) and the simulation keeps stepping
afterwards with a finite state. Headless tests drive :class:`app.session.Session` directly in
simulated time; the browser-side tests use a real ``ViserServer`` with raw websocket clients
(``tests/test_ui_server.py``); the supervised-loop and loopback tests use the product's
full stack (:func:`app.demo.start_demo`).
"""

from __future__ import annotations

import numpy as np
import pytest

from app import commands as cmd
from app.session import Session, SessionParams
from app.snapshot import Snapshot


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
    """One partial/ACI session shared by the tests that leave it in a valid state."""
    return Session(SessionParams())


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
