"""``cocarry demo``: the session, its real-time runner, a viser server and the UI, together.

:func:`start_demo` builds and starts everything and returns a :class:`RunningDemo` (tests, the
tools and the study use it); :func:`run_demo` does the same, prints the URL and blocks until
Ctrl-C. The server binds 127.0.0.1 unless told otherwise. Bound to any other interface, it
prints a warning (here only: the CLI and the study demo come through :func:`start_demo`), and
the page and its websocket require an access token (:mod:`.access`, ``docs/exposing.md``): a
random one per run unless one is given, carried by :attr:`RunningDemo.url`. A token given on
loopback is required there too.

The runner always steps a :class:`~cocarry.app.core.twin.TwinPair` around the session (no twin
attached: one world), so twin mode can be switched on at start (``twin``) or from the panel.
"""

from __future__ import annotations

import dataclasses
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import viser

from ..core import commands as cmd
from ..core.memory import limit_malloc_arenas, pin_mmap_threshold
from ..core.net import LOOPBACK_HOSTS
from ..core.params import SessionParams
from ..core.runner import SessionRunner
from ..core.session import Session
from ..core.twin import TwinPair, TwinSpec
from .access import TOKEN_PARAM, AccessGate, guarded_viser_server, new_token, validate_token
from .panel import DemoUI

if TYPE_CHECKING:
    from ..telemetry.params import TelemetryParams

__all__ = ["RunningDemo", "access_token", "demo_url", "run_demo", "start_demo"]


def demo_url(host: str, port: int, token: str | None = None) -> str:
    """The URL to open for a server bound to ``host``:``port`` (with ``?token=`` if it needs
    one)."""
    shown = "127.0.0.1" if host in ("0.0.0.0", "::", "") else host
    if ":" in shown:
        shown = f"[{shown}]"
    url = f"http://{shown}:{port}"
    return url if token is None else f"{url}/?{TOKEN_PARAM}={token}"


def access_token(host: str, token: str | None) -> str | None:
    """The token a server on ``host`` requires: ``token`` if given (validated), else a new
    random one off loopback, else None (loopback needs none).

    Raises:
        ValueError: ``token`` breaks :func:`~.access.validate_token`'s rule.
    """
    if token is not None:
        return validate_token(token)
    return None if host in LOOPBACK_HOSTS else new_token()


@dataclasses.dataclass
class RunningDemo:
    """A running demo: stop it with :meth:`stop` (frees the port)."""

    session: Session
    """The leader: the session the gizmo and the demo's own controls drive."""
    runner: SessionRunner
    server: viser.ViserServer
    ui: DemoUI
    pair: TwinPair
    """What the runner steps: the leader and, in twin mode, the twin (``pair.twin``)."""
    token: str | None = None
    """The access token the page and websocket require; None: none (loopback)."""

    @property
    def port(self) -> int:
        """The TCP port the server listens on."""
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        """The URL to open (with the token, if one is required)."""
        return demo_url(str(self.server.get_host()), self.port, self.token)

    def stop(self) -> None:
        """Stop rendering, the control loop and the web server (idempotent)."""
        self.ui.close()
        self.runner.stop()
        self.server.stop()


