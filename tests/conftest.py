"""Shared test fixtures and helpers.

- ``fast_params``: session parameters with a short settle and tare (the closed loop is the same).
- ``make_rig`` / ``rig``: Session + real ViserServer + DemoUI that the test steps and renders
  itself, in simulated time (:class:`Rig`).
- ``make_demo`` / ``demo``: the product's full stack (cocarry.app.web.demo.start_demo:
  real-time runner, render thread) on a port the OS picks.
- ``ws_connect``: raw websocket clients of a viser server (:mod:`cocarry.app.tools.wsclient`),
  registered and holding the initial state; closed at teardown.
- ``chromium``: the system's ``/usr/bin/chromium`` for playwright; without it the test skips,
  unless ``COCARRY_REQUIRE_BROWSER=1``, which makes that a failure.

Whatever runs in another thread (viser's callbacks, the runner) is awaited on its condition
with :func:`cocarry.app.tools.wsclient.wait_until`, never with a fixed sleep.
"""

from __future__ import annotations

import dataclasses
import io
import os
import signal
from collections.abc import Callable, Iterator
from typing import Any

import mujoco
import numpy as np
import pytest
import viser

from cocarry.app.core.params import SessionParams
from cocarry.app.core.session import Session
from cocarry.app.core.snapshot import Snapshot
from cocarry.app.tools.wsclient import ViserClient, connect, wait_until
from cocarry.app.web.demo import RunningDemo, start_demo
from cocarry.app.web.panel import DemoUI


def pytest_configure(config: pytest.Config) -> None:
    """Ctrl-C as Python's own handler: a runner started in the background inherits SIGINT
    ignored, and so would every demo or recorder the tests start and then stop with SIGINT."""
    del config
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


FastParams = Callable[..., SessionParams]
"""Type of the ``fast_params`` fixture: ``fast_params(**overrides) -> SessionParams``."""

FAST_SETTLE_S = 1.0
"""Settling before the start tare in tests that do not measure forces [s] (product: 5 s)."""

FAST_TARE_AVERAGE_S = 0.2
"""Averaged start tare in those tests [s] (product: 0.5 s)."""


# ------------------------------------------------------------------------ helpers
def drive_paper_path(
    session: Session,
    seconds: float,
    t0_s: float = 0.0,
    on_step: Callable[[], None] | None = None,
    step: Callable[[], None] | None = None,
) -> None:
    """The paper's path (down-up first) from ``t0_s`` [s] as ``session``'s hand target, sent
    every 10 steps, for ``seconds`` [s]; ``step`` steps (default ``session.step``: a twin pair
    passes its own), ``on_step`` runs after each (e.g. ``telemetry.on_step``)."""
    from cocarry.app.core import commands as cmd
    from cocarry.app.paper.timing import paper_path_target

    p0 = session.world.human_target_home
    dt = session.control_dt_s
    advance = session.step if step is None else step
    for k in range(round(seconds / dt)):
        if k % 10 == 0:
            session.submit(cmd.SetHandTarget.of(paper_path_target(p0, t0_s + k * dt)))
        advance()
        if on_step is not None:
            on_step()


