"""Every client -> session command reaches the session in the order the client sent it.

Two quick GUI messages from one raw websocket client, with the first one's work delayed by
0.3 s (a delay in whatever thread runs it: viser's thread pool for a plain ``def`` callback,
where the second overtakes the first; the event loop or the server's lane here, where it waits
its turn). The session, the study and the rerun panel see them in the order sent.
"""

from __future__ import annotations

import asyncio
import inspect
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import viser
from conftest import Rig, new_notices

from cocarry.app.core import commands as cmd
from cocarry.app.study.mode import StudyMode
from cocarry.app.study.panel import StudyPanel
from cocarry.app.study.protocol import StudyModeParams
from cocarry.app.tools.wsclient import wait_until
from cocarry.app.web.ordered import CommandLane, ordered_callback
from cocarry.app.web.rerun_panel import RerunPanel

DELAY_S = 0.3
"""How long the first command's work is held up [s]."""


def _spy_submit(rig: Rig, kind: type[cmd.Command]) -> list[cmd.Command]:
    """Commands of ``kind`` in the order they reached the session; the first is delayed."""
    seen: list[cmd.Command] = []
    lock = threading.Lock()
    submit = rig.session.submit

    def spy(command: cmd.Command) -> None:
        if isinstance(command, kind):
            with lock:
                first = not getattr(spy, "delayed", False)
                spy.delayed = True  # type: ignore[attr-defined]
            if first:
                time.sleep(DELAY_S)
            with lock:
                seen.append(command)
        submit(command)

    rig.session.submit = spy  # type: ignore[method-assign]
    return seen


def _registered_callbacks(server: viser.ViserServer) -> list[tuple[str, Any]]:
    return [
        (str(getattr(handle, "label", handle)), cb)
        for handle in server.gui._gui_input_handle_from_uuid.values()
        for cb in handle._impl.update_cb
    ]


@pytest.mark.parametrize(
    ("widget", "values"),
    [("mass_slider", (8.0, 9.0)), ("controller_dropdown", ("admittance", "aci"))],
)
def test_two_quick_changes_reach_the_session_in_the_order_sent(
    rig: Rig, widget: str, values: tuple[Any, Any]
) -> None:
    client = rig.client()
    handle = getattr(rig.ui, widget)
    kind = cmd.SetAdmittance if widget == "mass_slider" else cmd.SetController
    seen = _spy_submit(rig, kind)
    n0 = rig.session.latest().notice_count
    try:
        client.set_gui(handle, values[0])
        client.set_gui(handle, values[1])  # back to back: no wait for the first's callback
        wait_until(lambda: len(seen) == 2, 10.0, "both commands to reach the session")
        rig.run(0.6)  # past the 0.5 s coalescing window of a parameter's notices
    finally:
        del rig.session.submit
    notices = new_notices(rig.session, n0)
    if widget == "mass_slider":
        assert [c.mass_kg for c in seen] == [8.0, 9.0]  # type: ignore[attr-defined]
        assert np.allclose(rig.session.controller.params.admittance.mass_kg, 9.0)
        assert [n for n in notices if "admittance: M" in n][-1].endswith("9 kg"), notices
    else:
        assert [c.name for c in seen] == ["admittance", "aci"]  # type: ignore[attr-defined]
        assert rig.session.latest().controller == "aci"
        assert [n for n in notices if n.startswith("controller:")] == [
            "controller: admittance",
            "controller: aci",
        ]
    assert str(handle.value) == str(values[1])


def test_a_slowed_thread_pool_does_not_reorder_commands(rig: Rig) -> None:
    """viser's thread pool, slowed so that the first job it gets runs last, is not on the path
    of any panel command."""
    client = rig.client()
    pool = rig.server.gui._thread_executor
    real_submit = pool.submit
    jobs = 0

    def slow_submit(fn: Any, *args: Any, **kwargs: Any) -> Any:
        nonlocal jobs
        jobs += 1
        delay = DELAY_S if jobs == 1 else 0.0

        def late() -> Any:
            time.sleep(delay)
            return fn(*args, **kwargs)

        return real_submit(late)

    pool.submit = slow_submit  # type: ignore[method-assign]
    seen = _spy_submit(rig, cmd.SetController)
    try:
        for value in ("admittance", "aci", "admittance"):
            client.set_gui(rig.ui.controller_dropdown, value)
        wait_until(lambda: len(seen) == 3, 10.0, "the three commands")
    finally:
        del pool.submit
        del rig.session.submit
    assert [c.name for c in seen] == ["admittance", "aci", "admittance"]  # type: ignore[attr-defined]


def test_every_panel_callback_runs_on_the_event_loop(rig: Rig, tmp_path: Path) -> None:
    """viser awaits a callback on its event loop (message order) only when
    :func:`inspect.iscoroutinefunction` accepts it: every callback of the demo's panel, the
    study panel and the rerun panel must pass."""
    study = StudyMode(rig.session, tmp_path, StudyModeParams(reps=1, scale=0.3, record_rrd=False))
    panel = StudyPanel(rig.server, rig.ui, study, owns_study=True)
    RerunPanel(rig.server, _FakeTelemetry(), rig.ui.elements)  # type: ignore[arg-type]
    try:
        callbacks = _registered_callbacks(rig.server)
        assert len(callbacks) >= 20
        plain = [label for label, cb in callbacks if not inspect.iscoroutinefunction(cb)]
        assert plain == []
        assert inspect.iscoroutinefunction(rig.ui._on_gizmo_event)
        labels = {label for label, _cb in callbacks}
        assert {"M [kg]", "Controller", "Start / resume", "Submit", "Record .rrd"} <= labels
    finally:
        panel.close()


