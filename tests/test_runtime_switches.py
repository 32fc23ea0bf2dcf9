"""Object and controller switches at run time, headless: storms of switches, a reset or a
second switch during the runtime re-tare; no reset, no divergence, the robot held only while
taring."""

from __future__ import annotations

import numpy as np
from conftest import FastParams, assert_still_steps, new_notices

from cocarry.app.core import commands as cmd
from cocarry.app.core.params import SessionParams
from cocarry.app.core.session import Session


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
    notices = new_notices(s, n0)
    assert "object: rigid" in notices and "controller: aci" in notices
    snap = assert_still_steps(s, 2.0)
    assert snap.resets == 0 and s.world.warnings() == {}
    assert (snap.object_name, snap.controller) == ("rigid", "aci")
    assert "F/T sensor tared" in snap.notices
    assert snap.f_h_norm < 1.0
    assert np.linalg.norm(snap.p_world_ee - ee0) < 0.03


def test_reset_during_a_runtime_tare_does_not_keep_holding_the_robot(
    fast_params: FastParams,
) -> None:
    """An object switch starts a runtime tare (robot held ~0.8 s); a reset right after tares
    by itself: the old hold must not outlive it (held until its old deadline, after the
    reset's clock restart, it would freeze the robot for seconds)."""
    s = Session(fast_params(object="rope", controller="admittance"))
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
    snap = assert_still_steps(s, 3.0)
    assert snap.f_h_norm < 0.5
    assert np.linalg.norm(snap.p_world_ee - ee0) < 0.02
