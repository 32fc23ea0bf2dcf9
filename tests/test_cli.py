"""The ``cocarry`` command line: subcommands, flags from dataclasses, clear errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from cocarry.app.cli import Demo


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cocarry.app.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_help_lists_the_subcommands() -> None:
    out = _cli("--help")
    assert out.returncode == 0
    for sub in ("demo", "trial", "study", "bench"):
        assert sub in out.stdout


def test_demo_flags_come_from_the_session_dataclasses() -> None:
    out = _cli("demo", "--help")
    assert out.returncode == 0
    for flag in ("--host", "--port", "--object", "--controller", "mass-kg", "window-s"):
        assert flag in out.stdout


@pytest.mark.parametrize(
    ("flag", "value", "valid"),
    [("--object", "banana", "rigid, partial, rope"), ("--controller", "pid", "aci, admittance")],
)
def test_unknown_names_list_the_valid_ones(flag: str, value: str, valid: str) -> None:
    out = _cli("demo", flag, value)
    assert out.returncode != 0
    assert valid in " ".join((out.stdout + out.stderr).split())


def test_demo_defaults_bind_loopback() -> None:
    assert Demo().host == "127.0.0.1"


def test_demo_values_are_checked_when_built(tmp_path: Path) -> None:
    """The demo's flags are judged before anything starts (the CLI turns these into exit 2)."""
    with pytest.raises(ValueError, match=r"--port must be in \[0, 65535\]"):
        Demo(port=99999)
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(ValueError, match="is not a folder"):
        Demo(record=tmp_path / "file.txt" / "run.rrd")
    assert Demo(port=0, record=tmp_path / "new" / "run.rrd").port == 0
    assert not (tmp_path / "new").exists()  # judged, not created, when built
