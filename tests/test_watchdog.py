"""The physics watchdog: what counts as diverged (speed bound, non-finite state, new MuJoCo
warnings) and the auto-reset's escalation (a repeat within 1 s, a reset that fails)."""

from __future__ import annotations

import math

import mujoco
import pytest

from cocarry.app.core.watchdog import AutoReset, DivergenceWatch

_XML = """<mujoco><worldbody><body><joint type="slide" axis="1 0 0"/>
<geom size="0.1" mass="1"/></body></worldbody></mujoco>"""


@pytest.fixture
def data() -> mujoco.MjData:
    return mujoco.MjData(mujoco.MjModel.from_xml_string(_XML))


def test_a_still_world_has_not_diverged(data: mujoco.MjData) -> None:
    watch = DivergenceWatch(data, speed_limit=10.0)
    data.qvel[0] = 9.99
    assert watch.diverged() is None and watch.settled_ok()


def test_a_joint_faster_than_the_bound_has_diverged(data: mujoco.MjData) -> None:
    watch = DivergenceWatch(data, speed_limit=10.0)
    data.qvel[0] = -25.0
    assert watch.diverged() == "physics diverged (joint speed 25 > 10)"
    assert not watch.settled_ok()


@pytest.mark.parametrize("where", ["qpos", "qvel"])
def test_a_non_finite_state_has_diverged(data: mujoco.MjData, where: str) -> None:
    watch = DivergenceWatch(data, speed_limit=10.0)
    getattr(data, where)[0] = math.nan
    assert watch.diverged() == "physics diverged (non-finite state)"
    assert not watch.settled_ok()


def test_a_new_warning_has_diverged_until_rebased(data: mujoco.MjData) -> None:
    data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 2  # before the watch: old news
    watch = DivergenceWatch(data, speed_limit=10.0)
    assert watch.diverged() is None
    data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 3
    assert watch.diverged() == "physics diverged (mjWARN_BADQACC)"
    assert not watch.settled_ok()
    watch.rebase()
    assert watch.diverged() is None and watch.settled_ok()


class _Session:
    """Records what an auto-reset asks for; ``fail`` resets raise."""

    def __init__(self, fail: int = 0) -> None:
        self.calls: list[str] = []
        self.fail = fail

    def notice(self, text: str) -> None:
        self.calls.append(text)

    def reset(self) -> None:
        self.calls.append("reset")
        if self.fail:
            self.fail -= 1
            raise RuntimeError("still broken")

    def restore_start(self) -> None:
        self.calls.append("restore")


def _auto(s: _Session) -> AutoReset:
    return AutoReset(0.002, s.notice, s.reset, s.restore_start)


def test_a_fault_resets_to_home_and_one_within_1_s_restores_the_start_settings() -> None:
    s = _Session()
    auto = _auto(s)
    auto.recover("boom", step=100)
    auto.recover("boom", step=600)  # 1 s = 500 periods later: a repeat
    auto.recover("boom", step=1101)  # more than 1 s later: a fresh fault
    assert s.calls == [
        "boom; reset to home",
        "reset",
        "boom; again within 1 s of a reset: back to the start settings",
        "restore",
        "reset",
        "boom; reset to home",
        "reset",
    ]
    assert auto.count == 3


def test_a_failing_reset_restores_the_start_settings_and_a_repeat_gives_up() -> None:
    s = _Session(fail=1)
    auto = _auto(s)
    auto.recover("boom", step=0)
    assert s.calls == [
        "boom; reset to home",
        "reset",
        "reset failed (RuntimeError: still broken): back to the start settings",
        "restore",
        "reset",
    ]
    s.fail = 1
    with pytest.raises(RuntimeError, match="still broken"):
        auto.recover("boom", step=10)
    assert auto.count == 2