def start_demo(
    host: str = "127.0.0.1",
    port: int = 8080,
    params: SessionParams | None = None,
    speed: float = 1.0,
    render_hz: float = 30.0,
    out: TextIO | None = None,
    token: str | None = None,
    twin: TwinSpec | None = None,
) -> RunningDemo:
    """Build the session, runner, server and UI, and start the loops.

    Args:
        host: Interface to bind; 127.0.0.1 keeps the demo on this machine.
        port: TCP port; 0 picks a free one.
        params: Session parameters (object, controller, ...); defaults if None.
        speed: Initial simulation speed (simulated s per wall s), e.g. 0.25, 0.5, 1 or 2.
        render_hz: Render rate of the 3D view [Hz].
        out: Where the non-loopback warning goes (``sys.stderr`` if None).
        token: Access token the page and websocket require (:func:`access_token`); None: a
            random one off loopback, none on loopback.
        twin: Start in twin mode: a second world differing in this (built and attached
            before the runner starts); None: one world (the panel can add a twin).

    Returns:
        The :class:`RunningDemo` (its ``url`` carries the token).

    Raises:
        ValueError: ``token`` is not a valid access token.
    """
    token = access_token(host, token)
    if host not in LOOPBACK_HOSTS:
        print(
            f"WARNING: binding {host!r}: anyone who can reach "
            f"{f'port {port}' if port else 'its port'} on this machine's "
            "network and has the demo's URL can drive the simulation; the page and its "
            "websocket require the access token in that URL. Use --host 127.0.0.1 to keep "
            "it local.",
            file=sys.stderr if out is None else out,
            flush=True,
        )
    pin_mmap_threshold()  # a demo runs for hours and rebuilds worlds: docs/session.md
    limit_malloc_arenas()  # before the server's threads start
    session = Session(params)
    pair = TwinPair(session)
    if twin is not None:
        pair.attach(twin.build(session.params), twin)
    runner = SessionRunner(pair, speed=speed)

    def set_speed(factor: float) -> None:
        """The panel's speed selector: the runner's speed, and a notice of the change."""
        old = runner.speed
        runner.set_speed(factor)
        if runner.speed != old:
            session.submit(cmd.NoteChange("simulation: speed", old, runner.speed, "\u00d7"))

    gate = None if token is None else AccessGate(token)
    server = guarded_viser_server(host, port, gate, verbose=False)
    try:
        ui = DemoUI(
            server,
            session,
            set_speed=set_speed,
            render_hz=render_hz,
            speed=speed,
            pair=pair,
            twin=twin,
        )
    except BaseException:
        server.stop()
        raise
    runner.start()
    ui.start()
    return RunningDemo(session=session, runner=runner, server=server, ui=ui, pair=pair, token=token)


def run_demo(
    host: str = "127.0.0.1",
    port: int = 8080,
    params: SessionParams | None = None,
    speed: float = 1.0,
    render_hz: float = 30.0,
    telemetry: TelemetryParams | None = None,
    record: str | Path | None = None,
    token: str | None = None,
    twin: TwinSpec | None = None,
) -> int:
    """Run the demo until Ctrl-C; prints the URL. Returns the exit status.

    Args:
        host: Interface to bind.
        port: TCP port.
        params: Session parameters.
        speed: Initial simulation speed.
        render_hz: Render rate [Hz].
        telemetry: Rerun telemetry (live mode, recordings directory); None: no rerun at all.
        record: Record the run to this ``.rrd`` file from the start.
        token: Access token (see :func:`start_demo`); the printed URL carries it.
        twin: Start in twin mode (see :func:`start_demo`).
    """
    demo = start_demo(
        host=host,
        port=port,
        params=params,
        speed=speed,
        render_hz=render_hz,
        token=token,
        twin=twin,
    )
    panel = None
    try:
        if telemetry is not None or record is not None:
            from ..telemetry.params import TelemetryError
            from ..telemetry.signals import install_signal_flush
            from .rerun_panel import attach_telemetry

            try:
                panel = attach_telemetry(demo, telemetry, record)
            except TelemetryError as error:
                print(f"cocarry demo: rerun telemetry is off: {error}", file=sys.stderr)
            else:
                install_signal_flush(panel.telemetry)
                if panel.telemetry.viewer_url:
                    print(f"cocarry demo: rerun web viewer at {panel.telemetry.viewer_url}")
                if panel.telemetry.recording_path is not None:
                    print(f"cocarry demo: recording to {panel.telemetry.recording_path}")
        print(f"cocarry demo: open {demo.url} in a browser (Ctrl-C to stop)", flush=True)
        stop = threading.Event()
        while not stop.wait(1.0):
            if not demo.runner.running:  # pragma: no cover - the runner never dies by design
                print("cocarry demo: the control loop stopped", file=sys.stderr)
                return 1
    except KeyboardInterrupt:
        print("\ncocarry demo: stopping", flush=True)
    finally:
        if panel is not None:
            demo.session.flush_notices()  # a drag's last value, still coalescing, in the file
            path = panel.telemetry.close()
            if path is not None:
                print(f"cocarry demo: recording saved: {path} (open it with: rerun {path})")
        demo.stop()
    return 0
