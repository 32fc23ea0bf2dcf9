"""Recording faults: a full disk (ENOSPC, for real: a tiny tmpfs or ``/dev/full``) or a removed
directory is reported within 2 s (the on_error callback and the panel, the log, the live
output's event log), what was written stays readable, the simulation keeps running, and the
process still exits within 5 s on Ctrl-C and SIGTERM afterwards."""

from __future__ import annotations

import logging
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import FastParams, assert_still_steps
from rerun.chunk import RrdReader
from rerun.recording_stream import RecordingStream

from cocarry.app.core.session import Session
from cocarry.app.core.steplog import COLUMN
from cocarry.app.telemetry import blueprint as bp
from cocarry.app.telemetry.stream import Telemetry, TelemetryError, TelemetryParams
from cocarry.app.tools.wsclient import ViserClient, wait_until
from cocarry.app.web.demo import RunningDemo
from cocarry.app.web.rerun_panel import attach_telemetry

REPO = Path(__file__).resolve().parents[1]
REPORT_S = 2.0
"""The issue's deadline from the fault to its report [s, wall]."""
EXIT_S = 5.0
"""The issue's deadline from Ctrl-C/SIGTERM to the process' exit [s, wall]."""


def _tiny_tmpfs(tmp_path: Path) -> Iterator[Path]:
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)],
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mnt / "full.rrd"
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


@pytest.fixture
def tiny_disk_file(tmp_path: Path) -> Iterator[Path]:
    """A ``.rrd`` path on a 256 kB tmpfs (needs mount rights): full after ~2 s of recording."""
    yield from _tiny_tmpfs(tmp_path)


@pytest.fixture(params=["tmpfs", "dev_full"])
def full_disk_file(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Path]:
    """A ``.rrd`` path on a disk that fills up: a 256 kB tmpfs or a link to ``/dev/full``
    (every write fails with ENOSPC, already the file's header)."""
    if request.param == "tmpfs":
        yield from _tiny_tmpfs(tmp_path)
        return
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    link = tmp_path / "full.rrd"
    link.symlink_to("/dev/full")
    yield link


def _record_on(session: Session, path: Path) -> tuple[Any, list[str], int]:
    """Record ``path`` for 3 s of simulation; returns the telemetry, the errors (including a
    refused start) and how many of them came before the telemetry was closed."""
    errors: list[str] = []
    # min_free_mb = 0: only the real write failure can stop it (the free-space check is
    # tested in tests/test_telemetry.py).
    tel = Telemetry(session, TelemetryParams(file_period_s=0.1, min_free_mb=0.0),
                    on_error=errors.append)  # fmt: skip
    try:
        assert tel.start_recording(path=path) == path
    except TelemetryError as error:  # refused at once: also an error, the session goes on
        errors.append(str(error))
    session.run(3.0, on_step=tel.on_step)
    before_close = len(errors)
    tel.close()
    return tel, errors, before_close


def test_a_full_disk_gives_an_error_and_the_simulation_keeps_running(
    full_disk_file: Path, fast_params: FastParams
) -> None:
    """ENOSPC for real (no mock): at the start (/dev/full) or once the tmpfs is full; the
    error names the file and says why; the simulation steps on."""
    s = Session(fast_params())
    _, errors, _ = _record_on(s, full_disk_file)
    assert_still_steps(s, 0.2)
    assert errors, "the failed recording was never reported"
    assert str(full_disk_file) in errors[0]
    if "No space left" not in errors[0]:
        assert "File-writer thread shut down" in errors[0]  # rerun's words for it


def _read(source: Path | bytes, tmp_path: Path) -> dict[str, list[Any]]:
    """An .rrd (a file, or the bytes of a memory sink) as record batches by entity."""
    if isinstance(source, bytes):
        path = tmp_path / "memory.rrd"
        path.write_bytes(source)
    else:
        path = source
    store = RrdReader(str(path)).stream().collect()
    out: dict[str, list[Any]] = {}
    for chunk in store.stream().to_chunks():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def _column(data: dict[str, list[Any]], entity: str, name: str) -> list[Any]:
    batches = [b for b in data.get(entity, []) if name in b.schema.names]
    return [v for b in batches for v in b.column(name).to_pylist()]