def red_arrow_column(png: bytes) -> int | None:
    """Column of the gizmo's red (x) arrow on a canvas screenshot's centre row, right of the
    centre (None: not found); the browser tests find the arrow there to drag it."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    h, w, _ = img.shape
    cy, cx = h // 2, w // 2
    r, g = img[..., 0], img[..., 1]
    red = (r > 170) & (g < 100) & (r - g > 100)
    band = red[cy - 8 : cy + 9, cx + 5 : cx + w // 3]
    cols = np.nonzero(band.any(axis=0))[0]
    if cols.size < 10:
        return None
    return int(np.median(cols)) + cx + 5


def new_notices(session: Session, count_before: int) -> list[str]:
    """Messages added since ``notice_count`` was ``count_before`` (all kept ones if more)."""
    snap = session.latest()
    fresh = snap.notice_count - count_before
    return list(snap.notices[-fresh:]) if fresh > 0 else []


def assert_still_steps(session: Session, seconds: float = 0.1) -> Snapshot:
    """The session advances ``seconds`` of simulated time with a finite state."""
    before = session.latest()
    session.run(seconds)
    after = session.latest()
    assert after.step == before.step + round(seconds / session.control_dt_s)
    assert after.t_s > before.t_s or after.resets > before.resets
    for name in ("qpos", "f_h", "p_world_ee", "p_world_hand", "p_world_target", "qdot_cmd"):
        assert np.all(np.isfinite(getattr(after, name))), name
    return after


def grip_gap_m(session: Session) -> float:
    """Distance between the object's human end and the hand's grip [m] (0: grasped)."""
    m, d = session.model, session.data
    end = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "obj_end_human")
    grip = session.world.human.grip_site
    return float(np.linalg.norm(d.site_xpos[end] - d.site_xpos[grip]))


# ------------------------------------------------------------------------ sessions
@pytest.fixture(scope="session")
def fast_params() -> FastParams:
    """``fast_params(**overrides)``: :class:`SessionParams` with the short settle and tare."""

    def make(**overrides: Any) -> SessionParams:
        fields: dict[str, Any] = {
            "settle_s": FAST_SETTLE_S,
            "tare_average_s": FAST_TARE_AVERAGE_S,
            **overrides,
        }
        return SessionParams(**fields)

    return make


# ------------------------------------------------------------------------ websocket clients
@pytest.fixture
def ws_connect() -> Iterator[Callable[..., ViserClient]]:
    """``ws_connect(server, keep=None)``: a raw client, registered by viser, with the initial
    state received (:func:`cocarry.app.tools.wsclient.connect`); all closed at teardown."""
    clients: list[ViserClient] = []

    def make(server: viser.ViserServer, keep: int | None = None) -> ViserClient:
        client = connect(server, keep=keep)
        clients.append(client)
        return client

    yield make
    for client in clients:
        client.close()


# ------------------------------------------------------------------------ the rig
@dataclasses.dataclass
class Rig:
    """Session + real ViserServer + DemoUI; the test steps and renders (simulated time)."""

    session: Session
    server: viser.ViserServer
    ui: DemoUI
    speeds: list[float]
    """Speed factors chosen in the panel (its selector shows only if built ``with_speed``)."""
    clients: list[ViserClient] = dataclasses.field(default_factory=list)

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def client(self, keep: int | None = None) -> ViserClient:
        """A raw websocket client, registered by viser, with the initial state received;
        closed with the rig."""
        client = connect(self.server, keep=keep)
        self.clients.append(client)
        return client

    def run(self, seconds: float) -> None:
        """Step ``seconds`` of simulated time, rendering every 1/30 s."""
        n = round(seconds / self.session.control_dt_s)
        every = max(1, round(1 / 30 / self.session.control_dt_s))
        for k in range(n):
            self.session.step()
            if k % every == 0:
                self.ui.render_once()
        self.ui.render_once()

    def step_until(self, pred: Callable[[], object], what: str) -> None:
        """Step (and render) until ``pred()``. viser sets a handle's value first and runs its
        callbacks after, in its own thread: the UI's command may reach the session later."""

        def stepped() -> bool:
            self.run(0.002)
            return bool(pred())

        wait_until(stepped, what=what)

    def gizmo_at(self, p: Any) -> bool:
        """Whether the gizmo sits exactly at ``p`` [m] (NaN equal to NaN): a drag arrived."""
        return bool(
            np.array_equal(np.asarray(self.ui.gizmo.position), np.asarray(p), equal_nan=True)
        )

    def close(self) -> None:
        for client in self.clients:
            client.close()
        self.ui.close()
        self.server.stop()


@pytest.fixture
def make_rig() -> Iterator[Callable[..., Rig]]:
    """``make_rig(params, with_speed=False)``: a :class:`Rig` on a port the OS picks; closed
    at teardown. ``with_speed``: the panel shows its speed selector, choices go to
    ``rig.speeds``."""
    rigs: list[Rig] = []

    def make(params: SessionParams, with_speed: bool = False) -> Rig:
        session = Session(params)
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        speeds: list[float] = []
        try:
            ui = DemoUI(server, session, set_speed=speeds.append if with_speed else None)
        except BaseException:
            server.stop()
            raise
        rigs.append(Rig(session, server, ui, speeds))
        return rigs[-1]

    yield make
    for rig in rigs:
        rig.close()


@pytest.fixture
def rig(make_rig: Callable[..., Rig], fast_params: FastParams) -> Rig:
    """A partial/ACI :class:`Rig` with the fast settle."""
    return make_rig(fast_params())


# ------------------------------------------------------------------------ the running demo
@pytest.fixture
def make_demo() -> Iterator[Callable[..., RunningDemo]]:
    """``make_demo(**start_demo_kwargs)``: a started demo (port 0 unless given: the OS picks a
    free one); stopped at teardown."""
    demos: list[RunningDemo] = []

    def make(**kwargs: Any) -> RunningDemo:
        kwargs.setdefault("port", 0)
        demos.append(start_demo(**kwargs))
        return demos[-1]

    yield make
    for demo in demos:
        demo.stop()


@pytest.fixture
def demo(make_demo: Callable[..., RunningDemo], fast_params: FastParams) -> RunningDemo:
    """A running rigid/ACI demo on loopback with the fast settle."""
    return make_demo(host="127.0.0.1", params=fast_params(object="rigid"))


# ------------------------------------------------------------------------ the browser
@pytest.fixture(scope="session")
def chromium() -> str:
    """Path of the system's chromium, with playwright importable. Never ``playwright install``.

    Skips without them; fails instead when ``COCARRY_REQUIRE_BROWSER=1`` (CI sets it)."""
    from cocarry.app.tools.screenshot import chromium_path

    required = os.environ.get("COCARRY_REQUIRE_BROWSER", "") == "1"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        if required:
            pytest.fail("COCARRY_REQUIRE_BROWSER=1 but playwright is not installed")
        pytest.skip("playwright is not installed")
    path = chromium_path()
    if path is None:
        if required:
            pytest.fail("COCARRY_REQUIRE_BROWSER=1 but /usr/bin/chromium is missing")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    return path
