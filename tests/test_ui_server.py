"""The viser UI against a real ``ViserServer`` and the real ``Session``.

Two set-ups (``tests/conftest.py``): ``rig`` is Session + ViserServer + DemoUI and the test
steps the session and renders frames itself (deterministic, in simulated time); ``make_demo``
is the product's full stack (real-time runner and render thread) for the HTTP, websocket and
port checks. Raw websocket clients (:mod:`cocarry.app.tools.wsclient`) speak viser's wire
protocol like a browser. Whatever viser does in its own threads (GUI and gizmo callbacks,
disconnects) is awaited with a deadline on the condition itself, never with a fixed sleep.
"""

from __future__ import annotations

import collections
import colorsys
import dataclasses
import io
import math
import socket
import threading
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import viser
from conftest import Rig

from cocarry.app.core import commands as cmd
from cocarry.app.core.params import SessionParams
from cocarry.app.paper.path import MOVEMENT_NAMES, TRACK_START_M, PathParams, path_waypoints
from cocarry.app.telemetry.params import TelemetryParams
from cocarry.app.tools.wsclient import GIZMO, ViserClient, wait_until
from cocarry.app.web.demo import RunningDemo, start_demo
from cocarry.app.web.overlays import (
    ALPHA_DEFORMABLE_RGB,
    ALPHA_RIGID_RGB,
    alpha_rgb,
)
from cocarry.app.web.panel import CONTROLLER_OPTIONS, OBJECT_OPTIONS, SPEED_OPTIONS, DemoUI
from cocarry.app.web.rerun_panel import attach_telemetry
from cocarry.app.web.reveal import Reveals
from cocarry.scenes.objects import object_preset


# ------------------------------------------------------------------------ helpers
def _scene_updates(messages: list[dict[str, Any]], prefix: str) -> int:
    return sum(
        1
        for m in messages
        if m.get("type") == "SceneNodeUpdateMessage" and str(m.get("name", "")).startswith(prefix)
    )


# ------------------------------------------------------------------------ fixtures
@pytest.fixture
def rig(make_rig: Callable[..., Rig]) -> Rig:
    """Partial/ACI with the product's settle and tare, and the panel's speed selector."""
    return make_rig(SessionParams(object="partial"), with_speed=True)


@pytest.fixture
def rigid_rig(make_rig: Callable[..., Rig]) -> Rig:
    """As ``rig``, with the rigid object."""
    return make_rig(SessionParams(object="rigid"), with_speed=True)


# ------------------------------------------------------------------------ pure helpers
def test_alpha_colour_runs_from_rigid_blue_to_deformable_orange() -> None:
    assert alpha_rgb(0.0) == ALPHA_RIGID_RGB
    assert alpha_rgb(1.0) == ALPHA_DEFORMABLE_RGB
    assert alpha_rgb(-3.0) == ALPHA_RIGID_RGB and alpha_rgb(7.0) == ALPHA_DEFORMABLE_RGB
    assert alpha_rgb(float("nan")) == ALPHA_RIGID_RGB
    hues = []
    for a in np.linspace(0.0, 1.0, 11):
        h, sat, _ = colorsys.rgb_to_hsv(*(c / 255 for c in alpha_rgb(float(a))))
        assert sat > 0.4, f"alpha {a:.1f} looks grey"  # a mix never reads as 'no colour'
        hues.append(h if h > 0.3 else h + 1.0)
    assert np.all(np.diff(hues) > 0)  # monotone from blue via magenta to orange


def test_track_is_the_papers_path() -> None:
    spec = PathParams()
    points = path_waypoints(TRACK_START_M, spec)
    assert MOVEMENT_NAMES == ("down", "up", "pull", "right", "push", "left")
    start = np.array(TRACK_START_M)
    assert np.allclose(start, [2.05, 0.0, 1.0])
    assert np.allclose(points[0], start) and np.allclose(points[-1], start)
    assert np.allclose(points[1] - points[0], [0, 0, -spec.depth_m])
    steps = np.diff(points[2:], axis=0)
    assert np.allclose(steps, [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])  # pull, right...
    assert np.allclose(np.linalg.norm(steps, axis=1), spec.side_m)
    assert spec.band_m == 0.1
    with pytest.raises(ValueError, match="band_m"):
        PathParams(band_m=0.6)


