"""The demo's rerun folder: the Record toggle writes a loadable .rrd under the recordings
directory (generated name), live mode switches, and a bad recordings directory is a message."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from cocarry.app.core.session import SessionParams
from cocarry.app.telemetry.stream import TelemetryError, TelemetryParams
from cocarry.app.web.demo import start_demo
from cocarry.app.web.rerun_panel import attach_telemetry


@pytest.fixture
def demo():
    d = start_demo(port=0, params=SessionParams(object="rigid", settle_s=1.0))
    try:
        yield d
    finally:
        d.stop()


def _entities(path: Path) -> set[str]:
    recording = RrdReader(str(path)).stream().collect()
    return {str(chunk.entity_path) for chunk in recording.stream().to_chunks()}


def test_record_toggle_writes_a_loadable_file(demo, tmp_path: Path) -> None:
    panel = attach_telemetry(demo, TelemetryParams(live="off", recordings_dir=str(tmp_path)))
    try:
        assert panel.live.value == "off" and "off" in panel.link.content
        panel.record.value = True  # as a browser click does: fires on_update
        deadline = time.monotonic() + 10
        while panel.telemetry.recording_path is None and time.monotonic() < deadline:
            time.sleep(0.05)
        path = panel.telemetry.recording_path
        assert path is not None and path.parent == tmp_path and path.suffix == ".rrd"
        assert "rigid" in path.name and "aci" in path.name
        step0 = demo.session.latest().step
        deadline = time.monotonic() + 30
        while demo.session.latest().step < step0 + 500 and time.monotonic() < deadline:
            time.sleep(0.05)  # the control loop runs meanwhile: 1 s of simulated time
        assert demo.session.latest().step >= step0 + 500, "the control loop did not run"
        panel.record.value = False
        deadline = time.monotonic() + 10
        while panel.telemetry.recording and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not panel.telemetry.recording
        entities = _entities(path)
        assert any(e.endswith("alpha") for e in entities), sorted(entities)
        assert "Not recording" in panel.status.content
    finally:
        panel.telemetry.close()


def test_unwritable_recordings_directory_is_a_message(demo, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    panel = attach_telemetry(demo, TelemetryParams(live="off", recordings_dir=str(blocker)))
    try:
        with pytest.raises(TelemetryError, match="cannot create"):
            panel.telemetry.start_recording()
        panel.record.value = True
        deadline = time.monotonic() + 10
        while "cannot create" not in panel.status.content and time.monotonic() < deadline:
            time.sleep(0.05)
        assert "cannot create" in panel.status.content
        assert not panel.telemetry.recording
        step = demo.session.latest().step
        deadline = time.monotonic() + 30
        while demo.session.latest().step <= step + 50 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert demo.session.latest().step > step + 50  # the simulation keeps running
        assert np.all(np.isfinite(demo.session.latest().qpos))
    finally:
        panel.telemetry.close()
