"""The viser UI against a real ``ViserServer`` and the real ``Session`` (issue 4).

Two set-ups: ``rig`` builds Session + ViserServer + DemoUI and the test steps the session and
renders frames itself (deterministic, in simulated time); ``start_demo`` is the product's
full stack (real-time runner and render thread) for the HTTP, websocket and port checks.
Raw websocket clients speak viser's wire protocol (subprotocol ``viser-v<version>``, zstd +
msgpack frames from the server, plain msgpack messages to it).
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

import msgspec
import numpy as np
import pytest
import viser
import zstandard
from websockets.sync.client import ClientConnection, connect

from app import commands as cmd
from app.demo import start_demo
from app.screenshot import free_port
from app.session import Session, SessionParams
from app.ui import (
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

GIZMO = "/human/gizmo"


# ------------------------------------------------------------------------ raw viser client
class RawClient:
    """A websocket client that decodes every server frame into viser message dicts.

    Like the browser it first reports its camera: viser registers a client (and runs GUI
    callbacks for it) only after that first camera message.
    """

    def __init__(self, server: viser.ViserServer) -> None:
        port = int(server.get_port())
        n_before = len(server.get_clients())
        self.ws: ClientConnection = connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
            max_size=None,
            open_timeout=20,
        )
        self.messages: collections.deque[dict[str, Any]] = collections.deque(maxlen=200_000)
        self.count = 0
        self._lock = threading.Lock()
        self._dctx = zstandard.ZstdDecompressor()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()
        self.send(
            {
                "type": "ViewerCameraMessage",
                "wxyz": [1.0, 0.0, 0.0, 0.0],
                "position": [1.0, -3.0, 2.0],
                "fov": 0.9,
                "near": 0.01,
                "far": 100.0,
                "image_height": 600,
                "image_width": 800,
                "look_at": [1.5, 0.0, 0.8],
                "up_direction": [0.0, 0.0, 1.0],
            }
        )
        _wait(lambda: len(server.get_clients()) > n_before, what="viser to register the client")

    def _read(self) -> None:
        try:
            for frame in self.ws:
                assert isinstance(frame, bytes)
                size = int.from_bytes(frame[0:8], "little")
                csize = int.from_bytes(frame[8:16], "little")
                inner = self._dctx.decompress(frame[16 : 16 + csize], max_output_size=size)
                batch = msgspec.msgpack.decode(inner)
                with self._lock:
                    for m in batch["messages"]:
                        self.messages.append(m)
                        self.count += 1
        except Exception:  # closed
            return

    def snapshot(self) -> list[dict[str, Any]]:
        with self._lock:
            return list(self.messages)

    def send(self, message: dict[str, Any]) -> None:
        self.ws.send(msgspec.msgpack.encode(message))

    def drag_gizmo(self, position: np.ndarray, phase: str = "update") -> None:
        if phase == "start":
            self.send({"type": "TransformControlsDragStartMessage", "name": GIZMO, "owner": ""})
        elif phase == "end":
            self.send({"type": "TransformControlsDragEndMessage", "name": GIZMO, "owner": ""})
        else:
            self.send(
                {
                    "type": "TransformControlsUpdateMessage",
                    "name": GIZMO,
                    "wxyz": [1.0, 0.0, 0.0, 0.0],
                    "position": [float(v) for v in position],
                    "owner": "",
                }
            )

    def close(self) -> None:
        self.ws.close()
        self._thread.join(5)


def _wait(pred: Any, timeout_s: float = 20.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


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
def test_page_is_served_and_port_is_freed_on_stop() -> None:
    port = free_port()
    demo = start_demo(host="127.0.0.1", port=port)
    try:
        assert demo.port == port
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=20) as response:
            assert response.status == 200
            body = response.read().decode("utf-8", "replace")
        assert "<html" in body.lower()
    finally:
        demo.stop()
    with socket.socket() as s:  # nothing listens any more
        s.settimeout(2)
        assert s.connect_ex(("127.0.0.1", port)) != 0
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
    client = RawClient(rig.server)
    try:
        _wait(lambda: client.count > 20, what="the initial GUI state")
        time.sleep(0.5)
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
    client = RawClient(rig.server) if source == "client" else None
    try:
        if client is None:
            rig.ui.object_dropdown.value = "rope"
        else:
            client.send(
                {
                    "type": "GuiUpdateMessage",
                    "uuid": rig.ui.object_dropdown._impl.uuid,
                    "updates": {"value": "rope"},
                }
            )
            _wait(lambda: rig.ui.object_dropdown.value == "rope", what="the dropdown update")
        t0 = s.latest().t_s
        while s.latest().object_name != "rope":
            s.step()
            assert s.latest().t_s - t0 <= 0.5, "object not switched within 0.5 s of sim time"
        rig.ui.render_once()
    finally:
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
    client = RawClient(rig.server)
    try:
        client.drag_gizmo(start, "start")
        n = 40  # 20 Hz, like the browser's throttled drag messages
        for k in range(1, n + 1):
            u = k / n
            p = start + np.array([0.5 * (10 * u**3 - 15 * u**4 + 6 * u**5), 0.0, 0.0])
            client.drag_gizmo(p)
            _wait(
                lambda p=p: np.allclose(rig.ui.gizmo.position, p, atol=1e-6),
                what="the gizmo update to reach the server",
            )
            rig.run(0.05)
        client.drag_gizmo(p, "end")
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
    client = RawClient(rig.server)
    try:
        for bad in ([math.nan, 0.0, 1.0], [math.inf, 0.0, 0.0], [1e9, -1e9, 1e9]):
            client.drag_gizmo(np.array(bad))
            _wait(
                lambda bad=bad: np.array_equal(
                    np.asarray(ui.gizmo.position), np.asarray(bad), equal_nan=True
                ),
                what="the bad update to arrive",
            )
            rig.run(0.05)
        client.send(
            {
                "type": "GuiUpdateMessage",
                "uuid": ui.object_dropdown._impl.uuid,
                "updates": {"value": "no-such-object"},
            }
        )
        time.sleep(0.3)
        rig.run(0.1)
    finally:
        client.close()
    snap = s.latest()
    assert np.all(np.isfinite(snap.qpos)) and np.all(np.isfinite(snap.p_world_target))
    assert any("rejected" in n or "clamped" in n for n in snap.notices)
    assert ui.frame_errors == 0


# ------------------------------------------------------------------------ the running demo
def test_two_websocket_clients_both_receive_scene_updates() -> None:
    """Full stack (runner + render thread): both clients get the live scene, and a drag in
    one moves the gizmo in the other."""
    demo = start_demo(host="127.0.0.1", port=free_port())
    a = b = None
    try:
        a, b = RawClient(demo.server), RawClient(demo.server)
        _wait(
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
        a.drag_gizmo(target, "start")
        a.drag_gizmo(target)
        a.drag_gizmo(target, "end")

        def b_saw_gizmo_move() -> bool:
            for m in b.snapshot():
                if (
                    m.get("type") == "SetPositionMessage"
                    and m.get("name") == GIZMO
                    and np.allclose(m["position"], target, atol=1e-6)
                ):
                    return True
            return False

        _wait(b_saw_gizmo_move, timeout_s=30, what="client b to see a's drag")
        _wait(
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
