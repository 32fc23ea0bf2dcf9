"""The demo's rerun folder: the Record toggle writes a loadable .rrd under the recordings
directory (generated name), live mode switches, and a bad recordings directory is a message."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from cocarry.app.telemetry.params import TelemetryError, TelemetryParams
from cocarry.app.tools.wsclient import wait_until
from cocarry.app.web.demo import RunningDemo
from cocarry.app.web.rerun_panel import attach_telemetry


def _entities(path: Path) -> set[str]:
    recording = RrdReader(str(path)).stream().collect()
    return {str(chunk.entity_path) for chunk in recording.stream().to_chunks()}


def test_record_toggle_writes_a_loadable_file(demo: RunningDemo, tmp_path: Path) -> None:
    panel = attach_telemetry(demo, TelemetryParams(live="off", recordings_dir=str(tmp_path)))
    try:
        assert panel.live.value == "off" and "off" in panel.link.content
        panel.record.value = True  # as a browser click does: fires on_update
        wait_until(lambda: panel.telemetry.recording_path is not None, 10, "the recording")
        path = panel.telemetry.recording_path
        assert path is not None and path.parent == tmp_path and path.suffix == ".rrd"
        assert "rigid" in path.name and "aci" in path.name
        step0 = demo.session.latest().step
        wait_until(  # 1 s of simulated time recorded
            lambda: demo.session.latest().step >= step0 + 500, 30, "the control loop to run"
        )
        panel.record.value = False
        wait_until(lambda: not panel.telemetry.recording, 10, "the recording to stop")
        entities = _entities(path)
        assert any(e.endswith("alpha") for e in entities), sorted(entities)
        assert "Not recording" in panel.status.content
    finally:
        panel.telemetry.close()


def test_unwritable_recordings_directory_is_a_message(demo: RunningDemo, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    panel = attach_telemetry(demo, TelemetryParams(live="off", recordings_dir=str(blocker)))
    try:
        with pytest.raises(TelemetryError, match="cannot create"):
            panel.telemetry.start_recording()
        panel.record.value = True
        wait_until(lambda: "cannot create" in panel.status.content, 10, "the message")
        assert not panel.telemetry.recording
        step = demo.session.latest().step
        wait_until(  # the simulation keeps running
            lambda: demo.session.latest().step > step + 50, 30, "the control loop to go on"
        )
        assert np.all(np.isfinite(demo.session.latest().qpos))
    finally:
        panel.telemetry.close()
