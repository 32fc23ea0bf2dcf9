"""The soak: the whole demo unattended with random and bad input, checked.

A short soak runs in CI: real-time runner, viser server with two raw websocket clients that
come and go (sometimes mid-drag), random drags with bad values, switches, parameter events
(some invalid), resets, recording with rerun, and the checks of
:class:`cocarry.app.tools.soak.report.SoakReport`.
"""

from __future__ import annotations

import io
from pathlib import Path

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
