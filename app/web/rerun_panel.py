"""The demo's rerun controls: live viewer mode, the served viewer's link, a Record toggle.

:func:`attach_telemetry` starts a :class:`~telemetry.stream.Telemetry` for a running demo (its own
thread, never inside the control step) and adds a "Rerun" folder to the viser panel. The panel
has no free-text input: recordings get generated names under the recordings directory, and
``connect`` (which needs a URL) is a command-line choice only.
"""

from __future__ import annotations

import contextlib
import logging
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import viser

from ..telemetry.params import TelemetryError, TelemetryParams
from ..telemetry.stream import Telemetry
from .ordered import CommandLane, ordered_callback
from .reveal import Elements, Reveals

__all__ = ["RerunPanel", "attach_telemetry"]

H = TypeVar("H")

_LOG = logging.getLogger(__name__)
_PANEL_MODES = ("off", "spawn", "serve")


class RerunPanel:
    """GUI handles of the rerun folder, bound to one :class:`Telemetry`.

    With ``elements`` (the demo panel's registry) every handle is declared
    :attr:`~cocarry.app.web.reveal.Reveals.CONTROL_STATE`: rerun's viewer and recordings show
    alpha, the velocities and the controller's name.
    """

    def __init__(
        self, server: viser.ViserServer, telemetry: Telemetry, elements: Elements | None = None
    ) -> None:
        self.server = server
        self.telemetry = telemetry
        self._failure = ""
        """Why the last recording stopped on its own (disk full, ...), until the next start."""
        self._on_error_before = telemetry.on_error
        telemetry.on_error = self._on_telemetry_error
        gui = server.gui
        declared = Elements() if elements is None else elements

        def add(name: str, handle: H) -> H:
            return declared.add(f"rerun/{name}", handle, reveals=Reveals.CONTROL_STATE)

        with add("folder", gui.add_folder("Rerun telemetry", expand_by_default=False)):
            mode = telemetry.live_mode if telemetry.live_mode in _PANEL_MODES else "off"
            self.live = add(
                "live", gui.add_dropdown("Live viewer", options=_PANEL_MODES, initial_value=mode)
            )
            self.link = add("link", gui.add_markdown(self._link_text()))
            self.record = add(
                "record", gui.add_checkbox("Record .rrd", initial_value=telemetry.recording)
            )
            self.status = add("status", gui.add_markdown(self._status_text()))
        # Starting a viewer or a file may block: in the server's lane, in the clients' order,
        # with the value each message set.
        lane = CommandLane.of(server)
        self.live.on_update(
            ordered_callback(lambda _e: lane.hand_off(partial(self._on_live, str(self.live.value))))
        )
        self.record.on_update(
            ordered_callback(
                lambda _e: lane.hand_off(partial(self._on_record, bool(self.record.value)))
            )
        )

    def _link_text(self) -> str:
        url = self.telemetry.viewer_url
        if url:
            return f"Live plots: [open rerun's web viewer]({url})"
        return "Live plots: off (choose *serve* for a web viewer link)"

    def _status_text(self, error: str = "") -> str:
        path = self.telemetry.recording_path
        text = f"Recording to `{path}`" if path is not None else "Not recording"
        error = error or self._failure
        return f"{text}\n\n**{error}**" if error else text

    def _notify(self, title: str, body: str) -> None:
        for client in self.server.get_clients().values():
            with contextlib.suppress(Exception):
                client.add_notification(title, body, auto_close_seconds=6.0)

    def _on_telemetry_error(self, text: str) -> None:
        """An output failed after it started (telemetry's thread): a notification, the status
        line, and the Record toggle off when the recording stopped."""
        if self._on_error_before is not None:
            self._on_error_before(text)
        if self.record.value and not self.telemetry.recording:  # it stopped on its own
            self._failure = text
            self.record.value = False
        self._notify("Rerun telemetry", text)
        self.status.content = self._status_text()

    def _on_live(self, mode: str) -> None:
        try:
            self.telemetry.set_live(mode)
        except (TelemetryError, ValueError) as error:
            self._notify("Rerun", str(error))
            self.live.value = "off"
        self.link.content = self._link_text()

    def _on_record(self, on: bool) -> None:
        error = ""
        if on:
            try:
                self.telemetry.start_recording()
                self._failure = ""
            except TelemetryError as exc:
                error = str(exc)
                self._notify("Recording failed", error)
                self.record.value = False
        else:
            path = self.telemetry.stop_recording()
            if path is not None:
                self._notify("Recording saved", f"{path} (open it with: rerun {path})")
        self.status.content = self._status_text(error)


def attach_telemetry(
    demo: Any, params: TelemetryParams | None = None, record: str | Path | None = None
) -> RerunPanel:
    """Start telemetry for ``demo`` and add its panel folder.

    Args:
        demo: The :class:`~cocarry.app.web.demo.RunningDemo` (its UI's elements declare the
            folder).
        params: Telemetry parameters (live mode, recordings directory, rates).
        record: Start recording at once: a ``.rrd`` path (CLI ``--record``), or None.

    Raises:
        TelemetryError: The live output or the recording could not be started.
    """
    telemetry = Telemetry(demo.session, params)
    try:
        if record is not None:
            telemetry.start_recording(path=record)
        telemetry.start()
        panel = RerunPanel(demo.server, telemetry, getattr(demo.ui, "elements", None))
        twin_panel = getattr(demo.ui, "twin_panel", None)
        if twin_panel is not None:  # twin mode: the twin streams and records under /twin
            twin_panel.on_twin_change(telemetry.set_twin)
    except BaseException:
        telemetry.close()
        raise
    if telemetry.viewer_url:
        _LOG.info("rerun web viewer: %s", telemetry.viewer_url)
    return panel
