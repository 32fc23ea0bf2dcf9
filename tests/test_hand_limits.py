"""The human's hand pulled too far or too fast: targets clamped to the workspace and to a hand
speed, the arm's force limit, and the robot's protective stop with its release hysteresis."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FastParams, assert_still_steps, grip_gap_m, new_notices

from cocarry.app.core import commands as cmd
from cocarry.app.core.session import Session


# ------------------------------------------------------------------------ clamped targets
@pytest.mark.parametrize("obj", ["rigid", "rope"])
def test_a_hand_dragged_far_away_is_clamped_and_the_object_holds(
    obj: str, fast_params: FastParams
) -> None:
    """The gizmo pulled 5 m away (then 3 m up and sideways) at every step for 3 s: each target
    is clamped to 0.6 m from the hand, the arm pulls with at most its 250 N per axis, the robot
    stops (force limit) and the object neither tears off the hand nor explodes."""
    s = Session(fast_params(object=obj))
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
        gap = max(gap, grip_gap_m(s))
    snap = s.latest()
    assert snap.auto_resets == 0 and s.world.warnings() == {}
    assert gap < 0.03, f"the grip opened by {gap:.3f} m"
    notices = new_notices(s, n0)
    assert any(n.startswith("hand target clamped to the workspace") for n in notices)
    assert any(n.startswith("protective stop: |F_H|") for n in notices), notices
    assert np.all(np.isfinite(snap.qpos)) and float(np.abs(s.data.qvel).max()) < 50.0
    s.submit(cmd.SetHandTarget.of(s.world.human_hand_pos()))
    assert_still_steps(s, 0.5)


def test_target_jumps_are_followed_at_a_hand_speed_not_in_one_step(fast_params: FastParams) -> None:
    """Random 1 m jumps of the gizmo at 20 Hz (clamped to 0.6 m from the hand) for 5 s on the
    rope: the target moves at <= 3 m/s, and the rope, which diverged 6 times in 10 s when the
    jumps were applied at once, stays finite without an automatic reset."""
    s = Session(fast_params(object="rope"))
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


# ------------------------------------------------------------------------ protective stop
def test_protective_stop_triggers_above_the_limit_and_releases_below_it(
    fast_params: FastParams,
) -> None:
    """Closed loop, rigid object: a pull above 150 N stops the robot (it holds, the snapshot
    says why); |F_H| between the release level (75 N) and the limit keeps it stopped; below
    75 N for 1 s it releases, says so, and the robot follows a normal pull again."""
    s = Session(fast_params(object="rigid", controller="admittance"))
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
    assert any(n.startswith("protective stop: |F_H|") for n in new_notices(s, n0))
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
    released = [n for n in new_notices(s, n1) if n.startswith("protective stop released")]
    assert released == [
        "protective stop released (|F_H| below 75 N for 1 s); the robot moves again"
    ]
    s.run(0.5)
    ee1 = s.latest().p_world_ee.copy()
    s.submit(cmd.SetHandTarget.of(s.world.human_hand_pos() + np.array([0.05, 0.0, 0.0])))
    s.run(1.0)
    assert s.latest().safety_state in ("ok", "clamped")
    assert s.latest().p_world_ee[0] - ee1[0] > 0.02  # it follows again
