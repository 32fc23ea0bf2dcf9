"""Twin mode in the demo against a real ViserServer, the real runner and raw websocket
clients: the pair the runner steps, the panel's toggle at runtime, commands reaching the world
they name, Reset on both, the ghost and the charts, faults and protective stops that stay in
their world, the CLI's ``--twin`` and the study's blinding of the twin folder."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from cocarry.app.cli import Demo
from cocarry.app.core import commands as cmd
from cocarry.app.core.twin import TwinSpec
from cocarry.app.tools.wsclient import ViserClient, wait_until
from cocarry.app.web.demo import RunningDemo
from cocarry.app.web.ghost import GHOST_ROOT, SIDE_OFFSET_M
from cocarry.app.web.reveal import Reveals
from cocarry.app.web.twin_panel import TwinPanel

BUILD_TIMEOUT_S = 90.0  # a twin settles and tares a world of its own on a loaded machine


def _panel(demo: RunningDemo) -> TwinPanel:
    panel = demo.ui.twin_panel
    assert panel is not None
    return panel


def _ghost_nodes(demo: RunningDemo) -> list[str]:
    return [n for n in demo.server.scene._handle_from_node_name if n.startswith(GHOST_ROOT)]


def _advanced(session: Any, steps: int = 50) -> Callable[[], bool]:
    start = session.latest().step

    def done() -> bool:
        return session.latest().step >= start + steps

    return done


@pytest.fixture
def twin_demo(make_demo: Callable[..., RunningDemo], fast_params: Any) -> RunningDemo:
    """A partial/ACI demo started in twin mode against admittance (``--twin other``)."""
    params = fast_params()
    return make_demo(params=params, twin=TwinSpec.parse(None, params))


def test_twin_mode_at_start_steps_both_worlds_on_one_target(twin_demo: RunningDemo) -> None:
    demo = twin_demo
    wait_until(lambda: demo.pair.twin is not None, BUILD_TIMEOUT_S, "the twin attached")
    twin = demo.pair.twin
    assert twin is not None and demo.runner.session is demo.pair
    assert demo.pair.leader is demo.session
    assert (demo.session.latest().controller, twin.latest().controller) == ("aci", "admittance")
    goal = np.asarray(demo.session.latest().p_world_target) + np.array([0.15, 0.05, 0.0])
    demo.session.submit(cmd.SetHandTarget.of(goal))

    def both_targets_at_goal() -> bool:
        return bool(
            np.allclose(demo.session.latest().p_world_target, goal, atol=1e-9)
            and np.allclose(twin.latest().p_world_target, goal, atol=1e-9)
        )

    wait_until(both_targets_at_goal, 30.0, "both hands' targets at the leader's goal")
    # the ghost and the charts show the twin, labelled with each world's controller/object
    wait_until(lambda: _panel(demo).ghost.shown, 30.0, "the ghost drawn")
    assert _ghost_nodes(demo)
    wait_until(lambda: len(demo.ui.alpha_plot.data) == 3, 30.0, "a twin series in the charts")
    labels = [s.get("label") for s in demo.ui.force_plot.series]
    assert labels == ["t [s]", "|F_H| aci/partial [N]", "|F_H| twin admittance/partial [N]"]
    assert len(demo.ui.force_plot.data[2]) == len(demo.ui.force_plot.data[0]) > 0
    board = _panel(demo).scoreboard
    wait_until(lambda: "twin admittance/partial" in board.content, 30.0, "the scoreboard")


def test_the_toggle_builds_and_removes_the_twin_at_runtime(
    make_demo: Callable[..., RunningDemo], fast_params: Any, ws_connect: Any
) -> None:
    demo = make_demo(params=fast_params(object="rigid"))
    panel = _panel(demo)
    client: ViserClient = ws_connect(demo.server)
    assert demo.pair.twin is None and not _ghost_nodes(demo)
    assert len(demo.ui.alpha_plot.series) == 2
    client.set_gui(panel.differs_dropdown, "rope")
    wait_until(lambda: panel.differs_value() == "rope", 30.0, "the choice to arrive")
    client.set_gui(panel.toggle, True)
    wait_until(lambda: demo.pair.twin is not None, BUILD_TIMEOUT_S, "the twin built and attached")
    twin = demo.pair.twin
    assert twin is not None and twin.latest().object_name == "rope"
    assert twin.latest().controller == demo.session.latest().controller
    wait_until(_advanced(twin), 30.0, "the twin stepping")
    wait_until(lambda: panel.ghost.shown, 30.0, "the ghost drawn")
    # the ghost is offset sideways by default, overlaid on demand
    root = demo.server.scene._handle_from_node_name[GHOST_ROOT]
    wait_until(lambda: np.allclose(root.position, SIDE_OFFSET_M), 30.0, "the ghost offset")
    client.set_gui(panel.placement_dropdown, "overlaid")
    wait_until(lambda: np.allclose(root.position, 0.0), 30.0, "the ghost overlaid")
    # every ghost node is declared, as revealing the controller
    declared = {e.name: e for e in demo.ui.elements}
    ghost_elements = [e for n, e in declared.items() if n.startswith("twin/mj/")]
    assert ghost_elements and all(e.reveals is Reveals.CONTROLLER for e in ghost_elements)
    # off: detached, ghost and its declarations gone, the charts back to one world
    client.set_gui(panel.toggle, False)
    wait_until(lambda: demo.pair.twin is None, 30.0, "the twin detached")
    wait_until(lambda: not _ghost_nodes(demo), 30.0, "the ghost removed")
    assert not [e for e in demo.ui.elements if e.name.startswith("twin/mj/")]
    wait_until(lambda: len(demo.ui.alpha_plot.data) == 2, 30.0, "one series per chart")
    wait_until(_advanced(demo.session), 30.0, "the leader still stepping")


def test_a_toggle_switched_off_while_building_attaches_nothing(
    make_demo: Callable[..., RunningDemo], fast_params: Any
) -> None:
    demo = make_demo(params=fast_params())
    panel = _panel(demo)
    panel.toggle.value = True  # server-side: the callback (and the build's start) runs here
    panel.toggle.value = False
    wait_until(lambda: not panel.building, BUILD_TIMEOUT_S, "the build to be dropped")
    wait_until(_advanced(demo.session, 200), 30.0, "a few leader steps")
    assert demo.pair.twin is None and panel.builds == 0


def test_commands_reach_the_world_they_name_and_reset_resets_both(
    twin_demo: RunningDemo, ws_connect: Any
) -> None:
    demo = twin_demo
    panel = _panel(demo)
    wait_until(lambda: demo.pair.twin is not None, BUILD_TIMEOUT_S, "the twin attached")
    twin = demo.pair.twin
    assert twin is not None
    client: ViserClient = ws_connect(demo.server)
    # the demo's own controls drive the leader
    client.set_gui(demo.ui.object_dropdown, "rope")
    wait_until(lambda: demo.session.latest().object_name == "rope", 30.0, "the leader on rope")
    # the twin folder's controls drive the twin
    wait_until(lambda: not panel.object_dropdown.disabled, 30.0, "the twin's controls enabled")
    client.set_gui(panel.object_dropdown, "rigid")
    client.set_gui(panel.controller_dropdown, "aci")
    wait_until(
        lambda: (twin.latest().object_name, twin.latest().controller) == ("rigid", "aci"),
        30.0,
        "the twin on rigid/aci",
    )
    assert demo.session.latest().object_name == "rope"
    assert demo.session.latest().controller == "aci"
    client.set_gui(demo.ui.controller_dropdown, "admittance")
    wait_until(lambda: demo.session.latest().controller == "admittance", 30.0, "leader switch")
    assert twin.latest().controller == "aci"
    # Reset resets both
    resets = (demo.session.latest().resets, twin.latest().resets)
    client.set_gui(demo.ui.reset_button, True)
    wait_until(
        lambda: demo.session.latest().resets > resets[0] and twin.latest().resets > resets[1],
        60.0,
        "both worlds reset",
    )


def test_a_fault_in_one_world_does_not_stop_the_other(twin_demo: RunningDemo) -> None:
    """NaN injected into one world's state: that world's watchdog resets it; the other keeps
    stepping and is never reset."""
    demo = twin_demo
    wait_until(lambda: demo.pair.twin is not None, BUILD_TIMEOUT_S, "the twin attached")
    twin = demo.pair.twin
    assert twin is not None
    for broken, other in ((twin, demo.session), (demo.session, twin)):
        auto, other_resets = broken.latest().auto_resets, other.latest().resets
        broken.data.qvel[0] = np.nan  # the runner's next step diverges in this world only
        wait_until(lambda b=broken, a=auto: b.latest().auto_resets > a, 30.0, "the auto-reset")
        wait_until(_advanced(other, 100), 30.0, "the other world still stepping")
        wait_until(_advanced(broken, 100), 30.0, "the broken world stepping again")
        assert other.latest().resets == other_resets
        assert np.all(np.isfinite(other.latest().qpos))
    assert demo.runner.running


def test_a_protective_stop_stays_in_its_world(
    make_demo: Callable[..., RunningDemo], fast_params: Any
) -> None:
    """Leader on a rope, twin on a rigid rod, 25 N trip level in both; the hand pushes
    0.25 m towards the robot. The rod transmits the push and trips its world's protective
    stop; the rope buckles, transmits little, and its robot goes on moving."""
    from cocarry.controllers.safety import SafetyParams

    params = fast_params(object="rope", safety=SafetyParams(max_force_n=25.0, release_force_n=10.0))
    demo = make_demo(params=params, twin=TwinSpec("object", "rigid"))
    wait_until(lambda: demo.pair.twin is not None, BUILD_TIMEOUT_S, "the twin attached")
    twin = demo.pair.twin
    assert twin is not None
    wait_until(_advanced(twin, 100), 30.0, "the twin stepping")
    start = np.asarray(demo.session.latest().p_world_target, dtype=float)
    demo.session.submit(cmd.SetHandTarget.of(start - np.array([0.25, 0.0, 0.0])))
    leader_states: set[str] = set()

    def twin_stopped() -> bool:
        leader_states.add(demo.session.latest().safety_state)
        return twin.latest().safety_state == "protective_stop"

    wait_until(twin_stopped, 30.0, "the rigid twin's protective stop")
    steps = demo.session.latest().step
    wait_until(_advanced(demo.session, 250), 30.0, "the leader stepping on")
    assert demo.session.latest().step > steps
    assert "protective_stop" not in leader_states
    assert demo.session.latest().safety_state != "protective_stop"


def test_the_cli_flag_spells_the_twin() -> None:
    assert Demo(twin="other").twin_spec() == TwinSpec("controller", "admittance")
    assert Demo(twin="rope").twin_spec() == TwinSpec("object", "rope")
    assert Demo(twin="0.5").twin_spec() == TwinSpec("deformability", 0.5)
    assert Demo(twin="aci").twin_spec() == TwinSpec("controller", "aci")
    assert Demo().twin_spec() is None
    with pytest.raises(ValueError, match="takes other"):
        Demo(twin="banana")


def test_the_study_hides_the_twin_folder_and_refuses_twin_mode(
    make_demo: Callable[..., RunningDemo], fast_params: Any
) -> None:
    from cocarry.app.study.blind import Blinding, undeclared_elements

    demo = make_demo(params=fast_params())
    panel = _panel(demo)
    assert undeclared_elements(demo.server, demo.ui.elements) == []
    blinding = Blinding(demo.server, demo.ui, lambda: {"aci": "A", "admittance": "B"})
    try:
        for handle in (panel.toggle, panel.differs_dropdown, panel.scoreboard):
            assert handle.visible is False
        panel.toggle.value = True  # even a value that reaches the server builds nothing
        wait_until(lambda: not panel.toggle.value, 30.0, "the toggle switched back off")
        wait_until(_advanced(demo.session, 200), 30.0, "a few steps")
        assert demo.pair.twin is None and not panel.building and not _ghost_nodes(demo)
        assert "aci" not in panel.scoreboard.content
    finally:
        blinding.undo()


def test_the_twin_change_listeners_hear_each_attach_and_detach(twin_demo: RunningDemo) -> None:
    """What ``attach_telemetry`` hooks ``Telemetry.set_twin`` to: told from the render thread
    at the next frame, then at each attach and detach."""
    demo = twin_demo
    panel = _panel(demo)
    wait_until(lambda: demo.pair.twin is not None, BUILD_TIMEOUT_S, "the twin attached")
    heard: list[tuple[Any, str]] = []
    panel.on_twin_change(lambda twin, label: heard.append((twin, label)))
    wait_until(lambda: len(heard) == 1, 30.0, "the first notice")
    assert heard[0] == (demo.pair.twin, "admittance")
    panel.toggle.value = False
    wait_until(lambda: len(heard) == 2, 30.0, "the detach notice")
    assert heard[1][0] is None


def test_attach_telemetry_streams_the_twin(twin_demo: RunningDemo, tmp_path: Any) -> None:
    from cocarry.app.telemetry.params import TelemetryParams
    from cocarry.app.web.rerun_panel import attach_telemetry

    demo = twin_demo
    wait_until(lambda: demo.pair.twin is not None, BUILD_TIMEOUT_S, "the twin attached")
    rerun = attach_telemetry(demo, TelemetryParams(live="off", recordings_dir=str(tmp_path)))
    try:
        wait_until(lambda: rerun.telemetry._twin is not None, 30.0, "the telemetry's twin")
        _panel(demo).toggle.value = False
        wait_until(lambda: rerun.telemetry._twin is None, 30.0, "the telemetry's twin gone")
    finally:
        rerun.telemetry.close()