def test_a_server_side_assignment_runs_the_callback_right_there(rig: Rig) -> None:
    """A server-side ``handle.value = ...`` runs the callback in the assigning thread (a user's
    choice set by code); the render thread's own sync of the panel sends no command."""
    sent: list[cmd.Command] = []
    submit = rig.session.submit
    rig.session.submit = lambda c: (sent.append(c), submit(c))[-1]  # type: ignore[method-assign]
    try:
        rig.ui.mass_slider.value = 12.0
        assert [type(c) for c in sent] == [cmd.SetAdmittance]  # already, no wait
        submit(cmd.SetController("admittance"))  # not from the panel
        rig.run(0.01)
        assert rig.ui.controller_dropdown.value == "admittance"  # the render thread showed it
        assert [type(c) for c in sent] == [cmd.SetAdmittance]
    finally:
        del rig.session.submit


def test_two_quick_study_clicks_run_in_order_with_the_values_sent_before_each(
    rig: Rig, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """ID, Start / resume, a new ID typed right after, Start (the rules) back to back, the
    first click's work delayed: the study begins with the ID sent before the click, then
    accepts the rules (in a thread pool, the rules click is refused before the study began)."""
    study = StudyMode(rig.session, tmp_path, StudyModeParams(reps=1, scale=0.3, record_rrd=False))
    panel = StudyPanel(rig.server, rig.ui, study, owns_study=True)
    begin = study.begin

    def slow_begin(participant_id: str) -> None:
        time.sleep(DELAY_S)
        begin(participant_id)

    monkeypatch.setattr(study, "begin", slow_begin)
    client = rig.client()
    try:
        client.set_gui(panel.id_text, "P07")
        client.set_gui(panel.begin_button, True)
        client.set_gui(panel.id_text, "Alice Smith")  # typed after the click: not its ID
        client.set_gui(panel.rules_button, True)
        wait_until(lambda: study.state == "arming", 10.0, "the study to arm after the rules")
        assert study.participant == "P07"
        assert panel._error_text == ""
    finally:
        panel.close()


def test_the_record_toggle_follows_the_clicks_in_order(rig: Rig) -> None:
    """On, off, on from one client, the first (slow) start delayed: start, stop, start."""
    telemetry = _FakeTelemetry(first_start_s=DELAY_S)
    panel = RerunPanel(rig.server, telemetry)  # type: ignore[arg-type]
    client = rig.client()
    for on in (True, False, True):
        client.set_gui(panel.record, on)
    wait_until(lambda: len(telemetry.calls) == 3, 10.0, "the three toggles")
    assert telemetry.calls == ["start", "stop", "start"]
    assert CommandLane.of(rig.server).wait_idle(5.0)
    assert "Recording to" in panel.status.content


def test_the_lane_keeps_slow_work_off_the_event_loop_and_the_order() -> None:
    """On an event loop a slow job goes to the lane's worker and a quick one given after it
    waits behind it; in another thread, with nothing pending, both run right there."""
    lane = CommandLane("test-lane")
    ran: list[tuple[str, str]] = []

    def job(name: str, delay_s: float = 0.0) -> Callable[[], None]:
        def work() -> None:
            time.sleep(delay_s)
            ran.append((name, threading.current_thread().name))

        return work

    async def on_loop() -> None:
        lane.hand_off(job("slow", DELAY_S))
        lane.run(job("quick"))
        assert ran == [] and lane.pending  # nothing ran on the loop

    asyncio.run(on_loop())
    assert lane.wait_idle(5.0)
    assert ran == [("slow", "test-lane"), ("quick", "test-lane")]
    ran.clear()
    lane.hand_off(job("slow"))
    lane.run(job("quick"))
    here = threading.current_thread().name
    assert ran == [("slow", here), ("quick", here)] and not lane.pending


def test_a_failing_callback_or_job_is_logged_and_the_next_one_runs(
    caplog: pytest.LogCaptureFixture,
) -> None:
    lane = CommandLane("test-lane")
    done: list[int] = []

    def boom(_event: Any) -> None:
        raise RuntimeError("bad value")

    assert ordered_callback(boom)(None) is not None  # an awaitable, no exception
    lane.hand_off(lambda: 1 / 0)  # type: ignore[arg-type, return-value]
    lane.hand_off(lambda: done.append(1))
    lane.run(lambda: done.append(2))
    assert lane.wait_idle(5.0)
    assert done == [1, 2]
    assert "bad value" in caplog.text and "ZeroDivisionError" in caplog.text


class _FakeTelemetry:
    """What :class:`RerunPanel` uses of a telemetry, recording its calls; the first start may
    be slow (as opening a file on a busy disk)."""

    def __init__(self, first_start_s: float = 0.0) -> None:
        self.live_mode = "off"
        self.viewer_url: str | None = None
        self.recording = False
        self.recording_path: Path | None = None
        self.on_error: Any = None
        self.calls: list[str] = []
        self._first_start_s = first_start_s

    def set_live(self, mode: str) -> None:
        self.calls.append(f"live {mode}")

    def start_recording(self) -> None:
        if "start" not in self.calls:
            time.sleep(self._first_start_s)
        self.calls.append("start")
        self.recording, self.recording_path = True, Path("/tmp/x.rrd")

    def stop_recording(self) -> Path | None:
        self.calls.append("stop")
        path, self.recording, self.recording_path = self.recording_path, False, None
        return path
