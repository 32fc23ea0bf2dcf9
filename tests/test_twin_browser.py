"""Twin mode in a real browser (Debian's chromium, headless, driven by playwright): the demo
started with ``--twin other`` (ACI leader, admittance twin), the gizmo dragged with the mouse;
both worlds' alpha and force series arrive in the page's charts, both robots move, and the
twin's ghost nodes move in the page's scene.

What the page receives is read from its own websocket (playwright's ``framereceived``), decoded
as viser's wire format (:mod:`cocarry.app.tools.wsclient` explains it).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import msgspec
import numpy as np
import pytest
import zstandard
from conftest import red_arrow_column

from cocarry.app.core.params import SessionParams
from cocarry.app.core.twin import TwinSpec
from cocarry.app.tools.screenshot import launch_chromium, scene_canvas_png, wait_for_render
from cocarry.app.tools.wsclient import wait_until
from cocarry.app.web.ghost import GHOST_ROOT

pytestmark = pytest.mark.browser

VIEWPORT = {"width": 1000, "height": 700}
RENDER_TIMEOUT_S = 150.0  # SwiftShader on a loaded 2-core machine can be slow
REACH_TIMEOUT_S = 60.0


class PageFrames:
    """Every viser message the page received over its websocket, decoded, in order."""

    def __init__(self) -> None:
        self.messages: list[dict[str, Any]] = []
        self.errors = 0
        self._lock = threading.Lock()
        self._dctx = zstandard.ZstdDecompressor()

    def on_websocket(self, ws: Any) -> None:
        ws.on("framereceived", self._on_frame)

    def _on_frame(self, payload: Any) -> None:
        if not isinstance(payload, bytes):
            return
        try:
            size = int.from_bytes(payload[0:8], "little")
            csize = int.from_bytes(payload[8:16], "little")
            inner = self._dctx.decompress(payload[16 : 16 + csize], max_output_size=size)
            batch = msgspec.msgpack.decode(inner)["messages"]
        except Exception:
            self.errors += 1
            return
        with self._lock:
            self.messages.extend(batch)

    def since(self, index: int) -> list[dict[str, Any]]:
        with self._lock:
            return self.messages[index:]

    def __len__(self) -> int:
        with self._lock:
            return len(self.messages)


class TwinPage:
    def __init__(self, demo: Any, page: Any, frames: PageFrames) -> None:
        self.demo, self.page, self.frames = demo, page, frames

    def wait(self, pred: Callable[[], bool], what: str, timeout_s: float = REACH_TIMEOUT_S):
        """Poll ``pred`` while the page's events are pumped (each poll asks the browser)."""

        def pumped() -> bool:
            self.page.evaluate("0")  # playwright delivers websocket events during calls
            return pred()

        wait_until(pumped, timeout_s, what, interval_s=0.05)


@pytest.fixture(scope="module")
def twin_page(chromium: str) -> Iterator[TwinPage]:
    from playwright.sync_api import sync_playwright

    from cocarry.app.web.demo import start_demo

    params = SessionParams()
    # Quarter speed, as tests/test_browser.py: the two worlds leave the cores to SwiftShader.
    demo = start_demo(host="127.0.0.1", port=0, speed=0.25, twin=TwinSpec.parse(None, params))
    frames = PageFrames()
    try:
        with sync_playwright() as p:
            launched = launch_chromium(p, chromium)
            try:
                page = launched.new_page(viewport=VIEWPORT)  # type: ignore[arg-type]
                page.on("websocket", frames.on_websocket)
                page.goto(demo.url, wait_until="load")
                wait_for_render(page, timeout_s=RENDER_TIMEOUT_S)
                yield TwinPage(demo, page, frames)
            finally:
                launched.close()
    finally:
        demo.stop()