def _events(data: dict[str, list[Any]]) -> list[str]:
    return [t for texts in _column(data, bp.EVENTS, "TextLog:text") for t in texts]


def _live_to_memory(tel: Telemetry) -> Callable[[], bytes]:
    """Turn on a live output whose sink is a memory recording; returns a reader of its bytes."""
    sinks: list[Any] = []

    def connect(rec: RecordingStream, mode: str, url: str | None) -> None:
        del mode, url
        sinks.append(rec.memory_recording())

    tel._connect_live = connect  # type: ignore[method-assign]
    tel.set_live("connect")
    return lambda: sinks[0].storage.concat_as_bytes()


def _step_until(
    session: Session, tel: Telemetry, pred: Callable[[], object], wall_s: float
) -> None:
    """Step (telemetry headless) until ``pred()`` or ``wall_s`` [s] of wall time passed."""
    end = time.monotonic() + wall_s
    while not pred() and time.monotonic() < end:
        session.run(0.02, on_step=tel.on_step)


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # cut at the fault: no footer
def test_a_disk_filling_up_is_reported_while_recording(
    tiny_disk_file: Path, fast_params: FastParams, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """The 256 kB tmpfs fills up after a fraction of a second: the writer process reports the
    failed write at once, the recording stops (before close), the session steps on, and the
    file holds every row from the start up to the fault and loads."""
    s = Session(fast_params())
    reported: list[tuple[float, str]] = []
    tel = Telemetry(s, TelemetryParams(file_period_s=0.1, min_free_mb=0.0),
                    on_error=lambda text: reported.append((time.monotonic(), text)))  # fmt: skip
    live = _live_to_memory(tel)
    seq0 = s.log.count
    caplog.set_level(logging.WARNING, logger="cocarry.app.telemetry.stream")
    assert tel.start_recording(path=tiny_disk_file) == tiny_disk_file
    _step_until(s, tel, lambda: reported, 30.0)
    assert reported and not tel.recording, "the full disk was not reported while recording"
    assert tel.write_fault_at_s is not None
    latency_s = reported[0][0] - tel.write_fault_at_s
    print(f"full tmpfs: reported {latency_s * 1e3:.0f} ms after the failed write")
    assert 0.0 <= latency_s < REPORT_S
    text = reported[0][1]
    assert "No space left" in text and str(tiny_disk_file) in text
    assert any(text in r.getMessage() for r in caplog.records)  # the log
    assert_still_steps(s, 0.2)
    tel.flush()
    assert any(text in e for e in _events(_read(live(), tmp_path)))  # the live event log
    tel.close()
    assert [t for _, t in reported] == tel.errors == [text]
    data = _read(tiny_disk_file, tmp_path)  # loads: cut back to the last whole message
    steps = np.sort(np.array(_column(data, bp.ALPHA, bp.STEP_TIMELINE), dtype=np.int64))
    first = s.log.since(seq0)[0][:, COLUMN["step"]].astype(np.int64)
    assert len(steps) >= 10 and np.all(np.diff(steps) == 5), "rows before the fault lost"
    assert steps[0] == first[first % 5 == 0][0]
    assert any(e.startswith("recording started") for e in _events(data))


def test_a_removed_directory_is_reported_within_2_s(
    tmp_path: Path, fast_params: FastParams
) -> None:
    s = Session(fast_params())
    errors: list[str] = []
    tel = Telemetry(s, TelemetryParams(file_period_s=0.1), on_error=errors.append)
    folder = tmp_path / "recordings"
    tel.start_recording(path=folder / "gone.rrd")
    s.run(0.3, on_step=tel.on_step)
    assert tel.recording and not errors
    shutil.rmtree(folder)
    removed = time.monotonic()
    _step_until(s, tel, lambda: errors, 30.0)
    latency_s = time.monotonic() - removed
    print(f"removed directory: reported {latency_s * 1e3:.0f} ms after the removal")
    assert errors and not tel.recording
    assert latency_s < REPORT_S
    assert "removed" in errors[0] and str(folder / "gone.rrd") in errors[0]
    assert_still_steps(s, 0.2)
    tel.close()


def test_the_panel_shows_a_full_disk(
    demo: RunningDemo, tiny_disk_file: Path, ws_connect: Callable[..., ViserClient]
) -> None:
    """The real-time demo: the Record toggle on a full disk turns itself off, the panel's
    status says why, every client gets a notification, and the demo keeps running."""
    params = TelemetryParams(recordings_dir=str(tiny_disk_file.parent), min_free_mb=0.0,
                             file_period_s=0.1)  # fmt: skip
    panel = attach_telemetry(demo, params)
    client = ws_connect(demo.server, keep=None)
    try:
        panel.record.value = True
        wait_until(lambda: "No space left" in panel.status.content, 30, "the panel's message")
        wait_until(lambda: not panel.record.value, 10, "the Record toggle to turn off")
        assert "Not recording" in panel.status.content and not panel.telemetry.recording
        wait_until(
            lambda: any("No space left" in str(m) for m in client.snapshot()), 10,
            "the notification to reach the client",
        )  # fmt: skip
        step = demo.session.latest().step
        wait_until(lambda: demo.session.latest().step > step + 50, 30, "the demo to go on")
    finally:
        panel.telemetry.close()


_RECORDER = """
import signal, sys, time
import numpy as np
from cocarry.app.core.session import Session
from cocarry.app.core.steplog import COLUMN
from cocarry.app.core.params import SessionParams
from cocarry.app.telemetry.params import TelemetryParams
from cocarry.app.telemetry.signals import install_signal_flush
from cocarry.app.telemetry.stream import Telemetry
signal.signal(signal.SIGINT, signal.default_int_handler)
s = Session(SessionParams(settle_s=0.3, tare_average_s=0.1))
tel = Telemetry(s, TelemetryParams(file_period_s=0.1, min_free_mb=0.0),
                track_points=np.zeros((0, 3)), on_error=lambda t: print("FAULT", t, flush=True))
install_signal_flush(tel)
tel.start_recording(path=sys.argv[1])
k = 0
while True:
    s.step()
    tel.on_step()
    k += 1
    if tel.errors and k % 250 == 0:
        print("STEPPING", k, flush=True)
"""


def _lines(proc: subprocess.Popen[str], n: int, timeout_s: float) -> list[str]:
    """The first ``n`` lines ``proc`` prints (fewer if it does not within ``timeout_s``)."""
    lines: list[str] = []
    assert proc.stdout is not None
    reader = threading.Thread(
        target=lambda: lines.extend(proc.stdout.readline() for _ in range(n)),  # type: ignore[union-attr]
        daemon=True,
    )
    reader.start()
    reader.join(timeout_s)
    return list(lines)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_the_process_exits_after_the_fault(tiny_disk_file: Path, signum: int) -> None:
    """A headless recorder on the full tmpfs: the fault is reported, the loop goes on, and
    Ctrl-C or SIGTERM ends the process within 5 s (rerun's disconnect and its atexit shutdown
    no longer wait for a dead file writer)."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(_RECORDER), str(tiny_disk_file)],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        lines = _lines(proc, 2, 60.0)
        assert len(lines) == 2, f"the fault was not reported while recording: {lines}"
        assert lines[0].startswith("FAULT") and "No space left" in lines[0], lines
        assert lines[1].startswith("STEPPING"), lines  # the simulation goes on after it
        sent = time.monotonic()
        proc.send_signal(signum)
        try:
            rc = proc.wait(timeout=EXIT_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f"still running {EXIT_S:g} s after {signal.Signals(signum).name}")
        print(f"{signal.Signals(signum).name}: exited {time.monotonic() - sent:.2f} s later")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.stderr is not None
    err = proc.stderr.read()
    if signum == signal.SIGTERM:
        assert rc == -signal.SIGTERM, err
    else:
        assert rc != 0 and "KeyboardInterrupt" in err, err
