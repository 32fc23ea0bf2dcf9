"""The viser UI against a real ``ViserServer`` and the real ``Session`` (issue 4).

Two set-ups: ``rig`` builds Session + ViserServer + DemoUI and the test steps the session and
renders frames itself (deterministic, in simulated time); ``start_demo`` is the product's
full stack (real-time runner and render thread) for the HTTP, websocket and port checks.
Raw websocket clients (:mod:`app.wsclient`) speak viser's wire protocol like a browser.
Whatever viser does in its own threads (GUI and gizmo callbacks, disconnects) is awaited
with a deadline on the condition itself, never with a fixed sleep.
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
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import viser

from cocarry.app.core import commands as cmd
from cocarry.app.core.session import Session, SessionParams
from cocarry.app.tools.screenshot import free_port
from cocarry.app.tools.wsclient import GIZMO, connect, wait_until
from cocarry.app.web.demo import start_demo
from cocarry.app.web.panel import (
    ALPHA_DEFORMABLE_RGB,
    ALPHA_RIGID_RGB,
    CONTROLLER_OPTIONS,
    OBJECT_OPTIONS,
    SPEED_OPTIONS,
    DemoUI,
    TrackSpec,
    alpha_rgb,
    track_waypoints,
)


# ------------------------------------------------------------------------ helpers
def _scene_updates(messages: list[dict[str, Any]], prefix: str) -> int:
    return sum(
        1
        for m in messages
        if m.get("type") == "SceneNodeUpdateMessage" and str(m.get("name", "")).startswith(prefix)
    )


# ------------------------------------------------------------------------ fixtures
@dataclasses.dataclass
class Rig:
    session: Session
    server: viser.ViserServer
    ui: DemoUI
    speeds: list[float]

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def run(self, seconds: float) -> None:
        """Step the session ``seconds`` of simulated time, rendering every 1/30 s."""
        n = round(seconds / self.session.control_dt_s)
        every = max(1, round(1 / 30 / self.session.control_dt_s))
        for k in range(n):
            self.session.step()
            if k % every == 0:
                self.ui.render_once()
        self.ui.render_once()


def _rig(obj: str) -> Iterator[Rig]:
    session = Session(SessionParams(object=obj))  # type: ignore[arg-type]
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    speeds: list[float] = []
    ui = DemoUI(server, session, set_speed=speeds.append)
    try:
        yield Rig(session, server, ui, speeds)
    finally:
        ui.close()
        server.stop()


@pytest.fixture
def rig() -> Iterator[Rig]:
    yield from _rig("partial")


@pytest.fixture
def rigid_rig() -> Iterator[Rig]:
    yield from _rig("rigid")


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
    spec = TrackSpec()
    points, names = track_waypoints(spec)
    assert names == ("down", "up", "pull", "right", "push", "left")
    start = np.array(spec.start_m)
    assert np.allclose(points[0], start) and np.allclose(points[-1], start)
    assert np.allclose(points[1] - points[0], [0, 0, -spec.depth_m])
    steps = np.diff(points[2:], axis=0)
    assert np.allclose(steps, [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])  # pull, right...
    assert np.allclose(np.linalg.norm(steps, axis=1), spec.side_m)
    with pytest.raises(ValueError, match="tolerance_m"):
        TrackSpec(tolerance_m=0.6)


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


def test_binding_beyond_loopback_warns() -> None:
    out = io.StringIO()
    demo = start_demo(host="0.0.0.0", port=free_port(), out=out)
    try:
        assert "anyone" in out.getvalue() and "127.0.0.1" in out.getvalue()
        assert demo.url.startswith("http://127.0.0.1:")
    finally:
        demo.stop()
    quiet = io.StringIO()
    demo = start_demo(host="127.0.0.1", port=free_port(), out=quiet)
    demo.stop()
    assert quiet.getvalue() == ""


def test_gui_has_the_controls(rig: Rig) -> None:
    ui = rig.ui
    assert tuple(ui.object_dropdown.options) == OBJECT_OPTIONS
    assert tuple(ui.controller_dropdown.options) == CONTROLLER_OPTIONS
    assert tuple(ui.speed_dropdown.options) == tuple(SPEED_OPTIONS)
    assert sorted(SPEED_OPTIONS.values()) == [0.25, 0.5, 1.0, 2.0]
    assert (ui.deformability_slider.min, ui.deformability_slider.max) == (0.0, 1.0)
    client = connect(rig.server, keep=None)  # returns once the whole initial state is in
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
    client = connect(rig.server, keep=None) if source == "client" else None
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
    client = connect(rig.server, keep=None)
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
    client = connect(rig.server, keep=None)
    try:
        for bad in ([math.nan, 0.0, 1.0], [math.inf, 0.0, 0.0], [1e9, -1e9, 1e9]):
            client.drag(np.array(bad))
            wait_until(
                lambda bad=bad: np.array_equal(
                    np.asarray(ui.gizmo.position), np.asarray(bad), equal_nan=True
                ),
                what="the bad update to arrive",
            )
            rig.run(0.05)
        client.set_gui(ui.object_dropdown, "no-such-object")

        def object_rejected() -> bool:  # the callback runs in viser's thread pool
            rig.run(0.002)
            return any(n.startswith("rejected SetObject") for n in s.latest().notices)

        wait_until(object_rejected, what="the unknown object to be rejected")
        rig.run(0.1)
    finally:
        client.close()
    snap = s.latest()
    assert np.all(np.isfinite(snap.qpos)) and np.all(np.isfinite(snap.p_world_target))
    assert any("rejected SetHandTarget" in n or "clamped" in n for n in snap.notices)
    assert snap.object_name == "partial"
    assert ui.frame_errors == 0


# ------------------------------------------------------------------------ the running demo
def test_two_websocket_clients_both_receive_scene_updates() -> None:
    """Full stack (runner + render thread): both clients get the live scene, and a drag in
    one moves the gizmo in the other."""
    demo = start_demo(host="127.0.0.1", port=free_port())
    a = b = None
    try:
        a, b = connect(demo.server, keep=None), connect(demo.server, keep=None)
        wait_until(
            lambda: (
                _scene_updates(a.snapshot(), "/mj/") > 10
                and _scene_updates(b.snapshot(), "/mj/") > 10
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
    finally:
        for c in (a, b):
            if c is not None:
                c.close()
        demo.stop()
