"""The demo in a real browser: Debian's chromium, headless, driven by playwright.

One demo (real Session, runner, ViserServer, UI) and one page are shared by the tests, since
the first WebGL render through SwiftShader takes several seconds. Without chromium the tests
skip, unless ``COCARRY_REQUIRE_BROWSER=1`` (set by ``.ci/run``), which turns that into a
failure. Never ``playwright install``: the browser is the system's ``/usr/bin/chromium``.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from conftest import red_arrow_column

from cocarry.app.tools.screenshot import launch_chromium, scene_canvas_png, wait_for_render
from cocarry.app.tools.wsclient import wait_until

pytestmark = pytest.mark.browser

VIEWPORT = {"width": 1000, "height": 700}
RENDER_TIMEOUT_S = 150.0  # SwiftShader on a loaded 2-core machine can be slow
REACH_TIMEOUT_S = 60.0


def _wait(pred: Callable[[], bool], what: str, timeout_s: float = REACH_TIMEOUT_S) -> None:
    """:func:`wait_until` at a pace a page can take (each poll may ask the browser)."""
    wait_until(pred, timeout_s, what, interval_s=0.05)


class Browser:
    """The running demo and a rendered page on it."""

    def __init__(self, demo: Any, page: Any, first_render_std: float) -> None:
        self.demo = demo
        self.page = page
        self.first_render_std = first_render_std

    @property
    def session(self) -> Any:
        return self.demo.session


@pytest.fixture(scope="module")
def browser(chromium: str) -> Iterator[Browser]:
    from playwright.sync_api import sync_playwright

    from cocarry.app.web.demo import start_demo

    # Quarter speed: the control loop then leaves most of the 2 cores to SwiftShader; every
    # check here is about the browser reaching the session, not about dynamics.
    demo = start_demo(host="127.0.0.1", port=0, speed=0.25)
    try:
        with sync_playwright() as p:
            launched = launch_chromium(p, chromium)
            try:
                page = launched.new_page(viewport=VIEWPORT)  # type: ignore[arg-type]
                page.goto(demo.url, wait_until="load")
                std = wait_for_render(page, timeout_s=RENDER_TIMEOUT_S)
                yield Browser(demo, page, std)
            finally:
                launched.close()
    finally:
        demo.stop()


def test_page_loads_and_the_webgl_canvas_is_not_blank(browser: Browser) -> None:
    assert browser.first_render_std >= 8.0
    connected = browser.page.get_by_text("Connected")
    _wait(lambda: connected.count() >= 1, "the page to say it is connected")
    assert len(browser.demo.server.get_clients()) == 1
    assert browser.demo.ui.frame_errors == 0


def test_clicking_reset_reaches_the_server(browser: Browser) -> None:
    before = browser.session.latest().resets
    reset = browser.page.get_by_role("button", name="Reset")
    reset.click(timeout=REACH_TIMEOUT_S * 1000)
    _wait(lambda: browser.session.latest().resets > before, "the reset to reach the session")


def test_the_panel_does_not_jump_when_the_status_line_changes(browser: Browser) -> None:
    """The status block above the controls changes 4 times a second; when a line of it wrapped
    (the RTF warning coming and going on a loaded machine), every control below jumped by a
    row, and clicks on the Object dropdown hit the row around it ("<div> intercepts pointer
    events") until they timed out. Make the warning flip on every status update and check
    that the dropdown stays where it is."""
    ui = browser.demo.ui
    requested = itertools.cycle([0.0, 1e3])  # requested speed: RTF warning off, on, off, ...
    dropdown = browser.page.get_by_label("Object", exact=True)
    ys: list[float] = []
    ui._speed_factor = lambda: next(requested)  # type: ignore[method-assign]
    try:
        seen: set[bool] = set()
        changes: set[str] = set()

        def flipped_a_few_times() -> bool:
            text = ui.status.content
            seen.add("slower than requested" in text)
            changes.add(text)
            box = dropdown.bounding_box()
            if box is not None:
                ys.append(box["y"])
            return len(seen) == 2 and len(changes) >= 4 and len(ys) >= 4

        _wait(flipped_a_few_times, "the RTF warning to come and go")
    finally:
        del ui._speed_factor
    assert len(ys) >= 4
    assert max(ys) - min(ys) < 1.0, sorted(set(ys))


def test_selecting_rope_reaches_the_session(browser: Browser) -> None:
    page = browser.page
    assert browser.session.latest().object_name != "rope"
    page.get_by_label("Object", exact=True).click(timeout=REACH_TIMEOUT_S * 1000)
    page.get_by_role("option", name="rope", exact=True).click(timeout=REACH_TIMEOUT_S * 1000)
    _wait(lambda: browser.session.latest().object_name == "rope", "rope to reach the session")
    assert browser.demo.ui.object_dropdown.value == "rope"


def test_dragging_the_gizmo_moves_the_hand_target(browser: Browser) -> None:
    """Point the camera from the server so the gizmo sits at the canvas centre with its x
    arrow pointing right, find that arrow on a screenshot, drag it right with the mouse."""
    page, demo = browser.page, browser.demo
    target = np.asarray(browser.session.latest().p_world_target, dtype=float)
    eye = target + np.array([0.0, -1.6, 0.0])
    clients = list(demo.server.get_clients().values())
    for client in clients:
        client.camera.position = tuple(eye)
        client.camera.look_at = tuple(target)  # after position: keeps looking at the gizmo
        client.camera.up_direction = (0.0, 0.0, 1.0)

    def camera_arrived() -> bool:  # the browser reports its camera back after it moved
        cam = clients[0].camera
        at_eye = np.allclose(cam.position, eye, atol=1e-3)
        return bool(at_eye and np.allclose(cam.look_at, target, atol=1e-3))

    _wait(camera_arrived, "the browser's camera to point at the gizmo")
    found: list[int] = []

    def arrow_drawn() -> bool:  # the reported camera may be drawn a frame or more later
        column = red_arrow_column(scene_canvas_png(page))
        if column is not None:
            found.append(column)
        return column is not None

    _wait(arrow_drawn, "the gizmo's x arrow right of the canvas centre (from the new camera)")
    column = found[-1]
    box = page.locator("canvas").first.bounding_box()
    assert box is not None
    x0, y0 = box["x"] + column, box["y"] + box["height"] // 2
    before = np.asarray(browser.session.latest().p_world_target, dtype=float)
    page.mouse.move(x0, y0)
    page.mouse.down()
    for k in range(1, 11):
        page.mouse.move(x0 + 10 * k, y0)
        time.sleep(0.06)  # the client sends at most one drag message per 50 ms
    page.mouse.up()
    _wait(
        lambda: browser.session.latest().p_world_target[0] - before[0] > 0.05,
        "the dragged target to reach the session",
    )
    moved = browser.session.latest().p_world_target - before
    assert moved[0] > 0.05 and abs(moved[1]) < 0.05 and abs(moved[2]) < 0.05, moved