def test_the_drawn_track_is_the_papers_path(rig: Rig) -> None:
    """The path line at carrying height joins the corners of :func:`path_waypoints`; the band
    on the floor is ``band_m`` wide on either side of the square."""
    nodes = rig.server.scene._handle_from_node_name
    points = path_waypoints(TRACK_START_M, rig.ui.track)
    path, band_mesh = nodes["/track/path"], nodes["/track/band"]
    assert isinstance(path, viser.LineSegmentsHandle) and isinstance(band_mesh, viser.MeshHandle)
    drawn = np.asarray(path.points, dtype=float)
    assert np.allclose(drawn, np.stack([points[:-1], points[1:]], axis=1), atol=1e-6)
    band = np.asarray(band_mesh.vertices, dtype=float)
    square = points[2:, :2]
    lo, hi = square.min(axis=0), square.max(axis=0)
    assert np.allclose(band[:, :2].min(axis=0), lo - rig.ui.track.band_m, atol=1e-6)
    assert np.allclose(band[:, :2].max(axis=0), hi + rig.ui.track.band_m, atol=1e-6)


def test_geom_renderer_poses_equal_mujoco_forward_kinematics(rig: Rig) -> None:
    """Every drawn instance sits where MuJoCo puts its geom (capsule caps at ±half-length)."""
    rig.run(0.2)
    snap = rig.session.latest()
    renderer = rig.ui.renderer
    model = rig.session.model
    visible = [
        g
        for g in range(model.ngeom)
        if model.geom_group[g] < 3 and model.geom_type[g] != 0  # not collision, not plane
    ]
    caps = sum(1 for g in visible if model.geom_type[g] == 3)
    assert renderer.instance_count == len(visible) + 2 * caps
    assert renderer.node_count <= 9  # batched: a few nodes, not one per geom
    assert len(renderer.object_geoms) == sum(
        1 for g in visible if str(model.body(model.geom_bodyid[g]).name).startswith("obj_")
    )
    data = rig.session.data
    for batch in renderer.batches.values():
        pos = np.asarray(batch.handle.batched_positions, dtype=float)
        for i, (g, off) in enumerate(zip(batch.geom_ids, batch.offsets_z, strict=True)):
            expected = data.geom_xpos[g] + data.geom_xmat[g].reshape(3, 3)[:, 2] * off
            assert np.allclose(pos[i], expected, atol=1e-5), model.geom(g).name
    del snap


# ------------------------------------------------------------------------ served page, GUI
def _gui_handles(server: viser.ViserServer) -> list[Any]:
    """Every GUI handle the server holds: each container's children (folders, inputs,
    markdown, plots), modals, panels and commands (viser 1.1's private registries)."""
    gui = server.gui
    found = [
        child
        for container in list(gui._container_handle_from_uuid.values())
        for child in list(getattr(container, "_children", {}).values())
    ]
    for registry in (gui._modal_handle_from_uuid, gui._panel_handle_from_uuid):
        found += list(registry.values())
    return found + list(gui._command_handle_from_uuid.values())


def _undeclared(ui: DemoUI) -> list[str]:
    """Every GUI handle and scene node on the server that ``ui.elements`` does not declare."""
    missing = [type(h).__name__ for h in _gui_handles(ui.server) if not ui.elements.declares(h)]
    nodes = ui.server.scene._handle_from_node_name
    return missing + [name for name, h in nodes.items() if not ui.elements.declares(h)]


def test_every_panel_element_and_scene_node_is_declared(rig: Rig) -> None:
    """The study blinds from :attr:`DemoUI.elements`: an element built without a declaration
    fails here; a rebuilt renderer (topology switch) re-declares its nodes."""
    ui = rig.ui
    assert _undeclared(ui) == []
    by_name = {e.name: e.reveals for e in ui.elements}
    assert by_name["pause_button"] is Reveals.NOTHING and by_name["gizmo"] is Reveals.NOTHING
    assert by_name["folder/Simulation"] is Reveals.NOTHING
    assert by_name["controller_dropdown"] is Reveals.CONTROLLER
    assert by_name["status"] is Reveals.CONTROL_STATE
    assert by_name["alpha_label"] is Reveals.CONTROL_STATE
    assert by_name["mass_slider"] is Reveals.TUNING
    assert by_name["object_dropdown"] is Reveals.PROTOCOL
    version = rig.session.latest().model_version
    rope = dataclasses.replace(object_preset("rope"), n_segments=8)  # another topology
    rig.session.submit(cmd.SetObject(rope))
    rig.run(0.1)
    assert rig.session.latest().model_version != version  # the renderer was rebuilt
    assert _undeclared(ui) == []
    live = set(map(id, _gui_handles(ui.server))) | set(
        map(id, ui.server.scene._handle_from_node_name.values())
    )
    stale = [e.name for e in ui.elements if id(e.handle) not in live]
    assert stale == [], "declared handles the server no longer holds"