def _drag_gizmo_right(tp: TwinPage, pixels: int = 100) -> None:
    """Point every client's camera at the gizmo from -y (its x arrow pointing right), find
    that arrow on a screenshot and drag it right with the mouse (as tests/test_browser.py)."""
    page, demo = tp.page, tp.demo
    target = np.asarray(demo.session.latest().p_world_target, dtype=float)
    eye = target + np.array([0.0, -1.6, 0.0])
    clients = list(demo.server.get_clients().values())
    assert clients
    for client in clients:
        client.camera.position = tuple(eye)
        client.camera.look_at = tuple(target)
        client.camera.up_direction = (0.0, 0.0, 1.0)

    def camera_arrived() -> bool:
        cam = clients[0].camera
        at_eye = np.allclose(cam.position, eye, atol=1e-3)
        return bool(at_eye and np.allclose(cam.look_at, target, atol=1e-3))

    tp.wait(camera_arrived, "the browser's camera to point at the gizmo")
    found: list[int] = []

    def arrow_drawn() -> bool:
        column = red_arrow_column(scene_canvas_png(page))
        if column is not None:
            found.append(column)
        return column is not None

    tp.wait(arrow_drawn, "the gizmo's x arrow right of the canvas centre")
    box = page.locator("canvas").first.bounding_box()
    assert box is not None
    x0, y0 = box["x"] + found[-1], box["y"] + box["height"] // 2
    page.mouse.move(x0, y0)
    page.mouse.down()
    for k in range(1, 11):
        page.mouse.move(x0 + pixels * k / 10, y0)
        time.sleep(0.06)  # the client sends at most one drag message per 50 ms
    page.mouse.up()


def _plot_updates(messages: list[dict[str, Any]], handle: Any) -> list[dict[str, Any]]:
    uuid = handle._impl.uuid
    return [
        m["updates"]
        for m in messages
        if m.get("type") == "GuiUpdateMessage" and m.get("uuid") == uuid
    ]


def _ghost_position_updates(messages: list[dict[str, Any]]) -> int:
    return sum(
        1
        for m in messages
        if m.get("type") == "SceneNodeUpdateMessage"
        and str(m.get("name", "")).startswith(f"{GHOST_ROOT}/mj/solid")
        and "batched_positions" in m.get("updates", {})
    )


def _ghost_robot_positions(demo: Any) -> np.ndarray:
    panel = demo.ui.twin_panel
    renderer = panel.ghost.renderer
    assert renderer is not None
    blocks = [
        np.asarray(b.last_positions, dtype=float)
        for b in renderer.batches.values()
        if b.kind == "solid" and b.last_positions is not None
    ]
    return np.concatenate(blocks)


def test_twin_mode_drag_reaches_both_worlds_charts_and_ghost(twin_page: TwinPage) -> None:
    tp = twin_page
    demo, page = tp.demo, tp.page
    tp.wait(lambda: demo.pair.twin is not None, "the twin attached")
    twin = demo.pair.twin
    assert twin is not None
    tp.wait(lambda: demo.ui.twin_panel.ghost.shown, "the ghost drawn")
    # the legend of each chart names both worlds
    for label in (
        "alpha aci/partial",
        "alpha twin admittance/partial",
        "|F_H| aci/partial [N]",
        "|F_H| twin admittance/partial [N]",
    ):
        legend = page.get_by_text(label, exact=True)
        tp.wait(lambda legend=legend: legend.count() >= 1, f"the legend entry {label!r}")
    ee_leader = np.asarray(demo.session.latest().p_world_ee, dtype=float)
    ee_twin = np.asarray(twin.latest().p_world_ee, dtype=float)
    ghost_before = _ghost_robot_positions(demo)
    seen = len(tp.frames)
    _drag_gizmo_right(tp)

    def both_robots_moved() -> bool:
        moved_leader = np.linalg.norm(demo.session.latest().p_world_ee - ee_leader)
        moved_twin = np.linalg.norm(twin.latest().p_world_ee - ee_twin)
        return bool(moved_leader > 0.02 and moved_twin > 0.02)

    tp.wait(both_robots_moved, "both worlds' end effectors to move 2 cm")
    # the twin's ghost moved in the scene, and the page received its new poses
    moved = np.linalg.norm(_ghost_robot_positions(demo) - ghost_before, axis=1).max()
    assert moved > 0.02, moved
    tp.wait(lambda: _ghost_position_updates(tp.frames.since(seen)) > 0, "ghost poses in the page")
    # both worlds' alpha and force series reached the page's charts after the drag
    for plot in (demo.ui.alpha_plot, demo.ui.force_plot):
        tp.wait(
            lambda plot=plot: any(
                len(u.get("data", ())) == 3 for u in _plot_updates(tp.frames.since(seen), plot)
            ),
            "three-array chart data (t, leader, twin) in the page",
        )
    tp.wait(lambda: float(np.max(demo.ui.force_plot.data[2])) > 1.0, "the twin's force > 1 N")
    tp.wait(lambda: float(np.max(demo.ui.force_plot.data[1])) > 1.0, "the leader's force > 1 N")
    assert tp.frames.errors == 0
    assert demo.ui.frame_errors == 0
