"""Recording faults: a full disk (ENOSPC, for real: a tiny tmpfs or ``/dev/full``) gives an
error naming the file, and the simulation keeps running."""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import FastParams, assert_still_steps

from cocarry.app.core.session import Session
from cocarry.app.telemetry.stream import Telemetry, TelemetryError, TelemetryParams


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


@pytest.mark.xfail(
    strict=True,
    reason="Telemetry learns that rerun's file writer died (ENOSPC) only at close: rerun "
    "logs the error itself and keeps accepting data; a flush after each file send "
    "reports it at once, but then rerun 0.41's disconnect and its atexit shutdown wait "
    "forever for the dead writer (the process never exits), so that check is not used",
)
def test_a_disk_filling_up_is_reported_while_recording(
    tiny_disk_file: Path, fast_params: FastParams
) -> None:
    s = Session(fast_params())
    tel, _, before_close = _record_on(s, tiny_disk_file)
    assert before_close >= 1 and not tel.recording
