"""Bad values through the command API: every invalid parameter or hand target gets a notice
that says the valid range (or that it was clamped), nothing else changes, and the simulation
steps on with a finite state."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FastParams, assert_still_steps, new_notices

from cocarry.app.core import commands as cmd
from cocarry.app.core.session import Session


@pytest.fixture(scope="module")
def session(fast_params: FastParams) -> Session:
    """One partial/ACI session for the tests that leave it as they found it."""
    return Session(fast_params())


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
    snap = assert_still_steps(session, 0.05)
    notices = new_notices(session, n0)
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
    assert any(n.startswith(message) for n in new_notices(session, n0))
    target = session.latest().p_world_target
    ws = session.params.workspace
    assert np.all(target >= np.array(ws.lower) - 1e-9) and np.all(target <= np.array(ws.upper))
    assert np.linalg.norm(target - hand) <= ws.max_step_m + 1e-9
    assert_still_steps(session, 0.1)
    session.submit(cmd.SetHandTarget.of(session.world.rest_target()))
    session.run(0.5)


def test_clamp_notices_do_not_flood(session: Session) -> None:
    """A drag that stays outside the workspace for 1 s gets one notice, not 500."""
    session.run(1.0)
    n0 = session.notice_count
    for _ in range(500):
        session.submit(cmd.SetHandTarget((40.0, 0.0, 1.0)))
        session.step()
    clamps = [n for n in new_notices(session, n0) if "clamped" in n]
    assert 1 <= len(clamps) <= 2
    session.submit(cmd.SetHandTarget.of(session.world.rest_target()))
    session.run(2.0)