def _listens(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(2)
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_page_is_served_and_port_is_freed_on_stop() -> None:
    # Port 0: the OS picks one. (A port from free_port() can be taken by another process on a
    # shared machine before viser binds it, and viser then silently takes the next one.)
    demo = start_demo(host="127.0.0.1", port=0)
    port = demo.port
    try:
        assert port > 0 and demo.url == f"http://127.0.0.1:{port}"
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=20) as response:
            assert response.status == 200
            body = response.read().decode("utf-8", "replace")
        assert "<html" in body.lower()
    finally:
        demo.stop()
    # viser's stop() waits at most 1 s for its server thread (its own comment: ~0.5 s of
    # wind-down under heavy GIL contention): the socket may close just after it returns.
    wait_until(lambda: not _listens(port), timeout_s=10.0, what="the port to be closed")
    again = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    try:
        assert again.get_port() == port  # viser would move to the next port if it were taken
    finally:
        again.stop()


def test_binding_beyond_loopback_warns(make_demo: Callable[..., RunningDemo]) -> None:
    out = io.StringIO()
    demo = make_demo(host="0.0.0.0", out=out)
    assert "anyone" in out.getvalue() and "127.0.0.1" in out.getvalue()
    assert demo.url.startswith("http://127.0.0.1:")
    demo.stop()
    quiet = io.StringIO()
    make_demo(host="127.0.0.1", out=quiet).stop()
    assert quiet.getvalue() == ""


def test_gui_has_the_controls(rig: Rig) -> None:
    ui = rig.ui
    assert tuple(ui.object_dropdown.options) == OBJECT_OPTIONS
    assert tuple(ui.controller_dropdown.options) == CONTROLLER_OPTIONS
    assert tuple(ui.speed_dropdown.options) == tuple(SPEED_OPTIONS)
    assert sorted(SPEED_OPTIONS.values()) == [0.25, 0.5, 1.0, 2.0]
    assert (ui.deformability_slider.min, ui.deformability_slider.max) == (0.0, 1.0)
    client = rig.client()  # returns once the whole initial state is in
    try:
        labels = {
            str(m.get("props", {}).get("label"))
            for m in client.snapshot()
            if str(m.get("type", "")).startswith("Gui")
        }
    finally:
        client.close()
    expected = {
        "Object",
        "Deformability d [0-1]",
        "Controller",
        "M [kg]",
        "D [N·s/m]",
        "W_l [s]",
        "eps [m]",
        "K translation [1/s]",
        "K rotation [1/s]",
        "Arm stiffness [N/m]",
        "Arm damping [N·s/m]",
        "MoCap rate [Hz]",
        "Reset",
        "Pause",
        "Tare F/T",
        "Sim speed",
    }
    assert expected <= labels, f"missing: {sorted(expected - labels)}"
    folders = {"Object & controller", "Simulation", "Admittance", "Reference generator"}
    assert folders <= labels
    kinds = collections.Counter(
        str(m["type"]) for m in client.snapshot() if str(m.get("type", "")).startswith("Gui")
    )
    assert kinds["GuiUplotMessage"] == 2  # alpha and |F_H|
    assert kinds["GuiMarkdownMessage"] >= 2  # status line and help


def test_panel_commands_go_to_the_session_the_ui_holds_when_they_fire(rig: Rig) -> None:
    """The study swaps ``ui.session`` for a proxy after the panel is built: every widget's
    command must reach the proxy, none the session it was built with."""
    ui, real = rig.ui, rig.session
    sent: list[cmd.Command] = []

    class Proxy:
        def __getattr__(self, name: str) -> Any:
            return getattr(real, name)

        def submit(self, command: cmd.Command) -> None:
            sent.append(command)

    ui.session = Proxy()  # type: ignore[assignment]
    try:
        ui.object_dropdown.value = "rope"  # server side: the callbacks run right here
        ui.deformability_slider.value = 0.7
        ui.controller_dropdown.value = "admittance"
        ui.mass_slider.value = 10.0
        ui.window_slider.value = 0.5
        ui.k_trans_slider.value = 2.0
        ui.arm_stiffness_slider.value = 800.0
        ui.mocap_slider.value = 100.0
        for button in (ui.reset_button, ui.tare_button, ui.pause_button):
            button.value = True
    finally:
        ui.session = real
    kinds = {type(c) for c in sent}
    assert kinds == {
        cmd.SetObject,
        cmd.SetDeformability,
        cmd.SetController,
        cmd.SetAdmittance,
        cmd.SetReference,
        cmd.SetTrackingGain,
        cmd.SetHumanArm,
        cmd.SetMocap,
        cmd.Reset,
        cmd.Tare,
        cmd.SetPaused,
    }
    rig.run(0.01)
    assert real.latest().controller != "admittance"  # nothing reached the real session


