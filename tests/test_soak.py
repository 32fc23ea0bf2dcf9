"""The soak: the whole demo unattended with random and bad input, checked.

A short soak runs in CI: real-time runner, viser server with two raw websocket clients that
come and go (sometimes mid-drag), random drags with bad values, switches, parameter events
(some invalid), resets, recording with rerun, and the checks of
:class:`cocarry.app.tools.soak.report.SoakReport`.
"""

from __future__ import annotations

import io
import mmap
from pathlib import Path

import pytest

from cocarry.app.tools.soak.command import Soak
from cocarry.app.tools.soak.process import listening_sockets, rss_mb
from cocarry.app.tools.soak.recordings import verify_recording


def test_short_soak_passes_every_check(tmp_path: Path) -> None:
    soak = Soak(
        minutes=0.2,
        clients=2,
        seed=3,
        event_every_s=1.0,  # many events in a short run
        bad_fraction=0.05,
        recordings_dir=str(tmp_path),
        rotate_minutes=0.08,  # several files, each checked
        max_memory_growth=0.15,  # leaks show in the 30-minute run; 12 s see warm-up noise
        max_rotation_growth_mb=10.0,  # likewise (the check itself: the synthetic-leak tests)
    )
    out = io.StringIO()
    report = soak.execute(out=out)
    summary = report.summary()
    assert report.ok, summary
    assert report.exceptions == 0 and report.nan_states == 0, summary
    assert report.steps > 1000 and report.rows_checked >= report.steps - 10, summary
    assert report.drags > 50 and report.bad_drags > 0 and report.events >= 5, summary
    assert report.connects >= 3 and report.disconnects >= 1, summary
    assert report.recordings_started >= 3, summary
    assert len(report.rotation_rss_mb) >= 3 and "MB per rotation over" in summary, summary
    assert len(report.recordings) == report.recordings_started, summary
    assert all(r.ok and r.steps > 0 for r in report.recordings), summary
    assert report.listening and all(ip == "127.0.0.1" for ip, _ in report.listening), summary
    for figure in ("steps", "exceptions", "NaN states", "auto-resets", "deadline misses",
                   "RSS", "peak", "final", "recordings"):  # fmt: skip
        assert figure in summary


def test_soak_fails_on_a_check() -> None:
    """A report with one failed figure is not ok, and the summary says which check."""
    from cocarry.app.tools.soak.report import SoakReport

    report = SoakReport(minutes=1.0, seed=0, clients=0, rss_baseline_mb=100.0, rss_final_mb=110.0)
    assert not report.ok, report.summary()
    assert "memory growth < 5 % FAILED" in report.summary()
    report.rss_final_mb = 101.0
    report.nan_states = 1
    assert not report.ok and "no NaN states FAILED" in report.summary()


def test_soak_parameters_are_bounded() -> None:
    import pytest

    with pytest.raises(ValueError, match=r"minutes must be in \(0, 1440\]"):
        Soak(minutes=0.0)
    with pytest.raises(ValueError, match=r"clients must be in \[0, 32\]"):
        Soak(minutes=1.0, clients=100)
    assert "host" not in Soak.__dataclass_fields__  # loopback only, not configurable


def test_helpers(tmp_path: Path) -> None:
    assert rss_mb() > 10
    assert all(isinstance(port, int) for _, port in listening_sockets())
    bad = tmp_path / "broken.rrd"
    bad.write_bytes(b"not a recording")
    check = verify_recording(bad)
    assert not check.ok and check.error


def test_growth_per_rotation_is_a_robust_slope() -> None:
    """The Theil-Sen slope reads a steady leak, ignores one jump and noise, needs 3 samples."""
    import math

    import numpy as np

    from cocarry.app.tools.soak.report import growth_per_rotation_mb

    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 0.3, 12)
    flat = list(280.0 + noise)
    blueprint_leak = list(280.0 + 2.3 * np.arange(12) + noise)  # rerun 0.41's default blueprint
    one_jump = list(280.0 + 6.0 * (np.arange(12) >= 5) + noise)  # a first use after warm-up
    assert abs(growth_per_rotation_mb(flat)) < 0.2
    assert growth_per_rotation_mb(blueprint_leak) == pytest.approx(2.3, abs=0.2)
    assert growth_per_rotation_mb(one_jump) < 1.0
    assert math.isnan(growth_per_rotation_mb([280.0, 290.0]))


def test_the_rotation_check_fails_on_a_leak_and_passes_otherwise() -> None:
    from cocarry.app.tools.soak.report import SoakReport

    def report(rss: list[float]) -> SoakReport:
        return SoakReport(minutes=30.0, seed=0, clients=2, rss_baseline_mb=280.0,
                          rss_final_mb=rss[-1] if rss else 280.0, rotation_rss_mb=rss)  # fmt: skip

    leaking = report([280.0 + 1.5 * k for k in range(5)])  # 6 MB: under the 5 % growth check
    assert leaking.memory_growth < leaking.max_memory_growth
    assert not leaking.ok and "memory per rotation < 1 MB FAILED" in leaking.summary()
    assert "+1.50 MB per rotation over 5 samples" in leaking.summary()
    steady = report([280.0, 280.4, 279.9, 280.2, 280.1])
    assert steady.ok, steady.summary()
    few = report([280.0, 283.0])
    assert few.ok and "not measured (2 sample(s)" in few.summary()


class _LeakyTelemetry:
    """A telemetry stand-in whose every new recording keeps ``leak_mb`` for good."""

    def __init__(self, leak_mb: float) -> None:
        self.leak_mb = leak_mb
        self.kept: list[object] = []
        self.files = 0

    def stop_recording(self) -> None:
        return None

    def start_recording(self) -> str:
        self.files += 1
        if self.leak_mb:
            # A fresh anonymous mapping, every page written: resident whatever the allocator
            # already holds (a malloc'd block may reuse freed, already resident memory).
            size = int(self.leak_mb * 2**20)
            block = mmap.mmap(-1, size)
            for offset in range(0, size, mmap.PAGESIZE):
                block[offset] = 1
            self.kept.append(block)
        return f"file{self.files}.rrd"

    def close(self) -> None:
        return None


@pytest.mark.parametrize(("leak_mb", "fails"), [(3.0, True), (0.0, False)])
def test_the_soak_rotation_measures_a_synthetic_leak(leak_mb: float, fails: bool) -> None:
    """The soak's rotation samples the real RSS between files: a telemetry that keeps 3 MB per
    file fails the check, the same rotations without it pass."""
    from cocarry.app.tools.soak.report import SoakReport
    from cocarry.app.tools.soak.rotation import Recordings

    report = SoakReport(minutes=1.0, seed=0, clients=0)
    recordings = Recordings(report, lambda text: None)
    recordings.telemetry = _LeakyTelemetry(leak_mb)
    recordings.new_file()  # before the warm-up ends: not sampled
    recordings.measuring = True
    for _ in range(8):
        recordings.new_file()
    recordings.close()
    assert len(report.rotation_rss_mb) == 9
    check = report.checks()["memory per rotation < 1 MB"]
    assert check is (not fails), report.summary()
    if fails:
        assert report.rotation_growth_mb == pytest.approx(leak_mb, abs=0.5)
