"""Screenshot of the live demo in a real headless browser (Debian's chromium via playwright).

Usage::

    .venv/bin/python -m cocarry.app.tools.screenshot static/screenshot.png

starts the demo on a free loopback port, opens it in ``/usr/bin/chromium`` (headless,
SwiftShader WebGL; never ``playwright install``), waits for the first WebGL render, lets the
hand sweep the object sideways so that alpha and the force arrow show something,
and saves the page as a PNG. ``--twin other`` (or any value of ``cocarry demo --twin``)
shoots twin mode: the twin's ghost beside the leader, two series per chart. The helpers
here (browser launch, waiting for a non-blank canvas, hiding the toasts) are shared with
``tests/test_browser.py``.
"""

from __future__ import annotations

import argparse
import io
import os
import shutil
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..core.net import free_port

__all__ = [
    "CHROMIUM",
    "canvas_std",
    "chromium_path",
    "hide_notifications",
    "launch_chromium",
    "main",
    "scene_canvas_png",
    "take_screenshot",
    "wait_for_render",
]

CHROMIUM = "/usr/bin/chromium"
"""Debian's chromium (``apt-get install chromium``)."""


def chromium_path() -> str | None:
    """Path of the chromium binary to drive, or None when it is not installed.

    ``COCARRY_CHROMIUM`` overrides the default ``/usr/bin/chromium``.
    """
    path = os.environ.get("COCARRY_CHROMIUM", CHROMIUM)
    if Path(path).is_file() and os.access(path, os.X_OK):
        return path
    found = shutil.which("chromium")
    return found


def launch_chromium(playwright: Any, executable: str | None = None) -> Any:
    """Launch headless chromium from its system path (WebGL2 through SwiftShader).

    Raises:
        FileNotFoundError: chromium is not installed.
    """
    path = executable or chromium_path()
    if path is None:
        raise FileNotFoundError(f"chromium not found at {CHROMIUM} (apt-get install chromium)")
    return playwright.chromium.launch(
        executable_path=path, headless=True, args=["--no-sandbox", "--disable-dev-shm-usage"]
    )


def canvas_std(png: bytes) -> float:
    """Standard deviation of the grey levels of a PNG (0 for a blank image)."""
    from PIL import Image  # pillow comes with rerun-sdk

    image = Image.open(io.BytesIO(png)).convert("L")
    return float(np.asarray(image, dtype=float).std())


def scene_canvas_png(page: Any, timeout_s: float = 20.0) -> bytes:
    """PNG of the 3D view: the largest canvas on the page (the charts are canvases too).

    Uses a clipped page screenshot: an element screenshot waits for the canvas to be
    "stable", which a continuously rendering WebGL canvas never is.
    """
    boxes = [c.bounding_box() for c in page.locator("canvas").all()]
    boxes = [b for b in boxes if b is not None and b["width"] > 0 and b["height"] > 0]
    if not boxes:
        raise LookupError("no canvas on the page yet")
    box = max(boxes, key=lambda b: b["width"] * b["height"])
    return page.screenshot(clip=box, timeout=timeout_s * 1000)


def wait_for_render(page: Any, timeout_s: float = 45.0, min_std: float = 8.0) -> float:
    """Wait until the viser WebGL canvas shows a non-blank picture.

    Returns:
        The grey-level standard deviation of the 3D view once rendered.

    Raises:
        TimeoutError: No non-blank render within ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    page.wait_for_selector("canvas", timeout=timeout_s * 1000)
    std = 0.0
    while time.monotonic() < deadline:
        try:
            std = canvas_std(scene_canvas_png(page))
        except Exception:  # canvas re-created while React mounts
            std = 0.0
        if std >= min_std:
            return std
        time.sleep(0.5)
    raise TimeoutError(f"the WebGL canvas stayed blank for {timeout_s} s (std {std:.1f})")


def hide_notifications(page: Any) -> None:
    """Hide viser's toasts (e.g. 'Software WebGL rendering detected') with a style rule."""
    page.add_style_tag(content=".mantine-Notifications-root { display: none !important; }")


def _sweep(session: Any, stop: threading.Event, period_s: float = 6.0) -> None:
    """Move the hand target sideways and back, 0.3 m amplitude, until ``stop`` is set."""
    from ..core.commands import SetHandTarget

    start = np.asarray(session.latest().p_world_target, dtype=float)
    t0 = time.monotonic()
    while not stop.wait(0.05):
        phase = 2 * np.pi * (time.monotonic() - t0) / period_s
        offset = np.array([0.05 * (1 - np.cos(phase)), 0.3 * np.sin(phase), 0.0])
        session.submit(SetHandTarget.of(start + offset))


def take_screenshot(
    out: Path,
    width: int = 1400,
    height: int = 850,
    settle_s: float = 4.0,
    timeout_s: float = 60.0,
    twin: str | None = None,
) -> Path:
    """Start the demo headless, render it in chromium and save a PNG at ``out``.

    ``twin``: start in twin mode, a ``cocarry demo --twin`` value (``other``, a controller,
    an object or a deformability); None: one world.
    """
    from playwright.sync_api import sync_playwright

    from ..core.params import SessionParams
    from ..core.twin import TwinSpec
    from ..web.demo import start_demo

    params = SessionParams()
    spec = None if twin is None else TwinSpec.parse(None if twin == "other" else twin, params)
    demo = start_demo(host="127.0.0.1", port=free_port(), params=params, twin=spec)
    if spec is not None:  # further back: the leader and the ghost beside it both in view
        demo.server.initial_camera.position = (3.0, -4.4, 3.1)
        demo.server.initial_camera.look_at = (1.5, 0.8, 0.4)
    try:
        with sync_playwright() as p:
            browser = launch_chromium(p)
            try:
                page = browser.new_page(viewport={"width": width, "height": height})
                page.goto(demo.url, wait_until="load")
                wait_for_render(page, timeout_s=timeout_s)
                hide_notifications(page)
                # Sweep the hand sideways and back (sinusoid) and shoot mid-motion: the
                # partial object bends, alpha rises, the force arrow shows the human's pull.
                stop = threading.Event()
                sweeper = threading.Thread(
                    target=_sweep, args=(demo.session, stop), name="sweep", daemon=True
                )
                sweeper.start()
                time.sleep(settle_s)
                out.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(out))
                stop.set()
                sweeper.join()
            finally:
                browser.close()
    finally:
        demo.stop()
    return out


def main(argv: list[str] | None = None) -> int:
    """``python -m cocarry.app.tools.screenshot OUT.png``: see the module docstring."""
    parser = argparse.ArgumentParser(
        prog="python -m cocarry.app.tools.screenshot", description=__doc__
    )
    parser.add_argument("out", type=Path, nargs="?", default=Path("static/screenshot.png"))
    parser.add_argument("--width", type=int, default=1400)
    parser.add_argument("--height", type=int, default=850)
    parser.add_argument("--settle-s", type=float, default=4.0, help="sim time before the shot")
    parser.add_argument(
        "--twin", default=None, help="twin mode, as cocarry demo --twin (other, aci, rope, 0.5)"
    )
    args = parser.parse_args(argv)
    if chromium_path() is None:
        print(f"chromium not found at {CHROMIUM}: apt-get install chromium", file=sys.stderr)
        return 2
    try:
        path = take_screenshot(args.out, args.width, args.height, args.settle_s, twin=args.twin)
    except ValueError as error:  # a bad --twin: the message lists the choices
        print(f"screenshot: {error}", file=sys.stderr)
        return 2
    print(f"saved {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