def test_panel_commands_reach_the_session(rig: Rig) -> None:
    """Each widget sends its command; the session applies it at the next step."""
    ui, s = rig.ui, rig.session
    ui.controller_dropdown.value = "admittance"
    ui.mass_slider.value = 10.0
    ui.damping_slider.value = 50.0
    ui.arm_stiffness_slider.value = 800.0
    ui.speed_dropdown.value = "0.25\u00d7"
    rig.run(0.01)
    snap = s.latest()
    assert snap.controller == "admittance"
    assert np.allclose(s.controller.params.admittance.mass_kg, 10.0)
    assert np.allclose(s.controller.params.admittance.damping_ns_m, 50.0)
    assert rig.speeds == [0.25]
    ui.pause_button.value = True  # a server-side press runs the click callbacks
    rig.run(0.01)
    assert s.latest().paused
    rig.ui.render_once()
    assert ui.pause_button.label == "Resume"
    s.submit(cmd.SetPaused(False))
    rig.run(0.01)
    resets = s.latest().resets
    ui.reset_button.value = True
    rig.run(0.01)
    assert s.latest().resets == resets + 1


@pytest.mark.parametrize("source", ["server", "client"])
def test_object_dropdown_switches_the_object_within_half_a_second(rig: Rig, source: str) -> None:
    """Setting the dropdown switches the simulated object (stiffness) within 0.5 s of sim time;
    the robot's base does not jump."""
    rig.run(0.1)
    s = rig.session
    before = s.latest()
    assert before.object_name == "partial"
    joints = [j for j in range(s.model.njnt) if str(s.model.joint(j).name).startswith("obj_j")]
    k_before = s.model.jnt_stiffness[joints].copy()
    client = rig.client() if source == "client" else None
    # The 0.5 s run from when the UI hands the command to the session: a client's update
    # sets the dropdown's value first and runs its callback later, in viser's thread pool.
    submitted = threading.Event()
    submit = s.submit

    def spy(command: cmd.Command) -> None:
        submit(command)
        if isinstance(command, cmd.SetObject):
            submitted.set()

    s.submit = spy  # type: ignore[method-assign]
    try:
        if client is None:
            rig.ui.object_dropdown.value = "rope"  # server side: callbacks run right here
        else:
            client.set_gui(rig.ui.object_dropdown, "rope")
        wait_until(submitted.is_set, what="the dropdown's SetObject to reach the session")
        t0 = s.latest().t_s
        while s.latest().object_name != "rope":
            s.step()
            assert s.latest().t_s - t0 <= 0.5, "object not switched within 0.5 s of sim time"
        rig.ui.render_once()
    finally:
        del s.submit
        if client is not None:
            client.close()
    after = s.latest()
    joints = [j for j in range(s.model.njnt) if str(s.model.joint(j).name).startswith("obj_j")]
    k_after = s.model.jnt_stiffness[joints]
    assert np.all(k_after < k_before * 0.01)  # rope bends three orders of magnitude easier
    dx = np.abs(after.base_pose - before.base_pose)
    assert dx[0] < 2e-3 and dx[1] < 2e-3 and dx[2] < 2e-3, dx
    rig.run(0.3)  # the UI keeps rendering the new object
    assert rig.ui.frame_errors == 0
    assert rig.ui.object_dropdown.value == "rope"


def test_gizmo_drag_half_a_metre_away_makes_the_robot_follow(rigid_rig: Rig) -> None:
    """A client drags the target 0.5 m away from the robot (+x) in 2 s: base or EE follows."""
    rig = rigid_rig
    rig.run(0.2)
    s = rig.session
    before = s.latest()
    start = before.p_world_target.copy()
    client = rig.client()
    try:
        client.drag(start, "start")
        n = 40  # 20 Hz, like the browser's throttled drag messages
        for k in range(1, n + 1):
            u = k / n
            p = start + np.array([0.5 * (10 * u**3 - 15 * u**4 + 6 * u**5), 0.0, 0.0])
            client.drag(p)
            wait_until(
                lambda p=p: np.allclose(rig.ui.gizmo.position, p, atol=1e-6),
                what="the gizmo update to reach the server",
            )
            rig.run(0.05)
        client.drag(p, "end")
        rig.run(2.0)
    finally:
        client.close()
    after = s.latest()
    assert np.allclose(after.p_world_target, start + np.array([0.5, 0.0, 0.0]), atol=1e-6)
    ee_travel = after.p_world_ee[0] - before.p_world_ee[0]
    base_travel = after.base_pose[0] - before.base_pose[0]
    assert max(ee_travel, base_travel) > 0.35, (ee_travel, base_travel)
    assert np.allclose(rig.ui.gizmo.position, after.p_world_target, atol=3e-3)


