"""The whole loop in MuJoCo, headless: physics decides how the robot follows.

The human's hand target moves 0.5 m in 2 s (minimum-jerk) and then holds for 1.5 s. The
controller only sees the F/T reading and the MoCap hand velocity, never the object.
"""

from __future__ import annotations

import numpy as np
import pytest

from cocarry.app.core.commands import SetHandTarget
from cocarry.app.core.params import SessionParams
from cocarry.app.core.session import Session
from cocarry.app.core.steplog import COLUMN

MOVE_M = 0.5
MOVE_S = 2.0
HOLD_S = 1.5


def _min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _carry(obj: str, controller: str, direction: np.ndarray) -> tuple[np.ndarray, Session]:
    session = Session(SessionParams(object=obj, controller=controller))
    start = session.world.human_target.copy()
    seq0 = session.log.count
    dt = session.control_dt_s
    n_move, n_hold = round(MOVE_S / dt), round(HOLD_S / dt)
    for k in range(n_move + n_hold):
        s = _min_jerk((k + 1) * dt / MOVE_S)
        session.submit(SetHandTarget.of(start + MOVE_M * s * direction))
        session.step()
    rows, _ = session.log.since(seq0)
    return rows, session


def _ee_travel(rows: np.ndarray, direction: np.ndarray) -> float:
    c = COLUMN
    x = rows[:, c["x_ee_x"] : c["x_ee_z"] + 1]
    return float((x[-1] - x[0]) @ direction)


AWAY = np.array([1.0, 0.0, 0.0])
TOWARD = -AWAY


def test_rigid_admittance_follows_a_pull() -> None:
    """(a) rigid under admittance, moved away from the robot: the EE follows >= 0.4 m.

    Measured: 0.499 m, peak |F_H| 15.6 N.
    """
    rows, session = _carry("rigid", "admittance", AWAY)
    travel = _ee_travel(rows, AWAY)
    assert travel >= 0.4, f"end-effector followed only {travel:.3f} m"
    assert session.world.warnings() == {}


def test_rope_admittance_does_not_follow_a_push() -> None:
    """(b) rope under admittance, moved toward the robot (goes slack): the EE moves < 0.1 m.

    Measured: 0.008 m (peak |F_H| 0.1 N: a hanging rope transmits no push).
    """
    rows, _ = _carry("rope", "admittance", TOWARD)
    travel = abs(_ee_travel(rows, TOWARD))
    assert travel < 0.1, f"end-effector moved {travel:.3f} m with a slack rope"


def test_rope_aci_follows_a_push() -> None:
    """(c) rope under the ACI, moved toward the robot: the EE follows >= 0.4 m, alpha > 0.8.

    Measured: 0.493 m, mean alpha 1.00 while the hand moves faster than 0.1 m/s.
    """
    rows, _ = _carry("rope", "aci", TOWARD)
    travel = _ee_travel(rows, TOWARD)
    assert travel >= 0.4, f"end-effector followed only {travel:.3f} m"
    c = COLUMN
    speed = np.linalg.norm(rows[:, c["v_h_x"] : c["v_h_z"] + 1], axis=1)
    moving = speed > 0.1
    assert moving.sum() > 100
    alpha_moving = float(rows[moving, c["alpha"]].mean())
    assert alpha_moving > 0.8, f"mean alpha while moving {alpha_moving:.2f}"


@pytest.mark.parametrize("obj", ["rigid", "partial", "rope"])
def test_alpha_stays_in_unit_interval_and_loop_is_finite(obj: str) -> None:
    rows, _ = _carry(obj, "aci", np.array([0.0, 1.0, 0.0]))
    assert np.all(np.isfinite(rows))
    alpha = rows[:, COLUMN["alpha"]]
    assert np.all((alpha >= 0.0) & (alpha <= 1.0))


def test_switching_to_a_lighter_object_retares_and_does_not_drift() -> None:
    """rigid (1 kg) -> rope (0.25 kg) changes the F/T bias by ~3.7 N: the session re-tares
    instead of reading the lost weight as a human force (which would drive the robot at
    ~0.12 m/s)."""
    from cocarry.app.core.commands import SetObject

    session = Session(SessionParams(object="rigid", controller="admittance"))
    session.run(0.5)
    base0 = session.latest().base_pose.copy()
    ee0 = session.latest().p_world_ee.copy()
    session.submit(SetObject("rope"))
    session.run(3.0)
    snap = session.latest()
    assert snap.object_name == "rope"
    assert any("tared" in n for n in snap.notices)
    assert np.linalg.norm(snap.p_world_ee - ee0) < 0.03
    assert np.linalg.norm(snap.base_pose[:2] - base0[:2]) < 0.03
    assert snap.f_h_norm < 1.0