def test_gizmo_follows_the_session_when_nobody_drags(rig: Rig) -> None:
    """Targets set elsewhere (reset, another client, a script) move the gizmo; a drag is
    never overridden."""
    s, ui = rig.session, rig.ui
    goal = s.latest().p_world_target + np.array([0.0, 0.1, 0.05])
    s.submit(cmd.SetHandTarget.of(goal))
    rig.run(0.05)
    assert np.allclose(ui.gizmo.position, goal, atol=3e-3)
    ui._dragging[99] = time.monotonic()  # a client is dragging
    s.submit(cmd.SetHandTarget.of(goal + np.array([0.0, 0.1, 0.0])))
    rig.run(0.05)
    assert np.allclose(ui.gizmo.position, goal, atol=3e-3)


def test_bad_browser_input_does_not_crash(rig: Rig) -> None:
    s, ui = rig.session, rig.ui
    client = rig.client()
    try:
        for bad in ([math.nan, 0.0, 1.0], [math.inf, 0.0, 0.0], [1e9, -1e9, 1e9]):
            client.drag(np.array(bad))
            wait_until(lambda bad=bad: rig.gizmo_at(bad), what="the bad update to arrive")
            rig.run(0.05)
        client.set_gui(ui.object_dropdown, "no-such-object")
        rig.step_until(  # the callback runs in viser's thread pool
            lambda: any(n.startswith("rejected SetObject") for n in s.latest().notices),
            what="the unknown object to be rejected",
        )
        rig.run(0.1)
    finally:
        client.close()
    snap = s.latest()
    assert np.all(np.isfinite(snap.qpos)) and np.all(np.isfinite(snap.p_world_target))
    assert any("rejected SetHandTarget" in n or "clamped" in n for n in snap.notices)
    assert snap.object_name == "partial"
    assert ui.frame_errors == 0


# ------------------------------------------------------------------------ the running demo
def test_the_rerun_folder_is_declared_too(rig: Rig, tmp_path: Path) -> None:
    """The rerun panel adds its folder to the demo panel's declarations (control state)."""
    panel = attach_telemetry(rig, TelemetryParams(live="off", recordings_dir=str(tmp_path)))
    try:
        assert _undeclared(rig.ui) == []
        rerun = [e for e in rig.ui.elements if e.name.startswith("rerun/")]
        handles = (panel.live, panel.link, panel.record, panel.status)
        assert {id(e.handle) for e in rerun} >= {id(h) for h in handles}
        assert all(e.reveals is Reveals.CONTROL_STATE for e in rerun)
    finally:
        panel.telemetry.close()


def test_two_websocket_clients_both_receive_scene_updates(
    make_demo: Callable[..., RunningDemo], ws_connect: Callable[..., ViserClient]
) -> None:
    """Full stack (runner + render thread): both clients get the live scene, and a drag in
    one moves the gizmo in the other."""
    demo = make_demo(host="127.0.0.1")
    a, b = ws_connect(demo.server), ws_connect(demo.server)
    wait_until(
        lambda: (
            _scene_updates(a.snapshot(), "/mj/") > 10 and _scene_updates(b.snapshot(), "/mj/") > 10
        ),
        timeout_s=60,
        what="scene updates on both clients",
    )
    labels_a = _scene_updates(a.snapshot(), "/labels/")
    assert labels_a > 0
    target = demo.session.latest().p_world_target + np.array([0.0, 0.05, 0.0])
    a.drag(target, "start")
    a.drag(target)
    a.drag(target, "end")

    def b_saw_gizmo_move() -> bool:
        for m in b.snapshot():
            if (
                m.get("type") == "SetPositionMessage"
                and m.get("name") == GIZMO
                and np.allclose(m["position"], target, atol=1e-6)
            ):
                return True
        return False

    wait_until(b_saw_gizmo_move, timeout_s=30, what="client b to see a's drag")
    wait_until(
        lambda: np.allclose(demo.session.latest().p_world_target, target, atol=1e-6),
        timeout_s=30,
        what="the session to take the dragged target",
    )
    assert demo.ui.frame_errors == 0
